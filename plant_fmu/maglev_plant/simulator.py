"""Time integration of the shaft model between communication points (no FMI here).

The plant FMUs are thin adapters around :class:`ShaftSimulator`; the in-process closed loop
and the tests use it directly.

Integration
-----------
The explicit 8th-order Runge-Kutta method of Dormand and Prince (the propagating solution of
DOP853, 12 stages) with a fixed number of equal sub-steps per communication step,
``n = ceil(dt / h_max)``.  Inputs are held constant over the communication step, so the
right-hand side is smooth between communication points except at a backup-bearing contact.
When any stage of a step meets a backup-bearing contact, the step is integrated again with
the contact sub-step ``min(h_max / contact_refinement, 0.3 / omega_c)``, ``omega_c`` the
highest contact frequency (about 9700 rad/s with the default stiffness, far above the
free dynamics).  The accuracy (well below 1 nm in position over 100 ms of Fig. 2-like motion
with ``h_max = 1 ms``; measured about 5e-12 m) is verified against an adaptive DOP853
reference at ``rtol = 1e-12`` by the tests.  A fixed step keeps the cost per communication
step constant and the result independent of the history of step sizes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from maglev_plant import dop853_tableau as _tableau
from maglev_shaft import N_COILS, N_Q, AirGapClosedError, BackupBearings, ShaftModel, ShaftParameters
from maglev_shaft.kernels import FREE, NONFINITE_INPUT, NONFINITE_STATE, pack_plant, plant_step, rk_free_flight

# Butcher tableau of the Dormand-Prince 8(5,3) pair (the propagating 8th-order solution),
# used here with fixed steps (maglev_plant.dop853_tableau: Hairer, Norsett, Wanner).
_RK_STAGES: int = _tableau.N_STAGES
_RK_A: list[Array] = [np.array(row, dtype=np.float64) for row in _tableau.A]
_RK_B: Array = np.array(_tableau.B, dtype=np.float64)
_RK_C: list[float] = list(_tableau.C)
_RK_A_FULL: Array = np.zeros((_RK_STAGES, _RK_STAGES))
for _s, _row in enumerate(_tableau.A):
    _RK_A_FULL[_s, :_s] = _row

__all__ = ["InitialState", "PlantEffects", "PlantInputs", "ShaftSimulator", "SimulationError"]

Array = NDArray[np.float64]
Mode = Literal["current", "voltage"]


class SimulationError(RuntimeError):
    """The integration produced a non-finite state or met a closed air gap."""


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
    """Non-ideal effects of a real rig (all off by default).

    Attributes
    ----------
    unbalance_e : float
        Eccentricity [m] of the centre of mass (static unbalance, see
        :meth:`ShaftModel.unbalance_force`); 0 = balanced.
    unbalance_angle : float
        Angle [rad] of the eccentricity relative to ``phi``.
    amp_tau : float
        Time constant [s] of the first-order current amplifiers (current mode); 0 = ideal.
    amp_i_max : float
        Current limit [A] of the amplifiers (commands are clipped to ``+-amp_i_max``); 0 = none.
    """

    unbalance_e: float = 0.0
    unbalance_angle: float = 0.0
    amp_tau: float = 0.0
    amp_i_max: float = 0.0

    def validate(self) -> None:
        """Raise :class:`~maglev_shaft.ParameterError` for impossible values."""
        from maglev_shaft import ParameterError

        for name in ("unbalance_e", "amp_tau", "amp_i_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"parameter {name} = {value!r} must be finite and >= 0")
        if not math.isfinite(self.unbalance_angle):
            raise ParameterError(f"parameter unbalance_angle = {self.unbalance_angle!r} must be finite")


class ShaftSimulator:
    """Shaft driven by coil currents (eqs. 1-3) or coil voltages (eqs. 1-3, 31-33).

    Parameters
    ----------
    params : ShaftParameters
    bearings : BackupBearings
    mode : {"current", "voltage"}
    initial : InitialState
    h_max : float
        Largest Runge-Kutta sub-step [s].
    contact_refinement : int
        Sub-step refinement factor near or in backup-bearing contact.
    effects : PlantEffects, optional
        Unbalance and amplifier dynamics (off by default).
    compiled : bool
        Integrate free flight with the compiled kernel :func:`maglev_shaft.kernels.rk_free_flight`
        (default); ``False`` uses the numpy form of the model throughout (the reference the
        tests compare the kernel with).  Contact steps and amplifier lag always use numpy.

    Raises
    ------
    ParameterError
        For impossible parameters or an initial state outside the backup clearance.
    """

    def __init__(self, params: ShaftParameters, bearings: BackupBearings | None = None,
                 mode: Mode = "current", initial: InitialState | None = None,
                 h_max: float = 1.0e-3, contact_refinement: int = 10,
                 effects: PlantEffects | None = None, compiled: bool = True) -> None:
        from maglev_shaft import ParameterError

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
        initial = initial or InitialState()
        n = 2 * N_Q + (N_COILS if mode == "voltage" else 0)
        x = np.zeros(n)
        x[:N_Q] = initial.q
        x[N_Q:2 * N_Q] = initial.v
        if mode == "voltage":
            x[2 * N_Q:] = initial.psi
        if not np.all(np.isfinite(x)):
            raise ParameterError("initial state contains NaN or Inf")
        ax, pv, ph = self.bearings.margins(self.model, x[:N_Q])
        if min(ax, pv, ph) < 0.0:
            raise ParameterError(
                "initial state (X, Y, Z, psi, theta) = "
                f"({', '.join(f'{v:.4g}' for v in x[:5])}) lies outside the backup-bearing clearance "
                f"(margins: axial {ax:.3e} m, plane v {pv:.3e} m, plane h {ph:.3e} m)")
        self.x = x
        self.touchdown = False
        self.steps = 0  # Runge-Kutta stages evaluated (cost accounting)
        #: actual amplifier currents at the current time (current mode with amp_tau > 0)
        self.i_amp = np.zeros(N_COILS)
        self._cmd: Array | None = None   # limited current commands during a step
        self._ki2: Array | None = None   # k i^2 of the held commands (no amplifier lag)
        self._has_dist = True            # any external force this step
        self._tableau_h = -1.0
        self._hA: list[Array] = []
        self._hB: Array = _RK_B
        self._hC: list[float] = []
        self._hA_full: Array = _RK_A_FULL
        self.compiled = bool(compiled)
        self._zero3 = np.zeros(3)
        p = params
        # highest contact frequency (translation plus tilt at the farther bearing plane)
        omega_c = math.sqrt(self.bearings.k_td * (1.0 / p.m + max(p.l_fv, p.l_fh) ** 2 / p.Theta2))
        #: sub-step used while in contact: at most h_max/contact_refinement and 0.3/omega_c
        self.h_contact = min(self.h_max / self.contact_refinement, 0.3 / omega_c)
        self._geo, self._consts = pack_plant(self.model, self.bearings.clearance_axial,
                                             self.bearings.clearance_radial, self.effects.unbalance_e,
                                             self.effects.unbalance_angle)
        self._end_contact: bool | None = None   # compiled step: new state beyond a clearance

    # ------------------------------------------------------------------ derived outputs
    @property
    def q(self) -> Array:
        """Generalized coordinates ``(X, Y, Z, psi, theta, phi)``."""
        return self.x[:N_Q]

    @property
    def v(self) -> Array:
        """Generalized velocities."""
        return self.x[N_Q:2 * N_Q]

    def commanded_currents(self, coil: Array) -> Array:
        """Current commands after the amplifier limit (current mode)."""
        coil = np.asarray(coil, dtype=float)
        lim = self.effects.amp_i_max
        return np.clip(coil, -lim, lim) if lim > 0.0 else coil

    def coil_currents(self, inputs: PlantInputs) -> Array:
        """Coil currents [A] now: the (limited) inputs, the amplifier states (with a lag), or
        from the flux linkages, eq. (32) (voltage mode)."""
        if self.mode == "current":
            if self.effects.amp_tau > 0.0:
                return self.i_amp.copy()
            return self.commanded_currents(inputs.coil)
        return self.model.current_from_flux(self.x[2 * N_Q:], self.model.air_gaps(self.q))

    def settle_amplifiers(self, coil: Array) -> None:
        """Set the amplifier currents to the (limited) commands, as after a long hold."""
        self.i_amp = self.commanded_currents(coil).copy()

    def measured_currents(self) -> Array:
        """Voltage mode: coil currents from the flux-linkage states, eq. (32)."""
        return self.model.current_from_flux(self.x[2 * N_Q:], self.model.air_gaps(self.q))

    # ------------------------------------------------------------------ dynamics
    def _currents_at(self, inputs: PlantInputs, tau: float) -> Array:
        """Coil currents ``tau`` after the start of the communication step (current mode).

        With amplifier lag the exact solution of ``i' = (i_cmd - i)/amp_tau`` for the held
        command is used: ``i(tau) = i_cmd + (i_0 - i_cmd) exp(-tau/amp_tau)``.
        """
        cmd = self._cmd if self._cmd is not None else inputs.coil
        if self.effects.amp_tau > 0.0:
            return cmd + (self.i_amp - cmd) * math.exp(-tau / self.effects.amp_tau)
        return cmd

    def rhs(self, x: Array, inputs: PlantInputs, tau: float = 0.0) -> tuple[Array, bool]:
        """State derivative for held inputs; returns ``(x', touching)``.

        Parameters
        ----------
        x : array
            State.
        inputs : PlantInputs
            Held inputs.
        tau : float
            Time since the start of the communication step (amplifier lag only).

        Raises
        ------
        AirGapClosedError
        """
        model = self.model
        q = x[:N_Q]
        v = x[N_Q:2 * N_Q]
        s = q @ model.ST                                                          # (3)
        gaps = model.sigma - s
        touching = self.bearings.in_contact(s.tolist())
        if touching and not gaps.min() > 0.0:
            model.checked_air_gaps(q)          # raises AirGapClosedError naming the coil
        # (outside the clearance every gap is open: BackupBearings.validate)
        if self.mode == "current":
            if self._ki2 is not None:                 # held commands, ideal amplifier
                coil_forces = self._ki2 / (gaps * gaps)                          # (2), k i^2 precomputed
            else:
                i = self._currents_at(inputs, tau)
                coil_forces = model.k * (i * i) / (gaps * gaps)                   # (2)
        else:
            coil_forces = model.coil_forces_from_flux(x[2 * N_Q:])               # (2), (32)
        F_ext = inputs.F_dist if self._has_dist else None
        e = self.effects.unbalance_e
        if e > 0.0:
            Fy, Fz = model.unbalance_force(float(q[5]), float(v[5]), inputs.D_phi / model.params.Theta1,
                                           e, self.effects.unbalance_angle)
            F_ext = np.array([inputs.F_dist[0], inputs.F_dist[1] + Fy, inputs.F_dist[2] + Fz])
        if touching:
            Fc, touching = self.bearings.contact_pair_forces(model, q, v)
            acc = model.accelerations(q, v, model.pair_forces(coil_forces) + Fc, inputs.D_phi, F_ext)
        else:
            acc = model.accelerations_from_coil_forces(q, v, coil_forces, inputs.D_phi, F_ext)
        if self.mode == "voltage":
            return np.concatenate((v, acc, model.flux_rate(x[2 * N_Q:], inputs.coil, gaps))), touching
        return np.concatenate((v, acc)), touching

    def _integrate(self, x: Array, dt: float, h_max: float, inputs: PlantInputs,
                   compiled: bool = False) -> tuple[Array, bool]:
        """Explicit 8th-order Runge-Kutta over ``dt`` in ``ceil(dt/h_max)`` equal sub-steps.

        Returns the new state and whether any stage met a backup-bearing contact.  With
        ``compiled`` free flight goes to the compiled kernel, which stops at a contact (the
        state is then not advanced and the caller must integrate the step again).
        """
        n = self._scale_tableau(dt, h_max)
        h = dt / n
        if compiled and (self.mode == "voltage" or self._ki2 is not None):
            return self._integrate_compiled(x, n, inputs)
        hA, hB, hC = self._hA, self._hB, self._hC
        rhs = self.rhs
        touched = False
        K = np.empty((_RK_STAGES, x.size))
        for j in range(n):
            t0 = j * h
            K[0], touched0 = rhs(x, inputs, t0)
            touched = touched or touched0
            for s in range(1, _RK_STAGES):
                K[s], t = rhs(x + hA[s] @ K[:s], inputs, t0 + hC[s])
                touched = touched or t
            x = x + hB @ K
        self.steps += _RK_STAGES * n
        return x, touched

    def _scale_tableau(self, dt: float, h_max: float) -> int:
        """Number of sub-steps ``ceil(dt/h_max)``; the tableau scaled by the sub-step is kept."""
        n = max(1, math.ceil(dt / h_max - 1e-9))
        h = dt / n
        if h != self._tableau_h:
            self._tableau_h = h
            self._hA = [a * h for a in _RK_A]
            self._hB = _RK_B * h
            self._hC = [c * h for c in _RK_C]
            self._hA_full = _RK_A_FULL * h
        return n

    def _integrate_compiled(self, x: Array, n: int, inputs: PlantInputs) -> tuple[Array, bool]:
        """:meth:`_integrate` of free flight by the compiled kernel; ``(x, True)`` on a contact."""
        coil = np.asarray(inputs.coil, dtype=float) if self.mode == "voltage" else self._ki2
        F_dist = np.asarray(inputs.F_dist, dtype=float) if self._has_dist else self._zero3
        x_new, status, self._end_contact = rk_free_flight(
            x, n, self._hA_full, self._hB, self.mode == "voltage", coil, float(inputs.D_phi), F_dist,
            self._geo, self._consts)
        self.steps += _RK_STAGES * n
        return x_new, status != FREE

    def step(self, dt: float, inputs: PlantInputs) -> None:
        """Advance the state by ``dt`` with the inputs held constant.

        Raises
        ------
        ValueError
            For non-finite inputs or a non-positive step.
        SimulationError
            If the state becomes non-finite or an air gap closes; the state is left unchanged.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"communication step {dt!r} must be finite and > 0")
        if self.compiled and self.effects.amp_tau == 0.0:
            # the usual step in one compiled call; a contact falls through to the general path
            n = self._scale_tableau(dt, self.h_max)
            x, status, end_contact = plant_step(
                self.x, n, self._hA_full, self._hB, self.mode == "voltage",
                np.asarray(inputs.coil, dtype=float), self.effects.amp_i_max, float(inputs.D_phi),
                np.asarray(inputs.F_dist, dtype=float), self._geo, self._consts)
            if status == FREE:
                self.steps += _RK_STAGES * n
                self.x = x
                self.touchdown = end_contact
                return
            if status == NONFINITE_INPUT:
                raise ValueError("non-finite input (NaN or Inf) among coil inputs, D_phi, F_dist")
            if status == NONFINITE_STATE:
                raise SimulationError("integration produced a non-finite state")
            self._step_general(dt, inputs, contact_known=True)   # status CONTACT
            return
        self._step_general(dt, inputs)

    def _step_general(self, dt: float, inputs: PlantInputs, contact_known: bool = False) -> None:
        """:meth:`step` through the numpy path (contacts, amplifier lag, ``compiled=False``);
        with ``contact_known`` the step goes straight to the contact sub-step."""
        coil = np.asarray(inputs.coil, dtype=float)
        F_dist = np.asarray(inputs.F_dist, dtype=float)
        if not (np.isfinite(coil).all() and math.isfinite(inputs.D_phi) and np.isfinite(F_dist).all()):
            raise ValueError("non-finite input (NaN or Inf) among coil inputs, D_phi, F_dist")
        self._cmd = self.commanded_currents(coil) if self.mode == "current" else None
        if self._cmd is not None and self.effects.amp_tau == 0.0:
            self._ki2 = self.model.k * (self._cmd * self._cmd)
        self._has_dist = bool(F_dist.any())
        self._end_contact = None
        try:
            if contact_known:
                touched = True
            else:
                try:
                    x, touched = self._integrate(self.x, dt, self.h_max, inputs, self.compiled)
                except AirGapClosedError:
                    touched = True      # a coarse step through a contact can overshoot the stop
            if touched:
                # contact met somewhere in the step: redo it with the contact sub-step
                self._end_contact = None
                try:
                    x, touched = self._integrate(self.x, dt, self.h_contact, inputs)
                except AirGapClosedError as exc:
                    raise SimulationError(str(exc)) from exc
            if not np.isfinite(x).all():
                raise SimulationError("integration produced a non-finite state")
            if self.mode == "current" and self.effects.amp_tau > 0.0:
                self.i_amp = self._currents_at(inputs, dt)
        finally:
            self._cmd = None
            self._ki2 = None
            self._has_dist = True
        self.x = x
        if self._end_contact is not None:       # the compiled step tested the new state
            self.touchdown = touched or self._end_contact
        else:
            self.touchdown = touched or min(self.bearings.margins(self.model, x[:N_Q])) < 0.0

    # ------------------------------------------------------------------ state save/restore
    def get_state(self) -> dict[str, object]:
        """JSON-serializable snapshot of the complete simulator state."""
        return {"x": [float(v) for v in self.x], "touchdown": bool(self.touchdown), "steps": int(self.steps),
                "i_amp": [float(v) for v in self.i_amp]}

    def set_state(self, state: dict[str, object]) -> None:
        """Restore a snapshot of :meth:`get_state`."""
        x = np.array(state["x"], dtype=float)
        if x.shape != self.x.shape:
            raise ValueError(f"state has {x.size} values, expected {self.x.size}")
        self.x = x
        self.touchdown = bool(state["touchdown"])
        self.steps = int(state["steps"])  # type: ignore[arg-type]
        self.i_amp = np.array(state.get("i_amp", np.zeros(N_COILS)), dtype=float)

    @staticmethod
    def parameters_from_flat(values: dict[str, float]) -> ShaftParameters:
        """Shaft parameters from flat FMU names (convenience for adapters)."""
        return ShaftParameters.from_flat(values)
