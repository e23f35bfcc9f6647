"""What one co-simulation run computed: :class:`RunResult`, and where its files go."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["RunResult", "result_paths"]


@dataclass
class RunResult:
    """Outcome of a run (also attached as ``MasterError.result`` when a run fails).

    Attributes
    ----------
    scenario : str
        Scenario name.
    reached_time : float
        Time of the last recorded communication point (``n_steps * h`` when complete;
        NaN if the run failed before recording ``t = 0``).
    n_steps : int
        Communication steps completed (``doStep`` done on every instance).
    csv_path, mat_path : Path or None
        Result files (``None`` for an in-memory run).
    wall_time : float
        Wall-clock duration of the run [s], set-up and clean-up included.
    data : dict[str, numpy.ndarray]
        The recorded columns (``time`` and ``instance.variable``), one value per point.
    completed : bool
        True if the run reached its stop time.
    provenance_path : Path or None
        ``<name>.provenance.json`` next to the CSV (:mod:`orchestrator.provenance`; with it
        ``<name>.scenario.toml`` and ``<name>.units.csv``); ``None`` for an in-memory run.
    """

    scenario: str
    reached_time: float
    n_steps: int
    csv_path: Path | None
    mat_path: Path | None
    wall_time: float
    data: dict[str, NDArray[np.float64]] = field(repr=False)
    completed: bool = True
    provenance_path: Path | None = None


def result_paths(out_dir: Path | str, scenario_name: str) -> tuple[Path, Path]:
    """``(<out>/<name>/<name>.csv, <out>/<name>/<name>.mat)``."""
    folder = Path(out_dir) / scenario_name
    return folder / f"{scenario_name}.csv", folder / f"{scenario_name}.mat"
