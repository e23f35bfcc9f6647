"""The discrete flatness-based controller with observer (paper sections 3, 4, 5), no FMI.

Timing (docs/design.md section 7)
----------------------------
At ``t_k = k Ta`` the controller samples the measurements ``y_k``.  With the input ``U_k``
applied on ``[t_k, t_{k+1})`` (known, with its mean accelerations ``nu_k`` of (30)) the
observer of section 5.3 predicts the state at ``t_{k+1}``; from that prediction the law
computes ``U_{k+1}``, applied on ``[t_{k+1}, t_{k+2})``: one period of computation delay.
``U_0`` comes from the initial estimate (the reference at ``t_0``).

Control law
-----------
Per flat output the error dynamics (7) ``e'' + k1 e' + k0 e = 0`` (double pole at ``-s0``,
``k0 = s0^2``, ``k1 = 2 s0``) define the auxiliary accelerations (6)
``a = r'' - k1 (v - r') - k0 (q - r)``; (5) gives the pair forces and the motor torque,
(8) the coil currents with one coil per pair energized.

* **mean-value** (10)-(12): the error over the coming period is predicted with the exact
  solution (12) of (7), ``e(t + tau) = exp(A_e tau) e(t)`` (matrix exponentials computed once
  for the sub-samples ``tau_i = i Ta/(n-1)``); positions ``q = r + e`` and accelerations
  ``a = r'' + e''`` at each ``tau_i`` give currents by (5), (8), and their mean (11) is ``U``.
* **quasi-continuous**: ``U = u(t)`` from the predicted state and the reference at the start
  of the period (the mean-value rule with ``n = 1``, ``tau = 0``).

With ``beta_feedback`` the estimated constant disturbance accelerations ``beta`` (section
5.2) are subtracted from the demanded accelerations, so model mismatch leaves no steady
error.  Currents above ``i_max`` are clipped and counted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from maglev_shaft import N_COILS, AirGapClosedError, ParameterError, ShaftModel
from maglev_shaft.kernels import pack_model
from maglev_shaft.model import GAP_FLOOR

from .kernels import (CS_BETA, CS_CURRENTS, CS_NU, CS_Q_HAT, CS_R0, CS_REQUESTED, CS_SIZE, CS_V_HAT, LAW_OK,
                      current_sample, discrete_law)

from .observer import SubsystemObserver
from .trajectory import Reference

__all__ = ["ControllerOutput", "ControllerSettings", "DiscreteFlatnessController", "LawResult",
           "MEAN_VALUE", "NU_APPLIED", "NU_LAW", "QUASI_CONTINUOUS", "Measurement"]

Array = NDArray[np.float64]

MEAN_VALUE = 0
QUASI_CONTINUOUS = 1
#: readings of the observer input nu of (30): the mean accelerations that the applied inputs
#: produce at the predicted positions (the default), or the law's own accelerations (6)
NU_APPLIED = 0
NU_LAW = 1


@dataclass(frozen=True)
class ControllerSettings:
    """Tuning of the discrete controller (defaults of docs/design.md section 6).

    Attributes
    ----------
    Ta : float
        Sampling period [s].
    n_sub : int
        Number ``n`` of sub-samples ``tau_i = i Ta/(n-1)`` of (10), (11), (30).
    s0 : float
        Double pole ``-s0`` [rad/s] of the error dynamics (7).
    s_obs : float
        Observer poles ``z = exp(-s_obs Ta)`` (triple, per subsystem) [rad/s].
    i_max : float
        Current limit [A].
    beta_feedback : bool
        Feed the disturbance estimates back into the law.
    discretization : int
        :data:`MEAN_VALUE` (0) or :data:`QUASI_CONTINUOUS` (1).
    nu_reading : int
        Observer input ``nu`` of (30): :data:`NU_APPLIED` (0, default), the mean over the
        sub-samples of the accelerations that the applied (clipped) inputs produce at the
        predicted positions; :data:`NU_LAW` (1), the mean of the law's own auxiliary
        accelerations (6) ``a(t_k + tau_i)`` (quasi-continuous: ``a(t_k)``, the one the law
        uses), less ``beta`` when it is fed back.
    """

    Ta: float = 1.0e-3
    n_sub: int = 11
    s0: float = 500.0
    s_obs: float = 1250.0
    i_max: float = 8.0
    beta_feedback: bool = True
    discretization: int = MEAN_VALUE
    nu_reading: int = NU_APPLIED

    def validate(self) -> None:
        """Raise :class:`~maglev_shaft.ParameterError` for impossible settings."""
        for name in ("Ta", "s0", "s_obs", "i_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f"controller parameter {name} = {value!r} must be finite and > 0")
        if int(self.n_sub) < 1:
            raise ParameterError(f"n_sub = {self.n_sub} must be >= 1")
        if self.discretization not in (MEAN_VALUE, QUASI_CONTINUOUS):
            raise ParameterError(
                f"discretization = {self.discretization!r} must be 0 (mean-value) or 1 (quasi-continuous)")
        if self.nu_reading not in (NU_APPLIED, NU_LAW):
            raise ParameterError(
                f"nu_reading = {self.nu_reading!r} must be 0 (applied inputs) or 1 (the law's accelerations)")


@dataclass
class Measurement:
    """Sampled plant outputs: axial position, the four radial sensors (4), spin angle and rate,
    and for the voltage-controlled system the ten measured coil currents."""

    X: float
    Y_mv: float
    Y_mh: float
    Z_mv: float
    Z_mh: float
    omega: float = 0.0
    phi: float = 0.0
    currents: Array | None = None   #: measured coil currents [A] (voltage control only)


@dataclass
class ControllerOutput:
    """What the controller shows from ``t_{k+1}`` on (all SI).

    ``q_hat``/``v_hat``/``beta_hat``/``nu`` are ordered ``(X, Y, Z, psi, theta)``.
    """

    t: float
    coil: Array            #: coil currents [A] (current control) or voltages [V] (voltage control)
    D_phi: float
    ref: Array
    q_hat: Array
    v_hat: Array
    beta_hat: Array
    nu: Array
    saturated: bool = False
    requested: Array = field(default_factory=lambda: np.zeros(N_COILS))


class LawResult(NamedTuple):
    """Constant input of one period, as computed by the discrete law."""

    coil: Array          #: applied (clipped) coil currents [A] or voltages [V]
    D_phi: float         #: motor torque [N m]
    nu: Array            #: mean accelerations (30) on (X, Y, Z, psi, theta)
    requested: Array     #: coil inputs before clipping
    saturated: bool      #: any coil input clipped
    ref: Array           #: reference at the start of the period
    both_on: int         #: sub-samples at which both coils of a pair carry current



def error_transition(s0: float, tau: float) -> Array:
    """Transition matrix ``exp(A_e tau)`` of the error dynamics (7) used in (12).

    With ``k0 = s0**2`` and ``k1 = 2 s0`` (the double pole at ``-s0`` of the gains (7) here),
    ``A_e = [[0, 1], [-k0, -k1]]`` has the single eigenvalue ``-s0`` twice, and
    ``A_e + s0 I`` is nilpotent, so the exponential is exact in closed form:
    ``exp(A_e tau) = exp(-s0 tau) [[1 + s0 tau, tau], [-s0**2 tau, 1 - s0 tau]]``.

    Parameters
    ----------
    s0 : float
        Pole of the error dynamics [rad/s].
    tau : float
        Time since the sample [s].

    Returns
    -------
    numpy.ndarray
        The 2 x 2 matrix mapping ``(e, e')`` at the sample to ``(e, e')`` at ``tau``.
    """
    decay = math.exp(-s0 * tau)
    return decay * np.array([[1.0 + s0 * tau, tau], [-s0 * s0 * tau, 1.0 - s0 * tau]])


class DiscreteFlatnessController:
    """Discrete flatness-based controller + observer for the current-controlled shaft.

    Parameters
    ----------
    model : ShaftModel
        The controller's own model (its parameters may differ from the plant's).
    reference : Reference
        Reference trajectory of the flat output.
    settings : ControllerSettings
    compiled : bool
        Evaluate the law with the compiled kernel :func:`~maglev_control.kernels.discrete_law`
        (default); ``False`` uses the numpy composition of :meth:`predict` and
        :meth:`subsample_currents` (the reference the tests compare the kernel with).
    """

    def __init__(self, model: ShaftModel, reference: Reference, settings: ControllerSettings,
                 compiled: bool = True) -> None:
        settings.validate()
        self.compiled = bool(compiled)
        self._geo, self._consts = pack_model(model)
        self._floor_gaps = GAP_FLOOR * model.sigma
        self._floor_min = GAP_FLOOR * float(model.sigma.min())
        self.model = model
        self.reference = reference
        self.settings = settings
        self.discretization = settings.discretization
        s0 = settings.s0
        self.k0, self.k1 = s0 * s0, 2.0 * s0
        Ta, n = settings.Ta, int(settings.n_sub)
        self.taus = np.array([0.0]) if n == 1 else np.arange(n) * (Ta / (n - 1))
        E = np.array([error_transition(s0, tau) for tau in self.taus])   # (12), computed once
        self._E = E
        # third row: e'' = -k0 e - k1 e' of the error dynamics (7)
        self._E3 = np.ascontiguousarray(
            np.concatenate((E, -(self.k0 * E[:, :1] + self.k1 * E[:, 1:2])), axis=1))
        self._mean_weights = np.full(len(self.taus), 1.0 / len(self.taus))
        z = math.exp(-settings.s_obs * Ta)
        poles = (z, z, z)
        p = model.params
        self.obs_x = SubsystemObserver(Ta, poles, 0.0)
        self.obs_p = SubsystemObserver(Ta, poles, 0.0)
        self.obs_chi = SubsystemObserver(Ta, poles, p.Theta1 / p.Theta2)
        self.n_saturated = 0
        self.n_both_on = 0
        self.n_missing = 0
        self.missing: tuple[str, ...] = ()
        #: levitation on; when False the coil inputs are zero (the observer keeps running)
        self.enabled = True
        self._first_sample = True
        self._U = np.zeros(N_COILS)
        self._D = 0.0
        self._nu = np.zeros(5)
        self._omega_hat = 0.0
        self._phi_hat = 0.0

    # ------------------------------------------------------------------ law
    def predict(self, t: float, q_hat: Array, v_hat: Array
                ) -> tuple[Array, Array, Array, Array]:
        """Reference and predicted state on the sub-samples ``t + tau_i`` of the coming period.

        The tracking error is propagated with the exact solution (12) of the error dynamics
        (7); positions ``q = r + e``, rates ``v = r' + e'`` and accelerations
        ``a = r'' - k1 e' - k0 e`` (6).

        Returns
        -------
        r, q, v, a : ndarray, shape (n, 6)
        """
        evaluate = self.reference.evaluate_grid if self.compiled else self.reference.evaluate
        r, rd, rdd = evaluate(t + self.taus)
        self._last_reference = (r, rd, rdd)      # reused by the voltage law (tau_{n-1} = Ta)
        # (e, e', e'') at every tau_i in one product: rows of E3 are exp(A_e tau) and (-k0, -k1) of it
        eee = self._E3 @ np.stack((q_hat - r[0], v_hat - rd[0]))
        return r, r + eee[:, 0], rd + eee[:, 1], rdd + eee[:, 2]

    def subsample_currents(self, q: Array, v: Array, a: Array, beta_hat: Array,
                           gaps: Array | None = None) -> tuple[Array, Array, Array]:
        """Currents (8) and torques (5) of the continuous law at each sub-sample.

        Parameters
        ----------
        q, v, a : array, shape (m, 6)
            Predicted positions, rates and auxiliary accelerations from :meth:`predict`.
        beta_hat : array, shape (5,)
            Disturbance estimate, subtracted from ``a`` when ``beta_feedback`` is on.
        gaps : array, shape (m, 10), optional
            Air gaps at ``q`` if already computed.

        Returns
        -------
        currents : ndarray, shape (m, 10)
            One coil of each pair energized.
        D_phi : ndarray, shape (m,)
        gaps : ndarray, shape (m, 10)
        """
        model = self.model
        if self.settings.beta_feedback:
            a = a.copy()
            a[:, :5] -= beta_hat
        F, D = model.pair_forces_for_accelerations(a, q[:, 0], v[:, 5], v[:, 3], v[:, 4])  # (5)
        if gaps is None:
            gaps = model.bounded_air_gaps(q)
        return model.currents_for_pair_forces(F, gaps), D, gaps                        # (8)

    def control(self, t: float, q_hat: Array, v_hat: Array, beta_hat: Array,
                discretization: int | None = None) -> LawResult:
        """Constant input for the period starting at ``t`` from the state estimate at ``t``.

        Parameters
        ----------
        t : float
            Start of the period the input is applied on.
        q_hat, v_hat : array, shape (6,)
            Estimated ``(X, Y, Z, psi, theta, phi)`` and rates at ``t``.
        beta_hat : array, shape (5,)
            Estimated constant disturbance accelerations.
        discretization : int, optional
            Overrides the current setting.

        Returns
        -------
        LawResult
            Mean (11) or quasi-continuous coil currents clipped to ``[0, i_max]``, the torque,
            the mean accelerations (30) the clipped currents produce at the predicted
            positions, the unclipped currents, the reference at ``t`` and the number of
            sub-samples with both coils of a pair on (0 by construction of (8)).
        """
        model = self.model
        mode = self.discretization if discretization is None else discretization
        if self.compiled:
            ref = self.reference
            requested, currents, nu, r0 = np.empty(N_COILS), np.empty(N_COILS), np.empty(5), np.empty(6)
            D_phi, saturated, both_on, status = discrete_law(
                t, self.taus, ref.initial, ref._move_table, ref._ellipse_table, self._E3, q_hat, v_hat,
                beta_hat, self.settings.beta_feedback, mode != MEAN_VALUE, self._mean_weights,
                self.settings.i_max, self._floor_gaps, self._floor_min, self._geo, self._consts,
                requested, currents, nu, r0, self.settings.nu_reading == NU_LAW)
            if status != LAW_OK:
                raise AirGapClosedError("non-finite predicted position")
            return LawResult(currents, float(D_phi), nu, requested, bool(saturated), r0, int(both_on))
        r, q, v, a = self.predict(t, q_hat, v_hat)
        gaps = model.bounded_air_gaps(q)
        if mode == MEAN_VALUE:
            I, D, _ = self.subsample_currents(q, v, a, beta_hat, gaps)
            requested = self._mean_weights @ I                                          # (11)
            D_phi = float(self._mean_weights @ D)
        else:                                                   # quasi-continuous: tau_0 = 0 only
            I, D, _ = self.subsample_currents(q[:1], v[:1], a[:1], beta_hat, gaps[:1])
            requested = I[0]
            D_phi = float(D[0])
        i_max = self.settings.i_max
        saturated = bool(requested.max() > i_max)
        currents = np.minimum(requested, i_max) if saturated else requested
        if self.settings.nu_reading == NU_LAW:   # (30), reading (b): the accelerations (6) the law used
            a_law = self._mean_weights @ a[:, :5] if mode == MEAN_VALUE else a[0, :5]
            nu = a_law - (beta_hat if self.settings.beta_feedback else 0.0)
        else:  # (30): mean accelerations of the applied constant currents at the predicted positions
            forces = model.pair_forces(model.coil_forces(currents, gaps))
            nu = self._mean_weights @ model.bearing_accelerations(q[:, 0], forces)
        both_on = int(np.count_nonzero(np.minimum(I[:, 0::2], I[:, 1::2])))
        return LawResult(currents, D_phi, nu, requested, saturated, r[0], both_on)

    # ------------------------------------------------------------------ estimates
    def _estimate(self) -> tuple[Array, Array, Array]:
        xx, xp, xc = self.obs_x.x, self.obs_p.x, self.obs_chi.x
        q = np.array([xx[0].real, xp[0].real, xp[0].imag, xc[0].real, xc[0].imag, self._phi_hat])
        v = np.array([xx[1].real, xp[1].real, xp[1].imag, xc[1].real, xc[1].imag, self._omega_hat])
        beta = np.array([xx[2].real, xp[2].real, xp[2].imag, xc[2].real, xc[2].imag])
        return q, v, beta

    def _output(self, t: float, q: Array, v: Array, beta: Array, r: Array, requested: Array,
                saturated: bool) -> ControllerOutput:
        return ControllerOutput(t=t, coil=self._U.copy(), D_phi=self._D, ref=r,
                                q_hat=q[:5], v_hat=v[:5], beta_hat=beta, nu=self._nu.copy(),
                                saturated=saturated, requested=requested)

    def _apply(self, t: float) -> ControllerOutput:
        q, v, beta = self._estimate()
        law = self.control(t, q, v, beta)
        if not self.enabled:
            # levitation off: no currents; the observer is driven by gravity alone
            law = law._replace(coil=np.zeros(N_COILS), D_phi=0.0, saturated=False, both_on=0,
                               nu=self.model.bearing_accelerations(q[0], np.zeros(5)))
        return self._commit(t, law, (q, v, beta))

    def _commit(self, t: float, law: LawResult,
                estimate: tuple[Array, Array, Array] | None = None) -> ControllerOutput:
        """Make ``law`` the pending input and count saturation and both-coils-on events."""
        if law.saturated:
            self.n_saturated += 1
        self.n_both_on += law.both_on
        self._U, self._D, self._nu = law.coil, law.D_phi, law.nu
        q, v, beta = estimate if estimate is not None else self._estimate()
        return self._output(t, q, v, beta, law.ref, law.requested, law.saturated)

    def initialize(self, t0: float = 0.0) -> ControllerOutput:
        """Initial estimate = reference at ``t0`` (at rest, no disturbance); returns ``U_0``."""
        r, rd, _ = self.reference.evaluate(t0)
        self.obs_x.reset(r[0], rd[0])
        self.obs_p.reset(complex(r[1], r[2]), complex(rd[1], rd[2]))
        self.obs_chi.reset(complex(r[3], r[4]), complex(rd[3], rd[4]))
        self._phi_hat, self._omega_hat = float(r[5]), float(rd[5])
        self._first_sample = True
        self.n_saturated = 0
        self.n_both_on = 0
        self.n_missing = 0
        return self._apply(t0)

    def _observe(self, t_k: float, y: Measurement, nu: Array) -> None:
        """Observer step (section 5.3) from the samples at ``t_k`` and the mean accelerations
        ``nu`` of the input applied on ``[t_k, t_{k+1})``; spin predicted with the torque.

        A non-finite sample (a failed sensor) removes the correction of the subsystems that
        need it: ``X`` needs ``X``; ``p`` and ``chi`` need all four radial sensors (4).  Those
        subsystems are then predicted with the model alone (``Phi x + b_d nu``); a missing
        ``omega``/``phi`` is replaced by its prediction.  :attr:`missing` names the signals.
        """
        Ta = self.settings.Ta
        radial = (y.Y_mv, y.Y_mh, y.Z_mv, y.Z_mh)
        if math.isfinite(y.X + y.Y_mv + y.Y_mh + y.Z_mv + y.Z_mh + y.omega + y.phi):
            x_ok = r_ok = w_ok = True          # a finite sum: every sample finite (the usual case)
            self.missing = ()
        else:
            x_ok = math.isfinite(y.X)
            r_ok = all(math.isfinite(v) for v in radial)
            w_ok = math.isfinite(y.omega) and math.isfinite(y.phi)
            self.missing = tuple(n for n, v in zip(("X", "Y_mv", "Y_mh", "Z_mv", "Z_mh", "omega", "phi"),
                                                   (y.X, *radial, y.omega, y.phi)) if not math.isfinite(v))
        if self.missing:
            self.n_missing += 1
        omega = y.omega if w_ok else self._omega_hat
        if r_ok:
            Y, Z, psi, theta = self.model.coordinates_from_sensors(*radial)
            p_meas, chi_meas = complex(Y, Z), complex(psi, theta)
        if self._first_sample and x_ok and r_ok:
            # start the observer from the first measured positions
            self.obs_x.x[0] = complex(y.X)
            self.obs_p.x[0] = p_meas
            self.obs_chi.x[0] = chi_meas
            self._first_sample = False
        if x_ok:
            self.obs_x.update(complex(y.X), complex(nu[0]))
        else:
            self.obs_x.x = self.obs_x.predict(complex(nu[0]))
        if r_ok:
            self.obs_p.update(p_meas, complex(nu[1], nu[2]))
            self.obs_chi.update(chi_meas, complex(nu[3], nu[4]), omega=omega)
        else:
            self.obs_p.x = self.obs_p.predict(complex(nu[1], nu[2]))
            self.obs_chi.set_omega(omega)
            self.obs_chi.x = self.obs_chi.predict(complex(nu[3], nu[4]))
        # spin: measured angle and rate, predicted with the applied torque
        alpha = self._D / self.model.params.Theta1
        phi0 = y.phi if w_ok else self._phi_hat
        self._phi_hat = phi0 + omega * Ta + 0.5 * alpha * Ta * Ta
        self._omega_hat = omega + alpha * Ta

    def step(self, t_k: float, y: Measurement) -> ControllerOutput:
        """Sample at ``t_k``, predict the state at ``t_{k+1}``, compute ``U_{k+1}``.

        Returns
        -------
        ControllerOutput
            ``U_{k+1}`` and the estimates for ``t_{k+1}``, to be shown from ``t_{k+1}`` on.
        """
        if (self.compiled and self.enabled and not self._first_sample
                and math.isfinite(y.X + y.Y_mv + y.Y_mh + y.Z_mv + y.Z_mh + y.omega + y.phi)):
            return self._current_sample_compiled(t_k, y)
        self._observe(t_k, y, self._nu)
        return self._apply(t_k + self.settings.Ta)

    def _current_sample_compiled(self, t_k: float, y: Measurement) -> ControllerOutput:
        """:meth:`step` in one call of :func:`~maglev_control.kernels.current_sample`: every
        sample finite, not the first sample, levitation on (the usual case)."""
        st, ref = self.settings, self.reference
        self.obs_chi.set_omega(y.omega)
        out = np.empty(CS_SIZE)
        p = self.model.params
        D_phi, saturated, both_on, status, self._phi_hat, self._omega_hat = current_sample(
            np.array((y.X, y.Y_mv, y.Y_mh, y.Z_mv, y.Z_mh, y.omega, y.phi)), self._nu,
            self.obs_x.packed, self.obs_p.packed, self.obs_chi.packed, self._D, t_k + st.Ta, st.Ta,
            p.l_mv, p.l_mh, self.taus, ref.initial, ref._move_table, ref._ellipse_table, self._E3,
            st.beta_feedback, self.discretization != MEAN_VALUE, self._mean_weights, st.i_max,
            self._floor_gaps, self._floor_min, self._geo, self._consts, out, st.nu_reading == NU_LAW)
        self.missing = ()
        if status != LAW_OK:
            raise AirGapClosedError("non-finite predicted position")
        law = LawResult(out[CS_CURRENTS:CS_CURRENTS + N_COILS], D_phi, out[CS_NU:CS_NU + 5],
                        out[CS_REQUESTED:CS_REQUESTED + N_COILS], saturated, out[CS_R0:CS_R0 + 6],
                        both_on)
        return self._commit(t_k + st.Ta, law, (out[CS_Q_HAT:CS_Q_HAT + 6], out[CS_V_HAT:CS_V_HAT + 6],
                                               out[CS_BETA:CS_BETA + 5]))
