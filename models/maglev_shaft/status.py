"""Status codes of the compiled code, and their exceptions (the one place that maps them).

Compiled functions return an ``int`` status instead of raising (numba's exceptions cannot
carry values and cost time); :func:`raise_for_status` turns a code into the exception the
Python API documents.
"""
from __future__ import annotations

from typing import NoReturn

__all__ = ["AirGapClosedError", "CONTACT", "GAP_CLOSED", "NONFINITE_INPUT", "NONFINITE_PREDICTION",
           "NONFINITE_STATE", "OK", "SimulationError", "raise_for_status"]

#: success (free flight for the right-hand side)
OK = 0
#: the right-hand side met a backup-bearing contact (not an error; the integrator refines)
CONTACT = 1
#: an input of the plant step is NaN or Inf
NONFINITE_INPUT = 2
#: the integration produced a non-finite state
NONFINITE_STATE = 3
#: an air gap closed (the force law (2) is singular there)
GAP_CLOSED = 4
#: a controller's predicted position is not finite
NONFINITE_PREDICTION = 5


class AirGapClosedError(RuntimeError):
    """A coil air gap ``sigma - s`` reached zero: the force law (2) is not defined there."""


class SimulationError(RuntimeError):
    """The integration produced a non-finite state or met a closed air gap."""


def raise_for_status(status: int, detail: str = "") -> None:
    """Raise the exception of a non-OK ``status`` (``detail`` is appended to the message)."""
    if status == OK or status == CONTACT:
        return
    _raise(status, detail)


def _raise(status: int, detail: str) -> NoReturn:
    suffix = f" ({detail})" if detail else ""
    if status == NONFINITE_INPUT:
        raise ValueError("non-finite input (NaN or Inf) among coil inputs, D_phi, F_dist" + suffix)
    if status == NONFINITE_STATE:
        raise SimulationError("integration produced a non-finite state" + suffix)
    if status == GAP_CLOSED:
        raise SimulationError("air gap closed" + suffix)
    if status == NONFINITE_PREDICTION:
        raise AirGapClosedError("non-finite predicted position" + suffix)
    raise RuntimeError(f"unknown status {status} of a compiled function{suffix}")
