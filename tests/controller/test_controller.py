"""Tests of the discrete controller and observer (paper sections 3-5), without FMI."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from closed_loop_helpers import Q_, R_, S_, T_, U_, V_, closed_loop, fig2_moves
from scipy.linalg import expm

from maglev_control import (
    MEAN_VALUE,
    QUASI_CONTINUOUS,
    ControllerSettings,
    DiscreteFlatnessController,
    Reference,
    TrajectoryError,
)
from maglev_control.observer import (
    SubsystemObserver,
    ackermann_observer_gain,
    continuous_error_matrix,
    continuous_observer_gains,
    discrete_matrices,
    printed_observer_gains_28,
)
from maglev_control.trajectory import polynomial_p
from maglev_shaft import AirGapClosedError, ShaftModel, ShaftParameters

P = ShaftParameters()
M = ShaftModel(P)
RATIO = P.Theta1 / P.Theta2


# ---------------------------------------------------------------- observer design (section 5)
def _designed(poles):
    c2, c1, c0 = np.poly(poles)[1:]
    return (c0, c1, c2)


@pytest.mark.parametrize("omega", [0.0, 100.0, 500.0, 2000.0])
def test_corrected_continuous_gains_give_designed_polynomial(omega):
    poles = np.array([-800.0, -1000.0 + 300j, -1200.0 - 100j])   # complex, not conjugate (footnote 3)
    c = _designed(poles)
    phi = 1j * omega * RATIO
    A_cl = continuous_error_matrix(continuous_observer_gains(c, phi), phi)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A_cl)), np.sort_complex(poles), rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("omega", [0.0, 500.0])
def test_printed_eq28_does_not_give_designed_polynomial(omega):
    """Regression test for the erratum (docs/design.md section 5)."""
    poles = np.array([-800.0, -1000.0, -1200.0])
    c = _designed(poles)
    phi = 1j * omega * RATIO
    eig = np.linalg.eigvals(continuous_error_matrix(printed_observer_gains_28(c, phi), phi))
    assert not np.allclose(np.sort_complex(eig), np.sort_complex(poles), rtol=1e-3)


@pytest.mark.parametrize("omega", [0.0, 37.0, 500.0, 3000.0])
def test_discrete_matrices_closed_form_equal_matrix_exponential(omega):
    Ta = 1e-3
    phi = 1j * omega * RATIO
    A = np.array([[0, 1, 0], [0, phi, 1], [0, 0, 0]], dtype=complex)
    Phi, bd = discrete_matrices(phi, Ta)
    assert np.allclose(Phi, expm(A * Ta), rtol=1e-13, atol=1e-18)
    # b_d = int_0^Ta exp(A (Ta - s)) b ds from the augmented-matrix exponential
    Aug = np.zeros((4, 4), dtype=complex)
    Aug[:3, :3] = A
    Aug[:3, 3] = [0, 1, 0]
    assert np.allclose(bd, expm(Aug * Ta)[:3, 3], rtol=1e-12, atol=1e-20)


@pytest.mark.parametrize("omega", [0.0, 500.0])
def test_discrete_observer_has_exactly_the_placed_eigenvalues(omega):
    Ta = 1e-3
    z = math.exp(-1250.0 * Ta)
    for poles in [(z, z, z), (0.3, 0.2 + 0.1j, 0.25 - 0.05j)]:
        obs = SubsystemObserver(Ta, poles, RATIO)
        obs.update(0j, 0j, omega)          # sets omega
        eig = np.linalg.eigvals(obs.error_matrix())
        # triple poles are ill-conditioned: compare characteristic polynomials instead
        assert np.allclose(np.poly(eig), np.poly(np.array(poles)), atol=1e-9)


def test_ackermann_places_complex_poles():
    Phi, _ = discrete_matrices(1j * 27.0, 1e-3)
    poles = [0.5, 0.4 + 0.2j, 0.1 - 0.3j]
    L = ackermann_observer_gain(Phi, poles)
    eig = np.linalg.eigvals(Phi - np.outer(L, [1, 0, 0]))
    assert np.allclose(np.sort_complex(eig), np.sort_complex(np.array(poles)), atol=1e-9)


def test_observer_error_converges_on_exact_model():
    """Feeding the observer the exact discrete model's outputs: the error decays geometrically."""
    Ta = 1e-3
    omega = 500.0
    obs = SubsystemObserver(Ta, (0.3, 0.3, 0.3), RATIO)
    Phi, bd = discrete_matrices(1j * omega * RATIO, Ta)
    x = np.array([1e-4 + 2e-4j, 0.05 - 0.02j, 3.0 + 1.0j])   # true state with a disturbance
    obs.reset(0j)
    for k in range(40):
        nu = complex(10 * math.sin(k), 5 * math.cos(k))
        obs.update(complex(x[0]), nu, omega)
        x = Phi @ x + bd * nu
    assert abs(obs.x[0] - x[0]) < 1e-12 and abs(obs.x[1] - x[1]) < 1e-9 and abs(obs.x[2] - x[2]) < 1e-6


# ---------------------------------------------------------------- trajectories (9)
def test_polynomial_p_boundary_conditions():
    p, dp, ddp = polynomial_p(np.array([0.0, 1.0, 0.5, -1.0, 2.0]))
    assert p.tolist() == [0.0, 1.0, 0.5, 0.0, 1.0]
    assert dp[0] == dp[1] == ddp[0] == ddp[1] == 0.0
    assert dp[2] == pytest.approx(30 * 0.25 * 0.25)   # 30 t^2 (1-t)^2 at 1/2


def test_trajectory_derivatives_match_finite_differences():
    spec = {"X": {"initial": 1e-5, "moves": [{"start": 0.004, "duration": 0.003, "to": 1e-4}]},
            "Y": {"initial": -1e-4, "moves": fig2_moves(3)},
            "ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0},
            "spin": {"omega0": 500.0, "phi0": 0.3}}
    ref = Reference(json.dumps(spec))
    t = np.linspace(0.0005, 0.06, 400)
    h = 1e-7
    r, rd, rdd = ref.evaluate(t)
    rp, rdp, _ = ref.evaluate(t + h)
    rm, rdm, _ = ref.evaluate(t - h)
    assert np.allclose(rd, (rp - rm) / (2 * h), rtol=1e-5, atol=1e-9)
    assert np.allclose(rdd, (rdp - rdm) / (2 * h), rtol=1e-4, atol=1e-3)
    # spin phi_ref = omega0 t + phi0
    assert np.allclose(r[:, 5], 500.0 * t + 0.3)


def test_ellipse_reaches_full_radius_at_t_star():
    ref = Reference({"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0}})
    t = np.linspace(0.04, 0.1, 300)
    r, _, _ = ref.evaluate(t)
    assert np.allclose((r[:, 1] / 5e-5) ** 2 + (r[:, 2] / 1e-4) ** 2, 1.0, rtol=1e-12)
    r0, rd0, rdd0 = ref.evaluate(0.0)
    assert np.all(r0[:5] == 0) and np.all(rd0[:5] == 0)


def test_moves_are_rest_to_rest_between_set_points():
    ref = Reference({"Y": {"initial": -1e-4, "moves": fig2_moves()}})
    r, rd, _ = ref.evaluate(np.array([0.0, 0.004, 0.0101, 0.0149, 0.0201, 0.1]))
    assert np.allclose(r[:, 1], [-1e-4, -1e-4, 1e-4, 1e-4, -1e-4, -1e-4], atol=1e-18)
    assert np.allclose(rd[:, 1], 0.0)


@pytest.mark.parametrize("spec, words", [
    ('{"Y": {"initial": 0, "movs": []}}', "movs"),
    ('{"Yy": {}}', "Yy"),
    ('{"Y": {"moves": [{"start": 0, "duration": 0, "to": 1}]}}', "duration"),
    ('{"Y": {"moves": [{"start": 0, "duration": 2, "to": 1}, {"start": 1, "duration": 1, "to": 0}]}}', "overlap"),
    ('{"ellipse": {"t_star": 0.04, "r_y": "big", "r_z": 1, "Omega": 1}}', "r_y"),
    ('{"Y": ', "JSON"),
    ('[1, 2]', "object"),
    ('{"spin": {"omega0": NaN}}', "finite"),
])
def test_bad_trajectories_are_refused_with_a_clear_message(spec, words):
    with pytest.raises(TrajectoryError, match=words):
        Reference(spec)


# ---------------------------------------------------------------- law and discretization (5)-(12)
def _random_state(rng):
    q = np.concatenate([rng.uniform(-1e-4, 1e-4, 3), rng.uniform(-4e-4, 4e-4, 2), [0.0]])
    v = np.concatenate([rng.uniform(-0.02, 0.02, 3), rng.uniform(-0.1, 0.1, 2), [rng.uniform(0, 800)]])
    return q, v


def test_subsample_allocation_round_trip_and_one_coil_per_pair():
    """Sub-sample currents (8) reproduce the demanded accelerations through the plant model."""
    rng = np.random.default_rng(7)
    ref = Reference({"Y": {"initial": -1e-4, "moves": fig2_moves(2)}, "spin": {"omega0": 300.0}})
    ctl = DiscreteFlatnessController(M, ref, ControllerSettings(beta_feedback=False))
    for _ in range(50):
        q_hat, v_hat = _random_state(rng)
        t = rng.uniform(0.0, 0.03)
        _, q, v, a = ctl.predict(t, q_hat, v_hat)
        I, D, gaps = ctl.subsample_currents(q, v, a, np.zeros(5))
        assert np.all(I >= 0.0)
        assert np.all(np.minimum(I[:, 0::2], I[:, 1::2]) == 0.0)   # one coil per pair
        for j in range(len(q)):
            F = M.pair_forces(M.coil_forces(I[j], gaps[j]))
            acc = M.accelerations(q[j], v[j], F, D[j])
            assert np.allclose(acc, a[j], rtol=1e-9, atol=1e-9 * np.abs(a[j]).max())


def test_predicted_error_follows_error_dynamics():
    """predict() propagates e with exp(A_e tau) of (12): compare with the analytic double-pole solution."""
    s0 = 500.0
    ref = Reference({})
    ctl = DiscreteFlatnessController(M, ref, ControllerSettings(s0=s0))
    q_hat = np.array([1e-5, -2e-5, 3e-5, 1e-4, -1e-4, 0.0])
    v_hat = np.array([1e-3, 0.0, -2e-3, 0.0, 1e-2, 0.0])
    _, q, v, a = ctl.predict(0.0, q_hat, v_hat)
    tau = ctl.taus[:, None]
    e = np.exp(-s0 * tau) * (q_hat + (v_hat + s0 * q_hat) * tau)      # e0 + (e1 + s0 e0) tau, times exp
    ed = np.exp(-s0 * tau) * (v_hat - s0 * (v_hat + s0 * q_hat) * tau)
    assert np.allclose(q, e, rtol=1e-10, atol=1e-18)
    assert np.allclose(v, ed, rtol=1e-10, atol=1e-15)
    assert np.allclose(a, -2 * s0 * ed - s0 ** 2 * e, rtol=1e-9, atol=1e-9)
    assert ctl.taus[0] == 0.0 and ctl.taus[-1] == pytest.approx(1e-3) and len(ctl.taus) == 11


def test_mean_value_with_one_subsample_equals_quasi_continuous():
    rng = np.random.default_rng(3)
    ref = Reference({"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0},
                     "spin": {"omega0": 500.0}})
    mean1 = DiscreteFlatnessController(M, ref, ControllerSettings(n_sub=1, discretization=MEAN_VALUE))
    quasi = DiscreteFlatnessController(M, ref, ControllerSettings(n_sub=11, discretization=QUASI_CONTINUOUS))
    mean11 = DiscreteFlatnessController(M, ref, ControllerSettings(n_sub=11, discretization=MEAN_VALUE))
    differs = False
    for _ in range(20):
        q, v = _random_state(rng)
        t = rng.uniform(0, 0.06)
        b = rng.normal(size=5)
        u1 = mean1.control(t, q, v, b)
        uq = quasi.control(t, q, v, b)
        assert np.array_equal(u1[0], uq[0]) and u1[1] == uq[1]
        differs |= not np.allclose(mean11.control(t, q, v, b)[0], uq[0], rtol=1e-3)
    assert differs


def test_current_limit_clips_and_counts():
    rows, outs, ctl = closed_loop({"Y": {"initial": -1e-4, "moves": fig2_moves(1)}},
                                  q0=np.array([0, -1e-4, 0, 0, 0, 0.0]), T=0.012,
                                  settings=ControllerSettings(i_max=2.5))
    assert ctl.n_saturated > 0
    assert rows[:, U_].max() <= 2.5
    assert any(o.saturated for o in outs)


def test_settings_are_validated():
    with pytest.raises(ValueError, match="n_sub"):
        DiscreteFlatnessController(M, Reference({}), ControllerSettings(n_sub=0))
    with pytest.raises(ValueError, match="Ta"):
        DiscreteFlatnessController(M, Reference({}), ControllerSettings(Ta=-1.0))
    with pytest.raises(ValueError, match="discretization"):
        DiscreteFlatnessController(M, Reference({}), ControllerSettings(discretization=2))


# ---------------------------------------------------------------- closed loop in process
def test_closed_loop_tracks_fig2_transition_and_mean_value_beats_quasi_continuous():
    traj = {"Y": {"initial": -1e-4, "moves": fig2_moves()}}
    q0 = np.array([0, -1e-4, 0, 0, 0, 0.0])
    mean, _, _ = closed_loop(traj, q0=q0, T=0.04)
    quasi, _, _ = closed_loop(traj, q0=q0, T=0.04, disc=lambda t: QUASI_CONTINUOUS)
    err_mean = np.abs(mean[:, Q_][:, 1] - mean[:, R_][:, 1]).max()
    err_quasi = np.abs(quasi[:, Q_][:, 1] - quasi[:, R_][:, 1]).max()
    assert err_mean < 20e-6                    # tracks the 200 um transitions
    assert err_mean < 0.5 * err_quasi          # the paper's claim
    assert mean[:, U_].max() < quasi[:, U_].max()
    # only one coil of each pair is on in the quasi-continuous loop (no bias currents)
    Uq = quasi[:, U_]
    assert np.all(np.minimum(Uq[:, 0::2], Uq[:, 1::2]) == 0.0)


def test_hover_from_rest_settles_at_centre_with_hover_current():
    rows, outs, _ = closed_loop({}, T=0.05)
    assert np.abs(rows[-10:, Q_][:, :5]).max() < 1e-9
    hover = M.hover_currents()
    assert np.allclose(rows[-1, U_], hover, rtol=1e-6, atol=1e-9)


def test_observer_estimates_converge_in_closed_loop():
    traj = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0}, "spin": {"omega0": 500.0}}
    rows, outs, _ = closed_loop(traj, omega0=500.0, T=0.06)
    # estimate for t_{k+1} (outs[k]) vs true state at t_{k+1} (rows[k+1])
    est = np.array([o.q_hat for o in outs[:-1]])
    vel = np.array([o.v_hat for o in outs[:-1]])
    true_q = rows[1:, Q_][:, :5]
    true_v = rows[1:, V_][:, :5]
    late = slice(20, None)
    assert np.abs(est[late] - true_q[late]).max() < 0.5e-6
    assert np.abs(vel[late, :3] - true_v[late, :3]).max() < 2e-3
    orbit_err = np.hypot(rows[:, S_][:, 0] - rows[:, R_][:, 1], rows[:, S_][:, 2] - rows[:, R_][:, 2])
    assert orbit_err[rows[:, T_] >= 0.05].max() < 10e-6


def test_beta_feedback_removes_steady_error_under_model_mismatch():
    # 20 % too heavy a model (a 20 % k error behaves alike; both compounded to a loop gain of
    # 1.5 leave the loop in a sustained oscillation at s0 = 500 rad/s)
    ctl_params = P.with_values(m=P.m * 1.2)
    traj = {"Y": {"initial": 0.0, "moves": [{"start": 0.005, "duration": 0.005, "to": 5e-5}]}}
    with_b, _, _ = closed_loop(traj, T=0.06, controller_params=ctl_params)
    without, _, _ = closed_loop(traj, T=0.06, controller_params=ctl_params,
                                settings=ControllerSettings(beta_feedback=False))
    e_with = abs(with_b[-1, Q_][1] - 5e-5)
    e_without = abs(without[-1, Q_][1] - 5e-5)
    assert e_with < 0.01e-6
    # without beta feedback a static error of several um remains (the gravity mismatch alone
    # asks for -k0 e = -g/6, i.e. e = g/(6 s0^2) = 6.5 um)
    assert e_without > 5e-6


def test_prediction_beyond_a_magnet_gives_bounded_currents_not_an_error():
    """An unstable loop can predict the shaft beyond a magnet (the real one rests on the backup
    bearing): the law stays defined, the currents stay finite and within the limit."""
    ctl = DiscreteFlatnessController(M, Reference({}), ControllerSettings())
    q = np.array([0.0, 0.7e-3, 0.0, 0.0, 0.0, 0.0])            # 0.2 mm past the vy_p/hy_p magnets
    v = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    law = ctl.control(0.0, q, v, np.zeros(5))
    assert np.all(np.isfinite(law.coil)) and np.all(np.isfinite(law.nu))
    assert law.coil.max() <= 8.0 and law.saturated
    with pytest.raises(AirGapClosedError):
        M.checked_air_gaps(q)                                 # the plant's check still refuses it


def test_error_transition_is_the_matrix_exponential() -> None:
    """(12): the closed form of exp(A_e tau) equals scipy's expm for the double pole at -s0."""
    from maglev_control.controller import error_transition

    for s0 in (100.0, 500.0, 600.0):
        A_e = np.array([[0.0, 1.0], [-s0 * s0, -2.0 * s0]])
        for tau in (0.0, 1e-4, 5e-4, 1e-3, 2e-3):
            np.testing.assert_allclose(error_transition(s0, tau), expm(A_e * tau), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("coord, move, coil", [
    ("Y", {"Y": {"initial": 0.0, "moves": [{"start": 0.01, "duration": 0.005, "to": 1.0}]}}, "vy_p"),
    ("X", {"X": {"initial": 0.0, "moves": [{"start": 0.02, "duration": 0.01, "to": -2e-3}]}}, "x_n"),
    ("theta", {"theta": {"initial": 0.0, "moves": [{"start": 0.0, "duration": 0.01, "to": 0.01}]}}, "hy_n"),
    ("Z", {"ellipse": {"t_star": 0.04, "r_y": 1e-4, "r_z": 8e-4, "Omega": 500.0}}, "vz"),
])
def test_trajectory_leaving_the_air_gaps_is_refused_at_initialization(coord, move, coil):
    """A 1 m move in a 0.5 mm air gap ran to rc 0 on main (touchdown, saturated coils); now
    one line naming the coordinate, the coil and the first time it leaves."""
    from maglev_control.builder import build_controller
    from maglev_control.trajectory import Reference, TrajectoryError

    with pytest.raises(TrajectoryError) as info:
        build_controller({"trajectory": json.dumps(move)}, "current")
    msg = str(info.value)
    assert "\n" not in msg and f"{coord} = " in msg and f"coil {coil}" in msg
    t_exit = float(msg.split("first at t = ")[1].split(" s")[0])
    # the reference is inside every gap just before and outside just after the reported time
    from maglev_shaft import ShaftModel, ShaftParameters

    model = ShaftModel(ShaftParameters())
    ref = Reference(move)

    def min_gap(t: float) -> float:
        q = ref.evaluate(np.array([t]))[0][0, :5]
        return float(np.min(model.sigma - model.S[:, :5] @ q))

    assert min_gap(t_exit * (1 - 1e-5) - 1e-9) > 0.0 > min_gap(t_exit * (1 + 1e-5) + 1e-9)


def test_trajectories_inside_the_gaps_are_accepted():
    from maglev_control.builder import build_controller

    build_controller({"trajectory": json.dumps({
        "Y": {"initial": -1e-4, "moves": [{"start": 0.005, "duration": 0.005, "to": 1e-4}]},
        "ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0}})}, "current")


# ---------------------------------------------------------------- observer input nu (30)
def test_nu_reading_law_is_the_mean_of_the_laws_accelerations_and_differs_from_applied():
    """``nu_reading = 1``: nu is the mean of the law's accelerations (6) on the sub-samples less
    beta; the default reading (applied currents at the predicted positions) differs from it
    wherever the currents are clipped or the shaft moves within the period."""
    from maglev_control.controller import NU_APPLIED, NU_LAW

    traj = {"Y": {"initial": -1e-4, "moves": fig2_moves(2)}}
    law = DiscreteFlatnessController(M, Reference(traj), ControllerSettings(nu_reading=NU_LAW, i_max=5.0))
    applied = DiscreteFlatnessController(M, Reference(traj), ControllerSettings(nu_reading=NU_APPLIED, i_max=5.0))
    rng = np.random.default_rng(3)
    diffs = []
    for _ in range(20):
        q, v, b = rng.normal(0, 1e-4, 6), rng.normal(0, 2e-2, 6), rng.normal(0, 1.0, 5)
        t = rng.uniform(0.004, 0.012)
        _, _, _, a = law.predict(t, q, v)
        expected = a[:, :5].mean(axis=0) - b
        got = law.control(t, q, v, b).nu
        assert np.allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
        diffs.append(np.abs(applied.control(t, q, v, b).nu - got).max())
    assert max(diffs) > 1e-3 * np.abs(expected).max()
    with pytest.raises(ValueError, match="nu_reading"):
        ControllerSettings(nu_reading=2).validate()


def test_measurement_fields_are_the_sensor_names_in_order() -> None:
    # the controller slave builds a Measurement positionally from its inputs SENSOR_NAMES
    from dataclasses import fields

    from maglev_control.controller import Measurement
    from maglev_shaft import SENSOR_NAMES

    assert tuple(f.name for f in fields(Measurement))[:len(SENSOR_NAMES)] == SENSOR_NAMES
    y = Measurement.of_signals(float(i) for i in range(len(SENSOR_NAMES)))
    assert y.signals() == tuple(float(i) for i in range(len(SENSOR_NAMES)))


def test_non_finite_prediction_is_refused_with_one_exception() -> None:
    ctl = DiscreteFlatnessController(M, Reference({"Y": {"initial": -1e-4}}), ControllerSettings())
    q = np.zeros(6)
    q[1] = np.nan
    with pytest.raises(AirGapClosedError, match="non-finite"):
        ctl.control(0.0, q, np.zeros(6), np.zeros(5))
