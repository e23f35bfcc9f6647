"""maglev_fmi.compiled and the compiled-path protocol of ModelSlave (what the native wrapper calls:
``_compiled_step``, ``_compiled_pull``, ``_compiled_push``, ``_compiled_event``), on small
declared slaves without compiled code (the wrapper's side: tests/fmu/test_compiled_path.py)."""
from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
import pytest

from maglev_fmi import FmuDeclaration, ModelSlave, Port
from maglev_fmi.compiled import EVENT, FAILED, CompiledStep
from maglev_shaft import ParameterSpec

_DECLARATION = FmuDeclaration(
    "Buffered", (ParameterSpec("gain", 2.0, "1", "y = gain * u", variability="tunable"),),
    (Port("u1", "input", "m", "first input", "in"), Port("u2", "input", "m", "second input", "in"),
     Port("y1", "output", "m", "gain * u1", "out"), Port("y2", "output", "m", "gain * u2", "out")))


class PythonOnly(ModelSlave):
    """No compiled path (the default hook)."""

    gain: float
    u1: float
    u2: float

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.declare_interface(_DECLARATION)

    def _step_impl(self, current_time: float, step_size: float) -> None:
        self.y1, self.y2 = self.gain * self.u1, self.gain * self.u2


class Buffered(PythonOnly):
    """A compiled path over its own buffers and a parameter array (the entry is never called here)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.io_in, self.io_out, self.par = np.zeros(2), np.zeros(2), np.zeros(1)

    def _pack_step_state(self) -> None:
        self.par[0] = self.gain

    def _compiled_path(self) -> CompiledStep | str:
        return self.compiled_step(1234, lambda: (self.io_in, self.io_out, self.par), self.io_in, self.io_out,
                                  ("u1", "u2"), ("y1", "y2"))

    def _compiled_report(self, current_time: float, step_size: float, code: int) -> None:
        if code != EVENT:
            raise ArithmeticError(f"status {code - FAILED}")
        self.log("an event")


def _started(cls: type[ModelSlave]) -> Any:
    s = cls(instance_name="b", resources="/tmp", visible=False, fmi_error_status=True)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def _messages(s: Any) -> list[str]:
    return [m.msg for m in s.log_queue]


def test_a_slave_without_a_compiled_path_says_so_once() -> None:
    s = _started(PythonOnly)
    assert s._compiled_step() is None and s._compiled_step() is None
    assert _messages(s) == ["PythonOnly 'b': fmi2DoStep takes the Python path: this FMU steps in Python only"]
    assert s._compiled_push() is False                  # nothing to keep


def test_the_native_tuple_holds_the_buffers_and_the_value_references() -> None:
    s = _started(Buffered)
    s.u1, s.u2, s.gain = 0.5, -1.0, 3.0
    entry, table, sizes, inputs, in_vrs, outputs, out_vrs = s._compiled_step()
    assert entry == 1234 and inputs == s.io_in.ctypes.data and outputs == s.io_out.ctypes.data
    vr_of = {v.name: vr for vr, v in s.vars.items()}
    assert in_vrs == [vr_of["u1"], vr_of["u2"]] and out_vrs == [vr_of["y1"], vr_of["y2"]]
    listed = np.ctypeslib.as_array((ctypes.c_uint64 * 3).from_address(table))
    assert listed.tolist() == [a.ctypes.data for a in (s.io_in, s.io_out, s.par)]
    assert np.ctypeslib.as_array((ctypes.c_int64 * 3).from_address(sizes)).tolist() == [2, 2, 1]
    # taken with the variables' values (push) and the tunable in its array (_pack_step_state)
    assert s.io_in.tolist() == [0.5, -1.0] and s.par[0] == 3.0
    assert "take the compiled path" in _messages(s)[-1]


def test_pull_and_push_carry_the_values_both_ways() -> None:
    s = _started(Buffered)
    s._compiled_step()
    s.io_in[:] = [1.5, 2.5]                             # what the wrapper's fmi2SetReal writes
    s.io_out[:] = [7.0, 8.0]                            # what the compiled step writes
    s._compiled_pull()
    assert (s.u1, s.u2, s.y1, s.y2) == (1.5, 2.5, 7.0, 8.0)
    s.set_real([next(vr for vr, v in s.vars.items() if v.name == "gain")], [5.0])   # a Python call
    s.u2 = -4.0
    assert s._compiled_push() is True
    assert s.io_in.tolist() == [1.5, -4.0] and s.par[0] == 5.0


def test_push_points_the_table_at_replaced_arrays() -> None:
    s = _started(Buffered)
    _, table, *_ = s._compiled_step()
    s.par = np.full(1, 9.0)                             # e.g. an FMU state restored
    assert s._compiled_push() is True
    assert int((ctypes.c_uint64 * 3).from_address(table)[2]) == s.par.ctypes.data


def test_the_arrays_of_a_compiled_step_are_checked() -> None:
    a, b = np.zeros(2), np.zeros(2)
    with pytest.raises(ValueError, match="C-contiguous"):
        CompiledStep(1, lambda: (a, np.zeros((3, 3))[:, 0]), a, b, ("x", "y"), ("p", "q"), [0, 1], [2, 3])
    with pytest.raises(ValueError, match="one float per input"):
        CompiledStep(1, lambda: (a, b), a, b, ("x",), ("p", "q"), [0], [2, 3])
    arrays = [a, b]
    step = CompiledStep(1, lambda: tuple(arrays), a, b, ("x", "y"), ("p", "q"), [0, 1], [2, 3])
    arrays.append(np.zeros(1))
    with pytest.raises(ValueError, match="takes 2 arrays, not 3"):
        step.refresh()


def test_a_push_after_an_uninitialized_state_ends_the_compiled_path() -> None:
    s = Buffered(instance_name="b", resources="/tmp", visible=False, fmi_error_status=True)
    before = s._get_fmu_state()                         # taken before the initialization
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert s._compiled_step() is not None
    s._set_fmu_state(before)
    assert s._compiled_push() is False and s._compiled is None


def test_events_and_failures_of_a_compiled_step_are_reported_as_do_step_would() -> None:
    s = _started(Buffered)
    s._compiled_step()
    assert s._compiled_event(0.0, 1e-3, EVENT) is True
    assert _messages(s)[-1] == "an event"
    assert s._compiled_event(0.5, 1e-3, FAILED + 7) is False          # fmi2Discard, logged with the reason
    assert _messages(s)[-1].startswith("Buffered 'b' at t = 0.5 s: ArithmeticError: status 7")
