"""Metrics of a run, computed from the recorded columns and the scenario's ``[metrics]`` table.

Schema (every key optional, unknown keys are an error)::

    [metrics]
    sample_period = 0.001          # Ta [s]: rows on this grid are the controller's samples
    expect = "touchdown"           # outcomes the scenario intends (orchestrator.status)
    max_abs_error_m = 5e-5         # [m] tracking errors above it make the run "unstable"
    phases = [["mean-value", 0.0, 0.04], ["quasi-continuous", 0.04, 0.1]]   # [name, start, stop)

    [[metrics.tracking]]           # scalar tracking error signal - reference
    name = "Y"
    signal = "plant.Y"
    reference = "controller.Y_ref"

    [[metrics.orbit]]              # planar error |(s1, s2) - (r1, r2)|
    name = "v-plane"
    signals = ["plant.Y_mv", "plant.Z_mv"]
    references = ["controller.Y_ref", "controller.Z_ref"]
    settle = 0.05                  # steady part starts here [s]

    [[metrics.excursion]]          # disturbance rejection: peak error and recovery after `after`
    name = "impulse"
    signal = "plant.Y"
    reference = "controller.Y_ref"
    after = 0.03                   # [s]
    threshold = 1e-6               # [m]: recovered once abs(error) stays below it

    [[metrics.jitter]]             # RMS of sample-to-sample changes (on the sample grid)
    name = "currents"
    signals = ["controller.i_vy_p", "controller.i_vy_n"]
    windows = [[0.012, 0.015], [0.022, 0.025]]   # [start, stop) [s]; default: the whole run

    [metrics.health]
    touchdown = "plant.touchdown"           # first touchdown time and time spent touching
    allow_nonfinite = ["plant.Y_mv"]        # every other recorded column must stay finite

    [metrics.coils]
    currents = ["controller.i_vy_p", "controller.i_vy_n"]   # peak values per phase
    power = "plant.P_loss"                                    # Joule energy = integral
    both_on = "controller.n_both_on"                          # must end at 0
    voltages = ["controller.u_x_p"]                           # peak |u| per phase

Values are SI; the JSON written by :func:`write_metrics` carries the units in the key names
(``_m``, ``_s``, ``_A``, ``_J``, ``_V``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from .errors import ScenarioError
from .schema import check_keys, close_matches, type_name

#: a real array of recorded samples (the runtime's own alias: it imports nothing of the shaft)
Array = NDArray[np.float64]

__all__ = ["METRICS_SETTABLE", "compute_metrics", "lag_by_cross_correlation", "transition_delays",
           "validate_metrics_spec", "write_metrics"]


_TOP = ("sample_period", "phases", "tracking", "orbit", "coils", "excursion", "jitter", "health",
        "expect", "max_abs_error_m")
#: the ``[metrics]`` keys a sweep may vary and ``--set metrics.<key>=...`` may set
METRICS_SETTABLE = ("sample_period", "phases")
_EXCURSION = ("name", "signal", "reference", "after", "threshold")
_JITTER = ("name", "signals", "windows")
_HEALTH = ("touchdown", "allow_nonfinite")
_TRACK = ("name", "signal", "reference")
_ORBIT = ("name", "signals", "references", "settle")
_COILS = ("currents", "power", "both_on", "voltages")


def _num(table: Mapping[str, Any], key: str, where: str, *, positive: bool = False,
         nonnegative: bool = False) -> float | None:
    """``table[key]`` as a finite number (``None`` if absent); one line naming the key otherwise."""
    if key not in table:
        return None
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or (positive and v <= 0) or (nonnegative and v < 0):
        need = "a finite number" + (" > 0" if positive else " >= 0" if nonnegative else "")
        raise ScenarioError(f"{where} {key} = {v!r} must be {need}")
    return float(v)


def _tables(spec: Mapping[str, Any], key: str, allowed: Sequence[str]) -> list[Mapping[str, Any]]:
    """The array of tables ``[[metrics.<key>]]``, each checked for unknown keys and a string name."""
    items = spec.get(key, [])
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise ScenarioError(f"[metrics] {key} must be an array of tables ([[metrics.{key}]]), "
                            f"not {type_name(items)}")
    for i, item in enumerate(items):
        check_keys(item, allowed, f"[metrics.{key}] #{i + 1}")
        if "name" in item and not isinstance(item["name"], str):
            raise ScenarioError(f"[metrics.{key}] #{i + 1} name must be a string, not {item['name']!r}")
    return items


def _strings(table: Mapping[str, Any], key: str, where: str) -> list[str]:
    items = table.get(key, [])
    if not isinstance(items, list) or not all(isinstance(x, str) for x in items):
        raise ScenarioError(f"{where} {key} must be an array of column names, not {items!r}")
    return items


def _interval(w: Any, where: str, what: str) -> None:
    """A ``[start, stop]`` pair of finite numbers with stop > start (it may reach past the run:
    a run shortened with ``--set scenario.stop_time`` keeps its ``[metrics]``)."""
    if (not isinstance(w, list) or len(w) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in w)
            or w[1] <= w[0]):
        raise ScenarioError(f"{where}: {w!r} must be {what} with finite numbers, stop > start")


def validate_metrics_spec(spec: Mapping[str, Any], columns: list[str], duration: float | None = None) -> None:
    """Check the ``[metrics]`` table against the schema and the recorded columns: every key
    known, every value of its type, times and thresholds finite, ``sample_period`` > 0 and
    not longer than the run, phases and windows with stop > start.

    Parameters
    ----------
    spec : Mapping
        The ``[metrics]`` table.
    columns : list of str
        The recorded columns (``time`` first).
    duration : float, optional
        The run's length [s] (its ``stop_time``), where known: ``sample_period`` must not be
        longer.

    Raises
    ------
    ScenarioError
        Naming the offending key or column.
    """
    from .status import validate_status_spec

    check_keys(spec, _TOP, "[metrics]")
    validate_status_spec(spec)

    def col(name: Any, where: str) -> None:
        if not isinstance(name, str) or name not in columns:
            raise ScenarioError(f"{where}: '{name}' is not a recorded column{close_matches(str(name), columns)}")

    period = _num(spec, "sample_period", "[metrics]", positive=True)
    if period is not None and duration is not None and period > duration:
        raise ScenarioError(f"[metrics] sample_period = {period:g} s is longer than the run "
                            f"(stop_time {duration:g} s)")
    phases = spec.get("phases", [])
    if not isinstance(phases, list):
        raise ScenarioError(f"[metrics] phases must be an array of [name, start, stop], not {phases!r}")
    for ph in phases:
        if not isinstance(ph, list) or len(ph) != 3 or not isinstance(ph[0], str):
            raise ScenarioError(f"[metrics] phases: {ph!r} must be [name, start, stop] with stop > start")
        _interval(ph[1:], "[metrics] phases", "[name, start, stop]")
    for tr in _tables(spec, "tracking", _TRACK):
        col(tr.get("signal"), "[metrics.tracking] signal")
        col(tr.get("reference"), "[metrics.tracking] reference")
    for orb in _tables(spec, "orbit", _ORBIT):
        for c in _strings(orb, "signals", "[metrics.orbit]") + _strings(orb, "references", "[metrics.orbit]"):
            col(c, "[metrics.orbit]")
        if len(orb.get("signals", [])) != 2 or len(orb.get("references", [])) != 2:
            raise ScenarioError("[metrics.orbit] needs two signals and two references")
        _num(orb, "settle", "[metrics.orbit]", nonnegative=True)
    for ex in _tables(spec, "excursion", _EXCURSION):
        col(ex.get("signal"), "[metrics.excursion] signal")
        col(ex.get("reference"), "[metrics.excursion] reference")
        _num(ex, "after", "[metrics.excursion]", nonnegative=True)
        _num(ex, "threshold", "[metrics.excursion]", positive=True)
    for ji in _tables(spec, "jitter", _JITTER):
        windows = ji.get("windows", [])
        if not isinstance(windows, list):
            raise ScenarioError(f"[metrics.jitter] windows must be an array of [start, stop], not {windows!r}")
        for w in windows:
            _interval(w, "[metrics.jitter] windows", "[start, stop]")
        for c in _strings(ji, "signals", "[metrics.jitter]"):
            col(c, "[metrics.jitter]")
    for key in ("health", "coils"):
        if not isinstance(spec.get(key, {}), dict):
            raise ScenarioError(f"[metrics.{key}] must be a table, not {type_name(spec[key])}")
    health = spec.get("health", {})
    check_keys(health, _HEALTH, "[metrics.health]")
    if "touchdown" in health:
        col(health["touchdown"], "[metrics.health] touchdown")
    for c in _strings(health, "allow_nonfinite", "[metrics.health]"):
        col(c, "[metrics.health] allow_nonfinite")
    coils = spec.get("coils", {})
    check_keys(coils, _COILS, "[metrics.coils]")
    for c in _strings(coils, "currents", "[metrics.coils]") + _strings(coils, "voltages", "[metrics.coils]"):
        col(c, "[metrics.coils]")
    for key in ("power", "both_on"):
        if key in coils:
            col(coils[key], f"[metrics.coils] {key}")


#: Rows of the reference kept on either side of where it moves: outside, the reference is
#: constant and the derivative of its cubic spline decays by 2 - sqrt(3) ~ 0.27 per knot
#: away from the last change, below 1e-36 of the step after 64 knots.
_LAG_MARGIN_ROWS = 64
#: Grid points of ``dr`` per block of the correlation (bounds the memory of the lag metric).
_LAG_BLOCK = 1 << 15


def _moving_spans(t: Array, r: Array, margin: int) -> list[tuple[float, float]]:
    """Time spans ``[a, b]`` where ``r`` changes, widened by ``margin`` rows, merged."""
    moving = np.nonzero(np.diff(r) != 0.0)[0]
    if moving.size == 0:
        return []
    gaps = np.nonzero(np.diff(moving) > 2 * margin)[0]
    starts = np.concatenate([moving[:1], moving[gaps + 1]])
    stops = np.concatenate([moving[gaps], moving[-1:]]) + 1
    n = len(t) - 1
    return [(float(t[max(0, a - margin)]), float(t[min(n, b + margin)]))
            for a, b in zip(starts, stops, strict=True)]


def lag_by_cross_correlation(t: Array, y: Array, r: Array, max_lag: float,
                             resolution: float = 1e-6) -> float:
    """Delay [s] of ``y`` behind ``r`` maximizing the cross-correlation of their rates.

    Both signals are interpolated with cubic splines onto the grid ``t[0] + i resolution``;
    the rates (derivatives) are correlated so that the transitions dominate, and the peak
    is refined by a parabola through its neighbours.  Positive: ``y`` lags ``r``.

    The correlation ``c_k = sum_i y'(g_{i+k}) r'(g_i)`` (``|k| <= max_lag / resolution``) is
    summed only where ``r`` moves (plus :data:`_LAG_MARGIN_ROWS` rows; elsewhere ``r'`` is
    zero up to the spline's decaying ringing, below 1e-36 of a step) and block by block
    (:data:`_LAG_BLOCK` grid points, FFT correlation), so time and memory grow with the
    moving part of the run, not with the whole run times the lags.
    """
    from scipy.signal import correlate

    if len(t) < 4 or np.ptp(r) == 0.0:
        return float("nan")
    t0 = float(t[0])
    step = (t0 + resolution) - t0           # the spacing np.arange(t0, t1, resolution) uses
    size = int(math.ceil((float(t[-1]) - t0) / resolution))   # its length
    n = int(round(max_lag / resolution))
    sy = CubicSpline(t, y)
    sr = CubicSpline(t, r)
    corr = np.zeros(2 * n + 1)
    for a, b in _moving_spans(t, r, _LAG_MARGIN_ROWS):
        lo = max(0, int(math.floor((a - t0) / step)))
        hi = min(size, int(math.ceil((b - t0) / step)) + 1)
        for i0 in range(lo, hi, _LAG_BLOCK):
            i1 = min(hi, i0 + _LAG_BLOCK)
            dr = sr(t0 + np.arange(i0, i1) * step, 1)
            j0, j1 = max(0, i0 - n), min(size, i1 + n)
            dy = np.zeros(i1 - i0 + 2 * n)     # y' on g_{i0-n} ... g_{i1+n-1}, 0 off the grid
            dy[j0 - (i0 - n):j1 - (i0 - n)] = sy(t0 + np.arange(j0, j1) * step, 1)
            corr += correlate(dy, dr, mode="valid", method="fft")
    j = int(np.argmax(corr))
    shift = float(j - n)
    if 0 < j < len(corr) - 1:
        c0, c1, c2 = corr[j - 1], corr[j], corr[j + 1]
        den = c0 - 2.0 * c1 + c2
        if den != 0.0:
            shift += 0.5 * (c0 - c2) / den
    return shift * resolution


def _crossing(t: Array, x: Array, level: float, rising: bool, start: int) -> float:
    """First time after row ``start`` at which ``x`` crosses ``level`` (linear interpolation)."""
    d = (x[start:] - level) if rising else (level - x[start:])
    idx = np.nonzero(d >= 0.0)[0]
    if idx.size == 0:
        return float("nan")
    j = start + int(idx[0])
    if j == 0:
        return float(t[0])
    x0, x1 = x[j - 1], x[j]
    frac = 0.0 if x1 == x0 else (level - x0) / (x1 - x0)
    return float(t[j - 1] + frac * (t[j] - t[j - 1]))


def transition_delays(t: Array, y: Array, r: Array, fractions: tuple[float, ...] = (0.1, 0.5)
                      ) -> list[dict[str, float]]:
    """Per set-point transition of ``r``: delays [s] of ``y`` reaching 10 % and 50 % of the step.

    A transition is a maximal run of rows in which ``r`` changes; its step is from the level
    before to the level after.  Positive delays: ``y`` reaches the level later than ``r``.
    """
    moving = np.abs(np.diff(r)) > 1e-15 * max(1.0, float(np.abs(r).max()))
    out: list[dict[str, float]] = []
    j = 0
    n = len(moving)
    while j < n:
        if not moving[j]:
            j += 1
            continue
        s = j
        while j < n and moving[j]:
            j += 1
        r0, r1 = float(r[s]), float(r[j])
        if r1 == r0:
            continue
        rising = r1 > r0
        entry = {"start_s": float(t[s]), "step": r1 - r0}
        for f in fractions:
            level = r0 + f * (r1 - r0)
            entry[f"delay_{int(round(100 * f))}pct_s"] = (
                _crossing(t, y, level, rising, s) - _crossing(t, r, level, rising, s))
        out.append(entry)
    return out


def _phases(spec: Mapping[str, Any], t: Array) -> list[tuple[str, NDArray[np.bool_]]]:
    phases = [("all", np.ones_like(t, dtype=bool))]
    for name, start, stop in spec.get("phases", []):
        phases.append((str(name), (t >= start - 1e-12) & (t < stop - 1e-12)))
    return phases


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def compute_metrics(data: Mapping[str, Array], spec: Mapping[str, Any]) -> dict[str, Any]:
    """Metrics of one run (see the module docstring); returns a JSON-ready dict."""
    t = np.asarray(data["time"])
    out: dict[str, Any] = {}
    Ta = float(spec.get("sample_period", 0.0))
    phases = _phases(spec, t)
    for tr in spec.get("tracking", []):
        y = np.asarray(data[tr["signal"]])
        r = np.asarray(data[tr["reference"]])
        res: dict[str, Any] = {}
        delays = transition_delays(t, y, r)
        for name, mask in phases:
            m = mask                          # the reference output is r(t) at every row
            if m.sum() < 2:
                continue
            e = y[m] - r[m]
            span = float(np.ptp(r[m]))
            entry = {"max_abs_error_m": float(np.abs(e).max()),
                     "rms_error_m": float(np.sqrt(np.mean(e ** 2))),
                     "final_abs_error_m": float(abs(e[-1]))}
            if span > 0.0:
                over = max(float(y[m].max() - r[m].max()), float(r[m].min() - y[m].min()), 0.0)
                entry["overshoot_m"] = over
                entry["overshoot_percent_of_range"] = 100.0 * over / span
                lag = lag_by_cross_correlation(t[m], y[m], r[m], max_lag=3.0 * (Ta or 1e-3))
                entry["lag_s"] = _finite(lag)
            inside = [d for d in delays if m[np.searchsorted(t, d["start_s"])]]
            if inside:
                for key in ("delay_10pct_s", "delay_50pct_s"):
                    vals = [d[key] for d in inside if math.isfinite(d[key])]
                    entry[f"mean_{key}"] = float(np.mean(vals)) if vals else None
                entry["transitions"] = len(inside)
            res[name] = entry
        out[f"tracking_{tr.get('name', tr['signal'])}"] = res
    for orb in spec.get("orbit", []):
        s1, s2 = (np.asarray(data[c]) for c in orb["signals"])
        r1, r2 = (np.asarray(data[c]) for c in orb["references"])
        err = np.hypot(s1 - r1, s2 - r2)
        settle = float(orb.get("settle", 0.0))
        m = t >= settle - 1e-12
        out[f"orbit_{orb.get('name', 'orbit')}"] = {
            "settle_s": settle,
            "steady_max_error_m": float(err[m].max()) if m.any() else None,
            "steady_rms_error_m": float(np.sqrt(np.mean(err[m] ** 2))) if m.any() else None,
            "max_error_m": float(err.max()),
        }
    for ex in spec.get("excursion", []):
        e = np.asarray(data[ex["signal"]]) - np.asarray(data[ex["reference"]])
        after = float(ex.get("after", 0.0))
        thr = float(ex.get("threshold", 1e-6))
        m = t >= after - 1e-12
        err = np.abs(e[m])
        tm = t[m]
        above = np.nonzero(~(err < thr))[0]      # NaN counts as not recovered
        if above.size == 0:
            recovery = 0.0
        elif above[-1] == len(err) - 1:
            recovery = None
        else:
            recovery = float(tm[above[-1] + 1] - after)
        out[f"excursion_{ex.get('name', ex['signal'])}"] = {
            "after_s": after, "threshold_m": thr,
            "peak_abs_error_m": _finite(float(np.nanmax(err))) if err.size else None,
            "recovery_time_s": recovery}
    for ji in spec.get("jitter", []):
        windows = ji.get("windows") or [[-np.inf, np.inf]]
        on_grid = np.ones_like(t, dtype=bool)
        if Ta > 0.0:
            k = t / Ta
            on_grid = np.abs(k - np.round(k)) < 1e-6
        res_j = {}
        for c in ji["signals"]:
            x = np.asarray(data[c])
            diffs = [np.diff(x[(t >= a - 1e-12) & (t < b - 1e-12) & on_grid]) for a, b in windows]
            d = np.concatenate(diffs) if diffs else np.zeros(0)
            res_j[c] = float(np.sqrt(np.mean(d ** 2))) if d.size else None
        vals = [v for v in res_j.values() if v is not None]
        out[f"jitter_{ji.get('name', 'signals')}"] = {"rms_step_change": res_j,
                                                       "max_rms_step_change": max(vals) if vals else None}
    health = spec.get("health")
    if health is not None:
        allowed = set(health.get("allow_nonfinite", []))
        bad = [c for c, x in data.items() if c not in allowed and not np.all(np.isfinite(x))]
        entry_h: dict[str, Any] = {"nonfinite_columns": bad}
        if "touchdown" in health:
            td = np.asarray(data[health["touchdown"]]) > 0.5
            entry_h["first_touchdown_s"] = float(t[np.argmax(td)]) if td.any() else None
            entry_h["touchdown_time_s"] = float(np.sum(np.diff(t)[td[1:]]))
        out["health"] = entry_h
    coils = spec.get("coils", {})
    if coils:
        res = {}
        for name, mask in phases:
            entry: dict[str, Any] = {}
            if coils.get("currents"):
                entry["peak_current_A"] = {c: float(np.abs(np.asarray(data[c])[mask]).max())
                                           for c in coils["currents"]}
                entry["peak_current_max_A"] = max(entry["peak_current_A"].values())
            if coils.get("voltages"):
                entry["peak_voltage_V"] = {c: float(np.abs(np.asarray(data[c])[mask]).max())
                                           for c in coils["voltages"]}
                entry["peak_voltage_max_V"] = max(entry["peak_voltage_V"].values())
            if "power" in coils:
                p = np.asarray(data[coils["power"]])
                # P_loss at t_j belongs to the step ending at t_j (inputs held over it)
                dt = np.diff(t)
                idx = np.nonzero(mask[1:])[0] + 1
                entry["joule_energy_J"] = float(np.sum(p[idx] * dt[idx - 1]))
            res[name] = entry
        if "both_on" in coils:
            res["subsamples_with_both_coils_on"] = int(np.asarray(data[coils["both_on"]])[-1])
        out["coils"] = res
    return out


def write_metrics(metrics: Mapping[str, Any], path: Path) -> Path:
    """Write metrics as indented JSON; returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return path
