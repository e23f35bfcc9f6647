"""maglev_fmi.access: the planned bulk get/set."""
from __future__ import annotations

import pytest


def test_planned_bulk_access_equals_pythonfmu() -> None:
    """The slaves' planned get_real/set_real give PythonFMU's results, and type errors (raised
    with ``fmi_error_status``, see maglev_fmi; tests/fmu/test_fmi_conformance.py has the rest)."""
    from pythonfmu import Fmi2Slave, Real

    from maglev_plant.shaft_plant_current import ShaftPlantCurrent

    s = ShaftPlantCurrent(instance_name="p", resources="/tmp", visible=False, fmi_error_status=True)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    reals = [vr for vr, v in s.vars.items() if isinstance(v, Real)]
    inputs = [vr for vr in reals if s.vars[vr].causality.name == "input"]
    values = [0.1 * (j + 1) for j in range(len(inputs))]
    s.set_real(inputs, values)
    assert Fmi2Slave.get_real(s, inputs) == values
    s.do_step(0.0, 1e-3)
    assert s.get_real(reals) == Fmi2Slave.get_real(s, reals)
    s.set_real(inputs, [0.0] * len(inputs))             # same plan, new values
    assert s.get_real(inputs) == [0.0] * len(inputs)
    other = next(vr for vr, v in s.vars.items() if not isinstance(v, Real))
    with pytest.raises(TypeError):
        s.get_real([reals[0], other])
    with pytest.raises(TypeError):
        s.set_real([other], [1.0])
