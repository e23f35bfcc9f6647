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

A sample is one call of :func:`maglev_control.current_law.current_sample` (observers, first
sample, failed sensors, levitation off, the law), compiled or, with ``MAGLEV_JIT=0``, run as
Python; this module packs its arrays and unpacks the results.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from maglev_shaft import N_COILS, SENSOR_NAMES, ParameterError, ShaftModel
from maglev_shaft.arrays import Array
from maglev_shaft.model import GAP_FLOOR
from maglev_shaft.parameters import check_bounds, param
from maglev_shaft.status import OK, raise_for_status

from .current_law import current_law, current_sample
from .estimation import LAW, OUT, SAMPLES, STATE, SUB, predict_subsamples
from .harmonic import HARMONIC_FORCE_FREE, HARMONIC_OFF, check_harmonic_mode
from .observer import SubsystemObserver, new_observer_row
from .trajectory import Reference

__all__ = ["ControllerOutput", "ControllerSettings", "DiscreteFlatnessController", "LawResult",
           "MEAN_VALUE", "NU_APPLIED", "NU_LAW", "QUASI_CONTINUOUS", "Measurement"]


MEAN_VALUE = 0
QUASI_CONTINUOUS = 1
#: readings of the observer input nu of (30): the mean accelerations that the applied inputs
#: produce at the predicted positions (the default), or the law's own accelerations (6)
NU_APPLIED = 0
NU_LAW = 1

#: largest number of sub-samples ``n_sub``: a sample costs about 3 us per sub-sample (current
#: law; 20 ms at 10000 on this machine) and the controller holds a few arrays of that length
#: (docs/design.md section 6)
N_SUB_MAX = 10000

#: the sampled signals of a :class:`Measurement` in the order of :data:`maglev_shaft.SENSOR_NAMES`
#: (that of the flags ``STATE["missing"]``)
_signals_of = operator.attrgetter(*SENSOR_NAMES)
_START, _ENABLED, _QUASI, _N_SAT, _N_BOTH, _N_MISSING = STATE.offsets(
    "start", "enabled", "quasi", "n_saturated", "n_both_on", "n_missing")
_MISSING = STATE.slice("missing")
(_O_COIL, _O_REQ, _O_NU, _O_Q, _O_V, _O_BETA, _O_R0, _O_WANTED, _O_SYNC, _O_FCTL, _O_SYNC_BACK) = (
    OUT.slice(n) for n in ("coil", "requested", "nu", "q_hat", "v_hat", "beta", "r0", "wanted", "sync", "F_ctl",
                           "sync_back"))
_EXC = STATE.slice("exc")
_O_D, _O_SAT, _O_BOTH = OUT.offsets("D_phi", "saturated", "both_on")


@dataclass(frozen=True)
class ControllerSettings:
    """Tuning of the discrete controller (defaults of docs/design.md section 6); the fields are
    the controller FMUs' parameters of the same names.

    Attributes
    ----------
    Ta : float
        Sampling period [s].
    n_sub : int
        Number ``n`` of sub-samples ``tau_i = i Ta/(n-1)`` of (10), (11), (30).
    discretization : int
        :data:`MEAN_VALUE` (0) or :data:`QUASI_CONTINUOUS` (1).
    nu_reading : int
        Observer input ``nu`` of (30): :data:`NU_APPLIED` (0, default), the mean over the
        sub-samples of the accelerations that the applied (clipped) inputs produce at the
        predicted positions; :data:`NU_LAW` (1), the mean of the law's own auxiliary
        accelerations (6) ``a(t_k + tau_i)`` (quasi-continuous: ``a(t_k)``, the one the law
        uses), less ``beta`` when it is fed back.
    s0 : float
        Double pole ``-s0`` [rad/s] of the error dynamics (7).
    s_obs : float
        Observer poles ``z = exp(-s_obs Ta)`` (triple, per subsystem) [rad/s].
    i_max : float
        Current limit [A].
    beta_feedback : bool
        Feed the disturbance estimates back into the law.
    harmonic : int
        Synchronous disturbance estimation (docs/design.md section 4.7): 0 off, 1 compensation,
        2 force-free rotation (tunable between samples).
    s_harm : float
        Pole ``exp(-s_harm Ta)`` of the synchronous state [rad/s].
    harmonic_omega_min : float
        Spin rate below which the synchronous estimation is inactive [rad/s].
    harmonic_backward : bool
        Two-sided synchronous estimate: the backward whirl ``d_b e^{-j phi}`` besides the forward
        ``d e^{j phi}`` (docs/design.md section 4.7); off: the forward state alone.
    force_mean : bool
        Mean-value discretization of the pair forces instead of the currents (11) (not the
        paper's; docs/design.md section 4.7).
    sync_precomp : int
        Pre-compensation of the mean-value law for rotating demands (docs/design.md section
        4.7; current controller, mean-value mode): 0 off, 1 the fundamental (divided by
        ``G = D_n sinc``), 2 exact at the samples (``kappa_v``, ``kappa_a``).
    """

    Ta: float = param(1.0e-3, "s", "sampling period Ta; the communication step must be Ta/N")
    n_sub: int = param(11, None, "number n of sub-samples tau_i = i Ta/(n-1) of the mean-value "
                       "discretization (10), (11), (30); at most 10000 (memory and work per sample grow with n)",
                       minimum=1, maximum=N_SUB_MAX)
    discretization: int = param(MEAN_VALUE, None, "discretization of the law: mean_value (0) = mean-value "
                                "(10)-(12), quasi_continuous (1) = U_k = u(t_k); tunable", variability="tunable",
                                kind="Enumeration",
                                enumeration=("Discretization",
                                             (("mean_value", "mean-value discretization (10)-(12)"),
                                              ("quasi_continuous", "quasi-continuous: U_k = u(t_k)"))))
    nu_reading: int = param(NU_APPLIED, None, "observer input nu of (30), section 5.3: 0 = mean accelerations "
                            "that the applied (clipped) inputs produce at the predicted positions on the sub-samples, "
                            "1 = mean of the law's own auxiliary accelerations (6) a(t_k + tau_i) (quasi-continuous: "
                            "a(t_k)), less beta when it is fed back", minimum=NU_APPLIED, maximum=NU_LAW)
    s0: float = param(500.0, "rad/s", "double pole -s0 of the tracking error dynamics (7): k0 = s0^2, k1 = 2 s0")
    s_obs: float = param(1250.0, "rad/s", "observer poles z = exp(-s_obs Ta) of the discrete observers (section 5.3)")
    i_max: float = param(8.0, "A", "coil current limit; larger currents are clipped and counted")
    beta_feedback: bool = param(True, None, "feed the estimated constant disturbance accelerations beta "
                                "back (section 5.2)")
    harmonic: int = param(HARMONIC_OFF, None, "tunable: synchronous (unbalance) disturbance estimation with the "
                          "measured phi and omega (docs/design.md section 4.7): 0 = off (the paper's observer), "
                          "1 = compensation (the bearings supply the synchronous force), 2 = force-free rotation "
                          "(the shaft turns about its inertia axis)", variability="tunable", minimum=HARMONIC_OFF,
                          maximum=HARMONIC_FORCE_FREE)
    s_harm: float = param(1250.0, "rad/s", "pole z = exp(-s_harm Ta) of the synchronous state of the extended "
                          "observers (the other three at exp(-s_obs Ta))")
    harmonic_omega_min: float = param(100.0, "rad/s", "spin rate below which the synchronous estimation is "
                                      "inactive (at omega = 0 it is not observable)")
    harmonic_backward: bool = param(False, None, "two-sided synchronous estimate (docs/design.md section 4.7): "
                                    "the observers of p and chi also carry the backward whirl d_b e^{-j phi}, "
                                    "used by both harmonic modes; off = the forward state d e^{j phi} alone")
    sync_precomp: int = param(0, None, "pre-compensation of the mean-value law for rotating demands "
                              "(docs/design.md section 4.7): 0 = off; 1 = sinc^2: the orbit (9) and the compensated "
                              "synchronous disturbance divided by what the held mean delivers of their fundamental, "
                              "G = D_n sinc(omega Ta/2); 2 = exact at the samples: the orbit's acceleration times "
                              "kappa_a and its rate in the law's error times kappa_v (the disturbance as in 1); "
                              "current controller in mean-value mode (the voltage controller accepts and ignores it)",
                              minimum=0, maximum=2)

    force_mean: bool = param(False, None, "mean-value discretization of the pair forces instead of the currents "
                             "(11), not the paper's: the constant currents whose mean force (2) over the predicted "
                             "gaps is the mean of the law's pair forces on the sub-samples (docs/design.md section "
                             "4.7); current controller in mean-value mode")

    lag_amp_tau: float = param(0.0, "s", "known time constant of the amplifiers' current loop (the plant's "
                               "amp_tau) that the mean-value law compensates (docs/design.md section 4.8); 0 = none "
                               "(the paper's ideal current source); current controller")
    lag_amp_V_bus: float = param(0.0, "V", "known bus voltage of the amplifiers (the plant's amp_V_bus): the "
                                 "amplifier model of lag_amp_tau then has the slew limit (V_bus -+ R i)/L "
                                 "(docs/design.md section 4.8); 0 = no limit; current controller")
    lag_eddy_tau: float = param(0.0, "s", "known eddy-current lag of the bearing forces (the plant's eddy_tau) that "
                                "the law compensates and the observer input nu (30) includes (docs/design.md section "
                                "4.8); 0 = none; current controller")
    lag_aaf_cutoff: float = param(0.0, "Hz", "cut-off of the known anti-aliasing filter of the position sensors "
                                  "(the plant's aaf_cutoff): the observers compare the samples with the filter's "
                                  "output predicted from their estimate (docs/design.md section 4.8); 0 = none")
    lag_aaf_order: int = param(1, None, "order of the known anti-aliasing filter: 1 (first-order low pass) or 2 "
                               "(Butterworth), as the plant's aaf_order", minimum=1, maximum=2)

    def validate(self) -> None:
        """Raise :class:`~maglev_shaft.ParameterError` for impossible settings."""
        for name in ("lag_amp_tau", "lag_amp_V_bus", "lag_eddy_tau", "lag_aaf_cutoff"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"controller parameter {name} = {value!r} must be finite and >= 0")
        for name in ("Ta", "s0", "s_obs", "i_max", "s_harm", "harmonic_omega_min"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f"controller parameter {name} = {value!r} must be finite and > 0")
        if self.discretization not in (MEAN_VALUE, QUASI_CONTINUOUS):
            raise ParameterError(
                f"discretization = {self.discretization!r} must be 0 (mean-value) or 1 (quasi-continuous)")
        if self.nu_reading not in (NU_APPLIED, NU_LAW):
            raise ParameterError(
                f"nu_reading = {self.nu_reading!r} must be 0 (applied inputs) or 1 (the law's accelerations)")
        check_harmonic_mode(self.harmonic)
        if self.sync_precomp not in (0, 1, 2):
            raise ParameterError(f"sync_precomp = {self.sync_precomp!r} must be 0 (off), 1 (sinc^2, the fundamental) "
                                 "or 2 (exact at the samples)")
        check_bounds(self)     # n_sub in [1, N_SUB_MAX] (the modes are checked above)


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

    @classmethod
    def of_signals(cls, values: Iterable[float]) -> Measurement:
        """The measurement of the sampled signals ``values``, in the order of
        :data:`maglev_shaft.SENSOR_NAMES` (no currents)."""
        by_name: dict[str, Any] = dict(zip(SENSOR_NAMES, values, strict=True))
        return cls(**by_name)

    def signals(self) -> tuple[float, ...]:
        """The sampled signals in the order of :data:`maglev_shaft.SENSOR_NAMES` (no currents)."""
        return _signals_of(self)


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
    #: rotor-fixed synchronous amplitudes d on (Y, Z, psi, theta) (docs/design.md section 4.7)
    sync_hat: Array = field(default_factory=lambda: np.zeros(4))
    #: pair forces (x, vy, hy, vz, hz) [N] the law demands for the period, before the summing
    #: point of the sensitivity measurement (docs/design.md section 11)
    F_ctl: Array = field(default_factory=lambda: np.zeros(5))
    #: excitation forces [N] added at that summing point for the period (``F_ctl + exc`` is the
    #: demand after it)
    exc: Array = field(default_factory=lambda: np.zeros(5))
    #: rotor-fixed backward amplitudes d_b on (Y, Z, psi, theta) (two-sided estimate)
    sync_back_hat: Array = field(default_factory=lambda: np.zeros(4))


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
    """

    #: the compiled sample of this controller (initialize included)
    #: the compiled sample of the law, called with :meth:`_start_args` and the measurement
    _sample: Callable[..., int] = staticmethod(current_sample)

    def __init__(self, model: ShaftModel, reference: Reference, settings: ControllerSettings) -> None:
        settings.validate()
        self.model = model
        self.reference = reference
        self.settings = settings
        s0 = settings.s0
        self.k0, self.k1 = s0 * s0, 2.0 * s0
        Ta, n = settings.Ta, int(settings.n_sub)
        self.taus = np.array([0.0]) if n == 1 else np.arange(n) * (Ta / (n - 1))
        E = np.array([error_transition(s0, tau) for tau in self.taus])   # (12), computed once
        # third row: e'' = -k0 e - k1 e' of the error dynamics (7)
        E3 = np.concatenate((E, -(self.k0 * E[:, :1] + self.k1 * E[:, 1:2])), axis=1)
        #: the sub-sample table (layout maglev_control.estimation.SUB)
        self.sub = np.zeros((len(self.taus), SUB.size))
        self.sub[:, SUB.at("tau")] = self.taus
        self.sub[:, SUB.at("weight")] = 1.0 / len(self.taus)
        self.sub[:, SUB.slice("E")] = E3.reshape(len(self.taus), 6)
        #: settings and reference (layout maglev_control.estimation.LAW, then the reference)
        self.law = np.concatenate((LAW.pack(self._law_settings()), reference.packed))
        #: the packed model the law reads (maglev_shaft.layout.MODEL)
        self.packed = model.packed
        #: state between samples (layout maglev_control.estimation.STATE)
        self.state = np.zeros(STATE.size)
        self.state[STATE.at("enabled")] = 1.0
        self.discretization = settings.discretization
        self.harmonic = settings.harmonic
        #: the observers of X, p = Y + jZ and chi = psi + j theta (rows of OBSERVER)
        z = math.exp(-settings.s_obs * Ta)
        poles = (z, z, z)
        p = model.params
        zh = math.exp(-settings.s_harm * Ta)     # fourth pole of the extended p and chi (section 4.7)
        self.obs = np.array([new_observer_row(Ta, poles, ratio, zh) for ratio in (0.0, 0.0, p.Theta1 / p.Theta2)])
        self._out = np.zeros(OUT.size)
        self._missing: tuple[str, ...] = ()

    def _law_settings(self) -> dict[str, ArrayLike]:
        st = self.settings
        return {"Ta": st.Ta, "k0": self.k0, "k1": self.k1, "i_max": st.i_max,
                "beta_feedback": 1.0 if st.beta_feedback else 0.0, "floor": GAP_FLOOR,
                "nu_law": 1.0 if st.nu_reading == NU_LAW else 0.0, "omega_min": st.harmonic_omega_min,
                "sync_sides": 2.0 if st.harmonic_backward else 1.0, "precomp": float(int(st.sync_precomp)),
                "force_mean": 1.0 if st.force_mean else 0.0, "amp_tau": st.lag_amp_tau, "eddy_tau": st.lag_eddy_tau,
                "amp_V_bus": st.lag_amp_V_bus,
                "aaf_w": 2.0 * math.pi * st.lag_aaf_cutoff, "aaf_order": float(int(st.lag_aaf_order))}

    # ------------------------------------------------------------------ state as attributes
    @property
    def obs_x(self) -> SubsystemObserver:
        """The observer of ``X`` (a view of ``obs[0]``)."""
        return SubsystemObserver.view(self.obs[0])

    @property
    def obs_p(self) -> SubsystemObserver:
        """The observer of ``p = Y + jZ`` (a view of ``obs[1]``)."""
        return SubsystemObserver.view(self.obs[1])

    @property
    def obs_chi(self) -> SubsystemObserver:
        """The observer of ``chi = psi + j theta`` (a view of ``obs[2]``)."""
        return SubsystemObserver.view(self.obs[2])

    @property
    def enabled(self) -> bool:
        """Levitation on; when False the coil inputs are zero (the observer keeps running)."""
        return bool(self.state[_ENABLED])

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self.state[_ENABLED] = 1.0 if value else 0.0

    @property
    def discretization(self) -> int:
        """:data:`MEAN_VALUE` or :data:`QUASI_CONTINUOUS` (tunable between samples)."""
        return QUASI_CONTINUOUS if self.state[_QUASI] else MEAN_VALUE

    @discretization.setter
    def discretization(self, value: int) -> None:
        self.state[_QUASI] = 0.0 if int(value) == MEAN_VALUE else 1.0

    @property
    def harmonic(self) -> int:
        """Synchronous estimation (docs/design.md section 4.7): 0 off, 1 compensation, 2
        force-free rotation; tunable between samples.  Between 1 and 2 the estimate is kept; 0
        drops it at the next sample."""
        return int(self.state[STATE.at("harmonic")])

    @harmonic.setter
    def harmonic(self, value: int) -> None:
        check_harmonic_mode(int(value))
        self.state[STATE.at("harmonic")] = float(int(value))

    @property
    def excitation(self) -> Array:
        """Excitation forces [N] on the pairs ``(x, vy, hy, vz, hz)`` added after the law, before
        the allocation (8), from the next sample on (docs/design.md section 11; zero: off)."""
        return self.state[_EXC].copy()

    @excitation.setter
    def excitation(self, value: ArrayLike) -> None:
        self.state[_EXC] = np.asarray(value, dtype=float)

    @property
    def n_saturated(self) -> int:
        """Samples so far at which a coil input was clipped."""
        return int(self.state[_N_SAT])

    @property
    def n_both_on(self) -> int:
        """Sub-samples so far at which the law wanted both coils of a pair on."""
        return int(self.state[_N_BOTH])

    @property
    def n_missing(self) -> int:
        """Samples so far with a non-finite (failed) measurement."""
        return int(self.state[_N_MISSING])

    @property
    def missing(self) -> tuple[str, ...]:
        """Names of the signals that were not finite at the last sample."""
        return self._missing

    # ------------------------------------------------------------------ array views of the law
    def predict(self, t: float, q_hat: Array, v_hat: Array) -> tuple[Array, Array, Array, Array]:
        """Reference and predicted state on the sub-samples ``t + tau_i`` of the coming period
        (:func:`~maglev_control.estimation.predict_subsamples`).

        Returns
        -------
        r, q, v, a : ndarray, shape (n, 6)
        """
        n = len(self.taus)
        q, v, a = (np.empty((n, 6)) for _ in range(3))
        refs = np.empty((4, 6))
        predict_subsamples(self.law, self.sub, float(t), np.asarray(q_hat, float), np.asarray(v_hat, float),
                           q, v, a, refs)
        r = self.reference.evaluate(t + self.taus)[0]
        return r, q, v, a

    def subsample_currents(self, q: Array, v: Array, a: Array, beta_hat: Array,
                           gaps: Array | None = None) -> tuple[Array, Array, Array]:
        """Currents (8) and torques (5) of the continuous law at each sub-sample.

        Returns
        -------
        currents : ndarray, shape (m, 10)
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
        """Constant input for the period starting at ``t`` from the state estimate at ``t``
        (:func:`~maglev_control.current_law.current_law`).

        Raises
        ------
        AirGapClosedError
            For a non-finite predicted position.
        """
        mode = self.discretization if discretization is None else discretization
        out = np.zeros(OUT.size)
        status = current_law(self.packed, self.law, self.sub, self.state, self.obs, np.asarray(q_hat, float),
                             np.asarray(v_hat, float),
                             np.asarray(beta_hat, float), float(t), mode != MEAN_VALUE, out)
        raise_for_status(status)
        return self._law_result(out)

    @staticmethod
    def _law_result(out: Array) -> LawResult:
        return LawResult(out[_O_COIL], float(out[_O_D]), out[_O_NU], out[_O_REQ], bool(out[_O_SAT]), out[_O_R0],
                         int(out[_O_BOTH]))

    # ------------------------------------------------------------------ samples
    def _output(self, t: float, out: Array) -> ControllerOutput:
        """The results of a sample as views of its own ``out`` buffer."""
        return ControllerOutput(t, out[_O_COIL], float(out[_O_D]), out[_O_R0], out[_O_Q][:5], out[_O_V][:5],
                                out[_O_BETA], out[_O_NU], bool(out[_O_SAT]), out[_O_REQ], out[_O_SYNC],
                                out[_O_FCTL], self.state[_EXC].copy(), out[_O_SYNC_BACK])

    def _start_args(self) -> tuple[object, ...]:
        return (self.packed, self.law, self.sub, self.state, self.obs)

    def initialize(self, t0: float = 0.0) -> ControllerOutput:
        """Initial estimate = reference at ``t0`` (at rest, no disturbance); returns ``U_0``."""
        out = self.prepare_initialization()
        raise_for_status(self._sample(*self._start_args(), np.zeros(SAMPLES.size), float(t0), out))
        return self._output(t0, out)

    def prepare_initialization(self) -> Array:
        """What :meth:`initialize` sets before its sample: no failed sensor, the flag of the
        initial sample in the state, a new result buffer (returned)."""
        self._missing = ()
        self.state[_START] = 1.0
        out = self._out = np.zeros(OUT.size)
        return out

    def _pack_measurement(self, y: Measurement) -> Array:
        return np.array(y.signals())

    def step(self, t_k: float, y: Measurement) -> ControllerOutput:
        """Sample at ``t_k``, predict the state at ``t_{k+1}``, compute ``U_{k+1}``.

        Returns
        -------
        ControllerOutput
            ``U_{k+1}`` and the estimates for ``t_{k+1}``, to be shown from ``t_{k+1}`` on.

        Raises
        ------
        AirGapClosedError
            For a non-finite predicted position.
        """
        out = self._out = np.empty(OUT.size)          # the output's arrays are views of it
        n_missing = self.state[_N_MISSING]
        status = self._sample(*self._start_args(), self._pack_measurement(y), float(t_k), out)
        if status != OK:
            raise_for_status(status)
        # a sample with a failed signal counts in n_missing
        if self.state[_N_MISSING] != n_missing or self._missing:
            self.note_missing()
        return self._output(t_k + self.settings.Ta, out)

    def note_missing(self) -> None:
        """Read :attr:`missing` from the flags of the last sample (``state[missing]``)."""
        flags = self.state[_MISSING].tolist()
        self._missing = tuple(n for n, f in zip(SENSOR_NAMES, flags, strict=True) if f)
