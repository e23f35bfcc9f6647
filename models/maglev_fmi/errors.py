"""The errors a slave raises for a refused FMI call, and how its messages are written.

Every error subclasses :class:`FmiCallError` (a ``RuntimeError``) and, where it is one, the
builtin it resembles (``ValueError``, ``TypeError``).  They are raised only with
``fmi_error_status=True`` (the project's native wrapper); see :mod:`maglev_fmi.slave`.
"""
from __future__ import annotations

__all__ = ["FmiCallError", "FmiStateError", "VariableAccessError", "VariableTypeError",
           "StepSizeError", "InitializationError", "RestoreError", "fmi_log_escape", "one_line"]


class FmiCallError(RuntimeError):
    """An FMI call the slave refuses (raised only with ``fmi_error_status=True``).

    The project's native FMI wrapper maps it, like any exception, to ``fmi2Error`` and logs
    its one-line message.
    """


class FmiStateError(FmiCallError):
    """A function called in a state where FMI 2.0 (section 4.2.4) does not allow it."""


class VariableAccessError(FmiCallError, ValueError):
    """An unknown value reference, or a variable that may not be set in the current state."""


class VariableTypeError(VariableAccessError, TypeError):
    """A getter or setter of another type than the variable's (``fmi2GetReal`` of an Integer)."""


class StepSizeError(FmiCallError, ValueError):
    """A communication step size the slave refuses (not finite and positive, above its bound)."""


class InitializationError(FmiCallError):
    """The model could not be built from the parameters (``fmi2ExitInitializationMode``)."""


class RestoreError(FmiCallError):
    """An FMU state the slave does not restore: another FMU's, malformed bytes, or values that
    ``fmi2Set*`` or the initialization would refuse (``fmi2DeSerializeFMUstate``,
    ``fmi2SetFMUstate``)."""


def fmi_log_escape(text: str) -> str:
    """``text`` for an FMI logger: ``#`` is the escape character of FMI 2.0 section 2.1.5
    (``#r12#`` names a variable), so a literal ``#`` is written ``##``."""
    return text.replace("#", "##")


def one_line(text: str) -> str:
    """``text`` on one line: its non-empty lines, stripped, joined by a space."""
    return " ".join(part.strip() for part in text.splitlines() if part.strip())
