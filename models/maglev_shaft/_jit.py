"""Optional compilation of the hot-path kernels with numba.

:func:`njit` compiles a function with ``numba.njit`` (no fast-math, so the results are the
IEEE results of the written operation order) and caches the machine code next to the
source.  Without numba, or with the environment variable ``MAGLEV_JIT=0``, it returns the
function unchanged: the kernels then run as plain Python (correct, slower).  Either way the
undecorated function stays reachable as ``kernel.py_func`` (used by the tests).
"""
from __future__ import annotations

import os
from typing import Any, Callable, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["JIT_ENABLED", "njit"]

try:
    if os.environ.get("MAGLEV_JIT", "1").strip() == "0":
        raise ImportError("disabled by MAGLEV_JIT=0")
    import numba as _numba
except ImportError:       # pragma: no cover - exercised with MAGLEV_JIT=0
    _numba = None

#: Whether the kernels are compiled (numba importable and not disabled).
JIT_ENABLED: bool = _numba is not None


def njit(fn: F) -> F:
    """Compile ``fn`` in nopython mode when numba is available (see the module docstring)."""
    if _numba is None:
        fn.py_func = fn  # type: ignore[attr-defined]
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)  # type: ignore[no-any-return]
