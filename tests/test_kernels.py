"""The compiled kernels against the numpy form of the same equations (issue 8).

Every fast path has a reference: ``ShaftSimulator(compiled=False)`` (numpy model throughout),
``DiscreteFlatnessController(compiled=False)`` (numpy composition of predict/subsample_currents),
``Reference.evaluate`` and Ackermann's formula.  The kernels must agree with them to rounding,
and must also run uncompiled (``MAGLEV_JIT=0``, the fallback without numba).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maglev_control import (MEAN_VALUE, QUASI_CONTINUOUS, ControllerSettings, DiscreteFlatnessController,
                            Measurement, Reference)
from maglev_control.observer import SubsystemObserver, ackermann_observer_gain, discrete_matrices
from maglev_control.voltage import VoltageFlatnessController
from maglev_control.controller import NU_APPLIED, NU_LAW
from maglev_plant import InitialState, PlantEffects, PlantInputs, ShaftSimulator
from maglev_shaft import AirGapClosedError, ShaftModel, ShaftParameters
from maglev_shaft.kernels import pack_plant, rk_free_flight

P = ShaftParameters()
M = ShaftModel(P)
ROOT = Path(__file__).resolve().parents[1]

FIG2 = {"Y": {"initial": -1e-4, "moves": [{"start": 0.002, "duration": 0.005, "to": 1e-4},
                                          {"start": 0.012, "duration": 0.005, "to": -1e-4}]},
        "X": {"initial": 0.0, "moves": [{"start": 0.004, "duration": 0.003, "to": 5e-5}]}}
FIG3 = {"ellipse": {"t_star": 0.04, "r_y": 5e-5, "r_z": 1e-4, "Omega": 500.0},
        "spin": {"omega0": 500.0}}


def _pair(mode: str, effects: PlantEffects, v0: np.ndarray) -> list[ShaftSimulator]:
    return [ShaftSimulator(P, mode=mode, effects=effects, compiled=c, initial=InitialState(v=v0))
            for c in (False, True)]


@pytest.mark.parametrize("mode", ["current", "voltage"])
@pytest.mark.parametrize("unbalance", [0.0, 2e-5])
def test_plant_kernel_equals_numpy_model(mode: str, unbalance: float) -> None:
    v0 = np.zeros(6)
    v0[3], v0[4], v0[5] = 2e-3, -1e-3, 400.0          # tilt rates and spin: gyroscopic terms active
    sims = _pair(mode, PlantEffects(unbalance_e=unbalance), v0)
    rng = np.random.default_rng(3)
    base = M.hover_currents() if mode == "current" else np.full(10, 0.3)
    for k in range(8 if mode == "current" else 5):     # no flux yet: falls 0.2 mm in 6 ms
        coil = base * (1.0 + 0.05 * rng.standard_normal(10))
        inp = PlantInputs(coil=coil, D_phi=0.2, F_dist=np.array([1.0, -3.0, 2.0]))
        for s in sims:
            s.step(1e-3, inp)
    ref, fast = sims
    assert not ref.touchdown and not fast.touchdown
    scale = np.maximum(np.abs(ref.x), 1e-9)
    assert np.max(np.abs(fast.x - ref.x) / scale) < 1e-10
    assert ref.steps == fast.steps                    # same tableau, same number of stages
    # moved: the comparison is not between two resting states
    assert np.abs(ref.x[:5]).max() > 1e-7


def test_plant_kernel_hands_contact_to_the_contact_model() -> None:
    """Free fall onto the backup bearing: the compiled path must give the numpy path's result."""
    sims = _pair("current", PlantEffects(), np.zeros(6))
    for _ in range(60):
        for s in sims:
            s.step(1e-3, PlantInputs())
    ref, fast = sims
    assert ref.touchdown and fast.touchdown
    assert np.abs(fast.x - ref.x).max() < 1e-12


def test_plant_kernel_runs_uncompiled() -> None:
    """The Python fallback (``py_func``) of the Runge-Kutta kernel gives the compiled result."""
    sim = ShaftSimulator(P, compiled=True)
    geo, consts = pack_plant(M, sim.bearings.clearance_axial, sim.bearings.clearance_radial)
    x0 = np.zeros(12)
    x0[1], x0[10] = 2e-5, 0.01
    ki2 = M.k * M.hover_currents() ** 2
    sim.step(1e-3, PlantInputs(coil=M.hover_currents()))     # builds the scaled tableau
    args = (x0, 1, sim._hA_full, sim._hB, False, ki2, 0.0, np.zeros(3), geo, consts)
    a = rk_free_flight(*args)
    b = rk_free_flight.py_func(*args)
    assert a[1] == b[1] == 0
    assert np.abs(a[0] - b[0]).max() <= 1e-15 * np.abs(a[0]).max()
    assert np.abs(a[0] - x0).max() > 1e-8


def _law_pair(traj: dict, **kw) -> list[DiscreteFlatnessController]:
    return [DiscreteFlatnessController(M, Reference(traj), ControllerSettings(**kw), compiled=c)
            for c in (False, True)]


@pytest.mark.parametrize("traj", [FIG2, FIG3], ids=["moves", "ellipse"])
@pytest.mark.parametrize("disc", [MEAN_VALUE, QUASI_CONTINUOUS])
@pytest.mark.parametrize("beta", [True, False])
@pytest.mark.parametrize("nu_reading", [NU_APPLIED, NU_LAW])
def test_discrete_law_kernel_equals_numpy(traj: dict, disc: int, beta: bool, nu_reading: int) -> None:
    ref, fast = _law_pair(traj, discretization=disc, beta_feedback=beta, i_max=6.0, nu_reading=nu_reading)
    rng = np.random.default_rng(11)
    n_sat = 0
    for _ in range(60):
        q = rng.normal(0.0, 1.5e-4, 6)
        v = rng.normal(0.0, 3e-2, 6)
        v[5] = rng.uniform(-600.0, 600.0)
        b = rng.normal(0.0, 2.0, 5)
        t = rng.uniform(0.0, 0.06)
        a, c = ref.control(t, q, v, b), fast.control(t, q, v, b)
        assert a.saturated == c.saturated and a.both_on == c.both_on
        n_sat += a.saturated
        for x, y in zip(a, c):
            x, y = np.asarray(x, float), np.asarray(y, float)
            assert np.allclose(x, y, rtol=1e-12, atol=1e-12 * max(np.abs(x).max(), 1e-30))
    assert 0 < n_sat < 60          # both branches of the current limit were exercised


def _current_loop(compiled: bool, traj: dict, disc: int, steps: int = 60,
                  nu_reading: int = NU_APPLIED) -> tuple[np.ndarray, int]:
    """Closed loop at Ta = 1 ms; sample 25 has a failed sensor (the Python path bridges it)."""
    ctl = DiscreteFlatnessController(M, Reference(traj), ControllerSettings(discretization=disc,
                                                                            nu_reading=nu_reading),
                                     compiled=compiled)
    spin = traj.get("spin", {}).get("omega0", 0.0)
    sim = ShaftSimulator(P, initial=InitialState(v=np.array([0, 0, 0, 0, 0, spin], float)))
    out = ctl.initialize(0.0)
    U, D = out.coil, out.D_phi
    rows, fast = [], 0
    for k in range(steps):
        q = sim.q
        s = M.sensor_outputs(q).tolist()
        if k == 25:
            s[1] = float("nan")
        before = ctl.n_missing
        nxt = ctl.step(k * 1e-3, Measurement(float(q[0]), *s, omega=float(sim.v[5]), phi=float(q[5])))
        fast += ctl.n_missing == before and k > 0
        sim.step(1e-3, PlantInputs(coil=U, D_phi=D))
        U, D = nxt.coil, nxt.D_phi
        rows.append(np.concatenate((sim.x, U, [D], nxt.nu, nxt.q_hat, nxt.v_hat, nxt.beta_hat, nxt.ref,
                                    nxt.requested, [ctl.n_saturated, ctl.n_missing])))
    return np.array(rows), fast


@pytest.mark.parametrize("traj", [FIG2, FIG3], ids=["moves", "ellipse"])
@pytest.mark.parametrize("disc", [MEAN_VALUE, QUASI_CONTINUOUS])
@pytest.mark.parametrize("nu_reading", [NU_APPLIED, NU_LAW])
def test_current_sample_kernel_equals_numpy_loop(traj: dict, disc: int, nu_reading: int) -> None:
    """The one-call sample (observers + law) equals the numpy controller in closed loop."""
    a, _ = _current_loop(False, traj, disc, nu_reading=nu_reading)
    b, fast = _current_loop(True, traj, disc, nu_reading=nu_reading)
    assert fast >= 55                               # the fused path ran (all but 3 samples)
    assert a[-1, -1] == b[-1, -1] == 1              # the failed sample was bridged
    assert np.abs(a[:, 1]).max() > 2e-5             # the shaft moved
    # signals below 1e-9 (SI) are rounding noise on both paths (the tilt of these
    # trajectories: 1e-18 rad); the others agree to 1e-9 of their range
    scale = np.abs(a).max(axis=0)
    live = scale > 1e-9
    assert live.sum() > 30
    assert np.max(np.abs(a - b)[:, live] / scale[live]) < 1e-9
    assert np.abs(b[:, ~live]).max() < 1e-9


def test_discrete_law_kernel_refuses_non_finite_prediction() -> None:
    for ctl in _law_pair(FIG2):
        q = np.zeros(6)
        q[1] = np.nan
        with pytest.raises(AirGapClosedError, match="non-finite"):
            ctl.control(0.0, q, np.zeros(6), np.zeros(5))


def test_reference_grid_equals_evaluate() -> None:
    for traj in (FIG2, FIG3, {**FIG2, **FIG3}):
        ref = Reference(traj)
        for t0 in np.linspace(-0.003, 0.06, 400):
            t = t0 + np.linspace(0.0, 1e-3, 11)
            for x, y in zip(ref.evaluate(t), ref.evaluate_grid(t)):
                assert np.allclose(x, y, rtol=1e-13, atol=1e-13 * max(np.abs(x).max(), 1e-12))


@pytest.mark.parametrize("omega", [0.0, 35.0, 500.0, -2500.0, 1.0e4])
def test_closed_form_observer_gain_equals_ackermann(omega: float) -> None:
    poles = (np.exp(-1.25),) * 3
    obs = SubsystemObserver(1e-3, poles, P.Theta1 / P.Theta2)
    obs.set_omega(omega)
    Phi, bd = discrete_matrices(1j * omega * P.Theta1 / P.Theta2, 1e-3)
    L = ackermann_observer_gain(Phi, poles)
    assert np.allclose(obs.L, L, rtol=1e-11, atol=0)
    assert np.allclose(obs.Phi, Phi, rtol=1e-14, atol=0) and np.allclose(obs.bd, bd, rtol=1e-14, atol=0)
    # characteristic polynomial of the error dynamics is the designed one
    assert np.allclose(np.poly(obs.error_matrix()), np.poly(np.array(poles)), atol=1e-12)


def _voltage_loop(compiled: bool, steps: int = 40, end_state: int = 0, flux_prediction: int = 0,
                  beta: bool = True, nu_reading: int = NU_APPLIED) -> np.ndarray:
    from maglev_control.voltage import VoltageSettings

    traj = {"X": {"initial": 0.0, "moves": [{"start": 0.002, "duration": 0.005, "to": 1e-4}]}}
    settings = ControllerSettings(Ta=5e-4, n_sub=11, beta_feedback=beta, nu_reading=nu_reading)
    ctl = VoltageFlatnessController(M, Reference(traj), settings, compiled=compiled,
                                    voltage=VoltageSettings(end_state=end_state,
                                                            flux_prediction=flux_prediction))
    sim = ShaftSimulator(P, mode="voltage")
    out = ctl.initialize(0.0)
    U = out.coil
    rows = []
    for k in range(steps):
        q = sim.q
        s = M.sensor_outputs(q)
        nxt = ctl.step(k * 5e-4, Measurement(float(q[0]), *s.tolist(), omega=float(sim.v[5]),
                                             phi=float(q[5]), currents=sim.measured_currents()))
        sim.step(5e-4, PlantInputs(coil=U))
        U = nxt.coil
        rows.append(np.concatenate((sim.x, U, nxt.nu)))
    return np.array(rows)


@pytest.mark.parametrize("end_state,flux_prediction,beta,nu_reading",
                         [(0, 0, True, NU_APPLIED), (1, 0, True, NU_APPLIED), (0, 1, True, NU_APPLIED),
                          (0, 0, False, NU_APPLIED), (0, 0, True, NU_LAW), (1, 0, False, NU_LAW)])
def test_voltage_controller_compiled_equals_numpy(end_state: int, flux_prediction: int, beta: bool,
                                                  nu_reading: int) -> None:
    a = _voltage_loop(False, end_state=end_state, flux_prediction=flux_prediction, beta=beta,
                      nu_reading=nu_reading)
    b = _voltage_loop(True, end_state=end_state, flux_prediction=flux_prediction, beta=beta,
                      nu_reading=nu_reading)
    assert np.abs(a[-1, 0]) > 1e-5                    # the axial move happened
    scale = np.maximum(np.abs(a).max(axis=0), 1e-12)
    assert np.max(np.abs(a - b) / scale) < 1e-9


_UNCOMPILED = """
import json, sys
sys.path.insert(0, "tests")
from maglev_shaft._jit import JIT_ENABLED
import test_kernels as t
print(json.dumps({"jit": JIT_ENABLED, "x": t._voltage_loop(True, 12)[-1].tolist()}))
"""


def test_kernels_without_numba_give_the_compiled_results() -> None:
    """``MAGLEV_JIT=0`` (as without numba): every kernel runs as plain Python, same numbers."""
    env = dict(os.environ, MAGLEV_JIT="0")
    proc = subprocess.run([sys.executable, "-c", _UNCOMPILED], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["jit"] is False
    compiled = _voltage_loop(True, 12)[-1]
    uncompiled = np.asarray(res["x"])
    # per quantity (positions, rates, flux linkages, voltages, nu): 1e-11 of the relative
    # error and 1e-11 of the block's scale (numba's libm and Python's differ in the last bit)
    for block in (slice(0, 6), slice(6, 12), slice(12, 22), slice(22, 32), slice(32, 37)):
        a, b = uncompiled[block], compiled[block]
        assert np.allclose(a, b, rtol=1e-11, atol=1e-11 * np.abs(b).max())


@pytest.mark.parametrize("identical", [True, False])
def test_master_shares_installed_package_only_when_identical(tmp_path: Path, monkeypatch, identical: bool) -> None:
    """Bundled packages equal to installed ones are imported from the installation (numba cache)."""
    from orchestrator.master import _share_installed_packages

    name = f"maglev_sharetest_{'same' if identical else 'diff'}"
    site, resources = tmp_path / "site", tmp_path / "resources"
    for root, text in ((site, "X = 1\n"), (resources, "X = 1\n" if identical else "X = 2\n")):
        (root / name).mkdir(parents=True)
        (root / name / "__init__.py").write_text(text)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.delitem(sys.modules, name, raising=False)
    try:
        _share_installed_packages(resources)
        if identical:
            assert Path(sys.modules[name].__file__).parent == site / name
        else:
            assert name not in sys.modules
    finally:
        sys.modules.pop(name, None)


def test_planned_bulk_access_equals_pythonfmu() -> None:
    """The slaves' planned get_real/set_real give PythonFMU's results, and type errors (raised
    with ``fmi_error_status``, see maglev_fmi; tests/test_fmi_conformance.py has the rest)."""
    from pythonfmu import Fmi2Slave, Real

    from maglev_plant.shaft_plant_current import ShaftPlantCurrent

    s = ShaftPlantCurrent(instance_name="p", resources="/tmp", visible=False, fmi_error_status=True)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    reals = [vr for vr, v in s.vars.items() if isinstance(v, Real)]
    inputs = [vr for vr in reals if s.vars[vr].causality.name == "input"]
    values = [0.1 * (j + 1) for j in range(len(inputs))]
    s.set_real(inputs, values)
    assert Fmi2Slave.get_real(s, inputs) == values
    s.do_step(0.0, 1e-3)
    assert s.get_real(reals) == Fmi2Slave.get_real(s, reals)
    s.set_real(inputs, [0.0] * len(inputs))             # same plan, new values
    assert s.get_real(inputs) == [0.0] * len(inputs)
    other = next(vr for vr, v in s.vars.items() if not isinstance(v, Real))
    with pytest.raises(TypeError):
        s.get_real([reals[0], other])
    with pytest.raises(TypeError):
        s.set_real([other], [1.0])


def test_plant_step_kernel_limits_currents_like_numpy() -> None:
    """Current limit of the amplifiers in the compiled step equals the numpy path."""
    sims = _pair("current", PlantEffects(amp_i_max=1.5), np.zeros(6))
    coil = M.hover_currents() * 1.3                       # the upper coils exceed 1.5 A
    assert coil.max() > 1.5
    for _ in range(5):
        for s in sims:
            s.step(1e-3, PlantInputs(coil=coil))
    ref, fast = sims
    assert np.abs(fast.x - ref.x).max() <= 1e-12 * max(np.abs(ref.x).max(), 1e-9)
    free = ShaftSimulator(P)
    for _ in range(5):
        free.step(1e-3, PlantInputs(coil=coil))
    assert np.abs(free.x - fast.x).max() > 1e-8             # the limit changed the motion
    with pytest.raises(ValueError, match="non-finite"):
        fast.step(1e-3, PlantInputs(coil=np.full(10, np.nan)))
