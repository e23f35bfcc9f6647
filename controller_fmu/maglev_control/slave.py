"""FMI adapter of the current controller: FMI variables <-> :class:`DiscreteFlatnessController`.

Timing (docs/design.md section 7): the master's communication step is ``h = Ta/N``; ``fmi2DoStep``
refuses any other step (an error, see :mod:`maglev_fmi`), so ``Ta`` bounds the step.  In the step
that starts on a sample instant ``t_k = k Ta`` the controller samples its inputs and computes
``U_{k+1}``; the outputs switch to ``U_{k+1}`` at the end of the step that reaches
``t_{k+1}``, and hold until ``t_{k+2}``.  Steps in between only advance time and update the
reference outputs ``*_ref`` (the reference trajectory at each communication point, for
logging; estimates and inputs stay at their sample values).
"""
from __future__ import annotations

import operator
from typing import Any, Callable, ClassVar

import numpy as np
from pythonfmu.enums import Fmi2Status

from maglev_fmi import FmuDeclaration, ModelSlave
from maglev_fmi.compiled import DONE, EVENT, FAILED
from maglev_shaft import MODEL_SHA256, SENSOR_NAMES
from maglev_shaft.status import raise_for_status

from .builder import build_controller
from .controller import ControllerOutput, DiscreteFlatnessController, Measurement
from .estimation import SAMPLES
from .fmi_step import CLOCK, CURRENT_ENTRY, VOLTAGE_ENTRY, current_fmi_step, voltage_fmi_step
from .harmonic import check_harmonic_mode
from .interface import controller_declaration
from .pid import PidController
from .voltage import VoltageFlatnessController

__all__ = ["ControllerSlaveBase"]

_C_DISC, _C_LEV, _C_HARM = CLOCK.offsets("discretization", "levitation", "harmonic")

class ControllerSlaveBase(ModelSlave):
    """Common FMI adapter of the controller FMUs; their interface is
    :func:`maglev_control.interface.controller_declaration` (docs/interface.md)."""

    #: "current", "voltage" or "pid" (selects the declaration, maglev_control.interface)
    mode: ClassVar[str] = "current"
    # FMI variables declared in __init__ (instance attributes through ModelSlave.declare)
    discretization: int
    levitation: bool
    harmonic: int

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.ctl: DiscreteFlatnessController | PidController | None = None
        self._pending: ControllerOutput | None = None     # the PID's pending result (an FMU
        self._pending_k = -1                               # state may be taken before the initialization)
        self._start_time = 0.0
        decl = self._declaration = self.interface_declaration()
        self.declare_interface(decl)
        self.declare_fingerprint(MODEL_SHA256)
        self._parameters = decl.parameters
        # the packed layouts: the sensors and the excitation as the law reads them, the
        # outputs as maglev_control.fmi_step.show writes them (SHOWN)
        self._read_sensors = operator.attrgetter(*decl.layout("sensor"))
        self._exc_inputs = decl.layout("excitation")
        self._reference_names = decl.layout("reference")
        #: the kernel's arrays (maglev_control.fmi_step) besides the ports (io_in, io_out): the clock, samples
        self._clock = np.zeros(CLOCK.size)
        self._y = np.zeros(SAMPLES.size if self.mode == "voltage" else len(SENSOR_NAMES))
        #: the step kernel (maglev_control.fmi_step) of the flatness-based controllers
        self._kernel: Callable[..., int] = voltage_fmi_step if self.mode == "voltage" else current_fmi_step

    @classmethod
    def interface_declaration(cls) -> FmuDeclaration:
        """The FMU's interface: :func:`maglev_control.interface.controller_declaration` of its mode."""
        return controller_declaration(cls.mode)

    def _measurement(self) -> Measurement:
        return Measurement.of_signals(map(float, self._read_sensors(self)))

    # -- ModelSlave hooks
    def _setup_experiment(self, start_time: float, stop_time: Any, tolerance: Any) -> None:
        self._start_time = float(start_time)

    def _initialize(self) -> None:
        ctl = self.ctl = build_controller({p.name: getattr(self, p.name) for p in self._parameters}, self.mode)
        self._pending = None
        self._pending_k = -1
        self._entry_step = None
        if isinstance(ctl, PidController):
            self._no_entry = "the PID baseline's sample runs in Python"
            self._show(ctl.initialize(self._start_time))
            return
        ctl.prepare_initialization()
        self._clock[:] = 0.0
        self._clock[CLOCK.at("start")] = self._start_time
        self._clock[CLOCK.at("initialize")] = 1.0
        self._y[:] = 0.0
        self._pack_step_state()
        # the initial sample and its outputs through the step kernel: its C entry where there is
        # one (so that a process loads that machine code alone), else the kernel from Python
        entry = self.use_entry((VOLTAGE_ENTRY if self.mode == "voltage" else CURRENT_ENTRY).address(),
                               self._kernel_arrays)
        code = (entry.step(self._start_time, 0.0) if entry is not None else
                self._kernel(*self._kernel_arrays(), self._start_time, 0.0))
        if code != DONE:
            raise_for_status(code - FAILED)
        self.unpack_outputs()

    def _pack_step_state(self) -> None:
        """The tunable parameters into the clock (:data:`maglev_control.fmi_step.CLOCK`)."""
        clock = self._clock
        clock[_C_DISC] = float(int(self.discretization))
        clock[_C_LEV] = 1.0 if self.levitation else 0.0
        check_harmonic_mode(int(self.harmonic))
        clock[_C_HARM] = float(int(self.harmonic))

    def _kernel_arrays(self) -> tuple[Any, ...]:
        """The arrays of :func:`maglev_control.fmi_step.current_fmi_step` (or ``voltage_``), in order."""
        ctl = self.ctl
        assert isinstance(ctl, DiscreteFlatnessController)
        grid = (ctl.grid,) if isinstance(ctl, VoltageFlatnessController) else ()
        return (ctl.packed, ctl.law, ctl.sub, ctl.state, ctl.obs, *grid, self.io_in, self.io_out, self._clock,
                ctl._out, self._y)

    def _step_impl(self, current_time: float, step_size: float) -> None:
        if isinstance(self.ctl, PidController):
            self._pid_step(current_time, step_size)
            return
        self.pack_ports()                                # (the outputs: the step changes only some)
        self._pack_step_state()
        compiled = self._compiled
        code = (compiled.step(float(current_time), float(step_size)) if compiled is not None else
                self._kernel(*self._kernel_arrays(), float(current_time), float(step_size)))
        self.unpack_outputs()
        if code != DONE:
            self._compiled_report(current_time, step_size, code)

    def _compiled_report(self, current_time: float, step_size: float, code: int) -> None:
        """A sample whose set of failed sensors changed (warning), or that failed (raises)."""
        ctl = self.ctl
        assert isinstance(ctl, DiscreteFlatnessController)
        if code >= FAILED:
            raise_for_status(code - FAILED)
        if code != EVENT:
            raise RuntimeError(f"the compiled step failed (code {code}; numba printed the exception to stderr)")
        Ta = ctl.settings.Ta
        ctl.note_missing()
        self._log_missing(self._start_time + round((current_time - self._start_time) / Ta) * Ta, ctl.missing)

    def _log_missing(self, t: float, missing: tuple[str, ...]) -> None:
        """The warning of a sample at ``t`` whose set of failed sensors changed to ``missing``."""
        if missing:
            self.log(f"{self.modelName} '{self.instance_name}' at t = {t:.9g} s: non-finite "
                     f"measurement of {', '.join(missing)}; predicting with the observer", Fmi2Status.warning)
        else:
            self.log(f"{self.modelName} '{self.instance_name}' at t = {t:.9g} s: "
                     "measurements finite again; observer corrected", Fmi2Status.warning)

    def _pid_step(self, current_time: float, step_size: float) -> None:
        """The PID baseline's step: its sample in Python, the timing of the module docstring."""
        ctl = self.ctl
        assert isinstance(ctl, PidController)
        Ta = ctl.settings.Ta
        rel = (current_time - self._start_time) / Ta
        k = round(rel)
        ctl.discretization = int(self.discretization)
        ctl.enabled = bool(self.levitation)
        ctl.harmonic = int(self.harmonic)
        if abs(rel - k) < 1e-6:
            ctl.excitation = np.array([float(getattr(self, name)) for name in self._exc_inputs])
            before = ctl.missing
            self._pending = ctl.step(self._start_time + k * Ta, self._measurement())
            self._pending_k = k + 1
            if ctl.missing != before:
                self._log_missing(self._start_time + k * Ta, ctl.missing)
        end = (current_time + step_size - self._start_time) / Ta
        if self._pending is not None and abs(end - self._pending_k) < 1e-6:
            self._show(self._pending)
            self._pending = None
        else:
            self._show_reference(current_time + step_size)

    def _step_size_problem(self, step_size: float) -> str | None:
        """The communication step must be ``Ta/N`` for an integer ``N >= 1``: ``Ta`` is the
        bound (docs/design.md section 7)."""
        assert self.ctl is not None
        Ta = self.ctl.settings.Ta
        n = Ta / step_size
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            return (f"communication step {step_size!r} s does not divide Ta = {Ta!r} s "
                    "(it must be Ta/N for an integer N >= 1, so at most Ta)")
        return None

    def _show(self, out: ControllerOutput) -> None:
        assert self.ctl is not None
        values = (out.coil.tolist() + [out.D_phi] + out.ref.tolist() + out.q_hat.tolist()
                  + out.v_hat.tolist() + out.beta_hat.tolist() + out.nu.tolist()
                  + [float(self.ctl.n_saturated), float(self.ctl.n_missing), float(self.ctl.n_both_on)]
                  + out.sync_hat.tolist() + out.sync_back_hat.tolist() + out.F_ctl.tolist()
                  + (out.F_ctl + out.exc).tolist())
        vars(self).update(zip(self._packed_outputs, values, strict=True))

    def _show_reference(self, t: float) -> None:
        """References at every communication point (the law itself uses them at ``t_k``)."""
        assert self.ctl is not None
        r, _, _ = self.ctl.reference.evaluate(t)
        vars(self).update(zip(self._reference_names, r.tolist(), strict=True))

    def _internal_state(self) -> dict[str, Any]:
        import copy
        return {"ctl": copy.deepcopy(self.ctl), "pending": copy.deepcopy(self._pending),
                "pending_k": self._pending_k, "clock": self._clock.tolist()}

    def _restored_state_problem(self, values: dict[str, Any], internal: Any, initialized: bool) -> str | None:
        """A deserialized state: only one taken before the initialization (the controller's
        state after it holds its model objects, which have no serialized form)."""
        if initialized or not isinstance(internal, dict) or internal.get("ctl") is not None:
            return ("the controller restores from bytes only a state taken before fmi2ExitInitializationMode "
                    "(its state after it has no serialized form)")
        return None

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        import copy
        if state.get("ctl") is not None:
            self.ctl = copy.deepcopy(state["ctl"])
            self._pending = copy.deepcopy(state["pending"])
            self._pending_k = int(state["pending_k"])
            self._clock[:] = state["clock"]
