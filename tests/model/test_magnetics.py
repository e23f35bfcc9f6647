"""maglev_shaft.magnetics: the force and flux laws, eqs. (2), (5), (8)."""
from __future__ import annotations

import numpy as np
import pytest
from hand_model import K_AXIAL, K_RADIAL, R_AXIAL, R_RADIAL, random_state

from maglev_shaft import N_COILS, ShaftModel


def test_flux_law(model: ShaftModel) -> None:
    rng = np.random.default_rng(11)
    k = np.array([K_AXIAL] * 2 + [K_RADIAL] * 8)
    R = np.array([R_AXIAL] * 2 + [R_RADIAL] * 8)
    for _ in range(20):
        q, _ = random_state(rng)
        gaps = model.air_gaps(q)
        i = rng.uniform(0.0, 8.0, size=N_COILS)
        psi = model.flux_from_current(i, gaps)
        np.testing.assert_allclose(psi, 2.0 * k * i / gaps, rtol=1e-14)            # eq. (32)
        np.testing.assert_allclose(model.current_from_flux(psi, gaps), i, rtol=1e-13)
        F = model.coil_forces(i, gaps)
        np.testing.assert_allclose(F, k * i ** 2 / gaps ** 2, rtol=1e-14)          # eq. (2)
        np.testing.assert_allclose(model.coil_forces_from_flux(psi), F, rtol=1e-13)  # F = Psi^2/(4k)
        np.testing.assert_allclose(psi ** 2 / (4.0 * k), F, rtol=1e-13)
        u = rng.uniform(-300, 300, size=N_COILS)
        np.testing.assert_allclose(model.flux_rate(psi, u, gaps), u - R * i, rtol=1e-12, atol=1e-12)  # eq. (31)
        np.testing.assert_allclose(model.flux_decay_rate(gaps), R * gaps / (2.0 * k), rtol=1e-14)


def test_joule_power(model: ShaftModel) -> None:
    i = np.arange(N_COILS, dtype=float)
    R = np.array([R_AXIAL] * 2 + [R_RADIAL] * 8)
    assert model.joule_power(i) == pytest.approx(float(np.sum(R * i ** 2)), rel=1e-15)


def test_force_gradients_are_the_derivatives_of_the_force_law() -> None:
    """``coil_force_gradients`` against central differences of ``coil_force`` (2): ``dF/di`` at
    a held gap, ``dF/ds`` with ``gap = sigma - s`` (so ``d/ds = -d/d gap``)."""
    from maglev_shaft.magnetics import coil_force, coil_force_gradients

    force, gradients = coil_force.py_func, coil_force_gradients.py_func
    rng = np.random.default_rng(5)
    for _ in range(50):
        k, i, gap = K_RADIAL * rng.uniform(0.5, 2.0), rng.uniform(-8.0, 8.0), rng.uniform(2e-4, 8e-4)
        dF_di, dF_ds = gradients(k, i, gap)
        hi, hs = 1e-6, 1e-10
        assert dF_di == pytest.approx((force(k, i + hi, gap) - force(k, i - hi, gap)) / (2 * hi), rel=1e-7)
        assert dF_ds == pytest.approx((force(k, i, gap - hs) - force(k, i, gap + hs)) / (2 * hs), rel=1e-6)


def test_joule_losses_sum_r_i_squared_in_coil_order() -> None:
    from maglev_shaft.magnetics import joule_losses

    rng = np.random.default_rng(3)
    R, i = rng.uniform(0.5, 2.0, 10), rng.normal(0.0, 3.0, 10)
    expected = 0.0
    for r, c in zip(R.tolist(), i.tolist(), strict=True):     # in coil order, as Python floats
        expected += r * (c * c)
    assert joule_losses.py_func(R, i) == expected
    assert joule_losses(R, i) == expected                       # compiled: the same operations
    assert joule_losses(R, np.zeros(10)) == 0.0
