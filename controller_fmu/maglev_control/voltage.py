"""Voltage control via flux prediction (paper section 6), no FMI.

Per sampling period, with the timing of docs/design.md section 7 (``V_k`` applied on
``[t_k, t_{k+1})`` is known at ``t_k``; ``V_{k+1}`` is computed from the samples at ``t_k``):

1. From the currents measured at ``t_k`` and the measured positions, the flux linkages
   ``Psi(t_k)`` follow from (32).
2. The flux ODE (33) is integrated over ``[t_k, t_{k+1}]`` with ``V_k`` and the air gaps
   predicted for that period (:meth:`ShaftModel.flux_transition`: exact for a constant gap,
   second order for a moving shaft) giving ``Psi(t_{k+1})`` and, with the forces ``Psi^2/(4k)``
   on the sub-samples, the mean accelerations ``nu_k`` (30) that drive the observer
   (``nu_reading = 0``; with ``nu_reading = 1`` the observer is driven by the law's own mean
   accelerations (6) for that period instead, less ``beta`` when it is fed back).
3. The observer predicts the mechanical state at ``t_{k+1}``; the error dynamics (12) give
   the state and accelerations at the **end** of the next period, ``t_{k+2}``; (5) gives the
   pair forces there and the smooth allocation (:meth:`ShaftModel.smooth_coil_forces`,
   replacing (8)) the coil forces, hence the wanted currents and by (32) the wanted flux
   linkages ``Psi*(t_{k+2})``.  This is the paper's literal reading (``end_state = 1``).
   It assumes the continuous-law forces act during the period, while a constant voltage
   only ramps the flux to its target, so transitions lag and overshoot (measured: 5.1 um
   overshoot on the 100 um axial step of Fig. 4, nearly independent of ``s0``).  The default
   (``end_state = 0``) therefore evaluates the law (6) at ``t_{k+2}`` once more, from the state
   that the observer model predicts under the voltage of the first pass, and solves for the
   voltage again: overshoot 2.0 um, same cost order.
4. The constant voltage of ``[t_{k+1}, t_{k+2})`` solves the linear flux map
   ``Psi*(t_{k+2}) = A Psi(t_{k+1}) + B V`` over the predicted gaps.  With ``flux_prediction =
   "paper"`` the paper's (34)/(35) is used instead: ``B = Ta`` (the decay of the voltage term
   neglected).  The default is the exact map: it costs the same and removes the bias of (35),
   which at ``R Ta (sigma - s)/(2 k) = 0.03..0.07`` per period amounts to 2-4 % of the voltage.
5. Voltages are clipped to ``+-u_max`` and clipping is counted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from maglev_shaft import N_COILS, AirGapClosedError, ParameterError, ShaftModel

from .controller import (NU_LAW, ControllerOutput, ControllerSettings, DiscreteFlatnessController,
                         LawResult, Measurement)
from .kernels import (VS_BETA, VS_NU, VS_Q_HAT, VS_R0, VS_REQUESTED, VS_SIZE, VS_V, VS_V_HAT, VS_WANTED,
                      mean_flux_accelerations, voltage_law_end, voltage_law_first, voltage_measure,
                      voltage_sample)
from .trajectory import Reference

__all__ = ["END_BY_ERROR_DYNAMICS", "END_BY_MODEL", "FLUX_EXACT", "FLUX_PAPER", "VoltageSettings", "VoltageFlatnessController"]

Array = NDArray[np.float64]

FLUX_EXACT = 0
FLUX_PAPER = 1
END_BY_MODEL = 0
END_BY_ERROR_DYNAMICS = 1


@dataclass(frozen=True)
class VoltageSettings:
    """Voltage-specific settings.

    Attributes
    ----------
    u_max : float
        Voltage limit [V] (symmetric).
    bias_current : float
        Bias current ``i_b`` [A] of the smooth allocation at zero force.
    flux_prediction : int
        :data:`FLUX_EXACT` (0, default) or :data:`FLUX_PAPER` (1, eqs. 34/35).
    end_state : int
        How the state at the end of the coming period, where the law is evaluated, is
        predicted: :data:`END_BY_MODEL` (0, default) or :data:`END_BY_ERROR_DYNAMICS`
        (1, the paper's literal reading).  See the module docstring.
    """

    u_max: float = 300.0
    bias_current: float = 1.0
    flux_prediction: int = FLUX_EXACT
    end_state: int = END_BY_MODEL

    def validate(self) -> None:
        """Raise :class:`~maglev_shaft.ParameterError` for impossible settings."""
        if not (math.isfinite(self.u_max) and self.u_max > 0.0):
            raise ParameterError(f"u_max = {self.u_max!r} must be finite and > 0")
        if not (math.isfinite(self.bias_current) and self.bias_current >= 0.0):
            raise ParameterError(f"bias_current = {self.bias_current!r} must be finite and >= 0")
        if self.end_state not in (END_BY_MODEL, END_BY_ERROR_DYNAMICS):
            raise ParameterError(
                f"end_state = {self.end_state!r} must be 0 (model prediction) or 1 (error dynamics)")
        if self.flux_prediction not in (FLUX_EXACT, FLUX_PAPER):
            raise ParameterError(
                f"flux_prediction = {self.flux_prediction!r} must be 0 (exact) or 1 (paper, eq. 35)")


class VoltageFlatnessController(DiscreteFlatnessController):
    """Discrete flatness-based controller with coil voltages as inputs (section 6).

    Shares the reference, error dynamics, observers and timing of
    :class:`DiscreteFlatnessController`; ``settings.n_sub`` (>= 2) sets the sub-grid on which
    the flux ODE is solved and the mean accelerations (30) are taken.  ``settings.i_max`` is
    not used (the plant's currents follow from the voltages); ``discretization`` is ignored.
    """

    def __init__(self, model: ShaftModel, reference: Reference, settings: ControllerSettings,
                 voltage: VoltageSettings | None = None, compiled: bool = True) -> None:
        if int(settings.n_sub) < 2:
            raise ParameterError("the voltage controller needs n_sub >= 2 (flux sub-grid)")
        super().__init__(model, reference, settings, compiled=compiled)
        self.voltage = voltage or VoltageSettings()
        self.voltage.validate()
        self._h = settings.Ta / (len(self.taus) - 1)
        self._psi_next = np.zeros(N_COILS)      # predicted flux at the start of the coming period
        self._q_grid: Array | None = None        # predicted positions on the period of _U
        self._AB_grid: tuple[Array, Array] | None = None   # flux map over those positions
        self.wanted_currents = np.zeros(N_COILS)
        self._law_estimate: tuple[Array, Array, Array] | None = None   # estimate the law used
        #: f0 of the smooth allocation (ShaftModel.smooth_coil_forces) for the kernels
        self._f0 = 2.0 * model.k[0::2] * (self.voltage.bias_current / model.sigma[0::2]) ** 2

    # ------------------------------------------------------------------ flux prediction
    def _flux_map(self, q_grid: Array) -> tuple[Array, Array]:
        """``(A, B)`` with ``Psi(t_0 + tau_i) = A_i Psi(t_0) + B_i V`` over the predicted gaps."""
        A, B = self.model.flux_transition(self.model.bounded_air_gaps(q_grid), self._h)   # (33)
        if self.voltage.flux_prediction == FLUX_PAPER:
            B = np.broadcast_to(self.taus[:, None], A.shape)    # eq. (34): voltage term V tau
        return A, B

    def _mean_accelerations(self, psi_grid: Array, q_grid: Array) -> Array:
        """Mean accelerations (30) of the flux linkages on the grid at the predicted positions."""
        if self.compiled:
            return mean_flux_accelerations(np.ascontiguousarray(psi_grid), np.ascontiguousarray(q_grid),
                                           self._mean_weights, self._geo)
        forces = self.model.pair_forces(self.model.coil_forces_from_flux(psi_grid))
        return self._mean_weights @ self.model.bearing_accelerations(q_grid[:, 0], forces)

    # ------------------------------------------------------------------ law
    def _wanted_flux(self, q_end: Array, pair_forces: Array) -> tuple[Array, Array]:
        """Wanted currents and flux linkages (32) for the pair forces at the end position."""
        model = self.model
        gaps_end = model.bounded_air_gaps(q_end)
        coil_forces = model.smooth_coil_forces(pair_forces, self.voltage.bias_current)
        wanted = model.currents_for_coil_forces(coil_forces, gaps_end)
        return wanted, model.flux_from_current(wanted, gaps_end)

    def _solve_voltage(self, psi_wanted: Array, A: Array, B: Array, q: Array
                       ) -> tuple[Array, Array, Array]:
        """Constant voltage reaching ``psi_wanted`` at the period's end; clipped voltage,
        unclipped voltage and the mean accelerations (30) it produces."""
        requested = (psi_wanted - A[-1] * self._psi_next) / B[-1]                        # (35)
        u_max = self.voltage.u_max
        V = np.clip(requested, -u_max, u_max)
        nu = self._mean_accelerations(A * self._psi_next + B * V, q)
        return V, requested, nu

    def _end_state_by_model(self, nu: Array) -> tuple[Array, Array]:
        """State at the end of the coming period predicted by the observer model under the
        voltage being applied: ``Phi x_hat + b_d nu`` per subsystem, spin with the torque."""
        Ta = self.settings.Ta
        xx = self.obs_x.predict(complex(nu[0]))
        xp = self.obs_p.predict(complex(nu[1], nu[2]))
        xc = self.obs_chi.predict(complex(nu[3], nu[4]))
        alpha = self._D / self.model.params.Theta1
        q = np.array([xx[0].real, xp[0].real, xp[0].imag, xc[0].real, xc[0].imag,
                      self._phi_hat + self._omega_hat * Ta + 0.5 * alpha * Ta * Ta])
        v = np.array([xx[1].real, xp[1].real, xp[1].imag, xc[1].real, xc[1].imag,
                      self._omega_hat + alpha * Ta])
        return q, v

    def _voltage_law(self, t: float) -> LawResult:
        """Voltages for the period starting at ``t`` (= ``t_{k+1}``) from the estimate at ``t``."""
        if self.compiled:
            return self._voltage_law_compiled(t)
        model = self.model
        q_hat, v_hat, beta = self._estimate()
        r, q, v, a = self.predict(t, q_hat, v_hat)          # sub-samples t + tau_i, tau_{n-1} = Ta
        if self.settings.beta_feedback:
            a[:, :5] -= beta
        nu_of_law = self._mean_weights @ a[:, :5]                # (30), reading (b)
        F, D = model.pair_forces_for_accelerations(a, q[:, 0], v[:, 5], v[:, 3], v[:, 4])   # (5)
        A, B = self._flux_map(q)
        wanted, psi_wanted = self._wanted_flux(q[-1], F[-1])
        V, requested, nu = self._solve_voltage(psi_wanted, A, B, q)
        if self.voltage.end_state == END_BY_MODEL:
            # the flux ramps to its target during the period, so the state at its end differs
            # from the error-dynamics prediction: evaluate the law (6) at t + Ta from the state
            # the model predicts under this voltage, and solve for the voltage once more
            q2, v2 = self._end_state_by_model(nu)
            r_all, rd_all, rdd_all = self._last_reference          # tau_{n-1} = Ta: t + Ta
            r2, rd2, rdd2 = r_all[-1], rd_all[-1], rdd_all[-1]
            a2 = rdd2 - self.k1 * (v2 - rd2) - self.k0 * (q2 - r2)                        # (6)
            if self.settings.beta_feedback:
                a2[:5] -= beta
            F2, _ = model.pair_forces_for_accelerations(a2, q2[0], v2[5], v2[3], v2[4])
            wanted, psi_wanted = self._wanted_flux(q2, F2)
            V, requested, nu = self._solve_voltage(psi_wanted, A, B, q)
        if self.settings.nu_reading == NU_LAW:
            nu = nu_of_law
        if not self.enabled:
            # levitation off: zero voltages, the flux decays through the winding resistance
            V = np.zeros(N_COILS)
            requested = V
            nu = self._mean_accelerations(A * self._psi_next, q)
        self.wanted_currents = wanted
        self._q_grid = q
        self._AB_grid = (A, B)
        saturated = bool(np.any(np.abs(requested) > self.voltage.u_max))
        both_on = int(np.count_nonzero(np.minimum(wanted[0::2], wanted[1::2]) > 0.0))
        return LawResult(V, float(D.mean()), nu, requested, saturated, r[0], both_on)

    def _voltage_law_compiled(self, t: float) -> LawResult:
        """:meth:`_voltage_law` by the kernels of :mod:`maglev_control.kernels` (same steps)."""
        q_hat, v_hat, beta = self._law_estimate = self._estimate()
        vs, st, ref = self.voltage, self.settings, self.reference
        n = len(self.taus)
        q, A, B = np.empty((n, 6)), np.empty((n, 10)), np.empty((n, 10))
        wanted, V, requested, nu = np.empty(10), np.empty(10), np.empty(10), np.empty(5)
        r_end, r0, nu_of_law = np.empty((3, 6)), np.empty(6), np.empty(5)
        common = (self._psi_next, self._f0, vs.u_max, self._mean_weights, self._floor_gaps,
                  self._floor_min, self._geo, self._consts)
        ok, D_phi = voltage_law_first(
            t, ref.initial, ref._move_table, ref._ellipse_table, self._E3, q_hat, v_hat, beta,
            st.beta_feedback, self._h, self.taus, vs.flux_prediction == FLUX_PAPER, *common,
            q, A, B, wanted, V, requested, nu, r_end, r0, nu_of_law)
        if ok and vs.end_state == END_BY_MODEL:
            q2, v2 = self._end_state_by_model(nu)
            ok = voltage_law_end(q2, v2, r_end, self.k0, self.k1, beta, st.beta_feedback, A, B, q,
                                 *common, wanted, V, requested, nu)
        if st.nu_reading == NU_LAW:
            nu = nu_of_law
        if not ok:
            raise AirGapClosedError("non-finite predicted position")
        if not self.enabled:
            V = np.zeros(N_COILS)
            requested = V
            nu = self._mean_accelerations(A * self._psi_next, q)
        self.wanted_currents = wanted
        self._q_grid = q
        self._AB_grid = (A, B)
        saturated = bool(np.abs(requested).max() > vs.u_max)
        both_on = int((np.minimum(wanted[0::2], wanted[1::2]) > 0.0).sum())
        return LawResult(V, float(D_phi), nu, requested, saturated, r0, both_on)

    def _voltage_sample_compiled(self, t_k: float, y: Measurement, currents: Array) -> ControllerOutput:
        """:meth:`step` in one call of :func:`~maglev_control.kernels.voltage_sample`: every
        sample finite, not the first sample, levitation on (the usual case)."""
        vs, st, ref = self.voltage, self.settings, self.reference
        q_grid = self._q_grid
        A, B = self._AB_grid
        self.obs_chi.set_omega(y.omega)
        out = np.empty(VS_SIZE)
        p = self.model.params
        status, D_phi, self._phi_hat, self._omega_hat, saturated, both_on = voltage_sample(
            np.array((y.X, y.Y_mv, y.Y_mh, y.Z_mv, y.Z_mh, y.omega, y.phi)), currents,
            self.obs_x.packed, self.obs_p.packed, self.obs_chi.packed, self._D, t_k + st.Ta, st.Ta,
            p.l_mv, p.l_mh, self._U, self._psi_next, q_grid, A, B, ref.initial, ref._move_table,
            ref._ellipse_table, self._E3, self.k0, self.k1, st.beta_feedback,
            vs.end_state == END_BY_MODEL, self._h, self.taus, vs.flux_prediction == FLUX_PAPER,
            self._f0, vs.u_max, self._mean_weights, self._floor_gaps, self._floor_min, self._geo,
            self._consts, out, st.nu_reading == NU_LAW, self._nu)
        self.missing = ()
        if status:
            raise AirGapClosedError("non-finite predicted position")
        self.wanted_currents = out[VS_WANTED:VS_WANTED + 10]
        law = LawResult(out[VS_V:VS_V + 10], D_phi, out[VS_NU:VS_NU + 5],
                        out[VS_REQUESTED:VS_REQUESTED + 10], saturated, out[VS_R0:VS_R0 + 6], both_on)
        return self._commit(t_k + st.Ta, law, (out[VS_Q_HAT:VS_Q_HAT + 6], out[VS_V_HAT:VS_V_HAT + 6],
                                               out[VS_BETA:VS_BETA + 5]))

    def _apply(self, t: float) -> ControllerOutput:
        self._law_estimate = None
        law = self._voltage_law(t)
        return self._commit(t, law, self._law_estimate)

    def initialize(self, t0: float = 0.0) -> ControllerOutput:
        """Initial estimate = reference at ``t0``; initial flux linkages assumed zero."""
        self._psi_next = np.zeros(N_COILS)
        return super().initialize(t0)

    def step(self, t_k: float, y: Measurement) -> ControllerOutput:
        """Sample (positions and coil currents) at ``t_k``; returns ``V_{k+1}`` for ``t_{k+1}``.

        Raises
        ------
        ValueError
            If the measurement carries no coil currents.
        """
        if y.currents is None:
            raise ValueError("the voltage controller needs the measured coil currents")
        currents = np.asarray(y.currents, dtype=float)
        if (self.compiled and self.enabled and not self._first_sample and self._q_grid is not None
                and math.isfinite(y.X + y.Y_mv + y.Y_mh + y.Z_mv + y.Z_mh + y.omega + y.phi)):
            return self._voltage_sample_compiled(t_k, y, currents)
        model = self.model
        q_grid = self._q_grid
        AB = self._AB_grid
        if q_grid is None:
            q_hat, _, _ = self._estimate()
            q_grid = np.ascontiguousarray(np.broadcast_to(q_hat, (len(self.taus), 6)))
            AB = tuple(np.ascontiguousarray(m) for m in self._flux_map(q_grid))
        radial = (y.Y_mv, y.Y_mh, y.Z_mv, y.Z_mh)
        if all(math.isfinite(v) for v in radial) and math.isfinite(y.X):
            Y, Z, psi, theta = model.coordinates_from_sensors(*radial)
            q_meas = np.array([y.X, Y, Z, psi, theta, 0.0])
        else:
            q_meas = q_grid[0]                       # failed position sensor: predicted position
        A, B = AB                                   # flux map of the period of _U (from the law)
        if self.compiled:                           # (A, B, q_grid: contiguous, from the kernels)
            nu = np.empty(5)
            voltage_measure(currents, np.ascontiguousarray(q_meas, dtype=float), A, B, self._U,
                            self._psi_next, q_grid, self._mean_weights, self._floor_gaps,
                            self._floor_min, self._geo, nu)
        else:
            psi_k = model.flux_from_current(currents, model.bounded_air_gaps(q_meas))    # (32)
            # a failed current measurement: keep the predicted flux of that coil
            psi_k = np.where(np.isfinite(psi_k), psi_k, self._psi_next)
            psi_grid = A * psi_k + B * self._U                                       # (33)
            nu = self._mean_accelerations(psi_grid, q_grid)                         # (30)
            self._psi_next = psi_grid[-1]
        self._observe(t_k, y, self._nu if self.settings.nu_reading == NU_LAW else nu)
        return self._apply(t_k + self.settings.Ta)
