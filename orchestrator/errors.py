"""Exceptions of the orchestrator (scenario files, co-simulation master).

Every message is one readable line, so that the CLI can print it as
``orchestrate: error: <message>``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from .run_result import RunResult

__all__ = ["ScenarioError", "SweepError", "MasterError", "FmuCallError", "Interrupted"]


class ScenarioError(ValueError):
    """A scenario is invalid: bad TOML, unknown key or variable, wrong type or causality,
    missing FMU file, incompatible FMUs (fingerprints, sampling period).

    Raised before any FMU is instantiated.
    """


class SweepError(ScenarioError):
    """A sweep file is invalid (unknown key, parameter or variable, bad expression or
    distribution), or a sweep cannot be run (conflicting options, Dask missing, no workers).

    Raised before any run starts; a run that fails inside a sweep is a row, not an error.
    """


class MasterError(RuntimeError):
    """A co-simulation run failed after it started.

    Attributes
    ----------
    result : RunResult or None
        What was computed up to the failure (set by the master when it raises; the CSV and
        .mat files named there exist and end at the last good communication point, in the
        ``<name>.incomplete`` folder of :mod:`orchestrator.results`; ``None`` paths if the
        run recorded no row).
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.result: RunResult | None = None


class FmuCallError(MasterError):
    """An FMI call returned a status worse than ``warning`` (or instantiation failed).

    Attributes
    ----------
    instance : str
        Instance name in the scenario.
    function : str
        FMI function that failed, e.g. ``"fmi2DoStep"``.
    status : int or None
        FMI status code returned (``None`` if the call did not return one).
    time : float or None
        Communication point at which it failed (``None`` during instantiation/initialization).
    fmu_message : str or None
        The FMU's last logged error message (full text, possibly several lines).
    """

    def __init__(self, message: str, *, instance: str, function: str, status: int | None,
                 time: float | None, fmu_message: str | None) -> None:
        super().__init__(message)
        self.instance = instance
        self.function = function
        self.status = status
        self.time = time
        self.fmu_message = fmu_message


class Interrupted(KeyboardInterrupt):
    """A run or sweep ended by a signal: SIGINT (Ctrl-C) or SIGTERM, handled alike.

    Attributes
    ----------
    signum : int
        The signal.
    result : RunResult or None
        The partial result of an interrupted run (set by the master: the results so far).
    exit_code : int
        ``128 + signum``, the shell's convention: 130 for SIGINT, 143 for SIGTERM.
    """

    def __init__(self, signum: int = 2) -> None:
        import signal

        self.signum = int(signum)
        self.result: RunResult | None = None
        super().__init__(signal.Signals(self.signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum
