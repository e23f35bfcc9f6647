"""Flatness-based control against a decentralized PID baseline with bias currents, for
``orchestrate paper``.

The paper claims that its controller needs no bias currents, hence has lower losses, and that
it tracks fast transitions better.  This module measures both on the same plant and the same
trajectories, each controller at its own commissioned settings: the flatness controller at the
paper's (``fig2-mean``, ``fig3-mean``), the PID (``ShaftControllerPID``, :mod:`maglev_control.pid`)
at its defaults, robust tuning at the bias ``i0 = 0.85 A`` (ISO 14839-3 zone A on every radial
axis: ``fig2-pid``, ``fig3-pid``); the PID tuned for tracking within zone B (the robust tuning at
``i0 = 1.15 A``: ``fig2-pid-tracking``, and ``fig3-pid`` with that bias); and the earlier baseline
(pole placement at ``i0 = 2.25 A``, zone D), each shown with its margin.  Every number of the
section is computed here from the recorded columns, from the PID's closed form or from the
measurement through the FMUs (:mod:`orchestrator.paper.margins`):

* tracking error: largest ``|Y - Y_ref|`` (Fig. 2) or radial ``|(Y, Z) - (Y_ref, Z_ref)|``
  (Fig. 3), over the whole run and over the last phase;
* peak coil current: largest of the ten recorded currents;
* Joule losses ``P_loss`` (the plant output ``sum R_c i_c^2``), mean over the phases, whose
  windows come from the scenario's trajectory: for Fig. 2 the transitions are the moves'
  ``[start, start + duration)`` and the holds everything else; for Fig. 3 the transfer is
  ``[0, t_star)`` and the orbit ``[t_star, stop)``;
* hover losses at rest: mean ``P_loss`` over the last half of a 0.1 s run holding the centre
  (trajectory ``{}``, shaft started at the centre), and their ratio PID/flatness;
* margins of the PID runs: max|S|, zone and phase margin per bearing axis from the closed-form
  sampled sensitivity of the run's own controller parameters at the run's spin
  (:meth:`maglev_control.pid.PidController.loop_margins`, docs/design.md section 4.6).
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .analysis import AnalysedRun, load_saved_run, run_and_analyse

__all__ = ["COMPARISON_RUNS", "ComparisonResult", "Variant", "hover_factors", "measure", "measured_margins",
           "phase_windows", "pid_margins", "plot_comparison", "pid_comparison_from_saved", "run_pid_comparison"]

log = logging.getLogger(__name__)

_COILS = [f"controller.i_{c}" for c in ("x_p", "x_n", "vy_p", "vy_n", "hy_p", "hy_n", "vz_p", "vz_n",
                                         "hz_p", "hz_n")]


@dataclass(frozen=True)
class Variant:
    """One run of the comparison: a built-in scenario with overrides."""

    key: str                       #: folder name below ``<out>/pid-comparison``
    figure: str                    #: "fig2", "fig3" or "hover"
    controller: str                #: label in the tables
    scenario: str
    overrides: tuple[tuple[str, str], ...] = ()


_HOVER = (("controller.trajectory", "{}"), ("plant.Y_0", "0"), ("plant.omega_0", "0"))
#: the PID tuned for tracking within zone B: the robust tuning at the larger bias 1.15 A
_TRACKING = (("controller.i0", "1.15"),)
#: the earlier baseline: the pole placement at the bias of the earlier default
_EARLIER = (("controller.tuning", "1"), ("controller.i0", "2.25"))
_FLAT = "flatness (mean-value)"
_PID = "PID, commissioned (robust, i0 = 0.85 A)"
_PID_TRACK = "PID tuned for tracking (robust, i0 = 1.15 A)"
_PID_EARLIER = "PID, earlier baseline (pole placement, i0 = 2.25 A)"

#: The runs of the comparison, in table order.
COMPARISON_RUNS: tuple[Variant, ...] = (
    Variant("fig2-flatness", "fig2", _FLAT, "fig2-mean"),
    Variant("fig2-pid", "fig2", _PID, "fig2-pid"),
    Variant("fig2-pid-tracking", "fig2", _PID_TRACK, "fig2-pid-tracking"),
    Variant("fig2-pid-earlier", "fig2", _PID_EARLIER, "fig2-pid", _EARLIER),
    Variant("fig3-flatness", "fig3", _FLAT, "fig3-mean"),
    Variant("fig3-pid", "fig3", _PID, "fig3-pid"),
    Variant("fig3-pid-tracking", "fig3", _PID_TRACK, "fig3-pid", _TRACKING),
    Variant("fig3-pid-earlier", "fig3", _PID_EARLIER, "fig3-pid", _EARLIER),
    Variant("hover-flatness", "hover", _FLAT, "fig2-mean", _HOVER),
    Variant("hover-pid", "hover", _PID, "fig2-pid", _HOVER),
    Variant("hover-pid-tracking", "hover", _PID_TRACK, "fig2-pid", _HOVER + _TRACKING),
    Variant("hover-pid-earlier", "hover", _PID_EARLIER, "fig2-pid", _HOVER + _EARLIER),
)


@dataclass
class ComparisonResult:
    """Measured rows (one per variant), the figure and the report's Markdown section."""

    rows: list[dict[str, Any]]
    figure: Path | None
    section: str


def phase_windows(run: AnalysedRun) -> dict[str, list[tuple[float, float]]]:
    """``{phase: [(start, stop), ...]}`` from the controller's trajectory (module docstring)."""
    inst = run.scenario.instance("controller")
    traj = json.loads(str(inst.parameters.get("trajectory", "{}")))
    stop = float(run.scenario.stop_time)
    if "ellipse" in traj:
        t_star = float(traj["ellipse"]["t_star"]) + float(traj["ellipse"].get("start", 0.0))
        return {"transfer": [(0.0, t_star)], "orbit": [(t_star, stop)]}
    moves = sorted((float(m["start"]), float(m["start"]) + float(m["duration"]))
                   for m in traj.get("Y", {}).get("moves", []))
    if not moves:
        return {"rest": [(stop / 2, stop)]}
    holds, t = [], 0.0
    for a, b in moves:
        if a > t:
            holds.append((t, a))
        t = b
    if t < stop:
        holds.append((t, stop))
    return {"transitions": moves, "holds": holds}


def _mask(t: np.ndarray, windows: list[tuple[float, float]]) -> np.ndarray:
    mask = np.zeros_like(t, dtype=bool)
    for a, b in windows:
        mask |= (t >= a - 1e-12) & (t < b - 1e-12)
    return mask


def _mean_over(t: np.ndarray, x: np.ndarray, windows: list[tuple[float, float]]) -> float:
    mask = _mask(t, windows)
    return float(np.mean(x[mask])) if mask.any() else float("nan")


def measure(variant: Variant, run: AnalysedRun) -> dict[str, Any]:
    """The comparison's numbers for one finished run (module docstring)."""
    d = run.result.data
    t = np.asarray(d["time"])
    windows = phase_windows(run)
    if variant.figure == "fig3":
        err = np.hypot(d["plant.Y"] - d["controller.Y_ref"], d["plant.Z"] - d["controller.Z_ref"])
    else:
        err = np.abs(d["plant.Y"] - d["controller.Y_ref"])
    last = list(windows)[-1]
    power = np.asarray(d["plant.P_loss"])
    row: dict[str, Any] = {
        "key": variant.key, "figure": variant.figure, "controller": variant.controller,
        "status": run.status.status, "status_message": run.status.message(),
        "max_error_m": float(np.max(err)), "rms_error_m": float(np.sqrt(np.mean(err ** 2))),
        f"max_error_{last}_m": float(np.max(err[_mask(t, windows[last])])),
        "peak_current_A": float(max(np.max(d[c]) for c in _COILS)),
        "P_loss_mean_W": float(np.mean(power)),
        "both_on_fraction": float(np.mean([np.mean((d[p] > 0) & (d[n] > 0))
                                           for p, n in zip(_COILS[0::2], _COILS[1::2], strict=True)])),
        "windows": {k: [list(w) for w in v] for k, v in windows.items()},
    }
    for phase, ws in windows.items():
        row[f"P_loss_{phase}_W"] = _mean_over(t, power, ws)
    row["margins"] = pid_margins(run)
    return row


def pid_margins(run: AnalysedRun) -> list[dict[str, Any]] | None:
    """Closed-form margins per bearing axis of a PID run's controller (``None`` for another
    controller): its parameters as the run set them, at the plant's initial spin ``omega_0``."""
    from maglev_control.builder import build_controller, controller_parameters
    from maglev_control.pid import PidController

    inst = run.scenario.instance("controller")
    if Path(inst.fmu).stem != "ShaftControllerPID":
        return None
    names = {p.name for p in controller_parameters("pid")}
    ctl = build_controller({k: v for k, v in inst.parameters.items() if k in names}, "pid")
    assert isinstance(ctl, PidController)
    omega = float(run.scenario.instance("plant").parameters.get("omega_0", 0.0))
    return [{"pair": m.pair, "peak": m.peak, "zone": m.zone, "f_peak_Hz": m.f_peak,
             "phase_margin_deg": m.phase_margin_deg, "omega": omega,
             "source": "closed form (maglev_control.pid_loop)"} for m in ctl.loop_margins(omega)]


def hover_factors(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Hover losses of each PID variant over the flatness controller's, from the measured rows."""
    by = {r["key"]: r for r in rows}
    flat = by.get("hover-flatness")
    if flat is None:
        return {}
    return {k: r["P_loss_rest_W"] / flat["P_loss_rest_W"] for k, r in by.items()
            if r["figure"] == "hover" and k != "hover-flatness"}


def plot_comparison(runs: Mapping[str, AnalysedRun], path: Path) -> Path:
    """Side by side: Fig. 2 ``Y`` and Fig. 3 orbit error (top), ``P_loss`` (bottom), per controller."""
    from ..plots import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex="col")
    styles = {_FLAT: ("tab:blue", "-"), _PID: ("tab:red", "-"), _PID_TRACK: ("tab:green", "--"),
              _PID_EARLIER: ("tab:orange", ":")}
    touched = False
    for v in COMPARISON_RUNS:
        if v.key not in runs or v.figure == "hover":
            continue
        d = runs[v.key].result.data
        t = np.asarray(d["time"]) * 1e3
        col = 0 if v.figure == "fig2" else 1
        color, ls = styles[v.controller]
        if v.figure == "fig2":
            y = np.asarray(d["plant.Y"]) * 1e6
            axes[0, 0].plot(t, y, color=color, ls=ls, lw=1, label=v.controller)
        else:
            e = np.hypot(d["plant.Y"] - d["controller.Y_ref"], d["plant.Z"] - d["controller.Z_ref"])
            y = np.maximum(e * 1e6, 1e-3)
            axes[0, 1].semilogy(t, y, color=color, ls=ls, lw=1, label=v.controller)
        axes[1, col].plot(t, d["plant.P_loss"], color=color, ls=ls, lw=1, label=v.controller)
        td = np.asarray(d["plant.touchdown"]) > 0.5 if "plant.touchdown" in d else np.zeros(t.size, bool)
        if td.any():                       # where the shaft first touched a backup bearing
            k = int(np.argmax(td))
            touched = True
            axes[0, col].plot([t[k]], [y[k]], "x", color="k", ms=8, mew=2, zorder=5)
            axes[0, col].annotate(f"touchdown at {t[k]:.1f} ms", (t[k], y[k]), xytext=(6, -12),
                                  textcoords="offset points", fontsize=8)
    ref2 = runs.get("fig2-flatness")
    if ref2 is not None:
        d = ref2.result.data
        axes[0, 0].plot(np.asarray(d["time"]) * 1e3, d["controller.Y_ref"] * 1e6, "k--", lw=0.8, label="Y_ref")
    axes[0, 0].set_ylabel("Y in µm")
    axes[0, 0].set_title("Fig. 2 transitions")
    axes[0, 1].set_ylabel("radial tracking error in µm")
    axes[0, 1].set_title("Fig. 3 transfer onto the ellipse")
    for ax in axes[1]:
        ax.set_ylabel("P_loss in W")
        ax.set_xlabel("t in ms")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    # one legend above the panels (per-panel legends covered the curves)
    handles, names = axes[0, 0].get_legend_handles_labels()
    if touched:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], ls="", marker="x", color="k", ms=8, mew=2))
        names.append("first contact with a backup bearing")
    fig.legend(handles, names, loc="upper center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _um(x: float) -> str:
    return f"{x * 1e6:.1f}"


def _margin_cell(r: dict[str, Any]) -> str:
    m = r.get("margins")
    if not m:
        return "not measured (`orchestrate margins`)"
    how = ", measured" if str(m[0].get("source", "")).startswith("measured") else ", closed form"
    return " / ".join(f"{x['peak']:.2f}" for x in m) + " (" + "".join(x["zone"] for x in m) + how + ")"


def _pm_cell(r: dict[str, Any]) -> str:
    m = r.get("margins")
    return " / ".join(f"{x['phase_margin_deg']:.0f}" for x in m) if m else "-"


def _section(rows: list[dict[str, Any]], figure: str | None) -> str:
    by = {r["key"]: r for r in rows}
    L = ["## Flatness-based control against a decentralized PID baseline with bias currents (beyond the paper)", "",
         "`ShaftControllerPID` is a decentralized discrete PID per bearing axis around the bias current i0 "
         "(force law linearized at the centre, reference fed forward through the linearized model), the "
         "controller FMU swapped by model name. Each controller runs at its own commissioned settings: "
         "the flatness controller at the paper's, the PID at its defaults (`fig2-pid`, `fig3-pid`): gains "
         "tuned for the smallest peak of the sampled sensitivity per axis with the integral rate "
         "K_I/K_P = 10 rad/s, bias i0 = 0.85 A, the largest at which every radial axis stays in ISO 14839-3 "
         "zone A (docs/design.md section 4.6). Shown with their margins: the PID tuned for tracking within "
         "zone B (the same tuning at i0 = 1.15 A, `fig2-pid-tracking`) and the earlier baseline (pole "
         "placement at i0 = 2.25 A, zone D). Peak S (the largest |S| over "
         "frequency) per axis in the order x / vy / hy / vz / hz with the zones (A < 3, B < 4, C < 5, D above), "
         "and phase margins: for the PID from the "
         "closed-form sampled sensitivity of each run's controller parameters at the run's spin "
         "(`maglev_control.pid_loop`; the measurement through the FMUs gives the same within 1 %), for "
         "the flatness controller measured through its FMUs at hover and the run's spin (`orchestrate "
         "margins`: multisine added to the controller's force demand). Tracking errors from `plant.Y`, "
         "`plant.Z` and the references; losses from the plant output `P_loss`.", ""]
    for fig, title, phases in (("fig2", "Fig. 2 (transitions of Y by 200 um in 5 ms)", ("transitions", "holds")),
                               ("fig3", "Fig. 3 (transfer onto the ellipse, then the orbit)", ("transfer", "orbit"))):
        present = [r for r in rows if r["figure"] == fig]
        if not present:
            continue
        last = phases[-1]
        L.append(f"**{title}**")
        L.append("")
        L.append(f"| controller | status | max error [um] | RMS error [um] | max error, {last} [um] | "
                 f"peak current [A] | P_loss, {phases[0]} [W] | P_loss, {phases[1]} [W] | both coils on | "
                 "peak S x / vy / hy / vz / hz (zones) | phase margin [deg] |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in present:
            L.append(f"| {r['controller']} | {r['status']} | {_um(r['max_error_m'])} | {_um(r['rms_error_m'])} | "
                     f"{_um(r[f'max_error_{last}_m'])} | {r['peak_current_A']:.2f} | "
                     f"{r[f'P_loss_{phases[0]}_W']:.2f} | {r[f'P_loss_{phases[1]}_W']:.2f} | "
                     f"{100 * r['both_on_fraction']:.0f} % | {_margin_cell(r)} | {_pm_cell(r)} |")
        for r in present:
            if r["status"] != "ok":
                L.append("")
                L.append(f"{r['controller']}: {r['status_message']}.")
        w = present[0]["windows"]
        L.append("")
        L.append("Windows: " + "; ".join(
            f"{k} " + ", ".join(f"[{a * 1e3:g}, {b * 1e3:g}) ms" for a, b in v) for k, v in w.items()) + ".")
        L.append("")
    hover = [r for r in rows if r["figure"] == "hover"]
    factors = hover_factors(rows)
    if hover and factors:
        L.append("**Hover at rest** (centre held, mean over 50-100 ms)")
        L.append("")
        L.append("| controller | P_loss [W] | PID / flatness | both coils on | peak S x / vy / hy / vz / hz (zones) |")
        L.append("|---|---|---|---|---|")
        for r in hover:
            f = factors.get(r["key"])
            L.append(f"| {r['controller']} | {r['P_loss_rest_W']:.2f} | {'-' if f is None else f'{f:.1f}x'} | "
                     f"{100 * r['both_on_fraction']:.0f} % | {_margin_cell(r)} |")
        L.append("")
        hf, hp = by.get("hover-flatness"), by.get("hover-pid")
        if hf and hp:
            L.append(f"The paper's \"no bias currents needed\" as a number: holding the shaft at rest, the "
                     f"flatness controller dissipates {hf['P_loss_rest_W']:.2f} W, the PID commissioned for margin "
                     f"{hp['P_loss_rest_W']:.2f} W, {factors['hover-pid']:.1f} times as much.")
            if "hover-pid-tracking" in factors:
                L.append(f"The PID tuned for tracking (zone B) needs {factors['hover-pid-tracking']:.1f} times.")
            if "hover-pid-earlier" in factors:
                L.append(f"At the bias of the earlier baseline the factor is {factors['hover-pid-earlier']:.1f}, "
                         "but that loop has no stability margin to speak of (zone D).")
            L.append("")
    f2 = by.get("fig2-flatness")
    if f2:
        parts = []
        for key, what in (("fig2-pid", "the commissioned PID's"), ("fig2-pid-tracking", "the PID tuned for tracking's"),
                          ("fig2-pid-earlier", "the earlier baseline's")):
            r = by.get(key)
            if r:
                zones = "".join(m["zone"] for m in r["margins"]) if r.get("margins") else "?"
                parts.append(f"{what} {r['max_error_m'] / f2['max_error_m']:.1f} times ({r['status']}, zones "
                             f"{zones}) at {r['P_loss_mean_W'] / f2['P_loss_mean_W']:.1f} times the mean losses")
        if parts:
            L.append("On Fig. 2, largest tracking error against the flatness controller's: " + "; ".join(parts) + ".")
            L.append("")
    if figure:
        L.append(f"![flatness vs PID]({figure})")
        L.append("")
    return "\n".join(L)


def measured_margins(scenario: str, fmu_dir: Path | None, omega: float) -> list[dict[str, Any]]:
    """Margins per bearing axis of ``scenario``'s loop measured through its FMUs at hover and spin
    ``omega`` (:func:`orchestrator.paper.margins.measure_margins`, ISO 14839-3 multisine)."""
    from .margins import measure_margins

    res = measure_margins(scenario, fmu_dir, speeds=(omega,), amplitudes=(2.0,))
    out = []
    for e in res.main():
        mag = np.abs(e.S)
        L = 1.0 / e.S - 1.0
        cross = np.nonzero((np.abs(L[:-1]) >= 1.0) & (np.abs(L[1:]) < 1.0))[0]
        pm = float((np.degrees(np.angle(L[cross[0]])) + 360.0) % 360.0 - 180.0) if len(cross) else float("nan")
        out.append({"pair": e.axis, "peak": float(np.max(mag)), "zone": e.zone, "f_peak_Hz": e.f_peak,
                    "phase_margin_deg": pm, "omega": omega,
                    "source": "measured (orchestrate margins, multisine at the controller's output)"})
    return out


def _is_pid(run: AnalysedRun) -> bool:
    return Path(run.scenario.instance("controller").fmu).stem == "ShaftControllerPID"


def run_pid_comparison(out_dir: Path | str, fmu_dir: Path | str | None = None,
                       variants: tuple[Variant, ...] = COMPARISON_RUNS) -> ComparisonResult:
    """Run the comparison's scenarios into ``<out>/pid-comparison/<key>/``, measure them, draw
    ``<out>/pid-comparison/pid-comparison.png`` and return the Markdown section.

    The margins of the runs of other controllers than the PID (which has its closed form) are
    measured through the FMUs, once per scenario and spin.  A run that fails is reported in the
    section with its status; the others still count.
    """
    out_dir = Path(out_dir)
    folder = out_dir / "pid-comparison"
    fmus = Path(fmu_dir) if fmu_dir else None
    runs: dict[str, AnalysedRun] = {}
    for v in variants:
        log.info("pid comparison: %s", v.key)
        runs[v.key] = run_and_analyse(v.scenario, folder / v.key, fmus, dict(v.overrides))
    measured: dict[str, list[dict[str, Any]] | None] = {}
    cache: dict[tuple[str, float], list[dict[str, Any]] | None] = {}
    for v in variants:
        run = runs[v.key]
        if _is_pid(run):
            continue
        omega = float(run.scenario.instance("plant").parameters.get("omega_0", 0.0))
        if (v.scenario, omega) not in cache:
            log.info("pid comparison: margins of %s at %g rad/s", v.scenario, omega)
            try:
                cache[(v.scenario, omega)] = measured_margins(v.scenario, fmus, omega)
            except Exception as exc:  # noqa: BLE001 - the comparison stands without the margins: say so
                log.warning("pid comparison: margins of %s not measured: %s", v.scenario, exc)
                cache[(v.scenario, omega)] = None
        measured[v.key] = cache[(v.scenario, omega)]
    return _compare(runs, variants, out_dir, measured)


def pid_comparison_from_saved(out_dir: Path | str, fmu_dir: Path | str | None = None,
                              variants: tuple[Variant, ...] = COMPARISON_RUNS) -> ComparisonResult:
    """:func:`run_pid_comparison` from the runs it saved in ``<out>/pid-comparison/<key>/``
    (``orchestrate report``; nothing simulated, :func:`orchestrator.paper.analysis.load_saved_run`;
    measured margins from the saved ``pid-comparison.json``).

    Raises
    ------
    ValueError
        If a variant's saved run is missing.
    """
    out_dir = Path(out_dir)
    runs: dict[str, AnalysedRun] = {}
    for v in variants:
        found = sorted((out_dir / "pid-comparison" / v.key).glob("*/*.provenance.json"))
        if len(found) != 1:
            raise ValueError(f"{out_dir / 'pid-comparison' / v.key}: no saved run of the PID comparison")
        runs[v.key] = load_saved_run(found[0].parent, fmu_dir)
    saved = out_dir / "pid-comparison" / "pid-comparison.json"
    measured: dict[str, list[dict[str, Any]] | None] = {}
    if saved.is_file():
        for r in json.loads(saved.read_text()):
            if r.get("margins") and str(r["margins"][0].get("source", "")).startswith("measured"):
                measured[r["key"]] = r["margins"]
    return _compare(runs, variants, out_dir, measured)


def _compare(runs: Mapping[str, AnalysedRun], variants: tuple[Variant, ...], out_dir: Path,
             measured: Mapping[str, list[dict[str, Any]] | None] | None = None) -> ComparisonResult:
    """Measure the runs, write the JSON and the figure, build the section."""
    folder = out_dir / "pid-comparison"
    rows = [measure(v, runs[v.key]) for v in variants]
    for r in rows:
        if r["margins"] is None and measured and measured.get(r["key"]):
            r["margins"] = measured[r["key"]]
    (folder / "pid-comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
    fig = plot_comparison(runs, folder / "pid-comparison.png")
    return ComparisonResult(rows, fig, _section(rows, str(fig.relative_to(out_dir))))
