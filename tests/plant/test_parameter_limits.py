"""Declared parameter ranges and the checks of restored FMU states, in process (no FMU).

Every Integer parameter has a declared ``minimum``/``maximum`` (those that size memory or work:
``n_sub``, ``contact_refinement``); the slaves refuse a set outside it and change nothing, and
the builders refuse such a value again.  A deserialized FMU state is checked like the values
of ``fmi2Set*`` and of the initialization before anything is restored.  The built FMUs are
tested through FMPy and a C host in ``tests/fmu/test_fmi_calls.py``.
"""
from __future__ import annotations

import json
import math
import re
from typing import Any

import pytest

from maglev_control.builder import build_controller, controller_parameters
from maglev_control.controller import N_SUB_MAX
from maglev_control.shaft_controller_current import ShaftControllerCurrent
from maglev_fmi import ModelSlave, RestoreError, VariableAccessError
from maglev_plant.builder import build_plant, plant_parameters
from maglev_plant.shaft_plant_current import ShaftPlantCurrent
from maglev_shaft import ParameterError

INT32 = (-2**31, 2**31 - 1)


def _all_specs() -> list[Any]:
    return [*controller_parameters("current"), *controller_parameters("voltage"), *controller_parameters("pid"),
            *plant_parameters("current"), *plant_parameters("voltage")]


def test_every_integer_parameter_has_a_range_inside_fmi2integer() -> None:
    specs = [p for p in _all_specs() if p.kind in ("Integer", "Enumeration")]
    assert {p.name for p in specs} >= {"n_sub", "contact_refinement", "noise_seed", "sensor_dropout",
                                       "discretization", "harmonic", "nu_reading"}
    for p in specs:
        assert p.minimum is not None and p.maximum is not None, p.name
        assert INT32[0] <= p.minimum <= p.default <= p.maximum <= INT32[1], p.name
    ranges = {p.name: (p.minimum, p.maximum) for p in specs}
    assert ranges["n_sub"] == (1, N_SUB_MAX) == (1, 10000)
    assert ranges["contact_refinement"] == (1, 1000)
    assert ranges["sensor_dropout"] == (0, 5) and ranges["discretization"] == (0, 1)


def _slave(cls: type[ModelSlave], error_status: bool) -> Any:
    return cls(instance_name="s", resources="/tmp", visible=False, fmi_error_status=error_status)


def _vr(slave: ModelSlave, name: str) -> int:
    return next(vr for vr, v in slave.vars.items() if v.name == name)


@pytest.mark.parametrize("value", [0, N_SUB_MAX + 1, INT32[0], 1661992959])
def test_a_set_outside_the_range_is_refused_and_changes_nothing(value: int) -> None:
    """1661992959 is what 99999999999999999999 becomes in 32 bits, -2**31 what 2**31 becomes."""
    s = _slave(ShaftControllerCurrent, True)
    vrs = [_vr(s, "harmonic"), _vr(s, "n_sub")]
    with pytest.raises(VariableAccessError, match=rf"n_sub = {value} is outside its declared range \[1, 10000\]"):
        s.set_integer(vrs, [1, value])
    s.enter_initialization_mode()                         # getters: from Initialization Mode on
    assert s.get_integer(vrs) == [0, 11]                  # nothing written, not even harmonic
    s.set_integer(vrs, [1, N_SUB_MAX])
    assert s.get_integer(vrs) == [1, N_SUB_MAX]


def test_without_error_status_the_refusal_is_logged() -> None:
    """PythonFMU's own binary (the fallback): no exception may leave the slave."""
    s = _slave(ShaftPlantCurrent, False)
    vr = _vr(s, "contact_refinement")
    s.set_integer([vr], [10**6])
    s.enter_initialization_mode()
    assert s.get_integer([vr]) == [10]
    assert any("contact_refinement = 1000000 is outside" in m.msg for m in s.log_queue)


def test_the_builders_refuse_values_outside_the_range() -> None:
    with pytest.raises(ParameterError, match=r"n_sub = 10001 is outside its range \[1, 10000\]"):
        build_controller({"n_sub": N_SUB_MAX + 1}, "voltage")
    with pytest.raises(ParameterError, match=r"contact_refinement = 1001 is outside its range \[1, 1000\]"):
        build_plant({"contact_refinement": 1001}, "current")
    with pytest.raises(ParameterError, match="sensor_dropout = 6"):
        build_plant({"sensor_dropout": 6}, "current")


# ----------------------------------------------------------------------------- FMU states
def _initialized_plant(error_status: bool) -> Any:
    s = _slave(ShaftPlantCurrent, error_status)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert s.do_step(0.0, 1e-4)
    return s


def _state_bytes(s: Any, **changes: Any) -> bytes:
    state = s._get_fmu_state()
    state.update(changes)
    return type(s)._fmu_state_to_bytes(state)


def _mass(s: Any) -> float:
    return s.get_real([_vr(s, "m")])[0]


def test_a_serialized_state_restores() -> None:
    s = _initialized_plant(True)
    data = _state_bytes(s)
    x = list(s.sim.x)
    assert s.do_step(1e-4, 1e-4)
    state = type(s)._fmu_state_from_bytes(data)
    s._check_fmu_state(state)
    s._set_fmu_state(state)
    assert list(s.sim.x) == x


@pytest.mark.parametrize("data, reason", [
    (b'{"m": -1e308}', "missing"),
    (b"\xff\xfe not json", "UnicodeDecodeError"),
    (b"[1, 2]", "a JSON list"),
    (None, "m = -1e+308"),                                    # a full state, impossible mass
    ({"contact_refinement": 1.5}, "contact_refinement = 1.5 is not an Integer"),
    ({"contact_refinement": 5000}, "contact_refinement = 5000 is outside"),
    ({"model_sha256": "0" * 64}, "another build"),
    ({"__fmu__": "ShaftControllerCurrent"}, "belongs to the FMU 'ShaftControllerCurrent'"),
    ({"__internal__": {"sim": {"x": [0.0]}, "sensors": {}}}, "state has 1 values"),
    ({"unknown": 1}, "unknown entries"),
])
@pytest.mark.parametrize("error_status", [True, False])
def test_a_deserialized_state_is_checked_before_anything_is_restored(data: Any, reason: str,
                                                                    error_status: bool) -> None:
    s = _initialized_plant(error_status)
    if not isinstance(data, bytes):
        data = _state_bytes(s, **(data or {"m": -1e308}))
    x, m = list(s.sim.x), _mass(s)
    assert s.do_step(1e-4, 1e-4)
    x_now = list(s.sim.x)
    state = type(s)._fmu_state_from_bytes(data)
    if error_status:                                     # the native wrapper: fmi2Error
        with pytest.raises(RestoreError, match=re.escape(reason)):
            s._check_fmu_state(state)
        with pytest.raises(RestoreError, match=re.escape(reason)):
            s._set_fmu_state(state)
    else:                                                # PythonFMU's binary: logged, no raise
        s._set_fmu_state(state)
        assert any(reason in m.msg and "FMU state refused" in m.msg for m in s.log_queue)
    assert list(s.sim.x) == x_now != x and _mass(s) == m and math.isfinite(m)


def test_a_controller_state_is_not_restored_into_a_plant() -> None:
    plant, ctl = _initialized_plant(True), _slave(ShaftControllerCurrent, True)
    with pytest.raises(RestoreError, match="belongs to the FMU 'ShaftControllerCurrent'"):
        plant._set_fmu_state(ctl._get_fmu_state())
    assert _mass(plant) == 6.0


def test_the_controller_restores_from_bytes_only_a_state_before_initialization() -> None:
    ctl = _slave(ShaftControllerCurrent, True)
    before = ctl._fmu_state_to_bytes(ctl._get_fmu_state())
    ctl.set_integer([_vr(ctl, "n_sub")], [5])
    state = ctl._fmu_state_from_bytes(before)
    ctl._set_fmu_state(state)
    assert ctl.n_sub == 11                       # Instantiated: no getter allowed (FMI 2.0 4.2.4)
    forged = json.loads(before)
    forged["__initialized__"] = True
    with pytest.raises(RestoreError, match="only a state taken before"):
        ctl._check_fmu_state(ctl._fmu_state_from_bytes(json.dumps(forged).encode()))
