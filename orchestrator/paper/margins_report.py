"""The stability-margin section of ``orchestrate paper`` (docs/design.md section 11): ISO 14839-3
peaks and zones per bearing axis of each controller, the check of the measurement against the
closed form of the flatness controller's loop, and how the margins move with ``s0``, the
observer rate and ``Ta``.  Everything measured with :func:`orchestrator.paper.margins.measure_margins`;
results in ``<out>/margins/``."""
from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from maglev_control.pid_loop import iso_zone

from .margins import AXES, MarginsResult, measure_margins, write_margins

__all__ = ["MARGIN_RUNS", "SECTION_FILE", "STUDY_RUNS", "margins_section", "saved_margins_section"]

log = logging.getLogger(__name__)

#: (label, scenario, amplitudes): each controller at the settings of its scenario; the current
#: flatness controllers at two amplitudes (linearity, and the closed-form check at the smaller one)
MARGIN_RUNS: tuple[tuple[str, str, tuple[float, ...]], ...] = (
    ("ShaftControllerCurrent, mean-value (fig2-mean)", "fig2-mean", (2.0, 1.0)),
    ("ShaftControllerCurrent, quasi-continuous (fig2-quasi)", "fig2-quasi", (2.0, 1.0)),
    ("ShaftControllerVoltage (fig4, Ta = 0.5 ms)", "fig4", (2.0, 1.0)),
    ("ShaftControllerPID at its defaults (fig2-pid)", "fig2-pid", (2.0,)),
)
#: (label, overrides of fig2-mean): the mean-value current controller at rest
STUDY_RUNS: tuple[tuple[str, Mapping[str, str | float]], ...] = (
    ("s0 = 300 rad/s, s_obs = 2.5 s0", {"controller.s0": 300.0, "controller.s_obs": 750.0}),
    ("s0 = 400 rad/s, s_obs = 2.5 s0", {"controller.s0": 400.0, "controller.s_obs": 1000.0}),
    ("s0 = 500 rad/s, s_obs = 2.5 s0 (defaults)", {}),
    ("s0 = 700 rad/s, s_obs = 2.5 s0", {"controller.s0": 700.0, "controller.s_obs": 1750.0}),
    ("s0 = 500 rad/s, s_obs = 1.5 s0", {"controller.s_obs": 750.0}),
    ("s0 = 500 rad/s, s_obs = 4 s0", {"controller.s_obs": 2000.0}),
    ("Ta = 0.5 ms, s0 = 600 rad/s, s_obs = 2.5 s0", {"controller.Ta": 0.0005, "controller.s0": 600.0,
                                                       "controller.s_obs": 1500.0}),
    ("Ta = 0.5 ms, s0 = 500 rad/s, s_obs = 2.5 s0", {"controller.Ta": 0.0005}),
)
#: the section's Markdown, kept for ``orchestrate report``
SECTION_FILE = "margins-section.md"


def _peaks_row(label: str, res: MarginsResult) -> str:
    cells = []
    for omega in res.settings["speeds"]:
        for ax in AXES:
            e = res.get(ax, omega)
            cells.append(f"{e.peak:.2f} {e.zone}")
    return f"| {label} | " + " | ".join(cells) + " |"


def _closed_form_check(res: MarginsResult, name: str, S: Mapping[str, NDArray[np.complex128]],
                       axes: tuple[str, ...]) -> list[str]:
    """Rows: largest relative difference of the measured ``S`` (at the smallest amplitude, at
    rest) from the closed form ``S`` (per axis, at the measured lines)."""
    small = min(res.settings["amplitudes"])
    rows = []
    for ax in axes:
        e = res.get(ax, 0.0, small)
        err = np.abs(e.S - S[ax]) / np.abs(S[ax])
        rows.append(f"| {name} | {ax} | {small:g} N | {e.peak:.3f} | {float(np.max(np.abs(S[ax]))):.3f} | "
                    f"{100 * float(np.max(err)):.2g} % at {float(e.f[int(np.argmax(err))]):.0f} Hz |")
    return rows


def _closed_form_rows(results: Mapping[str, MarginsResult], fmu_dir: Path | str | None) -> list[str]:
    """The check table's rows: the current controller (mean-value on the loaded pairs,
    quasi-continuous on all axes) and the voltage controller at the parameters of ``fig4``."""
    from ..scenario import load_scenario
    from .flatness_margins import flatness_sensitivity, voltage_sensitivity

    rows = []
    for (label, _, _), discretization, axes, name in ((MARGIN_RUNS[0], 0, ("vy", "hy"), "current, mean-value"),
                                                      (MARGIN_RUNS[1], 1, AXES, "current, quasi-continuous")):
        res = results[label]
        S = flatness_sensitivity({"discretization": discretization}, 0.0, res.get(axes[0], 0.0).f, axes)
        rows += _closed_form_check(res, name, S, axes)
    label, scenario, _ = MARGIN_RUNS[2]
    res = results[label]
    values = {k: v for k, v in load_scenario(scenario, fmu_dir).instance("controller").parameters.items()
              if k != "trajectory"}
    rows += _closed_form_check(res, "voltage (fig4)", voltage_sensitivity(values, 0.0, res.get("vy", 0.0).f), AXES)
    return rows


def margins_section(out_dir: Path | str, fmu_dir: Path | str | None = None) -> str:
    """Measure, write ``<out>/margins/<run>/`` and return the report's Markdown section (also
    written to ``<out>/margins/margins-section.md``)."""
    folder = Path(out_dir) / "margins"
    results: dict[str, MarginsResult] = {}
    for label, scenario, amplitudes in MARGIN_RUNS:
        log.info("margins: %s", label)
        res = measure_margins(scenario, fmu_dir, amplitudes=amplitudes)
        write_margins(res, folder / scenario)
        results[label] = res
    speeds = results[MARGIN_RUNS[0][0]].settings["speeds"]
    head = "| controller | " + " | ".join(f"{ax} @ {w:g}" for w in speeds for ax in AXES) + " |"
    lines = ["## Stability margins (ISO 14839-3)", "",
             "Sensitivity function `S = after/injected` per bearing axis, measured through the FMUs by "
             "`orchestrate margins` (docs/design.md section 11): a random-phase odd multisine (11-499 Hz "
             "at `Ta` = 1 ms, 11-999 Hz at 0.5 ms, peak 2 N; the flatness controllers also at 1 N) added "
             "to the axis' force demand after the control law, one axis at a time, at hover and at 0, "
             "500 and 3000 rad/s. Entries: `max |S|` and the ISO 14839-3 zone (A < 3, B < 4, C < 5, D "
             "above). Each controller at the settings of its scenario (`s0 = 500 rad/s`, "
             "`s_obs = 1250 rad/s`, `n = 11` at `Ta` = 1 ms; fig4: `s0 = 600 rad/s` at `Ta` = 0.5 ms, the "
             "excitation added to the wanted force at the period's end, before the flux prediction).", "",
             head, "|---|" + "---|" * (len(speeds) * len(AXES))]
    lines += [_peaks_row(label, res) for label, res in results.items()]
    lines.append("")
    worst = {label: max(e.peak for e in res.main()) for label, res in results.items()}
    lines.append("Worst axis: " + "; ".join(f"{label} {p:.2f} (zone {iso_zone(p)})" for label, p in worst.items())
                 + ". Per run: `margins/<scenario>/margins.md` (peak frequency, distortion at the unexcited "
                 "lines, difference between the two amplitudes, seconds per axis), `sensitivity.csv`, "
                 "`sensitivity.png`.")
    lines.append("")
    for label, res in results.items():
        lines.append(f"![{label}](margins/{res.scenario}/sensitivity.png)")
    lines.append("")
    # the check against the closed form
    lines += ["**Check against the closed form** (`orchestrator/paper/flatness_margins.py`: the model's "
              "equations linearized at hover, the controller's sample linearized in its dynamic state, "
              "one period of delay; for the voltage controller the plant with its flux linkages (33) and "
              "the controller's observers, remembered voltages and predicted positions). The mean-value "
              "discretization is checked on the loaded pairs only: at the unloaded ones (zero force at "
              "hover) the mean (11) of currents of both signs is not differentiable, its measured S is the "
              "best linear approximation.", "",
              "| controller | axis | amplitude | measured max abs(S) | closed form | largest difference |",
              "|---|---|---|---|---|---|"]
    lines += _closed_form_rows(results, fmu_dir)
    lines.append("")
    # how the margins move
    lines += ["**How the margins move** (mean-value current controller, at rest, peak 2 N; worst axis and "
              "its zone):", "", "| setting | " + " | ".join(AXES) + " | worst | zone |",
              "|---|" + "---|" * (len(AXES) + 2)]
    for label, overrides in STUDY_RUNS:
        log.info("margins study: %s", label)
        res = measure_margins("fig2-mean", fmu_dir, speeds=(0.0,), amplitudes=(2.0,), overrides=overrides)
        peaks = [res.get(ax, 0.0).peak for ax in AXES]
        p = max(peaks)
        lines.append(f"| {label} | " + " | ".join(f"{x:.2f}" for x in peaks) + f" | {p:.2f} | {iso_zone(p)} |")
    lines.append("")
    text = "\n".join(lines)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SECTION_FILE).write_text(text + "\n")
    return text.rstrip("\n")           # as saved_margins_section reads it back: a redrawn report is the same


def saved_margins_section(out_dir: Path | str) -> str | None:
    """The section that :func:`margins_section` saved in ``<out>/margins``, or ``None``."""
    path = Path(out_dir) / "margins" / SECTION_FILE
    return path.read_text().rstrip("\n") if path.is_file() else None
