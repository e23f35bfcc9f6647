"""The slave's view of its FMI variables: declarations, kinds and causalities."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Optional

from pythonfmu import Boolean, Fmi2Causality, Integer, Real, String

__all__ = ["VariableDecl", "CAUSALITY", "KIND_CLASS", "PLACEHOLDER", "CONVERT", "COMPUTED", "FREE",
           "article"]


@dataclass(frozen=True)
class VariableDecl:
    """A variable as the slave declares it (:meth:`ModelSlave.declare`): what the build needs to
    know of it beyond PythonFMU's XML, and the range the slave enforces.  (The master's typed
    view of a built FMU's ``modelDescription.xml`` is ``orchestrator.fmu_interface.VariableInfo``.)"""

    name: str
    unit: Optional[str]
    causality: str
    #: an Enumeration: its type name and items ``(name, description)`` with the values 0, 1, ...
    enumeration: Optional[tuple[str, tuple[tuple[str, str], ...]]] = None
    #: the allowed range (``min``/``max`` in ``modelDescription.xml``), ``None`` where unbounded;
    #: a set outside it is refused (:meth:`ModelSlave.set_integer`, :meth:`ModelSlave.set_real`)
    minimum: Optional[float] = None
    maximum: Optional[float] = None

    def range_problem(self, value: Any) -> Optional[str]:
        """Why ``value`` is outside ``[minimum, maximum]`` (the value and the range), or ``None``."""
        if ((self.minimum is None or value >= self.minimum)
                and (self.maximum is None or value <= self.maximum)):
            return None
        low = "-inf" if self.minimum is None else repr(self.minimum)
        high = "inf" if self.maximum is None else repr(self.maximum)
        return f"{self.name} = {value!r} is outside its declared range [{low}, {high}]"


CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
}
#: FMI type name -> PythonFMU variable class
KIND_CLASS: dict[str, type] = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
#: what a refused get returns per value reference without ``fmi_error_status`` (maglev_fmi.slave)
PLACEHOLDER: dict[str, Any] = {"Real": math.nan, "Integer": 0, "Boolean": False, "String": ""}
CONVERT: dict[str, Callable[[Any], Any]] = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
#: variables whose values the model computes (built on demand in Initialization Mode)
COMPUTED = (Fmi2Causality.output, Fmi2Causality.calculatedParameter)
#: variables a master sets
FREE = (Fmi2Causality.parameter, Fmi2Causality.input)


def article(word: str) -> str:
    """``word`` with its indefinite article ("an Integer", "a Real")."""
    return ("an " if word[:1] in "AEIOU" else "a ") + word
