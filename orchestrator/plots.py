"""Figures laid out like the paper's Figs. 2-4 (PNG, matplotlib, units on every axis)."""
from __future__ import annotations

import textwrap
from collections.abc import Collection
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["PLOT_KINDS", "SAMPLED_MODELS", "SWEEP_METRICS", "fig4_limits", "held_columns", "metric_label",
           "pyplot", "plot_fig2", "plot_fig3", "plot_fig4", "plot_run", "plot_sweep", "plot_timeseries",
           "sweep_axis_labels", "sweep_metric_columns", "validate_plot_spec"]

Data = Mapping[str, NDArray[np.float64]]
UM = 1e6


def pyplot():  # matplotlib.pyplot, imported on first use
    """:mod:`matplotlib.pyplot` on the non-interactive Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _switch_lines(ax, events: Sequence[float]) -> None:
    for t in events:
        ax.axvline(t, color="0.5", lw=0.8, ls=":")


def plot_fig2(data: Data, path: Path, title: str = "", events: Sequence[float] = ()) -> Path:
    """Fig. 2: ``Y_ref``, ``Y`` [um] and ``i_vy_p``, ``i_vy_n`` [A] over time [s]."""
    plt = pyplot()
    t = data["time"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(t, data["controller.Y_ref"] * UM, "k--", lw=1.0, label=r"$Y_{ref}$", drawstyle="steps-post")
    a1.plot(t, data["plant.Y"] * UM, "b", lw=1.2, label=r"$Y$")
    a1.set_ylabel(r"$Y_{ref}$, $Y$ [µm]")
    a1.set_ylim(-150, 150)
    a1.legend(loc="lower right", fontsize=8, ncols=2)          # below the -100 um holds
    a1.grid(alpha=0.3)
    a2.plot(t, data["controller.i_vy_p"], "r", lw=1.0, label=r"$i_{v,y,p}$", drawstyle="steps-post")
    a2.plot(t, data["controller.i_vy_n"], "g", lw=1.0, label=r"$i_{v,y,n}$", drawstyle="steps-post")
    a2.set_ylabel(r"$i_{v,y,p}$, $i_{v,y,n}$ [A]")
    a2.set_xlabel("time [s]")
    _headroom(a2)
    a2.legend(loc="upper right", fontsize=8, ncols=2)
    a2.grid(alpha=0.3)
    for ax in (a1, a2):
        _switch_lines(ax, events)
    if title:
        a1.set_title(textwrap.fill(title, 85), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_fig3(runs: Mapping[str, Data], path: Path, current_run: str | None = None) -> Path:
    """Fig. 3: orbits ``(Z_mv, Y_mv)`` vs ``(Z_ref, Y_ref)`` [um] per run, and the currents [A]."""
    plt = pyplot()
    names = list(runs)
    current_run = current_run or names[0]
    fig = plt.figure(figsize=(4.2 * len(names), 8))
    gs = fig.add_gridspec(2, len(names), height_ratios=[1.3, 1])
    for j, name in enumerate(names):
        d = runs[name]
        ax = fig.add_subplot(gs[0, j])
        ax.plot(d["controller.Z_ref"] * UM, d["controller.Y_ref"] * UM, "k--", lw=0.9,
                label=r"$(Z_{ref}, Y_{ref})$")
        ax.plot(d["plant.Z_mv"] * UM, d["plant.Y_mv"] * UM, "b", lw=0.8, label=r"$(Z_{m,v}, Y_{m,v})$")
        ax.set_xlabel(r"$Z_{ref}$, $Z_{m,v}$ [µm]")
        ax.set_ylabel(r"$Y_{ref}$, $Y_{m,v}$ [µm]")
        ax.set_xlim(-120, 120)
        ax.set_ylim(-120, 120)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(textwrap.fill(name, 40), fontsize=8)
        ax.legend(loc="upper right", fontsize=7)
    ax = fig.add_subplot(gs[1, :])
    d = runs[current_run]
    ax.plot(d["time"], d["controller.i_vy_p"], "r", lw=0.9, label=r"$i_{v,y,p}$", drawstyle="steps-post")
    ax.plot(d["time"], d["controller.i_vy_n"], "g", lw=0.9, label=r"$i_{v,y,n}$", drawstyle="steps-post")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$i_{v,y,p}$, $i_{v,y,n}$ [A]")
    ax.set_title(textwrap.fill(f"currents, {current_run}", 40 * len(names)), fontsize=8)
    _headroom(ax)
    ax.legend(loc="upper right", fontsize=8, ncols=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _headroom(ax, share: float = 0.25) -> None:
    """Extend the y-range upwards by ``share`` of it: room for a legend above the data."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + share * (hi - lo))


_FIG4_PANELS = (("controller.X_ref", "plant.X"), ("plant.i_x_p", "plant.i_x_n"),
                ("controller.u_x_p", "controller.u_x_n"))


def fig4_limits(runs: Sequence[Data]) -> list[tuple[float, float]]:
    """One y-range per panel of :func:`plot_fig4` that holds every run of ``runs`` (for panels
    compared side by side), with the headroom of the legends."""
    out = []
    for j, cols in enumerate(_FIG4_PANELS):
        scale = UM if j == 0 else 1.0
        vals = np.concatenate([np.asarray(d[c], dtype=float) * scale for d in runs for c in cols])
        vals = vals[np.isfinite(vals)]
        lo, hi = (float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0)
        pad = 0.05 * (hi - lo or 1.0)
        out.append((lo - pad, hi + pad + 0.25 * (hi - lo + 2 * pad)))
    return out


def plot_fig4(data: Data, path: Path, title: str = "",
              ylims: Sequence[tuple[float, float]] | None = None) -> Path:
    """Fig. 4: ``X_ref``, ``X`` [um]; ``i_x_p``, ``i_x_n`` [A]; ``u_x_p``, ``u_x_n`` [V].

    ``ylims``: the three panels' y-ranges (:func:`fig4_limits`, to compare runs side by side)."""
    plt = pyplot()
    t = data["time"]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    a1.plot(t, data["controller.X_ref"] * UM, "k--", lw=1.0, label=r"$X_{ref}$", drawstyle="steps-post")
    a1.plot(t, data["plant.X"] * UM, "b", lw=1.2, label=r"$X$")
    a1.set_ylabel(r"$X_{ref}$, $X$ [µm]")
    a2.plot(t, data["plant.i_x_p"], "r", lw=1.0, label=r"$i_{x,p}$")
    a2.plot(t, data["plant.i_x_n"], "g", lw=1.0, label=r"$i_{x,n}$")
    a2.set_ylabel(r"$i_{x,p}$, $i_{x,n}$ [A]")
    a3.plot(t, data["controller.u_x_p"], "r", lw=1.0, label=r"$V_{x,p}$", drawstyle="steps-post")
    a3.plot(t, data["controller.u_x_n"], "g", lw=1.0, label=r"$V_{x,n}$", drawstyle="steps-post")
    a3.set_ylabel(r"$V_{x,p}$, $V_{x,n}$ [V]")
    a3.set_ylim(-320, 320)
    a3.set_xlabel("time [s]")
    for j, ax in enumerate((a1, a2, a3)):
        if ylims is not None:
            ax.set_ylim(*ylims[j])
        elif j < 2:
            _headroom(ax)
        ax.legend(loc="upper right", fontsize=8, ncols=2)
        ax.grid(alpha=0.3)
    if title:
        a1.set_title(textwrap.fill(title, 85), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


_UNIT_SCALE = {"m": (UM, "µm"), "rad": (1e3, "mrad")}
#: Model names of FMUs that sample: their outputs are held over a sampling period (zero-order
#: hold), so they are drawn as steps.
SAMPLED_MODELS: tuple[str, ...] = ("ShaftControllerCurrent", "ShaftControllerVoltage", "ShaftControllerPID")


def held_columns(columns: Sequence[str], model_names: Mapping[str, str]) -> set[str]:
    """The columns of instances whose FMU samples (:data:`SAMPLED_MODELS`; ``model_names``:
    ``{instance: model name}``): drawn as steps by :func:`plot_timeseries`."""
    sampled = {inst for inst, model in model_names.items() if model in SAMPLED_MODELS}
    return {c for c in columns if c.partition(".")[0] in sampled}


def _panels(cols: Sequence[str], present: Sequence[str]) -> list[list[str]]:
    """Columns grouped into panels: a measured signal with its reference (``plant.Y`` with
    ``controller.Y_ref``, also when only one of them was asked for in ``cols``)."""
    by_base: dict[str, list[str]] = {}
    for c in present:
        by_base.setdefault(c.rpartition(".")[2], []).append(c)
    panels: list[list[str]] = []
    placed: set[str] = set()
    for c in cols:
        if c in placed:
            continue
        base = c.rpartition(".")[2]
        if base.endswith("_ref"):
            measured = [m for m in by_base.get(base[:-4], []) if m not in placed]
            group = [*measured[:1], c]
        else:
            group = [c, *[r for r in by_base.get(base + "_ref", []) if r not in placed][:1]]
        placed.update(group)
        panels.append(group)
    return panels


def plot_timeseries(data: Data, path: Path, title: str = "",
                    units: Mapping[str, str] | None = None, max_panels: int = 8,
                    columns: Sequence[str] | None = None, events: Sequence[float] = (),
                    held: Collection[str] = ()) -> Path:
    """Generic plot: one panel per column (``columns``, else the first ``max_panels``
    recorded), units on the axes.

    A measured signal and its reference share a panel (``plant.Y`` over ``controller.Y_ref``,
    the reference dashed); the columns in ``held`` (outputs of a sampling controller,
    :func:`held_columns`) are drawn as steps; lengths in µm, angles in mrad.
    """
    plt = pyplot()
    present = [c for c in data if c != "time"]
    cols = list(columns) if columns else present[:max_panels]
    units = units or {}
    panels = _panels(cols, present)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.8 * len(panels) + 1), sharex=True, squeeze=False)
    for ax, group in zip(axes[:, 0], panels, strict=True):
        shown_units = []
        for j, c in enumerate(group):
            unit = units.get(c, "")
            scale, shown = _UNIT_SCALE.get(unit, (1.0, unit))
            shown_units.append(shown)
            is_ref = len(group) > 1 and c.endswith("_ref")
            ax.plot(data["time"], np.asarray(data[c]) * scale, lw=1.0,
                    ls="--" if is_ref else "-", color="k" if is_ref else f"C{j}",
                    drawstyle="steps-post" if c in held else "default",
                    label=("reference " if is_ref else "measured " if len(group) > 1 else "") + c)
        unit_text = shown_units[0] if len(set(shown_units)) == 1 else ", ".join(shown_units)
        name = " / ".join(c.rpartition(".")[2] for c in group)
        ax.set_ylabel(f"{name} [{unit_text}]" if unit_text else name, fontsize=8)
        if len(group) > 1:
            ax.legend(fontsize=7, loc="best")
        else:
            ax.set_title(group[0], fontsize=8, loc="left")
        ax.grid(alpha=0.3)
        _switch_lines(ax, events)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        fig.suptitle(textwrap.fill(title, 90), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


PLOT_KINDS = ("fig2", "fig3", "fig4", "timeseries")


def plot_run(kind: str, data: Data, path: Path, title: str = "", events: Sequence[float] = (),
             units: Mapping[str, str] | None = None, columns: Sequence[str] | None = None,
             held: Collection[str] = ()) -> Path:
    """Plot one run with the layout ``kind`` (one of :data:`PLOT_KINDS`); ``columns`` selects
    the panels of ``timeseries``, ``held`` its columns drawn as steps."""
    if kind == "fig2":
        return plot_fig2(data, path, title, events)
    if kind == "fig3":
        return plot_fig3({title or "run": data}, path)
    if kind == "fig4":
        return plot_fig4(data, path, title)
    if kind == "timeseries":
        return plot_timeseries(data, path, title, units, columns=columns, events=events, held=held)
    raise ValueError(f"unknown plot kind {kind!r}; known: {', '.join(PLOT_KINDS)}")


#: Keys of a scenario's ``[plot]`` table.
PLOT_KEYS = ("kind", "columns")
#: The recorded columns each fixed layout draws (``timeseries`` draws any).
_LAYOUT_COLUMNS: dict[str, tuple[str, ...]] = {
    "fig2": ("controller.Y_ref", "plant.Y", "controller.i_vy_p", "controller.i_vy_n"),
    "fig3": ("controller.Z_ref", "controller.Y_ref", "plant.Z_mv", "plant.Y_mv",
             "controller.i_vy_p", "controller.i_vy_n"),
    "fig4": ("controller.X_ref", "plant.X", "plant.i_x_p", "plant.i_x_n", "controller.u_x_p",
             "controller.u_x_n"),
}


def validate_plot_spec(spec: Mapping[str, object], columns: Sequence[str]) -> None:
    """Check a scenario's ``[plot]`` table before the run (keys, ``kind``, ``columns``).

    Raises
    ------
    ScenarioError
        Naming the unknown key or kind (with close matches) or the column that is not recorded.
    """
    from .errors import ScenarioError
    from .schema import check_keys, close_matches as close

    check_keys(spec, PLOT_KEYS, "[plot]")
    kind = spec.get("kind", "timeseries")
    if not isinstance(kind, str) or kind not in PLOT_KINDS:
        raise ScenarioError(f"[plot] kind {kind!r} is not a plot kind"
                            f"{close(str(kind), PLOT_KINDS) or '; kinds: ' + ', '.join(PLOT_KINDS)}")
    wanted = spec.get("columns")
    if wanted is not None:
        if not isinstance(wanted, list) or not wanted or not all(isinstance(c, str) for c in wanted):
            raise ScenarioError("[plot] columns must be a non-empty array of recorded column names")
        if kind != "timeseries":
            raise ScenarioError(f"[plot] columns selects the panels of kind 'timeseries', not of {kind!r}")
    for c in list(wanted or ()) + list(_LAYOUT_COLUMNS.get(kind, ())):
        if c not in columns:
            why = "" if wanted and c in wanted else f" (drawn by [plot] kind {kind!r})"
            raise ScenarioError(f"[plot] column '{c}'{why} is not recorded{close(c, columns)}")


# ----------------------------------------------------------------------------- sweeps
#: Metrics drawn by :func:`plot_sweep` when present, in this order (patterns of the table's
#: flattened metric columns); then the sweep's own summary columns.
SWEEP_METRICS: tuple[str, ...] = ("tracking_*.all.max_abs_error_m", "orbit_*.steady_max_error_m",
                                  "tracking_*.hold.max_abs_error_m", "coils.all.peak_current_max_A",
                                  "coils.all.peak_voltage_max_V")

_METRIC_UNITS: tuple[tuple[str, float, str], ...] = (("_m", UM, "µm"), ("_s", 1e3, "ms"), ("_A", 1.0, "A"),
                                                     ("_V", 1.0, "V"), ("_J", 1.0, "J"), ("_W", 1.0, "W"))


def _number(v: object) -> float:
    """A table cell as a float (booleans 0/1); NaN for text and empty cells."""
    return float(v) if isinstance(v, (int, float)) else np.nan


def sweep_metric_columns(rows: Sequence[Mapping[str, object]], summary: Sequence[str] = (),
                         limit: int = 4) -> list[str]:
    """The metric columns :func:`plot_sweep` draws: :data:`SWEEP_METRICS` found in ``rows``
    with a finite value, then the ``summary`` columns, at most ``limit``."""
    import fnmatch

    columns = list(rows[0]) if rows else []
    out: list[str] = []
    for pattern in tuple(SWEEP_METRICS) + tuple(summary):
        for c in fnmatch.filter(columns, pattern):
            if c not in out and any(np.isfinite(_number(r.get(c))) for r in rows):
                out.append(c)
    return out[:limit]


_METRIC_NAMES: tuple[tuple[str, str], ...] = (
    (r"^tracking_(?P<s>.+)\.(?P<ph>[^.]+)\.max_abs_error_m$", "max |{s} - {s}_ref|, {ph}"),
    (r"^tracking_(?P<s>.+)\.(?P<ph>[^.]+)\.rms_error_m$", "rms of {s} - {s}_ref, {ph}"),
    (r"^orbit_(?P<s>.+)\.steady_max_error_m$", "steady orbit error {s}, max"),
    (r"^coils\.(?P<ph>[^.]+)\.peak_current_max_A$", "peak coil current, {ph}"),
    (r"^coils\.(?P<ph>[^.]+)\.peak_voltage_max_V$", "peak coil voltage, {ph}"),
)


def metric_label(column: str) -> tuple[str, float, str]:
    """``(label, scale, unit)`` of a sweep table's metric column: ``tracking_Y.all.max_abs_error_m``
    is ``("max |Y - Y_ref|, all", 1e6, "µm")``; others keep their name, the unit from the suffix."""
    import re

    scale, unit = next(((s, u) for suffix, s, u in _METRIC_UNITS if column.endswith(suffix)), (1.0, ""))
    for pattern, text in _METRIC_NAMES:
        m = re.match(pattern, column)
        if m:
            return text.format(**m.groupdict()).replace(", all", ""), scale, unit
    return column, scale, unit


def plot_sweep(rows: Sequence[Mapping[str, object]], variables: Sequence[str], path: Path,
               title: str = "", summary: Sequence[str] = (),
               variable_units: Mapping[str, str] | None = None,
               value_names: Mapping[str, Mapping[object, str]] | None = None) -> Path | None:
    """The swept metrics vs the first swept variable, one line per value of the others.

    One panel per metric (:func:`sweep_metric_columns`, labelled by :func:`metric_label`:
    ``_m`` in µm, ``_s`` in ms, ``_A``, ``_V``, ``_J``), on a log axis where the values span
    more than a decade and a half.  A run whose status is not ``ok`` is a red cross where its
    metric lies, or, without a finite value, in a marker row at the top of the panel, with
    its status in the legend.  ``variable_units`` gives the units of the swept variables (the
    first is drawn in ms for ``s``, µm for ``m``), ``value_names`` the names of values of a
    variable (an Enumeration's items: ``{"controller.discretization": {0: "mean_value", ...}}``).
    Random samples of more than one variable are drawn as points against the first variable.

    Returns
    -------
    Path or None
        ``path``, or None if there is nothing to draw (no rows, no numeric variable or metric).
    """
    if not rows or not variables:
        return None
    variable_units = variable_units or {}
    value_names = value_names or {}
    x_name, others = variables[0], list(variables[1:])
    x_unit = variable_units.get(x_name, "")
    x_scale, x_shown = {"s": (1e3, "ms"), "m": (UM, "µm")}.get(x_unit, (1.0, x_unit))
    xs = np.array([_number(r.get(x_name)) for r in rows]) * x_scale
    metrics = sweep_metric_columns(rows, summary)
    if not metrics or not np.isfinite(xs).any():
        return None
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        groups.setdefault(tuple(r.get(o) for o in others), []).append(i)
    as_lines = len(groups) <= 8 and all(len(set(xs[idx])) == len(idx) for idx in groups.values())

    def short(name: str) -> str:
        return name.rpartition(".")[2]

    def shown(name: str, value: object) -> str:
        names = value_names.get(name, {})
        for key in (value, int(value) if isinstance(value, float) and value.is_integer() else value):
            if key in names:
                return names[key]
        return str(value)

    plt = pyplot()
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 2.8 * len(metrics) + 0.8), sharex=True,
                             squeeze=False)
    status = [str(r.get("status") or "unknown") for r in rows]
    ok = np.array([s == "ok" for s in status])
    for ax, col in zip(axes[:, 0], metrics, strict=True):
        label, scale, unit = metric_label(col)
        ys = np.array([_number(r.get(col)) for r in rows]) * scale
        for key, idx in groups.items():
            idx = sorted(idx, key=lambda i: xs[i])
            good = [i for i in idx if ok[i]]
            name = ", ".join(f"{short(o)} = {shown(o, v)}" for o, v in zip(others, key, strict=True)) or None
            ax.plot(xs[good], ys[good], "o-" if as_lines else "o", ms=4, label=name)
        finite = ys[np.isfinite(ys)]
        if finite.size and finite.min() > 0 and finite.max() / finite.min() > 30:
            ax.set_yscale("log")
        for st in sorted({s for s in status if s != "ok"}):
            bad = np.array([s == st for s in status])
            at = bad & np.isfinite(ys)
            if at.any():         # where the metric lies
                ax.plot(xs[at], ys[at], "x", color="red", ms=8, mew=2, label=f"not ok: {st}")
            row = bad & ~np.isfinite(ys)
            if row.any():        # no value: a marker row at the top, never at 0
                ax.plot(xs[row], np.full(int(row.sum()), 0.95), "v", color="red", ms=7,
                        transform=ax.get_xaxis_transform(), label=f"not ok: {st} (no value)")
        ax.set_ylabel(f"{label} [{unit}]" if unit else label, fontsize=8)
        ax.grid(alpha=0.3, which="both")
        if others or not ok.all():
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel(f"{short(x_name)} [{x_shown}]" if x_shown else short(x_name))
    if title:
        fig.suptitle(textwrap.fill(title, 90), fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep_axis_labels(variables: Sequence[str], targets: Sequence[str],
                      fmus: Mapping[str, Path]) -> tuple[dict[str, str], dict[str, dict[object, str]]]:
    """Units and value names of a sweep's variables for :func:`plot_sweep`, from the FMUs'
    model descriptions: a variable named like a target (``controller.discretization``) or like
    the parameter of one (``Ta`` for ``controller.Ta``) takes that parameter's unit, and an
    Enumeration's values its item names."""
    from .fmu_interface import read_interface

    units: dict[str, str] = {}
    names: dict[str, dict[object, str]] = {}
    for v in variables:
        candidates = [v] if "." in v else [t for t in targets if t.rpartition(".")[2] == v]
        for target in candidates:
            inst, _, pname = target.partition(".")
            if inst not in fmus:
                continue
            var = read_interface(fmus[inst]).variables.get(pname)
            if var is None:
                continue
            if var.unit:
                units[v] = var.unit
            if var.items:
                names[v] = {value: item for item, value in var.items}
            break
    return units, names
