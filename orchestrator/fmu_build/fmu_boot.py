"""Entry module of an FMU of this project (PythonFMU's slave module, ``resources/slavemodule.txt``).

The build (:func:`orchestrator.fmu_build.embedding.host_files`) copies this file unchanged into each
FMU as ``resources/fmuboot_<script>_<fingerprint>.py`` and writes the FMU's own values next to
it, to ``resources/fmuboot.json`` (:data:`DATA_FILE`, :func:`read_boot_data`): the model
identifier, the slave script's module and class, the file name of the FMU's bridge of our
native wrapper, the Python version of the build, the ``site-packages`` folders recorded by
``orchestrate build --build-site-packages``, the folder of the shipped kernels and the SHA-256
of each bundled module (:func:`orchestrator.fmu_build.embedding.bundle_hashes`).

Imported as a top-level module (as PythonFMU and our native wrapper import it from the FMU's
``resources/``), it boots the FMU: before the slave class is imported it makes the FMU work in
hosts that are not Python processes (it promotes libpython to the global symbol scope, where
the FMU's bridge is not mapped), sets the import path (this FMU's resources/ first; its
bundled site-packages/ of a portable build before the interpreter's own packages; folders
recorded at build time only if the build asked for them, only where they exist and are safe,
and always after the interpreter's own entries) and compensates PythonFMU 0.7's stray release
of this namespace.  It then checks the Python modules this FMU bundles against those the
process has already imported under the same names: an equal one is shared, a different one
(another build's) makes the FMU refuse to start.  If the slave class cannot be imported (a
missing package, another Python version) or a bundled module collides, a stand-in slave of
the same name reports why, at instantiation and at every call, with status error and on
standard error.  PythonFMU's binary executes this file a second time to find the class (in
the names that run binds): every step is idempotent.  Imported as ``orchestrator.fmu_build.fmu_boot``
(the build, the tests), it only defines its functions.

Standard library only, and nothing imported from outside the FMU before the import path is
set: this module runs in C hosts with a stripped environment, in FMPy, with several FMUs in
one process and with two threads instantiating at once.
"""
from __future__ import annotations

import json
import os
import sys
from typing import Any, Iterable

#: The boot data file, next to this module in the FMU's resources/ (written by the build).
DATA_FILE = "fmuboot.json"
#: Version of the boot data's layout.
DATA_FORMAT = 1
#: attribute of a module imported by one of our FMUs: {"sha256": ..., "origin": ...}
_TAG = "__maglev_bundle__"


class BootDataError(ValueError):
    """The boot data file is missing, not JSON, or has a value of the wrong type."""


def _is_str(value: object) -> bool:
    return isinstance(value, str) and bool(value)


def _is_identifier(value: object) -> bool:
    return isinstance(value, str) and all(part.isidentifier() for part in value.split("."))


def _is_file_name(value: object) -> bool:
    return (isinstance(value, str) and bool(value) and value not in (".", "..")
            and "/" not in value and "\\" not in value)


def _is_version(value: object) -> bool:
    return (isinstance(value, list) and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value))


def _is_folders(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) and os.path.isabs(v) for v in value)


def _is_bundle(value: object) -> bool:
    return isinstance(value, dict) and all(
        _is_identifier(k) and isinstance(v, str) and len(v) == 64
        and all(c in "0123456789abcdef" for c in v) for k, v in value.items())


#: key -> (check, what it must be), of :func:`validate_boot_data`
_FIELDS = {
    "format": (lambda v: v == DATA_FORMAT, "the number %d" % DATA_FORMAT),
    "model": (_is_str, "a non-empty string (the model identifier)"),
    "slave_module": (_is_identifier, "a module name"),
    "slave_class": (lambda v: isinstance(v, str) and v.isidentifier(), "a class name"),
    "bridge_file": (_is_file_name, "a file name (of binaries/<platform>/)"),
    "build_python": (_is_version, "a list of two integers (major, minor)"),
    "site_dirs": (_is_folders, "a list of absolute folder paths"),
    "cache_folder": (_is_file_name, "a folder name (in resources/)"),
    "bundle": (_is_bundle, "an object of module name -> hex SHA-256"),
}


def boot_data_bytes(data: dict[str, Any]) -> bytes:
    """The content of :data:`DATA_FILE` for ``data`` (the keys of :func:`read_boot_data`):
    sorted keys, fixed separators, one line, so that two builds write the same bytes.

    Raises
    ------
    BootDataError
        If ``data`` would not pass :func:`read_boot_data`.
    """
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True) + "\n"
    validate_boot_data(json.loads(text), "boot data")
    return text.encode("ascii")


def validate_boot_data(data: object, origin: str) -> dict[str, Any]:
    """``data`` (decoded JSON) if it is boot data of :data:`DATA_FORMAT`; ``origin`` names it
    in the message.

    Raises
    ------
    BootDataError
        Naming the first key that is missing, unknown or of the wrong type.
    """
    if not isinstance(data, dict):
        raise BootDataError("%s: the FMU's boot data must be a JSON object, not %s"
                            % (origin, type(data).__name__))
    for key in sorted(set(data) - set(_FIELDS)):
        raise BootDataError("%s: unknown key %r in the FMU's boot data" % (origin, key))
    for key, (check, what) in _FIELDS.items():
        if key not in data:
            raise BootDataError("%s: the FMU's boot data has no %r (%s)" % (origin, key, what))
        if not check(data[key]):
            raise BootDataError("%s: %r of the FMU's boot data must be %s, not %r"
                                % (origin, key, what, data[key]))
    return data


def read_boot_data(resources: str) -> dict[str, Any]:
    """The boot data of the FMU whose ``resources/`` folder is ``resources`` (:data:`DATA_FILE`,
    written by the build; JSON, checked by :func:`validate_boot_data`).

    Raises
    ------
    BootDataError
        If the file cannot be read, is not JSON, or a value has the wrong type.
    """
    path = os.path.join(resources, DATA_FILE)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise BootDataError("%s: the FMU's boot data cannot be read (%s); rebuild the FMU "
                            "(orchestrate build)" % (path, exc.strerror or exc)) from None
    try:
        data = json.loads(raw.decode("utf-8"))
    except ValueError as exc:
        raise BootDataError("%s: the FMU's boot data is not JSON (%s); rebuild the FMU "
                            "(orchestrate build)" % (path, exc)) from None
    return validate_boot_data(data, path)


def source_files(root: str) -> list[tuple[str, bytes]]:
    """``(relative POSIX path, content)`` of the Python sources of a package folder (every
    ``*.py`` below it, ``__pycache__`` left out) or of one module file (its file name);
    ``[]`` where nothing is readable."""
    if os.path.isfile(root):
        try:
            with open(root, "rb") as f:
                return [(os.path.basename(root), f.read())]
        except OSError:
            return []
    out: list[tuple[str, bytes]] = []
    for folder, dirs, names in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(names):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                try:
                    with open(path, "rb") as f:
                        out.append((os.path.relpath(path, root).replace(os.sep, "/"), f.read()))
                except OSError:
                    pass
    return out


def tree_sha256(files: Iterable[tuple[str, bytes]]) -> str:
    """SHA-256 of a module's sources: over the ``(relative path, content)`` pairs sorted by
    path, each as ``len:path``, ``len:content`` (Windows line ends read as ``\\n``)."""
    import hashlib

    digest = hashlib.sha256()
    for rel, data in sorted(files):
        name = rel.encode()
        data = data.replace(b"\r\n", b"\n")
        digest.update(b"%d:%s%d:" % (len(name), name, len(data)))
        digest.update(data)
    return digest.hexdigest()


def unsafe_folder(path: str) -> str | None:
    """Why ``path`` is not a private folder, or ``None`` if it and every folder above it (of
    the path as given and of its real path) exist and are owned by root or the current user
    and writable by nobody else (sudo's rule; the native loader applies it to ``libpython``).

    The same rule as :func:`maglev_shaft._jit.unsafe_folder` (a test compares them): the boot
    module applies it before any bundled package may be imported.
    """
    getuid = getattr(os, "getuid", None)
    if getuid is None:
        return "this system has no POSIX file owners"
    uid = getuid()
    for start in dict.fromkeys((os.path.abspath(path), os.path.realpath(path))):
        folder = start
        while True:
            try:
                st = os.stat(folder)
            except OSError as exc:
                return "%s cannot be checked (%s)" % (folder, exc.strerror or exc)
            if st.st_uid not in (0, uid):
                return "%s is owned by another user (uid %d)" % (folder, st.st_uid)
            if st.st_mode & 0o022:
                return "%s is writable by others (mode %o)" % (folder, st.st_mode & 0o7777)
            parent = os.path.dirname(folder)
            if parent == folder:
                break
            folder = parent
    return None


def _loaded_fingerprint(module: Any) -> tuple[str | None, str]:
    """(sha256 or None, origin) of a module the process has already imported."""
    tag = getattr(module, _TAG, None)
    if isinstance(tag, dict) and tag.get("sha256"):
        return str(tag["sha256"]), str(tag.get("origin"))   # recorded at its import: files may be gone
    paths = list(getattr(module, "__path__", None) or ())
    root = paths[0] if paths else getattr(module, "__file__", None)
    if not root:
        return None, "%r, which has no source files" % (module,)
    files = source_files(root)
    if not files:
        return None, "%s, whose files no longer exist" % root
    return tree_sha256(files), root


def bundle_problem(here: str, model: str, bundle: dict[str, str]) -> str | None:
    """Why the FMU ``model`` (resources/ folder ``here``) must not start in this process (a
    module of its ``bundle``, ``{name: sha256}``, collides), or ``None``.

    For each name the process has already imported it compares that module's fingerprint with
    the bundled one: the one its importing FMU recorded on the module (``__maglev_bundle__``,
    so it holds also after that FMU's extraction folder was deleted), else :func:`tree_sha256`
    of the files at its ``__path__`` (a checkout the host process imported).  Then it imports
    the bundled modules not yet loaded from ``here`` (first on ``sys.path``), checks them the
    same way, and records its fingerprint on each.  A shared package gets this FMU's copy at
    the end of its ``__path__``: its submodules imported later are then found also after the
    first FMU's extraction folder was deleted (``simulate_fmu`` deletes it), and they are the
    same bytes.
    """
    def check(name: str) -> str | None:
        module = sys.modules.get(name)
        if module is None:
            return None
        loaded, origin = _loaded_fingerprint(module)
        if origin == here or origin.startswith(here + os.sep):
            origin = "FMU %s (%s)" % (model, here)
        if loaded == bundle[name]:
            if getattr(module, _TAG, None) is None:
                try:
                    setattr(module, _TAG, {"sha256": loaded, "origin": origin})
                except (AttributeError, TypeError):
                    pass
            # shared: submodules not imported yet are found in our (identical) copy too, e.g.
            # after simulate_fmu deleted the first FMU's folder
            paths = getattr(module, "__path__", None)
            mine = os.path.join(here, name)
            if paths is not None and mine not in paths and os.path.isdir(mine):
                try:
                    paths.append(mine)
                except (AttributeError, TypeError):
                    pass
            return None
        theirs = ("sha256 %s, from %s" % (loaded[:16], origin) if loaded
                  else "from %s: its content cannot be checked" % origin)
        return ("FMU %s cannot start in this process: its bundled Python module %s (sha256 %s, "
                "in %s) differs from the %s this process has already imported (%s). A Python "
                "process holds one module per name, so this FMU would run the other copy's "
                "code. Use FMUs built from one checkout together (orchestrate build), or run "
                "FMUs of different builds in separate processes." % (
                    model, name, bundle[name][:16], here, name, theirs))

    names = sorted(bundle)
    for name in names:                  # what others imported before this FMU: nothing run yet
        problem = check(name)
        if problem:
            return problem
    import importlib

    for name in names:                  # ours, imported from here (first on sys.path) and tagged
        if name not in sys.modules:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 - the slave's import below reports it
                continue
        problem = check(name)
        if problem:
            return problem
    return None


def embedded() -> bool:
    """True if the interpreter was started without a command line (by a C host)."""
    return not getattr(sys, "orig_argv", None)


def promote_libpython(here: str, bridge_file: str) -> None:
    """Promote the mapped libpython to the global scope, for PythonFMU's own binary only.

    ``here`` is the FMU's resources/ folder, ``bridge_file`` the file name of its bridge
    (binaries/<platform>/).  sys.setdlopenflags sets the flags of the whole interpreter: an
    extension module another thread imports meanwhile (a second FMU instantiated at the same
    moment) is dlopen()ed with RTLD_NOLOAD and fails ("ImportError: unknown dlopen() error").
    Where this FMU's bridge is mapped, our native loader made the runtime global before it
    loaded the bridge (it refuses to otherwise), so nothing is done and no flag changes.
    """
    if not sys.platform.startswith("linux"):
        return
    import importlib.machinery as machinery

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            mapped = {parts[5].strip() for parts in (line.split(None, 5) for line in maps)
                      if len(parts) == 6}
    except OSError:
        return
    binaries = os.path.realpath(os.path.join(here, os.pardir, "binaries"))
    if any(os.path.basename(path) == bridge_file and
           os.path.dirname(os.path.dirname(path)) == binaries for path in mapped):
        return
    libs = sorted(path for path in mapped if "/libpython3" in path)
    saved = sys.getdlopenflags()
    sys.setdlopenflags(os.RTLD_NOW | os.RTLD_GLOBAL | os.RTLD_NOLOAD)
    try:
        for lib in libs:
            loader = machinery.ExtensionFileLoader("_libpython_global", lib)
            try:
                loader.create_module(machinery.ModuleSpec("_libpython_global", loader, origin=lib))
            except ImportError:
                pass  # expected: libpython is no extension module; the dlopen did its work
    finally:
        sys.setdlopenflags(saved)


def set_path(here: str, build_python: tuple[int, int], site_dirs: Iterable[str]) -> None:
    """This FMU's ``here`` (resources/) first on ``sys.path``, its bundled site-packages/
    before the interpreter's own packages, and ``site_dirs`` recorded by the build (only for
    the Python version ``build_python``, where they exist and are safe) last."""
    while here in sys.path:        # first, also where another FMU's folder went before it
        sys.path.remove(here)
    sys.path.insert(0, here)
    bundled = os.path.join(here, "site-packages")      # orchestrate build --portable
    if os.path.isdir(bundled) and bundled not in sys.path:
        at = next((i for i, p in enumerate(sys.path)
                   if p.endswith(("site-packages", "dist-packages")) and p != bundled), len(sys.path))
        sys.path.insert(at, bundled)
    if tuple(sys.version_info[:2]) != tuple(build_python):
        return
    for folder in site_dirs:     # orchestrate build --build-site-packages (docs/importing.md)
        if folder not in sys.path and os.path.isdir(folder) and unsafe_folder(folder) is None:
            sys.path.append(folder)


def use_own_kernels(here: str, cache_folder: str) -> None:
    """Let the compiled kernels load from this FMU's own shipped cache (resources/<cache_folder>):
    maglev_shaft._jit searches only the folders the FMUs register, never sys.path."""
    try:
        import importlib

        jit = importlib.import_module("maglev_shaft._jit")
        jit.register_cache_root(os.path.join(here, cache_folder))
    except Exception:  # noqa: BLE001 - the slave's import below reports a broken package
        pass


def _pin_namespace(namespace: dict[str, Any]) -> None:
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))


def _owned_by_pythonfmu() -> bool:
    if not embedded():
        return False
    import signal

    try:
        old = signal.set_wakeup_fd(-1)
    except ValueError:
        return True  # not the interpreter's main thread: PythonFMU's worker started it
    if old != -1:
        signal.set_wakeup_fd(old)
    return False


def _keep_uarray_functions() -> None:
    """Keep scipy's uarray multimethods out of the last garbage collection."""
    import ctypes
    import gc

    for obj in gc.get_objects():
        if type(obj).__name__ == "_Function" and type(obj).__module__ == "uarray":
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _install_exit_guard(namespace: dict[str, Any]) -> None:
    if namespace.get("_EXIT_GUARD_INSTALLED") or not _owned_by_pythonfmu():
        return
    import atexit

    atexit.register(_keep_uarray_functions)  # runs first in PythonFMU's Py_Finalize
    namespace["_EXIT_GUARD_INSTALLED"] = True


def why_not(exc: BaseException, model: str, build_python: tuple[int, int]) -> str:
    """One paragraph for the user: what failed to import and what to install."""
    version = "%d.%d" % tuple(sys.version_info[:2])
    text = "FMU %s cannot start in Python %s (%s): %s: %s." % (
        model, version, sys.executable or "embedded", type(exc).__name__, exc)
    if tuple(sys.version_info[:2]) != tuple(build_python):
        text += " It was built for Python %d.%d: run it with that runtime." % tuple(build_python)
    missing = getattr(exc, "name", None)
    if isinstance(exc, ImportError) and missing:
        top = missing.split(".")[0]
        text += (" Install %s into that interpreter (python -m pip install %s), or use an FMU "
                 "built with 'orchestrate build --portable', which carries its packages." % (top, top))
    return text


def stand_in(name: str, message: str) -> type:
    """A slave class named ``name`` that reports ``message`` and does nothing else."""
    from pythonfmu import Fmi2Slave
    from pythonfmu.enums import Fmi2Status

    printed: list[bool] = []

    def report(slave: Any) -> None:
        slave.log(message, Fmi2Status.error)
        if not printed:               # PythonFMU's own binary forwards no log without debug logging
            printed.append(True)
            try:
                sys.stderr.write(message + "\n")
                sys.stderr.flush()
            except Exception:  # noqa: BLE001 - no stderr in this host
                pass

    class StandIn(Fmi2Slave):
        def __init__(self, **kwargs: Any) -> None:
            if kwargs.pop("fmi_error_status", False):
                raise RuntimeError(message)   # our native wrapper logs it with status error
            super().__init__(**kwargs)
            report(self)

        def setup_experiment(self, *args: Any) -> None:
            report(self)

        def enter_initialization_mode(self) -> None:
            report(self)

        def exit_initialization_mode(self) -> None:
            report(self)

        def do_step(self, current_time: float, step_size: float) -> bool:
            report(self)
            return False

    StandIn.__name__ = StandIn.__qualname__ = name
    StandIn.__doc__ = message
    return StandIn


def boot(namespace: dict[str, Any], module_file: str) -> tuple[str, type]:
    """Boot the FMU whose entry module (this file, in its resources/) is ``module_file`` with
    the namespace ``namespace``: everything the module docstring lists; the slave class ends
    up in ``namespace`` under its own name and as ``FMU_SLAVE_CLASS`` (read by the project's
    native FMI wrapper).  Returns the class's name and the class.

    Raises
    ------
    BootDataError
        If the FMU's boot data (:data:`DATA_FILE`) is missing or malformed.
    """
    here = os.path.dirname(os.path.abspath(module_file))
    data = read_boot_data(here)
    build_python = (int(data["build_python"][0]), int(data["build_python"][1]))
    model, slave_class = str(data["model"]), str(data["slave_class"])
    if embedded():
        promote_libpython(here, data["bridge_file"])
    set_path(here, build_python, data["site_dirs"])
    collision = bundle_problem(here, model, data["bundle"])
    if collision:
        cls = stand_in(slave_class, collision)
        while here in sys.path:        # our copies must not shadow a later FMU's
            sys.path.remove(here)
    else:
        use_own_kernels(here, data["cache_folder"])
        try:
            import importlib

            module = importlib.import_module(data["slave_module"])
            if not hasattr(module, slave_class):     # as "from <module> import <class>" says
                raise ImportError("cannot import name %r from %r (%s)" % (
                    slave_class, module.__name__, getattr(module, "__file__", None) or "unknown location"),
                    name=module.__name__, path=getattr(module, "__file__", None))
            cls = getattr(module, slave_class)
        except Exception as exc:  # noqa: BLE001 - any failure must reach the user
            cls = stand_in(slave_class, why_not(exc, model, build_python))
    namespace[slave_class] = cls          # the slave class PythonFMU looks for
    namespace["FMU_SLAVE_CLASS"] = cls    # read by the project's native FMI wrapper
    _install_exit_guard(namespace)
    return slave_class, cls


def entry_folder(namespace: dict[str, Any], code_file: str) -> str:
    """The resources/ folder of the FMU whose entry module runs now, with globals ``namespace``
    from the file ``code_file`` (the ``co_filename`` of the running code).

    Imported, the code's file is this module's own (its ``__file__``).  Executed again by
    PythonFMU 0.7's class search (``findClass`` in PySlaveInstance.cpp: ``Py_CompileString``
    of the file's text under the module's *name*, evaluated in the namespace of
    ``sys.modules[name]``), the code has no path, and the namespace may be another FMU's: the
    same entry module name is shared by all copies of one build (two extractions of an FMU, an
    FMU and its FMI 3.0 twin), and the first copy's folder may be gone (``simulate_fmu``
    deletes it).  PythonFMU has just put the FMU's resources/ first on ``sys.path``, so that
    folder is taken where it holds this module's file; otherwise the namespace's own.
    """
    if os.path.isabs(code_file):
        return os.path.dirname(code_file)
    name = str(namespace.get("__name__") or "")
    first = sys.path[0] if sys.path else None
    if isinstance(first, str) and name and os.path.isfile(os.path.join(first, name + ".py")):
        return os.path.abspath(first)
    return os.path.dirname(os.path.abspath(str(namespace.get("__file__") or "")))


def run_entry(namespace: dict[str, Any], code_file: str) -> tuple[str, type]:
    """Boot as the FMU's entry module (:func:`boot` in :func:`entry_folder`).  Executed again
    by PythonFMU's class search, nothing may raise there (PythonFMU 0.7's binary then crashes
    the host): a failure gives the stand-in slave under the class name the first run bound."""
    _pin_namespace(namespace)       # before anything can fail (PythonFMU 0.7 releases one)
    here = entry_folder(namespace, code_file)
    first = namespace.get("FMU_SLAVE_CLASS")
    if first is None:           # the import: an error here is the import's error
        return boot(namespace, os.path.join(here, os.path.basename(str(namespace["__file__"]))))
    try:
        return boot(namespace, os.path.join(here, str(namespace["__name__"]) + ".py"))
    except Exception as exc:  # noqa: BLE001 - must reach the user as the FMU's error
        name = str(getattr(first, "__name__", "Slave"))
        cls = stand_in(name, "FMU cannot start: %s: %s" % (type(exc).__name__, exc))
        namespace[name] = namespace["FMU_SLAVE_CLASS"] = cls
        return name, cls


if not __package__:     # the FMU's entry module (a top-level module in its resources/)
    # PythonFMU's binary imports this module, then executes this file's text again with the
    # module's namespace as globals and a fresh dict as locals, and takes the slave class from
    # the names that run binds in the latter: bind the class's name there, and no other name
    # to it (at an import, locals() is globals())
    locals().update([run_entry(globals(), sys._getframe(0).f_code.co_filename)])
