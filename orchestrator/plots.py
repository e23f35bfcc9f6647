"""Figures laid out like the paper's Figs. 2-4 (PNG, matplotlib, units on every axis)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from maglev_shaft.arrays import Array

__all__ = ["PLOT_KINDS", "SWEEP_METRICS", "pyplot", "plot_fig2", "plot_fig3", "plot_fig4", "plot_run", "plot_sweep",
           "plot_timeseries", "sweep_metric_columns", "validate_plot_spec"]

Data = Mapping[str, Array]
UM = 1e6


def pyplot():  # noqa: ANN201 - matplotlib.pyplot, imported on first use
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
    a1.set_ylabel(r"$Y_{ref}$, $Y$ in µm")
    a1.set_ylim(-150, 150)
    a1.legend(loc="upper right")
    a1.grid(alpha=0.3)
    a2.plot(t, data["controller.i_vy_p"], "r", lw=1.0, label=r"$i_{v,y,p}$", drawstyle="steps-post")
    a2.plot(t, data["controller.i_vy_n"], "g", lw=1.0, label=r"$i_{v,y,n}$", drawstyle="steps-post")
    a2.set_ylabel(r"$i_{v,y,p}$, $i_{v,y,n}$ in A")
    a2.set_xlabel("t in s")
    a2.legend(loc="upper right")
    a2.grid(alpha=0.3)
    for ax in (a1, a2):
        _switch_lines(ax, events)
    if title:
        a1.set_title(title)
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
        ax.set_xlabel(r"$Z_{ref}$, $Z_{m,v}$ in µm")
        ax.set_ylabel(r"$Y_{ref}$, $Y_{m,v}$ in µm")
        ax.set_xlim(-120, 120)
        ax.set_ylim(-120, 120)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(name)
        ax.legend(loc="upper right", fontsize=8)
    ax = fig.add_subplot(gs[1, :])
    d = runs[current_run]
    ax.plot(d["time"], d["controller.i_vy_p"], "r", lw=0.9, label=r"$i_{v,y,p}$", drawstyle="steps-post")
    ax.plot(d["time"], d["controller.i_vy_n"], "g", lw=0.9, label=r"$i_{v,y,n}$", drawstyle="steps-post")
    ax.set_xlabel("t in s")
    ax.set_ylabel(r"$i_{v,y,p}$, $i_{v,y,n}$ in A")
    ax.set_title(f"currents, {current_run}")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_fig4(data: Data, path: Path, title: str = "") -> Path:
    """Fig. 4: ``X_ref``, ``X`` [um]; ``i_x_p``, ``i_x_n`` [A]; ``u_x_p``, ``u_x_n`` [V]."""
    plt = pyplot()
    t = data["time"]
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    a1.plot(t, data["controller.X_ref"] * UM, "k--", lw=1.0, label=r"$X_{ref}$", drawstyle="steps-post")
    a1.plot(t, data["plant.X"] * UM, "b", lw=1.2, label=r"$X$")
    a1.set_ylabel(r"$X_{ref}$, $X$ in µm")
    a2.plot(t, data["plant.i_x_p"], "r", lw=1.0, label=r"$i_{x,p}$")
    a2.plot(t, data["plant.i_x_n"], "g", lw=1.0, label=r"$i_{x,n}$")
    a2.set_ylabel(r"$i_{x,p}$, $i_{x,n}$ in A")
    a3.plot(t, data["controller.u_x_p"], "r", lw=1.0, label=r"$V_{x,p}$", drawstyle="steps-post")
    a3.plot(t, data["controller.u_x_n"], "g", lw=1.0, label=r"$V_{x,n}$", drawstyle="steps-post")
    a3.set_ylabel(r"$V_{x,p}$, $V_{x,n}$ in V")
    a3.set_ylim(-320, 320)
    a3.set_xlabel("t in s")
    for ax in (a1, a2, a3):
        ax.legend(loc="upper right")
        ax.grid(alpha=0.3)
    if title:
        a1.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


_UNIT_SCALE = {"m": (UM, "µm"), "rad": (1e3, "mrad")}


def plot_timeseries(data: Data, path: Path, title: str = "",
                    units: Mapping[str, str] | None = None, max_panels: int = 8,
                    columns: Sequence[str] | None = None, events: Sequence[float] = ()) -> Path:
    """Generic plot: one panel per column (``columns``, else the first ``max_panels``
    recorded), units on the axes."""
    plt = pyplot()
    cols = list(columns) if columns else [c for c in data if c != "time"][:max_panels]
    units = units or {}
    fig, axes = plt.subplots(len(cols), 1, figsize=(8, 1.8 * len(cols) + 1), sharex=True, squeeze=False)
    for ax, c in zip(axes[:, 0], cols, strict=True):
        unit = units.get(c, "")
        scale, shown = _UNIT_SCALE.get(unit, (1.0, unit))
        ax.plot(data["time"], np.asarray(data[c]) * scale, lw=1.0)
        ax.set_ylabel(f"{c}\nin {shown}" if shown else c, fontsize=8)
        ax.grid(alpha=0.3)
        _switch_lines(ax, events)
    axes[-1, 0].set_xlabel("t in s")
    if title:
        axes[0, 0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


PLOT_KINDS = ("fig2", "fig3", "fig4", "timeseries")


def plot_run(kind: str, data: Data, path: Path, title: str = "", events: Sequence[float] = (),
             units: Mapping[str, str] | None = None, columns: Sequence[str] | None = None) -> Path:
    """Plot one run with the layout ``kind`` (one of :data:`PLOT_KINDS`); ``columns`` selects
    the panels of ``timeseries``."""
    if kind == "fig2":
        return plot_fig2(data, path, title, events)
    if kind == "fig3":
        return plot_fig3({title or "run": data}, path)
    if kind == "fig4":
        return plot_fig4(data, path, title)
    if kind == "timeseries":
        return plot_timeseries(data, path, title, units, columns=columns, events=events)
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


def plot_sweep(rows: Sequence[Mapping[str, object]], variables: Sequence[str], path: Path,
               title: str = "", summary: Sequence[str] = ()) -> Path | None:
    """The swept metrics vs the first swept variable, one line per value of the others.

    One panel per metric (:func:`sweep_metric_columns`, units from the column's suffix: ``_m``
    in µm, ``_s`` in ms, ``_A``, ``_V``, ``_J``); a run whose status is not ``ok`` is a red
    cross at its parameter value (its metrics, if any, are not drawn).  Random samples of
    more than one variable are drawn as points against the first variable.

    Returns
    -------
    Path or None
        ``path``, or None if there is nothing to draw (no rows, no numeric variable or metric).
    """
    if not rows or not variables:
        return None
    x_name, others = variables[0], list(variables[1:])
    xs = np.array([_number(r.get(x_name)) for r in rows])
    metrics = sweep_metric_columns(rows, summary)
    if not metrics or not np.isfinite(xs).any():
        return None
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        groups.setdefault(tuple(r.get(o) for o in others), []).append(i)
    as_lines = len(groups) <= 8 and all(len(set(xs[idx])) == len(idx) for idx in groups.values())
    plt = pyplot()
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 2.6 * len(metrics) + 0.6), sharex=True,
                             squeeze=False)
    ok = np.array([r.get("status") == "ok" for r in rows])
    for ax, col in zip(axes[:, 0], metrics, strict=True):
        scale, unit = next(((s, u) for suffix, s, u in _METRIC_UNITS if col.endswith(suffix)), (1.0, ""))
        ys = np.array([_number(r.get(col)) for r in rows]) * scale
        for key, idx in groups.items():
            idx = sorted(idx, key=lambda i: xs[i])
            good = [i for i in idx if ok[i]]
            label = ", ".join(f"{o} = {v}" for o, v in zip(others, key, strict=True)) or None
            ax.plot(xs[good], ys[good], "o-" if as_lines else "o", ms=4, label=label)
        bad = ~ok
        if bad.any():       # at the bottom of the panel: such runs have no meaningful metric
            ax.plot(xs[bad], np.full(int(bad.sum()), 0.04), "rx", ms=7, label="not ok (status)",
                    transform=ax.get_xaxis_transform())
        ax.set_ylabel(f"{col}\nin {unit}" if unit else col, fontsize=8)
        ax.grid(alpha=0.3)
        if ax is axes[0, 0] and (others or bad.any()):
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel(x_name)
    if title:
        axes[0, 0].set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
