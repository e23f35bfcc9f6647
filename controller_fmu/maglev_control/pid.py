"""Decentralized PID control around a bias current: a baseline for the comparison, no FMI.

Not in the paper.  Industrial active magnetic bearings run one PID loop per bearing axis
around a bias (premagnetization) current ``i0`` with the force law linearized at the centre
(Schweitzer & Maslen (eds.), *Magnetic Bearings*, Springer 2009, ch. 2 and ch. 8).
:class:`PidController` is that controller on the paper's plant, with the interface of
:class:`~maglev_control.controller.DiscreteFlatnessController` so that the FMU
``ShaftControllerPID`` swaps in for ``ShaftControllerCurrent`` by model name.  The derivations,
the tuning rules, their sources and the measured margins are in docs/design.md section 4.6;
the docstrings here state the contracts.

* Linearization (:func:`linearized_pair`, :func:`operating_current`): per pair
  ``F ~ F0 + k_i (di - di0) + k_s s`` at the centre and the load current ``di0``, force law (2).
* One loop per pair ``x, vy, hy, vz, hz`` on the displacement at that pair's force plane
  (sensors (4) -> coordinates -> gaps (3)).
* Discrete law at ``Ta`` (docs/design.md section 7), per loop with ``e_k = s_j(t_k) - s_j,ref(t_k)``::

      I_k = I_{k-1} + Ta e_k
      D_k = a D_{k-1} + (1 - a) (e_k - e_{k-1})/Ta,  a = exp(-s_d Ta)
      di_{k+1} = di0 [+ di_ff] - (K_P e_k + K_I I_k + K_D D_k)

  applied from ``t_{k+1}`` to ``t_{k+2}`` (one period of computation delay).  ``feedforward``
  adds ``di_ff = (m_j s_ref'' - k_s s_ref)/k_i``; off, P and D act on the measurement (I-PD).
  Currents ``i0 +- di`` clipped to ``[0, i_max]``, conditional integration against windup.
* Tuning (``tuning``): ``robust`` (default) by min-max of the sampled sensitivity per axis with
  the integral rate ``K_I/K_P = omega_i`` (:func:`maglev_control.pid_loop.robust_tuning`);
  ``pole_placement``, the earlier design, a triple pole at ``exp(-s Ta)`` per loop
  (:func:`place_pid`, :func:`design_axis`).  Either way the closed-form sampled sensitivity of
  the loop is :meth:`PidController.sensitivity` and its margins :attr:`PidController.margins`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.polynomial import polynomial as npoly
from numpy.typing import NDArray

from maglev_shaft import N_COILS, N_PAIRS, PAIRS, POSITION_SENSORS, SENSOR_NAMES, ParameterError, ShaftModel, magnetics
from maglev_shaft.arrays import Array, CArray
from maglev_shaft.parameters import param

from . import pid_loop
from .controller import ControllerOutput, ControllerSettings, Measurement
from .trajectory import Reference

__all__ = ["POLE_PLACEMENT", "ROBUST", "AxisDesign", "PidController", "PidSettings", "closed_loop_polynomial",
           "design_axis", "linearized_pair", "operating_current", "place_pid", "sampled_pair", "tilt_poles"]


#: ``tuning``: min-max sensitivity (default) or the earlier pole placement.
ROBUST, POLE_PLACEMENT = 0, 1


@dataclass(frozen=True)
class PidSettings:
    """Settings of the PID that the flatness controller does not have.

    Attributes
    ----------
    i0 : float
        Bias current [A] of every coil (docs/design.md section 4.6: choice of the bias).
    s_d : float
        Pole [rad/s] of the derivative's first-order filter, ``a = exp(-s_d Ta)``
        (``pole_placement`` only; ``robust`` tunes it per loop).
    feedforward : bool
        Add the reference's acceleration through the linearized model.
    tuning : int
        :data:`ROBUST` (0) or :data:`POLE_PLACEMENT` (1).
    omega_i : float
        Integral rate ``K_I/K_P`` [rad/s] of the ``robust`` tuning (its bound on the integral action).
    """

    i0: float = param(0.85, "A", "bias current of every coil: coil currents i0 +- di per pair (PID only)")
    s_d: float = param(5000.0, "rad/s", "pole of the PID's derivative filter, a = exp(-s_d Ta) (tuning = "
                       "pole_placement; the robust tuning chooses it per loop)")
    feedforward: bool = param(True, None, "add the reference's acceleration through the linearized "
                              "force law (off: the plain PID on the tracking error alone)")
    tuning: int = param(ROBUST, None, "tuning of the PID gains: robust (0) = min-max of the sampled "
                        "sensitivity per bearing axis with K_I = omega_i K_P; pole_placement (1) = the earlier "
                        "triple pole at exp(-s Ta), s <= s0 (max|S| 28-43 per radial axis at i0 = 2.25 A, zone D; "
                        "docs/design.md section 4.6)", kind="Enumeration",
                        enumeration=("PidTuning",
                                     (("robust", "min-max sensitivity per bearing axis (ISO 14839-3 zone)"),
                                      ("pole_placement", "triple pole per loop at exp(-s Ta), s <= s0"))))
    omega_i: float = param(10.0, "rad/s", "integral rate K_I/K_P of the robust tuning: the static error decays "
                           "about as exp(-omega_i t)")

    def validate(self, i_max: float) -> None:
        """Raise :class:`~maglev_shaft.ParameterError` for impossible settings."""
        if not (math.isfinite(self.i0) and 0.0 < self.i0 < i_max):
            raise ParameterError(f"PID bias current i0 = {self.i0!r} A must be > 0 and below i_max = {i_max!r} A")
        if not (math.isfinite(self.s_d) and self.s_d > 0.0):
            raise ParameterError(f"PID derivative filter pole s_d = {self.s_d!r} rad/s must be finite and > 0")
        if self.tuning not in (ROBUST, POLE_PLACEMENT):
            raise ParameterError(f"PID tuning = {self.tuning!r} must be 0 (robust) or 1 (pole_placement)")
        if not (math.isfinite(self.omega_i) and self.omega_i >= 0.0):
            raise ParameterError(f"PID integral rate omega_i = {self.omega_i!r} rad/s must be finite and >= 0")


def linearized_pair(k_p: float, k_n: float, sigma_p: float, sigma_n: float, i0: float,
                    di0: float = 0.0) -> tuple[float, float, float]:
    """Force law (2) of a differential pair ``i0 +- di`` linearized at the centre ``s = 0``.

    Parameters
    ----------
    k_p, k_n : float
        Force constants [N m^2/A^2] of the pair's coils ``p`` and ``n``.
    sigma_p, sigma_n : float
        Their nominal gaps [m].
    i0 : float
        Bias current [A].
    di0 : float, optional
        Control current of the operating point [A] (the one that holds the static load).

    Returns
    -------
    F0, k_i, k_s : float
        Pair force at the operating point [N], current gain ``dF/d(di)`` [N/A] and negative
        stiffness ``dF/ds`` [N/m] there (docs/design.md section 4.6).
    """
    ip, i_n = i0 + di0, i0 - di0
    F0 = magnetics.pair_force.py_func(magnetics.coil_force.py_func(k_p, ip, sigma_p),
                                      magnetics.coil_force.py_func(k_n, i_n, sigma_n))
    dp_di, dp_ds = magnetics.coil_force_gradients.py_func(k_p, ip, sigma_p)
    dn_di, dn_ds = magnetics.coil_force_gradients.py_func(k_n, i_n, sigma_n)
    # F = F_p(i0 + di, s) - F_n(i0 - di, -s), the pair at the gaps (3): both terms add
    return F0, dp_di + dn_di, dp_ds + dn_ds


def operating_current(k_p: float, k_n: float, sigma_p: float, sigma_n: float, i0: float,
                      force: float) -> float:
    """Control current ``di0`` at which the pair ``i0 +- di0`` exerts ``force`` at the centre.

    ``alpha (i0 + d)^2 - beta (i0 - d)^2 = force`` with ``alpha = k_p/sigma_p^2``,
    ``beta = k_n/sigma_n^2``; for equal coils ``d = force/(4 alpha i0)`` exactly.
    """
    alpha, beta = k_p / sigma_p ** 2, k_n / sigma_n ** 2
    qa, qb, qc = alpha - beta, 2.0 * i0 * (alpha + beta), (alpha - beta) * i0 * i0 - force
    if abs(qa) < 1e-12 * (alpha + beta):
        return -qc / qb
    return (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)


def sampled_pair(mass: float, k_s: float, k_i: float, Ta: float) -> tuple[Array, Array]:
    """Zero-order-hold sampling of ``mass s'' = k_s s + k_i di`` at ``Ta``.

    Returns
    -------
    B, A : ndarray
        Numerator ``b (z + 1)`` and denominator ``z^2 - 2 cosh(lambda Ta) z + 1`` of
        ``s(z)/di(z)``, coefficients in increasing powers of ``z``; ``lambda = sqrt(k_s/mass)``.
    """
    c = math.cosh(math.sqrt(k_s / mass) * Ta)
    b = k_i * (c - 1.0) / k_s
    return np.array([b, b]), np.array([1.0, -2.0 * c, 1.0])


def _loop_terms(B: Array, A: Array, a: float, Ta: float, integral: bool) -> tuple[Array, list[Array]]:
    """``P = P0 + sum_g K_g P_g`` of :func:`closed_loop_polynomial`: ``P0`` and the ``P_g``."""
    z = np.array([0.0, 1.0])
    za = np.array([-a, 1.0])
    z1 = np.array([-1.0, 1.0])
    if integral:
        P0 = npoly.polymul(npoly.polymul(npoly.polymul(z, z1), za), A)
        terms = [npoly.polymul(z1, za), Ta * npoly.polymul(z, za), (1.0 - a) / Ta * npoly.polymul(z1, z1)]
    else:
        P0 = npoly.polymul(npoly.polymul(z, za), A)
        terms = [za, (1.0 - a) / Ta * z1]
    return P0, [npoly.polymul(B, t) for t in terms]


def closed_loop_polynomial(B: Array, A: Array, a: float, Ta: float, gains: Array,
                           integral: bool = True) -> Array:
    """Characteristic polynomial ``P(z)`` of the sampled, delayed PID loop (docs/design.md section 4.6).

    Parameters
    ----------
    B, A : ndarray
        Sampled pair from :func:`sampled_pair`.
    a : float
        Derivative filter pole ``exp(-s_d Ta)``.
    Ta : float
        Sampling period [s].
    gains : array
        ``(K_P, K_I, K_D)`` [A/m, A/(m s), A s/m], or ``(K_P, K_D)`` without integral action.
    integral : bool

    Returns
    -------
    ndarray
        Coefficients in increasing powers of ``z`` (degree 5, or 4 without integral).
    """
    P0, terms = _loop_terms(B, A, a, Ta, integral)
    P = P0.copy()
    for g, t in zip(gains, terms, strict=True):
        P[:len(t)] += g * t
    return P


def place_pid(B: Array, A: Array, a: float, Ta: float, s: float, integral: bool = True
              ) -> tuple[Array, NDArray[np.inexact[Any]]]:
    """Gains that give the loop a triple (double without integral) pole at ``exp(-s Ta)``.

    Returns
    -------
    gains, poles : ndarray
        ``(K_P, K_I, K_D)`` or ``(K_P, K_D)``, and all roots of :func:`closed_loop_polynomial`.
    """
    zc = math.exp(-s * Ta)
    P0, terms = _loop_terms(B, A, a, Ta, integral)
    n = len(terms)
    rows = np.array([[npoly.polyval(zc, npoly.polyder(t, d)) if d else npoly.polyval(zc, t) for t in terms]
                     for d in range(n)])
    rhs = -np.array([npoly.polyval(zc, npoly.polyder(P0, d)) if d else npoly.polyval(zc, P0) for d in range(n)])
    gains = np.asarray(np.linalg.solve(rows, rhs), dtype=np.float64)
    return gains, npoly.polyroots(closed_loop_polynomial(B, A, a, Ta, gains, integral))


def _placed_ok(poles: NDArray[np.inexact[Any]], s: float, Ta: float, n_placed: int) -> bool:
    """The roots other than the ``n_placed`` nearest ``exp(-s Ta)`` are no slower than it."""
    zc = math.exp(-s * Ta)
    rest = sorted(poles, key=lambda p: abs(p - zc))[n_placed:]
    return bool(np.all(np.isfinite(poles))) and all(abs(p) <= zc * (1.0 + 1e-9) for p in rest)


@dataclass(frozen=True)
class AxisDesign:
    """Linearization and tuning of one pair's loop."""

    pair: str
    mass: float              #: mass the loop carries [kg]
    F0: float                #: pair force at the operating point (centre, di = di0) [N]
    k_i: float               #: current gain [N/A]
    k_s: float               #: negative stiffness [N/m]
    s: float                 #: placed rate [rad/s] (s0 or less); robust: the loop's crossover 2 pi f_c
    gains: Array             #: (K_P, K_I, K_D) [A/m, A/(m s), A s/m]
    a: float                 #: derivative filter pole
    #: closed-loop poles (z-plane) of the single loop (pole_placement) or of the whole loop (robust)
    poles: NDArray[np.inexact[Any]] = field(repr=False)


def design_axis(pair: str, mass: float, F0: float, k_i: float, k_s: float, Ta: float, s_d: float,
                s0: float, integral: bool = True) -> AxisDesign:
    """Tune one loop by :func:`place_pid` at ``s0``, or at the largest rate below ``s0`` that
    the delayed loop allows (bisection to 0.1 rad/s).

    Raises
    ------
    ParameterError
        If no rate down to 1 rad/s can be placed (bias current far too high for ``Ta``).
    """
    B, A = sampled_pair(mass, k_s, k_i, Ta)
    a = math.exp(-s_d * Ta)
    n_placed = 3 if integral else 2

    def ok(s: float) -> bool:
        return _placed_ok(place_pid(B, A, a, Ta, s, integral)[1], s, Ta, n_placed)

    s = s0
    if not ok(s0):
        lo, hi = 1.0, s0
        if not ok(lo):
            raise ParameterError(
                f"PID loop {pair}: no stable pole placement with one period of delay at Ta = {Ta!r} s "
                f"(negative stiffness {k_s:.4g} N/m, unstable pole {math.sqrt(k_s / mass):.0f} rad/s): "
                "lower the bias current i0 or the sampling period Ta")
        while hi - lo > 0.1:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        s = lo
    gains, poles = place_pid(B, A, a, Ta, s, integral)
    full = np.array([gains[0], gains[1], gains[2]]) if integral else np.array([gains[0], 0.0, gains[1]])
    return AxisDesign(pair, mass, F0, k_i, k_s, s, full, a, poles)


def tilt_poles(design: AxisDesign, mass_factor: float, Ta: float) -> Array:
    """Poles of a tilting mode: the loop of ``design`` acting on ``design.mass / mass_factor``
    (``mass_factor = m l_fv l_fh/Theta2``, docs/design.md section 4.6)."""
    B, A = sampled_pair(design.mass / mass_factor, design.k_s, design.k_i, Ta)
    integral = design.gains[1] != 0.0
    g = design.gains if integral else design.gains[[0, 2]]
    return npoly.polyroots(closed_loop_polynomial(B, A, design.a, Ta, g, integral))


class PidController:
    """Decentralized PID controller around a bias current for the current-controlled shaft.

    Parameters
    ----------
    model : ShaftModel
        The controller's model (linearization, geometry, static load).
    reference : Reference
    settings : ControllerSettings
        The common settings: ``Ta``, ``s0`` (rate to place), ``i_max``, ``beta_feedback``
        (integral action on/off); ``n_sub``, ``s_obs`` and ``discretization`` are not used.
    pid : PidSettings
    """

    def __init__(self, model: ShaftModel, reference: Reference, settings: ControllerSettings,
                 pid: PidSettings) -> None:
        settings.validate()
        pid.validate(settings.i_max)
        self.model = model
        self.reference = reference
        self.settings = settings
        self.pid = pid
        self.discretization = settings.discretization     # accepted for the common interface
        self.harmonic = 0                                 # likewise: no synchronous estimation
        self.enabled = True
        Ta = settings.Ta
        p = model.params
        # mass each pair carries: pair forces (5) for a unit acceleration along its axis
        unit = np.zeros((N_PAIRS, 6))
        for j, q in enumerate((0, 1, 1, 2, 2)):
            unit[j, q] = 1.0
        F_unit, _ = model.pair_forces_for_accelerations(unit, 0.0, 0.0, 0.0, 0.0)
        F_rest, _ = model.pair_forces_for_accelerations(np.zeros(6), 0.0, 0.0, 0.0, 0.0)
        masses = np.diag(F_unit - F_rest)
        k, sigma = model.k, model.sigma
        di0 = np.empty(N_PAIRS)
        lin = []
        for j in range(N_PAIRS):
            coils = (k[2 * j], k[2 * j + 1], sigma[2 * j], sigma[2 * j + 1], pid.i0)
            di0[j] = operating_current(*coils, float(F_rest[j]))
            lin.append(linearized_pair(*coils, di0[j]))
        F0s, k_is, k_ss = (np.array(c) for c in zip(*lin, strict=True))
        # the whole shaft linearized and sampled (closed-form sensitivity, robust tuning)
        A, B, C = pid_loop.linearized_shaft(model, pid.i0, di0)
        Ad, Bd = pid_loop.sampled_shaft(A, B, Ta)
        #: the sampled shaft (Ad, Bd, C) of maglev_control.pid_loop at standstill
        self._sampled: tuple[Array, Array, Array] = (Ad, Bd, C)
        #: fastest unstable pole of the linearized shaft [rad/s] (translation or tilt)
        self.unstable_pole = pid_loop.unstable_pole(A)
        #: warnings of the design for the FMU's log (bias not robustly holdable, no stable tuning)
        self.warnings: list[str] = []
        self.designs: list[AxisDesign] = []
        if pid.tuning == POLE_PLACEMENT:
            for j, pair in enumerate(PAIRS):
                self.designs.append(design_axis(pair, float(masses[j]), float(F0s[j]), float(k_is[j]),
                                                float(k_ss[j]), Ta, pid.s_d, settings.s0, settings.beta_feedback))
            a_all = np.array([x.a for x in self.designs])
            g_all = np.array([x.gains for x in self.designs])
        else:
            g_all, s_d, peaks = pid_loop.robust_tuning(Ad, Bd, C, k_ss, k_is, masses, Ta, pid.omega_i)
            if not settings.beta_feedback:
                g_all[:, 1] = 0.0
            a_all = np.exp(-s_d * Ta)
            if not np.all(np.isfinite(peaks)):
                bad = ", ".join(pr for pr, pk in zip(PAIRS, peaks, strict=True) if not math.isfinite(pk))
                self.warnings.append(f"no stabilizing robust tuning found for {bad} at i0 = {pid.i0:g} A, "
                                     f"Ta = {Ta:g} s: the loop is unstable; lower the bias current i0")
        self._gains_all, self._a_all = g_all, a_all
        #: margins per loop from the closed-form sampled sensitivity at standstill
        self.margins = self.loop_margins()
        poles = np.linalg.eigvals(pid_loop.closed_loop_matrix(*self._sampled, g_all, a_all, Ta))
        if pid.tuning != POLE_PLACEMENT:
            for j, pair in enumerate(PAIRS):
                fc = self.margins[j].f_cross
                rate = 2.0 * math.pi * fc if math.isfinite(fc) else settings.s0
                self.designs.append(AxisDesign(pair, float(masses[j]), float(F0s[j]), float(k_is[j]),
                                               float(k_ss[j]), rate, g_all[j], float(a_all[j]), poles))
        limit = pid_loop.delay_limit(Ta)
        if self.unstable_pole > limit:
            self.warnings.append(
                f"bias i0 = {pid.i0:g} A cannot be held robustly at Ta = {Ta:g} s: unstable pole "
                f"{self.unstable_pole:.0f} rad/s above 1/(3 Ta) = {limit:.0f} rad/s (docs/design.md section 4.6)")
        if max(float(np.max(np.abs(poles))), 0.0) >= 1.0 and pid.tuning == POLE_PLACEMENT:
            self.warnings.append("the pole-placement tuning leaves the coupled loop unstable")
        worst = max(self.margins, key=lambda m: m.peak)
        if worst.zone in ("C", "D"):
            self.warnings.append(f"max|S| = {worst.peak:.3g} on {worst.pair} (ISO 14839-3 zone {worst.zone}, "
                                 "closed form at standstill)")
        d = self.designs
        self._gains = g_all                                      # (5, 3)
        self._a = a_all
        self._k_i = k_is
        self._k_s = k_ss
        self._mass = masses
        self._di_static = di0
        #: set-point weight of the P and D terms: 1 with feedforward, 0 without (I-PD form)
        self._w = 1.0 if pid.feedforward else 0.0
        #: rate of the spin speed law [rad/s]
        self.s_spin = d[0].s
        #: force planes <- coordinates (X, Y, Z, psi, theta): the p-coil rows of (3)
        self._S5 = np.ascontiguousarray(model.S[0::2, :5])
        self._S5_inv = np.linalg.inv(self._S5)
        self.tilt_mass_factor = p.m * p.l_fv * p.l_fh / p.Theta2
        self.n_saturated = 0
        self.n_both_on = 0
        self.n_missing = 0
        self.missing: tuple[str, ...] = ()
        #: excitation forces [N] on the pairs (x, vy, hy, vz, hz) of the sensitivity measurement
        #: (docs/design.md section 11), added to the control current as ``exc/k_i`` (the pair's
        #: linearized current gain) from the next sample on; zero: off
        self.excitation = np.zeros(N_PAIRS)
        self._reset_state()

    def sensitivity(self, f: Array, omega: float = 0.0) -> CArray:
        """Closed-form sampled sensitivity ``S = (I + z^-1 C(z) P(z))^-1`` of the loop at the
        frequencies ``f`` [Hz] (:func:`maglev_control.pid_loop.sensitivity`): the whole shaft
        linearized at the operating point (at spin ``omega`` [rad/s]), zero-order hold at ``Ta``,
        one period of delay, this controller's gains.  ``S[:, j, j]`` is loop ``j``'s (PAIRS order)
        with an injection into its control current; shape (len(f), 5, 5)."""
        Ta = self.settings.Ta
        z = np.exp(2j * np.pi * np.asarray(f, dtype=float) * Ta)
        if omega == 0.0:
            Ad, Bd, C = self._sampled
        else:
            A, B, C = pid_loop.linearized_shaft(self.model, self.pid.i0, self._di_static, omega)
            Ad, Bd = pid_loop.sampled_shaft(A, B, Ta)
        P = pid_loop.plant_response(Ad, Bd, C, z)
        return pid_loop.sensitivity(P, self._gains_all, self._a_all, Ta, z)

    def loop_margins(self, omega: float = 0.0, n: int = 1000) -> list[pid_loop.AxisMargin]:
        """Peak ``|S_jj|``, its frequency, ISO 14839-3 zone and phase margin per loop from
        :meth:`sensitivity` on ``n`` frequencies from 1 Hz to Nyquist."""
        f = pid_loop.frequency_grid(self.settings.Ta, n=n)
        return pid_loop.loop_margins(self.sensitivity(f, omega), f)

    @property
    def placed_rates(self) -> dict[str, float]:
        """Rate [rad/s] placed per pair (``s0`` where possible)."""
        return {x.pair: x.s for x in self.designs}

    def _reset_state(self) -> None:
        self._I = np.zeros(N_PAIRS)
        self._D = np.zeros(N_PAIRS)
        self._e_prev = np.zeros(N_PAIRS)
        self._first_sample = True
        self._U = np.zeros(N_COILS)
        self._D_phi = 0.0
        self._nu = np.zeros(5)
        self._q = np.zeros(5)
        self._v = np.zeros(5)
        self._F_ctl = np.zeros(N_PAIRS)      # k_i di of the law, before the excitation
        self._exc = np.zeros(N_PAIRS)        # the excitation added to it

    # ------------------------------------------------------------------ law
    def _feedforward(self, r: Array, rdd: Array) -> Array:
        """``di0`` plus, with ``feedforward``, ``(m_j s_ref'' - k_s s_ref)/k_i`` for the reference
        ``r`` and its acceleration ``rdd`` (shape (6,), at the middle of the period)."""
        if not self.pid.feedforward:
            return self._di_static
        return self._di_static + (self._mass * (self._S5 @ rdd[:5]) - self._k_s * (self._S5 @ r[:5])) / self._k_i

    def currents(self, di: Array) -> tuple[Array, Array, bool]:
        """Coil currents ``i0 +- di`` per pair: requested, applied (clipped to ``[0, i_max]``),
        and whether a current exceeded ``i_max``."""
        i0 = self.pid.i0
        requested = np.empty(N_COILS)
        requested[0::2] = i0 + di
        requested[1::2] = i0 - di
        applied = np.clip(requested, 0.0, self.settings.i_max)
        return requested, applied, bool(requested.max() > self.settings.i_max)

    def _output(self, t: float, r: Array, requested: Array, saturated: bool) -> ControllerOutput:
        return ControllerOutput(t=t, coil=self._U.copy(), D_phi=self._D_phi, ref=r, q_hat=self._q.copy(),
                                v_hat=self._v.copy(), beta_hat=self._beta(), nu=self._nu.copy(),
                                saturated=saturated, requested=requested, F_ctl=self._F_ctl.copy(),
                                exc=self._exc.copy())

    def _beta(self) -> Array:
        """Constant disturbance acceleration that the integrators cancel: minus the accelerations
        of the integral parts' forces ``-k_i K_I I_j`` (the analogue of the observers' ``beta``)."""
        F_int = -self._k_i * self._gains[:, 1] * self._I
        return -(self.model.bearing_accelerations(float(self._q[0]), F_int) - self.model.gravity)

    def _commit(self, t_next: float, r_next: Array, di: Array, D_phi: float) -> ControllerOutput:
        requested, applied, saturated = self.currents(di)
        self.n_saturated += saturated
        self.n_both_on += int(np.count_nonzero((applied[0::2] > 0.0) & (applied[1::2] > 0.0)))
        self._U, self._D_phi = applied, D_phi
        q6 = np.append(self._q, 0.0)
        forces = self.model.pair_forces(self.model.coil_forces(applied, self.model.bounded_air_gaps(q6)))
        self._nu = self.model.bearing_accelerations(float(self._q[0]), forces)
        return self._output(t_next, r_next, requested, saturated)

    def initialize(self, t0: float = 0.0) -> ControllerOutput:
        """Reset; ``U_0`` is the bias with the static load (and feedforward) fed forward."""
        self._reset_state()
        r, rd, rdd = self.reference.evaluate(np.array([t0, t0 + 0.5 * self.settings.Ta]))
        self._q, self._v = r[0, :5].copy(), rd[0, :5].copy()
        self.n_saturated = self.n_both_on = self.n_missing = 0
        self.missing = ()
        if not self.enabled:
            return self._commit_off(t0, r[0])
        return self._commit(t0, r[0], self._feedforward(r[1], rdd[1]), 0.0)

    def _commit_off(self, t_next: float, r_next: Array) -> ControllerOutput:
        self._U, self._D_phi = np.zeros(N_COILS), 0.0
        self._nu = self.model.bearing_accelerations(float(self._q[0]), np.zeros(5))
        return self._output(t_next, r_next, np.zeros(N_COILS), False)

    def step(self, t_k: float, y: Measurement) -> ControllerOutput:
        """Sample at ``t_k``, compute ``U_{k+1}`` (shown from ``t_{k+1}`` on).

        A non-finite position sample (a failed sensor) holds the previous input and freezes the
        loops; a non-finite ``omega``/``phi`` holds the torque.  :attr:`missing` names them.
        """
        st = self.settings
        Ta = st.Ta
        t_next = t_k + Ta
        values = y.signals()
        self.missing = tuple(n for n, v in zip(SENSOR_NAMES, values, strict=True) if not math.isfinite(v))
        if self.missing:
            self.n_missing += 1
        positions_ok = all(math.isfinite(v) for v in values[:len(POSITION_SENSORS)])
        spin_ok = math.isfinite(y.omega)
        # reference at the sample, at the start and at the middle of the coming period
        r, rd, rdd = self.reference.evaluate(np.array([t_k, t_next, t_next + 0.5 * Ta]))
        if positions_ok:
            Y, Z, psi, theta = self.model.coordinates_from_sensors(y.Y_mv, y.Y_mh, y.Z_mv, y.Z_mh)
            self._q = np.array([y.X, Y, Z, psi, theta])
        if not self.enabled:
            if positions_ok:
                self._e_prev = self._S5 @ (self._q - self._w * r[0, :5])
            return self._commit_off(t_next, r[1])
        if not positions_ok:
            return self._output(t_next, r[1], self._U.copy(), False)     # hold the previous input
        y_planes = self._S5 @ self._q                            # displacements at the force planes (3)
        r_planes = self._S5 @ r[0, :5]
        e = y_planes - r_planes                                  # the integral acts on the error
        e_pd = y_planes - self._w * r_planes                     # P and D: set-point weight w
        if self._first_sample:
            self._e_prev = e_pd
            self._first_sample = False
        g = self._gains
        self._D = self._a * self._D + (1.0 - self._a) * (e_pd - self._e_prev) / Ta
        self._e_prev = e_pd
        I_new = self._I + Ta * e
        base = self._feedforward(r[2], rdd[2])
        fb_pd = g[:, 0] * e_pd + g[:, 2] * self._D
        di = base - (fb_pd + g[:, 1] * I_new)
        # anti-windup: no integration where the current is at its limit and it would push further
        over = (np.abs(di) > st.i_max - self.pid.i0) & (-g[:, 1] * e * di > 0.0)
        I_new = np.where(over, self._I, I_new)
        di = base - (fb_pd + g[:, 1] * I_new)
        self._I = I_new
        self._v = self._S5_inv @ self._D + self._w * rd[0, :5]
        if spin_ok:
            D_phi = self.model.params.Theta1 * (float(rdd[1, 5]) + self.s_spin * (float(rd[1, 5]) - y.omega))
        else:
            D_phi = self._D_phi
        # the summing point of the sensitivity measurement: after the law, in force units k_i di
        self._F_ctl = self._k_i * di
        self._exc = np.array(self.excitation, dtype=float)
        if self._exc.any():
            di = di + self._exc / self._k_i
        return self._commit(t_next, r[1], di, D_phi)
