"""Make the PythonFMU FMUs load in hosts that are not Python processes (docs/design.md section 10).

A PythonFMU 0.7 binary on Linux does not link the Python runtime: it works only where a Python
interpreter is already in the process (FMPy, libcosimpy).  C hosts (fmusim, OMSimulator,
Simulink, ...) fail with ``undefined symbol: _Py_NoneStruct``, and even with the runtime
loaded, Python's extension modules (``math``, ``_ctypes``, numpy, ...) cannot see its symbols
because hosts ``dlopen`` FMUs with ``RTLD_LOCAL``.  The build (:func:`prepare_for_hosts`,
called by :mod:`orchestrator.fmu_build.build`) fixes both without a compiler:

1. ``binaries/linux64/<id>.so`` gets a ``NEEDED`` entry for the shared Python library of the
   interpreter that builds (``libpython3.X.so.1.0``) and a ``RUNPATH`` with its folder, written
   by ``patchelf`` (PyPI package ``patchelf``).  ``LD_LIBRARY_PATH`` can still point elsewhere.
2. ``resources/fmuboot_<script>_<fingerprint>.py`` becomes PythonFMU's slave module
   (``resources/slavemodule.txt``): an unchanged copy of :mod:`orchestrator.fmu_build.fmu_boot`
   (:data:`BOOT_MODULE`), with this FMU's values in ``resources/fmuboot.json``
   (:func:`boot_data`: model identifier, slave module and class, bridge file name, build
   Python version, recorded folders, kernel cache folder, bundle hashes; JSON with sorted keys
   and fixed separators, read and type-checked by the boot module next to its own
   ``__file__``).  Before anything else it

   * re-opens the loaded ``libpython`` with ``RTLD_NOLOAD | RTLD_GLOBAL`` through Python's own
     extension-module loader (``sys.setdlopenflags``), which promotes the runtime to the
     global symbol scope (the import then fails as expected: libpython is not a module).
     Only under PythonFMU's binary: where the FMU's own bridge of our native wrapper is
     mapped, the runtime is global already, and the interpreter-wide flags are left alone
     (an extension module that another thread imports in that window, for a second FMU
     instantiated at the same moment, would be opened with ``RTLD_NOLOAD`` and fail);
   * sets the import path: the FMU's own ``resources/`` first; a portable build's bundled
     ``resources/site-packages/`` (numpy, numba, llvmlite) before the interpreter's own
     packages; the building environment's ``site-packages`` only if the build was asked to
     record them (``orchestrate build --build-site-packages``), only where they exist and are
     owned by root or the user and writable by nobody else, and always after the
     interpreter's own entries (a recorded path is a way in for whoever can create it);
   * compensates PythonFMU 0.7's stray release of the slave module's namespace (see
     :mod:`maglev_fmi`);
   * registers the FMU's own shipped kernels (``resources/maglev_numba_cache``) with
     :mod:`maglev_shaft._jit`, which loads compiled code from registered folders only (and
     from the per-user cache under its checks), never from ``sys.path``;
   * where PythonFMU itself started the interpreter (in its worker thread), registers an
     ``atexit`` function that keeps scipy's ``uarray`` multimethods (``scipy.fft``, imported
     through ``scipy.integrate``) out of the last garbage collection: PythonFMU calls
     ``Py_Finalize`` at process exit *after* scipy's C++ statics are destroyed, and
     collecting those objects then crashed the host (a segmentation fault in about half of
     the runs of a C host, also with ``LD_PRELOAD``);

   * checks the modules it bundles against the process
     (:func:`orchestrator.fmu_build.fmu_boot.bundle_problem`): one Python process holds one module per
     name, so where another FMU (or the host itself) has already imported ``maglev_control``
     etc., this FMU would run that copy's code.  The build records the SHA-256 of each bundled
     module's sources in the boot data (and in ``resources/bundle.json``, which the slaves
     report as ``bundle_sha256``) (:func:`bundle_hashes`, :func:`tree_sha256`); an equal
     module already loaded is shared (as before), a different one makes the FMU refuse to
     start (the stand-in slave below, naming the module, both fingerprints and origins, and
     what to do).  The boot module's own name carries a fingerprint of the bundle
     (:func:`boot_module_name`), so that two builds of the same model in one process each
     run their own boot module;

   and then imports the slave class, which PythonFMU finds as before.  If that import fails
   (a missing package, another Python version), a stand-in slave of the same name reports
   what is missing and what to install, with status error at instantiation and at every
   call and once on standard error (PythonFMU's own binary forwards no log message unless
   debug logging is on).

Without ``patchelf`` or without a shared ``libpython`` the build logs a warning and the FMUs
keep working in Python hosts only (C hosts then need ``LD_PRELOAD=<libpython>``).

What the target machine needs: Linux x86-64 with glibc; the Python runtime
``libpython3.X.so.1.0`` of the same minor version as the build, at the recorded folder or
where the dynamic linker finds it (``ld.so.cache``, ``LD_LIBRARY_PATH``), with its standard
library at its compiled-in prefix (or ``PYTHONHOME``); numpy (and numba, for compiled
kernels) in that interpreter's own ``site-packages``, unless the FMU is a portable build.
"""
from __future__ import annotations

import hashlib
import json
import logging
import subprocess
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

from .fmu_boot import source_files, tree_sha256
from .host_support import RUNTIME_PACKAGES, HostSupport, detect_host_support

__all__ = ["HostSupport", "detect_host_support", "boot_module_name", "boot_data", "BOOT_MODULE",
           "prepare_for_hosts", "host_files", "RUNTIME_PACKAGES", "source_files", "tree_sha256",
           "bundle_hashes", "bundle_mismatch"]

log = logging.getLogger(__name__)


def bundle_hashes(entries: Mapping[str, bytes], modules: Sequence[str]) -> dict[str, str]:
    """``{name: sha256}`` (:func:`tree_sha256`) of the bundled modules named, from the FMU's
    archive entries: the package ``resources/<name>/`` or the module ``resources/<name>.py``.

    Raises
    ------
    ValueError
        If a module is not in ``entries``.
    """
    out: dict[str, str] = {}
    for name in modules:
        single = f"resources/{name}.py"
        prefix = f"resources/{name}/"
        files = [(arc[len(prefix):], data) for arc, data in entries.items()
                 if arc.startswith(prefix) and arc.endswith(".py") and "/__pycache__/" not in arc]
        if single in entries:
            files.append((f"{name}.py", entries[single]))
        if not files:
            raise ValueError(f"module {name} is not bundled (no resources/{name}/ or resources/{name}.py)")
        out[name] = tree_sha256(files)
    return dict(sorted(out.items()))


def boot_module_name(script_stem: str, bundle: Mapping[str, str] | None = None) -> str:
    """Name of the generated entry module of the FMU whose slave script is ``script_stem``.

    With the FMU's ``bundle`` (:func:`bundle_hashes`) the name ends in 12 hex digits of its
    fingerprint: hosts import the entry module by name, so two builds of one model in one
    process would otherwise share the first one's entry module and classes unchecked.
    """
    if not bundle:
        return f"fmuboot_{script_stem}"
    tag = hashlib.sha256(";".join(f"{k}={v}" for k, v in sorted(bundle.items())).encode()).hexdigest()
    return f"fmuboot_{script_stem}_{tag[:12]}"


def bundle_mismatch(bundles: Mapping[str, tuple[str, Mapping[str, str]]]) -> str | None:
    """The one-line reason why FMUs cannot share one process, or ``None``.

    Parameters
    ----------
    bundles : mapping
        Instance name -> (FMU file name, ``{module: sha256}`` of its ``bundle_sha256``).

    A module bundled by two FMUs with different contents is a mismatch: one Python process
    imports it once, so one of the FMUs would run the other's code.
    """
    seen: dict[str, tuple[str, str, str]] = {}
    for inst, (file, modules) in bundles.items():
        for name, sha in sorted(modules.items()):
            first = seen.setdefault(name, (inst, file, sha))
            if first[2] != sha:
                return (f"the FMUs bundle different versions of the Python module {name}: "
                        f"{first[0]} ({first[1]}) has {first[2][:16]}, {inst} ({file}) has {sha[:16]}; "
                        "FMUs in one process share one Python interpreter, which imports a module "
                        "once, so build them from one checkout (`orchestrate build`) or run them "
                        "in separate processes")
    return None


#: The FMU's boot module: copied unchanged into each FMU's resources/ (:func:`host_files`).
BOOT_MODULE = Path(__file__).resolve().with_name("fmu_boot.py")


def boot_data(model_name: str, slave_module: str, slave_class: str,
              support: HostSupport | None = None, *, build_site_packages: bool = False,
              bundle: Mapping[str, str] | None = None) -> bytes:
    """Content of the FMU's boot data file ``resources/fmuboot.json``
    (:data:`orchestrator.fmu_build.fmu_boot.DATA_FILE`), which the boot module reads at start.

    JSON with sorted keys and fixed separators (two builds of one checkout write the same
    bytes), checked with :func:`orchestrator.fmu_build.fmu_boot.validate_boot_data` before it is written.

    Parameters
    ----------
    model_name : str
        The model identifier: for the messages of the stand-in slave and the file name of
        the FMU's bridge (:func:`orchestrator.fmu_build.native_build.bridge_file_name`).
    slave_module, slave_class : str
        The slave script's module name (file stem in ``resources/``) and its class.
    support : HostSupport, optional
        Default :func:`detect_host_support`.
    build_site_packages : bool, optional
        Record the building environment's ``site-packages`` folders (:attr:`HostSupport.site_dirs`)
        so that the FMU may import from them (``orchestrate build --build-site-packages``).  Off by
        default: an FMU then imports only from its own ``resources/`` and from the interpreter
        it runs in.  Even when recorded, a folder is used only where it exists, if it and its
        parents are owned by root or the user and writable by nobody else, and after the
        interpreter's own entries.
    bundle : mapping, optional
        ``{module name: sha256}`` (:func:`bundle_hashes`) that the boot module checks against
        the process (:func:`orchestrator.fmu_build.fmu_boot.bundle_problem`); without it nothing is
        checked.
    """
    support = support or detect_host_support()
    from maglev_shaft._jit import CACHE_FOLDER

    from .fmu_boot import DATA_FORMAT, boot_data_bytes
    from .native_build import bridge_file_name

    return boot_data_bytes({
        "format": DATA_FORMAT,
        "model": model_name,
        "slave_module": slave_module,
        "slave_class": slave_class,
        "bridge_file": bridge_file_name(model_name),
        "build_python": list(support.python_version),
        "site_dirs": list(support.site_dirs) if build_site_packages else [],
        "cache_folder": CACHE_FOLDER,
        "bundle": dict(sorted((bundle or {}).items())),
    })


def host_files(model_name: str, slave_module: str, slave_class: str,
               support: HostSupport | None = None, *, build_site_packages: bool = False,
               bundle: Mapping[str, str] | None = None) -> dict[str, bytes]:
    """The ``resources/`` entries :func:`prepare_for_hosts` adds or replaces: the boot module
    (:data:`BOOT_MODULE`, unchanged), its data (:func:`boot_data`), ``slavemodule.txt`` naming
    it and, with a ``bundle``, ``bundle.json`` (see :func:`prepare_for_hosts`)."""
    from .fmu_boot import DATA_FILE

    boot = boot_module_name(slave_module, bundle)
    out = {f"resources/{boot}.py": BOOT_MODULE.read_bytes(),
           f"resources/{DATA_FILE}": boot_data(model_name, slave_module, slave_class, support,
                                               build_site_packages=build_site_packages, bundle=bundle),
           "resources/slavemodule.txt": boot.encode()}
    if bundle:
        from maglev_fmi import BUNDLE_FILE

        out[f"resources/{BUNDLE_FILE}"] = (json.dumps(dict(sorted(bundle.items())), indent=1) + "\n").encode()
    return out


def _patch_binary(data: bytes, support: HostSupport) -> bytes:
    assert support.libpython is not None and support.patchelf is not None
    with tempfile.TemporaryDirectory(prefix="maglev_patchelf_") as tmp:
        path = Path(tmp) / "binary.so"
        path.write_bytes(data)
        cmd = [str(support.patchelf), "--add-needed", support.libpython.name,
               "--set-rpath", str(support.libpython.parent), str(path)]
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"patchelf failed ({' '.join(cmd)}): {done.stderr.strip()}")
        return path.read_bytes()


def prepare_for_hosts(entries: dict[str, bytes], model_name: str, slave_module: str,
                      slave_class: str, support: HostSupport | None = None, *,
                      build_site_packages: bool = False,
                      native_wrapper: bool = True,
                      bundle: Mapping[str, str] | None = None) -> dict[str, bytes]:
    """Return the FMU's archive entries made loadable outside Python (module docstring).

    Parameters
    ----------
    entries : dict[str, bytes]
        Archive path -> content, as PythonFMU wrote them (not modified).
    model_name, slave_module, slave_class : str
        See :func:`boot_data`.
    support : HostSupport, optional
        Default :func:`detect_host_support`.
    build_site_packages : bool, optional
        See :func:`boot_data`.
    native_wrapper : bool, optional
        Replace PythonFMU's Linux binary by our own wrapper
        (:func:`orchestrator.fmu_build.native_build.build_native_binaries`; default).  Where that is
        not possible (no C compiler), or with ``False``, PythonFMU's binary is kept and
        patched as above.
    bundle : mapping, optional
        ``{module name: sha256}`` of the Python modules the FMU bundles (:func:`bundle_hashes`):
        written to ``resources/bundle.json`` and checked by the boot module against the
        process (:func:`boot_data`); also fingerprinted in the boot module's name.

    Raises
    ------
    RuntimeError
        If ``patchelf`` exists but fails, or a C compiler exists but fails.
    """
    support = support or detect_host_support()
    out = dict(entries)
    out.update(host_files(model_name, slave_module, slave_class, support,
                          build_site_packages=build_site_packages, bundle=bundle))
    # our own FMI wrapper (orchestrator.fmu_build.native_build) replaces PythonFMU's Linux binary where
    # a C compiler exists; it needs no patchelf.  Otherwise PythonFMU's binary is patched.
    from .native_build import build_native_binaries

    native = build_native_binaries(model_name, support) if native_wrapper else None
    if native is not None:
        out.update(native)
    elif support.patches_binaries:
        for name in sorted(out):
            if name.startswith("binaries/linux64/") and name.endswith(".so"):
                out[name] = _patch_binary(out[name], support)
    return out
