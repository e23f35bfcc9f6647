"""Plant-options study for the ``orchestrate paper`` report: the paper's controllers on a plant with
actuators and sensors as they are (docs/design.md section 3.1), beyond the paper.

Each effect of :data:`EFFECTS` is switched on alone at a *typical* and at a *severe* value, and
all effects together at their typical values (:data:`ALL_TYPICAL`); each set is run as
``--set plant.<name>=<value>`` overrides of the Fig. 2 and Fig. 3 scenarios for the flatness
controller (mean-value and quasi-continuous) and the PID baseline, in shortened windows
(:data:`WINDOWS`).  Measured per run, from the recorded columns (the scenario's own metrics):
the Fig. 2 max tracking error, the Fig. 3 steady orbit error, the peak coil current, the Joule
energy and whether the shaft touched a backup bearing.  :func:`plant_options_section` runs the study
and returns the report's Markdown section with its table, one figure and the limits it finds.

The values are the ones of docs/design.md section 3.1 (with their sources); the built-in
scenarios ``fig2-amplifier``, ``fig2-sensors``, ``fig3-runout``, ``fig2-eddy``, ``fig2-saturation``,
``fig2-all`` and their ``-severe`` variants carry the same values (a test compares them).
"""
from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .analysis import AnalysedRun, load_saved_run, run_and_analyse

__all__ = ["ALL_TYPICAL", "CONTROLLERS", "EFFECTS", "Effect", "LAG_PARAMETERS", "PID_TRACKING", "SCANS",
           "SENSITIVITY_VARIANTS", "Scan", "TARGET_UM", "WINDOWS", "lag_settings", "measure_sensitivities",
           "plant_options_from_saved", "scan_parameters",
           "plant_options_section", "run_plant_options_study", "variant_parameters"]

log = logging.getLogger(__name__)

#: runout of the four radial sensors: (a1 [m], p1 [rad], a2 [m], p2 [rad]) per sensor, scaled
_RUNOUT_PHASES = {"Y_mv": (0.0, 1.0), "Y_mh": (2.0, -0.5), "Z_mv": (-1.5, 2.5), "Z_mh": (0.7, -2.0)}


def _runout(a1: float, a2: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for s, (p1, p2) in _RUNOUT_PHASES.items():
        out |= {f"runout1_{s}": a1, f"runout1_phase_{s}": p1, f"runout2_{s}": a2, f"runout2_phase_{s}": p2}
    return out


@dataclass(frozen=True)
class Effect:
    """One effect of the study: its plant parameters at a typical and at a severe value."""

    name: str
    title: str
    typical: Mapping[str, float]
    severe: Mapping[str, float]


EFFECTS: tuple[Effect, ...] = (
    Effect("amplifier", "amplifier: bus voltage (slew limit), current loop, PWM ripple",
           {"amp_V_bus": 300.0, "amp_tau": 5e-5, "amp_f_pwm": 20e3},
           {"amp_V_bus": 60.0, "amp_tau": 1e-4, "amp_f_pwm": 10e3}),
    Effect("sensors", "sensors: white noise and anti-aliasing filter",
           {"noise_density": 5e-9, "noise_seed": 1, "aaf_cutoff": 2000.0, "aaf_order": 1},
           {"noise_density": 20e-9, "noise_seed": 1, "aaf_cutoff": 500.0, "aaf_order": 2}),
    Effect("runout", "sensor runout at 1x and 2x", _runout(2e-6, 1e-6), _runout(6e-6, 3e-6)),
    Effect("eddy", "eddy-current force lag", {"eddy_tau": 2e-4}, {"eddy_tau": 6e-4}),
    Effect("saturation", "iron saturation knee", {"sat_B": 1.5}, {"sat_B": 1.2}),
)

#: every effect at its typical value
ALL_TYPICAL: dict[str, float] = {k: v for e in EFFECTS for k, v in e.typical.items()}

#: the controllers of the study: label, Fig. 2 scenario, Fig. 3 scenario; the PID is the one tuned
#: for tracking within zone B (``fig2-pid-tracking``, and ``fig3-pid`` at its bias, :data:`PID_TRACKING`;
#: the commissioned ``fig2-pid`` at i0 = 0.85 A touches down in Fig. 2, orchestrator.paper.pid_comparison)
CONTROLLERS: tuple[tuple[str, str, str], ...] = (
    ("flatness, mean-value", "fig2-mean", "fig3-mean"),
    ("flatness, quasi-continuous", "fig2-quasi", "fig3-quasi"),
    ("PID tuned for tracking (i0 = 1.15 A)", "fig2-pid-tracking", "fig3-pid"),
)
#: the bias of the PID tuned for tracking, set on ``fig3-pid`` (``fig2-pid-tracking`` carries it)
PID_TRACKING: dict[str, str] = {"controller.i0": "1.15"}

#: the plant's lags and the flatness controllers' parameters that know them (docs/design.md section 4.8)
LAG_PARAMETERS: dict[str, str] = {"amp_tau": "lag_amp_tau", "amp_V_bus": "lag_amp_V_bus", "eddy_tau": "lag_eddy_tau",
                                  "aaf_cutoff": "lag_aaf_cutoff", "aaf_order": "lag_aaf_order"}

#: shortened windows: Fig. 2 its first three transitions (to 30 ms), Fig. 3 the transfer and
#: 30 ms of orbit (its orbit metric settles from 50 ms on)
WINDOWS: dict[str, float] = {"fig2": 0.03, "fig3": 0.08}


@dataclass(frozen=True)
class Scan:
    """A scan of one parameter of an effect (mean-value flatness controller) to find where a
    limit starts: the target error is exceeded, the shaft touches down."""

    effect: str
    parameter: str
    unit: str
    scale: float                    #: shown value = SI value * scale
    values: tuple[float, ...]       #: SI, from mild to severe
    fixed: Mapping[str, float]
    figure: str = "fig2"


#: the scans of the limits (from mild to severe)
SCANS: tuple[Scan, ...] = (
    Scan("amplifier", "amp_V_bus", "V", 1.0, (300.0, 120.0, 60.0, 40.0, 25.0),
         {"amp_tau": 5e-5, "amp_f_pwm": 20e3}),
    Scan("amplifier", "amp_tau", "us", 1e6, (2e-5, 5e-5, 1e-4, 2e-4, 4e-4), {"amp_V_bus": 300.0}),
    Scan("sensors", "aaf_cutoff", "Hz", 1.0, (5000.0, 2000.0, 1000.0, 500.0, 250.0), {"aaf_order": 1}),
    Scan("sensors", "noise_density", "nm/sqrt(Hz)", 1e9, (5e-9, 20e-9, 50e-9, 100e-9),
         {"noise_seed": 1, "aaf_cutoff": 2000.0, "aaf_order": 1}),
    Scan("eddy", "eddy_tau", "ms", 1e3, (5e-5, 1e-4, 2e-4, 4e-4, 6e-4, 1e-3), {}),
    Scan("saturation", "sat_B", "T", 1.0, (1.5, 1.2, 1.0, 0.8, 0.6), {}),
    Scan("runout", "runout1", "um", 1e6, (2e-6, 6e-6, 12e-6, 25e-6), {}, "fig3"),
)

#: the Fig. 2 error the mean-value controller should stay below with every effect at its typical value [um]
TARGET_UM = 15.0


def scan_parameters(scan: Scan, value: float) -> dict[str, float]:
    """The plant parameters of one point of a scan (``runout1``: 1x on every radial sensor, half of it at 2x)."""
    if scan.parameter == "runout1":
        return _runout(value, value / 2)
    return {**scan.fixed, scan.parameter: value}


def variant_parameters(variant: str) -> dict[str, float]:
    """The plant parameters of a variant: ``ideal``, ``<effect>-typical``, ``<effect>-severe``, ``all-typical``."""
    if variant == "ideal":
        return {}
    if variant == "all-typical":
        return dict(ALL_TYPICAL)
    name, level = variant.rsplit("-", 1)
    effect = next(e for e in EFFECTS if e.name == name)
    return dict(effect.typical if level == "typical" else effect.severe)


def _variants() -> list[str]:
    return ["ideal"] + [f"{e.name}-{lvl}" for e in EFFECTS for lvl in ("typical", "severe")] + ["all-typical"]


#: the ISO 14839-3 sensitivity peak is measured for these variants (mean-value controller, axis
#: ``vy`` at rest; :func:`orchestrator.paper.margins.measure_margins` with a 5 Hz multisine base)
SENSITIVITY_VARIANTS: tuple[str, ...] = ("ideal", "amplifier-typical", "amplifier-severe", "sensors-typical",
                                         "sensors-severe", "eddy-typical", "eddy-severe", "saturation-typical",
                                         "saturation-severe", "all-typical")


def _sensitivity(variant: str, fmu_dir: Path | None) -> tuple[float, float, str] | None:
    """``(max |S|, f at the peak [Hz], zone)`` of axis ``vy`` of the mean-value controller on the
    variant's plant at rest (ISO 14839-3, :mod:`orchestrator.paper.margins`)."""
    from .margins import measure_margins

    plant = variant_parameters(variant)
    over = {f"plant.{k}": v for k, v in plant.items()} | {f"controller.{k}": v for k, v in lag_settings(plant).items()}
    try:
        res = measure_margins(CONTROLLERS[0][1], fmu_dir, speeds=(0.0,), axes=("vy",), amplitudes=(2.0,),
                              settle=0.1, f_base=5.0, overrides=over)
    except Exception as exc:  # noqa: BLE001 - a failed measurement is reported, not fatal for the report
        log.warning("plant options study: sensitivity of %s not measured: %s", variant, exc)
        return None
    e = res.get("vy", 0.0)
    return float(e.peak), float(e.f_peak), str(e.zone)


@dataclass(frozen=True)
class _Row:
    controller: str
    figure: str
    variant: str
    error_um: float | None        # Fig. 2: max abs(Y - Y_ref); Fig. 3: steady orbit error
    peak_A: float | None
    energy_J: float | None
    touchdown: bool
    status: str


def lag_settings(plant: Mapping[str, float], s_obs: float = 1250.0) -> dict[str, float]:
    """The flatness controller's settings for a plant with known lags (docs/design.md section 4.8):
    the plant's ``amp_tau``, ``amp_V_bus``, ``eddy_tau``, ``aaf_cutoff``, ``aaf_order`` as ``lag_*``, and the observer
    poles ``s_obs`` at most a fifth of the anti-aliasing filter's corner ``2 pi f_c`` (the observer's
    error loop then closes below the filter; 628 rad/s for 500 Hz)."""
    out = {c: float(plant[p]) for p, c in LAG_PARAMETERS.items() if p in plant}
    if plant.get("aaf_cutoff", 0.0) > 0.0:
        out["s_obs"] = min(s_obs, 2.0 * math.pi * float(plant["aaf_cutoff"]) / 5.0)
    return out


def _overrides(scenario: str, variant: str) -> dict[str, str]:
    fig = scenario.split("-")[0]
    out = {"scenario.stop_time": repr(WINDOWS[fig]), "scenario.name": f"{scenario}-{variant}"}
    plant = variant_parameters(variant)
    out |= {f"plant.{k}": repr(v) for k, v in plant.items()}
    if "pid" in scenario:
        out |= PID_TRACKING if scenario == "fig3-pid" else {}
    else:
        out |= {f"controller.{k}": repr(v) for k, v in lag_settings(plant).items()}
    return out


def _true_orbit_error(run: AnalysedRun, settle: float = 0.05) -> float | None:
    """Steady orbit error [m] of the *true* v-plane position (eq. (4) of the plant's truth
    columns, without runout, noise or filter) against the reference, from ``settle`` on."""
    import numpy as np

    from maglev_shaft import ShaftModel, ShaftParameters

    d = run.result.data
    t = np.asarray(d["time"])
    q = np.zeros((len(t), 6))
    for j, name in ((1, "Y"), (2, "Z"), (3, "psi"), (4, "theta")):
        q[:, j] = d[f"plant.{name}"]
    ys = ShaftModel(ShaftParameters()).sensor_outputs(q)        # (Y_mv, Y_mh, Z_mv, Z_mh)
    err = np.hypot(ys[:, 0] - np.asarray(d["controller.Y_ref"]), ys[:, 2] - np.asarray(d["controller.Z_ref"]))
    m = t >= settle - 1e-12
    return float(err[m].max()) if m.any() and len(err) else None


def _measure(controller: str, figure: str, variant: str, run: AnalysedRun) -> _Row:
    m = run.metrics
    if figure == "fig2":
        err = ((m.get("tracking_Y") or {}).get("all") or {}).get("max_abs_error_m")
    else:
        err = _true_orbit_error(run)
    coils = (m.get("coils") or {}).get("all") or {}
    col = run.result.data.get("plant.touchdown")
    touched = bool(col is not None and len(col) and float(max(col)) > 0.0)
    return _Row(controller, figure, variant, None if err is None else float(err) * 1e6,
                coils.get("peak_current_max_A"), coils.get("joule_energy_J"), touched, run.status.status)


def _scan_variant(scan: Scan, value: float) -> str:
    return f"scan-{scan.parameter}-{value * scan.scale:g}"


def _scan_overrides(scan: Scan, value: float) -> tuple[str, dict[str, str]]:
    scenario = f"{scan.figure}-mean"
    out = {"scenario.stop_time": repr(WINDOWS[scan.figure]),
           "scenario.name": f"{scenario}-{_scan_variant(scan, value)}"}
    plant = scan_parameters(scan, value)
    out |= {f"plant.{k}": repr(v) for k, v in plant.items()}
    out |= {f"controller.{k}": repr(v) for k, v in lag_settings(plant).items()}
    return scenario, out


def run_plant_options_study(out_dir: Path, fmu_dir: Path | None = None,
                            controllers: Sequence[tuple[str, str, str]] = CONTROLLERS,
                            variants: Sequence[str] | None = None,
                            scans: Sequence[Scan] = SCANS) -> list[_Row]:
    """Run every controller's Fig. 2 and Fig. 3 scenario in every variant into
    ``<out>/plant-options/<variant>/<scenario>-<variant>/``, and the scans (mean-value
    controller) into ``<out>/plant-options/scan/``."""
    folder = Path(out_dir) / "plant-options"
    rows = []
    for variant in variants or _variants():
        for label, fig2, fig3 in controllers:
            for figure, scenario in (("fig2", fig2), ("fig3", fig3)):
                log.info("plant options study: %s, %s", scenario, variant)
                run = run_and_analyse(scenario, folder / variant, fmu_dir, _overrides(scenario, variant))
                rows.append(_measure(label, figure, variant, run))
    for scan in scans:
        for value in scan.values:
            scenario, over = _scan_overrides(scan, value)
            log.info("plant options study: %s, %s", scenario, _scan_variant(scan, value))
            run = run_and_analyse(scenario, folder / "scan", fmu_dir, over)
            rows.append(_measure(CONTROLLERS[0][0], scan.figure, _scan_variant(scan, value), run))
    return rows


def measure_sensitivities(out_dir: Path, fmu_dir: Path | None = None,
                          variants: Sequence[str] = SENSITIVITY_VARIANTS) -> dict[str, list[Any] | None]:
    """The sensitivity peaks of :data:`SENSITIVITY_VARIANTS`, also written to
    ``<out>/plant-options/sensitivity.json`` (read back by :func:`plant_options_from_saved`)."""
    import json

    out: dict[str, list[Any] | None] = {}
    for v in variants:
        log.info("plant options study: sensitivity, %s", v)
        r = _sensitivity(v, fmu_dir)
        out[v] = None if r is None else list(r)
    path = Path(out_dir) / "plant-options" / "sensitivity.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1), encoding="utf-8")
    return out


def plant_options_from_saved(out_dir: Path | str, fmu_dir: Path | str | None = None,
                          controllers: Sequence[tuple[str, str, str]] = CONTROLLERS) -> str:
    """:func:`plant_options_section` from the runs saved in ``<out>/plant-options/`` (nothing simulated)."""
    out_dir = Path(out_dir)
    rows = []
    for variant in _variants():
        for label, fig2, fig3 in controllers:
            for figure, scenario in (("fig2", fig2), ("fig3", fig3)):
                run = load_saved_run(out_dir / "plant-options" / variant / f"{scenario}-{variant}", fmu_dir)
                rows.append(_measure(label, figure, variant, run))
    for scan in SCANS:
        for value in scan.values:
            scenario, over = _scan_overrides(scan, value)
            run = load_saved_run(out_dir / "plant-options" / "scan" / over["scenario.name"], fmu_dir)
            rows.append(_measure(CONTROLLERS[0][0], scan.figure, _scan_variant(scan, value), run))
    sens_path = out_dir / "plant-options" / "sensitivity.json"
    import json

    sens = json.loads(sens_path.read_text(encoding="utf-8")) if sens_path.is_file() else {}
    return _section(rows, out_dir, sens)


def plant_options_section(out_dir: Path | str, fmu_dir: Path | str | None = None) -> str:
    """Run the study (:func:`run_plant_options_study`) and return the report's Markdown section."""
    out_dir = Path(out_dir)
    fmus = Path(fmu_dir) if fmu_dir is not None else None
    rows = run_plant_options_study(out_dir, fmus)
    return _section(rows, out_dir, measure_sensitivities(out_dir, fmus))


def _f(x: float | None, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _describe(params: Mapping[str, Any]) -> str:
    if any(k.startswith("runout") for k in params):
        return f"runout {params['runout1_Y_mv'] * 1e6:g} um at 1x, {params['runout2_Y_mv'] * 1e6:g} um at 2x"
    return ", ".join(f"`{k}` = {v:g}" for k, v in params.items() if k != "noise_seed")


def _section(rows: Sequence[_Row], out_dir: Path, sens: Mapping[str, Sequence[Any] | None] | None = None) -> str:
    by = {(r.controller, r.figure, r.variant): r for r in rows}
    labels = [c[0] for c in CONTROLLERS if any(r.controller == c[0] for r in rows)]
    variants = [v for v in _variants() if any(r.variant == v for r in rows)]
    L = ["## Actuators and sensors as they are (beyond the paper)", "",
         "The paper's controllers on the plant with the options of docs/design.md section 3.1, each "
         "effect alone at a typical and at a severe value and all together at the typical values. The flatness "
         "controllers know the plant's lags (docs/design.md section 4.8: `lag_amp_tau`, `lag_amp_V_bus`, "
         "`lag_eddy_tau`, `lag_aaf_cutoff`, `lag_aaf_order` set to the plant's `amp_tau`, `amp_V_bus`, `eddy_tau`, "
         "`aaf_cutoff`, `aaf_order`, and "
         "with a filter the observer poles `s_obs` at most a fifth of its corner `2 pi f_c`, 628 rad/s at 500 Hz); "
         "the PID is the one tuned for tracking within zone B (`fig2-pid-tracking`, and `fig3-pid` at its "
         "bias i0 = 1.15 A; the commissioned `fig2-pid` touches down in Fig. 2 on the ideal plant). Windows: Fig. 2 "
         f"to {WINDOWS['fig2'] * 1e3:g} ms (three transitions), Fig. 3 to {WINDOWS['fig3'] * 1e3:g} ms (steady "
         "orbit error from 50 ms on). Fig. 2 error: max abs(Y - Y_ref); Fig. 3 error: steady orbit error of the "
         "true v-plane position (eq. (4) of the plant's true coordinates: runout, noise and filter are what the "
         "controller sees, not what is judged). Peak current and Joule energy "
         "of the ten coils over the window; TD: the shaft touched a backup bearing.", "",
         "| variant | plant parameters |", "|---|---|"]
    for v in variants:
        what = "every effect above at its typical value" if v == "all-typical" else (
            _describe(variant_parameters(v)) or "the paper plant")
        L.append(f"| {v} | {what} |")
    L += ["", "| variant | controller | Fig. 2 error [um] | Fig. 2 peak [A] | Fig. 2 energy [J] | "
          "Fig. 3 orbit error [um] | Fig. 3 peak [A] | Fig. 3 energy [J] | TD |",
          "|---|---|---|---|---|---|---|---|---|"]
    for v in variants:
        for c in labels:
            a, b = by.get((c, "fig2", v)), by.get((c, "fig3", v))
            td = ", ".join(f for f, r in (("Fig. 2", a), ("Fig. 3", b)) if r is not None and r.touchdown) or "no"
            L.append(f"| {v} | {c} | {_f(a and a.error_um)} | {_f(a and a.peak_A)} | {_f(a and a.energy_J, 3)} | "
                     f"{_f(b and b.error_um)} | {_f(b and b.peak_A)} | {_f(b and b.energy_J, 3)} | {td} |")
    if sens:
        L += ["", "ISO 14839-3 sensitivity peak, mean-value flatness controller with the lags known, axis "
              "`vy` at rest "
              "(`orchestrate margins`' measurement, docs/design.md section 11, a 5 Hz multisine base):", "",
              "| variant | max abs(S) | at [Hz] | zone |", "|---|---|---|---|"]
        for v, r in sens.items():
            L.append(f"| {v} | {_f(r[0])} | {_f(r[1], 0)} | {r[2]} |" if r else f"| {v} | not measured | | |")
    L += ["", *_scan_table(by), "", *_findings(by, labels, variants)]
    fig = _figure(by, labels, variants, out_dir)
    if fig:
        L += ["", f"![plant options]({fig})"]
    return "\n".join(L) + "\n"


def _scan_table(by: Mapping[tuple[str, str, str], _Row]) -> list[str]:
    mean = CONTROLLERS[0][0]
    out = ["Limits (mean-value flatness controller, one parameter scanned from mild to severe, the others of "
           "the effect fixed; Fig. 2 error, or the true Fig. 3 orbit error for runout):", "",
           "| effect | parameter | fixed | values | error [um] | peak [A] | TD | limit |",
           "|---|---|---|---|---|---|---|---|"]
    for scan in SCANS:
        rows = [by.get((mean, scan.figure, _scan_variant(scan, v))) for v in scan.values]
        if not any(rows):
            continue
        shown = [f"{v * scan.scale:g}" for v in scan.values]
        errs = [_f(r and r.error_um) for r in rows]
        peaks = [_f(r and r.peak_A) for r in rows]
        tds = ["yes" if r is not None and r.touchdown else "no" for r in rows]
        base = by.get((mean, scan.figure, "ideal"))
        limit = []
        if scan.figure == "fig2":
            over = next((s for s, r in zip(shown, rows, strict=True)
                         if r is not None and r.error_um is not None and r.error_um >= TARGET_UM), None)
            limit.append(f"error >= {TARGET_UM:g} um from {over} {scan.unit}" if over
                         else f"error < {TARGET_UM:g} um up to {shown[-1]} {scan.unit}")
        elif base is not None and base.error_um is not None:
            over = next((s for s, r in zip(shown, rows, strict=True)
                         if r is not None and r.error_um is not None and r.error_um >= 2 * base.error_um), None)
            limit.append(f"orbit error >= 2x the ideal plant's ({base.error_um:.2f} um) from {over} {scan.unit}"
                         if over else f"orbit error < 2x the ideal plant's up to {shown[-1]} {scan.unit}")
        td = next((s for s, r in zip(shown, rows, strict=True) if r is not None and r.touchdown), None)
        limit.append(f"touchdown from {td} {scan.unit}" if td else f"no touchdown up to {shown[-1]} {scan.unit}")
        fixed = ", ".join(f"`{k}` = {v:g}" for k, v in scan.fixed.items() if k != "noise_seed") or "-"
        out.append(f"| {scan.effect} | `{scan.parameter}` [{scan.unit}] | {fixed} | {' / '.join(shown)} | "
                   f"{' / '.join(errs)} | {' / '.join(peaks)} | {' / '.join(tds)} | {'; '.join(limit)} |")
    return out


def _findings(by: Mapping[tuple[str, str, str], _Row], labels: Sequence[str], variants: Sequence[str]) -> list[str]:
    out = ["Findings (measured in the table above):", ""]
    mean = "flatness, mean-value"
    all2 = by.get((mean, "fig2", "all-typical"))
    ideal2 = by.get((mean, "fig2", "ideal"))
    if all2 is not None and all2.error_um is not None:
        ok = all2.error_um < 15.0
        out.append(f"* Target, mean-value flatness controller, all effects at typical values: Fig. 2 max error "
                   f"{all2.error_um:.2f} um (ideal plant {_f(ideal2 and ideal2.error_um)} um; target below 15 um): "
                   f"{'met' if ok else 'NOT met'}.")
    severe_td = [v for v in variants if v.endswith("-severe") and any(
        (r := by.get((mean, f, v))) is not None and r.touchdown for f in ("fig2", "fig3"))]
    sev = [v for v in variants if v.endswith("-severe")]
    if sev:
        out.append("* Target, mean-value flatness controller, each effect alone at its severe value: "
                   + ("no touchdown (met)." if not severe_td else f"touchdown in {', '.join(severe_td)} (NOT met)."))
    for c in labels:
        for v in variants:
            for f in ("fig2", "fig3"):
                r = by.get((c, f, v))
                if r is not None and (r.touchdown or r.status != "ok"):
                    what = "; ".join(dict.fromkeys(x for x in (r.status if r.status != "ok" else "",
                                                                "touchdown" if r.touchdown else "") if x))
                    out.append(f"* Limit: {c}, {'Fig. 2' if f == 'fig2' else 'Fig. 3'}, {v} "
                               f"({_describe(variant_parameters(v)) or 'the paper plant'}): {what}.")
    return out


def _figure(by: Mapping[tuple[str, str, str], _Row], labels: Sequence[str], variants: Sequence[str],
            out_dir: Path) -> str | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return None
    import numpy as np
    from matplotlib.patches import Patch
    from matplotlib.ticker import LogFormatter

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=False)
    x = np.arange(len(variants))
    width = 0.8 / max(len(labels), 1)
    any_bad = False
    for ax, f, title in ((axes[0], "fig2", "Fig. 2: max tracking error"),
                         (axes[1], "fig3", "Fig. 3: steady orbit error")):
        shown = labelled = False
        for n, c in enumerate(labels):
            rows = [by.get((c, f, v)) for v in variants]
            vals = [r.error_um if r is not None and r.error_um is not None else np.nan for r in rows]
            shown = shown or bool(np.nanmax(np.asarray(vals + [0.0], dtype=float)) > 0.0)
            bars = ax.bar(x + (n - (len(labels) - 1) / 2) * width, vals, width, label=c)
            # a run that touched down or is not ok: hatched, labelled above its bar, where it lies
            for bar, r in zip(bars, rows, strict=True):
                if r is not None and (r.touchdown or r.status != "ok"):
                    any_bad = labelled = True
                    bar.set_hatch("///")
                    bar.set_edgecolor("k")
                    if np.isfinite(bar.get_height()):
                        ax.annotate("TD" if r.touchdown else r.status, (bar.get_x() + bar.get_width() / 2,
                                    bar.get_height()), xytext=(0, 2), textcoords="offset points",
                                    ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, variants, rotation=60, ha="right", fontsize=8)
        ax.set_ylabel("error [µm]")
        if shown:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(LogFormatter())        # 10, 100 (not 10^1 or 6 x 10^1)
            ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
            if labelled:
                ax.set_ylim(top=ax.get_ylim()[1] * 1.4)           # room for the TD labels
        ax.set_title(title)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].axhline(15.0, color="k", lw=0.8, ls="--", label="target 15 µm (mean-value, all typical)")
    handles, names = axes[0].get_legend_handles_labels()
    if any_bad:
        handles.append(Patch(facecolor="white", edgecolor="k", hatch="///"))
        names.append("TD: touched a backup bearing (hatched)")
    axes[0].legend(handles, names, fontsize=8)
    fig.tight_layout()
    path = Path(out_dir) / "plant-options" / "plant-options.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path.relative_to(out_dir))
