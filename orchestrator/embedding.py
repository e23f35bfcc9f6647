"""Make the PythonFMU FMUs load in hosts that are not Python processes (docs/design.md section 10).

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
   * sets the import path: the FMU's own ``resources/`` first; a portable build's bundled
     ``resources/site-packages/`` (numpy, numba, llvmlite) before the interpreter's own
     packages; the building environment's ``site-packages`` only if the build was asked to
     record them (``orchestrate build --build-site-packages``), only where they exist and are
     owned by root or the user and writable by nobody else, and always after the
     interpreter's own entries (a recorded path is a way in for whoever can create it);
   * compensates PythonFMU 0.7's stray release of the slave module's namespace (see
     :mod:`maglev_fmi`);
   * where PythonFMU itself started the interpreter (in its worker thread), registers an
     ``atexit`` function that keeps scipy's ``uarray`` multimethods (``scipy.fft``, imported
     through ``scipy.integrate``) out of the last garbage collection: PythonFMU calls
     ``Py_Finalize`` at process exit *after* scipy's C++ statics are destroyed, and
     collecting those objects then crashed the host (a segmentation fault in about half of
     the runs of a C host, also with ``LD_PRELOAD``);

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

#: Third-party packages the slaves import at run time (PythonFMU itself is bundled into the FMU);
#: numba is optional (without it the kernels run as plain Python).
RUNTIME_PACKAGES: tuple[str, ...] = ("numpy", "numba", "llvmlite")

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


_BOOT_TEMPLATE = """\
\"\"\"Entry module of the FMU {model} (generated by orchestrator.embedding; do not edit).

PythonFMU's slave module (resources/slavemodule.txt).  Before the slave class is imported it
makes the FMU work in hosts that are not Python processes (it promotes libpython to the
global symbol scope), sets the import path (this FMU's resources/ first; its bundled
site-packages/ of a portable build before the interpreter's own packages; folders recorded
at build time only if the build asked for them, only where they exist and are safe, and
always after the interpreter's own entries) and compensates PythonFMU 0.7's stray release of
this namespace.  If the slave class cannot be imported (a missing package, another Python
version), a stand-in slave of the same name reports why, at instantiation and at every
call, with status error and on standard error.  PythonFMU executes this file a second time
to find the class: every step is idempotent.
\"\"\"
import os as _os
import sys as _sys

_MODEL = {model!r}
_BUILD_PYTHON = {python_version!r}
_SITE_DIRS = {site_dirs!r}


def _embedded():
    \"\"\"True if the interpreter was started without a command line (by a C host).\"\"\"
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


def _safe_folder(path):
    \"\"\"True if ``path`` and every parent are owned by root or by us and writable by nobody else.\"\"\"
    try:
        folder = _os.path.realpath(path)
        uid = _os.getuid()
        while True:
            st = _os.stat(folder)
            if st.st_uid not in (0, uid) or st.st_mode & 0o022:
                return False
            parent = _os.path.dirname(folder)
            if parent == folder:
                return True
            folder = parent
    except (OSError, AttributeError):
        return False


def _set_path():
    here = _os.path.dirname(_os.path.abspath(__file__))
    if here not in _sys.path:
        _sys.path.insert(0, here)
    bundled = _os.path.join(here, "site-packages")      # orchestrate build --portable
    if _os.path.isdir(bundled) and bundled not in _sys.path:
        at = next((i for i, p in enumerate(_sys.path)
                   if p.endswith(("site-packages", "dist-packages")) and p != bundled), len(_sys.path))
        _sys.path.insert(at, bundled)
    if tuple(_sys.version_info[:2]) != _BUILD_PYTHON:
        return
    for folder in _SITE_DIRS:     # orchestrate build --build-site-packages (docs/importing.md)
        if folder not in _sys.path and _os.path.isdir(folder) and _safe_folder(folder):
            _sys.path.append(folder)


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
    \"\"\"Keep scipy's uarray multimethods out of the last garbage collection.\"\"\"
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


def _why_not(exc):
    \"\"\"One paragraph for the user: what failed to import and what to install.\"\"\"
    version = "%d.%d" % tuple(_sys.version_info[:2])
    text = "FMU %s cannot start in Python %s (%s): %s: %s." % (
        _MODEL, version, _sys.executable or "embedded", type(exc).__name__, exc)
    if tuple(_sys.version_info[:2]) != _BUILD_PYTHON:
        text += " It was built for Python %d.%d: run it with that runtime." % _BUILD_PYTHON
    missing = getattr(exc, "name", None)
    if isinstance(exc, ImportError) and missing:
        top = missing.split(".")[0]
        text += (" Install %s into that interpreter (python -m pip install %s), or use an FMU "
                 "built with 'orchestrate build --portable', which carries its packages." % (top, top))
    return text


def _stand_in(name, message):
    \"\"\"A slave class named ``name`` that reports ``message`` and does nothing else.\"\"\"
    from pythonfmu import Fmi2Slave
    from pythonfmu.enums import Fmi2Status

    printed = []

    def report(slave):
        slave.log(message, Fmi2Status.error)
        if not printed:               # PythonFMU's own binary forwards no log without debug logging
            printed.append(True)
            try:
                _sys.stderr.write(message + "\\n")
                _sys.stderr.flush()
            except Exception:  # noqa: BLE001 - no stderr in this host
                pass

    class StandIn(Fmi2Slave):
        def __init__(self, **kwargs):
            if kwargs.pop("fmi_error_status", False):
                raise RuntimeError(message)   # our native wrapper logs it with status error
            super().__init__(**kwargs)
            report(self)

        def setup_experiment(self, *args):
            report(self)

        def enter_initialization_mode(self):
            report(self)

        def exit_initialization_mode(self):
            report(self)

        def do_step(self, current_time, step_size):
            report(self)
            return False

    StandIn.__name__ = StandIn.__qualname__ = name
    StandIn.__doc__ = message
    return StandIn


if _embedded():
    _promote_libpython()
_set_path()
_pin_namespace()
try:
    from {slave_module} import {slave_class}  # noqa: E402 - the slave class PythonFMU looks for
except Exception as _exc:  # noqa: BLE001 - any failure must reach the user
    {slave_class} = _stand_in({slave_class!r}, _why_not(_exc))
    del _exc
#: The slave class (read by the project's native FMI wrapper).
FMU_SLAVE_CLASS = {slave_class}
_install_exit_guard()
"""


def boot_source(model_name: str, slave_module: str, slave_class: str,
                support: HostSupport | None = None, *, build_site_packages: bool = False) -> bytes:
    """Source of the FMU's entry module (see the module docstring).

    Parameters
    ----------
    model_name : str
        For the docstring and the messages of the stand-in slave.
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
    """
    support = support or detect_host_support()
    return _BOOT_TEMPLATE.format(model=model_name, python_version=support.python_version,
                                 site_dirs=support.site_dirs if build_site_packages else (),
                                 slave_module=slave_module, slave_class=slave_class).encode()


def host_files(model_name: str, slave_module: str, slave_class: str,
               support: HostSupport | None = None, *, build_site_packages: bool = False) -> dict[str, bytes]:
    """The ``resources/`` entries :func:`prepare_for_hosts` adds or replaces."""
    boot = boot_module_name(slave_module)
    source = boot_source(model_name, slave_module, slave_class, support,
                         build_site_packages=build_site_packages)
    return {f"resources/{boot}.py": source, "resources/slavemodule.txt": boot.encode()}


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
                      native_wrapper: bool = True) -> dict[str, bytes]:
    """Return the FMU's archive entries made loadable outside Python (module docstring).

    Parameters
    ----------
    entries : dict[str, bytes]
        Archive path -> content, as PythonFMU wrote them (not modified).
    model_name, slave_module, slave_class : str
        See :func:`boot_source`.
    support : HostSupport, optional
        Default :func:`detect_host_support`.
    build_site_packages : bool, optional
        See :func:`boot_source`.
    native_wrapper : bool, optional
        Replace PythonFMU's Linux binary by our own wrapper
        (:func:`orchestrator.native_build.build_native_binaries`; default).  Where that is
        not possible (no C compiler), or with ``False``, PythonFMU's binary is kept and
        patched as above.

    Raises
    ------
    RuntimeError
        If ``patchelf`` exists but fails, or a C compiler exists but fails.
    """
    support = support or detect_host_support()
    out = dict(entries)
    out.update(host_files(model_name, slave_module, slave_class, support,
                          build_site_packages=build_site_packages))
    # our own FMI wrapper (orchestrator.native_build) replaces PythonFMU's Linux binary where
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
