"""maglev_fmi.declaration: one declaration per FMU, and the slaves, layouts and XML read from it."""
from __future__ import annotations

import pytest

from maglev_control.interface import controller_declaration
from maglev_fmi import FmuDeclaration, Port
from maglev_plant.interface import plant_declaration
from maglev_shaft import COILS, SENSOR_NAMES, ParameterSpec

_TA = ParameterSpec("Ta", 1e-3, "s", "sampling period")


def _ports() -> tuple[Port, ...]:
    return (Port("a", "input", "m", "", "in"), Port("y", "output", "m", "", "out"),
            Port("b", "input", "N", "", "in", nonfinite_ok=True), Port("z", "output", "N", "", "extra"))


def test_layouts_are_the_groups_in_declared_order() -> None:
    decl = FmuDeclaration("M", (_TA,), _ports(), sampling_period="Ta")
    assert decl.inputs == ("a", "b") and decl.outputs == ("y", "z")
    assert decl.layout("in") == ("a", "b") and decl.layout("extra", "out") == ("z", "y")
    assert decl.groups == ("in", "out", "extra") and decl.nonfinite_inputs == frozenset({"b"})
    with pytest.raises(KeyError, match="no port group 'nope'"):
        decl.layout("nope")


@pytest.mark.parametrize("kwargs, words", [
    ({"ports": _ports() + (Port("a", "output", "m", "", "x"),)}, "declared twice: a"),
    ({"parameters": (_TA, ParameterSpec("a", 0.0, "m", ""))}, "declared twice: a"),
    ({"ports": (Port("q", "local", "m", "", "x"),)}, "causality other than input/output"),
    ({"sampling_period": "T"}, "'T' is no Real parameter"),
])
def test_a_malformed_declaration_is_refused(kwargs: dict, words: str) -> None:
    args = {"model_name": "M", "parameters": (_TA,), "ports": _ports(), **kwargs}
    with pytest.raises(ValueError, match=words):
        FmuDeclaration(**args)


@pytest.mark.parametrize("mode", ["current", "voltage", "pid"])
def test_the_measured_signals_connect_plant_and_controller_by_name(mode: str) -> None:
    """The plant's sensor outputs are the controller's sensor inputs (names and units), and the
    controller's coil outputs are the plant's coil inputs: a loop closes by equal names."""
    plant = plant_declaration("voltage" if mode == "voltage" else "current")
    ctl = controller_declaration(mode)
    assert plant.layout("sensor") == ctl.layout("sensor") == SENSOR_NAMES
    assert [plant.port(n).unit for n in SENSOR_NAMES] == [ctl.port(n).unit for n in SENSOR_NAMES]
    assert plant.layout("coil") == ctl.layout("coil") == tuple(
        f"{'u' if mode == 'voltage' else 'i'}_{c}" for c in COILS)
    assert ctl.nonfinite_inputs >= set(SENSOR_NAMES) and not plant.nonfinite_inputs
    assert ctl.sampling_period == "Ta" and plant.sampling_period is None
    if mode == "voltage":      # the plant's measured currents feed the controller's
        assert plant.layout("current") == ctl.layout("current") == tuple(f"i_{c}" for c in COILS)


@pytest.mark.parametrize("module, cls", [
    ("shaft_plant_current", "ShaftPlantCurrent"), ("shaft_plant_voltage", "ShaftPlantVoltage"),
    ("shaft_controller_current", "ShaftControllerCurrent"), ("shaft_controller_voltage", "ShaftControllerVoltage"),
    ("shaft_controller_pid", "ShaftControllerPID")])
def test_the_slave_declares_exactly_its_declaration(module: str, cls: str) -> None:
    """The slave's variables, in value-reference order, are the declaration's parameters, then
    its ports, then the fingerprints; units and causalities as declared."""
    import importlib

    slave_cls = getattr(importlib.import_module(("maglev_plant." if "plant" in module else "maglev_control.") + module),
                        cls)
    decl = slave_cls.interface_declaration()
    assert decl.model_name == cls
    slave = slave_cls(instance_name="t")
    names = [v.name for _, v in sorted(slave.vars.items())]
    assert names == [p.name for p in decl.parameters] + [p.name for p in decl.ports] + ["model_sha256",
                                                                                        "bundle_sha256"]
    for port in decl.ports:
        info = slave.variable_decls[port.name]
        assert (info.causality, info.unit) == (port.causality, port.unit)
    checked = set(slave._input_names)
    assert checked == set(decl.inputs) - decl.nonfinite_inputs
    assert slave.interface_annotation() == ({"samplingPeriod": "Ta"} if "controller" in module else {}) | {
        "modelFingerprint": "model_sha256", "bundleFingerprint": "bundle_sha256"}
