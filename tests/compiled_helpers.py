"""The compiled step entry of a slave, called in process through ctypes as the native wrapper calls
it, against the slave's Python ``do_step`` (tests/controller/test_fmi_step.py,
tests/plant/test_fmi_step.py; the wrapper itself: tests/fmu/test_compiled_path.py)."""
from __future__ import annotations

import ctypes
from typing import Any, Callable

import numpy as np

from maglev_fmi.compiled import DONE, EVENT

ENTRY = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p)


def started(cls: type, configure: Callable[[Any, dict[str, int]], None]) -> Any:
    """An instance of the slave ``cls`` after ``fmi2ExitInitializationMode``, ``configure``d before it."""
    s = cls(instance_name="s", resources="/tmp", visible=False, fmi_error_status=True)
    configure(s, {v.name: vr for vr, v in s.vars.items()})
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def entry_against_python(cls: type, configure: Callable[[Any, dict[str, int]], None],
                         inputs: Callable[[int], list[float]], h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The Real outputs after every step, ``(by the entry, by do_step)``: ``inputs(k)`` are the
    Real inputs of step ``k`` in declared order; the entry's events go to ``_compiled_event``."""
    python, compiled = started(cls, configure), started(cls, configure)
    entry, table, sizes, in_addr, in_vrs, out_addr, out_vrs = compiled._compiled_step()
    call = ENTRY(entry)
    buf_in = np.ctypeslib.as_array((ctypes.c_double * len(in_vrs)).from_address(in_addr))
    buf_out = np.ctypeslib.as_array((ctypes.c_double * len(out_vrs)).from_address(out_addr))
    by_entry, by_python = [], []
    for k in range(steps):
        values = inputs(k)
        python.set_real(in_vrs, values)
        assert python.do_step(k * h, h)
        by_python.append(python.get_real(out_vrs))
        buf_in[:] = values
        code = call(k * h, h, table, sizes)
        if code == EVENT:
            compiled._compiled_pull()
            assert compiled._compiled_event(k * h, h, code)
        else:
            assert code == DONE, code
        by_entry.append(buf_out.tolist())
    return np.array(by_entry), np.array(by_python)
