"""maglev_shaft.dynamics: the right-hand side, checked by invariants and finite differences."""
from __future__ import annotations

import numpy as np
import pytest
from kernel_loops import M, P

from maglev_plant import InitialState, PlantEffects, PlantInputs, ShaftSimulator
from maglev_plant.simulator import Mode


def test_energy_is_conserved_without_forces() -> None:
    """No gravity, no currents, no contact: the kinetic energy of translation, tilt and spin is
    constant (the gyroscopic terms of (1d)/(1e) do no work)."""
    p = P.with_values(g_y=0.0)
    v0 = np.array([1e-3, -2e-3, 1.5e-3, 2e-3, -3e-3, 400.0])
    sim = ShaftSimulator(p, initial=InitialState(v=v0))

    def energy(v: np.ndarray) -> float:
        return 0.5 * (p.m * (v[:3] @ v[:3]) + p.Theta2 * (v[3] ** 2 + v[4] ** 2) + p.Theta1 * v[5] ** 2)

    e0 = energy(sim.v)
    for _ in range(20):
        sim.step(1e-3, PlantInputs())
        assert not sim.touchdown
    assert abs(energy(sim.v) - e0) <= 1e-12 * e0
    assert np.abs(sim.v[3:5] - v0[3:5]).max() > 5e-4             # the tilt rates precessed


@pytest.mark.parametrize("mode", ["current", "voltage"])
def test_right_hand_side_is_the_rate_of_the_integrated_state(mode: Mode) -> None:
    """Central finite differences of the integrated motion equal the right-hand side (with
    unbalance, external force, torque, gyroscopic terms and, in voltage mode, the flux law)."""
    v0 = np.array([1e-3, -2e-3, 1.5e-3, 0.02, -0.03, 400.0])
    q0 = np.array([2e-5, -3e-5, 1e-5, 1e-4, -2e-4, 0.3])
    init = InitialState(q=q0, v=v0, psi=np.full(10, 1e-3))
    eff = PlantEffects(unbalance_e=2e-5, unbalance_angle=0.4)
    coil = M.hover_currents() * 1.1 if mode == "current" else np.linspace(-2.0, 3.0, 10)
    inp = PlantInputs(coil=coil, D_phi=0.2, F_dist=np.array([1.0, -3.0, 2.0]))
    sim = ShaftSimulator(P, mode=mode, initial=init, effects=eff)
    dx, touching = sim.rhs(sim.x, inp)
    assert not touching
    h = 1e-6
    ahead = ShaftSimulator(P, mode=mode, initial=init, effects=eff)
    ahead.step(h, inp)
    back = ShaftSimulator(P, mode=mode, initial=init, effects=eff)
    back.step(h, PlantInputs(coil=coil, D_phi=0.2, F_dist=inp.F_dist))    # forward twice: 2nd order
    back.step(h, inp)
    fd = (4.0 * ahead.x - back.x - 3.0 * sim.x) / (2.0 * h)                 # one-sided, O(h^2)
    scale = np.maximum(np.abs(dx), 1e-12)
    assert np.max(np.abs(fd - dx) / scale) < 1e-4
