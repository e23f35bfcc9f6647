"""Tests of the built plant FMUs through FMPy (fixture ``fmu_paths`` of conftest.py)."""
from __future__ import annotations

import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_helpers import FmuInstance

from maglev_plant import InitialState, PlantInputs, ShaftSimulator
from maglev_shaft import COILS, MODEL_SHA256, BackupBearings, ShaftParameters

PLANTS = ("ShaftPlantCurrent", "ShaftPlantVoltage")
G = 9.81
M = 6.0
THETA1 = 3.0e-3
L_FV, L_FH = 0.11, 0.13
K_RADIAL, SIGMA_RADIAL = 3.8e-6, 0.5e-3
TA = 1.0e-3
SENSORS = ("X", "Y_mv", "Y_mh", "Z_mv", "Z_mh", "omega", "phi")
TRUTH = ("Y", "Z", "psi", "theta", "touchdown", "P_loss")
OUTPUTS = SENSORS + TRUTH
INITIAL = ("X_0", "Y_0", "Z_0", "psi_0", "theta_0", "phi_0",
           "X_dot_0", "Y_dot_0", "Z_dot_0", "psi_dot_0", "theta_dot_0", "omega_0")
IDX = {c: n for n, c in enumerate(COILS)}


def hover_by_hand() -> tuple[float, float]:
    i_v = math.sqrt(M * G * L_FH / (L_FV + L_FH) / K_RADIAL) * SIGMA_RADIAL
    i_h = math.sqrt(M * G * L_FV / (L_FV + L_FH) / K_RADIAL) * SIGMA_RADIAL
    return i_v, i_h


def design_defaults() -> dict[str, float]:
    """docs/design.md section 6 (written out by hand)."""
    d = {"m": 6.0, "Theta1": 3.0e-3, "Theta2": 5.5e-2, "l_fv": 0.11, "l_fh": 0.13,
         "l_mv": 0.135, "l_mh": 0.155, "g_x": 0.0, "g_y": -9.81, "g_z": 0.0,
         "clearance_radial": 0.25e-3, "clearance_axial": 0.30e-3}
    for c in COILS:
        axial = c.startswith("x")
        d[f"k_{c}"] = 9.5e-6 if axial else 3.8e-6
        d[f"sigma_{c}"] = 1.0e-3 if axial else 0.5e-3
        d[f"R_{c}"] = 1.2 if axial else 1.0
    return d


def coil_prefix(model: str) -> str:
    return "i" if model == "ShaftPlantCurrent" else "u"


# ---------------------------------------------------------------------- model description
@pytest.mark.parametrize("model", PLANTS)
def test_validate_and_units(fmu_paths: dict[str, Path], model: str) -> None:
    path = fmu_paths[model]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.modelName == model
    assert md.coSimulation is not None and md.coSimulation.canGetAndSetFMUstate
    defined = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, f"{v.name} has no description"
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"
            assert v.unit in defined, f"unit {v.unit} of {v.name} not in UnitDefinitions"


@pytest.mark.parametrize("model", PLANTS)
def test_interface_of_design_section_6(fmu_paths: dict[str, Path], model: str) -> None:
    md = read_model_description(str(fmu_paths[model]))
    var = {v.name: v for v in md.modelVariables}
    pre = coil_prefix(model)
    expected_inputs = {f"{pre}_{c}": ("A" if pre == "i" else "V") for c in COILS}
    expected_inputs.update({"D_phi": "N.m", "F_dist_x": "N", "F_dist_y": "N", "F_dist_z": "N"})
    expected_outputs = {"X": "m", "Y_mv": "m", "Y_mh": "m", "Z_mv": "m", "Z_mh": "m",
                        "omega": "rad/s", "phi": "rad", "Y": "m", "Z": "m", "psi": "rad",
                        "theta": "rad", "touchdown": "1", "P_loss": "W"}
    if model == "ShaftPlantVoltage":
        expected_outputs.update({f"i_{c}": "A" for c in COILS})
    for name, unit in expected_inputs.items():
        assert var[name].causality == "input", name
        assert var[name].type == "Real" and var[name].unit == unit, name
        assert float(str(var[name].start)) == 0.0, name
    for name, unit in expected_outputs.items():
        assert var[name].causality == "output", name
        assert var[name].unit == unit, name
    assert {n for n, v in var.items() if v.causality == "input"} == set(expected_inputs)
    assert {n for n, v in var.items() if v.causality == "output"} == set(expected_outputs)
    defaults = design_defaults()
    for name, value in defaults.items():
        assert var[name].causality == "parameter", name
        assert float(str(var[name].start)) == pytest.approx(value, rel=1e-15), name
    units = {"m": "kg", "Theta1": "kg.m2", "l_fv": "m", "g_y": "m/s2", "k_vy_p": "N.m2/A2",
             "sigma_x_p": "m", "R_hz_n": "Ohm", "X_0": "m", "psi_0": "rad", "omega_0": "rad/s",
             "Y_dot_0": "m/s", "psi_dot_0": "rad/s"}
    for name, unit in units.items():
        assert var[name].unit == unit, name
    for name in INITIAL:
        assert var[name].causality == "parameter" and float(str(var[name].start)) == 0.0, name
    assert var["model_sha256"].start == MODEL_SHA256


# ---------------------------------------------------------------------- runs vs. in-process
def run_fmu(path: Path, inputs: dict[str, float], n: int, h: float = TA,
            parameters: dict[str, float] | None = None, names: tuple[str, ...] = OUTPUTS,
            every: int = 1) -> np.ndarray:
    with FmuInstance(path, "run", parameters=parameters) as fmu:
        fmu.set(inputs)
        rows = []
        for k in range(n):
            fmu.step(h)
            if (k + 1) % every == 0:
                rows.append(fmu.get(names))
        assert not [m for s, m in fmu.messages if s >= 2]
    return np.array(rows)


def run_in_process(mode: str, inputs: dict[str, float], n: int, parameters: dict[str, float] | None = None
                   ) -> np.ndarray:
    parameters = dict(parameters or {})
    init = np.array([parameters.pop(name, 0.0) for name in INITIAL])
    psi0 = np.array([parameters.pop(f"Psi_{c}_0", 0.0) for c in COILS])
    sim = ShaftSimulator(ShaftParameters.from_flat(parameters), BackupBearings(), mode=mode,  # type: ignore[arg-type]
                         initial=InitialState(q=init[:6], v=init[6:], psi=psi0))
    pre = "i" if mode == "current" else "u"
    coil = np.array([inputs.get(f"{pre}_{c}", 0.0) for c in COILS])
    pin = PlantInputs(coil=coil, D_phi=inputs.get("D_phi", 0.0),
                      F_dist=np.array([inputs.get(f"F_dist_{a}", 0.0) for a in "xyz"]))
    rows = []
    R = np.array(ShaftParameters.from_flat(parameters).R)
    for _ in range(n):
        sim.step(TA, pin)
        q = sim.q
        Y, Z, psi, theta = q[1], q[2], q[3], q[4]
        # sensor outputs written out from eq. (4)
        i = coil if mode == "current" else sim.measured_currents()
        rows.append([q[0], Y + 0.135 * theta, Y - 0.155 * theta, Z - 0.135 * psi, Z + 0.155 * psi,
                     sim.v[5], q[5], Y, Z, psi, theta, float(sim.touchdown), float(np.sum(R * i ** 2))])
    return np.array(rows)


@pytest.mark.parametrize("model", PLANTS)
def test_free_fall_matches_analytic_and_in_process(fmu_paths: dict[str, Path], model: str) -> None:
    inputs = {"D_phi": 0.03, "F_dist_x": 1.2, "F_dist_z": 3.0}
    out = run_fmu(fmu_paths[model], inputs, 30)
    mode = "current" if model == "ShaftPlantCurrent" else "voltage"
    ref = run_in_process(mode, inputs, 30)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12)
    col = {n: j for j, n in enumerate(OUTPUTS)}
    t_touch = math.sqrt(2 * 0.25e-3 / G)
    for k in range(int(t_touch / TA)):
        t = (k + 1) * TA
        row = out[k]
        assert row[col["Y"]] == pytest.approx(-G * t * t / 2, abs=1e-12)
        assert row[col["Y_mv"]] == pytest.approx(-G * t * t / 2, abs=1e-12)
        assert row[col["Y_mh"]] == pytest.approx(-G * t * t / 2, abs=1e-12)
        assert row[col["Z_mv"]] == pytest.approx(3.0 / M * t * t / 2, abs=1e-12)
        assert row[col["X"]] == pytest.approx(1.2 / M * t * t / 2, abs=1e-12)
        assert row[col["omega"]] == pytest.approx(0.03 / THETA1 * t, rel=1e-12)
        assert row[col["phi"]] == pytest.approx(0.03 / THETA1 * t * t / 2, rel=1e-12)
        assert row[col["touchdown"]] == 0.0
    assert out[-1, col["touchdown"]] == 1.0          # landed on the backup bearing by 30 ms


def test_hover_currents_with_initial_offset_match_in_process(fmu_paths: dict[str, Path]) -> None:
    i_v, i_h = hover_by_hand()
    inputs = {"i_vy_p": i_v, "i_hy_p": i_h}
    params = {"Y_0": 20e-6, "Z_0": -10e-6, "theta_dot_0": 0.01, "omega_0": 300.0, "m": 6.0}
    out = run_fmu(fmu_paths["ShaftPlantCurrent"], inputs, 30, parameters=params)
    ref = run_in_process("current", inputs, 30, parameters=params)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12)
    col = {n: j for j, n in enumerate(OUTPUTS)}
    # the unstable equilibrium: the offset grows, the shaft is pulled up onto the stop
    assert out[0, col["Y"]] > 20e-6
    assert out[-1, col["touchdown"]] == 1.0
    # P_loss = sum R i^2 (R = 1 Ohm for the radial coils)
    np.testing.assert_allclose(out[:, col["P_loss"]], i_v ** 2 + i_h ** 2, rtol=1e-12)


def test_hover_equilibrium_at_centre(fmu_paths: dict[str, Path]) -> None:
    i_v, i_h = hover_by_hand()
    out = run_fmu(fmu_paths["ShaftPlantCurrent"], {"i_vy_p": i_v, "i_hy_p": i_h}, 10)
    assert np.max(np.abs(out[:, :5])) < 1e-12


def test_p_loss_consistent_with_inputs_at_start(fmu_paths: dict[str, Path]) -> None:
    """P_loss = sum R i^2 must describe the inputs also at the start time (after initialization)."""
    i_v, i_h = hover_by_hand()
    with FmuInstance(fmu_paths["ShaftPlantCurrent"], "p0", parameters={"i_vy_p": i_v, "i_hy_p": i_h}) as fmu:
        p0 = fmu.get(["P_loss"])[0]
        fmu.step(TA)
        p1 = fmu.get(["P_loss"])[0]
    assert p1 == pytest.approx(i_v ** 2 + i_h ** 2, rel=1e-12)
    assert p0 == pytest.approx(i_v ** 2 + i_h ** 2, rel=1e-12)


@pytest.mark.parametrize("model", PLANTS)
def test_communication_step_size_independence(fmu_paths: dict[str, Path], model: str) -> None:
    i_v, i_h = hover_by_hand()
    if model == "ShaftPlantCurrent":
        inputs = {"i_vy_p": i_v, "i_hy_p": i_h, "i_vz_n": 0.3}
        params = {"Y_0": 10e-6, "Z_0": 5e-6, "psi_dot_0": 0.01, "omega_0": 300.0}
    else:   # hover fluxes Psi = 2 k i / sigma held by u = R i
        inputs = {"u_vy_p": i_v, "u_hy_p": i_h, "u_vz_n": 0.3}
        params = {"Y_0": 10e-6, "Z_0": 5e-6, "psi_dot_0": 0.01, "omega_0": 300.0,
                  "Psi_vy_p_0": 2 * K_RADIAL * i_v / SIGMA_RADIAL, "Psi_hy_p_0": 2 * K_RADIAL * i_h / SIGMA_RADIAL}
    coarse = run_fmu(fmu_paths[model], inputs, 10, TA, params)
    fine = run_fmu(fmu_paths[model], inputs, 40, TA / 4, params, every=4)
    assert np.all(coarse[:, OUTPUTS.index("touchdown")] == 0.0)
    assert np.ptp(coarse[:, 1]) > 4e-6                         # the shaft did move
    np.testing.assert_allclose(coarse[:, :5], fine[:, :5], rtol=0, atol=1e-9)
    np.testing.assert_allclose(coarse[:, 7:11], fine[:, 7:11], rtol=0, atol=1e-9)


def test_voltage_plant_rl_rise_and_currents(fmu_paths: dict[str, Path]) -> None:
    V, R, k, sigma = 1.5, 1.2, 9.5e-6, 1.0e-3
    L = 2 * k / sigma
    names = ("i_x_p", "i_x_n", "i_vy_p", "X", "Y", "P_loss")
    out = run_fmu(fmu_paths["ShaftPlantVoltage"], {"u_x_p": V, "u_x_n": V}, 40,
                  parameters={"g_y": 0.0}, names=names)
    for n, row in enumerate(out):
        t = (n + 1) * TA
        i = V / R * (1 - math.exp(-R * t / L))
        assert row[0] == pytest.approx(i, rel=1e-6)
        assert row[1] == pytest.approx(i, rel=1e-6)
        assert row[2] == 0.0 and row[3] == 0.0 and row[4] == 0.0
        assert row[5] == pytest.approx(2 * R * i * i, rel=1e-5)


def test_voltage_plant_hover_flux_parameters(fmu_paths: dict[str, Path]) -> None:
    i_v, i_h = hover_by_hand()
    params = {"Psi_vy_p_0": 2 * K_RADIAL * i_v / SIGMA_RADIAL, "Psi_hy_p_0": 2 * K_RADIAL * i_h / SIGMA_RADIAL}
    with FmuInstance(fmu_paths["ShaftPlantVoltage"], "hv", parameters=params) as fmu:
        assert fmu.get(["i_vy_p", "i_hy_p"]) == pytest.approx([i_v, i_h], rel=1e-12)
        fmu.set({"u_vy_p": 1.0 * i_v, "u_hy_p": 1.0 * i_h})       # u = R i: constant flux
        for _ in range(10):
            fmu.step(TA)
        assert np.max(np.abs(fmu.get(["X", "Y", "Z", "psi", "theta"]))) < 1e-12
        assert fmu.get(["i_vy_p", "i_hy_p"]) == pytest.approx([i_v, i_h], rel=1e-12)


def test_model_hash_output(fmu_paths: dict[str, Path]) -> None:
    for model in PLANTS:
        with FmuInstance(fmu_paths[model], "hash") as fmu:
            assert fmu.get_string("model_sha256") == MODEL_SHA256


# ---------------------------------------------------------------------- FMU state
@pytest.mark.parametrize("model", PLANTS)
def test_get_set_fmu_state_is_exact(fmu_paths: dict[str, Path], model: str) -> None:
    pre = coil_prefix(model)
    with FmuInstance(fmu_paths[model], "state", parameters={"theta_dot_0": 0.02, "omega_0": 200.0}) as fmu:
        fmu.set({f"{pre}_vy_p": 1.5, f"{pre}_hy_p": 1.2, "D_phi": 0.01})
        for _ in range(5):
            fmu.step(TA)
        state = fmu.fmu.getFMUstate()
        t_saved = fmu.time
        run1 = []
        for k in range(25):                          # includes a touchdown
            if k == 10:
                fmu.set({f"{pre}_vz_p": 0.7})
            fmu.step(TA)
            run1.append(fmu.get(OUTPUTS))
        assert any(r[OUTPUTS.index("touchdown")] == 1.0 for r in run1)
        fmu.fmu.setFMUstate(state)
        fmu.time = t_saved
        fmu.set({f"{pre}_vz_p": 0.0})                # the inputs at the saved point were restored too
        run2 = []
        for k in range(25):
            if k == 10:
                fmu.set({f"{pre}_vz_p": 0.7})
            fmu.step(TA)
            run2.append(fmu.get(OUTPUTS))
        fmu.fmu.freeFMUstate(state)
    assert run1 == run2


# ---------------------------------------------------------------------- guards
@pytest.mark.parametrize("model, name, value", [
    ("ShaftPlantCurrent", "i_vy_p", float("nan")),
    ("ShaftPlantCurrent", "D_phi", float("inf")),
    ("ShaftPlantVoltage", "u_hz_n", float("nan")),
    ("ShaftPlantVoltage", "F_dist_y", float("-inf")),
])
def test_non_finite_input_is_discarded(fmu_paths: dict[str, Path], model: str, name: str, value: float) -> None:
    with FmuInstance(fmu_paths[model], "nan") as fmu:
        fmu.set({f"{coil_prefix(model)}_x_p": 0.5})
        for _ in range(3):
            fmu.step(TA)
        before = fmu.get(OUTPUTS)
        saved = fmu.fmu.getFMUState()
        fmu.set({name: value})
        with pytest.raises(FMICallException) as exc:
            fmu.step(TA)
        assert exc.value.status == 2                 # fmi2Discard
        assert fmu.get(OUTPUTS) == before
        assert name in fmu.log_text()
        # FMI 2.0 StepFailed: no more inputs or steps until a state is restored
        with pytest.raises(FMICallException) as refused:
            fmu.set({name: 0.0})
        assert refused.value.status == 3             # fmi2Error
        fmu.fmu.setFMUState(saved)
        fmu.fmu.freeFMUState(saved)
        # restored to the last good point, it goes on from there
        fmu.set({name: 0.0})
        fmu.step(TA)
        assert all(math.isfinite(v) for v in fmu.get(OUTPUTS))
        assert fmu.get(["Y"])[0] == pytest.approx(-G * (4 * TA) ** 2 / 2, abs=1e-12)


@pytest.mark.parametrize("params, needle", [
    ({"m": -1.0}, "m"),
    ({"k_vy_p": 0.0}, "k_vy_p"),
    ({"Theta2": float("nan")}, "Theta2"),
    ({"sigma_x_n": float("inf")}, "sigma_x_n"),
    ({"clearance_radial": 0.6e-3}, "clearance_radial"),
    ({"h_max": 0.0}, "h_max"),
    ({"Y_0": 0.3e-3}, "Y_0"),
])
def test_bad_parameter_fails_initialization(fmu_paths: dict[str, Path], params: dict, needle: str) -> None:
    """The failure is logged with error status at initialization and every step is refused.

    With the FMUs' own native wrapper fmi2ExitInitializationMode returns fmi2Error (and the
    instance is in the Error state); with PythonFMU 0.7's binary it returns fmi2OK (that
    binary cannot return an error status there without corrupting the host, see maglev_fmi)
    and every step is refused with fmi2Discard."""
    path = fmu_paths["ShaftPlantCurrent"]
    fmu = FmuInstance(path, "bad", parameters=params, initialize=False)
    try:
        try:
            fmu.exit_initialization()
            step_status = 2                          # PythonFMU's binary: fmi2Discard
        except FMICallException as exc:
            assert exc.status == 3                   # native wrapper: fmi2Error
            step_status = 3
        errors = [text for status, text in fmu.messages if status >= 3]
        assert errors and "initialization failed" in errors[0]
        assert re.search(rf"\b{needle}\b", errors[0]), errors[0]
        with pytest.raises(FMICallException) as exc:
            fmu.step(TA)
        assert exc.value.status == step_status
    finally:
        fmu.free()
    # the host keeps running and a new instance works
    with FmuInstance(path, "good") as good:
        good.step(TA)
        assert good.get(["Y"])[0] == pytest.approx(-G * TA ** 2 / 2, abs=1e-15)


def test_repeated_instantiation_in_one_process(fmu_paths: dict[str, Path]) -> None:
    """A master must be able to run a scenario several times (or two plants) in one process.

    Runs in a fresh interpreter (the failure mode can be a segmentation fault) with plain
    ``fmpy.simulate_fmu``, the way a user would.  Every run must give the right result.

    The process must also exit cleanly: PythonFMU 0.7's binary aborted some such processes at
    exit ("corrupted double-linked list", a double destruction of a static object:
    docs/native_wrapper.md); our native wrapper has no exit-time teardown.
    """
    script = textwrap.dedent("""
        import sys
        from fmpy import simulate_fmu
        for path in sys.argv[1:]:
            for n in range(3):
                r = simulate_fmu(path, stop_time=0.005, output_interval=1e-3, output=["Y"])
                print(path, n, repr(float(r["Y"][-1])), flush=True)
        print("ALL RUNS DONE", flush=True)
    """)
    paths = [str(fmu_paths[m]) for m in PLANTS]
    proc = subprocess.run([sys.executable, "-c", script, *paths], capture_output=True, text=True,
                          timeout=120, cwd="/tmp")
    lines = proc.stdout.strip().splitlines()
    assert lines and lines[-1] == "ALL RUNS DONE", (f"rc={proc.returncode}\nstdout:\n{proc.stdout}\n"
                                                    f"stderr:\n{proc.stderr[-3000:]}")
    assert proc.returncode == 0, f"rc={proc.returncode}\nstderr:\n{proc.stderr[-3000:]}"
    assert len(lines) == 7
    for line in lines[:-1]:
        assert float(line.split()[-1]) == pytest.approx(-G * 0.005 ** 2 / 2, abs=1e-12)


def test_failed_initialization_then_free_instance_keeps_host_alive(fmu_paths: dict[str, Path]) -> None:
    """After a refused parameter set (and a refused step) the host frees the instance and goes
    on; its interpreter must stay intact.

    Runs in a fresh interpreter (the failure mode is a segmentation fault).  The helper's
    work-around for the repeated-instantiation problem is active, so only this path is tested.
    """
    script = textwrap.dedent("""
        import gc, sys
        sys.path.insert(0, sys.argv[1])
        from fmpy.fmi1 import FMICallException
        from fmu_helpers import FmuInstance
        path = sys.argv[2]
        for n in range(4):
            bad = FmuInstance(path, f"bad{n}", parameters={"m": -1.0}, initialize=False)
            try:
                bad.fmu.exitInitializationMode()     # fmi2Error with the native wrapper
            except FMICallException:
                pass
            try:
                bad.fmu.doStep(0.0, 1e-3)
                raise SystemExit("a step after a failed initialization was not refused")
            except FMICallException:
                pass
            try:
                bad.fmu.terminate()                  # not allowed in the Error state
            except FMICallException:
                pass
            bad.fmu.freeInstance()
            gc.collect()
            junk = [dict(a=i) for i in range(50000)]
            del junk
            gc.collect()
        with FmuInstance(path, "good") as good:
            good.step(1e-3)
            print(repr(good.get(["Y"])[0]), flush=True)
        gc.collect()
        print("OK", flush=True)
    """)
    tests_dir = str(Path(__file__).resolve().parents[1])
    for model in PLANTS:
        proc = subprocess.run([sys.executable, "-c", script, tests_dir, str(fmu_paths[model])],
                              capture_output=True, text=True, timeout=120, cwd="/tmp")
        assert proc.returncode == 0, (f"{model}: rc={proc.returncode}\nstdout:\n{proc.stdout}\n"
                                      f"stderr:\n{proc.stderr[-3000:]}")
        lines = proc.stdout.strip().splitlines()
        assert lines[-1] == "OK"
        assert float(lines[-2]) == pytest.approx(-G * 1e-6 / 2, abs=1e-15)
