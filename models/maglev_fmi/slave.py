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

State machine (FMI 2.0 section 4.2.4, co-simulation; declared once in :mod:`maglev_fmi.states`,
which the native wrapper's ``fmi_states.h`` is generated from): *instantiated* ->
``fmi2EnterInitializationMode`` -> *Initialization Mode* -> ``fmi2ExitInitializationMode`` ->
*step mode* (stepComplete) -> ``fmi2Terminate`` -> *terminated*.  A call outside its states is
refused (``fmi2EnterInitializationMode`` or ``fmi2ExitInitializationMode`` out of order,
``fmi2DoStep`` before initialization or after ``fmi2Terminate``, ``fmi2Terminate`` twice,
``fmi2SetupExperiment`` after ``fmi2EnterInitializationMode``, a getter before it).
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
  logged error at once)."""
from __future__ import annotations

import math
import operator
import traceback
from typing import Any, Callable, ClassVar, Optional, Sequence

from pythonfmu import Fmi2Initial, Fmi2Variability
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from . import states
from .access import PlannedAccess
from .bundle import bundle_listing, read_bundle
from .compiled import CompiledStep, packed_buffer
from .declaration import FmuDeclaration
from .errors import FmiCallError, FmiStateError, InitializationError, StepSizeError, fmi_log_escape, one_line
from .fmu_state import FmuStates
from .refcount import pin_slave_module
from .units import UNIT_DEFINITIONS
from .variables import CAUSALITY, FREE, KIND_CLASS, VariableDecl

__all__ = ["ModelSlave"]


def _after(operation: str) -> str:
    """The state after ``operation`` succeeded (:func:`maglev_fmi.states.after`)."""
    state = states.after(operation)
    assert state is not None, operation
    return state


class ModelSlave(PlannedAccess, FmuStates):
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
        self._state = states.INSTANTIATED
        self._accepted_step = math.nan             # last step size that passed the checks
        self._initial_build: Optional[tuple[tuple[Any, ...], Optional[str]]] = None
        self._describing = False                   # to_xml reads start values (allowed there)
        self._sampling_period: Optional[str] = None
        self._compiled: Optional[CompiledStep] = None     # the compiled step path (native wrapper)
        self._compiled_reported = False
        self._entry_step: Optional[CompiledStep] = None   # the step kernel's C entry (use_entry)
        self._no_entry = "this FMU steps in Python only"
        self._packed_inputs: tuple[str, ...] = ()
        self._packed_outputs: tuple[str, ...] = ()

    # ------------------------------------------------------------------ declaration
    def declare(self, name: str, causality: str, unit: Optional[str], description: str,
                start: Any = 0.0, *, kind: str = "Real", variability: Optional[str] = None,
                getter: Optional[Callable[[], Any]] = None,
                setter: Optional[Callable[[Any], None]] = None,
                enumeration: Optional[tuple[str, Sequence[tuple[str, str]]]] = None,
                minimum: Optional[float] = None, maximum: Optional[float] = None,
                nonfinite_ok: bool = False) -> None:
        """Declare one FMI variable held in the attribute ``name`` (the FMUs declare theirs with
        :meth:`declare_interface`).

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
            Integer and the build (``orchestrator.fmu_build.build``) writes the ``<Enumeration>`` and its
            ``<TypeDefinitions>`` into ``modelDescription.xml``.
        minimum, maximum : float, optional
            The allowed range of a Real, Integer or Enumeration (an Enumeration defaults to its
            items' values): written as ``min``/``max`` into ``modelDescription.xml`` by the build;
            a set outside it is refused and changes nothing.
        nonfinite_ok : bool
            A Real input that may be NaN or Inf (handled by the model, e.g. a failed sensor);
            every other non-finite Real input makes ``fmi2DoStep`` refuse the step.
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
        caus = CAUSALITY[causality]
        if variability is None:
            variability = "fixed" if causality == "parameter" else (
                "continuous" if kind == "Real" else "discrete")
        var_kw: dict[str, Any] = dict(causality=caus, description=description,
                                      variability=Fmi2Variability[variability],
                                      getter=getter, setter=setter)
        if causality == "output" or (causality == "local" and variability == "constant"):
            var_kw["initial"] = Fmi2Initial.exact
        cls = KIND_CLASS[kind]
        self.register_variable(cls(name, **var_kw))
        self.variable_decls[name] = VariableDecl(name, unit, causality, enum_info, minimum, maximum)
        if causality == "input" and kind == "Real" and not nonfinite_ok:
            self._input_names.append(name)

    def declare_interface(self, declaration: FmuDeclaration) -> None:
        """Declare the FMU's parameters, then its ports, in the order of ``declaration`` (the
        order of the value references), and remember its sampling period
        (:meth:`interface_annotation`)."""
        for p in declaration.parameters:
            self.declare(p.name, "parameter", p.unit, p.description, p.default, kind=p.kind,
                         variability=p.variability, enumeration=p.enumeration, minimum=p.minimum,
                         maximum=p.maximum)
        for port in declaration.ports:
            self.declare(port.name, port.causality, port.unit, port.description, port.start,
                         nonfinite_ok=port.nonfinite_ok)
        self._sampling_period = declaration.sampling_period
        # the ports packed in declared order, as a step kernel reads and writes them (pack_ports)
        self._packed_inputs, self._packed_outputs = declaration.inputs, declaration.outputs
        self._read_inputs = operator.attrgetter(*self._packed_inputs) if self._packed_inputs else (lambda o: ())
        self._read_outputs = operator.attrgetter(*self._packed_outputs) if self._packed_outputs else (lambda o: ())
        self.io_in = packed_buffer(len(self._packed_inputs))
        self.io_out = packed_buffer(len(self._packed_outputs))

    def pack_ports(self) -> None:
        """The declared inputs and outputs into :attr:`io_in` and :attr:`io_out` (the buffers a
        step kernel reads and writes, in declared order)."""
        self.io_in[:] = self._read_inputs(self)
        self.io_out[:] = self._read_outputs(self)

    def unpack_outputs(self) -> None:
        """:attr:`io_out` into the declared outputs."""
        vars(self).update(zip(self._packed_outputs, self.io_out.tolist(), strict=True))

    def use_entry(self, entry: Optional[int], arrays: Callable[[], Sequence[Any]]) -> Optional[CompiledStep]:
        """The step kernel's C entry (address, ``None`` where the kernels are not compiled) over
        ``arrays`` (with :attr:`io_in`, :attr:`io_out` among them): what :meth:`_compiled_path`
        hands the native wrapper, and what the Python path calls where it can (one copy of the
        machine code per process)."""
        self._entry_step = None if entry is None else self.compiled_step(
            entry, arrays, self.io_in, self.io_out, self._packed_inputs, self._packed_outputs)
        if entry is None:
            self._no_entry = "the kernels run as Python (MAGLEV_JIT=0, or numba is not installed)"
        return self._entry_step

    def interface_annotation(self) -> dict[str, str]:
        """What the master checks of this FMU, by the names of the variables that carry it: the
        build writes it into ``modelDescription.xml`` as the tool annotation
        :data:`orchestrator.version.ANNOTATION_TOOL` (the master reads it back).

        * ``samplingPeriod``: the parameter ``Ta`` that the communication step must divide;
        * ``modelFingerprint``, ``bundleFingerprint``: the fingerprints
          (:meth:`declare_fingerprint`) that must agree between the FMUs of one process.
        """
        out = {}
        if self._sampling_period is not None:
            out["samplingPeriod"] = self._sampling_period
        for key, name in (("modelFingerprint", "model_sha256"), ("bundleFingerprint", "bundle_sha256")):
            if name in self.variable_decls:
                out[key] = name
        return out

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

        The build writes them into ``<InitialUnknowns>`` (``orchestrator.fmu_build.build``); at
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
        more than the largest of the declared variables, as ``orchestrator.fmu_build.fmi3_build`` declares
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
        text = one_line(f"{self.modelName} '{self.instance_name}': {message}")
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
        self._describing = True
        try:
            return super().to_xml(model_options or {})
        finally:
            self._describing = False
            self._set_state(self._state)

    # ------------------------------------------------------------------ FMI entry points
    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        if not states.allowed(self._state, "setup"):
            self._refuse(f"fmi2SetupExperiment {states.when(self._state)} is not allowed",
                         FmiStateError)
            return
        self._setup_experiment(start_time, stop_time, tolerance)

    def _setup_experiment(self, start_time: float, stop_time: Optional[float],
                          tolerance: Optional[float]) -> None:
        """Hook of ``fmi2SetupExperiment`` (called only where the state allows it)."""

    def enter_initialization_mode(self) -> None:
        if not states.allowed(self._state, "enter_init"):
            self._refuse(f"fmi2EnterInitializationMode {states.when(self._state)} is not allowed",
                         FmiStateError)
            return
        self._set_state(_after("enter_init"))

    def exit_initialization_mode(self) -> None:
        if not states.allowed(self._state, "exit_init"):
            self._refuse(f"fmi2ExitInitializationMode {states.when(self._state)} is not allowed "
                         "(call fmi2EnterInitializationMode first, once)", FmiStateError)
            return
        self._set_state(_after("exit_init"))
        self._initial_build = None
        try:
            self._initialize()       # authoritative: the run continues from this build
        except Exception as exc:  # every failure must reach the log
            msg = one_line(f"{self.modelName} '{self.instance_name}': initialization failed: {exc}")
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
            self._refuse(f"fmi2Terminate {states.when(self._state)} is not allowed", FmiStateError)
            return
        self._set_state(_after("terminate"))

    def do_step(self, current_time: float, step_size: float) -> bool:
        if step_size != self._accepted_step or self._state is not states.STEP:
            problem = self._step_problem(step_size)
            if problem is not None:
                self._refuse(problem[0], problem[1])
                return False
            self._accepted_step = step_size
        try:
            return self._guarded_step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - no exception may reach PythonFMU (fmi2Fatal)
            self._report_step_failure(current_time, exc)
            return False

    def _report_step_failure(self, current_time: float, exc: Exception) -> None:
        """Log a step the model could not complete (``fmi2Discard`` follows), with the traceback."""
        self.log(f"{self.modelName} '{self.instance_name}' at t = {current_time:.9g} s: "
                 f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}", Fmi2Status.error)

    def _step_problem(self, step_size: float) -> Optional[tuple[str, type[FmiCallError]]]:
        """Why ``fmi2DoStep`` with ``step_size`` is refused in the current state, or ``None``."""
        if not states.allowed(self._state, "do_step"):
            return f"fmi2DoStep {states.when(self._state)} is not allowed", FmiStateError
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

    # ------------------------------------------------------------------ the compiled step path
    def _compiled_path(self) -> CompiledStep | str:
        """Hook: the slave's :class:`~maglev_fmi.compiled.CompiledStep`, built after a successful
        initialization, or why it has none.  The default: the entry of :meth:`use_entry`, if any."""
        return self._entry_step if self._entry_step is not None else self._no_entry

    def _pack_step_state(self) -> None:
        """Hook: the values of variables that a step reads (tunable parameters) into the arrays
        of the step; called before every Python step and after every Python call while the
        compiled step path is on (:meth:`_compiled_push`)."""

    def compiled_step(self, entry: int, arrays: Callable[[], Sequence[Any]], inputs: Any, outputs: Any,
                      input_names: Sequence[str], output_names: Sequence[str]) -> CompiledStep:
        """A :class:`~maglev_fmi.compiled.CompiledStep` of this slave's variables (for
        :meth:`_compiled_path`)."""
        vr_of = {var.name: vr for vr, var in self.vars.items()}
        return CompiledStep(entry, arrays, inputs, outputs, input_names, output_names,
                            [vr_of[n] for n in input_names], [vr_of[n] for n in output_names])

    def _compiled_report(self, current_time: float, step_size: float, code: int) -> None:
        """Hook: what a compiled step that returned ``code`` (not ``DONE``/``DEFER``) reports:
        log an event, or raise for a step the model could not complete (the default)."""
        raise RuntimeError(f"the compiled step returned code {code}")

    def _compiled_step(self) -> Optional[tuple[Any, ...]]:
        """Called by the native wrapper after ``fmi2ExitInitializationMode``: the compiled step
        (:meth:`~maglev_fmi.compiled.CompiledStep.native`), or ``None`` after logging once
        why the steps take the Python path (docs/native_wrapper.md)."""
        self._compiled = None
        why: Optional[str] = None
        if not self._initialized:
            why = "not initialized"
        else:
            try:
                path = self._compiled_path()
            except Exception as exc:  # noqa: BLE001 - the Python path is always there
                path = f"{type(exc).__name__}: {one_line(str(exc))}"
            if isinstance(path, str):
                why = path
            else:
                self._compiled = path
                self._pack_step_state()
                path.push(self)
        if not self._compiled_reported:          # once per instance
            self._compiled_reported = True
            self.log(f"{self.modelName} '{self.instance_name}': " + (
                f"fmi2DoStep takes the Python path: {why}" if why is not None else
                "fmi2DoStep, fmi2SetReal of inputs and fmi2GetReal of inputs and outputs take the compiled path"),
                Fmi2Status.ok)
        return None if self._compiled is None else self._compiled.native()

    def _compiled_pull(self) -> None:
        """Called by the native wrapper before a Python call: the compiled step's buffers into
        the variables."""
        if self._compiled is not None:
            self._compiled.pull(self)

    def _compiled_push(self) -> bool:
        """Called by the native wrapper after a Python call: the variables into the compiled
        step's buffers; ``False`` if the compiled step cannot go on (the wrapper drops it)."""
        if self._compiled is None or not self._initialized:
            self._compiled = None
            return False
        self._pack_step_state()
        self._compiled.push(self)
        return True

    def _compiled_event(self, current_time: float, step_size: float, code: int) -> bool:
        """Called by the native wrapper (after :meth:`_compiled_pull`) for a compiled step that
        returned ``code``: ``True`` (``fmi2OK``) once its event is reported, ``False``
        (``fmi2Discard``) after logging why the model could not complete it, as ``do_step``."""
        try:
            self._compiled_report(current_time, step_size, code)
        except Exception as exc:  # noqa: BLE001 - reported like a failed Python step
            self._report_step_failure(current_time, exc)
            return False
        return True

    # ------------------------------------------------------------------ outputs in Initialization Mode
    def _build_for_initialization_mode(self) -> bool:
        """Build the model from the parameters and inputs set so far, unless they are those of
        the last build; ``False`` (after reporting) if that build failed."""
        key = tuple(v.getter() for v in self.vars.values() if v.causality in FREE)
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
