"""The paper's experiments through the master (acceptance of the fig2/fig3/fig4 claims), metrics, plots."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli
from orchestrator.errors import ScenarioError
from orchestrator.metrics import compute_metrics, lag_by_cross_correlation, transition_delays, validate_metrics_spec
from orchestrator.plots import plot_run


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> tuple[Path, dict]:
    """``orchestrate paper`` once: the output folder and its summary.json."""
    out = tmp_path_factory.mktemp("paper")
    assert cli.main(["paper", "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_paper_report_and_files(paper):
    out, summary = paper
    report = (out / "report.md").read_text()
    # every verdict of our default method is met; the one failure is the paper's own method of
    # Fig. 4 against our hold threshold (in its column of the Fig. 4 table and the remark below it)
    body = report[:report.index("## Verdict thresholds (ours)")]
    # the unbalance study (beyond the paper) judges by our bounds, named in its table
    # header, and reports what it does not meet (test_unbalance_study_in_the_report)
    start = body.index("## Unbalance:")
    end = body.find("\n## ", start + 1)
    unbalance, body = body[start:end], body[:start] + body[end:]
    # the actuator-and-sensor study (beyond the paper) states its targets, met or not, in its own
    # section (tests/orchestrator/test_plant_options_study.py checks it)
    start = body.index("## Actuators and sensors as they are")
    end = body.find("\n## ", start + 1)
    options, body = body[start:end], body[:start] + body[end:]
    assert sum(line.startswith("* Target, ") for line in options.splitlines()) >= 2
    not_met = [line for line in body.splitlines() if "NOT met" in line]
    assert all(line.startswith(("| max abs(X - 100 um)", "- With the paper's method")) for line in not_met), not_met
    # its table rows, and the lines on the two-sided estimate's and the runout's bounds (named in them)
    assert all(line.startswith("| unbalance-") or (line.startswith("* unbalance-") and "our threshold" in line)
               for line in unbalance.splitlines() if "met**" in line)
    assert report.count("**met**") >= 7
    for name in ("fig2", "fig2-mean", "fig2-quasi", "fig3-mean", "fig3-quasi", "fig4"):
        for ext in (".csv", ".mat", ".metrics.json", ".png"):
            assert (out / name / f"{name}{ext}").is_file(), (name, ext)
        assert f"({name}/{name}.png)" in report or name.startswith(("fig2-", "fig3-"))
    assert (out / "fig3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_marks_every_threshold_as_ours_with_the_papers_statement(paper):
    from orchestrator.paper.report import THRESHOLDS

    out, _ = paper
    report = (out / "report.md").read_text()
    table = report[report.index("## Verdict thresholds (ours)"):]
    for th in THRESHOLDS.values():
        assert f"| {th.label} | {th.rule} | {th.paper} |" in table
        assert "section" in th.paper or th.paper.startswith(("Fig.", "none"))
    # every verdict line names the threshold it applies
    body = report[:report.index("## Verdict thresholds (ours)")]
    for line in body.splitlines():
        if "**met**" in line or "**NOT met**" in line:
            assert "our threshold" in line or line.startswith("| "), line
            # the unbalance study's lines state their bound in the line itself
            assert any(th.label in line for th in THRESHOLDS.values()) or line.startswith(("| ", "* unbalance-")), line


def test_report_shows_fig4_by_the_papers_method_and_ours(paper):
    out, s = paper
    report = (out / "report.md").read_text()
    section = report[report.index("## Fig. 4"):report.index("## The observer input")]
    assert "![fig4-paper](fig4-paper/fig4-paper.png) | ![fig4](fig4/fig4.png)" in section
    assert "the paper's method (`end_state = 1`, fig4-paper)" in section
    assert "ours (`end_state = 0`, default, fig4)" in section
    assert "end_state = 1" in (out / "fig4-paper" / "fig4-paper.scenario.toml").read_text()
    paper_hold = s["fig4-paper"]["tracking_X"]["hold"]["max_abs_error_m"]
    ours_hold = s["fig4"]["tracking_X"]["hold"]["max_abs_error_m"]
    assert paper_hold != ours_hold
    row = next(line for line in section.splitlines() if line.startswith("| max abs(X - 100 um)"))
    assert f"{paper_hold * 1e6:.2f}: **{'met' if paper_hold < 5e-6 else 'NOT met'}**" in row
    assert f"{ours_hold * 1e6:.2f}: **met**" in row


def test_report_measures_both_readings_of_nu(paper):
    out, s = paper
    report = (out / "report.md").read_text()
    section = report[report.index("## The observer input nu of (30)"):]
    assert "`nu_reading`" in section
    for a, b in (("fig2", "fig2-nu-law"),):
        for ph in ("mean-value", "quasi-continuous"):
            ea = s[a]["tracking_Y"][ph]["max_abs_error_m"]
            eb = s[b]["tracking_Y"][ph]["max_abs_error_m"]
            assert ea != eb
            assert f"| {ea * 1e6:.2f} | {eb * 1e6:.2f} | {ea / eb:.2f} |" in section
    for a, b in (("fig3-mean", "fig3-mean-nu-law"), ("fig3-quasi", "fig3-quasi-nu-law")):
        ea = s[a]["orbit_v-plane"]["steady_max_error_m"]
        eb = s[b]["orbit_v-plane"]["steady_max_error_m"]
        assert f"| {ea * 1e6:.2f} | {eb * 1e6:.2f} | {ea / eb:.2f} |" in section
    assert "nu_reading = 1" in (out / "fig2-nu-law" / "fig2-nu-law.scenario.toml").read_text().replace('"', "")


def test_report_states_the_window_of_every_energy_figure(paper):
    import re

    out, _ = paper
    report = (out / "report.md").read_text()
    energies = re.findall(r"\d+\.\d+ J\b[^|]*", report)
    assert len(energies) >= 8
    for e in energies:
        assert re.search(r"J over \[\d+(\.\d+)?, \d+(\.\d+)?\) ms \(mean \d+\.\d W\)", e), e


def test_fig2_mean_value_tracks_better_with_smaller_currents(paper):
    _, s = paper
    tr = s["fig2"]["tracking_Y"]
    co = s["fig2"]["coils"]
    assert tr["mean-value"]["max_abs_error_m"] < 0.5 * tr["quasi-continuous"]["max_abs_error_m"]
    assert co["mean-value"]["peak_current_max_A"] < co["quasi-continuous"]["peak_current_max_A"]
    # magnitudes of the paper's Fig. 2 (peaks 4-6 A) and no bias currents at any sub-sample
    assert 3.0 < co["quasi-continuous"]["peak_current_max_A"] < 6.5
    assert co["subsamples_with_both_coils_on"] == 0
    # the delay at the start of the transitions: present with quasi-continuous, not with mean-value
    assert tr["quasi-continuous"]["mean_delay_10pct_s"] > 0.2e-3
    assert abs(tr["mean-value"]["mean_delay_10pct_s"]) < 0.1e-3
    # single-discretization runs agree with the switched run's phases
    assert s["fig2-mean"]["tracking_Y"]["all"]["max_abs_error_m"] == pytest.approx(
        tr["mean-value"]["max_abs_error_m"], rel=0.05)


def test_fig3_steady_orbit_error_mean_value_below_half(paper):
    _, s = paper
    mean = s["fig3-mean"]["orbit_v-plane"]["steady_max_error_m"]
    quasi = s["fig3-quasi"]["orbit_v-plane"]["steady_max_error_m"]
    assert mean < 0.5 * quasi
    assert mean < 10e-6
    assert s["fig3-mean"]["coils"]["all"]["peak_current_max_A"] < 3.5     # paper: 0-2.5 A


def test_fig4_voltage_control_acceptance(paper):
    out, s = paper
    f4 = s["fig4"]
    assert f4["tracking_X"]["hold"]["max_abs_error_m"] < 5e-6
    assert f4["coils"]["all"]["peak_voltage_max_V"] <= 300.0
    assert f4["coils"]["all"]["peak_current_max_A"] < 8.0
    import csv
    with open(out / "fig4" / "fig4.csv") as f:
        rows = list(csv.DictReader(f))
    radial = max(max(abs(float(r["plant.Y"])), abs(float(r["plant.Z"]))) for r in rows)
    assert radial < 20e-6
    # bias currents: at the centre before the move both axial coils carry about 1 A
    at3ms = next(r for r in rows if abs(float(r["time"]) - 0.003) < 1e-9)
    assert float(at3ms["plant.i_x_p"]) == pytest.approx(1.0, abs=0.01)
    assert float(at3ms["plant.i_x_n"]) == pytest.approx(1.0, abs=0.01)


# ---------------------------------------------------------------- metrics on synthetic signals
def _smooth_step(t, t0, T):
    tau = np.clip((t - t0) / T, 0, 1)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


def test_lag_by_cross_correlation_recovers_a_known_shift():
    t = np.arange(0, 0.05, 1e-4)
    r = _smooth_step(t, 0.01, 0.005) - _smooth_step(t, 0.03, 0.005)
    y = _smooth_step(t, 0.01037, 0.005) - _smooth_step(t, 0.03037, 0.005)
    assert lag_by_cross_correlation(t, y, r, max_lag=2e-3) == pytest.approx(0.37e-3, abs=5e-6)


def _lag_on_the_whole_grid(t, y, r, max_lag, resolution=1e-6):
    """The definition of the lag metric summed over every grid point (the oracle)."""
    from scipy.interpolate import CubicSpline

    grid = np.arange(t[0], t[-1], resolution)
    dy, dr = CubicSpline(t, y)(grid, 1), CubicSpline(t, r)(grid, 1)
    n = int(round(max_lag / resolution))
    lags = np.arange(-n, n + 1)
    corr = np.array([np.dot(dy[max(0, k):len(dy) + min(0, k)], dr[max(0, -k):len(dr) - max(0, k)])
                     for k in lags])
    j = int(np.argmax(corr))
    c0, c1, c2 = corr[j - 1:j + 2]
    return (lags[j] + 0.5 * (c0 - c2) / (c0 - 2 * c1 + c2)) * resolution


@pytest.mark.parametrize("moving", [False, True])
def test_lag_equals_the_whole_grid_definition(moving):
    """Summing only where the reference moves, by blocks, gives the lag of the definition
    (also for a reference that never rests, and for a time axis not starting at 0)."""
    t = np.arange(0, 0.08, 1e-4)[137:]
    r = _smooth_step(t, 0.02, 0.005) - 0.5 * _smooth_step(t, 0.05, 0.004)
    if moving:
        r = r + 1e-3 * np.sin(700 * t)
    y = np.interp(t - 2.3e-4, t, r) + 1e-4 * np.cos(3000 * t)
    got = lag_by_cross_correlation(t, y, r, max_lag=1e-3)
    assert got == pytest.approx(_lag_on_the_whole_grid(t, y, r, 1e-3), rel=1e-9)


def test_lag_memory_follows_the_moving_part_not_the_run():
    """20 s at 100 us with one transition: the 1 us grid of the whole run (20 million points,
    160 MB per array) is never built; the peak stays a few MB."""
    import tracemalloc

    t = np.arange(0, 20.0, 1e-4)
    r = _smooth_step(t, 1.0, 0.005)
    y = _smooth_step(t, 1.000003, 0.005)
    tracemalloc.start()
    try:
        lag = lag_by_cross_correlation(t, y, r, max_lag=1e-5)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 40e6
    assert lag == pytest.approx(3e-6, abs=1e-7)


def test_transition_delays_measure_level_crossings():
    t = np.arange(0, 0.04, 1e-5)
    r = 1e-4 * (_smooth_step(t, 0.01, 0.005) * 2 - 1)
    y = 1e-4 * (_smooth_step(t, 0.0106, 0.005) * 2 - 1)
    d = transition_delays(t, y, r)
    assert len(d) == 1
    assert d[0]["delay_10pct_s"] == pytest.approx(0.6e-3, abs=2e-5)
    assert d[0]["delay_50pct_s"] == pytest.approx(0.6e-3, abs=2e-5)
    assert d[0]["step"] == pytest.approx(2e-4)


def test_metrics_energy_peaks_and_phases():
    t = np.arange(0, 0.1 + 1e-12, 1e-3)
    data = {"time": t, "p.P": np.full_like(t, 2.0), "c.i": np.where(t < 0.05, 1.0, -3.0),
            "p.Y": np.zeros_like(t), "c.Yr": np.zeros_like(t), "c.n": np.zeros_like(t)}
    spec = {"phases": [["a", 0.0, 0.05], ["b", 0.05, 0.1]],
            "tracking": [{"name": "Y", "signal": "p.Y", "reference": "c.Yr"}],
            "coils": {"currents": ["c.i"], "power": "p.P", "both_on": "c.n"}}
    validate_metrics_spec(spec, list(data))
    m = compute_metrics(data, spec)
    assert m["coils"]["all"]["joule_energy_J"] == pytest.approx(0.2)          # 2 W for 0.1 s
    assert m["coils"]["a"]["peak_current_max_A"] == 1.0
    assert m["coils"]["b"]["peak_current_max_A"] == 3.0
    assert m["tracking_Y"]["all"]["max_abs_error_m"] == 0.0
    assert m["coils"]["subsamples_with_both_coils_on"] == 0


@pytest.mark.parametrize("spec, words", [
    ({"phasez": []}, "phasez"),
    ({"tracking": [{"name": "Y", "signal": "plant.Yy", "reference": "c.Yr"}]}, "plant.Yy"),
    ({"coils": {"power": "nope"}}, "nope"),
    ({"phases": [["a", 0.1, 0.0]]}, "stop > start"),
])
def test_bad_metrics_specs_are_refused(spec, words):
    with pytest.raises(ScenarioError, match=words):
        validate_metrics_spec(spec, ["time", "plant.Y", "c.Yr"])


def test_plot_kinds(tmp_path):
    t = np.linspace(0, 0.1, 101)
    data = {"time": t, "plant.Y": 1e-4 * np.sin(t), "plant.P_loss": t}
    path = plot_run("timeseries", data, tmp_path / "a.png", units={"plant.Y": "m", "plant.P_loss": "W"})
    assert path.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="unknown plot kind"):
        plot_run("fig9", data, tmp_path / "b.png")


def test_run_command_writes_metrics_and_plot(tmp_path, fmu_dir, capsys):
    rc = cli.main(["run", "fig2-mean", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir),
                   "--set", "scenario.stop_time=0.02"])
    assert rc == 0
    printed = capsys.readouterr().out.split()
    folder = tmp_path / "fig2-mean"
    for ext in (".csv", ".mat", ".metrics.json", ".png"):
        assert str(folder / f"fig2-mean{ext}") in printed
    m = json.loads((folder / "fig2-mean.metrics.json").read_text())
    assert m["run"]["stop_time_s"] == pytest.approx(0.02)
    assert m["tracking_Y"]["all"]["max_abs_error_m"] < 20e-6


@pytest.mark.fmu
def test_stale_fmus_detects_changed_sources(tmp_path):
    import zipfile

    from orchestrator.fmu_build.build import build_fmus, stale_fmus

    [path] = build_fmus(tmp_path, ["ShaftPlantCurrent"])
    assert stale_fmus(tmp_path, ["ShaftPlantCurrent"]) == []
    assert stale_fmus(tmp_path, ["ShaftPlantVoltage"]) == ["ShaftPlantVoltage"]    # missing
    with zipfile.ZipFile(path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    entries["resources/maglev_shaft/model.py"] += b"\n# edited\n"
    with zipfile.ZipFile(path, "w") as z:
        for n, data in entries.items():
            z.writestr(n, data)
    assert stale_fmus(tmp_path, ["ShaftPlantCurrent"]) == ["ShaftPlantCurrent"]


def test_report_command_redraws_the_report_from_saved_results(paper, fmu_dir, tmp_path, capsys):
    import shutil

    out, _ = paper
    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    (copy / "report.md").unlink()
    (copy / "fig4" / "fig4.png").unlink()
    (copy / "fig3.png").unlink()
    assert cli.main(["report", str(copy), "--fmu-dir", str(fmu_dir)]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(copy / "report.md")

    def body(path):
        # only the time the report was written and the studies' count of runs done now (none)
        # may differ; the wall times come from the saved metrics, version, commit, date and
        # machine from the runs' provenance
        return [line.split(" **Report written**")[0] for line in path.read_text().splitlines()
                if not line.startswith("Run with `orchestrate sweep`")]

    assert body(copy / "report.md") == body(out / "report.md")
    head = (copy / "report.md").read_text().splitlines()[2]
    prov = json.loads((copy / "fig2" / "fig2.provenance.json").read_text())
    assert head.startswith(f"**Runs**: orchestrate {prov['project']['version']} (")
    assert prov["created_utc"] in head and prov["environment"]["platform"] in head
    assert (copy / "fig4" / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (copy / "fig3.png").is_file()
    assert cli.main(["report", str(tmp_path / "nothing"), "--fmu-dir", str(fmu_dir)]) == 1
    assert "holds no saved run" in capsys.readouterr().err


def test_unbalance_study_in_the_report(paper):
    """The unbalance section (orchestrator/paper/unbalance.py): every scenario and variant measured, the
    compensation within the 1.3x bound on every orbit scenario, force-free rotation with a small
    synchronous bearing force, the figures written."""
    out, _ = paper
    report = (out / "report.md").read_text()
    section = report[report.index("## Unbalance:"):report.index("## Verdict thresholds (ours)")]
    rows = [line for line in section.splitlines() if line.startswith("| unbalance-") and "met**" in line]
    assert [r.split(" | ")[0][2:] for r in rows] == ["unbalance-comp", "unbalance-1000", "unbalance-ramp",
                                                      "unbalance-voltage"]
    assert all(r.split(" | ")[1].endswith("**met**") for r in rows)        # orbit error within 1.3x
    for name in ("unbalance-comp", "unbalance-1000", "unbalance-ramp", "unbalance-voltage", "unbalance-forcefree"):
        assert (out / "unbalance" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / "unbalance" / "compensation" / name / f"{name}.metrics.json").is_file()
    ff = next(line for line in section.splitlines() if line.startswith("* unbalance-forcefree"))
    assert float(ff.split("unbalance ")[1].split(" N")[0]) < 0.5
    # the two-sided estimate with the sampled pre-compensation and the force mean meets our orbit
    # bound (5 um, backward part 0.5 um); force-free rotation with it our runout bound
    lines = section.splitlines()
    assert next(x for x in lines if x.startswith("* unbalance-1000, two-sided + sampled + force mean:")).endswith(
        "**met**.")
    assert next(x for x in lines if x.startswith("* unbalance-runout, force-free two-sided:")).endswith("**met**.")
    assert (out / "unbalance" / "unbalance-runout.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
