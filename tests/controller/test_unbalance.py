"""Synchronous disturbance estimation in the closed loop (docs/design.md section 4.7): the
compensation bound (1.3x the balanced orbit error) in a short run, force-free rotation, switching the mode, the
compiled and the Python path, the voltage controller, and the report's force analysis."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sync_loops import HOLD, ORBIT, VOLT, loop, unbalance_short_loops as short_loops

from maglev_control.builder import build_controller
from maglev_shaft import ShaftParameters
from orchestrator.paper.unbalance import bearing_force, force_spectrum, synchronous_component

M = ShaftParameters().m


def orbit_error(rows, start, stop=math.inf):
    m = (rows[:, 0] >= start - 1e-12) & (rows[:, 0] < stop - 1e-12)
    return float(np.hypot(rows[m, 1] - rows[m, 3], rows[m, 2] - rows[m, 4]).max())


def sync_force(rows, start, stop):
    m = (rows[:, 0] >= start - 1e-12) & (rows[:, 0] < stop - 1e-12)
    F = rows[m, 5] + 1j * rows[m, 6]
    return abs(np.mean(F * np.exp(-1j * rows[m, 7])))


def test_compensation_reaches_the_bound_in_a_short_run():
    """Fig. 3 orbit at 500 rad/s, e = 5 um: unbalanced the steady orbit error is several times
    the balanced one; compensated within 1.3x, with no more peak current than uncompensated."""
    balanced = loop(ORBIT, 0.0)
    unbalanced = loop(ORBIT, 5e-6)
    comp = loop(ORBIT, 5e-6, harmonic=1)
    e_bal, e_unb, e_comp = (orbit_error(r, 0.05) for r in (balanced, unbalanced, comp))
    assert e_unb > 2.5 * e_bal
    assert e_comp <= 1.3 * e_bal
    assert comp[:, 8].max() <= unbalanced[:, 8].max()
    # the estimate is the unbalance acceleration e omega^2 = 1.25 m/s2, up to the synchronous
    # residual of the mean-value law on this synchronous orbit (docs/design.md section 4.7)
    assert abs(complex(comp[-1, 9], comp[-1, 10])) == pytest.approx(5e-6 * 500.0 ** 2, rel=0.2)


_UNCOMPILED = """
import json, sys
sys.path.insert(0, "tests/controller")
from maglev_shaft._jit import JIT_ENABLED
import sync_loops as t
print(json.dumps({"jit": JIT_ENABLED, "loops": t.unbalance_short_loops()}))
"""


def test_compiled_and_python_paths_agree():
    """One form per equation: the same functions compiled and as plain Python (``MAGLEV_JIT=0``)
    give the same loops with the synchronous terms (both modes, both controllers)."""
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
        assert np.abs(b[:, 9:13]).max() > 0.1                     # the estimate is on
        assert np.max(np.abs(a - b)[:, live] / scale[live]) < 1e-9


def test_modes_switch_mid_run_and_force_free_rotation_needs_no_synchronous_force():
    """Hold the centre at 500 rad/s with e = 5 um; harmonic 0 -> 1 -> 2 -> 0 mid-run.
    Compensation: the shaft stays at the centre, the bearings supply m e omega^2.
    Force-free: the geometric centre orbits at about e, the synchronous bearing force is near 0.
    Off again: back to the uncompensated response."""
    e, om = 5e-6, 500.0
    rows = loop(HOLD, e, harmonic=0, T=0.24, switches=((60, 1), (120, 2), (180, 0)))
    mew2 = M * e * om * om                                     # 7.5 N
    # windows of whole revolutions (0.02 s = 1.59 turns; the hover force cancels only over whole
    # turns, so windows of 5 turns: 0.0628 s) are too long here; a 0.02 s window leaks the hover
    # force: compare with the balanced run's leakage in the same windows
    ref = loop(HOLD, 0.0, harmonic=0, T=0.24)
    win = [(0.035, 0.06), (0.095, 0.12), (0.155, 0.18), (0.215, 0.24)]

    def dsync(w):
        m = (rows[:, 0] >= w[0] - 1e-12) & (rows[:, 0] < w[1] - 1e-12)
        F = (rows[m, 5] - ref[m, 5]) + 1j * (rows[m, 6] - ref[m, 6])
        return abs(np.mean(F * np.exp(-1j * rows[m, 7])))

    off1, comp, ff, off2 = (dsync(w) for w in win)
    assert off1 > 2.0 * mew2                         # the loop amplifies the unbalance force
    assert comp == pytest.approx(mew2, rel=0.05)
    assert ff < 0.02 * mew2
    assert off2 == pytest.approx(off1, rel=0.02)
    # the shaft's geometric centre: at rest in compensation, orbiting at e in force-free rotation
    assert orbit_error(rows, *win[1]) < 0.05 * e
    assert orbit_error(rows, *win[2]) == pytest.approx(e, rel=0.05)
    # the estimate survives the switch 1 -> 2 and is dropped when switched off
    d_comp, d_ff = (abs(complex(*rows[np.searchsorted(rows[:, 0], w[1] - 1e-9) - 1, 9:11])) for w in win[1:3])
    assert d_comp == pytest.approx(e * om * om, rel=0.05) and d_ff == pytest.approx(d_comp, rel=0.05)
    assert np.all(rows[rows[:, 0] > 0.182, 9:13] == 0.0)


def test_inactive_below_the_minimum_speed_is_the_paper_observer():
    """Without spin the extension is inactive: the loop is bit-identical to harmonic = 0."""
    traj = {"Y": {"initial": 0.0, "moves": [{"start": 0.005, "duration": 0.005, "to": 1e-4}]}}
    a = loop(traj, 0.0, harmonic=0, T=0.02, omega=0.0)
    b = loop(traj, 0.0, harmonic=1, T=0.02, omega=0.0)
    assert np.array_equal(a, b)


def test_voltage_controller_compensates_too():
    balanced = loop(ORBIT, 0.0, ctl=VOLT, mode="voltage")
    unbalanced = loop(ORBIT, 5e-6, ctl=VOLT, mode="voltage")
    comp = loop(ORBIT, 5e-6, harmonic=1, ctl=VOLT, mode="voltage")
    e_bal, e_unb, e_comp = (orbit_error(r, 0.05) for r in (balanced, unbalanced, comp))
    assert e_unb > 2.5 * e_bal
    assert e_comp <= 1.3 * e_bal
    assert comp[:, 8].max() <= unbalanced[:, 8].max()


def test_bad_mode_is_refused_with_a_clear_message():
    from maglev_shaft import ParameterError

    with pytest.raises(ParameterError, match="harmonic = 3 must be 0"):
        build_controller({"harmonic": 3}, "current")


def test_force_analysis_of_a_rotating_force():
    """The report's force analysis: synchronous amplitude by the measured angle over whole turns,
    spectrum peak at +omega with the amplitude; the force law from recorded columns."""
    t = np.arange(0.0, 0.2, 1e-4)
    om = 500.0
    phi = om * t + 0.3
    F = np.asarray(58.8 + 7.5 * np.exp(1j * (phi + 0.4)) + 2.0 * np.exp(-1j * 3 * om * t), dtype=np.complex128)
    assert synchronous_component(t, F, phi, 0.05) == pytest.approx(7.5 * np.exp(0.4j), abs=0.02)
    f, A = force_spectrum(t, F, 0.05)
    assert f[np.argmax(A)] == pytest.approx(om, abs=2 * math.pi / 0.15)
    assert A.max() == pytest.approx(7.5, rel=0.03)
    # at the centre with the hover currents the bearing force carries the weight
    from maglev_shaft import COILS, ShaftModel

    hover = ShaftModel(ShaftParameters()).hover_currents()
    data = {"time": np.zeros(1), **{f"plant.{ax}": np.zeros(1) for ax in ("X", "Y", "Z", "psi", "theta")},
            **{f"controller.i_{c}": np.array([hover[j]]) for j, c in enumerate(COILS)}}
    assert bearing_force(data)[0] == pytest.approx(M * 9.81 + 0j, rel=1e-9)


def test_fmus_declare_the_mode_tunable_and_switch_it_mid_run(fmu_paths):
    """Both controller FMUs: harmonic (tunable Integer), s_harm and harmonic_omega_min with units,
    the estimate outputs with units; through FMI, harmonic 0 -> 1 at 30 ms on the unbalanced
    Fig. 3 orbit removes most of the orbit error and the estimate appears only after the switch."""
    from fmpy import read_model_description
    from fmu_helpers import FmuInstance

    from maglev_shaft import COILS

    for name in ("ShaftControllerCurrent", "ShaftControllerVoltage"):
        md = {v.name: v for v in read_model_description(str(fmu_paths[name])).modelVariables}
        assert md["harmonic"].variability == "tunable" and md["harmonic"].type == "Integer"
        assert md["harmonic"].start in ("0", 0)
        assert md["s_harm"].unit == "rad/s" and md["harmonic_omega_min"].unit == "rad/s"
        for ax, unit in (("Y", "m/s2"), ("Z", "m/s2"), ("psi", "rad/s2"), ("theta", "rad/s2")):
            v = md[f"sync_{ax}_hat"]
            assert v.causality == "output" and v.unit == unit and v.description
    meas = ["X", "Y_mv", "Y_mh", "Z_mv", "Z_mh", "omega", "phi"]
    coil_in = [f"i_{c}" for c in COILS] + ["D_phi"]

    def run(switch_at):
        plant = FmuInstance(fmu_paths["ShaftPlantCurrent"], "plant", {"omega_0": 500.0, "unbalance_e": 5e-6},
                            initialize=False)
        ctl = FmuInstance(fmu_paths["ShaftControllerCurrent"], "controller", None, initialize=False)
        ctl.fmu.setString([ctl.vr["trajectory"]], [json.dumps(ORBIT)])
        plant.fmu.exitInitializationMode()
        ctl.fmu.exitInitializationMode()
        rows = []
        try:
            for k in range(100):
                t = k * 1e-3
                if k == switch_at:
                    ctl.set({"harmonic": 1})
                y = plant.get(meas)
                u = ctl.get(coil_in)
                rows.append([t, *plant.get(["Y", "Z"]), *ctl.get(["Y_ref", "Z_ref", "sync_Y_hat", "sync_Z_hat"])])
                ctl.set(dict(zip(meas, y, strict=True)))
                plant.set(dict(zip(coil_in, u, strict=True)))
                plant.fmu.doStep(t, 1e-3)
                ctl.fmu.doStep(t, 1e-3)
        finally:
            plant.free()
            ctl.free()
        return np.array(rows)

    off, switched = run(None), run(30)

    def err(r):
        return np.hypot(r[70:, 1] - r[70:, 3], r[70:, 2] - r[70:, 4]).max()

    assert err(switched) < 0.5 * err(off)
    assert np.all(switched[:31, 5:7] == 0.0) and np.all(off[:, 5:7] == 0.0)
    assert abs(complex(*switched[-1, 5:7])) == pytest.approx(5e-6 * 500.0 ** 2, rel=0.2)
