"""FMI adapter of the shaft plant: FMI variables <-> :class:`ShaftSimulator` arrays.

Shared by the ``ShaftPlantCurrent`` and ``ShaftPlantVoltage`` slaves; contains no equation
of the model (those live in :mod:`maglev_shaft`).
"""
from __future__ import annotations

from typing import Any, Callable, ClassVar

import numpy as np

from maglev_fmi import FmuDeclaration, ModelSlave
from maglev_fmi.compiled import DONE, FAILED
from maglev_shaft import MODEL_SHA256
from maglev_shaft.arrays import Array

from .builder import INITIAL_STATE_SPECS, build_plant
from .fmi_step import PLANT_ENTRY, PSTATE, plant_fmi_step
from .interface import plant_declaration
from .simulator import ShaftSimulator

_P_DROPOUT, _P_STEPS, _P_TOUCH, _P_RUNOUT, _P_SAT, _P_ONLY = PSTATE.offsets(
    "dropout", "steps", "touchdown", "runout", "saturation", "outputs_only")

__all__ = ["ShaftPlantBase", "INITIAL_STATE_SPECS"]

class ShaftPlantBase(ModelSlave):
    """Common FMI adapter of both plant FMUs; their interface is
    :func:`maglev_plant.interface.plant_declaration` (docs/interface.md).

    Bound of the communication step: ``fmi2DoStep`` refuses a step longer than
    :attr:`max_substeps_per_step` Runge-Kutta sub-steps of ``h_max``, i.e. 0.1 s with the
    default ``h_max = 1 ms`` (an error, see :mod:`maglev_fmi`).  The cost of one call is
    proportional to its step: without contact 100 sub-steps, while the shaft touches a backup
    bearing ``contact_refinement`` times more (docs/design.md section 7).  The controller
    steps at ``Ta/N`` (1 ms by default), so a closed loop never comes near the bound.
    """

    mode: ClassVar[str] = "current"
    sensor_dropout: int     # FMI input (declared in __init__)
    #: longest communication step in sub-steps ``h_max`` (see the class docstring)
    max_substeps_per_step: ClassVar[int] = 100

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.sim: ShaftSimulator | None = None
        decl = self.interface_declaration()
        self.declare_interface(decl)
        self.declare_fingerprint(MODEL_SHA256)
        self._parameters = decl.parameters
        self._coil_inputs = decl.layout("coil")
        # the packed layouts of maglev_plant.fmi_step: inputs (coil, torque, force) as
        # ShaftSimulator.hold_inputs takes them; outputs in declared order (sensor, current, truth,
        # status), the position sensors first
        assert decl.inputs == decl.layout("coil", "torque", "force")
        assert decl.outputs == decl.layout("sensor", "current", "truth", "status") if "current" in decl.groups \
            else decl.outputs == decl.layout("sensor", "truth", "status")
        self._pstate = np.zeros(PSTATE.size)
        #: the step kernel, called from Python where the compiled path is off
        self._kernel: Callable[..., int] = plant_fmi_step

    @classmethod
    def interface_declaration(cls) -> FmuDeclaration:
        """The FMU's interface: :func:`maglev_plant.interface.plant_declaration` of its mode."""
        return plant_declaration(cls.mode)

    # -- ModelSlave hooks
    def initialization_dependencies(self) -> dict[str, tuple[str, ...]]:
        """In Initialization Mode ``P_loss`` of the current plant is computed from the coil
        currents set so far (the amplifiers are settled on them); every other output comes
        from the initial state, i.e. from parameters."""
        return {"P_loss": tuple(self._coil_inputs)} if self.mode == "current" else {}

    def _initialize(self) -> None:
        sim, self.sensors = build_plant({p.name: getattr(self, p.name) for p in self._parameters}, self.mode)
        self.sim = sim
        self.pack_ports()
        sim.hold_inputs(self.io_in.tolist())
        sim.settle()
        self._pstate[:] = 0.0
        self._pstate[_P_RUNOUT] = 1.0 if sim.has_runout else 0.0
        self._pstate[_P_SAT] = 1.0 if sim.saturation else 0.0
        self._pack_step_state()
        # the outputs of the initial state through the step kernel: its C entry where there is one
        # (so that a process loads that machine code alone), else the kernel from Python
        self._pstate[_P_ONLY] = 1.0
        entry = None
        if not self.sensors.ideal or self.sensors.noise_density > 0.0:    # the kernel from Python, then the noise
            self._entry_step = None
            self._no_entry = "sensor noise and quantization are drawn by numpy's generator in Python"
        else:
            entry = self.use_entry(PLANT_ENTRY.address(), self._kernel_arrays)
        if entry is not None:
            entry.step(0.0, 0.0)
        else:
            self._kernel(*self._kernel_arrays(), 0.0, 0.0)
        self._noisy_outputs(0.0)
        self.unpack_outputs()

    def _pack_step_state(self) -> None:
        """The tunable ``sensor_dropout`` into the step's state (:data:`maglev_plant.fmi_step.PSTATE`)."""
        self._pstate[_P_DROPOUT] = float(int(self.sensor_dropout))

    def _step_size_problem(self, step_size: float) -> str | None:
        assert self.sim is not None
        bound = self.max_substeps_per_step * self.sim.h_max
        if step_size > bound:
            return (f"communication step {step_size!r} s refused: longer than the bound "
                    f"{self.max_substeps_per_step} h_max = {bound!r} s of one fmi2DoStep (a call's "
                    "cost grows with its step; use several steps)")
        return None

    def _kernel_arrays(self) -> tuple[Any, ...]:
        """The arrays of :func:`maglev_plant.fmi_step.plant_fmi_step`, in order."""
        sim = self.sim
        assert sim is not None
        return (sim.packed, sim.x, sim.inputs, self.io_in, self.io_out, self._pstate, sim.step_results)

    def _step_impl(self, current_time: float, step_size: float) -> None:
        sim = self.sim
        assert sim is not None
        self.pack_ports()
        self._pack_step_state()
        if sim.filtered and self.sensors.noise_density > 0.0:      # noise into the filter
            sim.hold_noise(self.sensors.density_samples(step_size))
        compiled = self._compiled
        code = (compiled.step(float(current_time), float(step_size)) if compiled is not None else
                self._kernel(*self._kernel_arrays(), float(current_time), float(step_size)))
        if code != DONE:
            self._compiled_report(current_time, step_size, code)
        self._noisy_outputs(step_size)
        self.unpack_outputs()

    def _noisy_outputs(self, step_size: float) -> None:
        """The sensor noise and quantization (numpy's generator, Python only) on the outputs of
        the kernel, as :class:`~maglev_plant.sensors.SensorChain` draws them."""
        sim, sensors = self.sim, self.sensors
        assert sim is not None
        if sensors.ideal and not (not sim.filtered and sensors.noise_density > 0.0 and step_size > 0.0):
            return
        dropout = int(self.sensor_dropout)
        true = np.array(self.io_out[:5]) if dropout == 0 else self._true_sensor_signals()
        if not sim.filtered and sensors.noise_density > 0.0 and step_size > 0.0:
            true = true + sensors.density_samples(step_size)
        self.io_out[:5] = true if dropout == 0 and sensors.ideal else sensors.measure(true, dropout)

    def _true_sensor_signals(self) -> Array:
        """The sensor signals without the failed sensor (the kernel wrote NaN there)."""
        sim = self.sim
        assert sim is not None
        return np.array(sim.sensor_signals())

    def _compiled_report(self, current_time: float, step_size: float, code: int) -> None:
        """A step the model could not complete: the simulator's error (state unchanged)."""
        sim = self.sim
        assert sim is not None
        if code < FAILED:
            raise RuntimeError(f"the compiled step failed (code {code}; numba printed the exception to stderr)")
        sim.raise_step_status(code - FAILED)

    def _internal_state(self) -> dict[str, Any]:
        if self.sim is None:
            return {"sim": None}
        self.sim.steps = int(self._pstate[_P_STEPS])        # the kernel counts in its state
        self.sim.touchdown = bool(self._pstate[_P_TOUCH])
        return {"sim": self.sim.get_state(), "sensors": self.sensors.get_state()}

    def _restored_state_problem(self, values: dict[str, Any], internal: Any, initialized: bool) -> str | None:
        """A deserialized state: its parameters must build a plant (the checks of
        ``fmi2ExitInitializationMode``) that takes its simulator and sensor state."""
        if not initialized:
            return None if internal == {"sim": None} else "malformed internal state of an uninitialized plant"
        try:
            sim, sensors = build_plant({p.name: values[p.name] for p in self._parameters}, self.mode)
            sim.set_state(internal["sim"])
            sensors.set_state(internal["sensors"])
        except Exception as exc:  # noqa: BLE001 - any failure is the reason for the refusal
            return f"{type(exc).__name__}: {exc}"
        return None

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        if state.get("sim") is not None and self.sim is not None:
            self.sim.set_state(state["sim"])
            self.sensors.set_state(state["sensors"])
            self._pstate[_P_STEPS] = float(self.sim.steps)
            self._pstate[_P_TOUCH] = 1.0 if self.sim.touchdown else 0.0
