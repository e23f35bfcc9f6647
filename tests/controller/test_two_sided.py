"""The two-sided synchronous estimate and the pre-compensations of the mean-value law
(docs/design.md section 4.7): the extended observer's matrices, gains and eigenvalues against
the matrix exponential and Ackermann's formula, its reduction to the forward estimate, what the
held mean delivers of a rotating demand, exact tracking at the samples, and in the closed loop
the orbit bound on the 1000 rad/s orbit and the runout bound of force-free rotation."""
from __future__ import annotations

import cmath
import json
import math

import numpy as np
import pytest
from scipy.linalg import expm
from sync_loops import ALL_ON, HOLD, ORBIT_1000 as ORBIT, RUNOUT, W1000, fine_loop, two_sided_short_loops as short_loops

from maglev_control.builder import build_controller
from maglev_control.controller import DiscreteFlatnessController
from maglev_control.harmonic import mean_value_gain, sampled_precompensation
from maglev_control.observer import (
    OBSERVER,
    SubsystemObserver,
    ackermann_observer_gain,
    harmonic_matrices,
    new_observer_row,
    observer_correct,
    observer_discretize,
    observer_predict,
)
from maglev_shaft import ParameterError, ShaftParameters
from orchestrator.paper.unbalance import synchronous_component

P = ShaftParameters()
RATIO = P.Theta1 / P.Theta2
TA = 1e-3
OMEGAS = (-800.0, 60.0, 300.0, 500.0, 1000.0, 2500.0)
Z_OBS = math.exp(-1250.0 * TA)


def _A5(varphi: complex, omega: float) -> np.ndarray:
    """(22) extended by w' = j omega w and wb' = -j omega wb, both entering x''."""
    A = np.zeros((5, 5), dtype=complex)
    A[0, 1], A[1, 1], A[1, 2], A[1, 3], A[1, 4] = 1, varphi, 1, 1, 1
    A[3, 3], A[4, 4] = 1j * omega, -1j * omega
    return A


def _row(ratio: float, omega: float, poles: tuple[complex, ...] | None = None) -> np.ndarray:
    row = new_observer_row(TA, (Z_OBS,) * 3, ratio, Z_OBS)
    if poles is not None:
        row[OBSERVER.slice("coeffs5")] = np.poly(np.asarray(poles, dtype=complex))[1:]
    observer_discretize(row, omega, 2)
    return row


@pytest.mark.parametrize("omega", OMEGAS)
@pytest.mark.parametrize("poles", [None, (0.3, 0.4 + 0.2j, 0.4 - 0.1j, 0.7, 0.5), (0.2865, 0.2865, 0.2865, 0.5, 0.6)])
def test_two_sided_eigenvalues_are_the_placed_poles(omega: float, poles) -> None:
    """Phi of the row is exp(A Ta) of the 5-state model; the closed-form gain equals Ackermann's
    and places eig(Phi - l C) at the designed poles, for p, chi and Theta1 close to Theta2."""
    design = poles if poles is not None else (Z_OBS,) * 5
    C = np.zeros(5)
    C[0] = 1.0
    for ratio in (0.0, RATIO, 0.9999):
        obs = SubsystemObserver.view(_row(ratio, omega, poles))
        Phi, L = obs.Phi5, obs.L5
        np.testing.assert_allclose(Phi, expm(_A5(1j * omega * ratio, omega) * TA), rtol=0, atol=1e-13)
        np.testing.assert_allclose(L, ackermann_observer_gain(Phi, design), rtol=1e-8, atol=0)
        np.testing.assert_allclose(np.poly(Phi - np.outer(L, C)), np.poly(np.asarray(design, dtype=complex)),
                                   rtol=0, atol=1e-12)
        if poles is not None and len(set(poles)) == len(poles):
            ev = list(np.linalg.eigvals(Phi - np.outer(L, C)))
            for pole in poles:
                nearest = min(ev, key=lambda z: abs(z - pole))
                assert abs(nearest - pole) < 1e-8
                ev.remove(nearest)


def test_switching_back_to_the_forward_estimate_is_the_forward_row_bit_for_bit() -> None:
    """A row discretized two-sided and then forward only equals a row that was only ever forward
    (every entry, bit for bit); the backward state is dropped."""
    for ratio in (0.0, RATIO):
        a = new_observer_row(TA, (Z_OBS,) * 3, ratio, Z_OBS)
        observer_discretize(a, 700.0, 2)
        a[OBSERVER.slice("wb")] = 3.0 - 1j
        observer_discretize(a, 700.0, 1)
        b = new_observer_row(TA, (Z_OBS,) * 3, ratio, Z_OBS)
        observer_discretize(b, 700.0, 1)
        assert np.array_equal(a, b)
        assert SubsystemObserver.view(a).wb == 0j


def test_two_sided_row_without_backward_state_predicts_as_the_forward_row() -> None:
    """With wb = 0 the two-sided row's prediction is the forward row's (the extra column adds 0)."""
    fwd = new_observer_row(TA, (Z_OBS,) * 3, RATIO, Z_OBS)
    two = new_observer_row(TA, (Z_OBS,) * 3, RATIO, Z_OBS)
    observer_discretize(fwd, 500.0, 1)
    observer_discretize(two, 500.0, 2)
    for row in (fwd, two):
        row[OBSERVER.slice("x")] = (1e-5 + 2e-5j, 0.01 - 0.02j, 3.0 + 1j)
        row[OBSERVER.at("w")] = -2.0 + 0.5j
    out_f, out_t = np.empty(3, dtype=complex), np.empty(3, dtype=complex)
    observer_predict(fwd, 4.0 - 1j, out_f)
    observer_predict(two, 4.0 - 1j, out_t)
    assert np.array_equal(out_f, out_t)
    # Phi's common entries are the forward row's
    np.testing.assert_array_equal(SubsystemObserver.view(two).Phi4, SubsystemObserver.view(fwd).Phi4)
    np.testing.assert_allclose(SubsystemObserver.view(two).Phi5[:4, :4],
                               _A5_expm_block(500.0), rtol=0, atol=1e-13)


def _A5_expm_block(omega: float) -> np.ndarray:
    e, g1, g2, h0, h1, r = harmonic_matrices(1j * omega * RATIO, omega, TA)
    return np.array([[1, g1, g2, h0], [0, e, g1, h1], [0, 0, 1, 0], [0, 0, 0, r]], dtype=complex)


def test_estimates_forward_and_backward_amplitudes_with_the_measured_angle() -> None:
    """Exact 5-state model of chi with beta, d e^{j phi} and d_b e^{-j phi} at a ramping speed:
    the row, turned to the measured angle at each sample as in ``estimation.observe``, estimates
    d = w e^{-j phi}, d_b = wb e^{j phi} and beta."""
    d, db, beta = 2.0 + 1.5j, -0.8 + 0.6j, -0.7 + 0.2j
    row = new_observer_row(TA, (Z_OBS,) * 3, RATIO, Z_OBS)
    obs = SubsystemObserver.view(row)
    W, WB = OBSERVER.at("w"), OBSERVER.at("wb")
    x = np.array([1e-5 + 0j, 0j])
    phi, omega = 0.3, 400.0
    phi_hat = phi
    for _ in range(400):
        full = expm(_A5(1j * omega * RATIO, omega) * TA) @ np.array(
            [x[0], x[1], beta, d * cmath.exp(1j * phi), db * cmath.exp(-1j * phi)])
        observer_discretize(row, omega, 2)
        row[W] *= cmath.exp(1j * (phi - phi_hat))
        row[WB] *= cmath.exp(-1j * (phi - phi_hat))
        observer_correct(row, complex(x[0]), 0j)
        phi_hat = phi + omega * TA
        x = full[:2]
        phi += omega * TA
        omega += 2000.0 * TA
    assert abs(obs.w * cmath.exp(-1j * phi_hat) - d) < 1e-6 * abs(d)
    assert abs(obs.wb * cmath.exp(1j * phi_hat) - db) < 1e-6 * abs(db)
    assert abs(obs.x[2] - beta) < 1e-6 * abs(beta)


@pytest.mark.parametrize("n", [2, 3, 11])
@pytest.mark.parametrize("nu", [-2500.0, -1000.0, 300.0, 1000.0, 2000.0])
def test_mean_value_gain_is_the_fundamental_the_held_mean_delivers(n: int, nu: float) -> None:
    """Demand e^{j nu t}; the law's mean (10) over tau_i = i Ta/(n - 1), held over each period:
    the staircase's component at nu (integrated exactly per period) is G(nu), real."""
    taus = np.arange(n) * TA / (n - 1)
    K = 400
    tk = np.arange(K) * TA
    U = np.array([np.mean(np.exp(1j * nu * (t + taus))) for t in tk])
    # int_{t_k}^{t_k + Ta} U_k e^{-j nu t} dt, exactly
    comp = np.sum(U * np.exp(-1j * nu * tk) * (1 - np.exp(-1j * nu * TA)) / (1j * nu)) / (K * TA)
    assert comp.imag == pytest.approx(0.0, abs=1e-12)
    assert mean_value_gain(nu, TA, n) == pytest.approx(comp.real, rel=1e-12)
    if n == 11 and nu == 1000.0:
        assert mean_value_gain(nu, TA, n) == pytest.approx(0.9117, abs=1e-4)


@pytest.mark.parametrize("n", [3, 11])
@pytest.mark.parametrize("nu", [500.0, 1000.0, -1000.0, 2000.0])
def test_sampled_precompensation_tracks_a_rotation_exactly_at_the_samples(n: int, nu: float) -> None:
    """Double integrator x'' = U, U held over each period: from (R, kappa_v r'(0)) the mean (10)
    of kappa_a r'' keeps (x, x') at (r, kappa_v r') at every sample; the mean of r'' alone (or
    divided by G, the sinc^2 pre-compensation) does not."""
    kv, ka = sampled_precompensation(nu, TA, n)
    taus = np.arange(n) * TA / (n - 1)
    R = 7.5e-5

    def run(scale_a: float, scale_v: float) -> float:
        x, v = R + 0j, scale_v * 1j * nu * R
        worst = 0.0
        for k in range(200):
            t = k * TA
            U = scale_a * np.mean(-(nu ** 2) * R * np.exp(1j * nu * (t + taus)))
            x, v = x + v * TA + 0.5 * U * TA * TA, v + U * TA
            r, rd = R * cmath.exp(1j * nu * (t + TA)), 1j * nu * R * cmath.exp(1j * nu * (t + TA))
            worst = max(worst, float(abs(x - r)) / R, float(abs(v - scale_v * rd) / abs(rd)))
        return worst

    assert run(ka, kv) < 1e-10           # rounding over 200 periods
    assert run(1.0, 1.0) > 1e-2
    assert run(1.0 / mean_value_gain(nu, TA, n), 1.0) > 1e-2


# ----------------------------------------------------------------------------- closed loop
def orbit_measures(rows, settle=0.05):
    """Steady orbit error (max, as the orbit metric) and its forward and backward synchronous
    parts (as orchestrator.paper.unbalance.orbit_whirl_parts) [m]."""
    m = rows[:, 0] >= settle - 1e-12
    err = (rows[:, 1] - rows[:, 3]) + 1j * (rows[:, 2] - rows[:, 4])
    return (float(np.abs(err[m]).max()), abs(synchronous_component(rows[:, 0], err, rows[:, 7], settle)),
            abs(synchronous_component(rows[:, 0], err, rows[:, 7], settle, -1)))


def test_two_sided_estimate_with_the_precompensations_reaches_the_orbit_bound():
    """unbalance-1000 (1000 rad/s, e = 2.5 um): the forward estimate leaves a steady orbit error
    above 15 um with a backward part above 4 um; with the two-sided estimate, the sampled
    pre-compensation and the force mean below 5 um, the backward part below 0.5 um."""
    today = orbit_measures(fine_loop(ORBIT, 2.5e-6, W1000, {"harmonic": 1}))
    assert today[0] > 15e-6 and today[2] > 4e-6
    err, fw, bw = orbit_measures(fine_loop(ORBIT, 2.5e-6, W1000, ALL_ON))
    assert err < 5e-6
    assert bw < 0.5e-6 and fw < 1e-6


#: backward whirl only in p: Y ~ cos(phi), Z ~ -sin(phi)
RUNOUT_BACK = {**{f"runout1_{s}": 2e-6 for s in ("Y_mv", "Y_mh", "Z_mv", "Z_mh")},
               "runout1_phase_Z_mv": math.pi / 2, "runout1_phase_Z_mh": math.pi / 2}


def _force_parts(rows, start=0.1):
    F = rows[:, 5] + 1j * rows[:, 6]
    return (synchronous_component(rows[:, 0], F, rows[:, 7], start),
            synchronous_component(rows[:, 0], F, rows[:, 7], start, -1))


@pytest.mark.parametrize("runout", [RUNOUT, RUNOUT_BACK])
def test_force_free_two_sided_estimate_is_insensitive_to_runout(runout):
    """Hold the centre at 500 rad/s, e = 5 um (m e omega^2 = 7.5 N), 2 um of 1x runout: force-free
    rotation with the two-sided estimate changes the synchronous bearing force (forward and
    backward) by less than 10 % of m e omega^2; with the forward estimate alone the backward half
    of the runout is tracked into a backward bearing force above that."""
    mew2 = P.m * 5e-6 * 500.0 ** 2
    two = {"harmonic": 2, "harmonic_backward": 1}
    base = _force_parts(fine_loop(HOLD, 5e-6, 500.0, two, T=0.2, N=2))
    with_r = _force_parts(fine_loop(HOLD, 5e-6, 500.0, two, runout, T=0.2, N=2))
    assert abs(with_r[0] - base[0]) < 0.1 * mew2 and abs(with_r[1] - base[1]) < 0.1 * mew2
    one = {"harmonic": 2}
    base1 = _force_parts(fine_loop(HOLD, 5e-6, 500.0, one, T=0.2, N=2))
    with1 = _force_parts(fine_loop(HOLD, 5e-6, 500.0, one, runout, T=0.2, N=2))
    assert abs(with1[1] - base1[1]) > 0.1 * mew2


def test_options_off_and_inactive_leave_the_loop_bit_for_bit():
    """Below the minimum speed the two-sided estimate is inactive, and without an orbit the
    pre-compensation has nothing to act on: the loop is bit-identical to harmonic = 0."""
    traj = {"Y": {"initial": 0.0, "moves": [{"start": 0.005, "duration": 0.005, "to": 1e-4}]}}
    a = fine_loop(traj, 0.0, 0.0, {}, T=0.02, N=1)
    b = fine_loop(traj, 0.0, 0.0, {"harmonic": 1, "harmonic_backward": 1, "sync_precomp": 2}, T=0.02, N=1)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("force_mean", [0, 1])
def test_force_mean_holds_the_mean_force_of_the_law(force_mean):
    """force_mean: the mean force (2) of the constant currents over the predicted gaps equals the
    mean of the law's pair forces on the sub-samples (on a period in which the gaps change); the
    mean of the currents (11) does not."""
    c = build_controller({"force_mean": force_mean}, "current")
    assert isinstance(c, DiscreteFlatnessController)
    model = c.model
    q_hat = np.array([0.0, 8e-5, -6e-5, 0.0, 0.0, 0.0])
    v_hat = np.array([0.0, -0.08, 0.05, 0.0, 0.0, 0.0])
    beta = np.zeros(5)
    _, q, v, a = c.predict(0.0, q_hat, v_hat)
    I_law, _, gaps = c.subsample_currents(q, v, a, beta)
    F_law = model.pair_forces(model.coil_forces(I_law, gaps)).mean(axis=0)
    coil = c.control(0.0, q_hat, v_hat, beta).coil
    F_held = model.pair_forces(model.coil_forces(np.tile(coil, (len(gaps), 1)), gaps)).mean(axis=0)
    radial = slice(1, 5)
    if force_mean:
        np.testing.assert_allclose(F_held[radial], F_law[radial], rtol=1e-12, atol=1e-9)
    else:
        assert np.max(np.abs(F_held[radial] - F_law[radial])) > 1e-3 * np.max(np.abs(F_law[radial]))


def test_bad_precompensation_mode_is_refused():
    with pytest.raises(ParameterError, match="sync_precomp = 3 must be 0"):
        build_controller({"sync_precomp": 3}, "current")


_UNCOMPILED = """
import json, sys
sys.path.insert(0, "tests/controller")
from maglev_shaft._jit import JIT_ENABLED
import sync_loops as t
print(json.dumps({"jit": JIT_ENABLED, "loops": t.two_sided_short_loops()}))
"""


def test_compiled_and_python_paths_agree():
    """One form per equation: the two-sided estimate, the pre-compensation and the force mean
    compiled and as plain Python (``MAGLEV_JIT=0``) give the same loops."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", _UNCOMPILED], cwd=root, env=dict(os.environ, MAGLEV_JIT="0"),
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["jit"] is False
    for a, b in zip(res["loops"], short_loops(), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        scale = np.abs(b).max(axis=0)
        live = scale > 1e-12 * scale.max()
        assert np.max(np.abs(a - b)[:, live] / scale[live]) < 1e-9
