"""The ``orchestrate paper`` report (``report.md``: figures, tables, verdicts) and the one-line
summary of a run; the runs themselves are :mod:`orchestrator.paper.analysis`'s."""
from __future__ import annotations

import json
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..plots import fig4_limits, plot_fig3, plot_fig4
from .analysis import VARIANT_RUNS, AnalysedRun, load_saved_run

__all__ = ["FAULT_SCENARIOS", "PAPER_SCENARIOS", "THRESHOLDS", "Threshold", "redraw_paper_report",
           "result_summary", "robustness_section", "write_paper_report"]

#: Scenarios of ``orchestrate paper``, in report order.
PAPER_SCENARIOS: tuple[str, ...] = ("fig2", "fig2-mean", "fig2-quasi", "fig3-mean", "fig3-quasi", "fig4")
#: Fault scenarios of the report's robustness section.
FAULT_SCENARIOS: tuple[str, ...] = ("unbalance", "noise", "mismatch", "mismatch-nobeta", "impulse",
                                    "dropout", "drop")


@dataclass(frozen=True)
class Threshold:
    """A verdict threshold of the report: ours, standing for a qualitative statement of the paper."""

    label: str      #: short name used in the verdicts ("T1")
    rule: str       #: the threshold (ours)
    paper: str      #: the paper's statement it stands for, with its section


#: Every threshold behind a "met" / "NOT met" of the report.  The paper gives no numbers for
#: any of them: the numbers are ours.
THRESHOLDS: dict[str, Threshold] = {
    "fig2-error": Threshold(
        "T1", "max abs(Y - Y_ref) with mean-value < 1/2 of that with quasi-continuous discretization",
        "section 4, on Fig. 2: \"the tracking performance is much better when the controller with "
        "mean-value-discretization is used\""),
    "fig2-current": Threshold(
        "T2", "peak coil current with mean-value < peak with quasi-continuous discretization",
        "section 4, on Fig. 2: \"... while the currents are smaller\""),
    "fig3-orbit": Threshold(
        "T3", "steady orbit error (after 50 ms) with mean-value < 1/2 of that with quasi-continuous",
        "section 4, on Fig. 3: \"Notice a rather large error with the quasi-continuous approach\""),
    "fig4-hold": Threshold(
        "T4", "max abs(X - 100 um) from 8 ms on < 5 um (5 % of the step)",
        "section 6, on Fig. 4: \"A transition in x-direction from center position to X = 100 um within "
        "6 sampling periods (3ms) is performed\"; the figure shows X at 100 um after it, no error is given"),
    "fig4-voltage": Threshold(
        "T5", "peak abs(u) <= 300 V",
        "Fig. 4 shows coil voltages up to about 300 V; the paper states no limit (300 V is our estimate "
        "u_max, docs/design.md section 6)"),
    "fig4-current": Threshold(
        "T6", "peak coil current < 8 A",
        "Fig. 4 shows currents up to about 7 A; the paper states no limit (8 A is our estimate i_max)"),
    "fig4-radial": Threshold(
        "T7", "radial excursion max(abs Y, abs Z) < 20 um",
        "section 6, on Fig. 4: \"in order to retain the shaft in the center position non-zero currents "
        "are necessary\" (the radial axes hold the centre; the paper plots X only)"),
    "studies-breakdown": Threshold(
        "T8", "quasi-continuous 'breaks down' at the first Ta where its run is not ok or its max error "
              "exceeds 50 % of the 100 um step (orchestrator.paper.studies.BREAKDOWN_FRACTION)",
        "none: the parameter studies are beyond the paper (section 7 only says that \"discrete-time "
        "control with rather slow sampling can be designed\")"),
}


def _verdict(ok: bool, key: str) -> str:
    """``**met**`` / ``**NOT met**`` with the label of the (our) threshold it applies."""
    return f"{_check(ok)} ({THRESHOLDS[key].label}, our threshold)"


def _span(run: AnalysedRun, phase: str = "all") -> tuple[float, float]:
    """``(start, stop)`` [s] of a metrics phase of ``run`` (``all``: the whole run)."""
    if phase == "all":
        return 0.0, float(run.scenario.stop_time)
    return next((float(a), float(b)) for n, a, b in run.scenario.metrics.get("phases", [])
                if str(n) == phase)


def _window(run: AnalysedRun, phase: str = "all") -> str:
    """The time window ``[start, stop) ms`` of a metrics phase (:func:`_span`)."""
    start, stop = _span(run, phase)
    return f"[{start * 1e3:g}, {stop * 1e3:g}) ms"


def _energy(run: AnalysedRun, phase: str = "all") -> str:
    """``"E J over [a, b) ms (mean P W)"``: the Joule energy of a phase, its window and the mean
    Joule loss over that window."""
    e = run.metrics["coils"][phase].get("joule_energy_J")
    if e is None:
        return "n/a"
    start, stop = _span(run, phase)
    return f"{e:.3f} J over {_window(run, phase)} (mean {e / (stop - start):.1f} W)"


def result_summary(run: AnalysedRun) -> str:
    """One line for the end of ``orchestrate run``: the status first, then the key metrics
    (largest tracking and steady orbit errors, peak coil current and voltage, Joule energy with
    its window) and the run's size, e.g. ``fig2-mean: ok; max abs(Y - Y_ref) 11.86 um (RMS
    5.29 um), peak current 3.66 A, ...; 1000 steps in 3.20 s``."""
    parts: list[str] = []
    for key, value in run.metrics.items():
        if key.startswith("tracking_") and isinstance(value.get("all"), dict):
            a = value["all"]
            name = key[len("tracking_"):]
            parts.append(f"max abs({name} - {name}_ref) {_um(a.get('max_abs_error_m'))} um "
                         f"(RMS {_um(a.get('rms_error_m'))} um)")
        elif key.startswith("orbit_") and "steady_max_error_m" in value:
            parts.append(f"steady orbit error ({key[len('orbit_'):]}) {_um(value['steady_max_error_m'])} um")
    coils = run.metrics.get("coils", {}).get("all", {})
    if "peak_current_max_A" in coils:
        parts.append(f"peak current {_fmt(coils['peak_current_max_A'])} A")
    if "peak_voltage_max_V" in coils:
        parts.append(f"peak voltage {_fmt(coils['peak_voltage_max_V'], 1)} V")
    if coils.get("joule_energy_J") is not None:
        parts.append(f"Joule energy {_energy(run)}")
    size = f"{run.result.n_steps} steps in {run.result.wall_time:.2f} s"
    return "; ".join([f"{run.scenario.name}: {run.status.message()}"] + ([", ".join(parts)] if parts else [])
                     + [size])


def redraw_paper_report(out_dir: Path | str, fmu_dir: Path | str | None = None) -> Path:
    """``orchestrate report``: ``<out>/report.md`` again from the saved runs of ``orchestrate
    paper`` in ``out_dir`` (:func:`orchestrator.paper.analysis.load_saved_run`; runs not found are left
    out of the report).
    The studies section is rebuilt from the tables in ``<out>/studies`` when they exist (a
    complete table runs nothing), the PID comparison from its saved runs in
    ``<out>/pid-comparison`` (:func:`orchestrator.paper.pid_comparison.pid_comparison_from_saved`), the
    unbalance study from ``<out>/unbalance`` (:func:`orchestrator.paper.unbalance.unbalance_from_saved`).

    Raises
    ------
    ValueError
        If ``out_dir`` holds none of the paper's runs.
    """
    from ..progress import ProgressBar

    out_dir = Path(out_dir)
    names = [name for name in PAPER_SCENARIOS + tuple(VARIANT_RUNS) + FAULT_SCENARIOS
             if (out_dir / name / f"{name}.provenance.json").is_file()]
    if not names:
        raise ValueError(f"{out_dir} holds no saved run of `orchestrate paper` (e.g. {out_dir / 'fig2'})")
    parts = [p for p in ("studies", "pid-comparison", "unbalance", "plant-options") if (out_dir / p).is_dir()]
    # every saved run is read and its figure redrawn, then the studies: a minute or two
    bar = ProgressBar(len(names) + len(parts), "part", "report (redraw)")
    runs: dict[str, AnalysedRun] = {}
    extra = []
    try:
        for name in names:
            runs[name] = load_saved_run(out_dir / name, fmu_dir)
            bar.update(1)
        if "studies" in parts:
            from .studies import run_studies

            extra.append(run_studies(out_dir, fmu_dir, progress=False).section)
            bar.update(1)
        if "pid-comparison" in parts:
            from .pid_comparison import pid_comparison_from_saved

            extra.append(pid_comparison_from_saved(out_dir, fmu_dir).section)
            bar.update(1)
        if "unbalance" in parts:
            from .unbalance import unbalance_from_saved

            extra.append(unbalance_from_saved(out_dir, fmu_dir))
            bar.update(1)
        if "plant-options" in parts:
            from .plant_options import plant_options_from_saved

            extra.append(plant_options_from_saved(out_dir, fmu_dir))
            bar.update(1)
    finally:
        bar.close()
    from .margins_report import saved_margins_section

    margins = saved_margins_section(out_dir)            # the stability margins as measured
    if margins is not None:
        extra.append(margins)
    return write_paper_report(runs, out_dir, extra_sections=extra)


# ----------------------------------------------------------------------------- the report
def _um(x: float | None) -> str:
    return "n/a" if x is None else f"{x * 1e6:.2f}"


def _ms(x: float | None) -> str:
    return "n/a" if x is None else f"{x * 1e3:.3f}"


def _fmt(x: float | None, digits: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _check(ok: bool) -> str:
    return "**met**" if ok else "**NOT met**"


def provenance_line(runs: Iterable[AnalysedRun]) -> str:
    """The report's first line: version, git commit, date and machine of the runs (from the
    first run's ``<name>.provenance.json``, so a redrawn report names the runs' own), and when
    the report itself was written."""
    import datetime as dt

    from ..version import git_revision, project_version

    prov: dict[str, Any] = {}
    for run in runs:
        path = run.result.provenance_path
        if path is not None and Path(path).is_file():
            try:
                prov = json.loads(Path(path).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            break
    project = prov.get("project") or {"version": project_version(), "git": git_revision()}
    env = prov.get("environment") or {"platform": platform.platform(), "python": platform.python_version()}
    git = project.get("git")
    commit = (f"git {git['commit'][:12]}{' with local changes' if git.get('dirty') else ''}"
              if isinstance(git, dict) and git.get("commit") else "not from a git checkout")
    made = prov.get("created_utc", "")
    now = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
    return (f"**Runs**: orchestrate {project.get('version', 'unknown')} ({commit}), "
            f"{'started ' + made if made else 'date unknown'}; machine {env.get('platform', '?')}, "
            f"Python {env.get('python', '?')}. **Report written** {now}.")


def write_paper_report(runs: Mapping[str, AnalysedRun], out_dir: Path,
                       extra_sections: Sequence[str] = ()) -> Path:
    """Write ``<out>/report.md`` with the figures, the comparison tables and the checks."""
    out_dir = Path(out_dir)
    lines: list[str] = []
    add = lines.append
    add("# Discrete-time flatness-based control of a levitated rotating shaft: the paper's experiments")
    add("")
    add(provenance_line(runs.values()))
    add("")
    add("Reproduction of Figs. 2-4 of J. von Löwis, J. Rudolph, F. Woittennek, *Discrete-time "
        "flatness-based control of an electromagnetically levitated rotating shaft*, by FMI 2.0 "
        "co-simulation (plant and controller FMUs built with PythonFMU, stepped by the FMPy master "
        "of this project).  The paper gives no parameter values: the defaults (docs/design.md section 6) "
        "are estimates that reproduce the magnitudes of its figures.  Every number below is measured "
        "from the recorded runs (files next to this report).")
    add("")

    # ---- Fig. 2
    f2 = runs.get("fig2")
    if f2:
        tr = f2.metrics["tracking_Y"]
        co = f2.metrics["coils"]
        mv, qc = tr["mean-value"], tr["quasi-continuous"]
        add("## Fig. 2: transitions within five sampling periods (Ta = 1 ms)")
        add("")
        assert f2.plot_path is not None          # every paper run is plotted
        add(f"![Fig. 2]({f2.plot_path.relative_to(out_dir)})")
        add("")
        add("`Y_ref` makes 5 ms transitions between -100 um and +100 um every 10 ms; mean-value "
            "discretization (n = 11) until 40 ms, quasi-continuous after (the dotted line).")
        add("")
        add("| phase (window) | max abs(Y - Y_ref) [um] | RMS [um] | overshoot [um] | delay at 10 % of a step [ms] "
            "| delay at 50 % [ms] | lag by cross-correlation [ms] | peak coil current [A] "
            "| Joule energy of the phase (its window, mean loss) |")
        add("|---|---|---|---|---|---|---|---|---|")
        for name in ("mean-value", "quasi-continuous"):
            t = tr[name]
            c = co[name]
            add(f"| {name} {_window(f2, name)} | {_um(t['max_abs_error_m'])} | {_um(t['rms_error_m'])} | "
                f"{_um(t.get('overshoot_m'))} | "
                f"{_ms(t.get('mean_delay_10pct_s'))} | {_ms(t.get('mean_delay_50pct_s'))} | {_ms(t.get('lag_s'))} | "
                f"{_fmt(c['peak_current_max_A'])} | {_energy(f2, name)} |")
        add("")
        ok1 = mv["max_abs_error_m"] < 0.5 * qc["max_abs_error_m"]
        ok2 = co["mean-value"]["peak_current_max_A"] < co["quasi-continuous"]["peak_current_max_A"]
        both = co.get("subsamples_with_both_coils_on")
        add(f"- Mean-value tracks better: max error {_um(mv['max_abs_error_m'])} um vs "
            f"{_um(qc['max_abs_error_m'])} um, below half: {_verdict(ok1, 'fig2-error')}.")
        add(f"- With smaller currents: peak {_fmt(co['mean-value']['peak_current_max_A'])} A vs "
            f"{_fmt(co['quasi-continuous']['peak_current_max_A'])} A: {_verdict(ok2, 'fig2-current')}.")
        add(f"- The paper notes \"a delay of approximately Ta\" at the start of the quasi-continuous "
            f"transitions and none with mean-value discretization.  Measured: Y reaches 10 % of a "
            f"step {_ms(qc.get('mean_delay_10pct_s'))} ms after Y_ref with quasi-continuous and "
            f"{_ms(mv.get('mean_delay_10pct_s'))} ms with mean-value discretization (mean over the "
            f"transitions of each phase); the qualitative statement holds, the delay here is about "
            f"{(qc.get('mean_delay_10pct_s') or 0) / 1e-3:.1f} Ta rather than a full Ta.")
        add(f"- No bias currents: sub-samples at which a pair had both coils on: {both} "
            f"(the mean (11) of two sub-sample currents can still leave both coils on within a period, "
            f"as the paper notes).")
        add("")
    # ---- mean vs quasi table over the single-discretization runs
    m2, q2 = runs.get("fig2-mean"), runs.get("fig2-quasi")
    m3, q3 = runs.get("fig3-mean"), runs.get("fig3-quasi")
    if m2 and q2:
        add("## Mean-value vs quasi-continuous, one discretization per run")
        add("")
        add("| run | max abs(Y - Y_ref) [um] | RMS [um] | overshoot [um] | delay 10 % [ms] | peak current [A] "
            "| Joule energy (window, mean loss) |")
        add("|---|---|---|---|---|---|---|")
        for r in (m2, q2):
            t = r.metrics["tracking_Y"]["all"]
            c = r.metrics["coils"]["all"]
            add(f"| {r.scenario.name} | {_um(t['max_abs_error_m'])} | {_um(t['rms_error_m'])} | "
                f"{_um(t.get('overshoot_m'))} | {_ms(t.get('mean_delay_10pct_s'))} | {_fmt(c['peak_current_max_A'])} | "
                f"{_energy(r)} |")
        add("")
    if m3 and q3:
        path = plot_fig3({"mean-value": m3.result.data, "quasi-continuous": q3.result.data},
                         out_dir / "fig3.png", current_run="mean-value")
        om = m3.metrics["orbit_v-plane"]
        oq = q3.metrics["orbit_v-plane"]
        add("## Fig. 3: transfer onto an elliptic orbit (omega0 = Omega = 500 rad/s)")
        add("")
        add(f"![Fig. 3]({path.relative_to(out_dir)})")
        add("")
        add("| discretization | steady orbit error after 50 ms, max [um] | RMS [um] | peak coil current [A] "
            "| Joule energy (window, mean loss) |")
        add("|---|---|---|---|---|")
        for label, r, o in (("mean-value", m3, om), ("quasi-continuous", q3, oq)):
            c = r.metrics["coils"]["all"]
            add(f"| {label} | {_um(o['steady_max_error_m'])} | {_um(o['steady_rms_error_m'])} | "
                f"{_fmt(c['peak_current_max_A'])} | {_energy(r)} |")
        add("")
        ok = om["steady_max_error_m"] < 0.5 * oq["steady_max_error_m"]
        add(f"- The paper notes \"a rather large error with the quasi-continuous approach\": steady "
            f"orbit error (v-sensor plane, after 50 ms) {_um(om['steady_max_error_m'])} um with "
            f"mean-value vs {_um(oq['steady_max_error_m'])} um with quasi-continuous discretization; "
            f"below half: {_verdict(ok, 'fig3-orbit')}.")
        add("")
    f4 = runs.get("fig4")
    if f4:
        _fig4_section(add, f4, runs.get("fig4-paper"), out_dir)
    _nu_section(add, runs)
    robust = robustness_section(runs, out_dir)
    if robust:
        add(robust)
    for section in extra_sections:
        add(section)
        add("")
    _threshold_section(add)
    add("## Files")
    add("")
    for name, r in runs.items():
        files = [p for p in (r.result.csv_path, r.result.mat_path, r.metrics_path, r.plot_path) if p]
        add(f"- `{name}`: " + ", ".join(f"[{p.name}]({p.relative_to(out_dir)})" for p in files)
            + f" (status {r.status.message()}; {r.result.n_steps} steps in {r.result.wall_time:.2f} s wall time)")
    add("")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    (out_dir / "summary.json").write_text(json.dumps({n: r.metrics for n, r in runs.items()}, indent=2,
                                                     sort_keys=True) + "\n")
    return path


def _fig4_checks(run: AnalysedRun) -> dict[str, tuple[str, bool | None]]:
    """The Fig. 4 measures of one run: label -> (value text, verdict or None)."""
    tx = run.metrics["tracking_X"]
    co = run.metrics["coils"]["all"]
    hold = tx["hold"]["max_abs_error_m"]
    radial = max(float(abs(run.result.data[c]).max()) for c in ("plant.Y", "plant.Z"))
    return {
        "fig4-hold": (_um(hold), hold < 5e-6),
        "overshoot [um]": (_um(tx["all"].get("overshoot_m")), None),
        "fig4-voltage": (_fmt(co["peak_voltage_max_V"], 1), co["peak_voltage_max_V"] <= 300.0 + 1e-9),
        "fig4-current": (_fmt(co["peak_current_max_A"]), co["peak_current_max_A"] < 8.0),
        "fig4-radial": (_um(radial), radial < 20e-6),
        "Joule energy": (_energy(run), None),
        "status": (run.status.message(), None),
    }


_FIG4_ROWS = {"fig4-hold": "max abs(X - 100 um) from 8 ms on [um]", "fig4-voltage": "peak abs(u) [V]",
              "fig4-current": "peak coil current [A]", "fig4-radial": "radial excursion [um]"}


def _fig4_section(add: Callable[[str], None], ours: AnalysedRun, paper: AnalysedRun | None,
                  out_dir: Path) -> None:
    """Fig. 4 by the paper's method (``end_state = 1``, run ``fig4-paper``) and by ours
    (``end_state = 0``, run ``fig4``), side by side."""
    add("## Fig. 4: voltage control (Ta = 0.5 ms)")
    add("")
    add("X moves from 0 to 100 um on [4 ms, 7 ms] from zero flux linkages; the radial axes hold the "
        "centre against gravity; smooth allocation with 1 A bias current.  Section 6 of the paper "
        "evaluates the law at the end of the coming period, t_{k+2}, from the state the error dynamics "
        "(12) predict there: **the paper's method**, controller parameter `end_state = 1` (run "
        "`fig4-paper`).  **Ours**, the default `end_state = 0` (run `fig4`), adds a second pass the paper "
        "does not have: the law is evaluated again at t_{k+2} from the state the observer model predicts "
        "under the first pass's voltage (docs/design.md section 4.5).")
    add("")
    runs = ([("the paper's method (`end_state = 1`, fig4-paper)", paper)] if paper else []) + \
        [("ours (`end_state = 0`, default, fig4)", ours)]
    if len(runs) > 1 and all(r.plot_path is not None for _, r in runs):   # one y-scale for both
        limits = fig4_limits([r.result.data for _, r in runs])
        for label, r in runs:
            assert r.plot_path is not None
            plot_fig4(r.result.data, r.plot_path, f"Fig. 4, {label.replace('`', '')}", ylims=limits)
    add("| " + " | ".join(label for label, _ in runs) + " |")
    add("|" + "---|" * len(runs))
    add("| " + " | ".join(f"![{r.scenario.name}]({r.plot_path.relative_to(out_dir)})" if r.plot_path
                          else "(no figure)" for _, r in runs) + " |")
    add("")
    checks = [_fig4_checks(r) for _, r in runs]
    add("| measure | threshold (ours) | " + " | ".join(label for label, _ in runs) + " |")
    add("|---|---|" + "---|" * len(runs))
    for key in checks[0]:
        th = THRESHOLDS.get(key)
        cells = []
        for c in checks:
            value, ok = c[key]
            cells.append(value if ok is None else f"{value}: {_check(ok)}")
        add(f"| {_FIG4_ROWS.get(key, key)} | {f'{th.label}: {th.rule}' if th else '-'} | " + " | ".join(cells) + " |")
    add("")
    if paper:
        add(f"- With the paper's method the hold error is {checks[0]['fig4-hold'][0]} um "
            f"({_verdict(bool(checks[0]['fig4-hold'][1]), 'fig4-hold')}), with ours {checks[-1]['fig4-hold'][0]} um "
            f"({_verdict(bool(checks[-1]['fig4-hold'][1]), 'fig4-hold')}): the constant voltage only ramps "
            "the flux to its target, so the paper's end state lags and the step overshoots.")
    add("- The paper's Fig. 4 shows up to about 7 A and 300 V; the first voltage pulse builds the bias "
        "currents from zero flux, as in the paper.")
    add("")


def _nu_section(add: Callable[[str], None], runs: Mapping[str, AnalysedRun]) -> None:
    """The two readings of the observer input nu (30), measured on Figs. 2 and 3."""
    pairs = [(f"Fig. 2, {ph} {_window(runs['fig2'], ph)}: max abs(Y - Y_ref) [um]",
              runs.get("fig2"), runs.get("fig2-nu-law"),
              lambda r, ph=ph: r.metrics["tracking_Y"][ph]["max_abs_error_m"])
             for ph in ("mean-value", "quasi-continuous") if "fig2" in runs]
    pairs += [(f"Fig. 3, {label}: steady orbit error after 50 ms, max [um]", runs.get(a), runs.get(b),
               lambda r: r.metrics["orbit_v-plane"]["steady_max_error_m"])
              for label, a, b in (("mean-value", "fig3-mean", "fig3-mean-nu-law"),
                                  ("quasi-continuous", "fig3-quasi", "fig3-quasi-nu-law"))]
    complete = [(label, a, b, get) for label, a, b, get in pairs if a is not None and b is not None]
    if not complete:
        return
    add("## The observer input nu of (30): two readings")
    add("")
    add("Section 5.3 drives the discrete observer with \"the average accelerations nu_k = (1/n) sum "
        "a_chi(t_k + tau_i), computed in a similar fashion as I_k in (11)\".  This admits two readings, "
        "both selectable by the controller FMU parameter `nu_reading` (both controllers): **(a)**, ours "
        "and the default (`nu_reading = 0`), the mean over the sub-samples of the accelerations that the "
        "applied (mean, clipped) inputs produce at the predicted positions; **(b)** (`nu_reading = 1`), "
        "the mean of the law's own auxiliary accelerations (6) a(t_k + tau_i) (quasi-continuous: a(t_k)), "
        "less beta when it is fed back (docs/design.md section 4.4).  The runs `*-nu-law` repeat Figs. 2 "
        "and 3 with (b).")
    add("")
    add("| measure | (a) applied inputs, default | (b) the law's accelerations | (a) / (b) | status (a) / (b) |")
    add("|---|---|---|---|---|")
    for label, ra, rb, get in complete:
        a, b = get(ra), get(rb)
        ratio = f"{a / b:.2f}" if a is not None and b else "n/a"
        add(f"| {label} | {_um(a)} | {_um(b)} | {ratio} | {ra.status.status} / {rb.status.status} |")
    add("")


def _threshold_section(add: Callable[[str], None]) -> None:
    """The table of the report's verdict thresholds: all ours, with the paper's statements."""
    add("## Verdict thresholds (ours)")
    add("")
    add("The paper states its results qualitatively and gives no numbers to check them against.  Every "
        "\"met\" / \"NOT met\" above applies a threshold of ours, chosen to stand for a statement of "
        "the paper:")
    add("")
    add("| | threshold (ours) | the paper's statement it stands for |")
    add("|---|---|---|")
    for th in THRESHOLDS.values():
        add(f"| {th.label} | {th.rule} | {th.paper} |")
    add("")


def _touch(h: Mapping[str, Any]) -> str:
    first = h.get("first_touchdown_s")
    return "none" if first is None else f"at {first * 1e3:.1f} ms, {h['touchdown_time_s'] * 1e3:.1f} ms in contact"


def robustness_section(runs: Mapping[str, AnalysedRun], out_dir: Path) -> str:
    """Markdown section on the fault scenarios present in ``runs`` (empty if none)."""
    present = [n for n in FAULT_SCENARIOS if n in runs]
    if not present:
        return ""
    L: list[str] = ["## Robustness: faults, disturbances and model errors", ""]
    ref2 = runs.get("fig2-mean")
    ref3 = runs.get("fig3-mean")
    rows: list[str] = []
    for name in present:
        r = runs[name]
        m = r.metrics
        h = m.get("health", {})
        bad = h.get("nonfinite_columns", [])
        if name == "unbalance":
            o = m["orbit_v-plane"]
            base = f" (balanced: {_um(ref3.metrics['orbit_v-plane']['steady_max_error_m'])} um)" if ref3 else ""
            result = (f"steady orbit error {_um(o['steady_max_error_m'])} um{base}; the constant-disturbance "
                      "observer does not cancel the rotating force (with the synchronous estimation, "
                      "parameter `harmonic`, "
                      "see the unbalance section)")
        elif name == "noise":
            j = m["jitter_currents"]["max_rms_step_change"]
            base = ""
            if ref2 and "jitter_currents" in ref2.metrics:
                base = f" (noise-free: {_fmt(ref2.metrics['jitter_currents']['max_rms_step_change'], 3)} A)"
            result = (f"max abs tracking error {_um(m['tracking_Y']['all']['max_abs_error_m'])} um; current jitter "
                      f"(RMS sample-to-sample change in the holds) {_fmt(j, 3)} A{base}")
        elif name in ("mismatch", "mismatch-nobeta"):
            st = m["tracking_Y"]["steady"]
            result = (f"steady error (60-100 ms) max {_um(st['max_abs_error_m'])} um, at 100 ms "
                      f"{_um(st['final_abs_error_m'])} um")
        elif name == "impulse":
            ex = m["excursion_impulse"]
            rec = ex["recovery_time_s"]
            result = (f"peak excursion {_um(ex['peak_abs_error_m'])} um; back within 1 um "
                      f"{'never' if rec is None else f'{rec * 1e3:.1f} ms'} after the pulse began")
        elif name == "dropout":
            tr = m["tracking_Y"]
            nm = int(r.result.data["controller.n_missing"][-1]) if "controller.n_missing" in r.result.data else None
            result = (f"{nm} samples bridged by the observer; max abs error during the dropout "
                      f"{_um(tr['dropout']['max_abs_error_m'])} um, after it {_um(tr['after']['max_abs_error_m'])} um "
                      f"(the transitions' own error)")
        elif name == "drop":
            result = "the shaft lands on the backup bearing and rests there"
        else:  # pragma: no cover - FAULT_SCENARIOS and this list are kept together
            result = ""
        status = r.status.status + (f" ({r.status.outcome}, expected)" if r.status.expected else "")
        rows.append(f"| [{name}]({name}/{name}.png) | {r.scenario.description} | {result} | {status} | "
                    f"{_touch(h)} | {'yes' if not bad else 'NO: ' + ', '.join(bad)} |")
    L.append("| scenario | what | result | status | touchdown | all signals finite |")
    L.append("|---|---|---|---|---|---|")
    L.extend(rows)
    L.append("")
    for name in present:
        r = runs[name]
        if r.plot_path is not None:
            L.append(f"**{name}**: ![{name}]({r.plot_path.relative_to(out_dir)})")
            L.append("")
    return "\n".join(L)
