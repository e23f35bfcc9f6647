"""maglev_control.fmi_step: the controller FMUs' step kernel through its C entry, against the
slave's Python ``do_step`` (which runs the same kernel as Python-called machine code)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from compiled_helpers import entry_against_python

from maglev_control.fmi_step import SHOWN
from maglev_control.interface import controller_declaration
from maglev_control.shaft_controller_current import ShaftControllerCurrent
from maglev_control.shaft_controller_voltage import ShaftControllerVoltage
from maglev_shaft._jit import JIT_ENABLED


def test_the_kernel_writes_the_outputs_in_declared_order() -> None:
    for mode, groups in (("current", SHOWN.blocks), ("voltage", SHOWN.blocks)):
        decl = controller_declaration(mode)
        names = [g for g in groups if g in decl.groups]
        assert decl.layout(*names) == decl.outputs
        assert len(decl.outputs) == sum(SHOWN.blocks[g][1] for g in names)
        assert decl.layout("sensor", *(("current",) if mode == "voltage" else ()), "excitation") == decl.inputs
        # the kernel checks the excitation (the last five inputs) for finiteness, as do_step does
        assert [p.name for p in decl.ports if p.causality == "input" and not p.nonfinite_ok] == list(
            decl.layout("excitation"))


@pytest.mark.skipif(not JIT_ENABLED, reason="the C entry needs the compiled kernels")
@pytest.mark.parametrize("cls, Ta, n", [(ShaftControllerCurrent, 1e-3, 1), (ShaftControllerCurrent, 1e-3, 3),
                                        (ShaftControllerVoltage, 0.5e-3, 2)])
def test_the_entry_gives_the_python_step_bit_for_bit(cls: type, Ta: float, n: int) -> None:
    voltage = cls is ShaftControllerVoltage

    def configure(s: object, vr: dict[str, int]) -> None:
        s.set_integer([vr["trajectory_preset"]], [2])           # type: ignore[attr-defined]  # the orbit of Fig. 3
        s.set_real([vr["Ta"]], [Ta])                            # type: ignore[attr-defined]

    def inputs(k: int) -> list[float]:
        t = k * Ta / n
        v = [2e-5 * math.sin(37 * t + i) for i in range(5)] + [300.0, (300.0 * t) % (2 * math.pi)]
        if 30 <= k < 36:
            v[2] = math.nan                                     # a failed sensor: an event
        currents = [1.5 + 0.2 * math.sin(50 * t + c) for c in range(10)] if voltage else []
        return v + currents + [0.0, 2.0 if k >= 50 else 0.0, 0.0, 0.0, 0.0]

    by_entry, by_python = entry_against_python(cls, configure, inputs, Ta / n, 90)
    assert np.array_equal(by_entry, by_python)
    assert np.ptp(by_entry, axis=0).max() > 0.0
