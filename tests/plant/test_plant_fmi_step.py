"""maglev_plant.fmi_step: the plant FMUs' step kernel through its C entry, against the slave's
Python ``do_step``, with the plant's options that change the outputs."""
from __future__ import annotations

import math

import numpy as np
import pytest
from compiled_helpers import entry_against_python, started

from maglev_plant.interface import plant_declaration
from maglev_plant.shaft_plant_current import ShaftPlantCurrent
from maglev_plant.shaft_plant_voltage import ShaftPlantVoltage
from maglev_shaft._jit import JIT_ENABLED


def test_the_kernel_reads_and_writes_the_declared_order() -> None:
    for mode in ("current", "voltage"):
        decl = plant_declaration(mode)
        assert decl.inputs == decl.layout("coil", "torque", "force")
        assert decl.outputs[:7] == decl.layout("sensor")
        assert decl.outputs[-6:] == decl.layout("truth", "status")


@pytest.mark.skipif(not JIT_ENABLED, reason="the C entry needs the compiled kernels")
@pytest.mark.parametrize("cls, options", [
    (ShaftPlantCurrent, {}), (ShaftPlantCurrent, {"runout1_Y_mv": 2e-6, "omega_0": 300.0}),
    (ShaftPlantCurrent, {"aaf_cutoff": 2000.0, "aaf_order": 2}), (ShaftPlantCurrent, {"amp_tau": 5e-5,
                                                                                    "amp_i_max": 2.4}),
    (ShaftPlantCurrent, {"amp_tau": 5e-5, "amp_V_bus": 60.0}), (ShaftPlantVoltage, {}),
    (ShaftPlantVoltage, {"sat_B": 1.0, "eddy_tau": 1e-4})])
def test_the_entry_gives_the_python_step_bit_for_bit(cls: type, options: dict[str, float | int]) -> None:
    voltage = cls is ShaftPlantVoltage

    def configure(s: object, vr: dict[str, int]) -> None:
        for name, value in options.items():
            setter = s.set_integer if isinstance(value, int) else s.set_real    # type: ignore[attr-defined]
            setter([vr[name]], [value])

    def inputs(k: int) -> list[float]:
        t = k * 2e-4
        coil = ([4.0 * math.sin(40 * t + c) + (2.0 if c in (2, 6) else 0.0) for c in range(10)] if voltage else
                [2.2 + (0.3 if c % 2 == 0 else -0.3) * math.sin(40 * t + c) for c in range(10)])
        return coil + [0.01, 0.0, 0.0, 0.0]

    by_entry, by_python = entry_against_python(cls, configure, inputs, 2e-4, 150)
    assert np.array_equal(by_entry, by_python, equal_nan=True)
    assert np.nanmax(np.ptp(by_entry, axis=0)) > 0.0


def test_a_noisy_plant_keeps_the_python_path() -> None:
    s = started(ShaftPlantCurrent, lambda s, vr: s.set_real([vr["noise_std"]], [1e-7]))
    assert s._compiled_step() is None
    assert s.log_queue[-1].msg.endswith("sensor noise and quantization are drawn by numpy's generator in Python")


@pytest.mark.skipif(not JIT_ENABLED, reason="the C entry needs the compiled kernels")
def test_the_entry_gives_the_python_step_through_a_touchdown() -> None:
    def inputs(k: int) -> list[float]:                      # one coil of a radial pair pulls hard
        return [6.0 if c == 2 else 0.0 for c in range(10)] + [0.0, 0.0, 0.0, 0.0]

    by_entry, by_python = entry_against_python(ShaftPlantCurrent, lambda s, vr: None, inputs, 5e-4, 60)
    assert np.array_equal(by_entry, by_python, equal_nan=True)
    touchdown = plant_declaration("current").outputs.index("touchdown")
    assert by_entry[:, touchdown].max() == 1.0              # the contact was reached and integrated
