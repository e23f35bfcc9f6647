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
from typing import Any, ClassVar

import numpy as np
from pythonfmu.enums import Fmi2Status

from maglev_fmi import ModelSlave
from maglev_shaft import COILS, MODEL_SHA256, PAIRS, SENSOR_NAMES, SENSOR_UNITS

from .builder import build_controller, controller_parameters
from .controller import ControllerOutput, DiscreteFlatnessController, Measurement
from .pid import PidController

__all__ = ["ControllerSlaveBase"]

_AXES = ("X", "Y", "Z", "psi", "theta")
_AXIS_UNITS = {"X": "m", "Y": "m", "Z": "m", "psi": "rad", "theta": "rad", "phi": "rad"}
_RATE_UNITS = {"m": "m/s", "rad": "rad/s"}
_ACC_UNITS = {"m": "m/s2", "rad": "rad/s2"}

class ControllerSlaveBase(ModelSlave):
    """Common FMI interface of the controller FMUs."""

    #: symbol, unit and meaning of the coil outputs
    coil_output: ClassVar[tuple[str, str, str]] = ("i", "A", "current")
    #: "current" or "voltage" (selects the parameter table and the controller class)
    mode: ClassVar[str] = "current"
    #: a failed sensor (NaN/Inf) is handled by the observer, not refused
    nonfinite_inputs_ok = frozenset(SENSOR_NAMES)
    # FMI variables declared in __init__ (instance attributes through ModelSlave.declare; the
    # sensor inputs SENSOR_NAMES are read by name in _measurement)
    discretization: int
    levitation: bool
    harmonic: int

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.ctl: DiscreteFlatnessController | PidController | None = None
        self._pending: ControllerOutput | None = None     # (an FMU state may be taken before
        self._pending_k = -1                               # the initialization)
        self._start_time = 0.0
        self._parameters = controller_parameters(self.mode)
        for p in self._parameters:
            self.declare(p.name, "parameter", p.unit, p.description, p.default, kind=p.kind,
                         variability=p.variability, enumeration=p.enumeration, minimum=p.minimum,
                         maximum=p.maximum)
        for name, unit, desc in zip(SENSOR_NAMES, SENSOR_UNITS, (
                "measured axial position X",
                "measured y displacement at sensor plane v, eq. (4)",
                "measured y displacement at sensor plane h, eq. (4)",
                "measured z displacement at sensor plane v, eq. (4)",
                "measured z displacement at sensor plane h, eq. (4)",
                "measured spin rate omega",
                "measured spin angle phi"), strict=True):
            self.declare(name, "input", unit, desc, 0.0)
        self._read_sensors = operator.attrgetter(*SENSOR_NAMES)
        self._declare_extra_inputs()
        # the injection point of the sensitivity measurement (ISO 14839-3, docs/design.md section 11)
        self._exc_inputs = [f"exc_{ax}" for ax in PAIRS]
        for ax, name in zip(PAIRS, self._exc_inputs, strict=True):
            self.declare(name, "input", "N",
                         f"excitation force added to the force demand of bearing axis {ax} after the control law, "
                         "before the allocation to the coils (sensitivity measurement; sampled with the sensors, "
                         "applied with the next input; 0 = off)", 0.0)
        sym, unit, what = self.coil_output
        self._coil_outputs = [f"{sym}_{c}" for c in COILS]
        for c, name in zip(COILS, self._coil_outputs, strict=True):
            self.declare(name, "output", unit, f"coil {what} of coil {c} for the current sampling period", 0.0)
        self.declare("D_phi", "output", "N.m", "motor torque D_phi, eq. (5)", 0.0)
        for ax in _AXES + ("phi",):
            self.declare(f"{ax}_ref", "output", _AXIS_UNITS[ax],
                         f"reference {ax}_ref of the flat output at the current communication point", 0.0)
        for ax in _AXES:
            self.declare(f"{ax}_hat", "output", _AXIS_UNITS[ax],
                         f"observer estimate of {ax} at the current sample (section 5.3)", 0.0)
        for ax in _AXES:
            self.declare(f"{ax}_dot_hat", "output", _RATE_UNITS[_AXIS_UNITS[ax]],
                         f"observer estimate of the rate of {ax}", 0.0)
        for ax in _AXES:
            self.declare(f"beta_{ax}_hat", "output", _ACC_UNITS[_AXIS_UNITS[ax]],
                         f"estimated constant disturbance acceleration on {ax} (section 5.2)", 0.0)
        for ax in _AXES:
            self.declare(f"nu_{ax}", "output", _ACC_UNITS[_AXIS_UNITS[ax]],
                         f"observer input nu (30) on {ax} for the period of the current inputs (reading: nu_reading)",
                         0.0)
        self.declare("n_saturated", "output", "1",
                     "number of samples so far at which a coil input was clipped to its limit", 0.0)
        self.declare("n_missing", "output", "1", "number of samples so far with a non-finite (failed) "
                     "measurement, bridged by the observer's prediction", 0.0)
        self.declare("n_both_on", "output", "1",
                     "number of sub-samples so far at which the law wanted both coils of a pair on "
                     "(0 for the allocation (8) without bias currents)", 0.0)
        for ax, part, sub in (("Y", "real", "p"), ("Z", "imaginary", "p"), ("psi", "real", "chi"),
                              ("theta", "imaginary", "chi")):
            self.declare(f"sync_{ax}_hat", "output", _ACC_UNITS[_AXIS_UNITS[ax]],
                         f"{part} part of the estimated rotor-fixed amplitude d of the synchronous disturbance "
                         f"acceleration on {sub} (docs/design.md section 4.7; 0 while harmonic = 0)", 0.0)
        for ax, part, sub in (("Y", "real", "p"), ("Z", "imaginary", "p"), ("psi", "real", "chi"),
                              ("theta", "imaginary", "chi")):
            self.declare(f"sync_back_{ax}_hat", "output", _ACC_UNITS[_AXIS_UNITS[ax]],
                         f"{part} part of the estimated rotor-fixed amplitude d_b of the backward synchronous "
                         f"disturbance d_b e^(-j phi) on {sub} (docs/design.md section 4.7; 0 unless "
                         "harmonic_backward)", 0.0)
        #: the outputs _show writes, in its order
        self._shown_names = (self._coil_outputs + ["D_phi"] + [f"{ax}_ref" for ax in _AXES + ("phi",)]
                             + [f"{ax}_hat" for ax in _AXES] + [f"{ax}_dot_hat" for ax in _AXES]
                             + [f"beta_{ax}_hat" for ax in _AXES] + [f"nu_{ax}" for ax in _AXES]
                             + ["n_saturated", "n_both_on", "n_missing"]
                             + [f"sync_{ax}_hat" for ax in ("Y", "Z", "psi", "theta")]
                             + [f"sync_back_{ax}_hat" for ax in ("Y", "Z", "psi", "theta")])
        for ax in PAIRS:
            self.declare(f"F_ctl_{ax}", "output", "N", f"force demand of bearing axis {ax} by the control law for "
                         "the current sampling period, before the excitation exc is added", 0.0)
        for ax in PAIRS:
            self.declare(f"F_cmd_{ax}", "output", "N", f"force demand of bearing axis {ax} for the current "
                         "sampling period after the excitation: F_ctl + exc", 0.0)
        self._shown_names += [f"F_ctl_{ax}" for ax in PAIRS] + [f"F_cmd_{ax}" for ax in PAIRS]
        self._declare_extra_outputs()
        self.declare_fingerprint(MODEL_SHA256)

    # -- subclass extension points
    def _declare_extra_inputs(self) -> None:
        pass

    def _declare_extra_outputs(self) -> None:
        pass

    def _measurement(self) -> Measurement:
        return Measurement.of_signals(map(float, self._read_sensors(self)))

    # -- ModelSlave hooks
    def _setup_experiment(self, start_time: float, stop_time: Any, tolerance: Any) -> None:
        self._start_time = float(start_time)

    def _initialize(self) -> None:
        ctl = self.ctl = build_controller({p.name: getattr(self, p.name) for p in self._parameters}, self.mode)
        self._pending = None
        self._pending_k = -1
        self._show(ctl.initialize(self._start_time))

    def _step_impl(self, current_time: float, step_size: float) -> None:
        ctl = self.ctl
        assert ctl is not None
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
                t = self._start_time + k * Ta
                if ctl.missing:
                    self.log(f"{self.modelName} '{self.instance_name}' at t = {t:.9g} s: non-finite "
                             f"measurement of {', '.join(ctl.missing)}; predicting with the observer",
                             Fmi2Status.warning)
                else:
                    self.log(f"{self.modelName} '{self.instance_name}' at t = {t:.9g} s: "
                             "measurements finite again; observer corrected", Fmi2Status.warning)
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
                  + [float(self.ctl.n_saturated), float(self.ctl.n_both_on), float(self.ctl.n_missing)]
                  + out.sync_hat.tolist() + out.sync_back_hat.tolist() + out.F_ctl.tolist()
                  + (out.F_ctl + out.exc).tolist())
        vars(self).update(zip(self._shown_names, values, strict=True))

    def _show_reference(self, t: float) -> None:
        """References at every communication point (the law itself uses them at ``t_k``)."""
        assert self.ctl is not None
        r, _, _ = self.ctl.reference.evaluate(t)
        self._set_reference(r.tolist())

    def _set_reference(self, r: list[float]) -> None:
        self.X_ref, self.Y_ref, self.Z_ref, self.psi_ref, self.theta_ref, self.phi_ref = r

    def _internal_state(self) -> dict[str, Any]:
        import copy
        return {"ctl": copy.deepcopy(self.ctl), "pending": copy.deepcopy(self._pending),
                "pending_k": self._pending_k}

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
