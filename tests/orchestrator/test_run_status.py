"""Run status that tells the truth, and no silently open loop."""
from __future__ import annotations

import logging
import re
import sys
import textwrap
import tomllib
from pathlib import Path
from typing import Any

import pytest

from orchestrator import cli
from orchestrator.errors import ScenarioError
from orchestrator.master import run_scenario
from orchestrator.metrics import validate_metrics_spec
from orchestrator.paper.analysis import analyse_run
from orchestrator.paper.report import write_paper_report
from orchestrator.scenario import BUILTIN_DIR, load_scenario, scenario_from_dict
from orchestrator.status import classify_run, count_statuses, format_counts
from orchestrator.sweep import load_sweep, read_table, run_sweep

ROOT = Path(__file__).resolve().parents[2]

#: the current plant alone, inputs at their start values (zero currents): it falls freely
#: and lands on the backup bearing after about 7 ms; this scenario does not expect that
FALL = """\
[scenario]
name = "fall"
stop_time = 0.02
step_size = 0.001
[fmus.plant]
fmu = "ShaftPlantCurrent"
unconnected = ["*"]
"""


def _last_line(text: str) -> str:
    return text.strip().splitlines()[-1]


# ----------------------------------------------------------------------------- item 1: status
def test_touchdown_run_is_reported_by_run_sweep_and_report(fmu_dir: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str],
                                                           caplog: pytest.LogCaptureFixture) -> None:
    spec = tmp_path / "fall.toml"
    spec.write_text(FALL)
    # run: the final line says touchdown, the exit status is not 0
    rc = cli.main(["run", str(spec), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "run")])
    last = _last_line(capsys.readouterr().out)
    assert rc != 0
    assert last.startswith("fall: touchdown: plant.touchdown at ")
    # the report calls it touchdown too
    scenario = load_scenario(spec, fmu_dir)
    analysed = analyse_run(scenario, run_scenario(scenario), None)
    assert analysed.status.status == "touchdown" and not analysed.status.ok
    analysed.plot_path = None
    report = write_paper_report({"fall": analysed}, tmp_path).read_text()
    assert "status touchdown: plant.touchdown at" in report
    # sweep: one run lands (20 ms), one does not (5 ms); the table and the summary say so
    sweep_file = tmp_path / "falls.toml"
    sweep_file.write_text(textwrap.dedent(f"""
        [sweep]
        name = "falls"
        base = "{spec}"
        [grid]
        "scenario.stop_time" = [0.005, 0.02]
    """))
    sweep = load_sweep(sweep_file, fmu_dir)
    res = run_sweep(sweep, tmp_path / "sweeps", workers=0, progress=False)
    by_stop = {r["scenario.stop_time"]: r for r in read_table(res.table)}
    assert by_stop[0.005]["status"] == "ok" and by_stop[0.005]["error"] in ("", None)
    assert by_stop[0.02]["status"] == "touchdown"
    assert "plant.touchdown at" in str(by_stop[0.02]["error"])
    assert res.counts == {"ok": 1, "touchdown": 1} and res.failed == 1
    assert res.summary() == "2 runs: 1 ok, 1 touchdown"
    capsys.readouterr()
    with caplog.at_level(logging.INFO):  # a row that is not ok: exit status 1, and it says so
        assert cli.main(["sweep", str(sweep_file), "--workers", "0", "--fmu-dir", str(fmu_dir),
                         "--out", str(tmp_path / "sweeps")]) == 1
    assert "2 runs: 1 ok, 1 touchdown" in caplog.text
    assert "sweep falls: 1 of 2 run(s) not ok (2 runs: 1 ok, 1 touchdown)" in capsys.readouterr().err


def test_declared_expected_touchdown_is_ok(fmu_dir: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("drop", "plant-drop"):
        assert load_scenario(name, fmu_dir).metrics["expect"] == "touchdown"
    rc = cli.main(["run", "plant-drop", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path),
                   "--set", "scenario.stop_time=0.02"])
    last = _last_line(capsys.readouterr().out)
    assert rc == 0
    # the status first, then the one-line summary of the run (orchestrator.paper.report.result_summary)
    assert re.fullmatch(r"plant-drop: ok \(plant\.touchdown at \d ms, \d+ ms in contact, expected\)"
                        r"(; .*)?; 20 steps in \d+\.\d\d s", last), last
    # the same touchdown without the declaration is not ok
    scenario = load_scenario("plant-drop", fmu_dir, {"scenario.stop_time": "0.02"})
    data = run_scenario(scenario).data
    assert classify_run(data, {}).status == "touchdown"
    assert classify_run(data, {"expect": ["touchdown"]}).ok


def test_status_rules_and_counts() -> None:
    import numpy as np

    t = np.arange(5) * 1e-3
    ok = {"time": t, "plant.touchdown": np.zeros(5), "plant.Y": np.zeros(5), "c.Y_ref": np.zeros(5),
          "c.n_saturated": np.array([0, 0, 1, 2, 2.0])}
    st = classify_run(ok, {})
    assert st.ok and st.message() == "ok; warnings: 2 samples with a clipped coil input (c.n_saturated)"
    # touchdown only at the start does not count (t > 0 only)
    assert classify_run({**ok, "plant.touchdown": np.array([1.0, 0, 0, 0, 0])}, {}).ok
    nan = classify_run({**ok, "plant.Y": np.array([0, 0, np.nan, 0, 0])}, {})
    assert nan.status == "unstable" and "plant.Y" in nan.detail
    assert classify_run({**ok, "plant.Y": np.array([0, 0, np.nan, 0, 0])},
                        {"health": {"allow_nonfinite": ["plant.Y"]}}).ok
    big = {**ok, "plant.Y": np.array([0, 1e-4, 2e-4, 0, 0])}
    spec = {"tracking": [{"signal": "plant.Y", "reference": "c.Y_ref"}], "max_abs_error_m": 1e-4}
    assert classify_run(big, spec).status == "unstable"
    assert classify_run(big, {**spec, "max_abs_error_m": 3e-4}).ok
    both = {**big, "plant.touchdown": np.array([0, 0, 1.0, 1, 1])}
    assert classify_run(both, spec).status == "touchdown"           # the more specific finding
    assert classify_run(both, {**spec, "expect": "touchdown"}).status == "unstable"
    assert classify_run(ok, {}, completed=False, error="boom").status == "failed"
    counts = count_statuses(["touchdown", "ok", "ok", "failed", "ok"])
    assert list(counts) == ["ok", "touchdown", "failed"]
    assert format_counts(counts) == "5 runs: 3 ok, 1 touchdown, 1 failed"
    # [metrics] expect / max_abs_error_m are validated with the other keys
    with pytest.raises(ScenarioError, match=r"'touchdwn'.*close matches: touchdown"):
        validate_metrics_spec({"expect": "touchdwn"}, ["time"])
    with pytest.raises(ScenarioError, match="max_abs_error_m"):
        validate_metrics_spec({"max_abs_error_m": -1.0}, ["time"])
    with pytest.raises(ScenarioError, match=r"'max_abs_eror_m'.*max_abs_error_m"):
        validate_metrics_spec({"max_abs_eror_m": 1.0}, ["time"])


# ----------------------------------------------------------------------------- item 2: open loop
def _closed_loop_raw() -> dict[str, Any]:
    return tomllib.loads((BUILTIN_DIR / "fig2-mean.toml").read_text())


def test_unconnected_input_is_refused_with_a_close_match(fmu_dir: Path) -> None:
    raw = _closed_loop_raw()
    del raw["fmus"]["plant"]["unconnected"]
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(raw, fmu_dir=fmu_dir)
    msg = str(info.value)
    assert "\n" not in msg
    assert "plant.F_dist_x, plant.F_dist_y, plant.F_dist_z" in msg
    assert '[fmus.plant] unconnected = ["F_dist_x", "F_dist_y", "F_dist_z"]' in msg
    # a controller input whose (mapped) name no output has: named, with the similar output
    raw = _closed_loop_raw()
    raw["fmus"]["controller"]["map"] = {"Y_mvv": "Y_mv"}
    with pytest.raises(ScenarioError, match=r"open loop: input\(s\) controller\.Y_mvv .*"
                                            r"close matches among the outputs: controller\.Y_mvv ~ plant\.Y_mv"):
        scenario_from_dict(raw, fmu_dir=fmu_dir)


def test_declared_open_inputs_are_accepted(fmu_dir: Path) -> None:
    raw = _closed_loop_raw()
    raw["fmus"]["plant"]["unconnected"] = ["F_dist_*"]
    sc = scenario_from_dict(raw, fmu_dir=fmu_dir)
    assert len(sc.connections) == 18 and sc.instance("plant").unconnected == ("F_dist_*",)
    # a start value or an event also sets an input
    raw["fmus"]["plant"]["unconnected"] = ["F_dist_x"]
    raw["fmus"]["plant"]["parameters"] = {"F_dist_y": 0.0}
    raw["events"] = [{"time": 0.01, "variable": "plant.F_dist_z", "value": 1.0}]
    scenario_from_dict(raw, fmu_dir=fmu_dir)
    # the declaration is checked: unknown names (close match), connected inputs, empty patterns
    for bad, what in ((["F_dist_q"], r"no input 'F_dist_q'; close matches: F_dist_.*F_dist_x"),
                      (["i_vy_p", "F_dist_*"], r"input plant\.i_vy_p is connected \(from controller\.i_vy_p\)"),
                      (["Y_mv"], r"'Y_mv' is a Real with causality output"),
                      (["G_*"], r"pattern 'G_\*' matches no input"),
                      ("F_dist_x F_dist_y", r"matches no input|no input")):
        raw = _closed_loop_raw()
        raw["fmus"]["plant"]["unconnected"] = bad
        with pytest.raises(ScenarioError, match=what):
            scenario_from_dict(raw, fmu_dir=fmu_dir)


def test_every_builtin_scenario_and_sweep_still_loads(fmu_dir: Path) -> None:
    from orchestrator.scenario import builtin_scenarios
    from orchestrator.sweep import builtin_sweeps

    for name in builtin_scenarios():
        load_scenario(name, fmu_dir)
    for name in builtin_sweeps():
        load_sweep(name, fmu_dir)


# ----------------------------------------------------------------------------- the docs' vendor example
def _docs_vendor_toml() -> str:
    text = (ROOT / "docs" / "importing.md").read_text()
    section = text.split("## 6. ", 1)[1].split("\n## 7. ", 1)[0]
    blocks = re.findall(r"```toml\n(.*?)```", section, re.S)
    assert blocks, "no TOML example in docs/importing.md section 6"
    return blocks[0]


@pytest.fixture(scope="module")
def vendor_fmu_built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The stand-in vendor plant, built as docs/importing.md section 6 tells (pythonfmu3's
    FmuBuilder with the project's model packages)."""
    pytest.importorskip("pythonfmu3", reason="pythonfmu3 is in the test extra")
    from pythonfmu3 import FmuBuilder

    import maglev_plant
    import maglev_shaft

    script = ROOT / "tests" / "vendor_plant" / "acme_shaft_plant.py"
    saved = list(sys.path)
    try:
        fmu = FmuBuilder.build_FMU(script, dest=tmp_path_factory.mktemp("vendor"),
                                   project_files=[Path(maglev_shaft.__file__).parent,
                                                  Path(maglev_plant.__file__).parent])
    finally:
        sys.path[:] = saved
        sys.modules.pop(script.stem, None)
    return Path(fmu)


def test_docs_vendor_example_closes_the_loop(vendor_fmu_built: Path, fmu_dir: Path, tmp_path: Path) -> None:
    import numpy as np

    (tmp_path / "vendor").mkdir()
    (tmp_path / "vendor" / "AcmeShaft.fmu").write_bytes(vendor_fmu_built.read_bytes())
    scenario_file = tmp_path / "acme-step.toml"
    scenario_file.write_text(_docs_vendor_toml())
    sc = load_scenario(scenario_file, fmu_dir)
    assert len(sc.connections) == 18
    targets = {str(c.target) for c in sc.connections}
    assert {"controller.X", "controller.Y_mv", "controller.phi", "plant.i_hz_n", "plant.D_phi"} <= targets
    res = run_scenario(sc)
    # the same scenario on our own plant
    raw = tomllib.loads(_docs_vendor_toml())
    raw["fmus"]["plant"] = {"fmu": "ShaftPlantCurrent", "parameters": {"Y_0": -1e-4},
                            "unconnected": ["F_dist_*"]}
    ours = run_scenario(scenario_from_dict(raw, fmu_dir=fmu_dir))
    assert np.max(np.abs(res.data["plant.Y"] - ours.data["plant.Y"])) < 5e-9
    assert np.ptp(res.data["plant.Y"]) > 1.5e-4                      # it did make the step
    assert classify_run(res.data, sc.metrics).ok
    # the docs' map alone, with only 7 entries, is refused (the loop would be open)
    raw = tomllib.loads(_docs_vendor_toml())
    full = raw["fmus"]["plant"]["map"]
    raw["fmus"]["plant"]["map"] = {**dict(list(full.items())[:7]), "Y_0": full["Y_0"]}
    with pytest.raises(ScenarioError, match="open loop"):
        scenario_from_dict(raw, base_dir=tmp_path, fmu_dir=fmu_dir)


def test_mismatch_study_counts_rows_by_status() -> None:
    from orchestrator.paper.studies import mismatch_section

    def row(m: float, k: float, status: str, hold: float, touchdown: float = 0.0) -> dict[str, Any]:
        return {"status": status, "m_factor": m, "k_factor": k, "controller.beta_feedback": True,
                "tracking_Y.hold.max_abs_error_m": hold, "coils.all.peak_current_max_A": 2.0,
                "touchdown": touchdown, "error": ""}

    rows = [row(1.0, 1.0, "ok", 1e-9), row(0.7, 1.3, "touchdown", 3.3e-4, 1.0),
            row(1.3, 0.7, "failed", float("nan")),
            row(0.7, 0.7, "ok", 3.3e-4, 1.0)]      # a table from before the status was judged
    text = "\n".join(mismatch_section(rows, "fig.png"))
    assert "| not ok (by status) |" in text
    assert "| on | 4 | 2 touchdown, 1 failed |" in text
