"""The master's inner loop in C (``orchestrator/csrc/drive.c``), for the steps where it may run.

:class:`~orchestrator.master.Master` runs its communication points here when every block it
reads or writes is a Real block of an FMI 2.0 instance, no connection or recorded variable goes
through a declared mapping, no test signal is given, no FMI call logger is set and the step has
no event (those steps, and everything else, take the Python loop).  The C loop makes the same
FMI calls in the same order on the same buffers (:class:`~orchestrator.fmi_access.Block`),
so both loops give the same bits; it costs the FMI calls and a few copies per step instead of
the Python interpreter's ~1 us per call (docs/native_wrapper.md, "the master's loop").

The C source is compiled with the system C compiler (``$CC``, ``cc`` or ``gcc``) once per
process, into a private temporary folder that is removed once the library is loaded.  Without
a compiler, or with ``MAGLEV_MASTER_LOOP=python`` in the environment, the master keeps its
Python loop (:func:`why_not`).
"""
from __future__ import annotations

import ctypes
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["NativeLoop", "library", "why_not"]

log = logging.getLogger(__name__)

SOURCE = Path(__file__).resolve().parent / "csrc" / "drive.c"
#: the environment variable that keeps the Python loop (value ``python``)
LOOP_ENV = "MAGLEV_MASTER_LOOP"

_LOCK = threading.Lock()
_STATE: dict[str, Any] = {}


class _Access(ctypes.Structure):
    _fields_ = [("fn", ctypes.c_void_p), ("c", ctypes.c_void_p), ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("buf", ctypes.c_void_p)]


class _Copy(ctypes.Structure):
    _fields_ = [("dst", ctypes.c_void_p), ("src", ctypes.c_void_p)]


class _Step(ctypes.Structure):
    _fields_ = [("fn", ctypes.c_void_p), ("c", ctypes.c_void_p)]


def _compile() -> tuple[ctypes.CDLL | None, str | None]:
    if os.environ.get(LOOP_ENV, "").strip().lower() == "python":
        return None, f"{LOOP_ENV}=python"
    cc = os.environ.get("CC")
    cc = shutil.which(cc) if cc else (shutil.which("cc") or shutil.which("gcc"))
    if cc is None or not SOURCE.is_file():
        return None, "no C compiler (cc) on PATH" if cc is None else f"{SOURCE} is missing"
    folder = tempfile.mkdtemp(prefix="maglev-drive-")            # mode 0700
    try:
        lib_path = os.path.join(folder, "drive.so")
        done = subprocess.run([cc, "-std=c11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-o", lib_path,
                               str(SOURCE)], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            return None, f"compiling {SOURCE.name} failed: {done.stderr.strip()[-500:]}"
        lib = ctypes.CDLL(lib_path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)                # the mapping stays
    fn = lib.maglev_drive
    fn.restype = ctypes.c_int
    p = ctypes.c_void_p
    fn.argtypes = [ctypes.c_long, ctypes.c_long, ctypes.c_double, p, ctypes.c_int, p, ctypes.c_int, p, ctypes.c_int,
                   p, ctypes.c_int, p, ctypes.c_int, p, ctypes.c_long, p, p, p, ctypes.c_int, p, p, p, p]
    return lib, None


def library() -> ctypes.CDLL | None:
    """The compiled loop (compiled at the first call of the process), or ``None`` (:func:`why_not`)."""
    with _LOCK:
        if "lib" not in _STATE:
            _STATE["lib"], _STATE["why"] = _compile()
            if _STATE["why"] is not None:
                log.info("the master's loop runs in Python: %s", _STATE["why"])
        return _STATE["lib"]


def why_not() -> str | None:
    """Why :func:`library` is ``None`` (after it was called)."""
    return _STATE.get("why")


def _address(obj: Any) -> int:
    return ctypes.cast(obj, ctypes.c_void_p).value or 0


class NativeLoop:
    """The C loop over the master's blocks (see the module docstring).

    Parameters
    ----------
    lib : ctypes.CDLL
        :func:`library`.
    reads, writes, posts : sequence of (instance, block)
        The blocks of the three phases, in the Python loop's order (``fmi2GetReal`` for reads
        and posts, ``fmi2SetReal`` for writes).
    routes, gathers : sequence of (dst, dst_indices, src, src_indices)
        The element copies of the connections (block view to block view) and of the row
        (block view to ``row``).
    row : numpy.ndarray
        The master's row of recorded values (float64).
    steppers : sequence of instances
        ``fmi2DoStep`` in order.
    chunk : int
        Most steps per call (the rows are held in arrays of that length).
    timing : bool
        Time each ``fmi2DoStep``.
    """

    def __init__(self, lib: ctypes.CDLL, reads: Sequence[tuple[Any, Any]], routes: Sequence[tuple[Any, ...]],
                 writes: Sequence[tuple[Any, Any]], posts: Sequence[tuple[Any, Any]],
                 gathers: Sequence[tuple[Any, ...]], row: NDArray[np.float64], steppers: Sequence[Any], chunk: int,
                 timing: bool) -> None:
        self._fn = lib.maglev_drive
        self.instances = [i for i, _ in reads] + [i for i, _ in writes] + [i for i, _ in posts] + list(steppers)
        self.phases = (["reading outputs"] * len(reads) + ["setting inputs"] * len(writes)
                       + ["reading recorded variables"] * len(posts) + ["in doStep"] * len(steppers))
        self.functions = (["fmi2GetReal"] * len(reads) + ["fmi2SetReal"] * len(writes)
                          + ["fmi2GetReal"] * len(posts) + ["fmi2DoStep"] * len(steppers))

        def accesses(items: Sequence[tuple[Any, Any]], name: str) -> Any:
            arr = (_Access * max(len(items), 1))()
            for j, (inst, block) in enumerate(items):
                arr[j] = _Access(_address(getattr(inst.fmu.dll, name)), inst.fmu.component, _address(block.vrs),
                                 block.n, _address(block.buf))
            return arr

        def copies(items: Sequence[tuple[Any, ...]]) -> Any:
            pairs = [(dst.ctypes.data + int(d) * 8, src.ctypes.data + int(s) * 8)
                     for dst, di, src, si in items for d, s in zip(di, si, strict=True)]
            arr = (_Copy * max(len(pairs), 1))()
            for j, (d, s) in enumerate(pairs):
                arr[j] = _Copy(d, s)
            return arr, len(pairs)

        self._reads, self._writes, self._posts = (accesses(reads, "fmi2GetReal"), accesses(writes, "fmi2SetReal"),
                                                  accesses(posts, "fmi2GetReal"))
        self._n = (len(reads), len(writes), len(posts), len(steppers))
        self._routes, self._n_routes = copies(routes)
        self._gathers, self._n_gathers = copies([(row, ci, view, bi) for view, bi, ci in gathers])
        steps = (_Step * max(len(steppers), 1))()
        for j, inst in enumerate(steppers):
            steps[j] = _Step(_address(inst.fmu.dll.fmi2DoStep), inst.fmu.component)
        self._steps = steps
        self.row = row
        self.chunk = int(chunk)
        self.rows = np.zeros((self.chunk, row.size))
        self.times = np.zeros(self.chunk)
        self.step_seconds = np.zeros(len(steppers)) if timing else None
        self.samples = np.zeros((self.chunk, len(steppers))) if timing else None
        self._status = ctypes.c_int(0)
        self._k_failed = ctypes.c_long(0)

    def run(self, k0: int, k1: int, h: float) -> tuple[int, int | None, int, int]:
        """Steps ``k0 .. k1 - 1`` (at most :attr:`chunk`).  Returns ``(rows, failed, status,
        k)``: the number of rows recorded in :attr:`rows` and :attr:`times`, and for a failed
        call its index (into :attr:`instances`, :attr:`phases`, :attr:`functions`), its FMI
        status and its step (``failed`` is ``None`` when every step is done)."""
        if not 0 <= k1 - k0 <= self.chunk:
            raise ValueError(f"at most {self.chunk} steps per call, not {k1 - k0}")
        n_reads, n_writes, n_posts, n_steps = self._n
        if self.step_seconds is not None:
            self.step_seconds[:] = 0.0
        p = ctypes.c_void_p
        rc = self._fn(k0, k1, h, self._reads, n_reads, self._routes, self._n_routes, self._writes, n_writes,
                      self._posts, n_posts, self._gathers, self._n_gathers, p(self.row.ctypes.data), self.row.size,
                      p(self.rows.ctypes.data), p(self.times.ctypes.data), self._steps, n_steps,
                      p(self.step_seconds.ctypes.data) if self.step_seconds is not None else None,
                      p(self.samples.ctypes.data) if self.samples is not None else None,
                      ctypes.byref(self._status), ctypes.byref(self._k_failed))
        if rc == 0:
            return k1 - k0, None, 0, k1
        failed, k = rc - 1, int(self._k_failed.value)
        recorded = k - k0 + (1 if self.phases[failed] == "in doStep" else 0)   # the row before the steps
        return recorded, failed, int(self._status.value), k
