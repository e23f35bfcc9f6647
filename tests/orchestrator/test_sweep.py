"""Sweeps: schema validation, local pool and Dask results equal to one-by-one runs, resume,
failed and crashed runs as rows, the CLI."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import cast

import pytest

from orchestrator import cli, sweep
from orchestrator.errors import SweepError
from orchestrator.sweep import load_sweep, read_table, run_sweep, runners, spec as sweep_spec

K_COILS = ("k_x_p", "k_x_n", "k_vy_p", "k_vy_n", "k_hy_p", "k_hy_n", "k_vz_p", "k_vz_n",
           "k_hz_p", "k_hz_n")

#: 8 runs: Ta x discretization x s0; s0 = -1 fails in the controller's initialization.
SMALL = """
[sweep]
name = "small"
base = "study-step"

[grid]
Ta = [0.0005, 0.001]
"controller.discretization" = [0, 1]
"controller.s0" = [500.0, -1.0]

[set]
"controller.Ta" = "Ta"
"scenario.step_size" = "Ta / 2"
"scenario.stop_time" = 0.02
"metrics.sample_period" = "Ta"
"metrics.phases" = [["moves", 0.0, 0.02]]

[summary]
touchdown = ["max", "plant.touchdown"]
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> sweep.Sweep:
    folder = tmp_path_factory.mktemp("sweepspec")
    return load_sweep(_write(folder, SMALL), fmu_dir)


#: The same runs done one by one with the master, overrides written out by hand.  In a
#: subprocess with single-threaded OpenBLAS like the sweep's workers, so that nothing that
#: depends on the BLAS thread count can differ in the last bits.
ONE_BY_ONE = """
import json, sys
from orchestrator.master import run_scenario
from orchestrator.metrics import compute_metrics
from orchestrator.scenario import load_scenario
from orchestrator.sweep import flatten_metrics
fmu_dir, points = sys.argv[1], json.loads(sys.argv[2])
out = {}
for run_id, v in points.items():
    Ta = v["Ta"]
    sc = load_scenario("study-step", fmu_dir, {
        "controller.Ta": Ta, "controller.discretization": v["controller.discretization"],
        "controller.s0": v["controller.s0"], "scenario.step_size": Ta / 2,
        "scenario.stop_time": 0.02})
    result = run_scenario(sc)
    spec = dict(sc.metrics, sample_period=Ta, phases=[["moves", 0.0, 0.02]])
    out[run_id] = flatten_metrics(compute_metrics(result.data, spec))
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def reference(small: sweep.Sweep, fmu_dir: Path) -> dict[str, dict]:
    points = {p.run_id: p.variables for p in small.points if float(p.variables["controller.s0"]) > 0}
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", ONE_BY_ONE, str(fmu_dir), json.dumps(points)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def pool_run(small: sweep.Sweep, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("pool")
    return out, run_sweep(small, out, workers=2, progress=False)


def _metric_columns(row: dict) -> dict:
    return {k: v for k, v in row.items() if k.startswith(("tracking_", "coils."))}


# ---------------------------------------------------------------- the sweep file
def test_small_sweep_points_and_derived_settings(small):
    assert len(small.points) == 8
    assert small.variables == ("Ta", "controller.discretization", "controller.s0")
    p = small.points[2]
    assert p.variables == {"Ta": 0.0005, "controller.discretization": 1, "controller.s0": 500.0}
    assert p.settings["controller.Ta"] == 0.0005
    assert p.settings["scenario.step_size"] == 0.00025
    assert p.settings["metrics.sample_period"] == 0.0005
    assert p.settings["scenario.stop_time"] == 0.02
    assert len({q.run_id for q in small.points}) == 8
    assert small.columns[:7] == list(sweep.FIXED_COLUMNS)


def test_glob_targets_and_base_values(tmp_path, fmu_dir):
    spec = _write(tmp_path, """
        [sweep]
        name = "mm"
        base = "study-step"
        [grid]
        m_factor = [0.7, 1.3]
        k_factor = {start = 0.8, stop = 1.2, num = 3}
        [set]
        "controller.m" = "base * m_factor"
        "controller.k_*" = "base * k_factor"
        """)
    sw = load_sweep(spec, fmu_dir)
    assert len(sw.points) == 6
    last = sw.points[-1].settings
    assert last["controller.m"] == pytest.approx(6.0 * 1.3)
    assert sorted(t.partition(".")[2] for t in last if t.startswith("controller.k_")) == sorted(K_COILS)
    assert last["controller.k_x_p"] == pytest.approx(9.5e-6 * 1.2)
    assert last["controller.k_vy_n"] == pytest.approx(3.8e-6 * 1.2)
    assert "plant.m" not in last


def test_random_samples_are_reproducible_and_cross_the_grid(tmp_path, fmu_dir):
    text = """
        [sweep]
        name = "mc"
        base = "study-step"
        [grid]
        "controller.discretization" = [0, 1]
        [random]
        samples = 5
        rng_seed = 7
        [random.m_err]
        distribution = "uniform"
        low = -0.3
        high = 0.3
        [random.seed]
        distribution = "integers"
        low = 0
        high = 1000000
        [set]
        "controller.m" = "6.0 * (1 + m_err)"
        "controller.s_obs" = "1250.0 + seed % 3"
        """
    a = load_sweep(_write(tmp_path, text), fmu_dir)
    b = load_sweep(_write(tmp_path, text, "again.toml"), fmu_dir)
    assert len(a.points) == 10
    assert [p.run_id for p in a.points] == [p.run_id for p in b.points]
    errs = [float(p.variables["m_err"]) for p in a.points]
    assert all(-0.3 <= e <= 0.3 for e in errs) and len(set(errs[:5])) == 5
    assert errs[:5] == errs[5:]                      # the same samples at every grid point
    assert isinstance(a.points[0].variables["seed"], int)


@pytest.mark.parametrize("body, words", [
    ('[grid]\nTa = [1e-3]\n[sett]\n"controller.Ta" = "Ta"', "unknown key 'sett'.*close matches: set"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Taa" = "Ta"', "no parameter or input 'Taa'.*close matches: Ta"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controler.Ta" = "Ta"', "unknown instance 'controler'.*close matches: controller"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Ta" = "Taa * 2"', "unknown name 'Taa'.*close matches: Ta"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Ta" = "sqr(Ta)"', "unknown function 'sqr'.*sqrt"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Ta" = "__import__(\'os\')"', "unknown function"),
    ('[grid]\nTa = [1e-3]\ns = [1.0]\n[set]\n"controller.Ta" = "Ta"', "variable s is not used"),
    ('[grid]\n"controller.Ta" = [1e-3]\n[set]\n"controller.Ta" = 1e-3', "already set"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.k_q*" = "Ta"', "matches no parameter"),
    ('[grid]\nTa = [1e-3]\n[set]\n"scenario.stop" = "Ta"', "close matches: stop_time"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Y_ref" = "Ta"', "output"),
    ('[grid]\nTa = []\n[set]\n"controller.Ta" = "Ta"', "empty array"),
    ('[grid]\nstatus = [1]\n[set]\n"controller.Ta" = "status"', "reserved"),
    ('[random]\nsamples = 2\n[random.x]\ndistribution = "unifrom"\n[set]\n"controller.m" = "x"',
     "close matches: uniform"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Ta" = "Ta"\n[summary]\ntd = ["maxx", "plant.touchdown"]',
     "unknown reduction 'maxx'"),
    ('[grid]\nTa = [1e-3]\n[set]\n"controller.Ta" = "Ta"\n[summary]\ntd = ["max", "plant.touchdwn"]',
     "not recorded.*plant.touchdown"),
])
def test_bad_sweep_files_are_refused_with_close_matches(tmp_path, fmu_dir, body, words):
    spec = _write(tmp_path, f'[sweep]\nname = "bad"\nbase = "study-step"\n{body}\n')
    with pytest.raises(SweepError, match=words):
        load_sweep(spec, fmu_dir)


def test_unknown_base_and_builtin_names(tmp_path, fmu_dir):
    with pytest.raises(SweepError, match="fig2-mean"):
        load_sweep(_write(tmp_path, '[sweep]\nname = "b"\nbase = "fig2-maen"\n[grid]\nTa = [1]\n'), fmu_dir)
    with pytest.raises(SweepError, match="ta-discretization"):
        load_sweep("ta-discretisation", fmu_dir)


def test_builtin_sweeps_load(fmu_dir):
    ta = load_sweep("ta-discretization", fmu_dir)
    assert len(ta.points) == 16
    assert sorted({cast(float, p.settings["controller.Ta"]) for p in ta.points}) == pytest.approx(
        [0.25e-3 * i for i in range(1, 9)])
    mm = load_sweep("model-mismatch", fmu_dir)
    assert len(mm.points) == 50
    assert sum(1 for t in mm.targets if t.startswith("controller.k_")) == 10


# ---------------------------------------------------------------- running
def test_local_pool_equals_one_by_one_runs(pool_run, reference):
    out, res = pool_run
    assert res.ran == 8 and res.skipped == 0 and res.backend.startswith("local pool (2")
    ok = [r for r in res.rows if r["status"] == "ok"]
    assert len(ok) == 4
    table = {r["run_id"]: r for r in read_table(res.table)}
    for row in ok:
        expected = reference[row["run_id"]]
        assert _metric_columns(row) == expected              # exact: same floats
        assert _metric_columns(table[row["run_id"]]) == expected   # and through the CSV
        assert row["touchdown"] == 0.0
        assert row["n_steps"] == round(0.02 / (row["Ta"] / 2))
    # the quasi-continuous runs track worse than the mean-value ones, as in the paper
    err = {(r["Ta"], r["controller.discretization"]): r["tracking_Y.all.max_abs_error_m"] for r in ok}
    assert err[(0.001, 0)] < err[(0.001, 1)]


def test_failed_runs_are_rows_with_their_error(pool_run):
    _, res = pool_run
    bad = [r for r in res.rows if r["controller.s0"] < 0]
    assert len(bad) == 4 and res.failed == 4
    for r in bad:
        assert r["status"] == "failed"
        assert "FmuCallError" in r["error"] and "s0" in r["error"]
        assert r.get("tracking_Y.all.max_abs_error_m") is None


def test_resume_skips_finished_runs_and_retries_failed_on_request(pool_run, small, tmp_path):
    out, first = pool_run
    folder = tmp_path / "small"
    folder.mkdir()
    lines = first.table.read_text().splitlines(keepends=True)
    keep = [lines[0]] + [ln for ln in lines[1:] if first.rows[2]["run_id"] not in ln]
    assert len(keep) == len(lines) - 1
    (folder / "small.csv").write_text("".join(keep) + "1234abcd,0,o")   # a killed write
    again = run_sweep(small, tmp_path, workers=1, progress=False)
    assert again.ran == 1 and again.skipped == 7
    assert [r["run_id"] for r in again.rows] == [p.run_id for p in small.points]
    assert again.rows[2]["status"] == "ok"
    assert _metric_columns(again.rows[2]) == _metric_columns(first.rows[2])
    assert len(read_table(again.table)) == 8
    nothing = run_sweep(small, tmp_path, workers=2, progress=False)
    assert nothing.ran == 0 and nothing.skipped == 8
    retried = run_sweep(small, tmp_path, workers=0, progress=False, retry_failed=True)
    assert retried.ran == 4 and retried.failed == 4
    assert len(read_table(retried.table)) == 8


def test_dask_local_cluster_equals_one_by_one_runs(small, reference, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:  # pyright: ignore[reportArgumentType]  (None: no dashboard)
        address = cluster.scheduler_address  # pyright: ignore[reportAttributeAccessIssue]  (stubs: a coroutine)
        res = run_sweep(small, tmp_path, scheduler=address, progress=False)
    assert res.ran == 8 and res.backend == "dask"
    ok = [r for r in res.rows if r["status"] == "ok"]
    assert len(ok) == 4
    for row in ok:
        assert _metric_columns(row) == reference[row["run_id"]]
    assert sum(1 for r in res.rows if r["status"] == "failed" and "s0" in r["error"]) == 4


def crash_on_index_1(job, point):
    """Runner for the crash test: kills its worker process on point 1."""
    import os

    if point.index == 1:
        os._exit(7)
    return {"run_id": point.run_id, "index": point.index, "status": "ok", "error": ""}


def test_a_run_that_kills_its_worker_is_a_crashed_row(small):
    job = runners._Job(key="crash-test", base_raw={}, base_dir=".", label="x", fmus={}, summary={})
    rows: list[dict] = []
    runners._run_pool(job, list(small.points[:5]), 2, rows.append, None, runner=crash_on_index_1)
    by_index = {r["index"]: r for r in rows}
    assert sorted(by_index) == [0, 1, 2, 3, 4] and len(rows) == 5
    assert by_index[1]["status"] == "crashed" and "worker process died" in by_index[1]["error"]
    assert all(by_index[i]["status"] == "ok" for i in (0, 2, 3, 4))


def test_sweep_command(tmp_path, fmu_dir, capsys):
    spec = _write(tmp_path, """
        [sweep]
        name = "cli"
        base = "study-step"
        [grid]
        "controller.s0" = [400.0, 600.0]
        [set]
        "scenario.stop_time" = 0.01
        "scenario.step_size" = 0.001
        "metrics.phases" = []
        """)
    rc = cli.main(["sweep", str(spec), "--workers", "0", "--out", str(tmp_path / "o"),
                   "--fmu-dir", str(fmu_dir)])
    assert rc == 0
    table = tmp_path / "o" / "cli" / "cli.csv"
    out = capsys.readouterr().out
    assert str(table) in out
    rows = read_table(table)
    assert [r["controller.s0"] for r in rows] == [400.0, 600.0]
    assert all(r["status"] == "ok" and math.isfinite(cast(float, r["tracking_Y.all.max_abs_error_m"])) for r in rows)
    # a figure of the swept metrics vs the parameter next to the table
    figure = table.with_suffix(".png")
    assert str(figure) in out and figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc = cli.main(["sweep", str(tmp_path / "missing.toml"), "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err
    assert rc == 1 and "orchestrate: error: sweep file" in err and len(err.strip().splitlines()) == 1


def test_studies_on_coarse_grids(tmp_path, fmu_dir):
    from orchestrator.paper.studies import run_studies

    res = run_studies(tmp_path, fmu_dir, workers=2, progress=False, overrides={
        "ta-discretization": {"grid": {"Ta": [0.0005, 0.002], "controller.discretization": [0, 1]}},
        "model-mismatch": {"grid": {"m_factor": [1.0], "k_factor": [0.85, 1.0],
                                    "controller.beta_feedback": [True, False]}}})
    for path in res.figures.values():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({path.relative_to(tmp_path)})" in res.section
    ta = {(r["Ta"], r["controller.discretization"]): r for r in res.sweeps["ta-discretization"].rows}
    q2 = ta[(0.002, 1)]                                      # quasi-continuous at s0 Ta = 1:
    assert q2["status"] != "ok" or float(q2["tracking_Y.all.max_abs_error_m"]) > 50e-6   # breaks down
    assert ta[(0.002, 0)]["status"] == "ok"                # mean-value still holds
    assert "**Quasi-continuous breaks down at Ta = 2 ms**" in res.section
    mm = {(r["k_factor"], r["controller.beta_feedback"]): r for r in res.sweeps["model-mismatch"].rows}
    hold = "tracking_Y.hold.max_abs_error_m"
    assert mm[(1.0, True)][hold] < 1e-9 and mm[(1.0, False)][hold] < 1e-9      # nominal model
    assert mm[(0.85, False)][hold] > 1e-6                  # k off by 15 %: a steady offset ...
    assert mm[(0.85, True)][hold] < 0.1 * mm[(0.85, False)][hold]   # ... that beta feedback removes
    assert "| on | 2 | 0 |" in res.section and "| off | 2 | 0 |" in res.section
    again = run_studies(tmp_path, fmu_dir, workers=2, progress=False, overrides={
        "ta-discretization": {"grid": {"Ta": [0.0005, 0.002], "controller.discretization": [0, 1]}},
        "model-mismatch": {"grid": {"m_factor": [1.0], "k_factor": [0.85, 1.0],
                                    "controller.beta_feedback": [True, False]}}})
    assert sum(r.ran for r in again.sweeps.values()) == 0          # resumed from the tables
    assert again.section.split("### ", 1)[1] == res.section.split("### ", 1)[1]    # same findings


@pytest.mark.parametrize("expr", ["Ta + 0 * 10 ** 10 ** 10", "Ta + 0 * 2 ** 2000",
                                  "Ta + 0 * 10 ** 400", "Ta + int(0 * ('ab' * 10 ** 9 == ''))"])
def test_expressions_are_bounded(tmp_path, fmu_dir, expr):
    """Huge intermediate numbers or texts fail at load time with one line (on main the first
    spun forever)."""
    spec = _write(tmp_path, f'[sweep]\nname = "big"\nbase = "study-step"\n[grid]\nTa = [1e-3]\n'
                            f'[set]\n"controller.Ta" = "{expr}"\n')
    result: dict = {}

    def load() -> None:
        try:
            load_sweep(spec, fmu_dir)
        except SweepError as exc:
            result["error"] = str(exc)

    import threading
    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(120)                # generous: the check makes it immediate
    assert not worker.is_alive(), "the expression was evaluated without a bound"
    assert "exceeds" in result["error"] or "more than" in result["error"]
    assert "\n" not in result["error"]


def test_shipped_fmus_go_to_a_private_folder_not_through_planted_symlinks(tmp_path, monkeypatch):
    """The Dask fall-back wrote into a predictable ``maglev-sweep-<key>/`` folder and followed a
    symlink planted at ``<dest>.part``; now a fresh 0700 folder and O_EXCL|O_NOFOLLOW writes."""
    import stat
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    data = b"PK fake fmu"
    digest = sweep_spec.sha256_hex(data)
    job = runners._Job(key="0123456789abcdef", base_raw={}, base_dir=".", label="x.toml",
                     fmus={"plant": runners._FmuFile("/nowhere/Plant.fmu", digest, data)}, summary={})
    planted = tmp_path / "maglev-sweep-0123456789abcdef"
    planted.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (planted / f"{digest[:16]}-Plant.part").symlink_to(victim)
    monkeypatch.setattr(runners, "_JOBS", {})
    ready = runners._materialize(job)
    local = Path(ready.local["plant"])
    assert victim.read_text() == "precious"
    assert local.parent != planted and local.read_bytes() == data
    assert stat.S_IMODE(local.parent.stat().st_mode) == 0o700
    with pytest.raises(FileExistsError):          # the writer never follows a symlink
        runners._write_private(planted / f"{digest[:16]}-Plant.part", b"x")
    assert victim.read_text() == "precious"


def test_two_table_writers_keep_every_row(tmp_path):
    """Two writers of one table (as two sweeps of one name in one folder), interleaved: all
    rows stay, new columns of either included (on main the last rewrite kept one side)."""
    path = tmp_path / "t" / "t.csv"
    lead = list(sweep.FIXED_COLUMNS)
    a, b = sweep.Table(path, lead), sweep.Table(path, lead)
    for i in range(3):
        a.add({"run_id": f"a{i}", "index": i, "status": "ok", "x": i})
        b.add({"run_id": f"b{i}", "index": i, "status": "ok", "y": -i})
    a.compact(["a0", "a1", "a2"])
    rows = {r["run_id"]: r for r in read_table(path)}
    assert sorted(str(k) for k in rows) == ["a0", "a1", "a2", "b0", "b1", "b2"]
    assert rows["a2"]["x"] == 2 and rows["b2"]["y"] == -2 and rows["b1"]["x"] is None


CONCURRENT = """
import sys, time
from pathlib import Path
from orchestrator.sweep import load_sweep, run_sweep
spec, fmu_dir, out, me, other = sys.argv[1:]
s = load_sweep(spec, fmu_dir)
Path(me).touch()
while not Path(other).exists():      # start both sweeps together
    time.sleep(0.05)
r = run_sweep(s, out, workers=0, progress=False)
print(r.ran)
"""


def test_concurrent_sweeps_of_one_name_keep_every_row(tmp_path, fmu_dir):
    """Two processes run a sweep of the same name (different grids) into one --out at once."""
    procs, specs = [], []
    for k, s0 in enumerate(([400.0, 450.0], [550.0, 600.0])):
        spec = _write(tmp_path, SMALL.replace('"controller.s0" = [500.0, -1.0]',
                                              f'"controller.s0" = {s0}')
                      .replace("Ta = [0.0005, 0.001]", "Ta = [0.001]"), f"s{k}.toml")
        specs.append(spec)
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    for k in range(2):
        procs.append(subprocess.Popen(
            [sys.executable, "-c", CONCURRENT, str(specs[k]), str(fmu_dir), str(out),
             str(tmp_path / f"ready{k}"), str(tmp_path / f"ready{1 - k}")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env))
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr
        assert stdout.split()[-1] == "4"
    rows = read_table(out / "small" / "small.csv")
    assert len({r["run_id"] for r in rows}) == 8
    assert sorted({cast(float, r["controller.s0"]) for r in rows}) == [400.0, 450.0, 550.0, 600.0]


def test_plot_sweep_draws_each_metric_against_the_first_variable(tmp_path, monkeypatch):
    import numpy as np

    from orchestrator import plots

    rows = [{"status": "ok" if not (ta == 2e-3 and d == 1) else "touchdown", "Ta": ta,
             "controller.discretization": d, "tracking_Y.all.max_abs_error_m": ta * (1 + 3 * d) * 1e-2,
             "coils.all.peak_current_max_A": 3.0 + d, "saturated_samples": 0, "note": "x"}
            for ta in (0.5e-3, 1e-3, 2e-3) for d in (0, 1)]
    assert plots.sweep_metric_columns(rows, ["saturated_samples"]) == [
        "tracking_Y.all.max_abs_error_m", "coils.all.peak_current_max_A", "saturated_samples"]
    drawn = []
    real_subplots = plots.pyplot().subplots

    def spy(*args, **kw):
        fig, axes = real_subplots(*args, **kw)
        drawn.append(axes)
        return fig, axes

    monkeypatch.setattr(plots.pyplot(), "subplots", spy)
    names: dict[str, dict[object, str]] = {"controller.discretization": {0: "mean_value", 1: "quasi_continuous"}}
    path = plots.plot_sweep(rows, ["Ta", "controller.discretization"], tmp_path / "s.png",
                            summary=["saturated_samples"], variable_units={"Ta": "s"}, value_names=names)
    assert path is not None and path == tmp_path / "s.png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    axes = drawn[0][:, 0]
    assert len(axes) == 3 and axes[-1].get_xlabel() == "Ta [ms]"
    assert axes[0].get_ylabel() == "max |Y - Y_ref| [µm]"
    assert axes[1].get_ylabel() == "peak coil current [A]"
    lines = {l.get_label(): l for l in axes[0].get_lines()}
    # one line per discretization, named by the Enumeration's items, Ta in ms
    assert np.allclose(lines["discretization = mean_value"].get_ydata(), [5.0, 10.0, 20.0])
    assert np.allclose(lines["discretization = quasi_continuous"].get_xdata(), [0.5, 1.0])
    # the touchdown run is a cross where its metric lies (80 um), not at the axis' bottom
    bad = lines["not ok: touchdown"]
    assert bad.get_xdata().tolist() == [2.0] and np.allclose(bad.get_ydata(), [80.0])
    assert axes[0].get_yscale() == "linear"              # 5 ... 80 um: less than 30x
    # a not-ok run without a value is in a marker row at the top of the panel, never at 0
    rows[5] = {**rows[5], "status": "failed", "tracking_Y.all.max_abs_error_m": float("nan")}
    drawn.clear()
    plots.plot_sweep(rows, ["Ta", "controller.discretization"], tmp_path / "s2.png")
    lines = {l.get_label(): l for l in drawn[0][0, 0].get_lines()}
    row = lines["not ok: failed (no value)"]
    assert row.get_ydata().tolist() == [0.95] and row.get_transform() != drawn[0][0, 0].transData
    # values over decades: a log axis
    rows = [{**r, "status": "ok", "tracking_Y.all.max_abs_error_m": 10.0 ** -j} for j, r in enumerate(rows)]
    drawn.clear()
    plots.plot_sweep(rows, ["Ta", "controller.discretization"], tmp_path / "s3.png")
    assert drawn[0][0, 0].get_yscale() == "log"
    assert plots.plot_sweep([], ["Ta"], tmp_path / "none.png") is None
