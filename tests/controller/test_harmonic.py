"""Synchronous (harmonic) disturbance estimation (docs/design.md section 4.7): the extended
observer's matrices, gains and eigenvalues, and its estimate of a rotating disturbance."""
from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from scipy.linalg import expm

from maglev_control.harmonic import synchronous_response
from maglev_control.observer import (
    OBSERVER,
    SubsystemObserver,
    ackermann_observer_gain,
    harmonic_gain,
    harmonic_matrices,
    new_observer_row,
    observer_correct,
    observer_discretize,
    observer_predict,
)
from maglev_shaft import ShaftParameters

P = ShaftParameters()
RATIO = P.Theta1 / P.Theta2
TA = 1e-3
OMEGAS = (-800.0, 60.0, 300.0, 500.0, 1000.0, 2500.0)


def _A(varphi: complex, omega: float) -> np.ndarray:
    return np.array([[0, 1, 0, 0], [0, varphi, 1, 1], [0, 0, 0, 0], [0, 0, 0, 1j * omega]], dtype=complex)


def _Phi(m: tuple[complex, ...]) -> np.ndarray:
    e, g1, g2, h0, h1, r = m
    return np.array([[1, g1, g2, h0], [0, e, g1, h1], [0, 0, 1, 0], [0, 0, 0, r]], dtype=complex)


def _varphis(omega: float) -> tuple[complex, ...]:
    # p (varphi = 0), chi (22), and a rotor with Theta1 close to Theta2 (the series branch)
    return (0j, 1j * omega * RATIO, 1j * omega * 0.9999)


@pytest.mark.parametrize("omega", OMEGAS)
def test_closed_form_transition_is_the_matrix_exponential(omega: float) -> None:
    for varphi in _varphis(omega):
        Phi = _Phi(harmonic_matrices(varphi, omega, TA))
        np.testing.assert_allclose(Phi, expm(_A(varphi, omega) * TA), rtol=0, atol=1e-13)


@pytest.mark.parametrize("omega", OMEGAS)
@pytest.mark.parametrize("poles", [(0.2865,) * 4, (0.2865, 0.2865, 0.2865, 0.6),
                                   (0.3, 0.4 + 0.2j, 0.4 - 0.1j, 0.7)])
def test_observer_eigenvalues_are_the_placed_poles(omega: float, poles: tuple[complex, ...]) -> None:
    """eig(Phi - l C) = the poles for every omega, p and chi; the gain equals Ackermann's."""
    C = np.array([1.0, 0, 0, 0])
    coeffs = np.poly(np.asarray(poles, dtype=complex))
    for varphi in _varphis(omega):
        m = harmonic_matrices(varphi, omega, TA)
        l = np.array(harmonic_gain(*m, *coeffs[1:]))
        Phi = _Phi(m)
        np.testing.assert_allclose(np.poly(Phi - np.outer(l, C)), coeffs, rtol=0, atol=1e-12)
        ack = ackermann_observer_gain(Phi, poles)
        np.testing.assert_allclose(l, ack, rtol=1e-9, atol=0)
        # the eigenvalues themselves (a quadruple pole is only determined to ~eps^(1/4))
        ev = list(np.linalg.eigvals(Phi - np.outer(l, C)))
        tol = 1e-3 if len(set(poles)) < len(poles) else 1e-8
        for pole in poles:
            nearest = min(ev, key=lambda z: abs(z - pole))
            assert abs(nearest - pole) < tol
            ev.remove(nearest)


def test_zero_speed_is_not_observable() -> None:
    m = harmonic_matrices(0j, 0.0, TA)
    with pytest.raises(ZeroDivisionError):
        harmonic_gain(*m, *np.poly([0.3] * 4)[1:])


@pytest.mark.parametrize("varphi_of", [lambda w: 0j, lambda w: 1j * w * RATIO])
def test_synchronous_response_solves_the_free_equation(varphi_of) -> None:
    omega, w = 700.0, 3.0 - 4.0j
    varphi = varphi_of(omega)
    xs, vs = synchronous_response(w, omega, varphi)
    # x_s e^{j omega t}: x'' = varphi x' + w e^{j omega t}
    assert abs((1j * omega) ** 2 * xs - (varphi * (1j * omega) * xs + w)) < 1e-12 * abs(w)
    assert vs == pytest.approx(1j * omega * xs)


def test_estimates_a_rotating_disturbance_with_the_measured_angle() -> None:
    """Exact discrete model of chi with a constant disturbance and an unbalance-like rotating one
    at a speed that ramps (constant within each period): the observer row with the synchronous
    state, turned to the measured angle at each sample as in ``estimation.observe``, estimates
    the rotor-fixed amplitude d = w e^{-j phi} and beta."""
    d_true, beta_true = 2.0 + 1.5j, -0.7 + 0.2j
    z = math.exp(-1250.0 * TA)
    row = new_observer_row(TA, (z, z, z), RATIO, z)
    obs = SubsystemObserver.view(row)
    W = OBSERVER.at("w")
    x = np.array([1e-5 + 0j, 0j])          # true (chi, chi')
    phi, omega, alpha = 0.3, 400.0, 2000.0
    phi_hat = phi                          # the observer's prediction of the angle at this sample
    for _ in range(400):
        varphi = 1j * omega * RATIO
        # truth over one period: no input, the disturbance turns with the true angle phi
        full = expm(_A(varphi, omega) * TA) @ np.array([x[0], x[1], beta_true, d_true * cmath.exp(1j * phi)])
        observer_discretize(row, omega, True)
        row[W] = row[W] * cmath.exp(1j * (phi - phi_hat))     # to the measured angle
        observer_correct(row, complex(x[0]), 0j)
        phi_hat = phi + omega * TA
        x = full[:2]
        # the true angle advances by omega Ta; a slowly wrong speed measurement would not matter
        phi = phi + omega * TA
        omega += alpha * TA                        # 400 -> 1200 rad/s over the run
    d_hat = obs.w * cmath.exp(-1j * phi_hat)
    assert abs(d_hat - d_true) < 1e-6 * abs(d_true)
    assert abs(obs.x[2] - beta_true) < 1e-6 * abs(beta_true)


def test_row_prediction_is_the_extended_transition() -> None:
    """observer_predict of an extended row is ``Phi x + b_d nu`` of the 4-state model; switched
    off, the row drops ``w`` and its column."""
    z = math.exp(-1250.0 * TA)
    row = new_observer_row(TA, (z, z, z), RATIO, z)
    observer_discretize(row, 500.0, True)
    obs = SubsystemObserver.view(row)
    x = (1e-5 + 2e-5j, 0.01 - 0.02j, 3.0 + 1j, -2.0 + 0.5j)
    obs.x = x[:3]
    row[OBSERVER.at("w")] = x[3]
    out = np.empty(3, dtype=complex)
    observer_predict(row, 4.0 - 1j, out)
    m = harmonic_matrices(1j * 500.0 * RATIO, 500.0, TA)
    full = _Phi(m) @ np.array(x) + np.array([m[2], m[1], 0, 0]) * (4.0 - 1j)
    np.testing.assert_allclose(out, full[:3], rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(obs.Phi4, _Phi(m), rtol=1e-14, atol=1e-18)
    # the row's gain is the closed form for its design polynomial (quadruple pole z)
    np.testing.assert_allclose(obs.L4, harmonic_gain(*m, *np.poly([z] * 4)[1:]), rtol=1e-12)
    observer_discretize(row, 500.0, False)
    assert obs.w == 0j and np.all(obs.Phi4[:, 3] == 0)


def test_spin_ramp_reference_is_consistent() -> None:
    """The spin ramp of the trajectory (for the speed-ramp scenario): omega from omega0 to `to`,
    phi its integral, omega' its derivative (finite differences); without a ramp exactly the
    constant speed."""
    from maglev_control.trajectory import Reference

    ref = Reference({"spin": {"omega0": 300.0, "phi0": 0.2, "ramp": {"start": 0.05, "duration": 0.2, "to": 600.0}}})
    t = np.linspace(0.0, 0.3, 3001)
    r, rd, rdd = ref.evaluate(t)
    assert rd[0, 5] == 300.0 and rd[-1, 5] == pytest.approx(600.0, abs=1e-12)
    assert r[0, 5] == pytest.approx(0.2)
    # phi at the end: 300 t + 300 (t - 0.05 - 0.1) after the ramp (the ramp's mean speed is 450)
    assert r[-1, 5] == pytest.approx(0.2 + 300.0 * 0.3 + 300.0 * (0.3 - 0.15), rel=1e-12)
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(r[:, 5], dt)[1:-1], rd[1:-1, 5], atol=1e-3)
    np.testing.assert_allclose(np.gradient(rd[:, 5], dt)[1:-1], rdd[1:-1, 5], atol=30.0)  # |omega'| <= 2812
    plain = Reference({"spin": {"omega0": 300.0, "phi0": 0.2}})
    rp, rdp, rddp = plain.evaluate(t)
    assert np.array_equal(rp[:, 5], 300.0 * t + 0.2) and np.all(rdp[:, 5] == 300.0) and np.all(rddp[:, 5] == 0.0)
