"""Generic FMI 2.0 co-simulation adapter on top of PythonFMU (no physics here).

Every FMU of the project is a subclass of :class:`ModelSlave`.  The subclass declares its
variables with units and descriptions and implements these hooks:

* ``_initialize()``: build the model objects from the parameters (raise on bad values);
* ``_step_impl(t, h)``: advance the model over one communication step;
* ``_step_size_problem(h)``: why a communication step size is refused (the slave's bound);
* ``_internal_state()`` / ``_restore_internal_state(s)``: what ``fmi2GetFMUstate`` must keep
  beyond the FMI variables.

The public FMI methods own the FMI 2.0 state machine, validation and error handling (the
shape of scipy's ``OdeSolver.step``/``_step_impl``), so no exception reaches PythonFMU's binary.

State machine (FMI 2.0 section 4.2.4, co-simulation): *instantiated* ->
``fmi2EnterInitializationMode`` -> *Initialization Mode* -> ``fmi2ExitInitializationMode`` ->
*step mode* (stepComplete) -> ``fmi2Terminate`` -> *terminated*.  A call outside its states is
refused (``fmi2EnterInitializationMode`` or ``fmi2ExitInitializationMode`` out of order,
``fmi2DoStep`` before initialization or after ``fmi2Terminate``, ``fmi2Terminate`` twice).
``fmi2SetReal/Integer/Boolean/String`` follow the standard's table:

* parameters (``fixed`` or ``tunable``) and inputs may be set before
  ``fmi2ExitInitializationMode``;
* after it, only inputs and ``tunable`` parameters; a tunable parameter takes effect at the
  next ``fmi2DoStep`` (the slaves read them in every step);
* never: constants, outputs and locals (PythonFMU is told ``initial="exact"`` for the
  outputs; the build makes them ``initial="calculated"`` and writes the ``InitialUnknowns``,
  since their values are computed by the model), and nothing after ``fmi2Terminate``.

A refused set changes nothing (all value references of a call are checked before any is
written).  A value outside a variable's declared range (``minimum``/``maximum`` of
:meth:`ModelSlave.declare`, ``min``/``max`` in ``modelDescription.xml``) is refused the same way.
An unknown value reference, or a variable of another type than the function's
(``fmi2GetReal`` of an Integer), is refused the same way.  ``fmi2DoStep`` refuses a
communication step that is not finite and positive or that exceeds the slave's bound
(:meth:`ModelSlave._step_size_problem`).

FMU states carry the model name of their FMU; a deserialized one is checked before anything is
restored (:meth:`ModelSlave._fmu_state_problem`): another FMU's state, malformed bytes and
values that ``fmi2Set*`` or the initialization would refuse are refused and change nothing.

Outputs in Initialization Mode: FMI 2.0 lets a master read outputs between
``fmi2EnterInitializationMode`` and ``fmi2ExitInitializationMode`` (PyFMI's ``Master`` does, to
solve the initial algebraic loop).  The first output read there builds the model objects with
``_initialize()`` from the parameters and inputs set so far, and builds them again whenever a
parameter or input has changed since.  ``fmi2ExitInitializationMode`` always builds them once
more and the run continues from that build, so reading outputs early changes no result.

How a refusal or a failure reaches the host depends on the FMI wrapper the slave runs in:

* ``fmi_error_status=True`` (a keyword argument of the constructor, passed by the project's
  own native FMI wrapper, which maps an exception of any slave method to ``fmi2Error`` and
  logs it with its traceback): refused calls, unknown value references, wrong types, refused
  step sizes and a failed ``fmi2ExitInitializationMode`` log a one-line message under
  ``logStatusError`` (so the host's first error line says what was refused, whatever the
  wrapper does with long tracebacks) and raise a subclass of :class:`FmiCallError` with that
  message.  A step that the model itself cannot
  complete (non-finite inputs, a failure inside the model) still returns ``False``
  (``fmi2Discard``): the state is kept at the last good communication point, which is what
  ``fmi2Discard`` tells the master.
* ``fmi_error_status=False`` (the default: PythonFMU's own binary, the fallback where no C
  compiler exists).  That binary turns a Python exception into ``fmi2Fatal``; after it
  PythonFMU has already released its Python objects, and the ``fmi2FreeInstance`` that FMI
  requires then releases them again and corrupts the host's interpreter (seen as a
  segmentation fault later).  Hence no exception leaves a slave there: every refusal is
  logged under ``logStatusError`` and the call returns normally (the function's status is
  ``fmi2OK``; a refused set changes nothing, a refused get returns NaN, 0, ``False`` or
  ``""``, a refused ``fmi2DoStep`` returns ``False``, i.e. ``fmi2Discard``).  A failing
  initialization logs the message with its traceback; the instance is then unusable and every
  ``fmi2DoStep`` returns ``fmi2Discard`` with the same message (``fmi2ExitInitializationMode``
  itself returns ``fmi2OK``: PythonFMU 0.7 ignores its return value; our master fails on the
  logged error at once).

PythonFMU 0.7 also releases one reference it does not own to the slave module's
``__dict__`` in every ``fmi2Instantiate``; :func:`pin_slave_module` (called by every slave
script at import) and :class:`ModelSlave` (at each instantiation) add it back, so an FMU can
be instantiated any number of times in one process, in any host.
"""
from __future__ import annotations

import ctypes
import json
import math
import operator
import sys
import traceback
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Optional, Sequence

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from . import states

__all__ = ["ModelSlave", "VariableDecl", "UNIT_DEFINITIONS", "pin_slave_module", "FmiCallError",
           "FmiStateError", "VariableAccessError", "VariableTypeError", "StepSizeError",
           "InitializationError", "RestoreError", "BUNDLE_FILE", "fmi_log_escape", "read_bundle", "bundle_listing",
           "parse_bundle_listing"]


def pin_slave_module(module_name: str) -> None:
    """Add one reference to the module's ``__dict__`` (see the module docstring).

    Each slave script calls this once at import; :class:`ModelSlave` calls it on every
    instantiation.  Where the reference is not released by the host (a build, a test), this
    leaks one reference to a module dictionary that lives as long as the process anyway.
    """
    module = sys.modules.get(module_name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))

#: The file in ``resources/`` where the build records the SHA-256 of every Python module the FMU
#: bundles (``{name: sha256}``, see :func:`orchestrator.embedding.tree_sha256`), reported as
#: ``bundle_sha256``.  The FMU's boot module compares the same hashes (from its boot data,
#: ``resources/fmuboot.json``) with what the process has already imported under those names.
BUNDLE_FILE = "bundle.json"


def read_bundle(resources: str | None) -> dict[str, str]:
    """``{module name: sha256}`` of the modules bundled in the FMU whose ``resources/`` folder
    is ``resources`` (:data:`BUNDLE_FILE`); ``{}`` without a folder or a readable record.

    The FMU's boot module (:mod:`orchestrator.fmu_boot`) checks the same hashes, which the
    build also writes into its boot data (``resources/fmuboot.json``).
    """
    import json
    import os

    if not resources:
        return {}
    try:
        with open(os.path.join(resources, BUNDLE_FILE), encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def bundle_listing(bundle: dict[str, str]) -> str:
    """The value of the String constant ``bundle_sha256``: ``name=sha256`` per bundled module,
    sorted by name, joined by ``;`` (inverse: :func:`parse_bundle_listing`)."""
    return ";".join(f"{name}={sha}" for name, sha in sorted(bundle.items()))


def parse_bundle_listing(text: str) -> dict[str, str]:
    """``{name: sha256}`` from a ``bundle_sha256`` value (:func:`bundle_listing`); items
    without ``=`` are ignored."""
    return {name: sha for name, _, sha in (item.partition("=") for item in text.split(";")) if name and sha}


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
    "Hz": {"s": -1},
    "T": {"kg": 1, "s": -2, "A": -1},
    "m2": {"m": 2},
    # a noise density m/sqrt(Hz) = m s^(1/2) has no integer SI exponents: a Unit without BaseUnit
    "m/Hz0.5": {},
}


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


_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
}


# ---------------------------------------------------------------------- errors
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


# ---------------------------------------------------------------------- FMI states
# the machine is declared once, in maglev_fmi.states (the native wrapper's fmi_states.h is
# generated from it); ModelSlave never enters StepFailed or Error (a refused step changes
# nothing, and PythonFMU's binary has no such states)
_INSTANTIATED, _INITIALIZATION, _STEP, _TERMINATED = (
    states.INSTANTIATED, states.INITIALIZATION, states.STEP, states.TERMINATED)
def _after(operation: str) -> str:
    """The state after ``operation`` succeeded (:func:`maglev_fmi.states.after`)."""
    state = states.after(operation)
    assert state is not None, operation
    return state


#: the states ModelSlave takes (and restores from an FMU state), and how a refusal names each
#: (after the function's name)
_STATE_TEXT = {key: states.state(key).when for key in (_INSTANTIATED, _INITIALIZATION, _STEP, _TERMINATED)}
_KIND_CLASS: dict[str, type] = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
#: what a refused get returns per value reference without ``fmi_error_status`` (see module doc)
_PLACEHOLDER: dict[str, Any] = {"Real": math.nan, "Integer": 0, "Boolean": False, "String": ""}
_CONVERT: dict[str, Callable[[Any], Any]] = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
#: variables whose values the model computes (built on demand in Initialization Mode)
_COMPUTED = (Fmi2Causality.output, Fmi2Causality.calculatedParameter)
_FREE = (Fmi2Causality.parameter, Fmi2Causality.input)


def fmi_log_escape(text: str) -> str:
    """``text`` for an FMI logger: ``#`` is the escape character of FMI 2.0 section 2.1.5
    (``#r12#`` names a variable), so a literal ``#`` is written ``##``."""
    return text.replace("#", "##")


#: keys of an FMU state besides the variables (:meth:`ModelSlave._get_fmu_state`)
_STATE_KEYS = frozenset({"__internal__", "__initialized__", "__fmi_state__", "__fmu__"})
#: the key :meth:`ModelSlave._fmu_state_from_bytes` adds: True for bytes not yet checked,
#: _CHECKED once :meth:`ModelSlave._fmu_state_problem` accepted them
_FROM_BYTES = "__from_bytes__"
_MALFORMED = "__malformed__"
_CHECKED = "checked"
#: what a value of each kind may be in a deserialized state (JSON: bool is no number here)
_STATE_VALUE_OK: dict[type, Callable[[Any], bool]] = {
    Real: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    Integer: lambda v: isinstance(v, int) and not isinstance(v, bool) and -2**31 <= v < 2**31,
    Boolean: lambda v: isinstance(v, bool),
    String: lambda v: isinstance(v, str),
}


def _article(word: str) -> str:
    return ("an " if word[:1] in "AEIOU" else "a ") + word


def _one_line(text: str) -> str:
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


class ModelSlave(Fmi2Slave):
    """Base class of all slaves: declared variables, FMI state machine, guarded ``do_step``,
    FMU state.

    Subclasses call :meth:`declare` in ``__init__`` and implement the hooks listed in the
    module docstring.

    Parameters
    ----------
    fmi_error_status : bool, optional
        Keyword argument, default ``False``.  ``True`` when the slave runs in the project's
        native FMI wrapper, which maps exceptions to ``fmi2Error``: refusals then raise
        :class:`FmiCallError` subclasses instead of being logged (see the module docstring).
    **kwargs
        PythonFMU's (``instance_name``, ``resources``, ``visible``, ``logger``).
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
        fmi_error_status = bool(kwargs.pop("fmi_error_status", False))
        super().__init__(**kwargs)
        pin_slave_module(type(self).__module__)
        #: refusals raise (native wrapper: fmi2Error) instead of being logged (PythonFMU's binary)
        self.fmi_error_status = fmi_error_status
        self.variable_decls: dict[str, VariableDecl] = {}
        self._input_names: list[str] = []
        self._plain_attributes: set[str] = set()   # variables held in plain attributes
        self._initialized = False
        self._failed_message: Optional[str] = None
        self._state = _INSTANTIATED
        self._accepted_step = math.nan             # last step size that passed the checks
        self._initial_build: Optional[tuple[tuple[Any, ...], Optional[str]]] = None

    # ------------------------------------------------------------------ declaration
    def declare(self, name: str, causality: str, unit: Optional[str], description: str,
                start: Any = 0.0, *, kind: str = "Real", variability: Optional[str] = None,
                getter: Optional[Callable[[], Any]] = None,
                setter: Optional[Callable[[Any], None]] = None,
                enumeration: Optional[tuple[str, Sequence[tuple[str, str]]]] = None,
                minimum: Optional[float] = None, maximum: Optional[float] = None) -> None:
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
        kind : {"Real", "Integer", "Boolean", "String", "Enumeration"}
            ``Enumeration`` (FMI 2.0: set and got as an Integer) needs ``enumeration``.
        variability : {"fixed", "tunable", "constant", "continuous", "discrete"}, optional
            Defaults: ``fixed`` for parameters, ``continuous`` for Real inputs/outputs.
            A ``tunable`` parameter may be set after initialization: the slave must then
            read it in every step.
        enumeration : (str, sequence of (str, str)), optional
            For ``kind="Enumeration"``: the type name and the items ``(name, description)``,
            which take the values 0, 1, ...  PythonFMU has no Enumeration: the slave holds an
            Integer and the build (``orchestrator.build``) writes the ``<Enumeration>`` and its
            ``<TypeDefinitions>`` into ``modelDescription.xml``.
        minimum, maximum : float, optional
            The allowed range of a Real, Integer or Enumeration (an Enumeration defaults to its
            items' values): written as ``min``/``max`` into ``modelDescription.xml`` by the build;
            a set outside it is refused and changes nothing.
        """
        if (kind == "Enumeration") != (enumeration is not None):
            raise ValueError(f"{name}: an Enumeration needs its items, and only an Enumeration has items")
        enum_info = None
        if enumeration is not None:
            enum_info = (str(enumeration[0]), tuple((str(n), str(d)) for n, d in enumeration[1]))
            if not enum_info[1] or not 0 <= int(start) < len(enum_info[1]):
                raise ValueError(f"{name}: start {start!r} is not one of the items 0..{len(enum_info[1]) - 1}")
            kind = "Integer"
            minimum = 0 if minimum is None else minimum
            maximum = len(enum_info[1]) - 1 if maximum is None else maximum
        if unit is not None and unit not in UNIT_DEFINITIONS:
            raise ValueError(f"unit {unit!r} of {name} has no definition")
        if name in self.variable_decls:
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
        cls = _KIND_CLASS[kind]
        self.register_variable(cls(name, **var_kw))
        self.variable_decls[name] = VariableDecl(name, unit, causality, enum_info, minimum, maximum)
        if causality == "input" and kind == "Real" and name not in self.nonfinite_inputs_ok:
            self._input_names.append(name)

    def declare_fingerprint(self, sha256: str) -> None:
        """Declare the fingerprints, String local constants; the master refuses to couple FMUs
        whose bundled code differs (docs/design.md section 10).

        * ``model_sha256``: ``sha256``, the shaft model's sources (:data:`maglev_shaft.MODEL_SHA256`);
        * ``bundle_sha256``: every bundled Python module, ``name=sha256;...``
          (:func:`bundle_listing` of the FMU's :data:`BUNDLE_FILE`; ``""`` outside an FMU, e.g.
          when the build instantiates the class: the build writes the value into
          ``modelDescription.xml``).
        """
        self.declare("model_sha256", "local", None, "SHA-256 of the bundled shaft model sources",
                     sha256, kind="String", variability="constant")
        self.declare("bundle_sha256", "local", None,
                     "SHA-256 of the sources of each bundled Python module (name=sha256;...)",
                     bundle_listing(read_bundle(self.resources)), kind="String", variability="constant")

    # ------------------------------------------------------------------ hooks
    def _initialize(self) -> None:
        """Build the model from parameter (and input) values; raise ``ValueError`` on bad values.

        Called on demand in Initialization Mode (possibly several times) and always once in
        ``fmi2ExitInitializationMode``: it must build everything afresh from the variables.
        """

    def _step_impl(self, current_time: float, step_size: float) -> None:
        raise NotImplementedError

    def _step_size_problem(self, step_size: float) -> Optional[str]:
        """Why a finite positive ``step_size`` is refused, or ``None`` (called after a
        successful initialization, once per distinct step size).  Default: no bound."""
        return None

    def initialization_dependencies(self) -> dict[str, tuple[str, ...]]:
        """Output -> the inputs its value depends on in Initialization Mode (default: none).

        The build writes them into ``<InitialUnknowns>`` (``orchestrator.build``); at
        communication points no output depends on an input (outputs change only in
        ``fmi2DoStep``).
        """
        return {}

    def _enumeration_references(self) -> list[int]:
        """Value references of the variables declared as Enumerations (held as Integers here).

        Read by the native wrapper at instantiation: FMI 3.0 accesses Enumerations with
        ``fmi3Get/SetInt64`` and Integers with ``fmi3Get/SetInt32`` (FMI 2.0 both with
        ``fmi2Get/SetInteger``), and it refuses the other function for each.
        """
        return sorted(vr for vr, var in self.vars.items()
                      if (info := self.variable_decls.get(var.name)) is not None and info.enumeration is not None)

    def _time_reference(self) -> int:
        """Value reference of the independent variable ``time`` of the FMU's FMI 3.0 variant: one
        more than the largest of the declared variables, as ``orchestrator.fmi3_build`` declares
        it (FMI 3.0 requires an independent variable; FMI 2.0 leaves it implicit).  The native
        wrapper answers ``fmi3GetFloat64`` of it with the current communication point.
        """
        return max(self.vars, default=-1) + 1

    def _internal_state(self) -> dict[str, Any]:
        return {}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        pass

    # ------------------------------------------------------------------ reporting
    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: Optional[str] = None,
            debug: Any = None) -> None:
        """Queue ``msg`` for the host's logger, ``#`` escaped as ``##`` (FMI 2.0 section 2.1.5,
        :func:`fmi_log_escape`) where PythonFMU's binary forwards it as it is; the project's
        native wrapper (``fmi_error_status``) escapes every message itself."""
        super().log(msg if self.fmi_error_status else fmi_log_escape(msg), status, category, debug)

    def _refuse(self, message: str, error: type[FmiCallError]) -> None:
        """Report a refused call: log it with status error, then, with ``fmi_error_status``,
        raise ``error`` (see the module docstring)."""
        text = _one_line(f"{self.modelName} '{self.instance_name}': {message}")
        self.log(text, Fmi2Status.error)
        if self.fmi_error_status:
            raise error(text)

    def _set_state(self, state: str) -> None:
        self._state = state
        vars(self).pop("_plans", None)          # plans depend on the state

    def to_xml(self, model_options: Optional[dict[str, str]] = None) -> Any:
        """PythonFMU's ``modelDescription.xml``, whose start values PythonFMU reads through
        ``get_*`` of this (Instantiated) instance: allowed here, for the build, and only here
        (FMI 2.0 4.2.4 allows no getter in Instantiated)."""
        self._set_state(self._state)            # drop the plans of the state
        self.__dict__["_describing"] = True
        try:
            return super().to_xml(model_options or {})
        finally:
            del self.__dict__["_describing"]
            self._set_state(self._state)

    # ------------------------------------------------------------------ FMI entry points
    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        if not states.allowed(self._state, "setup"):
            self._refuse(f"fmi2SetupExperiment {_STATE_TEXT[self._state]} is not allowed",
                         FmiStateError)
            return
        self._setup_experiment(start_time, stop_time, tolerance)

    def _setup_experiment(self, start_time: float, stop_time: Optional[float],
                          tolerance: Optional[float]) -> None:
        """Hook of ``fmi2SetupExperiment`` (called only where the state allows it)."""

    def enter_initialization_mode(self) -> None:
        if not states.allowed(self._state, "enter_init"):
            self._refuse(f"fmi2EnterInitializationMode {_STATE_TEXT[self._state]} is not allowed",
                         FmiStateError)
            return
        self._set_state(_after("enter_init"))

    def exit_initialization_mode(self) -> None:
        if not states.allowed(self._state, "exit_init"):
            self._refuse(f"fmi2ExitInitializationMode {_STATE_TEXT[self._state]} is not allowed "
                         "(call fmi2EnterInitializationMode first, once)", FmiStateError)
            return
        self._set_state(_after("exit_init"))
        self._initial_build = None
        try:
            self._initialize()       # authoritative: the run continues from this build
        except Exception as exc:  # every failure must reach the log
            msg = _one_line(f"{self.modelName} '{self.instance_name}': initialization failed: {exc}")
            self._failed_message = msg
            self._initialized = False
            if self.fmi_error_status:
                self.log(msg, Fmi2Status.error)     # the wrapper adds the traceback
                raise InitializationError(msg) from exc
            self.log(msg + "\n" + traceback.format_exc(), Fmi2Status.error)
            return  # no raise: see the module docstring
        self._initialized = True

    def terminate(self) -> None:
        if not states.allowed(self._state, "terminate"):
            self._refuse(f"fmi2Terminate {_STATE_TEXT[self._state]} is not allowed", FmiStateError)
            return
        self._set_state(_after("terminate"))

    def do_step(self, current_time: float, step_size: float) -> bool:
        if step_size != self._accepted_step or self._state is not _STEP:
            problem = self._step_problem(step_size)
            if problem is not None:
                self._refuse(problem[0], problem[1])
                return False
            self._accepted_step = step_size
        try:
            return self._guarded_step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - no exception may reach PythonFMU (fmi2Fatal)
            self.log(f"{self.modelName} '{self.instance_name}' at t = {current_time:.9g} s: "
                     f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}", Fmi2Status.error)
            return False

    def _step_problem(self, step_size: float) -> Optional[tuple[str, type[FmiCallError]]]:
        """Why ``fmi2DoStep`` with ``step_size`` is refused in the current state, or ``None``."""
        if not states.allowed(self._state, "do_step"):
            return f"fmi2DoStep {_STATE_TEXT[self._state]} is not allowed", FmiStateError
        if not self._initialized:
            return (self._failed_message or "fmi2DoStep called before a successful initialization",
                    FmiStateError)
        if not (math.isfinite(step_size) and step_size > 0.0):
            return f"communication step size {step_size!r} must be finite and > 0", StepSizeError
        why = self._step_size_problem(step_size)
        if why is not None:
            return why, StepSizeError
        return None

    def _guarded_step(self, current_time: float, step_size: float) -> bool:
        """Input checks of :meth:`do_step`, then :meth:`_step_impl` (errors: see ``do_step``)."""
        getter = vars(self).get("_inputs_getter")
        if getter is None:          # one C call for the values of the checked inputs
            names = self._input_names
            getter = (operator.attrgetter(*names) if len(names) > 1 else
                      (lambda obj: (getattr(obj, names[0]),)) if names else (lambda obj: ()))
            vars(self)["_inputs_getter"] = getter
        values = getter(self)
        bad = [] if math.isfinite(sum(values)) else [       # sum: overflow only leads to the check
            n for n, v in zip(self._input_names, values, strict=True) if not math.isfinite(v)]
        if bad:
            self.log(f"{self.modelName} '{self.instance_name}' at t = {current_time:.9g} s: "
                     f"non-finite input(s) {', '.join(f'{n} = {getattr(self, n)!r}' for n in bad)}; "
                     "step refused, state kept", Fmi2Status.error)
            return False
        self._step_impl(current_time, step_size)
        return True

    # ------------------------------------------------------------------ outputs in Initialization Mode
    def _build_for_initialization_mode(self) -> bool:
        """Build the model from the parameters and inputs set so far, unless they are those of
        the last build; ``False`` (after reporting) if that build failed."""
        key = tuple(v.getter() for v in self.vars.values() if v.causality in _FREE)
        last = self._initial_build
        if last is None or last[0] != key:
            try:
                self._initialize()
                last = (key, None)
            except Exception as exc:  # noqa: BLE001 - reported below
                last = (key, f"outputs are not available in Initialization Mode: building the model "
                             f"from the parameters set so far failed: {exc}")
            self._initial_build = last
        if last[1] is not None:
            self._refuse(last[1], InitializationError)
            return False
        return True

    # ------------------------------------------------------------------ variable access
    # PythonFMU's get_real/set_real look every variable up, check its type and call a getter
    # or setter lambda per value.  A master asks for the same value references every step, so
    # for each function and list of references the work is planned once per FMI state: the
    # checks (known value references, type, whether the state allows setting), then, for
    # attribute-backed Real variables (declared without getter/setter), one
    # operator.attrgetter to read and one __dict__.update to write; anything else goes through
    # the variables' own getters/setters.  A refused call gets a plan that reports it.
    def _set_refusal(self, var: Any) -> Optional[str]:
        """Why the current state does not allow setting ``var`` (FMI 2.0, 4.2.4), or ``None``."""
        caus, variability = var.causality, var.variability
        what = f"{var.name} ({caus.name if caus else 'local'}, {variability.name if variability else 'continuous'})"
        if variability == Fmi2Variability.constant:
            return f"{what} is a constant"
        if caus not in _FREE or var.setter is None:
            return f"{what} is computed by the model: only parameters and inputs can be set"
        if not states.allowed(self._state, "set"):
            return f"{what} cannot be set {_STATE_TEXT[self._state]}"
        if (self._state == _STEP and caus == Fmi2Causality.parameter
                and variability != Fmi2Variability.tunable):
            return (f"{what} cannot be set after fmi2ExitInitializationMode: only inputs and "
                    "tunable parameters can")
        return None

    def _plan(self, kind: str, vrs: list[int], setting: bool) -> Callable[..., Any]:
        # plans take the instance as an argument: no reference cycle through the instance
        cache = vars(self).setdefault("_plans", {})
        key = (kind, setting, tuple(vrs))
        plan = cache.get(key)
        if plan is None:
            plan = cache[key] = self._make_plan(kind, key[2], setting)
        return plan

    def _make_plan(self, kind: str, vrs: tuple[int, ...], setting: bool) -> Callable[..., Any]:
        function = f"fmi2{'Set' if setting else 'Get'}{kind}"
        cls = _KIND_CLASS[kind]
        if (not setting and vrs and not states.allowed(self._state, "get")
                and not self.__dict__.get("_describing")):
            return self._refusal_plan(kind, setting, f"{function} {_STATE_TEXT[self._state]} is not "
                                      "allowed", FmiStateError)
        variables = []
        for vr in vrs:
            var = self.vars.get(vr) if isinstance(vr, int) else None
            if var is None:
                return self._refusal_plan(kind, setting, f"{function}: unknown value reference {vr!r}",
                                          VariableAccessError)
            if not isinstance(var, cls):
                return self._refusal_plan(
                    kind, setting, f"{function}: value reference {vr} ({var.name}) is "
                    f"{_article(type(var).__name__)}, not {_article(kind)}", VariableTypeError)
            if setting:
                why = self._set_refusal(var)
                if why is not None:
                    return self._refusal_plan(kind, setting,
                                              f"{function} refused: {why}",
                                              VariableAccessError)
            variables.append(var)
        names = tuple(v.name for v in variables)
        plain = kind == "Real" and all(
            n in self._plain_attributes and "." not in n and n in self.__dict__
            and not hasattr(type(self), n) for n in names)
        convert = _CONVERT[kind]
        plan: Callable[..., Any]
        if setting and plain:
            def set_plain(obj: Any, _vrs: list[int], values: list[Any]) -> None:
                obj.__dict__.update(zip(names, values, strict=True))
            plan = set_plain
        elif setting:
            def set_each(obj: Any, vrs_: list[int], values: list[Any]) -> None:
                for vr, value in zip(vrs_, values, strict=True):
                    obj.vars[vr].setter(value)
            plan = set_each
        elif plain and len(names) > 1:
            get = operator.attrgetter(*names)

            def get_plain(obj: Any, _vrs: list[int]) -> list[Any]:
                return list(map(float, get(obj)))
            plan = get_plain
        else:
            def get_each(obj: Any, vrs_: list[int]) -> list[Any]:
                return [convert(obj.vars[vr].getter()) for vr in vrs_]
            plan = get_each
        bounded = [(i, info) for i, info in enumerate(self.variable_decls.get(n) for n in names)
                   if info is not None and (info.minimum is not None or info.maximum is not None)]
        if setting and bounded:
            write = plan

            def set_in_range(obj: Any, vrs_: list[int], values: list[Any]) -> None:
                for i, info in bounded:        # every value checked before any is written
                    problem = info.range_problem(values[i])
                    if problem is not None:
                        obj._refuse(f"{function} refused: {problem}", VariableAccessError)
                        return
                write(obj, vrs_, values)
            plan = set_in_range
        if (not setting and self._state == _INITIALIZATION
                and any(v.causality in _COMPUTED for v in variables)):
            read = plan

            def get_initialized(obj: Any, vrs_: list[int]) -> list[Any]:
                obj._build_for_initialization_mode()
                return read(obj, vrs_)
            plan = get_initialized
        return plan

    @staticmethod
    def _refusal_plan(kind: str, setting: bool, message: str,
                      error: type[FmiCallError]) -> Callable[..., Any]:
        placeholder = _PLACEHOLDER[kind]
        if setting:
            def refuse_set(obj: Any, _vrs: list[int], _values: list[Any]) -> None:
                obj._refuse(message, error)
            return refuse_set

        def refuse_get(obj: Any, vrs_: list[int]) -> list[Any]:
            obj._refuse(message, error)
            return [placeholder] * len(vrs_)
        return refuse_get

    def get_real(self, vrs: list[int]) -> list[float]:
        """``fmi2GetReal``, planned once per list of value references (see above)."""
        return self._plan("Real", vrs, False)(self, vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """``fmi2SetReal``, planned once per list of value references (see above)."""
        self._plan("Real", vrs, True)(self, vrs, values)

    def get_integer(self, vrs: list[int]) -> list[int]:
        """``fmi2GetInteger`` (checked like :meth:`get_real`)."""
        return self._plan("Integer", vrs, False)(self, vrs)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """``fmi2SetInteger`` (checked like :meth:`set_real`)."""
        self._plan("Integer", vrs, True)(self, vrs, values)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """``fmi2GetBoolean`` (checked like :meth:`get_real`)."""
        return self._plan("Boolean", vrs, False)(self, vrs)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """``fmi2SetBoolean`` (checked like :meth:`set_real`)."""
        self._plan("Boolean", vrs, True)(self, vrs, values)

    def get_string(self, vrs: list[int]) -> list[str]:
        """``fmi2GetString`` (checked like :meth:`get_real`)."""
        return self._plan("String", vrs, False)(self, vrs)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """``fmi2SetString`` (checked like :meth:`set_real`)."""
        self._plan("String", vrs, True)(self, vrs, values)

    # ------------------------------------------------------------------ FMU state
    # fmi2GetFMUstate/fmi2SetFMUstate keep the FMI state too: FMI 2.0 lets a host restore a
    # state taken in step mode after fmi2Terminate or an error, and the instance is then in
    # step mode again.
    #
    # A state carries the identity of its FMU (``__fmu__``, the model name; the native wrapper
    # adds model identifier and GUID in memory and in the serialized bytes).  Deserialized
    # bytes come from outside: :meth:`_fmu_state_from_bytes` marks them, and before they are
    # restored :meth:`_fmu_state_problem` checks them like fmi2Set* and the initialization
    # check the same values (every variable present with a value of its type and range, the
    # constants those of this build, the parameters accepted by the model).  A refused state
    # changes nothing.
    def _get_fmu_state(self) -> dict[str, Any]:
        state = super()._get_fmu_state()
        state["__internal__"] = self._internal_state()
        state["__initialized__"] = self._initialized
        state["__fmi_state__"] = self._state
        state["__fmu__"] = self.modelName
        return state

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        """PythonFMU's JSON form, marked as coming from outside (checked before it is
        restored).  Never raises (PythonFMU's own binary turns an exception into
        ``fmi2Fatal``): malformed bytes give a state that every restore refuses."""
        try:
            data = json.loads(bytes(state).decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            return {_FROM_BYTES: True, _MALFORMED: f"{type(exc).__name__}: {_one_line(str(exc))}"}
        if not isinstance(data, dict):
            return {_FROM_BYTES: True, _MALFORMED: f"a JSON {type(data).__name__}, not an object"}
        data[_FROM_BYTES] = True
        return data

    def _fmu_state_problem(self, state: Any) -> Optional[str]:
        """Why ``state`` is not restored into this instance, or ``None`` (see above)."""
        if not isinstance(state, dict):
            return f"not an FMU state of {self.modelName}"
        fmu = state.get("__fmu__")
        if fmu is not None and fmu != self.modelName:
            return f"the FMU state belongs to the FMU {fmu!r}, not to this FMU {self.modelName}"
        if state.get(_FROM_BYTES) in (None, _CHECKED):
            return None                          # taken by fmi2GetFMUstate, or checked already
        if _MALFORMED in state:
            return f"malformed FMU state ({state[_MALFORMED]})"
        by_name = {v.name: v for v in self.vars.values()}
        unknown = sorted(set(state) - set(by_name) - _STATE_KEYS - {_FROM_BYTES})
        missing = sorted(set(by_name) - set(state)) + sorted(_STATE_KEYS - set(state))
        if unknown or missing:
            return (f"malformed FMU state: {len(unknown)} unknown entries ({', '.join(unknown[:3])}), "
                    f"{len(missing)} missing ({', '.join(missing[:3])})")
        for name, var in by_name.items():
            value = state[name]
            if not _STATE_VALUE_OK[type(var)](value):
                return f"{name} = {value!r} is not {_article(type(var).__name__)} value"
            if var.variability == Fmi2Variability.constant and value != var.getter():
                return f"the constant {name} differs from this FMU's: a state of another build"
            info = self.variable_decls.get(name)
            problem = info.range_problem(value) if info is not None else None
            if problem is not None:
                return problem
        if state["__fmi_state__"] not in _STATE_TEXT or not isinstance(state["__initialized__"], bool):
            return "malformed FMU state: __fmi_state__ or __initialized__"
        values = {name: state[name] for name, var in by_name.items() if var.causality in _FREE}
        problem = self._restored_state_problem(values, state["__internal__"], state["__initialized__"])
        return None if problem is None else _one_line(problem)

    def _check_fmu_state(self, state: Any) -> None:
        """Refuse (log, and raise :class:`RestoreError` with ``fmi_error_status``) a state that
        :meth:`_fmu_state_problem` does not accept; the native wrapper calls it at
        ``fmi2DeSerializeFMUstate`` and before ``fmi2SetFMUstate``."""
        problem = self._fmu_state_problem(state)
        if problem is not None:
            self._refuse(f"FMU state refused, nothing was changed: {problem}", RestoreError)
        elif isinstance(state, dict) and state.get(_FROM_BYTES) is True:
            state[_FROM_BYTES] = _CHECKED

    def _restored_state_problem(self, values: dict[str, Any], internal: Any,
                                initialized: bool) -> Optional[str]:
        """Hook: why a deserialized state cannot be restored, or ``None`` if it can.

        ``values`` are its parameters and inputs, ``internal`` what :meth:`_internal_state`
        returned, ``initialized`` whether the instance was initialized: a slave checks here
        what its initialization would check of these values, and that ``internal`` restores
        without an error.  Default: only a state taken before the initialization (with the
        default empty internal state) is restored from bytes."""
        if initialized or internal != {}:
            return f"{self.modelName} does not restore the state of an initialized instance from bytes"
        return None

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        problem = self._fmu_state_problem(state)
        if problem is not None:
            self._refuse(f"FMU state refused, nothing was changed: {problem}", RestoreError)
            return
        state = dict(state)
        for key in (_FROM_BYTES, "__fmu__"):
            state.pop(key, None)
        internal = state.pop("__internal__", {})
        self._initialized = bool(state.pop("__initialized__", self._initialized))
        fmi_state = state.pop("__fmi_state__", self._state)
        if fmi_state in _STATE_TEXT:
            self._set_state(next(s for s in _STATE_TEXT if s == fmi_state))   # the module's string
        self._accepted_step = math.nan
        by_name = {v.name: v for v in self.vars.values()}
        for name, value in state.items():
            var = by_name.get(name)
            if var is not None and var.setter is not None:
                var.setter(value)
        self._restore_internal_state(internal)
