"""Everything checked before the first step, one-line errors, result folders that are
complete or marked incomplete (never a mix), destinations and schedulers checked first."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from orchestrator import cli
from orchestrator.errors import ScenarioError, SweepError
from orchestrator.paper import analysis
from orchestrator.results import INCOMPLETE_MARKER, ResultStage
from orchestrator.scenario import BUILTIN_DIR, load_scenario, scenario_from_dict

SHORT = {"scenario.stop_time": "0.01"}


def _fig2_mean(**changes: dict) -> dict:
    with (BUILTIN_DIR / "fig2-mean.toml").open("rb") as f:
        raw = tomllib.load(f)
    for table, values in changes.items():
        raw.setdefault(table, {}).update(values)
    return raw


def _write_toml(path: Path, raw: dict) -> Path:
    from orchestrator.provenance import toml_dumps

    path.write_text(toml_dumps(raw, []), encoding="utf-8")
    return path


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True,
                          text=True, cwd=str(cwd), timeout=300)


# ----------------------------------------------------------------------------- up front
@pytest.mark.parametrize("table, values, words", [
    ("metrics", {"sample_perod": 1e-4}, ["[metrics]", "sample_perod", "sample_period"]),
    ("plot", {"kind": "fig5"}, ["[plot] kind", "fig5", "fig2"]),
    ("plot", {"knd": "fig2"}, ["[plot]", "knd", "kind"]),
    ("plot", {"kind": "timeseries", "columns": ["plant.YY"]}, ["[plot] column", "plant.YY", "plant.Y"]),
    ("metrics", {"expect": "touchdwn"}, ["[metrics] expect", "touchdwn", "touchdown"]),
])
def test_metrics_and_plot_are_checked_when_the_scenario_is_loaded(fmu_dir, table, values, words):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(_fig2_mean(**{table: values}), fmu_dir=fmu_dir, label="x.toml")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("x.toml: ")
    for word in words:
        assert word in msg


def test_a_misspelt_metrics_key_fails_before_any_file_is_written(tmp_path, fmu_dir, capsys):
    scen = _write_toml(tmp_path / "typo.toml", _fig2_mean(metrics={"sample_perod": 1e-4}))
    rc = cli.main(["run", str(scen), "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and err[-1].startswith("orchestrate: error: ") and "sample_period" in err[-1]
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


@pytest.mark.parametrize("setting, words, not_words", [
    ("controller.Ta=-0.001", ["--set controller.Ta=-0.001", "must be > 0"], ["divide"]),
    ("controller.Ta=0", ["--set controller.Ta=0", "must be > 0"], ["divide"]),
    ("controller.Taa=0.001", ["--set controller.Taa=0.001", "'Taa'", "close matches: Ta"],
     ["[fmus.controller.parameters]"]),
    ("plant.Y_0=abc", ["--set plant.Y_0=abc", "cannot take"], ["[fmus.plant.parameters]"]),
    ("scenario.stop_tim=1", ["--set scenario.stop_tim=1", "stop_time"], ["unknown key 'stop_tim' in [scenario]"]),
    ("scenario.step_size=-1", ["--set scenario.step_size=-1", "must be > 0"], []),
])
def test_set_errors_name_the_set_argument(fmu_dir, setting, words, not_words):
    name, _, value = setting.partition("=")
    with pytest.raises(ScenarioError) as err:
        load_scenario("fig2", fmu_dir, {name: value})
    msg = str(err.value)
    for word in words:
        assert word in msg
    for word in not_words:
        assert word not in msg


def test_a_sampling_period_in_the_file_that_is_not_positive_says_so(fmu_dir):
    raw = _fig2_mean()
    raw["fmus"]["controller"]["parameters"]["Ta"] = -0.001
    with pytest.raises(ScenarioError, match=r"\[fmus.controller.parameters\] Ta: .*must be > 0"):
        scenario_from_dict(raw, fmu_dir=fmu_dir)


# ----------------------------------------------------------------------------- FMU initialization
@pytest.mark.parametrize("setting, words", [
    ("controller.i_max=-1", ["i_max = -1.0 must be finite and > 0"]),
    ('controller.trajectory={"Y": {"initial": 0, "movs": []}}', ["unknown key 'movs'", "moves"]),
])
def test_initialization_errors_are_one_line_without_traceback(tmp_path, fmu_dir, setting, words):
    out = tmp_path / "out"
    args = ["run", "fig2-mean", "--out", str(out), "--fmu-dir", str(fmu_dir),
            "--set", "scenario.stop_time=0.01", "--set", setting]
    proc = _cli(*args, cwd=tmp_path)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 1, proc.stderr
    assert err[-1].startswith("orchestrate: error: ") and "initialization" in err[-1]
    for word in words:
        assert word in err[-1]
    assert "Traceback" not in proc.stderr and "File \"" not in proc.stderr
    assert "nan" not in proc.stderr and "kept in" not in proc.stderr
    assert not out.exists() or list(out.iterdir()) == []  # no header-only CSV presented as results
    verbose = _cli("-v", *args, cwd=tmp_path)
    assert verbose.returncode == 1 and "Traceback (most recent call last)" in verbose.stderr
    assert verbose.stderr.strip().splitlines()[-1] == err[-1]


# ----------------------------------------------------------------------------- result folders
def _bad(fmu_dir: Path, nan_event: bool) -> str:
    event = textwrap.dedent("""
        [[events]]
        time = 0.005
        variable = "plant.F_dist_y"
        value = nan
        """) if nan_event else ""
    return textwrap.dedent(f"""
        [scenario]
        name = "bad"
        stop_time = 0.02
        step_size = 0.001
        [fmus.plant]
        fmu = "{fmu_dir / 'ShaftPlantCurrent.fmu'}"
        unconnected = ["*"]
        [metrics]
        expect = "touchdown"    # the plant alone falls onto the backup bearing
        """) + event


def test_a_failed_run_keeps_the_previous_results_and_marks_its_own_incomplete(tmp_path, fmu_dir, capsys):
    scen, out = tmp_path / "bad.toml", tmp_path / "out"
    scen.write_text(_bad(fmu_dir, nan_event=False))
    assert cli.main(["run", str(scen), "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    before = {p.name: p.read_bytes() for p in (out / "bad").iterdir()}
    assert "bad.csv" in before and "bad.png" in before and INCOMPLETE_MARKER not in before
    scen.write_text(_bad(fmu_dir, nan_event=True))
    capsys.readouterr()
    rc = cli.main(["run", str(scen), "--out", str(out), "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and err[-1].startswith("orchestrate: error: ") and "0.005" in err[-1]
    assert {p.name: p.read_bytes() for p in (out / "bad").iterdir()} == before  # untouched
    kept = out / "bad.incomplete"
    rows = (kept / "bad.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(0.005)
    assert (kept / "bad.mat").is_file() and not (kept / "bad.png").exists()
    marker = (kept / INCOMPLETE_MARKER).read_text()
    assert "failed" in marker and "F_dist_y" in marker and "t = 0.005 s" in marker
    assert sorted(p.name for p in out.iterdir()) == ["bad", "bad.incomplete"]  # no temporary folder left
    # a complete run again: replaces the folder as a whole and removes the stale .incomplete
    scen.write_text(_bad(fmu_dir, nan_event=False))
    (out / "bad" / "stale.png").write_bytes(b"old")
    assert cli.main(["run", str(scen), "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["bad"]
    assert sorted(p.name for p in (out / "bad").iterdir()) == sorted(before)


def test_a_failing_plot_leaves_the_previous_results_whole(tmp_path, fmu_dir, monkeypatch):
    sc = load_scenario("fig2-mean", fmu_dir, SHORT)
    first = analysis.run_into(sc, tmp_path)
    assert first.result.csv_path is not None and first.metrics_path is not None
    assert first.result.provenance_path is not None
    folder = first.result.csv_path.parent
    assert folder == tmp_path / "fig2-mean" and first.plot_path == folder / "fig2-mean.png"
    assert first.metrics_path.is_file() and first.result.provenance_path.is_file()
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def broken(*args, **kwargs):
        raise RuntimeError("the plot failed")

    monkeypatch.setattr(analysis, "plot_run", broken)
    sc2 = load_scenario("fig2-mean", fmu_dir, {**SHORT, "plant.Y_0": "-5e-5"})
    with pytest.raises(RuntimeError, match="the plot failed"):
        analysis.run_into(sc2, tmp_path)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # no new CSV beside the old PNG
    kept = tmp_path / "fig2-mean.incomplete"
    assert (kept / "fig2-mean.csv").read_bytes() != before["fig2-mean.csv"]
    assert "the plot failed" in (kept / INCOMPLETE_MARKER).read_text()


def test_master_with_out_dir_stages_its_files(tmp_path, fmu_dir):
    from orchestrator.master import Master

    sc = load_scenario("fig2-mean", fmu_dir, SHORT)
    master = Master(sc, tmp_path, progress=lambda k, n: seen.append(sorted(p.name for p in tmp_path.iterdir())))
    seen: list[list[str]] = []
    res = master.run()
    # during the run the files are in a private temporary folder next to the destination
    assert seen and all(len(names) == 1 and names[0].startswith("fig2-mean.incomplete-") for names in seen)
    assert res.csv_path is not None and res.provenance_path is not None
    assert res.csv_path == tmp_path / "fig2-mean" / "fig2-mean.csv" and res.csv_path.is_file()
    assert res.provenance_path.parent == res.csv_path.parent
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig2-mean"]
    assert not (tmp_path / "fig2-mean" / INCOMPLETE_MARKER).exists()
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "fig2-mean").stat().st_mode & 0o777 == 0o777 & ~umask  # not mkdtemp's 0o700


def test_a_stage_without_rows_is_removed(tmp_path):
    stage = ResultStage(tmp_path / "x", "x.csv")
    assert (stage.path / INCOMPLETE_MARKER).is_file() and stage.path.parent == tmp_path
    (stage.path / "x.csv").write_text("time,a\n")
    assert stage.abandon("failed: no") is None
    assert list(tmp_path.iterdir()) == [] and stage.relocate(stage.path / "x.csv") is None


# ----------------------------------------------------------------------------- destinations
def _must_not_run(*args, **kwargs):
    raise AssertionError("work started before the destination was checked")


def test_bench_json_destination_is_checked_before_the_benchmark(tmp_path, monkeypatch, capsys):
    from orchestrator.paper import bench

    monkeypatch.setattr(bench, "run_benchmarks", _must_not_run)
    monkeypatch.setattr(cli, "_ensure_fmus", _must_not_run)
    (tmp_path / "file").write_text("")
    for target in (tmp_path / "missing" / "b.json", tmp_path / "file" / "b.json", tmp_path):
        rc = cli.main(["bench", "--json", str(target)])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 1 and len(err) == 1 and err[0].startswith("orchestrate: error: --json ")
        assert str(target) in err[0]


@pytest.mark.parametrize("command", [["run", "fig2"], ["paper"], ["sweep", "ta-discretization"]])
def test_out_destination_is_checked_before_any_work(tmp_path, monkeypatch, capsys, command):
    monkeypatch.setattr(cli, "_ensure_fmus", _must_not_run)
    (tmp_path / "file").write_text("")
    rc = cli.main([*command, "--out", str(tmp_path / "file" / "results")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and err[0].startswith("orchestrate: error: --out ")


# ----------------------------------------------------------------------------- scheduler
def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_unreachable_scheduler_is_one_line_before_any_work(tmp_path, monkeypatch, capsys):
    from orchestrator.sweep import check_scheduler

    address = f"tcp://127.0.0.1:{_closed_port()}"
    with pytest.raises(SweepError, match=r"cannot reach the Dask scheduler at 127\.0\.0\.1:\d+"):
        check_scheduler(address)
    with pytest.raises(SweepError, match="tcp://host:port"):
        check_scheduler("tcp://:8786")
    listening = socket.socket()
    listening.bind(("127.0.0.1", 0))
    listening.listen(1)
    try:
        check_scheduler(f"tcp://127.0.0.1:{listening.getsockname()[1]}")  # accepts: no error
    finally:
        listening.close()
    monkeypatch.setattr(cli, "_ensure_fmus", _must_not_run)
    rc = cli.main(["sweep", "ta-discretization", "--scheduler", address, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and address in err[0] and "orchestrate: error:" in err[0]


def test_run_sweep_checks_the_scheduler_and_suggests_an_install_that_works(tmp_path, fmu_dir, monkeypatch):
    from orchestrator.sweep import load_sweep, run_sweep

    sw = load_sweep("ta-discretization", fmu_dir)
    address = f"tcp://127.0.0.1:{_closed_port()}"
    with pytest.raises(SweepError, match="cannot reach"):
        run_sweep(sw, tmp_path, scheduler=address, progress=False)
    assert list(tmp_path.iterdir()) == []  # no table started
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if Dask were not installed
    with pytest.raises(SweepError) as err:
        run_sweep(sw, tmp_path, scheduler=address, progress=False)
    assert "pip install -e '.[dask]'" in str(err.value) and "maglev-shaft-fmi[dask]" not in str(err.value)


# ----------------------------------------------------------------------------- sweep exit status
def test_sweep_exits_1_when_a_row_is_not_ok(tmp_path, fmu_dir, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(textwrap.dedent("""
        [sweep]
        name = "oneworse"
        base = "study-step"
        [grid]
        "controller.s0" = [400.0, -1.0]
        [set]
        "scenario.stop_time" = 0.01
        "scenario.step_size" = 0.001
        "metrics.phases" = []
        """))
    rc = cli.main(["sweep", str(spec), "--workers", "0", "--out", str(tmp_path / "o"),
                   "--fmu-dir", str(fmu_dir)])
    captured = capsys.readouterr()
    assert rc == 1
    last = captured.err.strip().splitlines()[-1]
    assert "1 of 2 run(s) not ok" in last and "failed" in last
    assert str(tmp_path / "o" / "oneworse" / "oneworse.csv") in captured.out


def test_a_run_whose_results_cannot_be_written_ends_with_the_error_not_a_status(tmp_path, fmu_dir,
                                                                               monkeypatch, capsys):
    from orchestrator.recorder import Recorder

    def full(self):
        raise OSError("No space left on device")

    monkeypatch.setattr(Recorder, "close", full)
    rc = cli.main(["run", "fig2-mean", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir),
                   "--set", "scenario.stop_time=0.01"])
    captured = capsys.readouterr()
    last = captured.err.strip().splitlines()[-1]
    assert rc == 1 and last.startswith("orchestrate: error: ") and "No space left on device" in last
    assert "fig2-mean:" not in captured.out  # no status line for a run that did not end properly
    assert not (tmp_path / "fig2-mean").exists()  # nothing presented as complete results


def test_every_sweep_point_is_checked_when_the_sweep_is_loaded(tmp_path, fmu_dir):
    from orchestrator.sweep import load_sweep

    spec = tmp_path / "s.toml"
    spec.write_text(textwrap.dedent("""
        [sweep]
        name = "badpoint"
        base = "study-step"
        [grid]
        "controller.Ta" = [0.001, 0.00075]
        [set]
        "scenario.step_size" = 0.0005
        "scenario.stop_time" = 0.01
        """))
    with pytest.raises(SweepError) as err:
        load_sweep(spec, fmu_dir)
    msg = str(err.value)
    assert "point 1 (controller.Ta = 0.00075)" in msg and "does not divide Ta = 0.00075" in msg
    assert not (tmp_path / "badpoint").exists()
