"""FMI adapter of the shaft plant: FMI variables <-> :class:`ShaftSimulator` arrays.

Shared by the ``ShaftPlantCurrent`` and ``ShaftPlantVoltage`` slaves; contains no equation
of the model (those live in :mod:`maglev_shaft`).
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from maglev_fmi import ModelSlave
from maglev_shaft import (BACKUP_SPECS, COILS, MODEL_SHA256, PARAMETER_SPECS, BackupBearings,
                          ShaftParameters)

from .sensors import SensorChain
from .simulator import InitialState, PlantEffects, PlantInputs, ShaftSimulator

__all__ = ["ShaftPlantBase", "INITIAL_STATE_SPECS"]

#: (name, unit, description) of the initial-state parameters, in (q, v) order.
INITIAL_STATE_SPECS: tuple[tuple[str, str, str], ...] = (
    ("X_0", "m", "initial axial position X of the centre of mass G"),
    ("Y_0", "m", "initial position Y of G"),
    ("Z_0", "m", "initial position Z of G"),
    ("psi_0", "rad", "initial tilt angle psi about the y axis"),
    ("theta_0", "rad", "initial tilt angle theta about the z axis"),
    ("phi_0", "rad", "initial spin angle phi about the x axis"),
    ("X_dot_0", "m/s", "initial axial velocity"),
    ("Y_dot_0", "m/s", "initial velocity along y"),
    ("Z_dot_0", "m/s", "initial velocity along z"),
    ("psi_dot_0", "rad/s", "initial tilt rate psi'"),
    ("theta_dot_0", "rad/s", "initial tilt rate theta'"),
    ("omega_0", "rad/s", "initial spin rate omega = phi'"),
)

_SENSOR_OUTPUTS = (
    ("X", "m", "measured axial position X"),
    ("Y_mv", "m", "measured displacement in y at sensor plane v, Y_mv = Y + l_mv theta, eq. (4)"),
    ("Y_mh", "m", "measured displacement in y at sensor plane h, Y_mh = Y - l_mh theta, eq. (4)"),
    ("Z_mv", "m", "measured displacement in z at sensor plane v, Z_mv = Z - l_mv psi, eq. (4)"),
    ("Z_mh", "m", "measured displacement in z at sensor plane h, Z_mh = Z + l_mh psi, eq. (4)"),
    ("omega", "rad/s", "measured spin rate omega = phi'"),
    ("phi", "rad", "spin angle phi"),
)
_TRUTH_OUTPUTS = (
    ("Y", "m", "true position Y of the centre of mass (diagnostics)"),
    ("Z", "m", "true position Z of the centre of mass (diagnostics)"),
    ("psi", "rad", "true tilt angle psi (diagnostics)"),
    ("theta", "rad", "true tilt angle theta (diagnostics)"),
    ("touchdown", "1", "1 while the shaft touches a backup bearing during the last step, else 0"),
    ("P_loss", "W", "Joule losses sum_c R_c i_c^2 in the coils"),
)


class ShaftPlantBase(ModelSlave):
    """Common FMI interface of both plant FMUs (DESIGN.md section 6)."""

    mode: ClassVar[str] = "current"
    #: unit, symbol and meaning of the coil inputs
    coil_input: ClassVar[tuple[str, str, str]] = ("i", "A", "current")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.sim: ShaftSimulator | None = None
        for spec in PARAMETER_SPECS:
            self.declare(spec.name, "parameter", spec.unit, spec.description, spec.default)
        for name, default, unit, desc in BACKUP_SPECS:
            self.declare(name, "parameter", unit, desc, default)
        self.declare("h_max", "parameter", "s",
                     "largest Runge-Kutta sub-step of the plant integration (8th order, fixed step)", 1.0e-3)
        self.declare("contact_refinement", "parameter", None,
                     "sub-step refinement factor while a backup bearing is touched", 10, kind="Integer")
        for name, unit, desc in INITIAL_STATE_SPECS:
            self.declare(name, "parameter", unit, desc, 0.0)
        # non-ideal effects of a real rig, all off by default
        self.declare("unbalance_e", "parameter", "m", "eccentricity of the centre of mass (static unbalance, "
                     "force m e omega^2 rotating with phi); balance grade G = e omega, G2.5 at 500 rad/s: 5 um", 0.0)
        self.declare("unbalance_angle", "parameter", "rad", "angle of the unbalance relative to phi", 0.0)
        if self.mode == "current":
            self.declare("amp_tau", "parameter", "s", "time constant of the first-order current amplifiers (0 = ideal)", 0.0)
            self.declare("amp_i_max", "parameter", "A", "current limit of the amplifiers, commands clipped to +-amp_i_max (0 = none)", 0.0)
        self.declare("noise_std", "parameter", "m", "standard deviation of white Gaussian noise on the position sensors X, Y_mv, Y_mh, Z_mv, Z_mh", 0.0)
        self.declare("noise_seed", "parameter", None, "seed of the sensor-noise generator (reproducible runs)", 0, kind="Integer")
        self.declare("quantization", "parameter", "m", "quantization step of the position sensors (0 = none)", 0.0)
        self.declare("sensor_dropout", "parameter", None, "tunable: the position sensor that reads NaN (0 = none, "
                     "1 = X, 2 = Y_mv, 3 = Y_mh, 4 = Z_mv, 5 = Z_mh)", 0, kind="Integer", variability="tunable")
        self._declare_extra_parameters()
        sym, unit, what = self.coil_input
        self._coil_inputs = [f"{sym}_{c}" for c in COILS]
        for c, name in zip(COILS, self._coil_inputs):
            self.declare(name, "input", unit, f"coil {what} of coil {c}, held over the communication step", 0.0)
        self.declare("D_phi", "input", "N.m", "motor torque D_phi about the spin axis, eq. (1f)", 0.0)
        for axis in "xyz":
            self.declare(f"F_dist_{axis}", "input", "N", f"external disturbance force at G along {axis}", 0.0)
        for name, unit, desc in _SENSOR_OUTPUTS:
            self.declare(name, "output", unit, desc, 0.0)
        self._declare_extra_outputs()
        for name, unit, desc in _TRUTH_OUTPUTS:
            self.declare(name, "output", unit, desc, 0.0)
        self.declare_fingerprint(MODEL_SHA256)

    # -- subclass extension points
    def _declare_extra_parameters(self) -> None:
        pass

    def _declare_extra_outputs(self) -> None:
        pass

    def _initial_flux(self) -> np.ndarray:
        return np.zeros(len(COILS))

    def _update_extra_outputs(self) -> None:
        pass

    # -- ModelSlave hooks
    def _initialize(self) -> None:
        params = ShaftParameters.from_flat({s.name: getattr(self, s.name) for s in PARAMETER_SPECS})
        bearings = BackupBearings(**{name: float(getattr(self, name)) for name, *_ in BACKUP_SPECS})
        init = [float(getattr(self, name)) for name, *_ in INITIAL_STATE_SPECS]
        initial = InitialState(q=np.array(init[:6]), v=np.array(init[6:]), psi=self._initial_flux())
        effects = PlantEffects(unbalance_e=float(self.unbalance_e), unbalance_angle=float(self.unbalance_angle),
                               amp_tau=float(getattr(self, "amp_tau", 0.0)),
                               amp_i_max=float(getattr(self, "amp_i_max", 0.0)))
        self.sensors = SensorChain(float(self.noise_std), float(self.quantization), int(self.noise_seed))
        try:
            self.sim = ShaftSimulator(params, bearings, mode=self.mode, initial=initial,  # type: ignore[arg-type]
                                      h_max=float(self.h_max), contact_refinement=int(self.contact_refinement),
                                      effects=effects)
        except ValueError as exc:
            if "initial state" in str(exc):
                raise type(exc)(f"{exc}; check the parameters X_0, Y_0, Z_0, psi_0, theta_0") from exc
            raise
        self._inputs = PlantInputs()
        self._read_inputs()
        if self.mode == "current":
            self.sim.settle_amplifiers(self._inputs.coil)
        self._update_outputs()

    def _read_inputs(self) -> None:
        inputs = self._inputs
        inputs.coil = np.array([getattr(self, n) for n in self._coil_inputs], dtype=float)
        inputs.D_phi = float(self.D_phi)
        inputs.F_dist = np.array([self.F_dist_x, self.F_dist_y, self.F_dist_z], dtype=float)

    def _step_impl(self, current_time: float, step_size: float) -> None:
        self._read_inputs()
        assert self.sim is not None
        self.sim.step(step_size, self._inputs)
        self._update_outputs()

    def _update_outputs(self) -> None:
        sim = self.sim
        assert sim is not None
        q = sim.q
        self.X, self.Y, self.Z, self.psi, self.theta, self.phi = (float(v) for v in q)
        self.omega = float(sim.v[5])
        raw = np.concatenate(([q[0]], sim.model.sensor_outputs(q)))
        self.X, self.Y_mv, self.Y_mh, self.Z_mv, self.Z_mh = (
            float(v) for v in self.sensors.measure(raw, int(self.sensor_dropout)))
        self.touchdown = 1.0 if sim.touchdown else 0.0
        self.P_loss = sim.model.joule_power(sim.coil_currents(self._inputs))
        self._update_extra_outputs()

    def _internal_state(self) -> dict[str, Any]:
        if self.sim is None:
            return {"sim": None}
        return {"sim": self.sim.get_state(), "sensors": self.sensors.get_state()}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        if state.get("sim") is not None and self.sim is not None:
            self.sim.set_state(state["sim"])
            self.sensors.set_state(state["sensors"])
