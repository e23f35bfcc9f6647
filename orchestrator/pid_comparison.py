"""Flatness-based control against the industry's PID around a bias current, for ``orchestrate paper``.

The paper claims that its controller needs no bias currents, hence has lower losses, and that
it tracks fast transitions better.  This module measures both on the same plant and the same
trajectories: Fig. 2 (``fig2-mean`` against ``fig2-pid``) and Fig. 3 (``fig3-mean`` against
``fig3-pid``), the PID scenarios being the flatness ones with the controller FMU swapped by
model name (``ShaftControllerPID``, :mod:`maglev_control.pid`), plus the plain PID without
reference feedforward and both controllers holding the centre at rest.  Every number of the
section is computed here from the recorded columns:

* tracking error: largest ``|Y - Y_ref|`` (Fig. 2) or radial ``|(Y, Z) - (Y_ref, Z_ref)|``
  (Fig. 3), over the whole run and over the last phase;
* peak coil current: largest of the ten recorded currents;
* Joule losses ``P_loss`` (the plant output ``sum R_c i_c^2``), mean over the phases, whose
  windows come from the scenario's trajectory: for Fig. 2 the transitions are the moves'
  ``[start, start + duration)`` and the holds everything else; for Fig. 3 the transfer is
  ``[0, t_star)`` and the orbit ``[t_star, stop)``;
* hover losses at rest: mean ``P_loss`` over the last half of a 0.1 s run holding the centre
  (trajectory ``{}``, shaft started at the centre).
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .analysis import AnalysedRun, load_saved_run, run_and_analyse

__all__ = ["COMPARISON_RUNS", "ComparisonResult", "Variant", "measure", "phase_windows",
           "plot_comparison", "pid_comparison_from_saved", "run_pid_comparison"]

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
_PLAIN = (("controller.feedforward", "false"),)
_FLAT = "flatness (mean-value)"
_PID = "PID + feedforward"
_PID_PLAIN = "PID, no feedforward"

#: The runs of the comparison, in table order.
COMPARISON_RUNS: tuple[Variant, ...] = (
    Variant("fig2-flatness", "fig2", _FLAT, "fig2-mean"),
    Variant("fig2-pid", "fig2", _PID, "fig2-pid"),
    Variant("fig2-pid-plain", "fig2", _PID_PLAIN, "fig2-pid", _PLAIN),
    Variant("fig3-flatness", "fig3", _FLAT, "fig3-mean"),
    Variant("fig3-pid", "fig3", _PID, "fig3-pid"),
    Variant("fig3-pid-plain", "fig3", _PID_PLAIN, "fig3-pid", _PLAIN),
    Variant("hover-flatness", "hover", _FLAT, "fig2-mean", _HOVER),
    Variant("hover-pid", "hover", _PID, "fig2-pid", _HOVER),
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
    return row


def plot_comparison(runs: Mapping[str, AnalysedRun], path: Path) -> Path:
    """Side by side: Fig. 2 ``Y`` and Fig. 3 orbit error (top), ``P_loss`` (bottom), per controller."""
    from .plots import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex="col")
    styles = {_FLAT: ("tab:blue", "-"), _PID: ("tab:red", "-"), _PID_PLAIN: ("tab:orange", ":")}
    for v in COMPARISON_RUNS:
        if v.key not in runs or v.figure == "hover":
            continue
        d = runs[v.key].result.data
        t = np.asarray(d["time"]) * 1e3
        col = 0 if v.figure == "fig2" else 1
        color, ls = styles[v.controller]
        if v.figure == "fig2":
            axes[0, 0].plot(t, d["plant.Y"] * 1e6, color=color, ls=ls, lw=1, label=v.controller)
        else:
            e = np.hypot(d["plant.Y"] - d["controller.Y_ref"], d["plant.Z"] - d["controller.Z_ref"])
            axes[0, 1].semilogy(t, np.maximum(e * 1e6, 1e-3), color=color, ls=ls, lw=1, label=v.controller)
        axes[1, col].plot(t, d["plant.P_loss"], color=color, ls=ls, lw=1, label=v.controller)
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
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _um(x: float) -> str:
    return f"{x * 1e6:.1f}"


def _section(rows: list[dict[str, Any]], figure: str | None) -> str:
    by = {r["key"]: r for r in rows}
    L = ["## Flatness-based control against a PID with bias currents (beyond the paper)", "",
         "The industry's baseline, `ShaftControllerPID` (decentralized discrete PID per bearing axis "
         "around the bias current i0, force law linearized at the centre, gains by pole placement "
         "on the sampled loop with its one period of delay), runs the same scenarios as the flatness "
         "controller with the controller FMU swapped by model name (`fig2-pid`, `fig3-pid`; "
         "defaults i0 = 2.25 A, reference feedforward on). Tracking errors from `plant.Y`, `plant.Z` "
         "and the references; losses from the plant output `P_loss`.", ""]
    for fig, title, phases in (("fig2", "Fig. 2 (transitions of Y by 200 um in 5 ms)", ("transitions", "holds")),
                               ("fig3", "Fig. 3 (transfer onto the ellipse, then the orbit)", ("transfer", "orbit"))):
        present = [r for r in rows if r["figure"] == fig]
        if not present:
            continue
        last = phases[-1]
        L.append(f"**{title}**")
        L.append("")
        L.append(f"| controller | status | max error [um] | RMS error [um] | max error, {last} [um] | "
                 f"peak current [A] | P_loss, {phases[0]} [W] | P_loss, {phases[1]} [W] | both coils on |")
        L.append("|---|---|---|---|---|---|---|---|---|")
        for r in present:
            L.append(f"| {r['controller']} | {r['status']} | {_um(r['max_error_m'])} | {_um(r['rms_error_m'])} | "
                     f"{_um(r[f'max_error_{last}_m'])} | {r['peak_current_A']:.2f} | "
                     f"{r[f'P_loss_{phases[0]}_W']:.2f} | {r[f'P_loss_{phases[1]}_W']:.2f} | "
                     f"{100 * r['both_on_fraction']:.0f} % |")
        for r in present:
            if r["status"] != "ok":
                L.append("")
                L.append(f"{r['controller']}: {r['status_message']}.")
        w = present[0]["windows"]
        L.append("")
        L.append("Windows: " + "; ".join(
            f"{k} " + ", ".join(f"[{a * 1e3:g}, {b * 1e3:g}) ms" for a, b in v) for k, v in w.items()) + ".")
        L.append("")
    hf, hp = by.get("hover-flatness"), by.get("hover-pid")
    if hf and hp:
        ratio = hp["P_loss_rest_W"] / hf["P_loss_rest_W"]
        L.append(f"**Hover at rest** (centre held, 50-100 ms): flatness controller {hf['P_loss_rest_W']:.2f} W "
                 f"(one coil per pair, {100 * hf['both_on_fraction']:.0f} % of the pairs with both coils on), "
                 f"PID {hp['P_loss_rest_W']:.2f} W ({100 * hp['both_on_fraction']:.0f} %): the bias currents "
                 f"cost {ratio:.1f} times the losses. This is the paper's \"no bias currents needed\" as a number.")
        L.append("")
    f2, p2 = by.get("fig2-flatness"), by.get("fig2-pid")
    if f2 and p2:
        L.append(f"On Fig. 2 the PID's largest tracking error is {p2['max_error_m'] / f2['max_error_m']:.1f} times "
                 f"the flatness controller's, at {p2['P_loss_mean_W'] / f2['P_loss_mean_W']:.1f} times the mean "
                 "losses. The delayed PID cannot be placed at s0 = 500 rad/s at Ta = 1 ms (the rates it "
                 "gets per loop are logged by the FMU; docs/design.md section 4.6); without feedforward it "
                 "follows the transitions through its "
                 "integrators only.")
        L.append("")
    if figure:
        L.append(f"![flatness vs PID]({figure})")
        L.append("")
    return "\n".join(L)


def run_pid_comparison(out_dir: Path | str, fmu_dir: Path | str | None = None,
                       variants: tuple[Variant, ...] = COMPARISON_RUNS) -> ComparisonResult:
    """Run the comparison's scenarios into ``<out>/pid-comparison/<key>/``, measure them, draw
    ``<out>/pid-comparison/pid-comparison.png`` and return the Markdown section.

    A run that fails is reported in the section with its status; the others still count.
    """
    out_dir = Path(out_dir)
    folder = out_dir / "pid-comparison"
    runs: dict[str, AnalysedRun] = {}
    for v in variants:
        log.info("pid comparison: %s", v.key)
        runs[v.key] = run_and_analyse(v.scenario, folder / v.key, Path(fmu_dir) if fmu_dir else None,
                                      dict(v.overrides))
    return _compare(runs, variants, out_dir)


def pid_comparison_from_saved(out_dir: Path | str, fmu_dir: Path | str | None = None,
                              variants: tuple[Variant, ...] = COMPARISON_RUNS) -> ComparisonResult:
    """:func:`run_pid_comparison` from the runs it saved in ``<out>/pid-comparison/<key>/``
    (``orchestrate report``; nothing simulated, :func:`orchestrator.analysis.load_saved_run`).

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
    return _compare(runs, variants, out_dir)


def _compare(runs: Mapping[str, AnalysedRun], variants: tuple[Variant, ...], out_dir: Path) -> ComparisonResult:
    """Measure the runs, write the JSON and the figure, build the section."""
    folder = out_dir / "pid-comparison"
    rows = [measure(v, runs[v.key]) for v in variants]
    (folder / "pid-comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
    fig = plot_comparison(runs, folder / "pid-comparison.png")
    return ComparisonResult(rows, fig, _section(rows, str(fig.relative_to(out_dir))))
