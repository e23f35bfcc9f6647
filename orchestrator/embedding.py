"""Make the PythonFMU FMUs load in hosts that are not Python processes (DESIGN.md section 8).

A PythonFMU 0.7 binary on Linux does not link the Python runtime: it works only where a Python
interpreter is already in the process (FMPy, libcosimpy).  C hosts (fmusim, OMSimulator,
Simulink, ...) fail with ``undefined symbol: _Py_NoneStruct``, and even with the runtime
loaded, Python's extension modules (``math``, ``_ctypes``, numpy, ...) cannot see its symbols
because hosts ``dlopen`` FMUs with ``RTLD_LOCAL``.  The build (:func:`prepare_for_hosts`,
called by :mod:`orchestrator.build`) fixes both without a compiler:

1. ``binaries/linux64/<id>.so`` gets a ``NEEDED`` entry for the shared Python library of the
   interpreter that builds (``libpython3.X.so.1.0``) and a ``RUNPATH`` with its folder, written
   by ``patchelf`` (PyPI package ``patchelf``).  ``LD_LIBRARY_PATH`` can still point elsewhere.
2. ``resources/fmuboot_<script>.py`` (:func:`boot_source`) becomes PythonFMU's slave module
   (``resources/slavemodule.txt``).  Before anything else it

   * re-opens the loaded ``libpython`` with ``RTLD_NOLOAD | RTLD_GLOBAL`` through Python's own
     extension-module loader (``sys.setdlopenflags``), which promotes the runtime to the
     global symbol scope (the import then fails as expected: libpython is not a module);
   * puts the ``site-packages`` folders in which the building environment has numpy and
     scipy on ``sys.path`` (in a C host before the base interpreter's own ``site-packages``;
     in a Python host after the host's own entries);
   * compensates PythonFMU 0.7's stray release of the slave module's namespace (see
     :mod:`maglev_fmi`);
   * where PythonFMU itself started the interpreter (in its worker thread), registers an
     ``atexit`` function that keeps scipy's ``uarray`` multimethods (``scipy.fft``, imported
     through ``scipy.integrate``) out of the last garbage collection: PythonFMU calls
     ``Py_Finalize`` at process exit *after* scipy's C++ statics are destroyed, and
     collecting those objects then crashed the host (a segmentation fault in about half of
     the runs of a C host, also with ``LD_PRELOAD``);

   and then imports the slave class, which PythonFMU finds as before.

Without ``patchelf`` or without a shared ``libpython`` the build logs a warning and the FMUs
keep working in Python hosts only (C hosts then need ``LD_PRELOAD=<libpython>``).

What the target machine needs: Linux x86-64 with glibc; the Python runtime
``libpython3.X.so.1.0`` of the same minor version as the build, at the recorded folder or
where the dynamic linker finds it (``ld.so.cache``, ``LD_LIBRARY_PATH``), with its standard
library at its compiled-in prefix (or ``PYTHONHOME``); numpy and scipy in the recorded
``site-packages`` folders or in that interpreter's own ``site-packages``.
"""
from __future__ import annotations

import functools
import importlib.util
import logging
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["HostSupport", "detect_host_support", "boot_module_name", "boot_source",
           "prepare_for_hosts", "host_files", "RUNTIME_PACKAGES"]

log = logging.getLogger(__name__)

#: Third-party packages the slaves import (PythonFMU itself is bundled into the FMU).
RUNTIME_PACKAGES: tuple[str, ...] = ("numpy", "scipy")

@dataclass(frozen=True)
class HostSupport:
    """What the build records so that FMUs load outside Python.

    Attributes
    ----------
    libpython : Path or None
        Shared Python runtime of the building interpreter (``None``: none found).
    patchelf : Path or None
        The ``patchelf`` executable (``None``: not installed).
    site_dirs : tuple[str, ...]
        Folders holding :data:`RUNTIME_PACKAGES` in the building environment.
    python_version : tuple[int, int]
        Major and minor version of the building interpreter.
    """

    libpython: Path | None
    patchelf: Path | None
    site_dirs: tuple[str, ...]
    python_version: tuple[int, int]

    @property
    def patches_binaries(self) -> bool:
        """True if the Linux binaries get the ``libpython`` entry (C hosts supported)."""
        return self.libpython is not None and self.patchelf is not None and sys.platform.startswith("linux")


def _find_libpython() -> Path | None:
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    if not soname.startswith("libpython") or ".so" not in soname:
        return None
    for folder in (libdir, sysconfig.get_config_var("LIBPL") or ""):
        candidate = Path(folder) / soname
        if folder and candidate.is_file():
            return candidate
    return None


def _find_patchelf() -> Path | None:
    scripts = Path(sysconfig.get_path("scripts")) / "patchelf"
    if scripts.is_file():
        return scripts
    beside = Path(sys.executable).parent / "patchelf"
    if beside.is_file():
        return beside
    found = shutil.which("patchelf")
    return Path(found) if found else None


def _site_dirs(packages: tuple[str, ...]) -> tuple[str, ...]:
    dirs: list[str] = []
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            continue
        folder = str(Path(next(iter(spec.submodule_search_locations))).resolve().parent)
        if folder not in dirs:
            dirs.append(folder)
    return tuple(dirs)


@functools.lru_cache(maxsize=1)
def detect_host_support() -> HostSupport:
    """Inspect the building interpreter once; warns (once) if C hosts will not be supported."""
    support = HostSupport(libpython=_find_libpython(), patchelf=_find_patchelf(),
                          site_dirs=_site_dirs(RUNTIME_PACKAGES),
                          python_version=(sys.version_info[0], sys.version_info[1]))
    if sys.platform.startswith("linux") and not support.patches_binaries:
        missing = ("a shared libpython for this interpreter" if support.libpython is None
                   else "the patchelf executable (pip install patchelf)")
        log.warning("FMU binaries are built without a libpython entry (%s not found): the "
                    "FMUs load in Python hosts (FMPy, libcosimpy) but C hosts need "
                    "LD_PRELOAD=<libpython>", missing)
    return support


def boot_module_name(script_stem: str) -> str:
    """Name of the generated entry module of the FMU whose slave script is ``script_stem``."""
    return f"fmuboot_{script_stem}"


_BOOT_TEMPLATE = '''\
"""Entry module of the FMU {model} (generated by orchestrator.embedding; do not edit).

PythonFMU imports this module first (resources/slavemodule.txt).  It makes the FMU work in
hosts that are not Python processes: it promotes libpython to the global symbol scope, puts
the site-packages of the environment that built the FMU on sys.path, compensates PythonFMU
0.7's stray release of this namespace and, where PythonFMU started the interpreter, keeps
scipy's uarray multimethods out of the garbage collection of PythonFMU's late Py_Finalize
(they crash it once scipy's C++ statics are gone).  Then it imports the slave class.  PythonFMU executes this file a second time to find the class: every step
is idempotent.
"""
import os as _os
import sys as _sys

_BUILD_PYTHON = {python_version!r}
_SITE_DIRS = {site_dirs!r}


def _embedded():
    """True if the interpreter was started without a command line (by a C host)."""
    return not getattr(_sys, "orig_argv", None)


def _promote_libpython():
    if not _sys.platform.startswith("linux"):
        return
    import importlib.machinery as machinery

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            libs = sorted({{parts[5].strip() for parts in (line.split(None, 5) for line in maps)
                           if len(parts) == 6 and "/libpython3" in parts[5]}})
    except OSError:
        return
    saved = _sys.getdlopenflags()
    _sys.setdlopenflags(_os.RTLD_NOW | _os.RTLD_GLOBAL | _os.RTLD_NOLOAD)
    try:
        for lib in libs:
            loader = machinery.ExtensionFileLoader("_libpython_global", lib)
            try:
                loader.create_module(machinery.ModuleSpec("_libpython_global", loader, origin=lib))
            except ImportError:
                pass  # expected: libpython is no extension module; the dlopen did its work
    finally:
        _sys.setdlopenflags(saved)


def _add_site_dirs():
    here = _os.path.dirname(_os.path.abspath(__file__))
    if here not in _sys.path:
        _sys.path.insert(0, here)
    if tuple(_sys.version_info[:2]) != _BUILD_PYTHON:
        return  # other binaries: rely on the host's own packages
    dirs = [d for d in _SITE_DIRS if d not in _sys.path and _os.path.isdir(d)]
    if not dirs:
        return
    if _embedded():
        at = next((i for i, p in enumerate(_sys.path)
                   if p.endswith(("site-packages", "dist-packages"))), len(_sys.path))
        _sys.path[at:at] = dirs
    else:
        _sys.path.extend(dirs)


def _pin_namespace():
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


def _owned_by_pythonfmu():
    if not _embedded():
        return False
    import signal

    try:
        old = signal.set_wakeup_fd(-1)
    except ValueError:
        return True  # not the interpreter's main thread: PythonFMU's worker started it
    if old != -1:
        signal.set_wakeup_fd(old)
    return False


def _keep_uarray_functions():
    """Keep scipy's uarray multimethods out of the last garbage collection."""
    import ctypes
    import gc

    for obj in gc.get_objects():
        if type(obj).__name__ == "_Function" and type(obj).__module__ == "uarray":
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _install_exit_guard():
    namespace = globals()
    if namespace.get("_EXIT_GUARD_INSTALLED") or not _owned_by_pythonfmu():
        return
    import atexit

    atexit.register(_keep_uarray_functions)  # runs first in PythonFMU's Py_Finalize
    namespace["_EXIT_GUARD_INSTALLED"] = True


if _embedded():
    _promote_libpython()
_add_site_dirs()
_pin_namespace()
from {slave_module} import {slave_class}  # noqa: E402,F401 - the slave class PythonFMU looks for
_install_exit_guard()
'''


def boot_source(model_name: str, slave_module: str, slave_class: str,
                support: HostSupport | None = None) -> bytes:
    """Source of the FMU's entry module (see the module docstring).

    Parameters
    ----------
    model_name : str
        For the docstring.
    slave_module, slave_class : str
        The slave script's module name (file stem in ``resources/``) and its class.
    support : HostSupport, optional
        Default :func:`detect_host_support`.
    """
    support = support or detect_host_support()
    return _BOOT_TEMPLATE.format(model=model_name, python_version=support.python_version,
                                 site_dirs=support.site_dirs,
                                 slave_module=slave_module, slave_class=slave_class).encode()


def host_files(model_name: str, slave_module: str, slave_class: str,
               support: HostSupport | None = None) -> dict[str, bytes]:
    """The ``resources/`` entries :func:`prepare_for_hosts` adds or replaces."""
    boot = boot_module_name(slave_module)
    return {f"resources/{boot}.py": boot_source(model_name, slave_module, slave_class, support),
            "resources/slavemodule.txt": boot.encode()}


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
                      slave_class: str, support: HostSupport | None = None) -> dict[str, bytes]:
    """Return the FMU's archive entries made loadable outside Python (module docstring).

    Parameters
    ----------
    entries : dict[str, bytes]
        Archive path -> content, as PythonFMU wrote them (not modified).
    model_name, slave_module, slave_class : str
        See :func:`boot_source`.
    support : HostSupport, optional
        Default :func:`detect_host_support`.

    Raises
    ------
    RuntimeError
        If ``patchelf`` exists but fails.
    """
    support = support or detect_host_support()
    out = dict(entries)
    out.update(host_files(model_name, slave_module, slave_class, support))
    if support.patches_binaries:
        for name in sorted(out):
            if name.startswith("binaries/linux64/") and name.endswith(".so"):
                out[name] = _patch_binary(out[name], support)
    return out
