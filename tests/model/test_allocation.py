"""maglev_shaft.allocation: forces to currents without bias, eqs. (31)-(33)."""
from __future__ import annotations

import numpy as np
import pytest
from hand_model import hand_accelerations, random_state

from maglev_shaft import N_COILS, PAIRS, ShaftModel


def test_allocation_round_trip_random_states(model: ShaftModel) -> None:
    rng = np.random.default_rng(20240607)
    for _ in range(300):
        q, v = random_state(rng)
        a = rng.uniform(-300.0, 300.0, size=6)
        F, D_phi = model.pair_forces_for_accelerations(a, q[0], v[5], v[3], v[4])
        gaps = model.air_gaps(q)
        i = model.currents_for_pair_forces(F, gaps)
        assert np.all(i >= 0.0)
        for j in range(len(PAIRS)):
            ip, in_ = i[2 * j], i[2 * j + 1]
            assert ip == 0.0 or in_ == 0.0, (PAIRS[j], ip, in_)
            assert (ip > 0.0) == (F[j] > 0.0) and (in_ > 0.0) == (F[j] < 0.0)
        F_back = model.pair_forces(model.coil_forces(i, gaps))
        np.testing.assert_allclose(F_back, F, rtol=1e-12, atol=1e-12 * np.max(np.abs(F)))
        acc = model.accelerations(q, v, F_back, float(D_phi))
        scale = np.max(np.abs(a))
        np.testing.assert_allclose(acc, a, rtol=1e-9, atol=1e-9 * scale)
        # independent check: the hand-written equations of motion (1) with these currents
        np.testing.assert_allclose(hand_accelerations(q, v, i, float(D_phi)), a, rtol=1e-9, atol=1e-9 * scale)


def test_allocation_vectorised_matches_scalar(model: ShaftModel) -> None:
    rng = np.random.default_rng(7)
    states = [random_state(rng) for _ in range(8)]
    a = rng.uniform(-300, 300, size=(8, 6))
    X = np.array([q[0] for q, _ in states])
    om = np.array([v[5] for _, v in states])
    pd = np.array([v[3] for _, v in states])
    td = np.array([v[4] for _, v in states])
    F, D = model.pair_forces_for_accelerations(a, X, om, pd, td)
    assert F.shape == (8, 5) and D.shape == (8,)
    for n in range(8):
        Fn, Dn = model.pair_forces_for_accelerations(a[n], X[n], om[n], pd[n], td[n])
        np.testing.assert_allclose(F[n], Fn, rtol=1e-14)
        assert D[n] == pytest.approx(float(Dn), rel=1e-14)
    gaps = model.air_gaps(np.stack([q for q, _ in states]))
    i = model.currents_for_pair_forces(F, gaps)
    assert i.shape == (8, N_COILS)
