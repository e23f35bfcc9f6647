"""Unbalance study for the ``orchestrate paper`` report: synchronous disturbance estimation
(docs/design.md section 4.7) in its two modes, beyond the paper.

Each group is one built-in scenario run in variants by ``--set`` overrides: balanced
(``plant.unbalance_e = 0``, ``controller.harmonic = 0``), unbalanced without the extension
(``harmonic = 0``), compensation (``harmonic = 1``) and force-free rotation (``harmonic = 2``).
Measured per run, from the recorded columns only:

* the steady orbit error of the scenario's ``[metrics.orbit]`` (v-plane sensors against the
  reference) and its ratio to the balanced run;
* the peak coil current;
* the bearing force on the shaft, ``F = F_vy + F_hy + j (F_vz + F_hz)`` by the force law (2)
  from the recorded coil currents and the plant's true positions
  (:func:`bearing_force`), its synchronous component (:func:`synchronous_component`,
  demodulated with the plant's angle ``phi`` over whole revolutions of the steady part) and its
  spectrum (:func:`force_spectrum`).  Of the synchronous component the part due to the unbalance
  is the difference to the balanced run (the orbit of (9) is itself synchronous in the Fig. 3
  scenarios).

:func:`unbalance_section` runs the groups, draws the orbit and spectrum figures and returns
the report's Markdown section.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maglev_shaft.arrays import Array, CArray

from .analysis import AnalysedRun, load_saved_run, run_and_analyse

__all__ = ["UNBALANCE_GROUPS", "UnbalanceGroup", "bearing_force", "force_spectrum", "orbit_whirl_parts",
           "run_unbalance_study", "BACKWARD_BOUND", "RUNOUT_BOUND", "TWO_SIDED_BOUND",
           "unbalance_from_saved",
           "unbalance_force_range",
           "synchronous_component", "unbalance_section", "RATIO_BOUND"]

log = logging.getLogger(__name__)


#: the bound checked on every orbit scenario (ours): compensated steady orbit error within this
#: factor of the balanced run's
RATIO_BOUND = 1.3

#: the two-sided estimate with the pre-compensations of the mean-value law (docs/design.md section 4.7)
_TWO_SIDED = {"controller.harmonic_backward": "1"}
_NO_RUNOUT = {f"plant.runout1_{s}": "0" for s in ("Y_mv", "Y_mh", "Z_mv", "Z_mh")}
_VARIANTS: dict[str, dict[str, str]] = {
    "balanced": {"plant.unbalance_e": "0", "controller.harmonic": "0"},
    "unbalanced": {"controller.harmonic": "0"},
    "compensation": {"controller.harmonic": "1"},
    "force-free": {"controller.harmonic": "2"},
    "two-sided": {"controller.harmonic": "1", **_TWO_SIDED},
    "two-sided + sinc2": {"controller.harmonic": "1", **_TWO_SIDED, "controller.sync_precomp": "1"},
    "two-sided + sampled": {"controller.harmonic": "1", **_TWO_SIDED, "controller.sync_precomp": "2"},
    "two-sided + sampled + force mean": {"controller.harmonic": "1", **_TWO_SIDED, "controller.sync_precomp": "2",
                                         "controller.force_mean": "1"},
    "balanced + sampled + force mean": {"plant.unbalance_e": "0", "controller.harmonic": "0",
                                        "controller.sync_precomp": "2", "controller.force_mean": "1"},
    "force-free, no runout": {"controller.harmonic": "2", **_NO_RUNOUT},
    "force-free two-sided": {"controller.harmonic": "2", **_TWO_SIDED},
    "force-free two-sided, no runout": {"controller.harmonic": "2", **_TWO_SIDED, **_NO_RUNOUT},
    "compensation, no runout": {"controller.harmonic": "1", **_NO_RUNOUT},
}
#: runout variants and the variant without runout each is compared with
_RUNOUT_PAIRS = (("force-free", "force-free, no runout"), ("force-free two-sided", "force-free two-sided, no runout"),
                 ("compensation", "compensation, no runout"))
#: the bounds on the two-sided estimate (ours): steady orbit error and its backward synchronous part
#: [m], and the change of the force-free synchronous bearing force by the runout (share of m e omega^2)
TWO_SIDED_BOUND = 5e-6
BACKWARD_BOUND = 0.5e-6
RUNOUT_BOUND = 0.1
_RADIAL = ("vy", "hy", "vz", "hz")


@dataclass(frozen=True)
class UnbalanceGroup:
    """One scenario of the study and the variants it is run in."""

    scenario: str
    title: str
    variants: tuple[str, ...]
    measure: str          #: "orbit" (compensation judged by the orbit error), "force" or "runout"


UNBALANCE_GROUPS: tuple[UnbalanceGroup, ...] = (
    UnbalanceGroup("unbalance-comp", "Fig. 3 orbit at 500 rad/s, e = 5 um (current control)",
                   ("balanced", "unbalanced", "compensation", "force-free"), "orbit"),
    UnbalanceGroup("unbalance-1000", "Fig. 3 orbit at 1000 rad/s, e = 2.5 um (G2.5)",
                   ("balanced", "unbalanced", "compensation", "force-free", "two-sided", "two-sided + sinc2",
                    "two-sided + sampled", "two-sided + sampled + force mean", "balanced + sampled + force mean"),
                   "orbit"),
    UnbalanceGroup("unbalance-ramp", "Fig. 3 orbit (500 rad/s) while the spin ramps 300 -> 600 rad/s, e = 5 um",
                   ("balanced", "unbalanced", "compensation"), "orbit"),
    UnbalanceGroup("unbalance-voltage", "Fig. 3 orbit at 500 rad/s, e = 5 um, voltage control (Ta = 0.5 ms)",
                   ("balanced", "unbalanced", "compensation"), "orbit"),
    UnbalanceGroup("unbalance-forcefree", "hold the centre at 500 rad/s, e = 5 um",
                   ("balanced", "unbalanced", "compensation", "force-free"), "force"),
    UnbalanceGroup("unbalance-runout", "hold the centre at 500 rad/s, e = 5 um, 2 um 1x runout on every sensor",
                   ("balanced", "force-free", "force-free, no runout", "force-free two-sided",
                    "force-free two-sided, no runout", "compensation", "compensation, no runout"), "runout"),
)


def _currents(data: Mapping[str, Array], coils: Sequence[str]) -> Array:
    """Coil currents [A] as recorded: the controller's outputs (current control) or the
    plant's (voltage control)."""
    cols = []
    for c in coils:
        for name in (f"plant.i_{c}", f"controller.i_{c}"):
            if name in data:
                cols.append(np.asarray(data[name], dtype=float))
                break
        else:
            raise KeyError(f"no recorded current of coil {c} (plant.i_{c} or controller.i_{c})")
    return np.stack(cols, axis=1)


def bearing_force(data: Mapping[str, Array], parameters: Mapping[str, Any] | None = None) -> CArray:
    """Radial bearing force on the shaft ``F_y + j F_z`` [N] at every recorded point.

    The force law (2) at the plant's true air gaps (``plant.X, Y, Z, psi, theta``) with the
    recorded coil currents; summed over both bearing planes (the force at the centre of mass).

    Parameters
    ----------
    data : mapping
        Recorded columns.
    parameters : mapping, optional
        Model parameters of the plant (defaults of docs/design.md section 6 for the others).
    """
    from maglev_shaft import COILS, PARAMETER_SPECS, ShaftModel, ShaftParameters

    names = {s.name for s in PARAMETER_SPECS}
    params = ShaftParameters.from_flat({k: float(v) for k, v in (parameters or {}).items() if k in names})
    model = ShaftModel(params)
    n = len(data["time"])
    q = np.zeros((n, 6))
    for j, ax in enumerate(("X", "Y", "Z", "psi", "theta")):
        q[:, j] = np.asarray(data[f"plant.{ax}"], dtype=float)
    i = _currents(data, COILS)
    pair = model.pair_forces(model.coil_forces(i, model.air_gaps(q)))     # (2); order x, vy, hy, vz, hz
    return (pair[:, 1] + pair[:, 2]) + 1j * (pair[:, 3] + pair[:, 4])


def _steady(t: Array, phi: Array, start: float) -> NDArray[np.bool_]:
    """The points from ``start`` to the end, cut to a whole number of revolutions of ``phi``."""
    m = t >= start - 1e-12
    if not m.any():
        return m
    turns = (phi[m] - phi[m][0]) / (2.0 * math.pi)
    whole = math.floor(turns[-1])
    if whole >= 1:
        idx = np.nonzero(m)[0]
        m[idx[turns > whole]] = False
    return m


def synchronous_component(t: Array, F: CArray, phi: Array, start: float, order: int = 1) -> complex:
    """Synchronous amplitude ``mean((F - mean F) e^{-j order phi})`` over whole revolutions from
    ``start`` (a force ``A e^{j phi}`` gives ``A``; ``order = -1``: the backward whirl, ``B`` of
    ``B e^{-j phi}``; the mean, e.g. the weight, is removed first so that it does not leak
    through the sampling of the turns)."""
    m = _steady(t, phi, start)
    if not m.any():
        return complex("nan")
    x = F[m] - F[m].mean()
    return complex(np.mean(x * np.exp(-1j * order * phi[m])))


def orbit_whirl_parts(data: Mapping[str, Array], start: float) -> tuple[float, float]:
    """Forward and backward synchronous parts [m] of the v-plane orbit error
    ``(Y_mv - Y_ref) + j (Z_mv - Z_ref)`` (the signals of the orbit metric) over whole
    revolutions of the plant's angle from ``start`` (:func:`synchronous_component`)."""
    t = np.asarray(data["time"], dtype=float)
    err = (np.asarray(data["plant.Y_mv"], dtype=float) - np.asarray(data["controller.Y_ref"], dtype=float)) + 1j * (
        np.asarray(data["plant.Z_mv"], dtype=float) - np.asarray(data["controller.Z_ref"], dtype=float))
    phi = np.asarray(data["plant.phi"], dtype=float)
    return abs(synchronous_component(t, err, phi, start)), abs(synchronous_component(t, err, phi, start, -1))


def force_spectrum(t: Array, F: CArray, start: float) -> tuple[NDArray[np.floating[Any]], NDArray[np.floating[Any]]]:
    """Two-sided amplitude spectrum of ``F`` from ``start`` (Hann window, mean removed):
    angular frequencies [rad/s] (positive: forward whirl) and amplitudes [N] scaled so that
    ``A e^{j omega t}`` shows ``A`` at ``omega``."""
    m = t >= start - 1e-12
    x = F[m] - F[m].mean()
    n = x.size
    if n < 4:
        return np.zeros(0), np.zeros(0)
    w = np.hanning(n)
    X = np.fft.fftshift(np.fft.fft(x * w)) / w.sum()
    dt = float(np.median(np.diff(t[m])))
    freq = np.fft.fftshift(np.fft.fftfreq(n, dt)) * 2.0 * math.pi
    return freq, np.abs(X)


@dataclass
class _Run:
    variant: str
    run: AnalysedRun
    force: CArray
    sync: complex
    settle: float
    back: complex = 0j                 #: backward synchronous component of the bearing force [N]
    whirl: tuple[float, float] = (math.nan, math.nan)   #: forward, backward part of the orbit error [m]


def _orbit_metrics(r: AnalysedRun) -> dict[str, Any]:
    for key, value in r.metrics.items():
        if key.startswith("orbit_"):
            return value
    raise KeyError(f"scenario {r.scenario.name} has no [metrics.orbit]")


def _measured(variant: str, r: AnalysedRun) -> _Run:
    d = r.result.data
    t = np.asarray(d["time"], dtype=float)
    F = bearing_force(d, r.scenario.instance("plant").parameters)
    settle = float(_orbit_metrics(r)["settle_s"])
    phi = np.asarray(d["plant.phi"], dtype=float)
    return _Run(variant, r, F, synchronous_component(t, F, phi, settle), settle,
                synchronous_component(t, F, phi, settle, -1), orbit_whirl_parts(d, settle))


def run_unbalance_study(out_dir: Path, fmu_dir: Path | None = None,
                        groups: Sequence[UnbalanceGroup] = UNBALANCE_GROUPS,
                        overrides: Mapping[str, str] | None = None) -> dict[str, list[_Run]]:
    """Run every group in its variants into ``<out>/unbalance/<variant>/<scenario>/``."""
    folder = Path(out_dir) / "unbalance"
    results: dict[str, list[_Run]] = {}
    for g in groups:
        runs = []
        for v in g.variants:
            log.info("unbalance study: %s, %s", g.scenario, v)
            runs.append(_measured(v, run_and_analyse(g.scenario, folder / v, fmu_dir,
                                                     {**_VARIANTS[v], **(overrides or {})})))
        results[g.scenario] = runs
    return results


def unbalance_from_saved(out_dir: Path | str, fmu_dir: Path | str | None = None,
                         groups: Sequence[UnbalanceGroup] = UNBALANCE_GROUPS) -> str:
    """:func:`unbalance_section` from the runs saved in ``<out>/unbalance/<variant>/<scenario>/``
    (``orchestrate report``; nothing simulated, :func:`orchestrator.paper.analysis.load_saved_run`).

    Raises
    ------
    ValueError
        If a run of the study is missing.
    """
    out_dir = Path(out_dir)
    results = {g.scenario: [_measured(v, load_saved_run(out_dir / "unbalance" / v / g.scenario, fmu_dir))
                            for v in g.variants] for g in groups}
    return _section(results, groups, out_dir)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_group(g: UnbalanceGroup, runs: Sequence[_Run], path: Path) -> Path:
    """Orbits of the steady part (v-plane sensors and reference) per variant, and the bearing
    force spectra of all variants."""
    plt = _plt()
    k = len(runs)
    fig = plt.figure(figsize=(3.6 * k, 7.5))
    gs = fig.add_gridspec(2, k, height_ratios=[1.15, 1])
    for j, r in enumerate(runs):
        d = r.run.result.data
        t = np.asarray(d["time"])
        m = t >= r.settle - 1e-12
        ax = fig.add_subplot(gs[0, j])
        ax.plot(np.asarray(d["controller.Z_ref"])[m] * 1e6, np.asarray(d["controller.Y_ref"])[m] * 1e6, "k--",
                lw=0.9, label="reference")
        ax.plot(np.asarray(d["plant.Z_mv"])[m] * 1e6, np.asarray(d["plant.Y_mv"])[m] * 1e6, "b", lw=0.7,
                label=r"$(Z_{m,v}, Y_{m,v})$")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(r"$Z$ in µm")
        ax.set_ylabel(r"$Y$ in µm")
        err = _orbit_metrics(r.run)["steady_max_error_m"]
        ax.set_title(f"{r.variant}\nsteady orbit error {err * 1e6:.2f} µm", fontsize=9)
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(loc="upper right", fontsize=7)
    ax = fig.add_subplot(gs[1, :])
    for r in runs:
        t = np.asarray(r.run.result.data["time"])
        f, A = force_spectrum(t, r.force, r.settle)
        ax.semilogy(f, np.maximum(A, 1e-6), lw=0.8, label=f"{r.variant} (|F_sync| = {abs(r.sync):.2f} N)")
    ax.set_xlim(-3000, 3000)
    ax.set_ylim(1e-4, None)
    ax.set_xlabel(r"angular frequency in rad/s (positive: forward whirl)")
    ax.set_ylabel(r"|F| of $F_y + j F_z$ in N")
    ax.set_title(f"bearing force spectrum, t >= {r.settle:g} s", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{g.scenario}: {g.title}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fmt(x: float, digits: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def unbalance_force_range(r: _Run) -> tuple[float, float]:
    """``m e omega^2`` [N] of the plant's unbalance, lowest and highest over the steady part
    (the recorded ``plant.omega``, else the initial speed; equal at constant speed)."""
    from maglev_shaft import ShaftParameters

    p = r.run.scenario.instance("plant").parameters
    m = float(p.get("m", ShaftParameters().m))
    d = r.run.result.data
    t = np.asarray(d["time"])
    if "plant.omega" in d:
        w = np.abs(np.asarray(d["plant.omega"])[t >= r.settle - 1e-12])
    else:                       # not recorded: the initial speed
        w = np.array([abs(float(p.get("omega_0", 0.0)))])
    e = float(p.get("unbalance_e", 0.0))
    return m * e * float(w.min()) ** 2, m * e * float(w.max()) ** 2


def _force_text(lo: float, hi: float) -> str:
    return _fmt(lo) if abs(hi - lo) <= 1e-6 * max(hi, 1.0) else f"{_fmt(lo)} - {_fmt(hi)}"


def _two_sided_checks(g: UnbalanceGroup, by: Mapping[str, _Run]) -> list[str]:
    """The lines on our bounds of the two-sided estimate: the orbit bound (steady orbit error and
    its backward part) for each two-sided variant, the runout bound for each runout pair."""
    out: list[str] = []
    if g.measure == "orbit":
        for v in [v for v in g.variants if v.startswith("two-sided")]:
            r = by[v]
            err = _orbit_metrics(r.run)["steady_max_error_m"]
            ok = err < TWO_SIDED_BOUND and r.whirl[1] < BACKWARD_BOUND
            out.append(f"* {g.scenario}, {v}: steady orbit error {err * 1e6:.2f} um, backward part "
                       f"{r.whirl[1] * 1e6:.2f} um (our threshold: below {TWO_SIDED_BOUND * 1e6:g} um and "
                       f"{BACKWARD_BOUND * 1e6:g} um): {'**met**' if ok else '**NOT met**'}.")
    if g.measure == "runout":
        for with_r, without in _RUNOUT_PAIRS:
            if with_r not in by or without not in by:
                continue
            a, b = by[with_r], by[without]
            mew2 = unbalance_force_range(a)[1]
            dfw, dbw = abs(a.sync - b.sync), abs(a.back - b.back)
            ok = max(dfw, dbw) < RUNOUT_BOUND * mew2
            verdict = ((": **met**" if ok else ": **NOT met**") if with_r.startswith("force-free")
                       else "; compensation turns the runout into a bearing force, the reason for force-free rotation")
            out.append(f"* {g.scenario}, {with_r}: the runout changes the synchronous bearing force by {dfw:.3f} N "
                       f"forward and {dbw:.3f} N backward ({100 * dfw / mew2:.1f} % and {100 * dbw / mew2:.1f} % of "
                       f"m e omega^2 = {mew2:.2f} N; our threshold for force-free rotation: below "
                       f"{100 * RUNOUT_BOUND:g} %){verdict}.")
    return out


def unbalance_section(out_dir: Path | str, fmu_dir: Path | str | None = None,
                      groups: Sequence[UnbalanceGroup] = UNBALANCE_GROUPS) -> str:
    """Run the study (:func:`run_unbalance_study`), draw one figure per group and return the
    report's Markdown section; every number is measured from the runs."""
    out_dir = Path(out_dir)
    results = run_unbalance_study(out_dir, Path(fmu_dir) if fmu_dir is not None else None, groups)
    return _section(results, groups, out_dir)


def _section(results: Mapping[str, Sequence[_Run]], groups: Sequence[UnbalanceGroup], out_dir: Path) -> str:
    """Figures and the Markdown section of the measured runs."""
    L = ["## Unbalance: synchronous disturbance estimation (beyond the paper)", "",
         "The observers of section 5 extended by a state rotating with the measured angle "
         "(docs/design.md section 4.7), parameter `harmonic`: 0 off (the paper's observer), 1 compensation "
         "(the bearings supply the unbalance force; measure: the orbit error), 2 force-free rotation "
         "(the controller ignores the synchronous component; measure: the synchronous bearing force). "
         "Each scenario is run balanced (`unbalance_e = 0`), unbalanced without the extension, and with it. "
         f"The bound: compensated steady orbit error within {RATIO_BOUND}x of the balanced run, peak current not "
         "above the uncompensated run. `F_sync` is the synchronous component of the bearing force "
         "`F_vy + F_hy + j (F_vz + F_hz)` (force law (2) from the recorded currents and positions, demodulated "
         "with the plant's angle over whole revolutions of the steady part); `dF_sync` its difference to the "
         "balanced run, the part due to the unbalance (`m e omega^2` over the steady part for comparison). "
         "On the synchronous orbits the extension also absorbs the synchronous residual of the mean-value law "
         "itself (a balanced run with `harmonic = 1` estimates a nonzero amplitude), so there `dF_sync` is not "
         "the unbalance force alone; the force-free measure is the held shaft (`unbalance-forcefree`).", "",
         "The variants `two-sided` add the backward whirl to the estimate (`harmonic_backward = 1`), `+ sinc2` and "
         "`+ sampled` the pre-compensation of the mean-value law (`sync_precomp = 1, 2`), `+ force mean` the mean of "
         "the pair forces instead of the currents (11) (`force_mean = 1`, not the paper's); docs/design.md section "
         "4.7. `fw / bw part` are the forward and backward synchronous parts of the v-plane orbit error "
         "(demodulated with the plant's angle over whole revolutions of the steady part).", "",
         "| scenario | variant | steady orbit error [um] | / balanced | fw / bw part [um] | peak current [A] | "
         "abs(F_sync) [N] | abs(dF_sync) [N] | m e omega^2 [N] | status |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    checks: list[str] = []
    bounds = [f"| scenario | compensated orbit error / balanced (our bound: <= {RATIO_BOUND}) "
              "| unbalanced / balanced | "
              "peak current compensated / uncompensated [A] (our bound: not above) | balanced [A] | "
              "abs(F_sync) compensated / balanced / uncompensated [N] |", "|---|---|---|---|---|---|"]
    figures: list[str] = []
    for g in groups:
        runs = results[g.scenario]
        by = {r.variant: r for r in runs}
        bal = by.get("balanced")
        e_bal = _orbit_metrics(bal.run)["steady_max_error_m"] if bal else float("nan")
        for r in runs:
            o = _orbit_metrics(r.run)
            err = o["steady_max_error_m"]
            peak = r.run.metrics.get("coils", {}).get("all", {}).get("peak_current_max_A", float("nan"))
            dF = abs(r.sync - bal.sync) if bal else float("nan")
            ratio = err / e_bal if g.measure == "orbit" and e_bal > 0.0 else float("nan")
            L.append(f"| [{g.scenario}](unbalance/{r.variant}/{g.scenario}/{g.scenario}.png) | {r.variant} | "
                     f"{_fmt(err * 1e6)} | {_fmt(ratio)} | {_fmt(r.whirl[0] * 1e6)} / {_fmt(r.whirl[1] * 1e6)} | "
                     f"{_fmt(peak, 3)} | {_fmt(abs(r.sync), 3)} | "
                     f"{_fmt(dF, 3)} | {_force_text(*unbalance_force_range(r))} | {r.run.status.status} |")
        comp, unb = by.get("compensation"), by.get("unbalanced")
        if g.measure == "orbit" and comp and unb and bal:
            ratio = _orbit_metrics(comp.run)["steady_max_error_m"] / e_bal
            p_c = comp.run.metrics["coils"]["all"]["peak_current_max_A"]
            p_u = unb.run.metrics["coils"]["all"]["peak_current_max_A"]
            p_b = bal.run.metrics["coils"]["all"]["peak_current_max_A"]
            bounds.append(f"| {g.scenario} | {ratio:.2f}: {'**met**' if ratio <= RATIO_BOUND else '**NOT met**'} | "
                          f"{_orbit_metrics(unb.run)['steady_max_error_m'] / e_bal:.2f} | "
                          f"{p_c:.3f} / {p_u:.3f}: {'**met**' if p_c <= p_u else '**NOT met**'} | {p_b:.3f} | "
                          f"{abs(comp.sync):.1f} / {abs(bal.sync):.1f} / {abs(unb.sync):.1f} |")
            if p_c > p_u:
                checks.append(f"* {g.scenario}: the compensated run's peak current is above the uncompensated one's; "
                              f"its synchronous bearing force is {abs(comp.sync):.1f} N against {abs(bal.sync):.1f} N "
                              f"for the balanced orbit, the uncompensated run's {abs(unb.sync):.1f} N is below even "
                              "the "
                              f"balanced orbit's at {_orbit_metrics(unb.run)['steady_max_error_m'] / e_bal:.2f}x its "
                              "orbit error: tracking the orbit needs the orbit's force plus the unbalance's.")
        ff = by.get("force-free")
        if g.measure == "force" and ff and bal and unb:
            e_ff = float(ff.run.scenario.instance("plant").parameters.get("unbalance_e", 0))
            checks.append(f"* {g.scenario}: synchronous bearing force due to the unbalance "
                          f"{abs(ff.sync - bal.sync):.3f} N in force-free rotation, against "
                          f"{abs(unb.sync - bal.sync):.2f} N without the extension and "
                          f"{abs(comp.sync - bal.sync) if comp else float('nan'):.2f} N in compensation "
                          f"(m e omega^2 = {_force_text(*unbalance_force_range(ff))} N); the geometric centre then "
                          f"orbits at {_orbit_metrics(ff.run)['steady_max_error_m'] * 1e6:.2f} um "
                          f"(eccentricity {e_ff * 1e6:.2f} um).")
        checks += _two_sided_checks(g, by)
        fig = _plot_group(g, runs, out_dir / "unbalance" / f"{g.scenario}.png")
        figures.append(f"**{g.scenario}** ({g.title}): ![{g.scenario}]({fig.relative_to(out_dir)})")
    L += ["", "Our bounds (not the paper's), on the steady part of each orbit scenario:", "",
          *bounds, "", *checks, ""]
    for f in figures:
        L += [f, ""]
    return "\n".join(L).rstrip() + "\n"
