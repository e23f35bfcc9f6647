"""The PID baseline ShaftControllerPID (maglev_control.pid): linearization, tuning, closed loop,
the FMU's interface and the swap of the controller FMU in a scenario by model name."""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from scipy.linalg import expm

from maglev_control import Measurement
from maglev_control.builder import build_controller, controller_parameters
from maglev_control.pid import (
    PidController,
    closed_loop_polynomial,
    linearized_pair,
    operating_current,
    place_pid,
    sampled_pair,
)
from maglev_plant import PlantInputs
from maglev_plant.builder import build_plant
from maglev_shaft import COILS, ShaftModel, ShaftParameters

Ta = 1e-3


def _pid(values) -> PidController:
    ctl = build_controller(values, "pid")
    assert isinstance(ctl, PidController)
    return ctl


def pid_loop(plant_values, ctl_values, stop_time):
    """Plant and PID in process at the communication step Ta (docs/design.md section 7): the
    output computed from the sample at t_k is applied from t_{k+1} on."""
    sim, sensors = build_plant(plant_values, "current")
    ctl = _pid(ctl_values)
    out = ctl.initialize(0.0)
    U, D = out.coil, out.D_phi
    inputs = PlantInputs()
    rows, outs = [], []
    for k in range(int(round(stop_time / Ta))):
        q = sim.q
        y = sensors.measure(np.concatenate(([q[0]], sim.model.sensor_outputs(q))))
        nxt = ctl.step(k * Ta, Measurement(*y.tolist(), omega=float(sim.v[5]), phi=float(q[5])))
        inputs.coil, inputs.D_phi = U, D
        sim.step(Ta, inputs)
        rows.append(np.concatenate((sim.q[:5], U)))
        outs.append(nxt)
        U, D = nxt.coil, nxt.D_phi
    return np.array(rows), outs, ctl


# ----------------------------------------------------------------------------- linearization
@pytest.mark.parametrize("i0, di0, k_n, sigma_n", [(2.25, 0.0, 3.8e-6, 0.5e-3), (1.0, 0.52, 3.8e-6, 0.5e-3),
                                                   (2.0, -0.3, 4.4e-6, 0.55e-3)])
def test_linearization_matches_the_force_law_by_finite_differences(i0, di0, k_n, sigma_n):
    """dF/d(di) and dF/ds of the model's force law (2) for the pair vy, by central differences."""
    params = ShaftParameters().with_values(k_vy_n=k_n, sigma_vy_n=sigma_n)
    model = ShaftModel(params)
    j = 1                                                    # pair vy: coils 2 (p) and 3 (n)

    def pair_force(di: float, Y: float) -> float:
        i = np.zeros(len(COILS))
        i[2], i[3] = i0 + di, i0 - di
        gaps = model.air_gaps(np.array([0.0, Y, 0.0, 0.0, 0.0, 0.0]))   # s_vy,p = Y at theta = 0 (3)
        return float(model.pair_forces(model.coil_forces(i, gaps))[j])

    F0, k_i, k_s = linearized_pair(params.k[2], params.k[3], params.sigma[2], params.sigma[3], i0, di0)
    h_i, h_s = 1e-5, 1e-9
    assert F0 == pytest.approx(pair_force(di0, 0.0), rel=1e-12)
    assert k_i == pytest.approx((pair_force(di0 + h_i, 0.0) - pair_force(di0 - h_i, 0.0)) / (2 * h_i), rel=1e-7)
    assert k_s == pytest.approx((pair_force(di0, h_s) - pair_force(di0, -h_s)) / (2 * h_s), rel=1e-6)
    # the operating current that holds a force, and for equal coils the textbook forms
    d = operating_current(params.k[2], params.k[3], params.sigma[2], params.sigma[3], i0, 31.9)
    assert pair_force(d, 0.0) == pytest.approx(31.9, rel=1e-12)
    if k_n == params.k[2] and di0 == 0.0:
        k, s = params.k[2], params.sigma[2]
        assert (k_i, k_s) == pytest.approx((4 * k * i0 / s ** 2, 4 * k * i0 ** 2 / s ** 3), rel=1e-14)


# ----------------------------------------------------------------------------- tuning
def _single_loop_matrix(mass, k_s, k_i, a, gains):
    """State matrix of one sampled loop built from the continuous plant by expm (independent of
    sampled_pair/closed_loop_polynomial): states (s, s', applied di, I, D, e_prev)."""
    Ac = np.array([[0.0, 1.0], [k_s / mass, 0.0]])
    E = expm(np.block([[Ac, np.array([[0.0], [k_i / mass]])], [np.zeros((1, 3))]]) * Ta)
    K_P, K_I, K_D = gains
    A = np.zeros((6, 6))
    A[:2, :2], A[:2, 2] = E[:2, :2], E[:2, 2]
    row_I = np.array([Ta, 0, 0, 1, 0, 0])
    row_D = np.array([(1 - a) / Ta, 0, 0, 0, a, -(1 - a) / Ta])
    A[2] = -(K_P * np.eye(6)[0] + K_I * row_I + K_D * row_D)
    A[3], A[4], A[5] = row_I, row_D, np.eye(6)[0]
    return A


@pytest.mark.parametrize("s", [60.0, 100.0])
def test_pole_placement_puts_a_triple_pole_at_exp_minus_s_ta(s):
    F0, k_i, k_s = linearized_pair(3.8e-6, 3.8e-6, 0.5e-3, 0.5e-3, 2.25, 0.1)
    mass, a = 3.25, math.exp(-5000.0 * Ta)
    B, A = sampled_pair(mass, k_s, k_i, Ta)
    gains, poles = place_pid(B, A, a, Ta, s)
    eig = np.linalg.eigvals(_single_loop_matrix(mass, k_s, k_i, a, gains))
    zc = math.exp(-s * Ta)
    near = sorted(eig, key=lambda z: abs(z - zc))
    assert all(abs(z - zc) < 2e-3 for z in near[:3])               # triple root: sensitive, hence 2e-3
    # the sixth eigenvalue of the non-minimal realization is 0; the rest are the polynomial's roots
    assert np.sort(np.abs(eig))[1:] == pytest.approx(np.sort(np.abs(poles)), abs=2e-3)
    assert max(abs(z) for z in eig) < 1.0
    P = closed_loop_polynomial(B, A, a, Ta, gains)
    assert len(P) == 6 and P[-1] == pytest.approx(1.0)


#: the earlier tuning, reachable by parameter (docs/design.md section 4.6)
PLACEMENT = {"tuning": 1, "i0": 2.25}


def test_default_design_rates_and_the_delay_limit():
    ctl = _pid(PLACEMENT)
    rates = ctl.placed_rates
    # s0 = 500 rad/s is not placeable with one period of delay at Ta = 1 ms; each loop gets less
    assert all(0.0 < r < 500.0 for r in rates.values())
    assert rates["vy"] == pytest.approx(rates["vz"], rel=0.02)    # vy carries the weight, vz not
    # a rate that is placeable is placed exactly
    low = _pid({**PLACEMENT, "s0": 50.0})
    assert all(r == 50.0 for r in low.placed_rates.values())
    # no placement at all at a bias far beyond what the delayed loop can outrun
    with pytest.raises(ValueError, match="no stable pole placement"):
        build_controller({**PLACEMENT, "i0": 3.8}, "pid")


def test_two_plane_loop_of_the_rigid_shaft_is_stable():
    """Y and theta of the rigid shaft with both decentralized loops vy and hy (the tilt couples
    them), pole placement: every pole of the sampled closed loop inside the unit circle."""
    ctl = _pid(PLACEMENT)
    p = ctl.model.params
    dv, dh = ctl.designs[1], ctl.designs[2]
    T = np.array([[1.0, p.l_fv], [1.0, -p.l_fh]])               # force planes <- (Y, theta), (3)
    Minv = np.diag([1 / p.m, 1 / p.Theta2])
    Ks = np.diag([dv.k_s, dh.k_s])
    Ac = np.zeros((4, 4))
    Ac[:2, 2:] = np.eye(2)
    Ac[2:, :2] = Minv @ T.T @ Ks @ T
    Bc = np.zeros((4, 2))
    Bc[2:] = Minv @ T.T @ np.diag([dv.k_i, dh.k_i])
    E = expm(np.block([[Ac, Bc], [np.zeros((2, 6))]]) * Ta)
    n = 12                                                          # x(4), di(2), I(2), D(2), e_prev(2)
    A = np.zeros((n, n))
    A[:4, :4], A[:4, 4:6] = E[:4, :4], E[:4, 4:]
    C = np.zeros((2, n))
    C[:, :2] = T
    a = dv.a
    row_I = C * Ta
    row_I[:, 6:8] += np.eye(2)
    row_D = C * (1 - a) / Ta
    row_D[:, 8:10] += a * np.eye(2)
    row_D[:, 10:12] -= (1 - a) / Ta * np.eye(2)
    G = np.array([dv.gains, dh.gains])
    A[4:6] = -(G[:, [0]] * C + G[:, [1]] * row_I + G[:, [2]] * row_D)
    A[6:8], A[8:10], A[10:12] = row_I, row_D, C
    rho = max(abs(np.linalg.eigvals(A)))
    assert rho < 1.0
    # the coupled modes are slower than the placed single-loop poles (decentralized control)
    assert rho > math.exp(-min(dv.s, dh.s) * Ta)


# ----------------------------------------------------------------------------- closed loop
def test_pid_holds_the_centre_with_bias_currents():
    rows, outs, ctl = pid_loop({"Y_0": 20e-6, "Z_0": -10e-6}, {}, 0.3)
    q = rows[-1, :5]
    assert np.all(np.abs(q) < 0.1e-6)                      # back at the centre (integral action)
    i0 = ctl.pid.i0
    U = rows[-1, 5:]
    # both coils of every pair on: i0 +- di, the weight carried by the upper coils of v and h
    assert np.all(U > 0.1 * i0)
    assert U[2] > i0 > U[3] and U[4] > i0 > U[5]
    assert U[6] == pytest.approx(i0, abs=1e-3) and U[0] == pytest.approx(i0, abs=1e-3)
    # the forces the currents exert at the centre hold the weight (model's force law (2))
    model = ctl.model
    F = model.pair_forces(model.coil_forces(U, model.sigma))
    assert F[1] + F[2] == pytest.approx(-model.params.m * model.params.g_y, rel=1e-3)
    assert outs[-1].saturated is False and ctl.n_both_on == 5 * (len(outs) + 1)   # U_0 and every sample


@pytest.mark.parametrize("feedforward", [True, False])
def test_pid_tracks_a_small_step(feedforward):
    step = 10e-6
    traj = {"Y": {"initial": 0.0, "moves": [{"start": 0.01, "duration": 0.005, "to": step}]}}
    rows, outs, ctl = pid_loop({}, {"trajectory": json.dumps(traj), "feedforward": feedforward}, 0.25)
    Y = rows[:, 1]
    assert abs(Y[-1] - step) < 0.01 * step                 # settled on the new set point
    assert np.max(Y) < 2.0 * step and np.min(Y[10:]) > -0.5 * step
    assert np.max(np.abs(rows[:, 2:5])) < 0.2 * step / 0.1  # Z, psi, theta stay small
    if feedforward:                     # the 2-DOF PID follows the move, the I-PD lags behind it
        plain, _, _ = pid_loop({}, {"trajectory": json.dumps(traj), "feedforward": False}, 0.05)
        r = np.array([o.ref[1] for o in outs[:50]])          # the reference at t_{k+1}, as Y
        assert np.max(np.abs(Y[:50] - r)) < 0.3 * np.max(np.abs(plain[:, 1] - r))


def test_integrator_does_not_wind_up_at_the_current_limit():
    """A measurement stuck 150 um below the set point: the integrators drive the upper coil of
    vy and hy towards i_max and stop there, so the integral state (shown as beta) stops growing."""
    ctl = build_controller({"i_max": 3.5}, "pid")
    ctl.initialize(0.0)
    y = Measurement(0.0, -150e-6, -150e-6, 0.0, 0.0)
    outs = [ctl.step(k * Ta, y) for k in range(1200)]
    betas = np.array([o.beta_hat for o in outs])
    assert outs[0].coil[2] < 3.3 and outs[-1].coil[2] == pytest.approx(3.5, abs=0.01)   # vy_p at the limit
    assert outs[0].coil[4] < 3.3 and outs[-1].coil[4] == pytest.approx(3.5, abs=0.01)   # hy_p too
    assert max(o.requested.max() for o in outs) <= 3.5 + 0.01
    assert abs(betas[300, 1]) > 5 * abs(betas[0, 1])          # it integrated up to the limit
    assert betas[-1, 1] == betas[-150, 1]                      # and not beyond
    unlimited = build_controller({"i_max": 100.0}, "pid")
    unlimited.initialize(0.0)
    b = [unlimited.step(k * Ta, y).beta_hat for k in range(1200)][-1]
    assert abs(b[1]) > 1.2 * abs(betas[-1, 1])


def test_failed_sensor_holds_the_previous_currents():
    ctl = _pid({})
    ctl.initialize(0.0)
    y = Measurement(0.0, 5e-6, 5e-6, 0.0, 0.0)
    for k in range(5):
        good = ctl.step(k * Ta, y)
    bad = ctl.step(5 * Ta, Measurement(0.0, float("nan"), 5e-6, 0.0, 0.0))
    assert np.array_equal(bad.coil, good.coil) and ctl.missing == ("Y_mv",) and ctl.n_missing == 1


def test_parameter_table_extends_the_current_controller():
    current = [(p.name, p.unit, p.kind) for p in controller_parameters("current")]
    pid = [(p.name, p.unit, p.kind) for p in controller_parameters("pid")]
    assert pid[:len(current)] == current
    assert [p[0] for p in pid[len(current):]] == ["i0", "s_d", "feedforward", "tuning", "omega_i"]


# ----------------------------------------------------------------------------- the FMU
def test_fmu_interface_equals_the_current_controller(fmu_paths):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    pid_path = fmu_paths["ShaftControllerPID"]
    assert validate_fmu(str(pid_path)) == []
    md = {n: read_model_description(str(fmu_paths[n])) for n in ("ShaftControllerCurrent", "ShaftControllerPID")}

    def ports(m):
        return {(v.name, v.causality, v.type, v.unit) for v in m.modelVariables
                if v.causality in ("input", "output")}

    assert ports(md["ShaftControllerPID"]) == ports(md["ShaftControllerCurrent"])
    params = {n: {v.name: (v.type, v.unit, v.variability) for v in m.modelVariables if v.causality == "parameter"}
              for n, m in md.items()}
    for name, spec in params["ShaftControllerCurrent"].items():
        assert params["ShaftControllerPID"][name] == spec
    for v in md["ShaftControllerPID"].modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit is not None, v.name
    assert md["ShaftControllerPID"].modelName == "ShaftControllerPID"


def test_scenario_swaps_the_controller_by_model_name(fmu_dir):
    """fig2-pid is fig2-mean with the controller FMU named ShaftControllerPID; both run (short)."""
    import tomllib

    from orchestrator.master import run_scenario
    from orchestrator.scenario import BUILTIN_DIR, load_scenario

    raw = {n: tomllib.loads((BUILTIN_DIR / f"{n}.toml").read_text()) for n in ("fig2-mean", "fig2-pid")}
    assert raw["fig2-pid"]["fmus"]["controller"].pop("fmu") == "ShaftControllerPID"
    assert raw["fig2-mean"]["fmus"]["controller"].pop("fmu") == "ShaftControllerCurrent"
    for r in raw.values():
        r.pop("scenario")
    assert raw["fig2-pid"] == raw["fig2-mean"]
    # the first move only: at its commissioned bias (0.85 A) the PID leaves its linear range in the
    # 200 um moves of Fig. 2 and touches down in the third (the comparison of orchestrate paper shows it)
    over = {"scenario.stop_time": 0.012}
    runs = {n: run_scenario(load_scenario(n, fmu_dir, over)) for n in ("fig2-mean", "fig2-pid")}
    for n, res in runs.items():
        assert res.completed, n
        assert np.max(res.data["plant.touchdown"]) == 0.0, n
    flat, pid = runs["fig2-mean"].data, runs["fig2-pid"].data
    # the PID carries bias currents: both coils of all five pairs on in the hold, none with the flatness law
    assert pid["controller.n_both_on"][-1] >= 5 * 5 and flat["controller.n_both_on"][-1] == 0
    assert np.mean(pid["plant.P_loss"]) > 1.5 * np.mean(flat["plant.P_loss"])


# ----------------------------------------------------------------------------- the comparison
def test_comparison_phase_windows_and_means():
    """The report's numbers on a synthetic run: P_loss 1 W in the transitions, 3 W in the holds."""
    from types import SimpleNamespace

    from orchestrator.paper.pid_comparison import Variant, measure, phase_windows

    traj = {"Y": {"initial": 0.0, "moves": [{"start": 0.01, "duration": 0.005, "to": 1e-4},
                                            {"start": 0.03, "duration": 0.005, "to": 0.0}]}}
    inst = SimpleNamespace(parameters={"trajectory": json.dumps(traj)}, fmu="ShaftControllerCurrent.fmu")
    scenario = SimpleNamespace(instance=lambda name: inst, stop_time=0.05)
    t = np.arange(500) * 1e-4
    moving = ((t >= 0.01) & (t < 0.015)) | ((t >= 0.03) & (t < 0.035))
    data = {"time": t, "plant.P_loss": np.where(moving, 1.0, 3.0), "plant.Y": np.where(moving, 2e-6, 0.0),
            "controller.Y_ref": np.zeros_like(t)}
    for c in COILS:
        data[f"controller.i_{c}"] = np.full_like(t, 2.0 if c.endswith("_p") else 0.0)
    data["controller.i_vy_n"] = np.full_like(t, 0.5)
    run = SimpleNamespace(scenario=scenario, result=SimpleNamespace(data=data),
                          status=SimpleNamespace(status="ok", message=lambda: "ok"))
    w = phase_windows(run)  # type: ignore[arg-type]
    assert list(w) == ["transitions", "holds"]
    assert np.allclose(w["transitions"], [(0.01, 0.015), (0.03, 0.035)], rtol=0, atol=1e-15)
    assert np.allclose(w["holds"], [(0.0, 0.01), (0.015, 0.03), (0.035, 0.05)], rtol=0, atol=1e-15)
    row = measure(Variant("x", "fig2", "c", "fig2-mean"), run)  # type: ignore[arg-type]
    assert row["P_loss_transitions_W"] == 1.0 and row["P_loss_holds_W"] == 3.0
    assert row["max_error_m"] == 2e-6 and row["max_error_holds_m"] == 0.0
    assert row["peak_current_A"] == 2.0 and row["both_on_fraction"] == pytest.approx(0.2)
    assert row["margins"] is None                      # not a PID: no closed form here


def test_comparison_margins_and_hover_factor_come_from_the_runs():
    """The PID rows carry the closed form of the run's own parameters; the hover factor and the
    report's sentence are computed from the measured losses, not typed."""
    from types import SimpleNamespace

    from orchestrator.paper.pid_comparison import _section, hover_factors, pid_margins

    def run_of(params, omega=0.0):
        ctl = SimpleNamespace(parameters=params, fmu="/x/ShaftControllerPID.fmu")
        plant = SimpleNamespace(parameters={"omega_0": omega})
        return SimpleNamespace(scenario=SimpleNamespace(instance=lambda n: ctl if n == "controller" else plant))

    tracking = pid_margins(run_of({"tuning": 1, "i0": 2.25, "trajectory": "{}"}))  # type: ignore[arg-type]
    assert tracking is not None and [m["zone"] for m in tracking][1:] == ["D"] * 4
    commissioned = pid_margins(run_of({}, 500.0))  # type: ignore[arg-type]
    assert commissioned is not None and all(m["zone"] == "A" and m["omega"] == 500.0 for m in commissioned)
    base = {"status": "ok", "both_on_fraction": 0.0, "margins": None}
    rows = [dict(base, key="hover-flatness", figure="hover", controller="flat", P_loss_rest_W=4.0),
            dict(base, key="hover-pid", figure="hover", controller="pid", P_loss_rest_W=10.0, margins=commissioned),
            dict(base, key="hover-pid-earlier", figure="hover", controller="old", P_loss_rest_W=50.0,
                 margins=tracking)]
    assert hover_factors(rows) == {"hover-pid": 2.5, "hover-pid-earlier": 12.5}
    text = _section(rows, None)
    assert "10.00 W, 2.5 times as much" in text and "the factor is 12.5" in text
    assert "(AAAAA, closed form)" in text and "(ADDDD, closed form)" in text


def test_the_comparison_figure_marks_the_first_touchdown(tmp_path, monkeypatch):
    """A run that touched a backup bearing gets a cross at its first contact, with the time, and
    the legend says what the cross means; runs without contact get none."""
    from types import SimpleNamespace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from orchestrator.paper.pid_comparison import COMPARISON_RUNS, plot_comparison

    t = np.linspace(0.0, 0.1, 101)
    runs: dict[str, Any] = {}
    for v in COMPARISON_RUNS:
        touch = np.where((t >= 0.0279) & (v.key == "fig2-pid"), 1.0, 0.0)
        data = {"time": t, "plant.Y": 1e-4 * np.sin(40 * t), "plant.Z": 0 * t, "plant.P_loss": 5 + 0 * t,
                "controller.Y_ref": 0 * t, "controller.Z_ref": 0 * t, "plant.touchdown": touch}
        runs[v.key] = SimpleNamespace(result=SimpleNamespace(data=data))
    kept: list[Any] = []
    monkeypatch.setattr(plt, "close", kept.append)
    plot_comparison(runs, tmp_path / "c.png")
    fig = kept[0]
    assert (tmp_path / "c.png").is_file()
    ax2, ax3 = fig.axes[0], fig.axes[1]
    assert [x.get_text() for x in ax2.texts] == ["touchdown at 28.0 ms"]    # first sample at or after 27.9 ms
    cross = [line for line in ax2.lines if line.get_marker() == "x"]
    assert len(cross) == 1 and cross[0].get_xdata()[0] == pytest.approx(28.0)
    assert not ax3.texts and all(ax.get_legend() is None for ax in fig.axes)   # one legend, above
    assert "first contact with a backup bearing" in [x.get_text() for x in fig.legends[0].get_texts()]
