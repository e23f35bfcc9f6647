"""Optional compilation of the hot-path kernels with numba, and where the machine code is kept.

:func:`njit` compiles a function with ``numba.njit`` (no fast-math, so the results are the
IEEE results of the written operation order).  Without numba, or with the environment
variable ``MAGLEV_JIT=0``, it returns the function unchanged: the kernels then run as plain
Python (correct, slower).  Either way the undecorated function stays reachable as
``kernel.py_func`` (used by the tests).

Machine code (numba's cache) is found and kept by content, not by path or time stamp, so that
an FMU extracted to a fresh temporary folder, or whose folder the host has already deleted,
starts without compiling:

* every function of our packages (``maglev_*``) gets a :class:`MaglevCacheLocator` (also
  registered at the front of numba's locator list): its source stamp is the
  :func:`content_key` of the packages (SHA-256 of the sources, computed when the package is
  imported), so it needs no source file at compile time;
* code is loaded first from the caches shipped inside the FMUs loaded in this process,
  ``<resources>/`` :data:`CACHE_FOLDER` ``/<key>/<module>/`` (built by ``orchestrate build``
  for the portable CPU target ``NUMBA_CPU_NAME=generic``): each FMU's boot module registers
  its own folder (:func:`register_cache_root`); no other folder is searched (not ``sys.path``,
  not the current directory);
* what they do not hold (another CPU setting or numba version, a signature the build did not
  exercise) comes from, or is compiled once into, the per-user cache
  :func:`user_cache_root` ``/<key>/<module>/``, never a folder next to the sources.  A kernel
  cache is executable content (numba unpickles its index before anything else), so that
  folder is used only if it and every folder above it are owned by the user or root and
  writable by nobody else (:func:`unsafe_folder`, the rule the native loader applies to
  ``libpython``), and only if every file in it is listed with its SHA-256 in the folder's
  :data:`MANIFEST`, written by us when the files were made and checked before numba reads a
  byte (:class:`_PrivateFolder`); numba's files are unpickled from the bytes that were checked.
  Where the folder fails a check, or cannot be written, the kernels are compiled in memory
  only and one warning says why.

``NUMBA_CPU_NAME=generic`` is set (in ``os.environ``, for the whole process, as numba reads
it at each compilation) when this module imports numba first and the user has not set it;
if numba was imported before with another CPU setting, the shipped code does not match and
the per-user fallback is used.  :func:`cache_stats` counts loads and compilations.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
import pickle
import sys
from pathlib import Path
from typing import Any, Callable, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["CACHE_FOLDER", "ENTRY_SIGNATURE", "EntryPoint", "JIT_ENABLED", "MANIFEST", "cache_stats", "content_key",
           "entry_point", "file_sha256", "loaded_cache_files", "njit", "register_cache_root", "shipped_cache_roots",
           "unsafe_folder", "user_cache_root"]

log = logging.getLogger(__name__)

#: folder of the shipped cache inside an FMU's ``resources/``
CACHE_FOLDER = "maglev_numba_cache"
#: environment variable that overrides :func:`user_cache_root`
CACHE_DIR_ENV = "MAGLEV_NUMBA_CACHE_DIR"
#: file of a per-user cache folder: ``{"sha256": {file name: hex digest}}`` (JSON, never a pickle)
MANIFEST = "manifest.json"
#: lock file of a per-user cache folder (shared while reading, exclusive while writing)
_LOCK = ".manifest.lock"
#: the package every kernel module may call into: part of every content key
_BASE_PACKAGE = "maglev_shaft"

#: SHA-256 of each ``maglev_*`` package's sources, recorded when it is first seen
_PACKAGE_DIGESTS: dict[str, str] = {}
#: cache roots registered explicitly (the folder holding this package, see the bottom)
_REGISTERED_ROOTS: list[str] = []
_STATS = {"shipped_hits": 0, "user_hits": 0, "compiled": 0, "not_saved": 0}
_WARNED: list[str] = []
#: ``<key>/<module>/<file>`` of the cache files loaded since import (:func:`loaded_cache_files`)
_LOADED_FILES: set[str] = set()

if os.environ.get("MAGLEV_JIT", "1").strip() == "0":
    _numba = None
else:
    if "numba" not in sys.modules and not os.environ.get("NUMBA_CPU_NAME"):
        os.environ["NUMBA_CPU_NAME"] = "generic"      # the target of the shipped caches
    try:
        import numba as _numba
    except ImportError:   # pragma: no cover - exercised without numba
        _numba = None

#: Whether the kernels are compiled (numba importable and not disabled).
JIT_ENABLED: bool = _numba is not None


def _package_digest(package: str) -> str | None:
    """SHA-256 of the file names and bytes of the package's ``*.py`` files (memoized)."""
    if package in _PACKAGE_DIGESTS:
        return _PACKAGE_DIGESTS[package]
    mod = sys.modules.get(package)
    paths = list(getattr(mod, "__path__", []) or [])
    if not paths or not os.path.isdir(paths[0]):
        return None
    h = hashlib.sha256()
    for f in sorted(Path(paths[0]).glob("*.py")):
        h.update(f.name.encode())
        h.update(hashlib.sha256(f.read_bytes()).digest())
    _PACKAGE_DIGESTS[package] = h.hexdigest()
    return _PACKAGE_DIGESTS[package]


def content_key(module: str) -> str | None:
    """Content key of the compiled code of functions defined in ``module`` (``maglev_*``).

    SHA-256 over the source digests of :data:`_BASE_PACKAGE` and of the module's own
    package (kernels are compiled together with the ``maglev_shaft`` kernels they call), in
    hex; ``None`` if a digest is unknown and the sources cannot be read.
    """
    package = module.split(".", 1)[0]
    parts = [_package_digest(_BASE_PACKAGE)]
    if package != _BASE_PACKAGE:
        parts.append(_package_digest(package))
    known = [p for p in parts if p is not None]
    if len(known) != len(parts):
        return None
    return hashlib.sha256("/".join(known).encode()).hexdigest()


def user_cache_root() -> Path:
    """Per-user cache of compiled kernels: ``$MAGLEV_NUMBA_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/maglev-shaft-fmi/numba``, else ``~/.cache/maglev-shaft-fmi/numba``."""
    explicit = os.environ.get(CACHE_DIR_ENV)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "maglev-shaft-fmi" / "numba"


def register_cache_root(path: str | os.PathLike[str]) -> None:
    """Search ``path`` (a folder like ``<resources>/maglev_numba_cache``) for shipped code too."""
    p = os.fspath(path)
    if p not in _REGISTERED_ROOTS:
        _REGISTERED_ROOTS.append(p)


def shipped_cache_roots() -> list[str]:
    """The registered shipped cache folders that exist (each FMU's boot module registers its
    own ``resources/`` :data:`CACHE_FOLDER`); nothing else is searched."""
    return [root for root in _REGISTERED_ROOTS if os.path.isdir(root)]


def unsafe_folder(path: str) -> str | None:
    """Why ``path`` is not a private folder, or ``None`` if it and every folder above it (of
    the path as given and of its real path) exist and are owned by root or the current user
    and writable by nobody else (sudo's rule; the native loader applies it to ``libpython``).

    Standard library only.  The FMU's boot module applies the same rule to the folders a build
    recorded with its own copy (:func:`orchestrator.fmu_build.fmu_boot.unsafe_folder`, which a test
    compares with this one): it runs before any bundled package may be imported.
    """
    import os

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


def file_sha256(data: bytes) -> str:
    """Hex SHA-256 of a cache file's bytes (the digests of :data:`MANIFEST`)."""
    return hashlib.sha256(data).hexdigest()


def cache_stats() -> dict[str, int]:
    """Counters since import: overloads loaded from a shipped cache (``shipped_hits``) and from
    the per-user cache (``user_hits``), compiled (``compiled``), compiled but not saved."""
    return dict(_STATS)


def loaded_cache_files() -> list[str]:
    """``<key>/<module>/<file>`` of every index and data file an overload was loaded from since
    import (the build ships only those: kernels called from Python, not their inlined callees)."""
    return sorted(_LOADED_FILES)


def _warn_once(what: str, message: str, *args: Any) -> None:
    if what not in _WARNED:
        _WARNED.append(what)
        log.warning(message, *args)


class _Refused(Exception):
    """A per-user cache folder that must not be read (not private, or not as recorded)."""


def _not_cached(why: str) -> None:
    _warn_once("save", "compiled kernels are not cached (%s); they are compiled in memory; set %s "
               "to a private folder", why, CACHE_DIR_ENV)


#: per-user folders found as recorded in this process: {folder: (inode, manifest digest)}
_CHECKED: dict[str, tuple[int, str]] = {}


class _PrivateFolder:
    """A per-user cache folder ``<root>/<key>/<module>/`` and its :data:`MANIFEST`.

    :meth:`reading` and :meth:`writing` hold the folder's lock (shared, exclusive) and check
    it first: private (:func:`unsafe_folder`), and every file in it listed in the manifest
    with the SHA-256 of its bytes (numba's temporary ``*.tmp.*`` files and the lock aside).
    :meth:`read` returns a file's bytes only if they have the recorded digest; a save records
    the digest of every file numba wrote.  The whole folder is hashed once per process (and
    again when its manifest changes); a file that is read is hashed each time.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self._digests: dict[str, str] = {}

    def _manifest(self) -> tuple[dict[str, str], bytes]:
        try:
            with open(os.path.join(self.path, MANIFEST), "rb") as f:
                raw = f.read()
        except FileNotFoundError:
            return {}, b""
        try:
            listed = json.loads(raw)["sha256"]
        except (ValueError, KeyError, TypeError) as exc:
            raise _Refused(f"{self.path}: {MANIFEST} is not readable ({exc})") from None
        if not isinstance(listed, dict):
            raise _Refused(f"{self.path}: {MANIFEST} is not readable")
        return {str(k): str(v) for k, v in listed.items()}, raw

    @staticmethod
    def _own(name: str) -> bool:
        return name in (MANIFEST, _LOCK) or ".tmp." in name

    def _check(self) -> None:
        why = unsafe_folder(self.path)
        if why:
            raise _Refused(why)
        self._digests, raw = self._manifest()
        stamp = (os.stat(self.path).st_ino, file_sha256(raw))
        if _CHECKED.get(self.path) == stamp:
            return
        for name in sorted(os.listdir(self.path)):
            if self._own(name):
                continue
            if name not in self._digests:
                raise _Refused(f"{self.path}: {name} is not listed in {MANIFEST}")
            with open(os.path.join(self.path, name), "rb") as f:
                if file_sha256(f.read()) != self._digests[name]:
                    raise _Refused(f"{self.path}: {name} differs from its digest in {MANIFEST}")
        _CHECKED[self.path] = stamp

    @contextlib.contextmanager
    def _locked(self, exclusive: bool) -> Any:
        import fcntl

        fd = os.open(os.path.join(self.path, _LOCK), os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
            yield
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def reading(self) -> Any:
        """The folder, locked for reading and checked (``_Refused`` otherwise)."""
        why = unsafe_folder(self.path)
        if why:
            raise _Refused(why)
        with self._locked(exclusive=False):
            self._check()
            yield self

    @contextlib.contextmanager
    def writing(self) -> Any:
        """The folder, locked for writing and checked; afterwards the manifest lists the digest
        of every file in it (those numba just wrote included)."""
        why = unsafe_folder(self.path)
        if why:
            raise _Refused(why)
        with self._locked(exclusive=True):
            self._check()
            try:
                yield self
            finally:          # also after a failed save: list what numba left, as written
                self._record()

    def _record(self) -> None:
        digests = {}
        for name in sorted(os.listdir(self.path)):
            if not self._own(name):
                with open(os.path.join(self.path, name), "rb") as f:
                    digests[name] = file_sha256(f.read())
        raw = (json.dumps({"sha256": digests}, indent=1, sort_keys=True) + "\n").encode()
        tmp = os.path.join(self.path, f"{MANIFEST}.tmp.{os.getpid()}")
        with open(tmp, "wb") as f:
            f.write(raw)
        os.replace(tmp, os.path.join(self.path, MANIFEST))
        self._digests = digests
        _CHECKED[self.path] = (os.stat(self.path).st_ino, file_sha256(raw))

    def read(self, name: str) -> bytes | None:
        """The bytes of file ``name`` if they have the recorded digest; ``None`` if it does not
        exist.  ``_Refused`` for a file not listed or changed."""
        try:
            with open(os.path.join(self.path, name), "rb") as f:
                raw = f.read()
        except FileNotFoundError:
            return None
        if self._digests.get(name) != file_sha256(raw):
            raise _Refused(f"{self.path}: {name} differs from its digest in {MANIFEST}")
        return raw


if _numba is not None:
    from numba.core import caching as _caching

    class MaglevCacheLocator(_caching._CacheLocator):
        """Locator of numba's cache for functions of the ``maglev_*`` packages (module docstring).

        Keyed by :func:`content_key` (no source file, path or time stamp needed); saves go to
        ``user_cache_root()/<key>/<module>``.
        """

        def __init__(self, py_func: Callable[..., Any], key: str, module: str) -> None:
            self._py_file = py_func.__code__.co_filename      # for numba's warnings
            self._lineno = py_func.__code__.co_firstlineno
            self._key = key
            self._module = module
            self._subpath = os.path.join(key[:32], module)

        @property
        def subpath(self) -> str:
            """``<key>/<module>``, below a shipped or the per-user cache root."""
            return self._subpath

        def get_cache_path(self) -> str:
            return str(user_cache_root() / self._subpath)

        def ensure_cache_path(self) -> None:
            """Create the per-user folder (mode 0700 where missing); ``OSError`` if it is not
            private (:func:`unsafe_folder`)."""
            path = self.get_cache_path()
            missing: list[str] = []
            folder = os.path.abspath(path)
            while not os.path.isdir(folder) and os.path.dirname(folder) != folder:
                missing.append(folder)
                folder = os.path.dirname(folder)
            for folder in reversed(missing):
                os.mkdir(folder, 0o700)
            why = unsafe_folder(path)
            if why:
                raise OSError(why)

        def get_source_stamp(self) -> str:
            return self._key

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Callable[..., Any], py_file: str) -> "MaglevCacheLocator | None":
            module = getattr(py_func, "__module__", None) or ""
            if not module.startswith("maglev_"):
                return None
            key = content_key(module)
            if key is None:
                return None
            return cls(py_func, key, module)

    class _LayeredCacheFile(_caching.IndexDataCacheFile):
        """numba's index/data files, read from the shipped caches first, then from the checked
        per-user folder (:class:`_PrivateFolder`), written per user."""

        def __init__(self, locator: MaglevCacheLocator, filename_base: str) -> None:
            super().__init__(locator.get_cache_path(), filename_base, locator.get_source_stamp())
            self._locator = locator
            self._filename_base = filename_base

        def load(self, key: Any) -> Any:
            for root in shipped_cache_roots():
                folder = os.path.join(root, self._locator.subpath)
                if not os.path.isdir(folder):
                    continue
                shipped = _caching.IndexDataCacheFile(folder, self._filename_base, self._source_stamp)
                data = shipped.load(key)
                if data is not None:
                    _STATS["shipped_hits"] += 1
                    self._note_loaded(shipped, key)
                    return data
            self._follow_user_root()
            if not os.path.isdir(self._cache_path):
                return None
            try:
                with _PrivateFolder(self._cache_path).reading() as private:
                    self._private = private
                    try:
                        data = super().load(key)
                        if data is not None:
                            self._note_loaded(self, key)
                    finally:
                        self._private = None
            except (OSError, _Refused) as exc:
                _not_cached(str(exc))
                return None
            if data is not None:
                _STATS["user_hits"] += 1
            return data

        def _note_loaded(self, cache_file: Any, key: Any) -> None:
            data_name = cache_file._load_index().get(key)
            for name in (self._index_name, data_name):
                if name:
                    _LOADED_FILES.add(f"{self._locator.subpath}/{name}".replace(os.sep, "/"))

        # numba reads the per-user files only through these two, and only inside load/save:
        # each gets the bytes that were checked against the manifest
        _private: "_PrivateFolder | None" = None

        def _load_index(self) -> dict:
            if self._private is None:
                return {}
            raw = self._private.read(self._index_name)
            if raw is None:
                return {}
            stream = io.BytesIO(raw)
            if pickle.load(stream) != self._version:
                return {}
            stamp, overloads = pickle.loads(stream.read())
            return overloads if stamp == self._source_stamp else {}

        def _load_data(self, name: str) -> Any:
            raw = self._private.read(name) if self._private is not None else None
            if raw is None:
                raise FileNotFoundError(name)
            return pickle.loads(raw)

        def save(self, key: Any, data: Any) -> None:
            self._follow_user_root()
            with _PrivateFolder(self._cache_path).writing() as private:
                self._private = private
                try:
                    super().save(key, data)
                finally:
                    self._private = None

        def _follow_user_root(self) -> None:
            self._cache_path = self._locator.get_cache_path()
            self._index_path = os.path.join(self._cache_path, self._index_name)

    class _MaglevCacheImpl(_caching.CompileResultCacheImpl):
        """numba's serialization of compile results, without the type annotation text: it
        is only for ``inspect_types`` and holds memory addresses and the source path, which
        would make the shipped cache differ from build to build."""

        def reduce(self, cres: Any) -> tuple[Any, ...]:
            data = tuple(super().reduce(cres))
            # numba 0.59-0.68: (library, fndesc, environment, signature, objectmode, lifted,
            # type annotation text, ...); leave any other layout as numba wrote it
            if len(data) > 7 and isinstance(data[6], str):
                return data[:6] + ("(type annotation not cached)",) + data[7:]
            return data

    class MaglevFunctionCache(_caching.FunctionCache):
        """numba's function cache with :class:`_LayeredCacheFile`; a save that fails (per-user
        folder not writable) logs one warning and leaves the code compiled in memory only."""

        _impl_class = _MaglevCacheImpl

        def __init__(self, py_func: Callable[..., Any]) -> None:
            super().__init__(py_func)
            locator = self._impl.locator
            if not isinstance(locator, MaglevCacheLocator):
                raise RuntimeError(f"{py_func!r} is not a function of a maglev_* package")
            self._cache_file = _LayeredCacheFile(locator, self._impl.filename_base)

        def _save_overload(self, sig: Any, data: Any) -> None:
            _STATS["compiled"] += 1
            try:
                super()._save_overload(sig, data)
            except (OSError, _Refused) as exc:
                _STATS["not_saved"] += 1
                _not_cached(f"{self._impl.locator.get_cache_path()}: {exc}")

    if MaglevCacheLocator not in _caching.CacheImpl._locator_classes:
        _caching.CacheImpl._locator_classes.insert(0, MaglevCacheLocator)


def _relative_file_name(fn: Callable[..., Any]) -> None:
    """Give ``fn``'s code the file name ``<package>/<file>.py`` instead of an absolute path.

    numba writes the source location of every ``raise`` in a kernel into the compiled code (for
    the error message), so with absolute paths the shipped cache would depend on where the
    sources lay when it was compiled: a checkout, an installed copy or an extraction folder.
    Tracebacks through a compiled function then show e.g. ``maglev_shaft/dynamics.py`` and the line.
    """
    path = fn.__code__.co_filename
    parts = path.replace(os.sep, "/").rsplit("/", 2)
    if len(parts) == 3 and parts[1].startswith("maglev_"):
        fn.__code__ = fn.__code__.replace(co_filename=f"{parts[1]}/{parts[2]}")


def njit(fn: F) -> F:
    """Compile ``fn`` in nopython mode when numba is available (see the module docstring)."""
    if _numba is None:
        fn.py_func = fn
        return fn
    _relative_file_name(fn)
    disp = _numba.njit(nogil=True)(fn)
    try:
        # what cache=True does, with our cache (a private attribute numba's stubs do not declare)
        disp._cache = MaglevFunctionCache(fn)  # pyright: ignore[reportAttributeAccessIssue]
    except Exception as exc:  # noqa: BLE001 - still correct, only slower to start
        _warn_once("cache", "compiled kernels are not cached (%s)", exc)
    return cast(F, disp)              # the dispatcher is called like the function it compiles


#: the C signature of an :func:`entry_point`: ``int64 entry(double t, double h, void **arrays,
#: int64 *sizes)`` (what the native FMI wrapper calls, docs/native_wrapper.md)
ENTRY_SIGNATURE = "int64(float64, float64, CPointer(voidptr), CPointer(int64))"


class EntryPoint:
    """A Python function of :data:`ENTRY_SIGNATURE` that is compiled into a C function (a numba
    ``cfunc``) when its :meth:`address` is first asked for, its machine code found and kept like
    that of :func:`njit` kernels (shipped caches first, then the checked per-user cache)."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        _relative_file_name(fn)
        self.py_func = fn
        self._cfunc: Any = None

    def address(self) -> int | None:
        """The C function's address; ``None`` where the kernels are not compiled (no numba, or
        ``MAGLEV_JIT=0``)."""
        if _numba is None:
            return None
        if self._cfunc is None:
            from numba.core import sigutils
            from numba.core.ccallback import CFunc

            cf = CFunc(self.py_func, sigutils.normalize_signature(ENTRY_SIGNATURE), locals={},
                       options={"nopython": True})
            try:
                cf._cache = MaglevFunctionCache(self.py_func)  # pyright: ignore[reportAttributeAccessIssue]
            except Exception as exc:  # noqa: BLE001 - still correct, only slower to start
                _warn_once("cache", "compiled kernels are not cached (%s)", exc)
            cf.compile()
            self._cfunc = cf
        return int(self._cfunc.address)


def entry_point(fn: Callable[..., Any]) -> EntryPoint:
    """Decorator: ``fn`` as an :class:`EntryPoint` (compiled on first use, see there)."""
    return EntryPoint(fn)


_package_digest(_BASE_PACKAGE)      # now, while the sources surely exist
