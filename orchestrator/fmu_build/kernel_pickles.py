"""What the pickles of a numba kernel cache would import, read without unpickling them.

numba's cache files are pickles: the index (``*.nbi``, two pickles one after the other: numba's
version, then the source stamp and the table of overloads) and one data file per overload
(``*.nbc``).  Unpickling runs whatever callables a pickle names, so a cache is executable
content.  :func:`pickle_globals` lists the globals (``GLOBAL`` and ``STACK_GLOBAL`` opcodes)
every pickle in a byte string names, with :mod:`pickletools` (nothing is unpickled), and
:func:`foreign_globals` those outside :data:`ALLOWED_GLOBALS`: what numba's own pickler
writes for a compiled function (its serialization helpers, its type objects, numpy's dtypes
and the few builtins they need).  ``orchestrate check`` reports the foreign ones of every
shipped file (:func:`scan_archive`); the build refuses a cache that has any
(:mod:`orchestrator.fmu_build.jitcache`).
"""
from __future__ import annotations

import io
import pickletools
import zipfile
from pathlib import Path
from typing import Iterable

__all__ = ["ALLOWED_GLOBALS", "KERNEL_SUFFIXES", "foreign_globals", "pickle_globals", "scan_archive", "scan_files"]

#: the file name endings of numba's cache files
KERNEL_SUFFIXES = (".nbi", ".nbc")

#: the globals a numba cache file may name: what numba's pickler writes for a compiled function
#: (its type objects, below ``numba.core.types.``, and the exact helpers listed), numpy's dtype
#: and array reconstruction, and plain builtin types.  Deliberately narrow: numba also has
#: helpers that unpickle nested bytes (``numba.core.serialize._numba_unpickle``), and
#: ``getattr`` would reach anything, so neither is listed.
ALLOWED_GLOBALS: tuple[str, ...] = (
    "numba.core.types.",
    "numba.core.environment._rebuild_env", "numba.core.funcdesc.PythonFunctionDescriptor",
    "numba.core.typing.templates.Signature",
    "numpy.dtype", "numpy.ndarray", "numpy.core.multiarray._reconstruct",
    "numpy._core.multiarray._reconstruct", "numpy.core.multiarray.scalar", "numpy._core.multiarray.scalar",
    "builtins.tuple", "builtins.list", "builtins.dict", "builtins.set", "builtins.frozenset",
    "builtins.int", "builtins.float", "builtins.complex", "builtins.bool", "builtins.str",
    "builtins.bytes", "builtins.bytearray", "builtins.slice", "builtins.range", "builtins.object",
    "copyreg._reconstructor",
)


def _allowed(name: str) -> bool:
    return any(name == entry or (entry.endswith(".") and name.startswith(entry)) for entry in ALLOWED_GLOBALS)


def pickle_globals(data: bytes) -> list[str]:
    """``module.name`` of every global the pickles in ``data`` (one or several, one after the
    other) name, in order; a ``STACK_GLOBAL`` whose operands are not plain strings gives
    ``"<computed global>"``.

    Raises
    ------
    ValueError
        If ``data`` is not a sequence of well-formed pickles.
    """
    found: list[str] = []
    stream = io.BytesIO(data)
    while stream.tell() < len(data):
        memo: dict[int, object] = {}
        stack: list[object] = []        # only what STACK_GLOBAL needs: the recent operands
        try:
            for op, arg, _pos in pickletools.genops(stream):
                name = op.name
                if name == "GLOBAL":
                    module, _, attr = str(arg).partition(" ")
                    found.append(f"{module}.{attr}")
                    stack.append(None)
                elif name == "STACK_GLOBAL":
                    attr, module = (stack.pop() if stack else None), (stack.pop() if stack else None)
                    found.append(f"{module}.{attr}" if isinstance(module, str) and isinstance(attr, str)
                                 else "<computed global>")
                    stack.append(None)
                elif name in ("SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE",
                              "SHORT_BINSTRING", "BINSTRING", "STRING"):
                    stack.append(arg)
                elif name == "MEMOIZE":
                    memo[len(memo)] = stack[-1] if stack else None
                elif name in ("PUT", "BINPUT", "LONG_BINPUT"):
                    memo[arg if isinstance(arg, int) else -1] = stack[-1] if stack else None
                elif name in ("GET", "BINGET", "LONG_BINGET"):
                    stack.append(memo.get(arg if isinstance(arg, int) else -1))
                elif name == "STOP":
                    break
                else:
                    stack.append(None)
                del stack[:-2]
        except Exception as exc:  # noqa: BLE001 - pickletools raises ValueError and others
            raise ValueError(f"not a well-formed pickle at byte {stream.tell()}: {exc}") from None
    return found


def foreign_globals(data: bytes) -> list[str]:
    """The globals of :func:`pickle_globals` outside :data:`ALLOWED_GLOBALS`, each once, sorted
    (``["<not a pickle: ...>"]`` for bytes that are not well-formed pickles)."""
    try:
        names = pickle_globals(data)
    except ValueError as exc:
        return [f"<not a pickle: {exc}>"]
    return sorted({n for n in names if not _allowed(n)})


def scan_files(files: Iterable[tuple[str, bytes]]) -> dict[str, list[str]]:
    """``{name: foreign globals}`` of the numba cache files among ``(name, bytes)`` (those with a
    :data:`KERNEL_SUFFIXES` ending), for the files that have any."""
    out: dict[str, list[str]] = {}
    for name, data in files:
        if name.endswith(KERNEL_SUFFIXES):
            bad = foreign_globals(data)
            if bad:
                out[name] = bad
    return out


def scan_archive(path: Path | str) -> dict[str, list[str]]:
    """:func:`scan_files` of every numba cache file in the archive at ``path`` (an FMU)."""
    with zipfile.ZipFile(path) as z:
        return scan_files((i.filename, z.read(i)) for i in z.infolist()
                          if i.filename.endswith(KERNEL_SUFFIXES))
