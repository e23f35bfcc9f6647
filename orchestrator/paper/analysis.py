"""A scenario run and analysed into its result folder, or loaded back from it.

Every run of ``orchestrate run`` and ``orchestrate paper`` (the report's runs and the runs of
its sections, :mod:`orchestrator.paper.pid_comparison`, :mod:`orchestrator.paper.unbalance`) goes through
:func:`run_and_analyse`: the scenario by name (:func:`load_run`, built-in, a file or one of
:data:`VARIANT_RUNS`), run by the master into a :class:`~orchestrator.results.ResultStage`
and analysed there (:func:`analyse_run`: metrics JSON, status, PNG) before it replaces the
previous results (:func:`run_into`).  ``orchestrate report`` reads the runs back without
simulating (:func:`load_saved_run`).
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from ..errors import Interrupted, MasterError
from ..master import run_scenario
from ..metrics import compute_metrics, validate_metrics_spec, write_metrics
from ..plots import held_columns, plot_run
from ..results import ResultStage, failure_reason, writer_lock
from ..run_result import RunResult
from ..scenario import Scenario, load_scenario
from ..status import RunStatus, classify_run
from .clearance import clearance_warnings

__all__ = ["AnalysedRun", "VARIANT_RUNS", "analyse_run", "load_run", "load_saved_run", "run_and_analyse",
           "run_into", "variant_overrides"]

log = logging.getLogger(__name__)

#: Runs of the report beyond the built-in scenarios: name -> (built-in scenario, controller
#: parameters changed, what).  ``fig4-paper`` is Fig. 4 by the paper's own method of section 6;
#: the ``*-nu-law`` runs drive the observer by the other reading of (30).
VARIANT_RUNS: dict[str, tuple[str, dict[str, str], str]] = {
    "fig4-paper": ("fig4", {"end_state": "1"},
                   "Fig. 4 by the paper's method of section 6: the law at t_{k+2} from the state the "
                   "error dynamics (12) predict (end_state = 1)"),
    "fig2-nu-law": ("fig2", {"nu_reading": "1"},
                    "Fig. 2 with the observer input nu (30) read as the law's own accelerations (nu_reading = 1)"),
    "fig3-mean-nu-law": ("fig3-mean", {"nu_reading": "1"},
                         "Fig. 3 (mean-value) with nu (30) read as the law's own accelerations (nu_reading = 1)"),
    "fig3-quasi-nu-law": ("fig3-quasi", {"nu_reading": "1"},
                          "Fig. 3 (quasi-continuous) with nu (30) read as the law's own accelerations "
                          "(nu_reading = 1)"),
}


@dataclass
class AnalysedRun:
    """A finished run with its metrics, files and status (:mod:`orchestrator.status`)."""

    scenario: Scenario
    result: RunResult
    metrics: dict[str, Any]
    metrics_path: Path | None
    plot_path: Path | None
    status: RunStatus = field(default_factory=lambda: RunStatus("ok", "ok"))


def _units(scenario: Scenario) -> dict[str, str]:
    """``{"instance.variable": unit}`` from the FMUs' model descriptions, for a mapped FMU
    (``[fmus.<name>.map]``) in the units of the map, as the values are recorded."""
    from ..fmu_interface import read_interface
    from ..mapping import mapped_interface

    units: dict[str, str] = {}
    for inst in scenario.instances:
        for name, var in mapped_interface(read_interface(inst.fmu), inst.mapping).variables.items():
            if var.unit:
                units[f"{inst.name}.{name}"] = var.unit
    return units


def _model_names(scenario: Scenario) -> dict[str, str]:
    from ..fmu_interface import read_interface

    return {inst.name: read_interface(inst.fmu).model_name for inst in scenario.instances}


def analyse_run(scenario: Scenario, result: RunResult, out_dir: Path | None, *,
                folder: Path | None = None) -> AnalysedRun:
    """Compute the scenario's metrics, status and plot; write ``<name>.metrics.json`` and ``<name>.png``.

    The files go to ``<out_dir>/<name>/`` (or into ``folder``, e.g. a
    :class:`~orchestrator.results.ResultStage`; neither: nothing is written).  The status
    (:func:`orchestrator.status.classify_run`) is also written to the metrics as
    ``run.status`` and ``run.status_message``.
    """
    status = classify_run(result.data, scenario.metrics, completed=result.completed)
    if not status.ok:
        log.warning("scenario %s: %s", scenario.name, status.message())
    metrics: dict[str, Any] = {}
    metrics_path = plot_path = None
    if folder is None and out_dir is not None:
        folder = Path(out_dir) / scenario.name
    if scenario.metrics:
        validate_metrics_spec(scenario.metrics, list(result.data))
        metrics = compute_metrics(result.data, scenario.metrics)
        metrics["run"] = {"scenario": scenario.name, "stop_time_s": result.reached_time,
                          "steps": result.n_steps, "step_size_s": scenario.step_size,
                          "wall_time_s": result.wall_time, "status": status.status,
                          "status_message": status.message()}
        if result.provenance_path is not None:  # settings, versions, FMUs, units of this run
            metrics["run"]["provenance"] = result.provenance_path.name
        if folder is not None:
            metrics_path = write_metrics(metrics, folder / f"{scenario.name}.metrics.json")
    plot = dict(scenario.plot) if getattr(scenario, "plot", None) else {}
    if folder is not None:
        kind = str(plot.get("kind", "timeseries"))
        events = [ev.time for ev in scenario.events]
        plot_path = plot_run(kind, result.data, folder / f"{scenario.name}.png",
                             title=scenario.description or scenario.name, events=events,
                             units=_units(scenario), columns=plot.get("columns"),
                             held=held_columns(list(result.data), _model_names(scenario)))
    return AnalysedRun(scenario, result, metrics, metrics_path, plot_path, status)


def run_into(scenario: Scenario, out_dir: Path,
             progress: Callable[[int, int], None] | None = None) -> AnalysedRun:
    """Run and analyse ``scenario`` into ``<out_dir>/<name>/``, which only complete results replace.

    Every file (CSV, MAT, scenario, units, provenance, metrics, PNG) is written into a
    :class:`~orchestrator.results.ResultStage` and moved into place once the analysis is done.
    A run that fails or is interrupted (also in its metrics or plot) leaves the previous
    results as they were, and its own, if it recorded a row, in ``<out_dir>/<name>.incomplete/``
    with ``INCOMPLETE.txt`` (``MasterError.result`` then names those files).  Another run
    writing the same folder at the same time is refused with one line
    (:func:`~orchestrator.results.writer_lock`), before anything is simulated.
    """
    with writer_lock(Path(out_dir) / scenario.name):     # one run at a time per result folder
        return _run_into(scenario, out_dir, progress)


def _run_into(scenario: Scenario, out_dir: Path, progress: Callable[[int, int], None] | None) -> AnalysedRun:
    stage = ResultStage(Path(out_dir) / scenario.name, f"{scenario.name}.csv")
    result: RunResult | None = None
    try:
        result = run_scenario(scenario, progress=progress, folder=stage.path, checks=(clearance_warnings,))
        run = analyse_run(scenario, result, None, folder=stage.path)
    except BaseException as exc:
        partial = exc.result if isinstance(exc, (MasterError, Interrupted)) else result
        if isinstance(exc, Interrupted) and partial is not None and partial.n_steps > 0:
            try:   # the metrics of the run so far (status failed: not completed)
                analyse_run(scenario, partial, None, folder=stage.path)
            except Exception as err:  # the interrupt is what the user must see
                log.debug("metrics of the interrupted run failed: %s", err, exc_info=True)
        stage.abandon(failure_reason(exc))
        if partial is not None:
            _relocate(partial, stage)
        raise
    stage.commit()
    _relocate(run.result, stage)
    run.metrics_path, run.plot_path = stage.relocate(run.metrics_path), stage.relocate(run.plot_path)
    return run


def _relocate(result: RunResult, stage: ResultStage) -> None:
    result.csv_path = stage.relocate(result.csv_path)
    result.mat_path = stage.relocate(result.mat_path)
    result.provenance_path = stage.relocate(result.provenance_path)


def variant_overrides(name: str) -> tuple[str, dict[str, str]]:
    """The built-in scenario and the ``--set`` overrides of one of :data:`VARIANT_RUNS`."""
    base, params, what = VARIANT_RUNS[name]
    return base, {"scenario.name": name, "scenario.description": what,
                  **{f"controller.{k}": v for k, v in params.items()}}


def load_run(name: str, fmu_dir: Path | None = None,
             overrides: Mapping[str, Any] | None = None) -> Scenario:
    """The scenario of a run by name: a built-in scenario, a scenario file or, without
    ``overrides``, one of :data:`VARIANT_RUNS` (:func:`~orchestrator.scenario.load_scenario`)."""
    if name in VARIANT_RUNS and not overrides:
        name, overrides = variant_overrides(name)
    return load_scenario(name, fmu_dir, dict(overrides or {}))


def run_and_analyse(name: str, out_dir: Path, fmu_dir: Path | None = None,
                    overrides: Mapping[str, Any] | None = None,
                    progress: Callable[[int, int], None] | None = None, *,
                    progress_for: Callable[[str], Callable[[int, int], None]] | None = None
                    ) -> AnalysedRun:
    """Load (:func:`load_run`), run and analyse one scenario into ``<out_dir>/<name>/``
    (:func:`run_into`): ``orchestrate run`` and every run of ``orchestrate paper``.

    ``progress_for(scenario name)``, if given, makes the run's progress callback once the
    scenario is loaded (instead of ``progress``).
    """
    scenario = load_run(name, fmu_dir, overrides)
    if progress_for is not None:
        progress = progress_for(scenario.name)
    return run_into(scenario, out_dir, progress=progress)


def load_saved_run(folder: Path | str, fmu_dir: Path | str | None = None) -> AnalysedRun:
    """A finished run from its result folder (``orchestrate run`` / ``paper``), nothing simulated.

    The scenario comes from ``<name>.scenario.toml`` (FMUs by name looked up in ``fmu_dir``),
    the columns from the CSV, the metrics from ``<name>.metrics.json``; the status is judged
    again from the columns (:func:`orchestrator.status.classify_run`) and the PNG is redrawn
    (:func:`orchestrator.provenance.replot`).

    Raises
    ------
    ValueError
        If ``folder`` is not a complete run's result folder.
    """
    from ..provenance import find_run, replot
    from ..recorder import read_csv

    files, _, _ = find_run(folder)
    scenario = load_scenario(files.scenario, fmu_dir)
    data = read_csv(files.csv)
    metrics_path = files.folder / f"{files.name}.metrics.json"
    metrics: dict[str, Any] = {}
    if metrics_path.is_file():
        try:
            metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
        except ValueError as exc:
            raise ValueError(f"{metrics_path}: unreadable metrics ({exc})") from None
    info = metrics.get("run", {})
    t = data["time"]
    reached = float(t[-1]) if len(t) else float("nan")
    completed = bool(len(t)) and abs(reached - scenario.stop_time) <= 1e-9 * max(scenario.stop_time, 1.0)
    result = RunResult(scenario.name, reached, int(info.get("steps", max(len(t) - 1, 0))), files.csv,
                       files.mat if files.mat.is_file() else None, float(info.get("wall_time_s", 0.0)),
                       data, completed, files.provenance)
    status = classify_run(data, scenario.metrics, completed=completed)
    return AnalysedRun(scenario, result, metrics, metrics_path if metrics else None, replot(files.folder),
                       status)
