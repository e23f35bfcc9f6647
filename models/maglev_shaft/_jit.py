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
* code is loaded first from the caches shipped inside FMUs, ``<resources>/``
  :data:`CACHE_FOLDER` ``/<key>/<module>/`` (built by ``orchestrate build`` for the portable
  CPU target ``NUMBA_CPU_NAME=generic``; every folder on ``sys.path`` and the one this
  package was imported from are searched, at the time of each load), then from the per-user
  cache :func:`user_cache_root` ``/<key>/<module>/``;
* what neither holds (another CPU setting or numba version, a signature the build did not
  exercise) is compiled once and saved in the per-user cache, never next to the sources;
  if that folder cannot be written, it is compiled without caching and one warning is logged.

``NUMBA_CPU_NAME=generic`` is set (in ``os.environ``, for the whole process, as numba reads
it at each compilation) when this module imports numba first and the user has not set it;
if numba was imported before with another CPU setting, the shipped code does not match and
the per-user fallback is used.  :func:`cache_stats` counts loads and compilations.
"""
from __future__ import annotations

import hashlib
import logging
import os
import sys
from pathlib import Path
from typing import Any, Callable, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["CACHE_FOLDER", "JIT_ENABLED", "cache_stats", "content_key", "loaded_cache_files", "njit",
           "register_cache_root", "shipped_cache_roots", "user_cache_root"]

log = logging.getLogger(__name__)

#: folder of the shipped cache inside an FMU's ``resources/``
CACHE_FOLDER = "maglev_numba_cache"
#: environment variable that overrides :func:`user_cache_root`
CACHE_DIR_ENV = "MAGLEV_NUMBA_CACHE_DIR"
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
    """Existing shipped cache folders: the registered ones, then ``<entry>/`` :data:`CACHE_FOLDER`
    for every ``sys.path`` entry (PythonFMU puts each FMU's ``resources`` there)."""
    seen: list[str] = []
    for root in [*_REGISTERED_ROOTS, *(os.path.join(p, CACHE_FOLDER) for p in sys.path if p)]:
        if root not in seen and os.path.isdir(root):
            seen.append(root)
    return seen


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
        """numba's index/data files, read from the shipped caches first, written per user."""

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
            try:
                data = super().load(key)
            except OSError:              # e.g. the per-user root lies below a file
                data = None
            if data is not None:
                _STATS["user_hits"] += 1
                self._note_loaded(self, key)
            return data

        def _note_loaded(self, cache_file: Any, key: Any) -> None:
            data_name = cache_file._load_index().get(key)
            for name in (self._index_name, data_name):
                if name:
                    _LOADED_FILES.add(f"{self._locator.subpath}/{name}".replace(os.sep, "/"))

        def save(self, key: Any, data: Any) -> None:
            self._follow_user_root()
            super().save(key, data)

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
            except OSError as exc:
                _STATS["not_saved"] += 1
                _warn_once("save", "compiled kernels are not cached (%s is not writable: %s); "
                           "set %s to a writable folder", self._impl.locator.get_cache_path(), exc,
                           CACHE_DIR_ENV)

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


_package_digest(_BASE_PACKAGE)      # now, while the sources surely exist
register_cache_root(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), CACHE_FOLDER))
