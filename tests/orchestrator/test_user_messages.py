"""What a user reads: one line per failure, advice that fits what was typed, counts and last
lines that say what happened.

* an FMU's initialization failure is printed once (in ``orchestrate: error: ...``, not also
  as the FMU's log lines before it);
* ``--fmu-dir`` given but empty: the advice does not say "pass --fmu-dir";
* ``build`` and ``export-ssp`` into a folder that takes no files: one line naming the option;
* an interrupt before anything was written says so; one after says results are kept;
* ``run`` lists every file it wrote;
* an Enumeration ``--set`` names the items and accepts them by name;
* a sweep's ``[expect]`` table: the expected touchdown keeps its status in the table, the
  sweep exits 0 and its last line says what was expected; progress counts "not ok" right
  when printed.
"""
from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from orchestrator import cli


def _cli_process(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_an_initialization_failure_is_printed_once(fmu_dir: Path, tmp_path: Path) -> None:
    done = _cli_process("run", "fig2-mean", "--set", "plant.m=-1", "--set", "scenario.stop_time=0.001",
                        "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith("orchestrate: error: instance plant (ShaftPlantCurrent) failed during "
                                "initialization")
    assert "parameter m = -1.0 must be > 0 [kg]" in lines[-1]
    assert sum("must be > 0" in line for line in lines) == 1, done.stderr


def test_an_empty_fmu_dir_gets_advice_that_fits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "emptyfmu"
    empty.mkdir()
    assert cli.main(["run", "fig2", "--fmu-dir", str(empty), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --fmu-dir" not in err[0]
    assert err[0].endswith(f"no file {empty / 'ShaftPlantCurrent.fmu'}; build them there with "
                           f"`orchestrate build --out {empty}`, or give the --fmu-dir that holds them")


@pytest.mark.parametrize("argv,option", [(["build", "--out", "/proc/maglev-nowhere"], "--out"),
                                         (["export-ssp", "fig2", "-o", "/proc/maglev-nowhere.ssp"], "-o")])
def test_build_and_export_into_a_folder_without_write_access(argv: list[str], option: str,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    # /proc takes no new files, also for root (a read-only mount behaves alike)
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"orchestrate: error: {option} /proc/maglev-nowhere")
    assert ": cannot write into /proc: " in err[0] and "Errno" not in err[0]


def test_an_interrupt_says_whether_anything_was_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(_arg: object) -> Path:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_ensure_fmus", interrupted)           # Ctrl-C while starting up
    assert cli.main(["run", "fig2", "--out", str(tmp_path / "o")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == \
        "orchestrate: interrupted by SIGINT; nothing was written"

    def wrote_then_interrupted(_arg: object) -> Path:
        (tmp_path / "o").mkdir(exist_ok=True)
        (tmp_path / "o" / "part.csv").write_text("time\n0\n")
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_ensure_fmus", wrote_then_interrupted)
    assert cli.main(["run", "fig2", "--out", str(tmp_path / "o")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == \
        "orchestrate: interrupted by SIGINT; results written so far are kept"


def test_run_lists_every_file_it_wrote(fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", "fig2-mean", "--set", "scenario.stop_time=0.002", "--out", str(tmp_path),
                     "--fmu-dir", str(fmu_dir)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    folder = tmp_path / "fig2-mean"
    written = sorted(p.name for p in folder.iterdir())
    assert len(written) == 7
    assert [Path(line) for line in out[:-1]] == [folder / n for n in (
        "fig2-mean.csv", "fig2-mean.units.csv", "fig2-mean.mat", "fig2-mean.scenario.toml",
        "fig2-mean.provenance.json", "fig2-mean.metrics.json", "fig2-mean.png")]
    assert out[-1].startswith("fig2-mean: ok")


def test_an_enumeration_is_set_by_item_name_and_a_bad_number_names_the_items(
        fmu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from orchestrator.scenario import load_scenario

    assert cli.main(["run", "fig2-mean", "--set", "controller.discretization=2", "--out", str(tmp_path),
                     "--fmu-dir", str(fmu_dir)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["orchestrate: error: fig2-mean.toml: --set controller.discretization=2: 2 is not an item "
                   "of the Enumeration discretization; items: mean_value (0), quasi_continuous (1) (give "
                   "the name or the number)"]
    sc = load_scenario("fig2-mean", fmu_dir, {"controller.discretization": "quasi_continuous"})
    controller = next(i for i in sc.instances if i.name == "controller")
    assert controller.parameters["discretization"] == 1


EXPECT_SWEEP = """
    [sweep]
    name = "expect"
    base = "study-step"
    [grid]
    lev = [0, 1]
    [set]
    "controller.levitation" = "lev == 1"
    "scenario.stop_time" = 0.02
    "scenario.step_size" = 0.001
    "metrics.phases" = []
    [expect]
    touchdown = "lev == 0"
    why = "without levitation the shaft lands"
"""


def test_a_sweep_that_declares_its_touchdown_exits_0_and_says_so(fmu_dir: Path, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from orchestrator.sweep import load_sweep
    from orchestrator.sweep.table import read_table

    spec = tmp_path / "expect.toml"
    spec.write_text(textwrap.dedent(EXPECT_SWEEP))
    sweep = load_sweep(spec, fmu_dir)
    assert [sorted(p.expected) for p in sweep.points] == [["touchdown"], []]
    assert cli.main(["sweep", str(spec), "--workers", "0", "--out", str(tmp_path / "o"),
                     "--fmu-dir", str(fmu_dir)]) == 0
    out = capsys.readouterr()
    assert out.out.strip().splitlines()[-1] == ("sweep expect: 2 runs: 1 ok, 1 touchdown (expected: "
                                                "touchdown); without levitation the shaft lands")
    rows = read_table(tmp_path / "o" / "expect" / "expect.csv")
    assert [r["status"] for r in rows] == ["touchdown", "ok"]           # the table stays honest
    # the same sweep without [expect]: exit 1, the touchdown named, the progress counted it
    spec.write_text(textwrap.dedent(EXPECT_SWEEP).split("[expect]")[0])
    assert cli.main(["sweep", str(spec), "--workers", "0", "--out", str(tmp_path / "o2"),
                     "--fmu-dir", str(fmu_dir)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("orchestrate: sweep expect: 1 of 2 run(s) not ok (2 runs: 1 ok, 1 touchdown)")
    progress = [line for line in err if line.startswith("expect: ")]
    assert progress[-1].startswith("expect: 2/2 runs (100 %)") and progress[-1].endswith(", not ok 1")
    assert not any("failed" in line for line in progress)


def test_bad_expect_tables_are_refused(fmu_dir: Path, tmp_path: Path) -> None:
    from orchestrator.errors import SweepError
    from orchestrator.sweep import load_sweep

    spec = tmp_path / "bad.toml"
    for table, words in (('touchdwn = true', "touchdown"), ('touchdown = "levv == 0"', "lev"),
                         ('touchdown = 3', "true or a condition")):
        spec.write_text(textwrap.dedent(EXPECT_SWEEP).split("[expect]")[0] + "[expect]\n" + table + "\n")
        with pytest.raises(SweepError, match=words):
            load_sweep(spec, fmu_dir)


def test_progress_heartbeat_and_counts_off_a_terminal() -> None:
    import time

    from orchestrator.progress import ProgressBar

    buf = io.StringIO()
    bar = ProgressBar(2, "pass", "compiling kernels", file=buf, heartbeat=0.05, start=time.perf_counter() - 5)
    time.sleep(0.3)
    bar.set_postfix(**{"not ok": 1})
    bar.update(2)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("compiling kernels: 0/2 passes (0 %) in 5.") and lines[0].endswith(", working")
    assert lines[-1].startswith("compiling kernels: 2/2 passes (100 %) in 5.") and lines[-1].endswith(", not ok 1")


def test_timeseries_plot_pairs_measured_with_reference_and_draws_held_outputs_as_steps(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np

    from orchestrator import plots

    t = np.linspace(0.0, 0.01, 11)
    data = {"time": t, "plant.Y": 1e-4 * t, "controller.Y_ref": 1e-4 * np.round(t, 3),
            "controller.i_vy_p": 1.0 + t, "plant.touchdown": 0.0 * t}
    figures: list = []
    monkeypatch.setattr(plots.pyplot(), "close", figures.append)     # keep the figure drawn
    held = plots.held_columns(list(data), {"plant": "ShaftPlantCurrent", "controller": "ShaftControllerCurrent"})
    assert held == {"controller.Y_ref", "controller.i_vy_p"}
    plots.plot_timeseries(data, tmp_path / "t.png", "one step", {"plant.Y": "m", "controller.Y_ref": "m",
                                                                "controller.i_vy_p": "A"}, held=held)
    axes = figures[0].axes
    assert len(axes) == 3                                   # Y with Y_ref, the current, touchdown
    assert axes[0].get_ylabel() == "Y / Y_ref [µm]" and axes[1].get_ylabel() == "i_vy_p [A]"
    y, ref = axes[0].get_lines()
    assert y.get_label() == "measured plant.Y" and ref.get_label() == "reference controller.Y_ref"
    assert np.allclose(y.get_ydata(), 1e2 * t)             # in µm
    assert ref.get_drawstyle() == "steps-post" and y.get_drawstyle() == "default"
    assert axes[1].get_lines()[0].get_drawstyle() == "steps-post"
    assert axes[-1].get_xlabel() == "time [s]"


def test_a_mapped_plant_is_plotted_in_the_units_of_its_map(fmu_dir: Path, tmp_path: Path) -> None:
    """The vendor example's map gives plant.Y in m (the vendor's own unit is µm)."""
    pytest.importorskip("pythonfmu3")
    import importlib.util

    from orchestrator.paper.analysis import _units
    from orchestrator.scenario import load_scenario

    script = Path(__file__).resolve().parents[2] / "examples" / "vendor_plant" / "build_vendor_fmu.py"
    spec = importlib.util.spec_from_file_location("build_vendor_fmu", script)
    assert spec is not None and spec.loader is not None
    build_vendor_fmu = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_vendor_fmu)
    folder = tmp_path / "ex"
    folder.mkdir()
    (folder / "acme-step.toml").write_text(build_vendor_fmu.HERE.joinpath("acme-step.toml").read_text())
    build_vendor_fmu.build(folder / "vendor" / "AcmeShaft.fmu")
    units = _units(load_scenario(folder / "acme-step.toml", fmu_dir))
    assert units["plant.Y"] == "m" and units["plant.X"] == "m" and units["controller.Y_ref"] == "m"
