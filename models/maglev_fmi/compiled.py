"""The compiled step path of a :class:`maglev_fmi.ModelSlave` (docs/native_wrapper.md).

After ``fmi2ExitInitializationMode`` the project's native FMI wrapper asks the slave for a
:class:`CompiledStep`: the address of a C entry (a compiled kernel of the signature
:data:`maglev_shaft._jit.ENTRY_SIGNATURE`), the table of the arrays it works on, and two
buffers of ``float64``: the slave's Real inputs and its Real outputs, each in declared order,
with their value references.  From then on ``fmi2SetReal`` of inputs, ``fmi2GetReal`` of
inputs and outputs and ``fmi2DoStep`` are served from those buffers and that entry without
the interpreter; every other call takes the Python path as before, the wrapper first copying
the buffers into the slave's variables (:meth:`CompiledStep.pull`) and afterwards back
(:meth:`CompiledStep.push`).  The Python path of ``fmi2DoStep`` calls the same kernel on the
same arrays, so both paths give the same bits.

Return codes of an entry: :data:`DONE`, :data:`DEFER`, :data:`EVENT`, ``FAILED + status``;
anything else (0 is what numba's C wrapper returns after an exception inside the compiled code)
is a failure of the compiled code, reported by the slave.
"""
from __future__ import annotations

import ctypes
import operator
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["CompiledStep", "DEFER", "DONE", "EVENT", "FAILED", "packed_buffer"]

#: the step is done; nothing to report
DONE = 1
#: nothing was changed: the wrapper runs this step through the slave's Python ``do_step``
#: (which refuses it, with its message, or computes it)
DEFER = 2
#: the step is done and the slave has something to report (``ModelSlave._compiled_event``)
EVENT = 3
#: ``FAILED + status``: the model could not complete the step (status of ``maglev_shaft.status``)
FAILED = 16


def packed_buffer(n: int) -> np.ndarray:
    """A buffer of ``n`` Real ports (``float64``, zeros)."""
    return np.zeros(n)


#: the C type of an entry (:data:`maglev_shaft._jit.ENTRY_SIGNATURE`)
ENTRY_TYPE = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p)


class CompiledStep:
    """The arrays, buffers and entry of a slave's compiled step (see the module docstring).

    Parameters
    ----------
    entry : int
        Address of the C entry ``int64 entry(double t, double h, void **arrays, int64 *sizes)``.
    arrays : callable
        Returns the arrays the entry works on, in its order (called again by :meth:`refresh`:
        the slave may have replaced them, e.g. when an FMU state was restored); the entry
        finds the shape of each in ``sizes``, dimension after dimension.
    inputs, outputs : numpy.ndarray
        The buffers of the Real inputs and outputs (``float64``), among ``arrays()``.
    input_names, output_names : sequence of str
        The variables the buffers hold, in order.
    input_vrs, output_vrs : sequence of int
        Their value references.
    """

    def __init__(self, entry: int, arrays: Callable[[], Sequence[np.ndarray]], inputs: np.ndarray,
                 outputs: np.ndarray, input_names: Sequence[str], output_names: Sequence[str],
                 input_vrs: Sequence[int], output_vrs: Sequence[int]) -> None:
        if inputs.shape != (len(input_names),) or outputs.shape != (len(output_names),):
            raise ValueError("the buffers of a compiled step must hold one float per input and output")
        self.entry = int(entry)
        self._call = ENTRY_TYPE(self.entry)
        self._arrays = arrays
        self.inputs, self.outputs = inputs, outputs
        self.input_names, self.output_names = tuple(input_names), tuple(output_names)
        self.input_vrs, self.output_vrs = [int(v) for v in input_vrs], [int(v) for v in output_vrs]
        self._read_inputs = operator.attrgetter(*self.input_names) if self.input_names else (lambda obj: ())
        self._read_outputs = operator.attrgetter(*self.output_names) if self.output_names else (lambda obj: ())
        self._held: tuple[np.ndarray, ...] = ()
        first = tuple(arrays())
        self.table = np.zeros(len(first), dtype=np.uint64)
        self.sizes = np.zeros(sum(max(a.ndim, 1) for a in first), dtype=np.int64)
        self.refresh()

    def refresh(self) -> None:
        """Point the table at the slave's arrays now (same number, shapes and types)."""
        held = tuple(self._arrays())
        if len(held) != self.table.size:
            raise ValueError(f"the compiled step takes {self.table.size} arrays, not {len(held)}")
        for a in held:
            if not (a.flags.c_contiguous and a.flags.writeable):
                raise ValueError("the arrays of a compiled step must be C-contiguous and writeable")
        self.sizes[:] = [n for a in held for n in (a.shape or (1,))]
        self.table[:] = [a.ctypes.data for a in held]
        self._held = held                  # alive as long as the table points at them

    def step(self, t: float, h: float) -> int:
        """Call the entry from Python (the slave's Python ``do_step`` while the compiled path is
        on: the same machine code as the native wrapper's calls, and no second copy of it loaded)."""
        return int(self._call(t, h, int(self.table.ctypes.data), int(self.sizes.ctypes.data)))

    def native(self) -> tuple[Any, ...]:
        """What the native wrapper takes: ``(entry, table, sizes, inputs, input_vrs, outputs,
        output_vrs)``, the arrays as addresses."""
        return (self.entry, int(self.table.ctypes.data), int(self.sizes.ctypes.data), int(self.inputs.ctypes.data),
                self.input_vrs, int(self.outputs.ctypes.data), self.output_vrs)

    def pull(self, slave: Any) -> None:
        """The buffers into the slave's variables (the buffers are the newer)."""
        d = vars(slave)
        d.update(zip(self.input_names, self.inputs.tolist(), strict=True))
        d.update(zip(self.output_names, self.outputs.tolist(), strict=True))

    def push(self, slave: Any) -> None:
        """The slave's variables into the buffers (a Python call may have changed them), and the
        table at the slave's arrays."""
        self.inputs[:] = self._read_inputs(slave)
        self.outputs[:] = self._read_outputs(slave)
        self.refresh()
