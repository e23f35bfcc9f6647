"""maglev_shaft.amplifier: the amplifier's lag and current limit."""
from __future__ import annotations

import math

import numpy as np
import pytest
from kernel_loops import M, P

from maglev_plant import PlantEffects, PlantInputs, ShaftSimulator


def test_amplifier_lag_is_the_exponential_of_the_held_command() -> None:
    tau, dt = 2e-4, 1e-3
    sim = ShaftSimulator(P, effects=PlantEffects(amp_tau=tau))
    cmd = M.hover_currents()
    sim.step(dt, PlantInputs(coil=cmd))
    assert np.allclose(sim.i_amp, cmd * (1.0 - math.exp(-dt / tau)), rtol=1e-14, atol=0.0)
    # with the current rising from 0 the shaft falls less than it would with no current at all
    free = ShaftSimulator(P)
    free.step(dt, PlantInputs())
    assert free.q[1] < sim.q[1] < 0.0


def test_amplifier_limit_equals_clipped_commands() -> None:
    coil = M.hover_currents() * 1.3                       # the upper coils exceed 1.5 A
    assert coil.max() > 1.5
    limited = ShaftSimulator(P, effects=PlantEffects(amp_i_max=1.5))
    clipped = ShaftSimulator(P)
    for _ in range(5):
        limited.step(1e-3, PlantInputs(coil=coil))
        clipped.step(1e-3, PlantInputs(coil=np.clip(coil, -1.5, 1.5)))
    assert np.array_equal(limited.x, clipped.x)
    free = ShaftSimulator(P)
    for _ in range(5):
        free.step(1e-3, PlantInputs(coil=coil))
    assert np.abs(free.x - limited.x).max() > 1e-8             # the limit changed the motion
    with pytest.raises(ValueError, match="non-finite"):
        limited.step(1e-3, PlantInputs(coil=np.full(10, np.nan)))
