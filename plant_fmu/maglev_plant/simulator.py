"""Time integration of the shaft model between communication points (no FMI here).

The plant FMUs are thin adapters around :class:`ShaftSimulator`; the in-process closed loop
and the tests use it directly.  A communication step is one call of the compiled
:func:`maglev_plant.integrator.plant_step` (fixed-step DOP853 of the one right-hand side
:func:`maglev_shaft.dynamics.shaft_rhs`: free flight, backup-bearing contact, amplifier lag),
compiled by numba or run as Python with ``MAGLEV_JIT=0``.  The accuracy (well below 1 nm in
position over 100 ms of Fig. 2-like motion with ``h_max = 1 ms``) is verified against an
adaptive DOP853 reference at ``rtol = 1e-12`` by the tests.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np

from maglev_shaft import COILS, N_COILS, N_Q, RADIAL_SENSORS, BackupBearings, ShaftModel, ShaftParameters
from maglev_shaft.amplifier import limited_command
from maglev_shaft.arrays import Array
from maglev_shaft.contact import contact_margins
from maglev_shaft.dynamics import INPUTS, RHS_WORK, sensor_inputs, shaft_rhs
from maglev_shaft.magnetics import MU0, saturation_current_factor, turns_from_force_constant
from maglev_shaft.parameters import ParameterError, check_finite, param
from maglev_shaft.status import CONTACT, GAP_CLOSED, OK, SimulationError, raise_for_status

from .integrator import STEP, plant_step

__all__ = ["InitialState", "PlantEffects", "PlantInputs", "RUNOUT_SENSORS", "ShaftSimulator", "SimulationError"]

#: the sensors with runout: the radial ones, in the order of eq. (4)
RUNOUT_SENSORS: tuple[str, ...] = RADIAL_SENSORS

Mode = Literal["current", "voltage"]

_COIL, _F_DIST, _I_AMP = (INPUTS.slice(n) for n in ("coil", "F_dist", "i_amp"))
_D_PHI = INPUTS.at("D_phi")
_NOISE = INPUTS.slice("noise")
_W_F_IDEAL, _W_SENSORS = RHS_WORK.slice("F_ideal"), RHS_WORK.slice("sensors")
_STATUS, _TOUCHDOWN, _STAGES = STEP.offsets("status", "touchdown", "stages")
_N_HELD = INPUTS.at("i_amp")        # coil, D_phi, F_dist come first


@dataclass
class InitialState:
    """Initial generalized coordinates, velocities and (voltage mode) flux linkages (SI)."""

    q: Array = field(default_factory=lambda: np.zeros(N_Q))
    v: Array = field(default_factory=lambda: np.zeros(N_Q))
    psi: Array = field(default_factory=lambda: np.zeros(N_COILS))


@dataclass
class PlantInputs:
    """Inputs held over one communication step.

    ``coil`` holds the ten currents [A] (current mode) or voltages [V] (voltage mode).
    """

    coil: Array = field(default_factory=lambda: np.zeros(N_COILS))
    D_phi: float = 0.0
    F_dist: Array = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class PlantEffects:
    """Non-ideal effects of a real rig (all off by default)."""

    unbalance_e: float = param(0.0, "m", "eccentricity of the centre of mass (static unbalance, force m e omega^2 "
                               "rotating with phi); balance grade G = e omega, G2.5 at 500 rad/s: 5 um")
    unbalance_angle: float = param(0.0, "rad", "angle of the unbalance relative to phi")
    amp_tau: float = param(0.0, "s", "time constant of the first-order current amplifiers (0 = ideal)")
    amp_i_max: float = param(0.0, "A", "current limit of the amplifiers, commands clipped to +-amp_i_max (0 = none)")
    # sensor runout (maglev_shaft.geometry.sensor_runout), per radial sensor
    runout1_Y_mv: float = param(0.0, "m", "runout amplitude a1 of sensor Y_mv at 1x the rotor angle: "
                                  "a1 cos(phi + p1) added to the signal (0 = none)")
    runout1_phase_Y_mv: float = param(0.0, "rad", "runout phase p1 of sensor Y_mv at 1x the rotor angle")
    runout2_Y_mv: float = param(0.0, "m", "runout amplitude a2 of sensor Y_mv at 2x the rotor angle: "
                                  "a2 cos(2 phi + p2) added to the signal (0 = none)")
    runout2_phase_Y_mv: float = param(0.0, "rad", "runout phase p2 of sensor Y_mv at 2x the rotor angle")
    runout1_Y_mh: float = param(0.0, "m", "runout amplitude a1 of sensor Y_mh at 1x the rotor angle: "
                                  "a1 cos(phi + p1) added to the signal (0 = none)")
    runout1_phase_Y_mh: float = param(0.0, "rad", "runout phase p1 of sensor Y_mh at 1x the rotor angle")
    runout2_Y_mh: float = param(0.0, "m", "runout amplitude a2 of sensor Y_mh at 2x the rotor angle: "
                                  "a2 cos(2 phi + p2) added to the signal (0 = none)")
    runout2_phase_Y_mh: float = param(0.0, "rad", "runout phase p2 of sensor Y_mh at 2x the rotor angle")
    runout1_Z_mv: float = param(0.0, "m", "runout amplitude a1 of sensor Z_mv at 1x the rotor angle: "
                                  "a1 cos(phi + p1) added to the signal (0 = none)")
    runout1_phase_Z_mv: float = param(0.0, "rad", "runout phase p1 of sensor Z_mv at 1x the rotor angle")
    runout2_Z_mv: float = param(0.0, "m", "runout amplitude a2 of sensor Z_mv at 2x the rotor angle: "
                                  "a2 cos(2 phi + p2) added to the signal (0 = none)")
    runout2_phase_Z_mv: float = param(0.0, "rad", "runout phase p2 of sensor Z_mv at 2x the rotor angle")
    runout1_Z_mh: float = param(0.0, "m", "runout amplitude a1 of sensor Z_mh at 1x the rotor angle: "
                                  "a1 cos(phi + p1) added to the signal (0 = none)")
    runout1_phase_Z_mh: float = param(0.0, "rad", "runout phase p1 of sensor Z_mh at 1x the rotor angle")
    runout2_Z_mh: float = param(0.0, "m", "runout amplitude a2 of sensor Z_mh at 2x the rotor angle: "
                                  "a2 cos(2 phi + p2) added to the signal (0 = none)")
    runout2_phase_Z_mh: float = param(0.0, "rad", "runout phase p2 of sensor Z_mh at 2x the rotor angle")

    # amplifiers, eddy currents, saturation, anti-aliasing filter (docs/design.md section 3.1)
    amp_V_bus: float = param(0.0, "V", "bus voltage of the amplifiers: |u| <= amp_V_bus; current plant: slew limit "
                             "(-V - R i)/L <= di/dt <= (V - R i)/L, L = 2 k/(sigma - s), needs amp_tau > 0 "
                             "(0 = unlimited)")
    amp_f_pwm: float = param(0.0, "Hz", "PWM switching frequency of the amplifiers (two-level): force and flux of the "
                             "mean square of the triangular ripple V (1 - (u/V)^2)/(4 L f), needs amp_V_bus > 0 "
                             "(0 = no ripple)")
    eddy_tau: float = param(0.0, "s", "eddy currents: time constant of the first-order lag of each bearing force "
                            "behind the force of the coil currents (0 = none)")
    sat_B: float = param(0.0, "T", "saturation flux density B_sat of the magnet iron: smooth knee "
                         "B = B_sat x/(1 + |x|^n)^(1/n), x = B_lin/B_sat, in the force law (0 = linear iron)")
    sat_knee: float = param(6.0, "1", "sharpness n of the saturation knee (larger = sharper; used with sat_B > 0)")
    pole_area_radial: float = param(3.0e-4, "m2", "pole face area A of a radial magnet (each of its two poles); turns "
                                    "N = sqrt(4 k/(mu0 A)), used with sat_B > 0")
    pole_area_axial: float = param(6.0e-4, "m2", "pole face area A of an axial magnet (each of its two poles); turns "
                                   "N = sqrt(4 k/(mu0 A)), used with sat_B > 0")
    aaf_cutoff: float = param(0.0, "Hz", "cut-off frequency of the anti-aliasing filter of the position sensors, "
                              "integrated with the plant (0 = no filter)")
    aaf_order: int = param(1, None, "order of the anti-aliasing filter: 1 (first-order low pass) or 2 (Butterworth)",
                           minimum=1, maximum=2)

    def validate(self) -> None:
        """Raise :class:`~maglev_shaft.ParameterError` for impossible values."""
        check_finite(self, nonnegative=("unbalance_e", "amp_tau", "amp_i_max", "amp_V_bus", "amp_f_pwm", "eddy_tau",
                                        "sat_B", "aaf_cutoff"),
                     positive=("sat_knee", "pole_area_radial", "pole_area_axial"))
        if self.amp_f_pwm > 0.0 and self.amp_V_bus == 0.0:
            raise ParameterError(f"parameter amp_f_pwm = {self.amp_f_pwm!r} needs a bus voltage amp_V_bus > 0")
        if self.aaf_order not in (1, 2):
            raise ParameterError(f"parameter aaf_order = {self.aaf_order!r} must be 1 or 2")
        check_finite(self, nonnegative=[f"runout{h}_{s}" for s in RUNOUT_SENSORS for h in (1, 2)])
        for name in ("unbalance_angle", *(f"runout{h}_phase_{s}" for s in RUNOUT_SENSORS for h in (1, 2))):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"parameter {name} = {getattr(self, name)!r} must be finite")

    def runout(self) -> list[float]:
        """``(a1, p1, a2, p2)`` of each sensor of :data:`RUNOUT_SENSORS`, flat (layout block
        ``runout`` of :data:`~maglev_shaft.layout.MODEL`)."""
        return [getattr(self, f"runout{n}") for s in RUNOUT_SENSORS
                for n in (f"1_{s}", f"1_phase_{s}", f"2_{s}", f"2_phase_{s}")]


@dataclass(frozen=True)
class Integration:
    """Settings of the plant integration."""

    h_max: float = param(1.0e-3, "s", "largest Runge-Kutta sub-step of the plant integration (8th order, fixed step)")
    contact_refinement: int = param(10, None, "sub-step refinement factor while a backup bearing is touched "
                                    "(at most 1000: a step's cost in contact grows with it)", minimum=1, maximum=1000)


class ShaftSimulator:
    """Shaft driven by coil currents (eqs. 1-3) or coil voltages (eqs. 1-3, 31-33).

    Parameters
    ----------
    params : ShaftParameters
    bearings : BackupBearings
    mode : {"current", "voltage"}
    initial : InitialState
    h_max : float
        Largest Runge-Kutta sub-step [s] (default that of :class:`Integration`).
    contact_refinement : int
        Sub-step refinement factor near or in backup-bearing contact: the contact sub-step is
        ``min(h_max / contact_refinement, 0.3 / omega_c)``, ``omega_c`` the highest contact
        frequency (about 9700 rad/s with the default stiffness); default that of
        :class:`Integration`.
    effects : PlantEffects, optional
        Unbalance and amplifier dynamics (off by default).

    Raises
    ------
    ParameterError
        For impossible parameters or an initial state outside the backup clearance.
    """

    def __init__(self, params: ShaftParameters, bearings: BackupBearings | None = None,
                 mode: Mode = "current", initial: InitialState | None = None,
                 h_max: float = Integration.h_max, contact_refinement: int = Integration.contact_refinement,
                 effects: PlantEffects | None = None) -> None:
        if mode not in ("current", "voltage"):
            raise ParameterError(f"mode must be 'current' or 'voltage', not {mode!r}")
        if not (math.isfinite(h_max) and h_max > 0.0):
            raise ParameterError(f"h_max = {h_max!r} must be finite and > 0")
        if int(contact_refinement) < 1:
            raise ParameterError("contact_refinement must be >= 1")
        self.model = ShaftModel(params)
        self.effects = effects or PlantEffects()
        self.effects.validate()
        self.bearings = bearings or BackupBearings()
        self.bearings.validate(self.model)
        self.mode: Mode = mode
        self.h_max = float(h_max)
        self.contact_refinement = int(contact_refinement)
        p, b, e = params, self.bearings, self.effects
        # highest contact frequency (translation plus tilt at the farther bearing plane)
        omega_c = math.sqrt(b.k_td * (1.0 / p.m + max(p.l_fv, p.l_fh) ** 2 / p.Theta2))
        #: sub-step used while in contact: at most h_max/contact_refinement and 0.3/omega_c
        self.h_contact = min(self.h_max / self.contact_refinement, 0.3 / omega_c)
        #: the packed model the compiled step reads (layout maglev_shaft.layout.MODEL), below
        self.packed: Array
        self._runout = e.runout()
        self._has_runout = any(self._runout[0::2])
        initial = initial or InitialState()
        n = 2 * N_Q + (N_COILS if mode == "voltage" else 0)
        # the states of the options that are on (maglev_shaft.dynamics, module docstring)
        lags = [self.h_max]
        self._x_amp = self._x_eddy = self._x_aaf = 0
        if mode == "current" and e.amp_V_bus > 0.0:
            if e.amp_tau == 0.0:
                raise ParameterError(f"parameter amp_V_bus = {e.amp_V_bus!r} needs the time constant of the current "
                                     "loop amp_tau > 0 (typically 30-100 us)")
            self._x_amp, n = n, n + N_COILS
            lags.append(e.amp_tau)
        if e.eddy_tau > 0.0:
            self._x_eddy, n = n, n + 5
            lags.append(e.eddy_tau)
        if e.aaf_cutoff > 0.0:
            self._x_aaf, n = n, n + 5 * e.aaf_order
            lags.append(1.0 / (2.0 * math.pi * e.aaf_cutoff))
        #: sub-step of the integration: h_max, at most the shortest lag that is a state
        self.h_step = min(lags)
        self.h_contact = min(self.h_contact, self.h_step)
        sat: dict[str, Any] = {}
        if e.sat_B > 0.0:
            area = np.array([e.pole_area_axial if c.startswith("x") else e.pole_area_radial for c in COILS])
            turns = np.array([turns_from_force_constant.py_func(float(k), float(a))
                              for k, a in zip(self.model.k, area, strict=True)])
            sat = {"sat_n": e.sat_knee, "sat_x": MU0 * turns / (2.0 * e.sat_B), "sat_psi": turns * area * e.sat_B}
        self._sat_psi = sat.get("sat_psi")
        self.packed = self.model.packed_with(
            clearance_radial=b.clearance_radial, clearance_axial=b.clearance_axial, k_td=b.k_td, d_td=b.d_td,
            unbalance_e=e.unbalance_e, unbalance_angle=e.unbalance_angle, amp_tau=e.amp_tau,
            amp_i_max=e.amp_i_max, runout=self._runout, voltage=1.0 if mode == "voltage" else 0.0,
            h_max=self.h_step, h_contact=self.h_contact, amp_v_bus=e.amp_V_bus, pwm_f=e.amp_f_pwm,
            eddy_tau=e.eddy_tau, aaf_w=2.0 * math.pi * e.aaf_cutoff, aaf_order=float(e.aaf_order),
            x_amp=float(self._x_amp), x_eddy=float(self._x_eddy), x_aaf=float(self._x_aaf), **sat)
        x = np.zeros(n)
        x[:N_Q] = initial.q
        x[N_Q:2 * N_Q] = initial.v
        if mode == "voltage":
            x[2 * N_Q:2 * N_Q + N_COILS] = initial.psi
        if not np.all(np.isfinite(x)):
            raise ParameterError("initial state contains NaN or Inf")
        # at construction, as Python (no compiled code needs loading for this one check)
        ax, pv, ph = contact_margins.py_func(self.packed, self.model.displacements(x[:N_Q])[0::2].tolist())
        if min(ax, pv, ph) < 0.0:
            raise ParameterError(
                "initial state (X, Y, Z, psi, theta) = "
                f"({', '.join(f'{v:.4g}' for v in x[:5])}) lies outside the backup-bearing clearance "
                f"(margins: axial {ax:.3e} m, plane v {pv:.3e} m, plane h {ph:.3e} m)")
        self.x = x
        self.touchdown = False
        self.steps = 0  # Runge-Kutta stages evaluated (cost accounting)
        #: packed inputs of the step (layout maglev_shaft.dynamics.INPUTS); holds the amplifier
        #: currents at the current time
        self._u = np.zeros(INPUTS.size)
        self._zero_noise = np.zeros(INPUTS.size)
        self._out = np.zeros(STEP.size)

    # ------------------------------------------------------------------ derived outputs
    @property
    def q(self) -> Array:
        """Generalized coordinates ``(X, Y, Z, psi, theta, phi)``."""
        return self.x[:N_Q]

    @property
    def v(self) -> Array:
        """Generalized velocities."""
        return self.x[N_Q:2 * N_Q]

    @property
    def i_amp(self) -> Array:
        """Actual amplifier currents at the current time (current mode with ``amp_tau > 0``)."""
        return self._u[_I_AMP].copy()

    @i_amp.setter
    def i_amp(self, value: Array) -> None:
        self._u[_I_AMP] = value

    def commanded_currents(self, coil: Array) -> Array:
        """Current commands after the amplifier limit (current mode)."""
        lim = self.effects.amp_i_max
        coil = np.asarray(coil, dtype=float)
        if lim <= 0.0:       # limited_command's "no limit", without a Python call per coil (every output update)
            return coil
        return np.array([limited_command.py_func(float(i), lim) for i in coil.reshape(-1)]).reshape(coil.shape)

    def coil_currents(self, inputs: PlantInputs | None = None) -> Array:
        """Coil currents [A] now: the (limited) inputs (``inputs``, else the held ones), the
        amplifier states (with a lag), or from the flux linkages, eq. (32) (voltage mode)."""
        if self.mode == "current":
            if self._x_amp:
                return self.x[self._x_amp:self._x_amp + N_COILS].copy()
            if self.effects.amp_tau > 0.0:
                return self.i_amp
            return self.commanded_currents(self._u[_COIL] if inputs is None else inputs.coil)
        return self.measured_currents()

    def hold_inputs(self, values: Sequence[float]) -> None:
        """Hold the inputs ``(coil x 10, D_phi, F_dist x 3)`` for the following :meth:`step`
        calls without ``inputs`` (the FMU adapters write their input variables so)."""
        self._u[:_N_HELD] = values

    def settle_amplifiers(self, coil: Array | None = None) -> None:
        """Set the amplifier currents to the (limited) commands (``coil``, else the held ones),
        as after a long hold."""
        self.i_amp = self.commanded_currents(self._u[_COIL] if coil is None else coil)
        if self._x_amp:
            self.x[self._x_amp:self._x_amp + N_COILS] = self.i_amp

    def settle(self) -> None:
        """Set the states of the lags to their steady values for the held inputs and the present
        position, as after a long hold: amplifier currents (current plant), lagged forces
        equal to the forces of the currents, filtered sensor signals equal to their input."""
        if self.mode == "current":
            self.settle_amplifiers()
        if self._x_eddy or self._x_aaf:
            work = np.empty(RHS_WORK.size)
            shaft_rhs(self.packed, self.x, self._u, 0.0, np.empty(self.x.size), work)
            if self._x_eddy:
                self.x[self._x_eddy:self._x_eddy + 5] = work[_W_F_IDEAL]
            if self._x_aaf:
                order = self.effects.aaf_order
                self.x[self._x_aaf:self._x_aaf + 5 * order:order] = work[_W_SENSORS]
                if order == 2:
                    self.x[self._x_aaf + 1:self._x_aaf + 10:2] = 0.0

    def hold_noise(self, noise: Array) -> None:
        """Hold the sensor noise ``(X, Y_mv, Y_mh, Z_mv, Z_mh)`` [m] over the following steps: the
        input of the anti-aliasing filter besides eq. (4) and the runout."""
        self._u[_NOISE] = noise

    @property
    def filtered(self) -> bool:
        """Whether the sensor signals are filtered (anti-aliasing filter states)."""
        return self._x_aaf > 0

    def sensor_signals(self) -> list[float]:
        """The position sensor signals ``[X, Y_mv, Y_mh, Z_mv, Z_mh]`` [m] now, as Python floats:
        eq. (4) plus the runout of each radial sensor at the rotor angle ``phi``
        (:func:`maglev_shaft.dynamics.sensor_inputs`), or the anti-aliasing filter's outputs."""
        if self._x_aaf:
            return self.x[self._x_aaf:self._x_aaf + 5 * self.effects.aaf_order:self.effects.aaf_order].tolist()
        if self._has_runout:
            out = np.empty(5)
            sensor_inputs(self.packed, self.x[:6], self._zero_noise, out)
            return out.tolist()
        X, Y, Z, psi, theta = self.x[:5].tolist()
        return [X] + self.model.sensor_values(Y, Z, psi, theta)               # eq. (4)

    def measured_currents(self) -> Array:
        """Voltage mode: coil currents from the flux-linkage states, eq. (32) (with the
        saturation knee, :func:`maglev_shaft.magnetics.saturation_current_factor`, if on)."""
        psi = self.x[2 * N_Q:2 * N_Q + N_COILS]
        i = self.model.current_from_flux(psi, self.model.air_gaps(self.q))
        if self._sat_psi is not None:
            n = self.effects.sat_knee
            i = i * np.array([saturation_current_factor.py_func(float(p / s), n)
                              for p, s in zip(psi, self._sat_psi, strict=True)])
        return i

    # ------------------------------------------------------------------ dynamics
    def _pack(self, inputs: PlantInputs) -> Array:
        u = self._u
        u[_COIL] = inputs.coil
        u[_D_PHI] = inputs.D_phi
        u[_F_DIST] = inputs.F_dist
        return u

    def rhs(self, x: Array, inputs: PlantInputs, tau: float = 0.0) -> tuple[Array, bool]:
        """State derivative for held inputs (:func:`maglev_shaft.dynamics.shaft_rhs`);
        returns ``(x', touching)``.

        Raises
        ------
        SimulationError
            Where an air gap is closed.
        """
        u = self._pack(inputs).copy()
        u[_COIL] = self.commanded_currents(inputs.coil) if self.mode == "current" else inputs.coil
        dx = np.empty(np.size(x))
        status = shaft_rhs(self.packed, np.asarray(x, dtype=float), u, float(tau), dx, np.empty(RHS_WORK.size))
        if status == GAP_CLOSED:
            raise SimulationError("air gap closed")
        return dx, status == CONTACT

    def step(self, dt: float, inputs: PlantInputs | None = None) -> None:
        """Advance the state by ``dt`` with the inputs held constant (``None``: the inputs of
        :meth:`hold_inputs`).

        Raises
        ------
        ValueError
            For non-finite inputs or a non-positive step.
        SimulationError
            If the state becomes non-finite or an air gap closes; the state is left unchanged.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"communication step {dt!r} must be finite and > 0")
        out = self._out
        u = self._u if inputs is None else self._pack(inputs)
        x = plant_step(self.packed, self.x, u, float(dt), out)
        self.steps += int(out[_STAGES])
        status = int(out[_STATUS])
        if status != OK:
            self.raise_step_status(status)
        self.x = x
        self.touchdown = bool(out[_TOUCHDOWN])

    def raise_step_status(self, status: int) -> None:
        """Raise the error of a step that ended with ``status`` (the state is the step's start)."""
        detail = ""
        if status == GAP_CLOSED:
            gaps = self.model.air_gaps(self.q)
            detail = f"smallest gap {gaps.min():.3e} m at the step's start, coil {int(np.argmin(gaps))}"
        raise_for_status(status, detail)

    # ------------------------------------------------------------------ packed arrays of the FMU's step
    @property
    def inputs(self) -> Array:
        """The packed inputs the step holds (layout :data:`maglev_shaft.dynamics.INPUTS`; the array
        itself, for :func:`maglev_plant.fmi_step.plant_fmi_step`)."""
        return self._u

    @property
    def step_results(self) -> Array:
        """The results of the last step (layout :data:`maglev_plant.integrator.STEP`; the array itself)."""
        return self._out

    @property
    def has_runout(self) -> bool:
        """Whether a radial sensor has runout (its signal depends on the rotor angle)."""
        return self._has_runout

    @property
    def saturation(self) -> bool:
        """Whether the iron saturates (the currents of eq. (32) have the saturation knee)."""
        return self._sat_psi is not None

    # ------------------------------------------------------------------ state save/restore
    def get_state(self) -> dict[str, Any]:
        """JSON-serializable snapshot of the complete simulator state."""
        return {"x": [float(v) for v in self.x], "touchdown": bool(self.touchdown), "steps": int(self.steps),
                "i_amp": [float(v) for v in self.i_amp]}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a snapshot of :meth:`get_state`."""
        x = np.array(state["x"], dtype=float)
        if x.shape != self.x.shape:
            raise ValueError(f"state has {x.size} values, expected {self.x.size}")
        self.x = x
        self.touchdown = bool(state["touchdown"])
        self.steps = int(state["steps"])
        self.i_amp = np.array(state.get("i_amp", np.zeros(N_COILS)), dtype=float)

    @staticmethod
    def parameters_from_flat(values: dict[str, float]) -> ShaftParameters:
        """Shaft parameters from flat FMU names (convenience for adapters)."""
        return ShaftParameters.from_flat(values)
