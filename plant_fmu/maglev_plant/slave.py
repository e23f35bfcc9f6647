"""FMI adapter of the shaft plant: FMI variables <-> :class:`ShaftSimulator` arrays.

Shared by the ``ShaftPlantCurrent`` and ``ShaftPlantVoltage`` slaves; contains no equation
of the model (those live in :mod:`maglev_shaft`).
"""
from __future__ import annotations

import operator
from typing import Any, ClassVar

import numpy as np

from maglev_fmi import FmuDeclaration, ModelSlave
from maglev_shaft import MODEL_SHA256

from .builder import INITIAL_STATE_SPECS, build_plant
from .interface import plant_declaration
from .simulator import ShaftSimulator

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
        # the packed layouts: inputs (coil, torque, force) as ShaftSimulator.hold_inputs takes
        # them; outputs as _update_outputs writes them
        self._read_input_values = operator.attrgetter(*decl.layout("coil", "torque", "force"))
        self._output_layout = decl.layout("truth", "sensor", "status")
        self._current_outputs = decl.layout("current") if "current" in decl.groups else ()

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
        self.sim, self.sensors = build_plant({p.name: getattr(self, p.name) for p in self._parameters},
                                             self.mode)
        self._read_inputs()
        self.sim.settle()
        self._last_step = 0.0
        self._update_outputs()

    def _step_size_problem(self, step_size: float) -> str | None:
        assert self.sim is not None
        bound = self.max_substeps_per_step * self.sim.h_max
        if step_size > bound:
            return (f"communication step {step_size!r} s refused: longer than the bound "
                    f"{self.max_substeps_per_step} h_max = {bound!r} s of one fmi2DoStep (a call's "
                    "cost grows with its step; use several steps)")
        return None

    def _read_inputs(self) -> None:
        assert self.sim is not None
        self.sim.hold_inputs(self._read_input_values(self))

    def _step_impl(self, current_time: float, step_size: float) -> None:
        self._read_inputs()
        assert self.sim is not None
        if self.sim.filtered and self.sensors.noise_density > 0.0:      # noise into the filter
            self.sim.hold_noise(self.sensors.density_samples(step_size))
        self.sim.step(step_size)
        self._last_step = step_size
        self._update_outputs()

    def _update_outputs(self) -> None:
        sim = self.sim
        assert sim is not None
        Y, Z, psi, theta, phi = sim.x[1:6].tolist()
        true = sim.sensor_signals()                                          # eq. (4), runout
        if not sim.filtered and self.sensors.noise_density > 0.0 and self._last_step > 0.0:
            true = (np.array(true) + self.sensors.density_samples(self._last_step)).tolist()
        dropout = int(self.sensor_dropout)
        measured = true if dropout == 0 and self.sensors.ideal else (
            self.sensors.measure(np.array(true), dropout).tolist())
        currents = sim.coil_currents()
        # truth (Y, Z, psi, theta), sensor (X, Y_mv, Y_mh, Z_mv, Z_mh, omega, phi), status
        vars(self).update(zip(self._output_layout, [Y, Z, psi, theta] + measured + [float(sim.x[11]), phi] + [
            1.0 if sim.touchdown else 0.0, sim.model.joule_power(currents)], strict=True))
        if self._current_outputs:                       # the voltage plant's currents, eq. (32)
            vars(self).update(zip(self._current_outputs, currents.tolist(), strict=True))

    def _internal_state(self) -> dict[str, Any]:
        if self.sim is None:
            return {"sim": None}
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
