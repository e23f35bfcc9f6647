"""maglev_fmi.access: planned bulk get/set against PythonFMU's own, on a small declared slave."""
from __future__ import annotations

from typing import Any

import pytest

from maglev_fmi import FmuDeclaration, ModelSlave, Port
from maglev_shaft import ParameterSpec

_DECLARATION = FmuDeclaration(
    "Doubler",
    (ParameterSpec("gain", 2.0, "1", "output = gain * input"), ParameterSpec("n", 3, None, "an Integer",
                                                                                 kind="Integer")),
    (Port("u1", "input", "m", "first input", "in"), Port("u2", "input", "N", "second input", "in"),
     Port("y1", "output", "m", "gain * u1", "out"), Port("y2", "output", "N", "gain * u2", "out")))


class Doubler(ModelSlave):
    """Outputs ``gain`` times the inputs after each step."""

    gain: float
    u1: float
    u2: float

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.declare_interface(_DECLARATION)

    def _step_impl(self, current_time: float, step_size: float) -> None:
        self.y1, self.y2 = self.gain * self.u1, self.gain * self.u2


def test_planned_bulk_access_equals_pythonfmu() -> None:
    """The slaves' planned get_real/set_real give PythonFMU's results, and type errors (raised
    with ``fmi_error_status``, see maglev_fmi; tests/fmu/test_fmi_conformance.py has the rest)."""
    from pythonfmu import Fmi2Slave, Real

    s = Doubler(instance_name="p", resources="/tmp", visible=False, fmi_error_status=True)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    reals = [vr for vr, v in s.vars.items() if isinstance(v, Real)]
    inputs = [vr for vr in reals if s.vars[vr].causality.name == "input"]
    values = [0.1 * (j + 1) for j in range(len(inputs))]
    s.set_real(inputs, values)
    assert Fmi2Slave.get_real(s, inputs) == values
    s.do_step(0.0, 1e-3)
    assert s.get_real(reals) == Fmi2Slave.get_real(s, reals) == [2.0, 0.1, 0.2, 0.2, 0.4]
    s.set_real(inputs, [0.0] * len(inputs))             # same plan, new values
    assert s.get_real(inputs) == [0.0] * len(inputs)
    other = next(vr for vr, v in s.vars.items() if not isinstance(v, Real))
    with pytest.raises(TypeError):
        s.get_real([reals[0], other])
    with pytest.raises(TypeError):
        s.set_real([other], [1.0])
