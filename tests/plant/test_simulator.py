"""Tests of the plant integrator ShaftSimulator (no FMI).

Expected values are analytic solutions written in this file (free fall, precession, R-L rise,
static deflection) or an independent adaptive DOP853 reference (scipy ``solve_ivp``).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from maglev_plant import InitialState, PlantEffects, PlantInputs, ShaftSimulator, SimulationError
from maglev_plant.simulator import Mode
from maglev_shaft import COILS, N_COILS, BackupBearings, ParameterError, ShaftModel, ShaftParameters

G = 9.81
M = 6.0
THETA1, THETA2 = 3.0e-3, 5.5e-2
L_FV, L_FH = 0.11, 0.13
L_MV, L_MH = 0.135, 0.155
TA = 1.0e-3
IDX = {c: n for n, c in enumerate(COILS)}


def zero_inputs() -> PlantInputs:
    return PlantInputs(coil=np.zeros(N_COILS), D_phi=0.0, F_dist=np.zeros(3))


# ---------------------------------------------------------------------- free fall and touchdown
def test_free_fall_then_touchdown_and_rest() -> None:
    sim = ShaftSimulator(ShaftParameters())
    inputs = zero_inputs()
    clearance = BackupBearings().clearance_radial
    k_td = BackupBearings().k_td
    t_touch = math.sqrt(2.0 * clearance / G)          # Y(t) = -g t^2/2 reaches -clearance
    n_free = int(t_touch / TA)                        # last sample before touchdown
    assert 5 <= n_free < 10
    for k in range(1, 101):
        sim.step(TA, inputs)
        t = k * TA
        assert np.all(np.isfinite(sim.x))
        if k <= n_free:
            assert abs(sim.q[1] - (-G * t * t / 2.0)) < 1e-12
            assert abs(sim.v[1] - (-G * t)) < 1e-12
            assert not sim.touchdown
        # the fall is a pure translation in y: nothing else moves, exactly
        assert sim.q[0] == 0.0 and sim.q[2] == 0.0 and sim.q[3] == 0.0 and sim.q[5] == 0.0
        assert sim.v[0] == 0.0 and sim.v[2] == 0.0
    # at rest on the backup bearings after 100 ms
    assert sim.touchdown
    Y, theta = sim.q[1], sim.q[4]
    assert np.max(np.abs(sim.v)) < 1e-5
    # static deflection: plane v carries m g l_fh / (l_fv + l_fh), plane h m g l_fv / (l_fv + l_fh)
    d_v = M * G * L_FH / (L_FV + L_FH) / k_td
    d_h = M * G * L_FV / (L_FV + L_FH) / k_td
    pen_v = -(Y + L_FV * theta) - clearance
    pen_h = -(Y - L_FH * theta) - clearance
    assert pen_v == pytest.approx(d_v, rel=0.05)
    assert pen_h == pytest.approx(d_h, rel=0.05)


def test_stage_count_includes_the_pass_a_contact_aborted() -> None:
    """``steps`` counts every Runge-Kutta stage evaluated: a free-flight step ``ceil(Ta/h_step)``
    DOP853 steps of 12 stages; the step that meets the backup bearing the stages of its aborted
    free-flight pass (at least one) plus the retry's ``ceil(Ta/h_contact)`` steps."""
    from maglev_plant.dop853_tableau import N_STAGES

    sim = ShaftSimulator(ShaftParameters())
    inputs = zero_inputs()
    free = math.ceil(TA / sim.h_step - 1e-9) * N_STAGES
    retry = math.ceil(TA / sim.h_contact - 1e-9) * N_STAGES
    counts = []
    while not sim.touchdown:
        before = sim.steps
        sim.step(TA, inputs)
        counts.append(sim.steps - before)
    assert len(counts) >= 2 and all(c == free for c in counts[:-1])
    assert retry < counts[-1] <= retry + free


def test_axial_stays_still_without_axial_force() -> None:
    sim = ShaftSimulator(ShaftParameters(), initial=InitialState(v=np.array([0, 0, 0.01, 0.1, -0.1, 300.0])))
    inputs = zero_inputs()
    inputs.coil[IDX["vy_p"]] = 1.0
    inputs.coil[IDX["hz_n"]] = 0.5
    for _ in range(60):                                # includes touchdown
        sim.step(TA, inputs)
        assert sim.q[0] == 0.0 and sim.v[0] == 0.0


def test_axial_free_fall_with_axial_gravity() -> None:
    p = ShaftParameters().with_values(g_x=-9.81, g_y=0.0)
    sim = ShaftSimulator(p)
    t_touch = math.sqrt(2.0 * BackupBearings().clearance_axial / G)
    for k in range(1, int(t_touch / TA) + 1):
        sim.step(TA, zero_inputs())
        t = k * TA
        assert abs(sim.q[0] + G * t * t / 2.0) < 1e-12
        assert np.all(sim.q[1:] == 0.0)
    for _ in range(50):
        sim.step(TA, zero_inputs())
    assert sim.touchdown
    assert -sim.q[0] - BackupBearings().clearance_axial == pytest.approx(M * G / BackupBearings().k_td, rel=0.05)


def test_constant_disturbance_force_and_motor_torque() -> None:
    p = ShaftParameters().with_values(g_y=0.0)
    sim = ShaftSimulator(p)
    F = np.array([1.2, -0.6, 3.0])
    D = 0.03
    inputs = PlantInputs(coil=np.zeros(N_COILS), D_phi=D, F_dist=F)
    for k in range(1, 11):
        sim.step(TA, inputs)
        t = k * TA
        np.testing.assert_allclose(sim.q[:3], F / M * t * t / 2.0, rtol=1e-12, atol=1e-18)
        assert sim.v[5] == pytest.approx(D / THETA1 * t, rel=1e-12)
        assert sim.q[5] == pytest.approx(D / THETA1 * t * t / 2.0, rel=1e-12)


# ---------------------------------------------------------------------- gyroscopics
def test_gyroscopic_precession() -> None:
    p = ShaftParameters().with_values(g_y=0.0)
    omega0 = 500.0
    psi_d0, theta_d0 = 4e-3, -3e-3
    psi0, theta0 = 1e-4, -2e-4
    init = InitialState(q=np.array([0, 0, 0, psi0, theta0, 0.0]),
                        v=np.array([0, 0, 0, psi_d0, theta_d0, omega0]))
    sim = ShaftSimulator(p, initial=init)
    lam = THETA1 * omega0 / THETA2                       # precession rate of (18)
    chi_d0 = psi_d0 + 1j * theta_d0
    chi0 = psi0 + 1j * theta0
    for k in range(1, 101):
        sim.step(TA, zero_inputs())
        t = k * TA
        chi_d = sim.v[3] + 1j * sim.v[4]
        chi = sim.q[3] + 1j * sim.q[4]
        expected_d = chi_d0 * np.exp(1j * lam * t)
        expected = chi0 + chi_d0 * (np.exp(1j * lam * t) - 1.0) / (1j * lam)
        assert abs(chi_d - expected_d) < 1e-9 * abs(chi_d0)
        assert abs(THETA2 * abs(chi_d) - THETA2 * abs(chi_d0)) < 1e-9 * THETA2 * abs(chi_d0)
        assert abs(chi - expected) < 1e-9 * abs(chi_d0) / lam
        assert sim.v[5] == omega0
        assert sim.q[5] == pytest.approx(omega0 * t, rel=1e-14)
        assert np.all(sim.q[:3] == 0.0)
    assert lam * 0.1 > 2.0                              # the test saw a substantial rotation


# ---------------------------------------------------------------------- accuracy vs. reference
S0 = 500.0
Y_LOW, Y_HIGH = -100e-6, 100e-6
T_TRANS, T_PERIOD = 5e-3, 10e-3


def reference_Y(t: float) -> tuple[float, float, float]:
    """5 ms transitions p(s) = 10 s^3 - 15 s^4 + 6 s^5 between -100 um and +100 um every 10 ms."""
    n = int(math.floor(t / T_PERIOD + 1e-12))
    start, end = (Y_LOW, Y_HIGH) if n % 2 == 0 else (Y_HIGH, Y_LOW)
    tau = t - n * T_PERIOD
    if tau >= T_TRANS:
        return end, 0.0, 0.0
    s = tau / T_TRANS
    d = end - start
    p = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    dp = (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / T_TRANS
    ddp = (60 * s - 180 * s ** 2 + 120 * s ** 3) / T_TRANS ** 2
    return start + d * p, d * dp, d * ddp


def flatness_currents(sim: ShaftSimulator, x: np.ndarray, t: float) -> np.ndarray:
    """Test-only controller: a = y''_ref - 2 s0 (v - v_ref) - s0^2 (q - q_ref), eqs. (5), (8)."""
    model = sim.model
    q, v = x[:6], x[6:12]
    q_ref = np.zeros(6)
    v_ref = np.zeros(6)
    a_ref = np.zeros(6)
    q_ref[1], v_ref[1], a_ref[1] = reference_Y(t)
    a = a_ref - 2.0 * S0 * (v - v_ref) - S0 ** 2 * (q - q_ref)
    a[5] = 0.0                                          # no spin control
    F, _ = model.pair_forces_for_accelerations(a, q[0], v[5], v[3], v[4])
    return model.currents_for_pair_forces(F, model.air_gaps(q))


def test_fixed_step_accuracy_against_adaptive_reference() -> None:
    p = ShaftParameters()
    init = InitialState(q=np.array([0, Y_LOW, 0, 0, 0, 0.0]), v=np.array([0, 0, 0, 0, 0, 200.0]))
    sim = ShaftSimulator(p, initial=init)
    ref = ShaftSimulator(p, initial=init)               # only its rhs is used
    x_ref = ref.x.copy()
    max_err = 0.0
    max_track = 0.0
    for k in range(100):
        t = k * TA
        u_sim = flatness_currents(sim, sim.x, t)
        u_ref = flatness_currents(ref, x_ref, t)
        assert np.all(u_sim < 8.0)
        sim.step(TA, PlantInputs(coil=u_sim))
        inputs = PlantInputs(coil=u_ref)
        sol = solve_ivp(lambda _t, x, inputs=inputs: ref.rhs(x, inputs)[0], (0.0, TA), x_ref, method="DOP853",
                        rtol=1e-12, atol=1e-15)
        assert sol.success
        x_ref = sol.y[:, -1]
        err = np.abs(sim.model.sensor_outputs(sim.q) - sim.model.sensor_outputs(x_ref[:6]))
        max_err = max(max_err, float(err.max()), abs(sim.q[0] - x_ref[0]))
        max_track = max(max_track, abs(sim.q[1] - reference_Y((k + 1) * TA)[0]))
        assert not sim.touchdown
    assert max_err < 1e-9
    # sanity: the loop really followed the +-100 um transitions (it is not a trivial motion)
    assert max_track < 60e-6
    assert sim.q[1] == pytest.approx(Y_HIGH, abs=10e-6) or sim.q[1] == pytest.approx(Y_LOW, abs=10e-6)


# ---------------------------------------------------------------------- voltage mode
def test_voltage_mode_rl_rise_at_fixed_gap() -> None:
    p = ShaftParameters().with_values(g_x=0.0, g_y=0.0, g_z=0.0)
    sim = ShaftSimulator(p, mode="voltage")
    V = 1.5
    R, k, sigma = 1.2, 9.5e-6, 1.0e-3
    L = 2.0 * k / sigma                                 # Psi = L i at the nominal gap, eq. (32)
    u = np.zeros(N_COILS)
    u[IDX["x_p"]] = u[IDX["x_n"]] = V                   # equal pull from both sides: no net force
    inputs = PlantInputs(coil=u)
    for n in range(1, 61):
        sim.step(TA, inputs)
        t = n * TA
        i_expected = V / R * (1.0 - math.exp(-R * t / L))
        i = sim.measured_currents()
        assert i[IDX["x_p"]] == pytest.approx(i_expected, rel=1e-6)
        assert i[IDX["x_n"]] == pytest.approx(i_expected, rel=1e-6)
        assert np.all(i[2:] == 0.0)
        np.testing.assert_array_equal(sim.q, np.zeros(6))
        # F = Psi^2/(4k) equals k i^2/(sigma - s)^2 for the measured current
        Psi = sim.x[12 + IDX["x_p"]]
        assert Psi ** 2 / (4 * k) == pytest.approx(k * i[IDX["x_p"]] ** 2 / sigma ** 2, rel=1e-12)
        np.testing.assert_allclose(sim.coil_currents(inputs), i, rtol=0)
    assert t > 3 * L / R                                # rose through several time constants


def test_voltage_mode_hover_equilibrium() -> None:
    p = ShaftParameters()
    k, sigma, R = 3.8e-6, 0.5e-3, 1.0
    i_v = math.sqrt(M * G * L_FH / (L_FV + L_FH) / k) * sigma
    i_h = math.sqrt(M * G * L_FV / (L_FV + L_FH) / k) * sigma
    psi = np.zeros(N_COILS)
    psi[IDX["vy_p"]] = 2 * k * i_v / sigma
    psi[IDX["hy_p"]] = 2 * k * i_h / sigma
    u = np.zeros(N_COILS)
    u[IDX["vy_p"]] = R * i_v
    u[IDX["hy_p"]] = R * i_h
    sim = ShaftSimulator(p, mode="voltage", initial=InitialState(psi=psi))
    for _ in range(10):
        sim.step(TA, PlantInputs(coil=u))
    assert np.max(np.abs(sim.q)) < 1e-12
    np.testing.assert_allclose(sim.x[12:], psi, rtol=1e-12)
    assert sim.measured_currents()[IDX["vy_p"]] == pytest.approx(i_v, rel=1e-12)


# ---------------------------------------------------------------------- state and guards
def _busy_inputs() -> PlantInputs:
    u = np.zeros(N_COILS)
    u[IDX["vy_p"]], u[IDX["hy_p"]], u[IDX["vz_n"]], u[IDX["x_p"]] = 1.5, 1.3, 0.4, 0.2
    return PlantInputs(coil=u, D_phi=0.01, F_dist=np.array([0.0, 0.5, -0.2]))


@pytest.mark.parametrize("mode", ["current", "voltage"])
def test_state_save_restore_is_exact(mode: Mode) -> None:
    init = InitialState(q=np.array([0, 1e-5, -2e-5, 1e-5, 0, 0.0]), v=np.array([0, 0, 0, 0.01, 0, 400.0]))
    sim = ShaftSimulator(ShaftParameters(), mode=mode, initial=init)
    inputs = _busy_inputs()
    for _ in range(5):
        sim.step(TA, inputs)
    snap = json.loads(json.dumps(sim.get_state()))      # the snapshot survives JSON
    run1 = []
    for _ in range(30):                                 # includes a touchdown
        sim.step(TA, inputs)
        run1.append((sim.x.copy(), sim.touchdown))
    assert any(td for _, td in run1)
    for target in (sim, ShaftSimulator(ShaftParameters(), mode=mode)):
        target.set_state(snap)
        for x1, td1 in run1:
            target.step(TA, inputs)
            np.testing.assert_array_equal(target.x, x1)
            assert target.touchdown == td1
    with pytest.raises(ValueError):
        sim.set_state({"x": [0.0] * 3, "touchdown": False, "steps": 0})


@pytest.mark.parametrize("bad", [
    dict(coil_nan=True), dict(D_phi=float("nan")), dict(D_phi=float("inf")),
    dict(F_dist=np.array([0.0, float("nan"), 0.0])),
])
def test_non_finite_input_raises_and_keeps_state(bad: dict) -> None:
    sim = ShaftSimulator(ShaftParameters())
    sim.step(TA, _busy_inputs())
    x0 = sim.x.copy()
    inputs = _busy_inputs()
    if bad.get("coil_nan"):
        inputs.coil[IDX["vy_p"]] = float("nan")
    if "D_phi" in bad:
        inputs.D_phi = bad["D_phi"]
    if "F_dist" in bad:
        inputs.F_dist = bad["F_dist"]
    with pytest.raises(ValueError):
        sim.step(TA, inputs)
    np.testing.assert_array_equal(sim.x, x0)
    sim.step(TA, _busy_inputs())                         # still usable
    assert np.all(np.isfinite(sim.x))


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_step_size(dt: float) -> None:
    sim = ShaftSimulator(ShaftParameters())
    with pytest.raises(ValueError):
        sim.step(dt, zero_inputs())
    np.testing.assert_array_equal(sim.x, np.zeros(12))


def test_closing_air_gap_raises_simulation_error_and_keeps_state() -> None:
    sim = ShaftSimulator(ShaftParameters())
    x0 = sim.x.copy()
    u = np.zeros(N_COILS)
    u[IDX["vy_p"]] = u[IDX["hy_p"]] = 60.0              # pulls far harder than the stop resists
    with pytest.raises(SimulationError):
        for _ in range(20):
            x0 = sim.x.copy()
            sim.step(TA, PlantInputs(coil=u))
    np.testing.assert_array_equal(sim.x, x0)


@pytest.mark.parametrize("current", [2.0, 8.0])
def test_backup_bearing_holds_the_shaft_for_admissible_currents(current: float) -> None:
    """backup.py: "the shaft cannot pass the touchdown clearance"; a simulation that loses
    levitation must keep running instead of reaching a closed air gap.  A constant current
    up to the current limit (8 A, docs/design.md section 6) on one upper coil pulls the shaft onto
    the backup bearing; it must rest there with the magnet air gap still open.

    Hand estimate: with a stop of stiffness k_td the force balance k_td d = k i^2/(g0 - d)^2
    (g0 = sigma - clearance = 0.25 mm) has a solution only if k i^2 <= 4 k_td g0^3 / 27, i.e.
    i <= 1.75 A for k_td = 5e6 N/m.
    """
    sim = ShaftSimulator(ShaftParameters())
    bb = BackupBearings()
    u = np.zeros(N_COILS)
    u[IDX["vy_p"]] = current
    g0 = 0.5e-3 - bb.clearance_radial
    for _ in range(50):
        sim.step(TA, PlantInputs(coil=u))               # must not raise SimulationError
        y_v = sim.q[1] + L_FV * sim.q[4]
        assert y_v - bb.clearance_radial < 0.5 * g0
    assert sim.touchdown


@pytest.mark.parametrize("q, v", [
    ([0, 0.26e-3, 0, 0, 0, 0], [0] * 6),                # radial beyond 0.25 mm
    ([0, 0.2e-3, 0.2e-3, 0, 0, 0], [0] * 6),            # |(y, z)| = 0.28 mm at both planes
    ([0, 0, 0, 0, 0.25e-3 / L_FH * 1.1, 0], [0] * 6),   # tilt: plane h beyond the clearance
    ([-0.31e-3, 0, 0, 0, 0, 0], [0] * 6),               # axial beyond 0.30 mm
    ([0, float("nan"), 0, 0, 0, 0], [0] * 6),
    ([0] * 6, [0, 0, float("inf"), 0, 0, 0]),
])
def test_initial_state_outside_clearance_is_refused(q: list, v: list) -> None:
    with pytest.raises(ParameterError):
        ShaftSimulator(ShaftParameters(), initial=InitialState(q=np.array(q, float), v=np.array(v, float)))


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ParameterError):
        ShaftSimulator(ShaftParameters(), mode="flux")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        ShaftSimulator(ShaftParameters(), h_max=0.0)
    with pytest.raises(ParameterError):
        ShaftSimulator(ShaftParameters(), contact_refinement=0)
    with pytest.raises(ParameterError):
        ShaftSimulator(ShaftParameters(), BackupBearings(clearance_radial=0.5e-3))


def test_result_independent_of_step_partition() -> None:
    """Smooth motion: 4 x 0.25 ms equals 1 x 1 ms to integration accuracy."""
    init = InitialState(q=np.array([0, 2e-5, 0, 0, 0, 0.0]), v=np.array([0, 0, 0, 0.01, -0.02, 300.0]))
    a = ShaftSimulator(ShaftParameters(), initial=init)
    b = ShaftSimulator(ShaftParameters(), initial=init)
    inputs = _busy_inputs()
    inputs.coil[:] = 0.0
    inputs.coil[IDX["vy_p"]], inputs.coil[IDX["hy_p"]] = 1.44, 1.33
    for _ in range(8):
        a.step(TA, inputs)
        for _ in range(4):
            b.step(TA / 4, inputs)
        assert not a.touchdown
        np.testing.assert_allclose(a.q[:5], b.q[:5], rtol=0, atol=1e-12)


def test_dop853_tableau_equals_scipys() -> None:
    """The tableau written out in maglev_plant.dop853_tableau is scipy's DOP853, bit for bit."""
    from scipy.integrate import DOP853

    from maglev_plant import dop853_tableau as t

    assert t.N_STAGES == DOP853.n_stages
    full = np.zeros((t.N_STAGES, t.N_STAGES))
    for s, row in enumerate(t.A):
        assert len(row) == s
        full[s, :s] = row
    assert np.array_equal(full, DOP853.A[:t.N_STAGES, :t.N_STAGES])
    assert np.array_equal(np.array(t.B), DOP853.B)
    assert np.array_equal(np.array(t.C), DOP853.C[:t.N_STAGES])

# -- the plant's integration of the model's dynamics and amplifiers (moved from tests/model:
# -- they run the compiled plant)
_P = ShaftParameters()
_M = ShaftModel(_P)


def test_amplifier_lag_is_the_exponential_of_the_held_command() -> None:
    tau, dt = 2e-4, 1e-3
    sim = ShaftSimulator(_P, effects=PlantEffects(amp_tau=tau))
    cmd = _M.hover_currents()
    sim.step(dt, PlantInputs(coil=cmd))
    assert np.allclose(sim.i_amp, cmd * (1.0 - math.exp(-dt / tau)), rtol=1e-14, atol=0.0)
    # with the current rising from 0 the shaft falls less than it would with no current at all
    free = ShaftSimulator(_P)
    free.step(dt, PlantInputs())
    assert free.q[1] < sim.q[1] < 0.0


def test_amplifier_limit_equals_clipped_commands() -> None:
    coil = _M.hover_currents() * 1.3                       # the upper coils exceed 1.5 A
    assert coil.max() > 1.5
    limited = ShaftSimulator(_P, effects=PlantEffects(amp_i_max=1.5))
    clipped = ShaftSimulator(_P)
    for _ in range(5):
        limited.step(1e-3, PlantInputs(coil=coil))
        clipped.step(1e-3, PlantInputs(coil=np.clip(coil, -1.5, 1.5)))
    assert np.array_equal(limited.x, clipped.x)
    free = ShaftSimulator(_P)
    for _ in range(5):
        free.step(1e-3, PlantInputs(coil=coil))
    assert np.abs(free.x - limited.x).max() > 1e-8             # the limit changed the motion
    with pytest.raises(ValueError, match="non-finite"):
        limited.step(1e-3, PlantInputs(coil=np.full(10, np.nan)))


def test_energy_is_conserved_without_forces() -> None:
    """No gravity, no currents, no contact: the kinetic energy of translation, tilt and spin is
    constant (the gyroscopic terms of (1d)/(1e) do no work)."""
    p = _P.with_values(g_y=0.0)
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
    coil = _M.hover_currents() * 1.1 if mode == "current" else np.linspace(-2.0, 3.0, 10)
    inp = PlantInputs(coil=coil, D_phi=0.2, F_dist=np.array([1.0, -3.0, 2.0]))
    sim = ShaftSimulator(_P, mode=mode, initial=init, effects=eff)
    dx, touching = sim.rhs(sim.x, inp)
    assert not touching
    h = 1e-6
    ahead = ShaftSimulator(_P, mode=mode, initial=init, effects=eff)
    ahead.step(h, inp)
    back = ShaftSimulator(_P, mode=mode, initial=init, effects=eff)
    back.step(h, PlantInputs(coil=coil, D_phi=0.2, F_dist=inp.F_dist))    # forward twice: 2nd order
    back.step(h, inp)
    fd = (4.0 * ahead.x - back.x - 3.0 * sim.x) / (2.0 * h)                 # one-sided, O(h^2)
    scale = np.maximum(np.abs(dx), 1e-12)
    assert np.max(np.abs(fd - dx) / scale) < 1e-4
