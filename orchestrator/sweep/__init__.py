"""Parameter studies: many runs of one base scenario, on a local process pool or a Dask cluster.

:mod:`~orchestrator.sweep.spec` reads and validates sweep files (their schema is in its
docstring), :mod:`~orchestrator.sweep.expr` evaluates the ``[set]`` expressions,
:mod:`~orchestrator.sweep.table` keeps the results table and :mod:`~orchestrator.sweep.runners`
runs the points (in this process, on a local pool or on Dask).
"""
from __future__ import annotations

from .runners import SCHEDULER_TIMEOUT, SweepResult, check_scheduler, execute_point, run_sweep
from .spec import (
                   FIXED_COLUMNS,
                   SWEEP_DIR,
                   RunPoint,
                   Sweep,
                   builtin_sweeps,
                   load_sweep,
                   scenario_dict,
                   sweep_from_dict,
                   sweep_path,
)
from .table import Table, flatten_metrics, read_table, table_path

__all__ = [
    "SWEEP_DIR", "Sweep", "RunPoint", "SweepResult", "Table", "builtin_sweeps", "sweep_path",
    "load_sweep", "sweep_from_dict", "run_sweep", "execute_point", "read_table", "table_path",
    "flatten_metrics", "FIXED_COLUMNS", "SCHEDULER_TIMEOUT", "check_scheduler", "scenario_dict",
]
