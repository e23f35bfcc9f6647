"""Generic FMI 2.0 co-simulation adapter on top of PythonFMU (no physics here).

Every FMU of the project is a subclass of :class:`ModelSlave`.  The subclass declares its
variables with units and descriptions and implements three hooks:

* ``_initialize()``: build the model objects from the parameters (raise on bad values);
* ``_step_impl(t, h)``: advance the model over one communication step;
* ``_internal_state()`` / ``_restore_internal_state(s)``: what ``fmi2GetFMUstate`` must keep
  beyond the FMI variables.

The public ``do_step`` owns validation and error handling (the shape of scipy's
``OdeSolver.step``/``_step_impl``), so no exception ever reaches the host as a crash.

Status mapping of PythonFMU 0.7 (measured here): a Python exception becomes ``fmi2Fatal``;
``do_step`` returning ``False`` becomes ``fmi2Discard``; the return value of
``exit_initialization_mode`` is ignored.  After an ``fmi2Fatal`` PythonFMU has already
released its Python objects, and the ``fmi2FreeInstance`` that FMI requires then releases
them again and corrupts the host's interpreter (seen as a segmentation fault later).
Hence no exception ever leaves a slave:

* a failing step logs the message with its traceback under ``logStatusError`` and returns
  ``False`` (``fmi2Discard``; the state is left at the last good communication point);
* a failing initialization logs the message under ``logStatusError``; the instance is
  then unusable and every ``fmi2DoStep`` returns ``fmi2Discard`` with the same message.
  (``fmi2ExitInitializationMode`` itself returns ``fmi2OK``: PythonFMU 0.7 cannot report
  an error there without the crash.  Our master fails on the logged error at once.)

PythonFMU 0.7 also releases one reference it does not own to the slave module's
``__dict__`` in every ``fmi2Instantiate``; :func:`pin_slave_module` (called by every slave
script at import) and :class:`ModelSlave` (at each instantiation) add it back, so an FMU can
be instantiated any number of times in one process, in any host.
"""
from __future__ import annotations

import ctypes
import math
import operator
import sys
import traceback
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Optional

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

__all__ = ["ModelSlave", "VariableInfo", "UNIT_DEFINITIONS", "pin_slave_module"]


def pin_slave_module(module_name: str) -> None:
    """Add one reference to the module's ``__dict__`` (see the module docstring).

    Each slave script calls this once at import; :class:`ModelSlave` calls it on every
    instantiation.  Where the reference is not released by the host (a build, a test), this
    leaks one reference to a module dictionary that lives as long as the process anyway.
    """
    module = sys.modules.get(module_name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))

#: SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) and factor of every unit we use,
#: written to ``<UnitDefinitions>`` of ``modelDescription.xml`` by the build.
UNIT_DEFINITIONS: dict[str, dict[str, float]] = {
    "1": {},
    "m": {"m": 1},
    "um": {"m": 1, "factor": 1e-6},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "A": {"A": 1},
    "mA": {"A": 1, "factor": 1e-3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V.s": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m2/A2": {"kg": 1, "m": 3, "s": -2, "A": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
}


@dataclass(frozen=True)
class VariableInfo:
    """What the build needs to know of a variable beyond PythonFMU's XML."""

    name: str
    unit: Optional[str]
    causality: str


_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
}


class ModelSlave(Fmi2Slave):
    """Base class of all slaves: declared variables, guarded ``do_step``, FMU state.

    Subclasses call :meth:`declare` in ``__init__`` and implement the hooks listed in the
    module docstring.
    """

    #: Set by subclasses: short description written to ``modelDescription.xml``.
    description: ClassVar[str] = ""
    #: Real inputs that may be NaN/Inf (handled by the slave, e.g. a failed sensor);
    #: every other non-finite input makes ``do_step`` refuse the step.
    nonfinite_inputs_ok: ClassVar[frozenset[str]] = frozenset()
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=1.0e-3)
    author = "maglev-shaft-fmi contributors"
    license = "MIT"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        pin_slave_module(type(self).__module__)
        self.variable_info: dict[str, VariableInfo] = {}
        self._input_names: list[str] = []
        self._plain_attributes: set[str] = set()   # variables held in plain attributes
        self._initialized = False
        self._failed_message: Optional[str] = None

    # ------------------------------------------------------------------ declaration
    def declare(self, name: str, causality: str, unit: Optional[str], description: str,
                start: Any = 0.0, *, kind: str = "Real", variability: Optional[str] = None,
                getter: Optional[Callable[[], Any]] = None,
                setter: Optional[Callable[[Any], None]] = None) -> None:
        """Declare one FMI variable held in the attribute ``name``.

        Parameters
        ----------
        name : str
            Variable and attribute name.
        causality : {"parameter", "input", "output", "local"}
        unit : str or None
            Unit (a key of :data:`UNIT_DEFINITIONS`); ``None`` for strings and integers.
        description : str
        start : float, int or str
            Start value (becomes the ``start`` attribute for parameters and inputs).
        kind : {"Real", "Integer", "Boolean", "String"}
        variability : {"fixed", "tunable", "constant", "continuous", "discrete"}, optional
            Defaults: ``fixed`` for parameters, ``continuous`` for Real inputs/outputs.
        """
        if unit is not None and unit not in UNIT_DEFINITIONS:
            raise ValueError(f"unit {unit!r} of {name} has no definition")
        if name in self.variable_info:
            raise ValueError(f"variable {name} declared twice")
        setattr(self, name, start)
        if getter is None and setter is None:
            self._plain_attributes.add(name)
        caus = _CAUSALITY[causality]
        if variability is None:
            variability = "fixed" if causality == "parameter" else (
                "continuous" if kind == "Real" else "discrete")
        var_kw: dict[str, Any] = dict(causality=caus, description=description,
                                      variability=Fmi2Variability[variability],
                                      getter=getter, setter=setter)
        if causality == "output" or (causality == "local" and variability == "constant"):
            var_kw["initial"] = Fmi2Initial.exact
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[kind]
        self.register_variable(cls(name, **var_kw))
        self.variable_info[name] = VariableInfo(name, unit, causality)
        if causality == "input" and kind == "Real" and name not in self.nonfinite_inputs_ok:
            self._input_names.append(name)

    def declare_fingerprint(self, sha256: str) -> None:
        """Declare ``model_sha256``: String, local, constant; the master refuses to couple FMUs
        whose bundled models differ (DESIGN.md section 8)."""
        self.declare("model_sha256", "local", None, "SHA-256 of the bundled shaft model sources",
                     sha256, kind="String", variability="constant")

    # ------------------------------------------------------------------ hooks
    def _initialize(self) -> None:
        """Build the model from parameter values; raise ``ValueError`` on bad values."""

    def _step_impl(self, current_time: float, step_size: float) -> None:
        raise NotImplementedError

    def _internal_state(self) -> dict[str, Any]:
        return {}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        pass

    # ------------------------------------------------------------------ FMI entry points
    def exit_initialization_mode(self) -> None:
        try:
            self._initialize()
        except Exception as exc:  # noqa: BLE001 - every failure must reach the log
            msg = f"{self.modelName} '{self.instance_name}': initialization failed: {exc}"
            self.log(msg + "\n" + traceback.format_exc(), Fmi2Status.error)
            self._failed_message = msg
            self._initialized = False
            return  # no raise: see the module docstring
        self._initialized = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            return self._guarded_step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - no exception may reach PythonFMU (fmi2Fatal)
            self.log(f"{self.modelName} '{self.instance_name}' at t = {current_time:.9g} s: "
                     f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}", Fmi2Status.error)
            return False

    def _guarded_step(self, current_time: float, step_size: float) -> bool:
        """Validation of :meth:`do_step`, then :meth:`_step_impl` (errors: see ``do_step``)."""
        if not self._initialized:
            self.log(self._failed_message or "doStep called before a successful initialization",
                     Fmi2Status.error)
            return False
        getter = self.__dict__.get("_inputs_getter")
        if getter is None:          # one C call for the values of the checked inputs
            names = self._input_names
            getter = (operator.attrgetter(*names) if len(names) > 1 else
                      (lambda obj: (getattr(obj, names[0]),)) if names else (lambda obj: ()))
            self.__dict__["_inputs_getter"] = getter
        values = getter(self)
        bad = [] if math.isfinite(sum(values)) else [       # sum: overflow only leads to the check
            n for n, v in zip(self._input_names, values) if not math.isfinite(v)]
        if bad:
            self.log(f"{self.modelName} '{self.instance_name}' at t = {current_time:.9g} s: "
                     f"non-finite input(s) {', '.join(f'{n} = {getattr(self, n)!r}' for n in bad)}; "
                     "step refused, state kept", Fmi2Status.error)
            return False
        if not (math.isfinite(step_size) and step_size > 0.0):
            self.log(f"communication step size {step_size!r} must be > 0", Fmi2Status.error)
            return False
        self._step_impl(current_time, step_size)
        return True

    # ------------------------------------------------------------------ bulk access
    # PythonFMU's get_real/set_real look every variable up, check its type and call a getter
    # or setter lambda per value.  A master asks for the same value references every step, so
    # for each list of references the work is planned once: attribute-backed Real variables
    # (declared without getter/setter) are read with one operator.attrgetter and written with
    # one __dict__.update; anything else goes through the variables' own getters/setters, and
    # a reference that is not a Real gets PythonFMU's TypeError.
    def _real_plan(self, vrs: list[int], setting: bool) -> Callable[..., Any]:
        # plans take the instance as an argument: no reference cycle through the instance
        cache = self.__dict__.setdefault("_real_plans", {})
        key = (setting, tuple(vrs))
        plan = cache.get(key)
        if plan is not None:
            return plan
        variables = [self.vars.get(vr) for vr in vrs]
        if not all(isinstance(v, Real) for v in variables):
            # not cached: PythonFMU's own method raises its TypeError
            return (lambda obj, refs, values: Fmi2Slave.set_real(obj, refs, values)) if setting else (
                lambda obj, refs: Fmi2Slave.get_real(obj, refs))
        names = tuple(v.name for v in variables)
        plain = all(n in self._plain_attributes and "." not in n and n in self.__dict__
                    and not hasattr(type(self), n) for n in names)
        if setting:
            plain = plain and all(v.setter is not None for v in variables)   # not constants
        if setting and plain:
            def plan(obj: Any, _vrs: list[int], values: list[float]) -> None:
                obj.__dict__.update(zip(names, values))
        elif setting:
            def plan(obj: Any, vrs_: list[int], values: list[float]) -> None:
                for vr, value in zip(vrs_, values):
                    obj.vars[vr].setter(value)
        elif plain and len(names) > 1:
            get = operator.attrgetter(*names)

            def plan(obj: Any, _vrs: list[int]) -> list[float]:
                return list(map(float, get(obj)))
        else:
            def plan(obj: Any, vrs_: list[int]) -> list[float]:
                return [float(obj.vars[vr].getter()) for vr in vrs_]
        cache[key] = plan
        return plan

    def get_real(self, vrs: list[int]) -> list[float]:
        """PythonFMU's ``get_real``, planned once per list of value references."""
        return self._real_plan(vrs, False)(self, vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """PythonFMU's ``set_real``, planned once per list of value references."""
        self._real_plan(vrs, True)(self, vrs, values)

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        state = super()._get_fmu_state()
        state["__internal__"] = self._internal_state()
        state["__initialized__"] = self._initialized
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        state = dict(state)
        internal = state.pop("__internal__", {})
        self._initialized = bool(state.pop("__initialized__", self._initialized))
        by_name = {v.name: v for v in self.vars.values()}
        for name, value in state.items():
            var = by_name.get(name)
            if var is not None and var.setter is not None:
                var.setter(value)
        self._restore_internal_state(internal)
