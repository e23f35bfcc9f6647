"""Two parameter studies beyond the paper, for the ``orchestrate paper`` report.

* **Sampling period** (built-in sweep ``ta-discretization``): tracking error vs ``Ta`` from
  0.25 ms to 2 ms, mean-value vs quasi-continuous discretization, at fixed error-dynamics
  poles (``s0 = 500 rad/s``) and observer poles; shows where quasi-continuous breaks down.
* **Model mismatch** (built-in sweep ``model-mismatch``): steady error and peak current when
  the controller's model mass ``m`` and force constants ``k`` (all ten scaled by one factor)
  are off by up to +-30 %, with and without feedback of the disturbance estimates ``beta``.

Both run as sweeps (:mod:`orchestrator.sweep`) on the local process pool, into resumable
tables ``<out>/studies/<sweep>/<sweep>.csv``; :func:`run_studies` draws the PNG figures and
returns the report's Markdown section.  Every number and every "breaks down" / "fails"
statement of the section is computed from the tables.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..plots import pyplot as _plt
from ..sweep import SweepResult, load_sweep, run_sweep
from .clearance import clearance_warnings

__all__ = ["STUDY_SWEEPS", "StudyResults", "run_studies", "ta_section", "mismatch_section",
           "plot_ta_study", "plot_mismatch_study", "BREAKDOWN_FRACTION"]

log = logging.getLogger(__name__)

#: The built-in sweeps of the studies, in report order.
STUDY_SWEEPS: tuple[str, ...] = ("ta-discretization", "model-mismatch")

#: Quasi-continuous "breaks down" at the first Ta where its run fails, touches down or its
#: largest tracking error exceeds this fraction of the set-point step.
BREAKDOWN_FRACTION = 0.5

_STEP_M = 100e-6            # set-point steps of the study-step base scenario [m]
_ERR = "tracking_Y.all.max_abs_error_m"
_RMS = "tracking_Y.all.rms_error_m"
_HOLD = "tracking_Y.hold.max_abs_error_m"
_PEAK = "coils.all.peak_current_max_A"
_DISC = "controller.discretization"
_BETA = "controller.beta_feedback"
_LABEL = {0: "mean-value", 1: "quasi-continuous"}


@dataclass
class StudyResults:
    """The sweeps' results and the report section."""

    sweeps: dict[str, SweepResult]
    figures: dict[str, Path]
    section: str


def _ok(row: Mapping[str, Any]) -> bool:
    return row.get("status") == "ok" and not (row.get("touchdown") or 0) > 0


def _num(row: Mapping[str, Any], key: str) -> float:
    v = row.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _um(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    return "< 0.001" if abs(x) < 1e-9 else f"{x * 1e6:.3g}"


def _status(row: Mapping[str, Any]) -> str:
    """The row's status (:mod:`orchestrator.status`); ``touchdown`` also for a table of runs
    from before the status was judged (status ok, summary column touchdown > 0)."""
    status = str(row.get("status") or "unknown")
    if status == "ok" and (row.get("touchdown") or 0) > 0:
        return "touchdown"
    return status


def _status_note(row: Mapping[str, Any]) -> str:
    """:func:`_status`, with the short error of a failed or crashed run."""
    status = _status(row)
    if status in ("failed", "crashed"):
        err = str(row.get("error") or "")
        short = err.split(": ")[-1][:60] if err else ""
        return status + (f" ({short})" if short else "")
    return status


def _status_counts(rows: Sequence[Mapping[str, Any]]) -> str:
    """``"7 touchdown, 1 failed"`` for the rows that are not ok (``"0"`` if none)."""
    from ..status import count_statuses

    counts = count_statuses(_status(r) for r in rows if not _ok(r))
    return ", ".join(f"{n} {s}" for s, n in counts.items()) or "0"


# ----------------------------------------------------------------------------- sampling period
def _ta_series(rows: Sequence[Mapping[str, Any]]) -> dict[int, list[Mapping[str, Any]]]:
    series: dict[int, list[Mapping[str, Any]]] = {0: [], 1: []}
    for r in rows:
        series.setdefault(int(r[_DISC]), []).append(r)
    for s in series.values():
        s.sort(key=lambda r: float(r["Ta"]))
    return series


def breakdown_ta(rows: Sequence[Mapping[str, Any]], disc: int = 1) -> float | None:
    """First ``Ta`` [s] at which discretization ``disc`` breaks down (see :data:`BREAKDOWN_FRACTION`)."""
    for r in _ta_series(rows).get(disc, []):
        if not _ok(r) or not _num(r, _ERR) <= BREAKDOWN_FRACTION * _STEP_M:
            return float(r["Ta"])
    return None


def plot_ta_study(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Max and RMS tracking error [um] and peak coil current [A] vs Ta [ms], per discretization."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for disc, series in _ta_series(rows).items():
        if not series:
            continue
        color = "tab:blue" if disc == 0 else "tab:orange"
        ta = np.array([float(r["Ta"]) for r in series]) * 1e3
        ok = np.array([_ok(r) for r in series])
        err = np.array([_num(r, _ERR) for r in series]) * 1e6
        rms = np.array([_num(r, _RMS) for r in series]) * 1e6
        peak = np.array([_num(r, _PEAK) for r in series])
        a1.semilogy(ta[ok], err[ok], "o-", color=color, label=f"{_LABEL.get(disc, disc)}: max")
        a1.semilogy(ta[ok], rms[ok], "s--", color=color, ms=4, alpha=0.7, label=f"{_LABEL.get(disc, disc)}: RMS")
        a2.plot(ta[ok], peak[ok], "o-", color=color, label=_LABEL.get(disc, disc))
        for t, r in zip(ta[~ok], [r for r, good in zip(series, ok, strict=True) if not good], strict=True):
            for ax in (a1, a2):
                ax.axvline(t, color=color, ls=":", lw=1.2)
            a1.annotate(_status(r), (t, 0.98), xycoords=("data", "axes fraction"), rotation=90,
                        va="top", ha="right", color=color, fontsize=8)
    a1.axhline(BREAKDOWN_FRACTION * _STEP_M * 1e6, color="0.4", lw=0.8, ls="--",
               label=f"break-down level ({BREAKDOWN_FRACTION:.0%} of the step)")
    a1.set_ylabel(r"abs($Y - Y_{ref}$) in µm")
    a1.set_title("Tracking error vs sampling period (s0 = 500 rad/s fixed)")
    a1.grid(alpha=0.3, which="both")
    a1.legend(fontsize=8)
    a2.set_ylabel("peak coil current in A")
    a2.set_xlabel(r"sampling period $T_a$ in ms")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def ta_section(rows: Sequence[Mapping[str, Any]], figure: str) -> list[str]:
    """Markdown lines of the sampling-period study."""
    series = _ta_series(rows)
    by_ta: dict[float, dict[int, Mapping[str, Any]]] = {}
    for disc, s in series.items():
        for r in s:
            by_ta.setdefault(float(r["Ta"]), {})[disc] = r
    out = ["### Tracking error vs sampling period", "",
           f"![Ta study]({figure})", "",
           "Base scenario `study-step` up to 60 ms (Y: 0 -> +100 -> -100 -> 0 um, 5 ms moves); "
           "error-dynamics double pole s0 = 500 rad/s and observer poles s_obs = 1250 rad/s fixed "
           "while Ta varies; the reference is the same (its times are in seconds).  Sweep "
           "`ta-discretization`.", "",
           "| Ta [ms] | s0 Ta | mean-value max error [um] | RMS [um] | peak current [A] | "
           "quasi-continuous max error [um] | RMS [um] | peak current [A] | quasi-continuous run |",
           "|---|---|---|---|---|---|---|---|---|"]
    for ta in sorted(by_ta):
        mv, qc = by_ta[ta].get(0, {}), by_ta[ta].get(1, {})
        cells = [f"{ta * 1e3:.3g}", f"{500.0 * ta:.3g}"]
        for r in (mv, qc):
            cells += [_um(_num(r, _ERR)), _um(_num(r, _RMS)),
                      "n/a" if not math.isfinite(_num(r, _PEAK)) else f"{_num(r, _PEAK):.2f}"]
        cells.append(_status_note(qc) if qc else "n/a")
        out.append("| " + " | ".join(cells) + " |")
    out.append("")
    qb, mb = breakdown_ta(rows, 1), breakdown_ta(rows, 0)
    crit = (f"its run fails or touches down, or its largest tracking error exceeds "
            f"{BREAKDOWN_FRACTION:.0%} of the {_STEP_M * 1e6:.0f} um step (threshold T8, ours; the "
            "paper has no such study)")
    if qb is None:
        out.append(f"- Quasi-continuous discretization does not break down on this grid ({crit}).")
    else:
        prev = [t for t in sorted(by_ta) if t < qb]
        last_good = f"; at {prev[-1] * 1e3:.3g} ms it still holds" if prev else ""
        out.append(f"- **Quasi-continuous breaks down at Ta = {qb * 1e3:.3g} ms** (s0 Ta = "
                   f"{500.0 * qb:.2f}): from there on {crit}{last_good}.  Its one-period "
                   "computation delay with a zero-order hold acts like a delay of about 1.5 Ta in "
                   "a loop tuned for continuous time, so at fixed s0 the damping collapses as "
                   "s0 Ta grows.")
    if mb is None:
        out.append("- Mean-value discretization does not break down on this grid by the same "
                   "criterion: its error grows with Ta, but it neither fails nor exceeds the level.")
    else:
        out.append(f"- Mean-value discretization breaks down at Ta = {mb * 1e3:.3g} ms by the same criterion.")
    ratios = [_num(by_ta[t].get(1, {}), _ERR) / _num(by_ta[t].get(0, {}), _ERR) for t in sorted(by_ta)
              if _ok(by_ta[t].get(0, {})) and _ok(by_ta[t].get(1, {}))]
    if ratios:
        out.append(f"- Where both run, quasi-continuous has {min(ratios):.1f} to {max(ratios):.1f} "
                   "times the largest tracking error of mean-value discretization.")
    out.append("")
    return out


# ----------------------------------------------------------------------------- model mismatch
def _grid(rows: Sequence[Mapping[str, Any]], beta: bool, key: str
          ) -> tuple[list[float], list[float], np.ndarray, np.ndarray]:
    sel = [r for r in rows if bool(r[_BETA]) is beta]
    ms = sorted({float(r["m_factor"]) for r in sel})
    ks = sorted({float(r["k_factor"]) for r in sel})
    val = np.full((len(ms), len(ks)), np.nan)
    bad = np.full((len(ms), len(ks)), "", dtype=object)   # the status of a run that is not ok
    for r in sel:
        i, j = ms.index(float(r["m_factor"])), ks.index(float(r["k_factor"]))
        if _ok(r):
            val[i, j] = _num(r, key)
        else:
            bad[i, j] = _status(r)
    return ms, ks, val, bad


def plot_mismatch_study(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Heat maps of the steady error [um] and the peak current [A] over the model factors."""
    from matplotlib.colors import LogNorm

    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 8.5))
    err_all = [_num(r, _HOLD) for r in rows if _ok(r)]
    err_all = [e for e in err_all if math.isfinite(e) and e > 0]
    lo = 1e-3                                        # 1 nm: below it the loop has settled
    hi = max(err_all, default=1e-6) * 1e6
    peaks = [_num(r, _PEAK) for r in rows if _ok(r)]
    for col, beta in enumerate((True, False)):
        for row_i, (key, scale, label, norm) in enumerate((
                (_HOLD, 1e6, "steady max |Y - Y_ref|, 100-120 ms [µm]",
                 LogNorm(vmin=lo, vmax=max(hi, lo * 10))),
                (_PEAK, 1.0, "peak coil current [A]", None))):
            ax = axes[row_i, col]
            ms, ks, val, bad = _grid(rows, beta, key)
            if not ms:
                ax.set_visible(False)
                continue
            kw: dict[str, Any] = {"norm": norm} if norm is not None else {
                "vmin": min(peaks, default=0.0), "vmax": max(peaks, default=1.0)}
            im = ax.imshow(val * scale, origin="lower", cmap="viridis", aspect="auto", **kw)
            for i in range(len(ms)):
                for j in range(len(ks)):
                    if bad[i, j]:
                        # the status on two lines if long ("touch-\ndown"): it fits a cell
                        label = str(bad[i, j])
                        label = f"{label[:5]}-\n{label[5:]}" if len(label) > 7 else label
                        ax.text(j, i, label, ha="center", va="center", color="red", fontsize=7,
                                linespacing=0.9)
                    elif math.isfinite(val[i, j]):
                        text = _um(val[i, j]) if key == _HOLD else f"{val[i, j]:.2g}"
                        ax.text(j, i, text, ha="center", va="center", color="white", fontsize=7)
            ax.set_xticks(range(len(ks)), [f"{k:.2f}" for k in ks])
            ax.set_yticks(range(len(ms)), [f"{m:.2f}" for m in ms])
            ax.set_xlabel(r"controller model $\hat k / k$ (all ten coils) [-]")
            ax.set_ylabel(r"controller model $\hat m / m$ [-]")
            ax.set_title(f"beta feedback {'on' if beta else 'off'}", fontsize=10)
            fig.colorbar(im, ax=ax, label=label)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _gain(r: Mapping[str, Any]) -> float:
    """Loop gain of the radial translation: true / commanded acceleration = (m^/m) / (k^/k)."""
    return float(r["m_factor"]) / float(r["k_factor"])


def mismatch_section(rows: Sequence[Mapping[str, Any]], figure: str) -> list[str]:
    """Markdown lines of the model-mismatch study."""
    out = ["### Sensitivity to controller-model mismatch in m and k", "",
           f"![mismatch study]({figure})", "",
           "Base scenario `study-step` at Ta = 1 ms, mean-value discretization; the controller's "
           "model mass m^ and all ten force constants k^ are scaled by factors 0.7 ... 1.3 while the "
           "plant keeps the defaults.  For the radial translation the commanded acceleration is "
           "realized with the gain (m^/m)/(k^/k), so equal factors reproduce the nominal loop.  "
           "Steady error: max abs(Y - Y_ref) over 100-120 ms (the hold after the last move).  Sweep "
           "`model-mismatch`.", ""]
    out += ["| beta feedback | runs | not ok (by status) | steady error, nominal [um] "
            "| largest steady error of the runs that hold [um] | at (m^/m, k^/k) | largest peak current [A] "
            "| loop gains that fail |",
            "|---|---|---|---|---|---|---|---|"]
    stats: dict[bool, dict[str, Any]] = {}
    for beta in (True, False):
        sel = [r for r in rows if bool(r[_BETA]) is beta]
        if not sel:
            continue
        good = [r for r in sel if _ok(r) and math.isfinite(_num(r, _HOLD))]
        bad = [r for r in sel if not _ok(r)]
        nominal = [r for r in good if float(r["m_factor"]) == 1.0 and float(r["k_factor"]) == 1.0]
        worst = max(good, key=lambda r: _num(r, _HOLD), default=None)
        peak = max((_num(r, _PEAK) for r in good), default=math.nan)
        fail_gains = sorted({round(_gain(r), 2) for r in bad})
        stats[beta] = {"good": good, "bad": bad, "worst": worst}
        out.append(
            f"| {'on' if beta else 'off'} | {len(sel)} | {_status_counts(sel)} | "
            f"{_um(_num(nominal[0], _HOLD)) if nominal else 'n/a'} | "
            f"{_um(_num(worst, _HOLD)) if worst else 'n/a'} | "
            f"{'(%.2f, %.2f)' % (float(worst['m_factor']), float(worst['k_factor'])) if worst else 'n/a'} | "
            f"{peak:.2f} | {', '.join(f'{g:.2f}' for g in fail_gains) or 'none'} |")
    out.append("")
    if True in stats and False in stats:
        on, off = stats[True], stats[False]
        settled_on = [r for r in on["good"] if _num(r, _HOLD) < 1e-6]
        ringing = sorted({round(_gain(r), 2) for r in on["good"] if _num(r, _HOLD) >= 1e-6})
        off_mis = [r for r in off["good"] if abs(_gain(r) - 1.0) > 1e-9]
        off_offset = [r for r in off_mis if _num(r, _HOLD) >= 1e-6]
        out.append(
            f"- Without beta feedback {len(off_offset)} of the {len(off_mis)} runs that hold with a loop "
            "gain other than 1 keep a steady offset above 1 um (gravity is compensated with the "
            f"wrong gain), up to {_um(_num(off['worst'], _HOLD)) if off['worst'] else 'n/a'} um.  "
            f"With beta feedback {len(settled_on)} of the {len(on['good'])} runs that hold settle "
            "below 1 um: the disturbance estimate absorbs the mismatch"
            + (f"; the others (gains {', '.join(f'{g:.2f}' for g in ringing)}) still ring at 120 ms."
               if ringing else "."))
        gains_on = sorted({round(_gain(r), 2) for r in on["bad"]})
        gains_off = sorted({round(_gain(r), 2) for r in off["bad"]})
        out.append(
            f"- Beta feedback costs robustness: {len(on['bad'])} of {len(on['bad']) + len(on['good'])} "
            f"runs fail or touch down with it (loop gains (m^/m)/(k^/k) = "
            f"{', '.join(f'{g:.2f}' for g in gains_on) or 'none'}), {len(off['bad'])} of "
            f"{len(off['bad']) + len(off['good'])} without (gains "
            f"{', '.join(f'{g:.2f}' for g in gains_off) or 'none'}).  The estimate integrates the "
            "model error and adds a slow, weakly damped mode: the runs ring where the gain is far "
            "from 1, and fail where a heavier model and a weaker k compound.")
        peak_on = max((_num(r, _PEAK) for r in on["good"]), default=math.nan)
        peak_off = max((_num(r, _PEAK) for r in off["good"]), default=math.nan)
        nominal_peak = [_num(r, _PEAK) for r in on["good"]
                        if float(r["m_factor"]) == 1.0 and float(r["k_factor"]) == 1.0]
        if nominal_peak:
            out.append(f"- Peak coil current: {nominal_peak[0]:.2f} A nominal, up to {peak_on:.2f} A "
                       f"with and {peak_off:.2f} A without beta feedback among the runs that hold "
                       "(gains above 1 make the transitions ring and draw more current).")
    out.append("")
    return out


# ----------------------------------------------------------------------------- running
def run_studies(out_dir: Path | str, fmu_dir: Path | str | None = None, *,
                workers: int | None = None, progress: bool = True,
                log_level: int | None = None,
                overrides: Mapping[str, Mapping[str, Any]] | None = None) -> StudyResults:
    """Run both study sweeps (resumable), draw the figures, build the Markdown section.

    Parameters
    ----------
    out_dir : Path or str
        The report folder: tables in ``<out>/studies/<sweep>/``, figures ``<out>/studies/*.png``.
    fmu_dir : Path or str, optional
        Folder of the FMUs.
    workers : int, optional
        Local worker processes (default: the CPUs).
    progress : bool
        tqdm progress bars.
    log_level : int, optional
        Logging level of the worker processes (see :func:`orchestrator.sweep.run_sweep`).
    overrides : mapping, optional
        Per sweep name, top-level tables replaced in the sweep file (e.g. a coarser ``grid``),
        passed to :func:`orchestrator.sweep.load_sweep`.

    Returns
    -------
    StudyResults
    """
    out_dir = Path(out_dir)
    folder = out_dir / "studies"
    results: dict[str, SweepResult] = {}
    for name in STUDY_SWEEPS:
        sw = load_sweep(name, fmu_dir, (overrides or {}).get(name))
        log.info("study %s: %d runs", name, len(sw.points))
        results[name] = run_sweep(sw, folder, workers=workers, progress=progress, log_level=log_level,
                                  checks=(clearance_warnings,))
    figures = {
        "ta-discretization": plot_ta_study(results["ta-discretization"].rows, folder / "ta-discretization.png"),
        "model-mismatch": plot_mismatch_study(results["model-mismatch"].rows, folder / "model-mismatch.png"),
    }
    lines = ["## Parameter studies (beyond the paper)", "",
             "Run with `orchestrate sweep` on the local process pool; the tables (one row per run: "
             "parameters, metrics, status) are "
             + ", ".join(f"[{r.table.name}]({r.table.relative_to(out_dir)})" for r in results.values())
             + f"; {sum(r.ran for r in results.values())} runs now, "
               f"{sum(r.skipped for r in results.values())} taken from earlier runs, in "
               f"{sum(r.wall_time for r in results.values()):.1f} s.", ""]
    lines += ta_section(results["ta-discretization"].rows,
                        str(figures["ta-discretization"].relative_to(out_dir)))
    lines += mismatch_section(results["model-mismatch"].rows,
                              str(figures["model-mismatch"].relative_to(out_dir)))
    return StudyResults(results, figures, "\n".join(lines).rstrip() + "\n")
