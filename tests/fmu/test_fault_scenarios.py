"""Faults through the FMUs and the master: seeded noise in the FMU state, the fault scenarios,
determinism, Ctrl-C, an FMU failing mid-run."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from fmu_helpers import FmuInstance

from orchestrator.master import run_scenario
from orchestrator.metrics import compute_metrics
from orchestrator.scenario import load_scenario, scenario_from_dict


def test_plant_fmu_noise_is_seeded_and_part_of_the_fmu_state(fmu_paths):
    def run(seed):
        with FmuInstance(fmu_paths["ShaftPlantCurrent"], f"n{seed}", {"noise_std": 1e-6, "noise_seed": seed}) as f:
            out = []
            for _ in range(5):
                f.step(1e-3)
                out.append(f.get(["Y_mv", "Y"]))
            s, t = f.fmu.getFMUstate(), f.time
            a = [f.get(["Y_mv"])] + [(f.step(1e-3), f.get(["Y_mv"]))[1] for _ in range(3)]
            f.fmu.setFMUstate(s)
            f.time = t                   # the restored state goes on from its own time
            b = [f.get(["Y_mv"])] + [(f.step(1e-3), f.get(["Y_mv"]))[1] for _ in range(3)]
            assert a == b
            return np.array(out)
    r1, r2, r3 = run(1), run(1), run(2)
    assert np.array_equal(r1, r2) and not np.array_equal(r1[:, 0], r3[:, 0])
    assert np.array_equal(r1[:, 1], r3[:, 1])               # truth unaffected by the noise
    assert np.std(r1[:, 0] - r1[:, 1]) > 0.2e-6


# ---------------------------------------------------------------- fault scenarios through the master
@pytest.fixture(scope="module")
def fault_metrics(fmu_dir):
    out = {}
    for name in ("unbalance", "noise", "mismatch", "mismatch-nobeta", "impulse", "dropout", "drop", "fig2-mean"):
        sc = load_scenario(name, fmu_dir)
        res = run_scenario(sc, None)
        out[name] = (compute_metrics(res.data, sc.metrics), res)
    return out


def test_unbalance_stays_stable_without_touchdown(fault_metrics):
    m, res = fault_metrics["unbalance"]
    assert m["health"]["first_touchdown_s"] is None and m["health"]["nonfinite_columns"] == []
    assert 5e-6 < m["orbit_v-plane"]["steady_max_error_m"] < 30e-6   # larger than balanced, bounded


def test_noise_raises_current_jitter_but_tracking_holds(fault_metrics):
    m, _ = fault_metrics["noise"]
    base, _ = fault_metrics["fig2-mean"]
    assert m["jitter_currents"]["max_rms_step_change"] > 1.5 * base["jitter_currents"]["max_rms_step_change"]
    assert m["tracking_Y"]["all"]["max_abs_error_m"] < 20e-6
    assert m["health"]["first_touchdown_s"] is None


def test_beta_feedback_removes_the_steady_error_of_model_mismatch(fault_metrics):
    on, _ = fault_metrics["mismatch"]
    off, _ = fault_metrics["mismatch-nobeta"]
    assert on["tracking_Y"]["steady"]["final_abs_error_m"] < 0.2e-6
    assert off["tracking_Y"]["steady"]["final_abs_error_m"] > 10e-6
    assert off["tracking_Y"]["steady"]["max_abs_error_m"] > 20 * on["tracking_Y"]["steady"]["max_abs_error_m"]


def test_impulse_is_rejected_without_touchdown(fault_metrics):
    m, res = fault_metrics["impulse"]
    ex = m["excursion_impulse"]
    # 100 N for 5 ms: the shaft moves by tens of um but well inside the 250 um clearance
    assert 20e-6 < ex["peak_abs_error_m"] < 200e-6
    assert ex["recovery_time_s"] is not None and ex["recovery_time_s"] < 0.04
    assert m["health"]["first_touchdown_s"] is None
    assert m["tracking_Y"]["before"]["max_abs_error_m"] < 1e-9


def test_dropout_is_bridged(fault_metrics):
    m, res = fault_metrics["dropout"]
    assert res.data["controller.n_missing"][-1] == 3
    assert np.isnan(res.data["plant.Y_mv"]).any()
    assert m["health"]["nonfinite_columns"] == []          # only the allowed sensor column is NaN
    assert m["health"]["first_touchdown_s"] is None
    assert m["tracking_Y"]["dropout"]["max_abs_error_m"] < 10e-6
    assert m["tracking_Y"]["after"]["max_abs_error_m"] < 15e-6


def test_drop_lands_on_the_backup_bearing_without_nan(fault_metrics):
    m, res = fault_metrics["drop"]
    h = m["health"]
    assert h["nonfinite_columns"] == []
    # free fall through the 0.25 mm clearance takes sqrt(2 c/g) = 7.1 ms after the currents stop
    assert 0.021 + math.sqrt(2 * 0.25e-3 / 9.81) - 0.002 < h["first_touchdown_s"] < 0.021 + 0.0085
    assert res.data["plant.touchdown"][-1] == 1.0
    assert res.data["plant.Y"][-1] == pytest.approx(-0.25e-3, abs=2e-6)


# ---------------------------------------------------------------- determinism and isolation
def test_same_scenario_twice_gives_byte_identical_csv(tmp_path, fmu_dir):
    sc = load_scenario("noise", fmu_dir, {"scenario.stop_time": "0.02"})
    a = run_scenario(sc, tmp_path / "a")
    b = run_scenario(sc, tmp_path / "b")
    assert a.csv_path is not None and b.csv_path is not None
    assert a.csv_path.read_bytes() == b.csv_path.read_bytes()


def test_two_plants_side_by_side_do_not_share_state(fmu_dir):
    def scenario(instances):
        raw = {"scenario": {"name": "two", "stop_time": 0.01, "step_size": 0.001},
               "fmus": {n: {"fmu": "ShaftPlantCurrent", "unconnected": ["*"], "parameters": p}
                        for n, p in instances.items()},
               "connections": {"auto": False}}
        return scenario_from_dict(raw, fmu_dir=fmu_dir)
    both = run_scenario(scenario({"a": {"Y_0": -1e-4}, "b": {"Z_0": 1e-4, "noise_std": 1e-6}}), None).data
    alone_a = run_scenario(scenario({"a": {"Y_0": -1e-4}}), None).data
    alone_b = run_scenario(scenario({"b": {"Z_0": 1e-4, "noise_std": 1e-6}}), None).data
    for key in ("a.Y", "a.Z", "a.Y_mv"):
        assert np.array_equal(both[key], alone_a[key])
    for key in ("b.Y", "b.Z", "b.Z_mv"):
        assert np.array_equal(both[key], alone_b[key])
    assert not np.array_equal(both["a.Y"], both["b.Y"])


def test_ctrl_c_stops_cleanly_and_keeps_results(tmp_path, fmu_dir):
    env = dict(os.environ)
    # 3 s of simulated time (30000 communication points): long enough to be interrupted while it runs
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", "fig2", "--out", str(tmp_path),
                             "--fmu-dir", str(fmu_dir), "--set", "scenario.stop_time=3"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=str(tmp_path))
    def growing() -> bool:  # while running, the files are in fig2.incomplete-XXXXXXXX/
        return any(p.stat().st_size >= 20000 for p in tmp_path.glob("fig2.incomplete-*/fig2.csv"))

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not growing():
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err.strip().splitlines()[-1]
    kept = tmp_path / "fig2.incomplete"  # kept, marked incomplete; no fig2/ presented as results
    assert not (tmp_path / "fig2").exists() and not list(tmp_path.glob("fig2.incomplete-*"))
    assert "interrupted" in (kept / "INCOMPLETE.txt").read_text()
    lines = (kept / "fig2.csv").read_text().splitlines()
    assert lines[0].startswith("time,") and 10 < len(lines) < 30002
    assert all(len(line.split(",")) == len(lines[0].split(",")) for line in lines)
    assert (kept / "fig2.mat").exists()


def test_fmu_failing_mid_run_keeps_csv_and_names_fmu_time_and_message(tmp_path, fmu_dir, capsys):
    """A closing air gap is impossible with the backup bearings, so force a failure with a
    NaN disturbance input set by an event: the plant refuses the step."""
    from orchestrator import cli

    scen = tmp_path / "bad.toml"
    scen.write_text(f'''
[scenario]
name = "bad"
stop_time = 0.02
step_size = 0.001
[fmus.plant]
fmu = "{fmu_dir / 'ShaftPlantCurrent.fmu'}"
unconnected = ["*"]
[[events]]
time = 0.005
variable = "plant.F_dist_y"
value = nan
''')
    rc = cli.main(["run", str(scen), "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert "plant" in err[-1] and "0.005" in err[-1] and "F_dist_y" in err[-1]
    rows = (tmp_path / "out" / "bad.incomplete" / "bad.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(0.005)
