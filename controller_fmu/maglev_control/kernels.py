"""Compiled kernel of the discrete current law (paper eqs. 5-8, 10-12, 30) for one period.

:meth:`DiscreteFlatnessController.control` calls :func:`discrete_law` (and a usual sample,
observers included, is one call of :func:`current_sample`); the numpy composition
of :meth:`~DiscreteFlatnessController.predict` and
:meth:`~DiscreteFlatnessController.subsample_currents` is the reference it is tested against
(``compiled=False`` selects it).  The model equations come from
:mod:`maglev_shaft.kernels`; only the law itself is written here.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from maglev_shaft._jit import njit
from maglev_shaft.kernels import (CONST_THETA1, ROW_K, ROW_R, bearing_accelerations_into, bounded_air_gaps_rows, currents_for_pair_forces_into,
                                  flux_of_coil_forces_into, flux_transition_grid, smooth_split,
                                  pair_forces_for_accelerations_into, pair_forces_from_currents_into,
                                  pair_forces_from_flux_into, sensor_coordinates)

from .observer import observer_correct
from .trajectory import ellipse_terms, polynomial_p_clipped

__all__ = ["CS_BETA", "CS_CURRENTS", "CS_NU", "CS_Q_HAT", "CS_R0", "CS_REQUESTED", "CS_SIZE", "CS_V_HAT",
           "LAW_OK", "LAW_NONFINITE", "law_nu_into", "VS_BETA", "VS_NU", "VS_Q_HAT", "VS_R0", "VS_REQUESTED",
           "VS_SIZE", "VS_V", "VS_V_HAT", "VS_WANTED", "discrete_law", "mean_flux_accelerations",
           "mean_flux_accelerations_into", "current_sample", "predict_grid", "reference_grid", "voltage_law_end",
           "voltage_law_first", "voltage_measure", "voltage_sample"]

_poly = njit(polynomial_p_clipped)
_ellipse = njit(ellipse_terms)
_obs_correct = njit(observer_correct)
_coordinates = njit(sensor_coordinates)

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

LAW_OK = 0
#: a predicted position is not finite (``ShaftModel.bounded_air_gaps`` raises)
LAW_NONFINITE = 1


@njit
def _shifted(taus: Array, t: float) -> Array:
    """``t + taus``, written as a loop: numba names the function of a numpy array expression
    after its memory address, which would make the shipped cache differ from build to build
    (:mod:`orchestrator.jitcache`)."""
    out = np.empty(taus.size)
    for i in range(taus.size):
        out[i] = t + taus[i]
    return out


@njit
def predict_grid(E3: Array, r: Array, rd: Array, rdd: Array, q_hat: Array, v_hat: Array
                 ) -> tuple[Array, Array, Array]:
    """Predicted positions, rates and auxiliary accelerations on the sub-samples
    (``DiscreteFlatnessController.predict``): the error ``e = q_hat - r(t)`` propagated by
    (12), ``q = r + e``, ``v = r' + e'``, ``a = r'' + e''`` = (6)."""
    n = r.shape[0]
    q = np.empty((n, 6))
    v = np.empty((n, 6))
    a = np.empty((n, 6))
    for j in range(6):
        e = q_hat[j] - r[0, j]
        ed = v_hat[j] - rd[0, j]
        for i in range(n):
            q[i, j] = r[i, j] + (E3[i, 0, 0] * e + E3[i, 0, 1] * ed)
            v[i, j] = rd[i, j] + (E3[i, 1, 0] * e + E3[i, 1, 1] * ed)
            a[i, j] = rdd[i, j] + (E3[i, 2, 0] * e + E3[i, 2, 1] * ed)
    return q, v, a


@njit
def law_nu_into(a: Array, weights: Array, quasi: bool, beta: Array, use_beta: bool, nu: Array) -> None:
    """Reading (b) of the observer input (30), ``nu_reading = 1``: the law's own auxiliary
    accelerations (6) ``a(t + tau_i)`` (rows of ``a``, before ``beta`` is subtracted) averaged
    with ``weights`` over the sub-samples the law uses (``quasi``: ``a(t)`` alone), less
    ``beta`` when it is fed back: the accelerations the law asks the magnets for, ignoring
    clipping and the force law at the predicted positions."""
    for j in range(5):
        s = a[0, j]
        if not quasi:
            s = 0.0
            for i in range(a.shape[0]):
                s += weights[i] * a[i, j]
        nu[j] = s - beta[j] if use_beta else s


@njit
def discrete_law(t: float, taus: Array, ref_initial: Array, ref_moves: Array, ref_ellipse: Array,
                 E3: Array, q_hat: Array, v_hat: Array,
                 beta: Array, use_beta: bool, quasi: bool, weights: Array, i_max: float,
                 floor_gaps: Array, floor_min: float, geo: Array, consts: Array,
                 requested: Array, currents: Array, nu: Array, r0: Array, nu_law: bool
                 ) -> tuple[float, bool, int, int]:
    """Constant coil currents of one period by the mean-value (10)-(12) or quasi-continuous law.

    Parameters
    ----------
    t : float
        Start of the period.
    taus : array, shape (n,)
        Sub-sample offsets ``tau_i``.
    ref_initial, ref_moves, ref_ellipse : arrays
        The reference trajectory's tables (``Reference``; evaluated by :func:`reference_grid`
        at ``t + tau_i``).
    E3 : array, shape (n, 3, 2)
        ``exp(A_e tau_i)`` of the error dynamics (7), (12) and the row ``(-k0, -k1)`` of it
        (``e'' = -k0 e - k1 e'``).
    q_hat, v_hat : array, shape (6,)
        Estimated state at ``t``.
    beta : array, shape (5,)
        Disturbance estimate, subtracted from the auxiliary accelerations (6) if ``use_beta``.
    quasi : bool
        Quasi-continuous: the law at ``tau_0 = 0`` only.
    weights : array, shape (n,)
        Weights of the mean (11) and of (30).
    i_max : float
        Current limit [A].
    floor_gaps : array, shape (10,)
        ``floor * sigma`` of ``ShaftModel.bounded_air_gaps``.
    floor_min : float
        ``floor * min(sigma)``: below it the gaps are bounded.
    geo, consts : arrays
        From :func:`maglev_shaft.kernels.pack_model`.
    requested, currents : array, shape (10,)
        Out: mean (11) or quasi-continuous currents, before and after clipping at ``i_max``.
    nu : array, shape (5,)
        Out: the observer input (30): mean accelerations of the clipped currents at the
        predicted positions, or with ``nu_law`` those the law demands (:func:`law_nu_into`).
    r0 : array, shape (6,)
        Out: the reference at ``t``.
    nu_law : bool
        Reading of (30): the law's own accelerations (``nu_reading = 1``).

    Returns
    -------
    D_phi : float
        Motor torque [N m].
    saturated : bool
    both_on : int
        Sub-samples x pairs with both coils on (0 by construction of (8)).
    status : int
        :data:`LAW_OK` or :data:`LAW_NONFINITE` (the other results are then meaningless).
    """
    r, rd, rdd = reference_grid(_shifted(taus, t), ref_initial, ref_moves, ref_ellipse)
    n = r.shape[0]
    for j in range(6):
        r0[j] = r[0, j]
    q, v, a = predict_grid(E3, r, rd, rdd, q_hat, v_hat)
    # air gaps at the predicted positions, bounded as ShaftModel.bounded_air_gaps
    gaps = np.empty((n, 10))
    if not bounded_air_gaps_rows(q, floor_gaps, floor_min, geo, gaps):
        return 0.0, False, 0, LAW_NONFINITE
    if nu_law:
        law_nu_into(a, weights, quasi, beta, use_beta, nu)
    # (5) and (8) at the sub-samples used, their mean (11)
    m = 1 if quasi else n
    requested[:] = 0.0
    D_phi = 0.0
    both_on = 0
    F = np.empty(5)
    I = np.empty(10)
    for i in range(m):
        if use_beta:
            for j in range(5):
                a[i, j] -= beta[j]
        D = pair_forces_for_accelerations_into(a[i], q[i, 0], v[i, 5], v[i, 3], v[i, 4], geo, consts, F)
        currents_for_pair_forces_into(F, gaps[i], geo, I)
        w = 1.0 if quasi else weights[i]
        for c in range(10):
            requested[c] += w * I[c]
        D_phi += w * D
        for j in range(5):
            if min(I[2 * j], I[2 * j + 1]) != 0.0:
                both_on += 1
    saturated = False
    for c in range(10):
        if requested[c] > i_max:
            saturated = True
    for c in range(10):
        currents[c] = min(requested[c], i_max) if saturated else requested[c]
    if nu_law:
        return D_phi, saturated, both_on, LAW_OK
    # (30): mean accelerations of the applied currents at the predicted positions, force law (2)
    nu[:] = 0.0
    acc = np.empty(5)
    for i in range(n):
        pair_forces_from_currents_into(currents, gaps[i], geo, F)
        bearing_accelerations_into(F, q[i, 0], geo, acc)
        for j in range(5):
            nu[j] += weights[i] * acc[j]
    return D_phi, saturated, both_on, LAW_OK


@njit
def reference_grid(t: Array, initial: Array, moves: Array, ellipse: Array
                   ) -> tuple[Array, Array, Array]:
    """Reference (9) and its derivatives at the times ``t`` (``Reference.evaluate``).

    ``moves`` has rows ``(axis, start, duration, from, to)`` sorted by axis and start;
    ``ellipse`` is ``(on, t_star, r_y, r_z, Omega, start, omega0, phi0)``.
    """
    n = t.size
    r = np.empty((n, 6))
    rd = np.zeros((n, 6))
    rdd = np.zeros((n, 6))
    for i in range(n):
        ti = t[i]
        for a in range(6):
            r[i, a] = initial[a]
        for m in range(moves.shape[0]):
            a = int(moves[m, 0])
            start, dur, frm, to = moves[m, 1], moves[m, 2], moves[m, 3], moves[m, 4]
            if ti >= start + dur:
                r[i, a] = to
            elif ti > start:
                p, dp, ddp = _poly((ti - start) / dur)
                delta = to - frm
                r[i, a] = frm + delta * p
                rd[i, a] += delta * dp / dur
                rdd[i, a] += delta * ddp / (dur * dur)
        if ellipse[0] != 0.0:
            t_star, ry, rz, Om, start = ellipse[1], ellipse[2], ellipse[3], ellipse[4], ellipse[5]
            p, dp, ddp = _poly(min(max((ti - start) / t_star, 0.0), 1.0))
            y, yd, ydd, z, zd, zdd = _ellipse(p, dp / t_star, ddp / (t_star * t_star),
                                              math.cos(Om * ti), math.sin(Om * ti), ry, rz, Om)
            r[i, 1] += y
            rd[i, 1] += yd
            rdd[i, 1] += ydd
            r[i, 2] += z
            rd[i, 2] += zd
            rdd[i, 2] += zdd
        r[i, 5] = ellipse[6] * ti + ellipse[7]
        rd[i, 5] = ellipse[6]
    return r, rd, rdd


@njit
def mean_flux_accelerations_into(psi_grid: Array, q_grid: Array, weights: Array, geo: Array,
                                 nu: Array) -> None:
    """Mean accelerations (30) of the flux linkages ``psi_grid`` (n x 10) at the positions
    ``q_grid`` (n x 6) into ``nu``: forces ``Psi^2/(4k)`` (2), (32), accelerations (1), weighted
    mean."""
    nu[:] = 0.0
    F = np.empty(5)
    acc = np.empty(5)
    for i in range(psi_grid.shape[0]):
        pair_forces_from_flux_into(psi_grid[i], geo, F)
        bearing_accelerations_into(F, q_grid[i, 0], geo, acc)
        for j in range(5):
            nu[j] += weights[i] * acc[j]


@njit
def mean_flux_accelerations(psi_grid: Array, q_grid: Array, weights: Array, geo: Array) -> Array:
    """:func:`mean_flux_accelerations_into`, returning ``nu``."""
    nu = np.empty(5)
    mean_flux_accelerations_into(psi_grid, q_grid, weights, geo, nu)
    return nu


@njit
def _voltage_for_end_state(q_end: Array, F_end: Array, A: Array, B: Array, q_grid: Array,
                           psi_next: Array, f0: Array, u_max: float, weights: Array,
                           floor_gaps: Array, floor_min: float, geo: Array,
                           wanted: Array, V: Array, requested: Array, nu: Array) -> bool:
    """Section 6, steps 3-4: wanted flux (smooth allocation, (2), (32)) for the pair forces at
    the end position, the constant voltage reaching it over the flux map ``A``, ``B`` (33),
    its clipped value and the mean accelerations (30) it produces
    (``VoltageFlatnessController._wanted_flux`` and ``_solve_voltage``); results written into
    ``wanted, V, requested, nu``, returns whether the end position was finite."""
    n = A.shape[0]
    gaps = np.empty((1, 10))
    ok = bounded_air_gaps_rows(q_end.reshape((1, 6)), floor_gaps, floor_min, geo, gaps)
    cf = np.empty((1, 10))
    smooth_split(F_end.reshape((1, 5)), f0, cf)
    psi_w = np.empty(10)
    flux_of_coil_forces_into(cf[0], gaps[0], geo, wanted, psi_w)
    for c in range(10):
        requested[c] = (psi_w[c] - A[n - 1, c] * psi_next[c]) / B[n - 1, c]      # (35)
        V[c] = min(max(requested[c], -u_max), u_max)
    psi_grid = np.empty((n, 10))
    for i in range(n):
        for c in range(10):
            psi_grid[i, c] = A[i, c] * psi_next[c] + B[i, c] * V[c]
    mean_flux_accelerations_into(psi_grid, q_grid, weights, geo, nu)
    return ok


@njit
def voltage_law_first(t: float, ref_initial: Array, ref_moves: Array, ref_ellipse: Array,
                      E3: Array, q_hat: Array, v_hat: Array,
                      beta: Array, use_beta: bool, h: float, taus: Array, paper_flux: bool,
                      psi_next: Array, f0: Array, u_max: float, weights: Array, floor_gaps: Array,
                      floor_min: float, geo: Array, consts: Array,
                      q: Array, A: Array, B: Array, wanted: Array, V: Array, requested: Array,
                      nu: Array, r_end: Array, r0: Array, nu_of_law: Array) -> tuple[bool, float]:
    """First pass of the voltage law (``VoltageFlatnessController._voltage_law``).

    The reference (9) at ``t + tau_i`` (:func:`reference_grid`), the prediction (12)/(6) on
    the sub-samples, the pair forces (5) at the period's end, the flux map (33) over the
    predicted gaps (``paper_flux``: ``B = tau``, eq. 34) and :func:`_voltage_for_end_state`.

    Writes the predicted positions ``q`` (n x 6), the flux map ``A, B`` (n x 10), ``wanted,
    V, requested, nu``, the reference, its rate and acceleration at ``t + Ta`` (``r_end``,
    3 x 6), the reference at ``t`` (``r0``) and the law's own mean accelerations
    (:func:`law_nu_into`, reading (b) of (30)) into ``nu_of_law``; returns
    ``(ok, mean torque D_phi)``.
    """
    r, rd, rdd = reference_grid(_shifted(taus, t), ref_initial, ref_moves, ref_ellipse)
    n = r.shape[0]
    qq, v, a = predict_grid(E3, r, rd, rdd, q_hat, v_hat)
    q[:, :] = qq
    for j in range(6):
        r0[j] = r[0, j]
        r_end[0, j] = r[n - 1, j]
        r_end[1, j] = rd[n - 1, j]
        r_end[2, j] = rdd[n - 1, j]
    D_sum = 0.0
    for i in range(n):
        D_sum += consts[CONST_THETA1] * a[i, 5]                     # Theta1 alpha_phi, (5)
    law_nu_into(a, weights, False, beta, use_beta, nu_of_law)
    if use_beta:
        for j in range(5):
            a[n - 1, j] -= beta[j]
    F_end = np.empty(5)
    pair_forces_for_accelerations_into(a[n - 1], q[n - 1, 0], v[n - 1, 5], v[n - 1, 3], v[n - 1, 4],
                                       geo, consts, F_end)
    gaps = np.empty((n, 10))
    ok = bounded_air_gaps_rows(q, floor_gaps, floor_min, geo, gaps)
    rho = np.empty((n, 10))
    for i in range(n):
        for c in range(10):
            rho[i, c] = geo[ROW_R, c] * gaps[i, c] / (2.0 * geo[ROW_K, c])      # R (sigma - s)/(2k), (33)
    flux_transition_grid(rho, h, A, B)
    if paper_flux:
        for i in range(n):
            for c in range(10):
                B[i, c] = taus[i]
    ok2 = _voltage_for_end_state(q[n - 1], F_end, A, B, q, psi_next, f0, u_max, weights, floor_gaps,
                                 floor_min, geo, wanted, V, requested, nu)
    return ok and ok2, D_sum / n


@njit
def voltage_law_end(q2: Array, v2: Array, r_end: Array, k0: float, k1: float,
                    beta: Array, use_beta: bool, A: Array, B: Array, q_grid: Array, psi_next: Array,
                    f0: Array, u_max: float, weights: Array, floor_gaps: Array, floor_min: float,
                    geo: Array, consts: Array, wanted: Array, V: Array, requested: Array,
                    nu: Array) -> bool:
    """Second pass (``end_state = 0``): the law (6) at the period's end from the model-predicted
    state ``q2, v2`` and the reference ``r_end`` there, the pair forces (5) and
    :func:`_voltage_for_end_state` (results into ``wanted, V, requested, nu``)."""
    a2 = np.empty(6)
    for j in range(6):
        a2[j] = r_end[2, j] - k1 * (v2[j] - r_end[1, j]) - k0 * (q2[j] - r_end[0, j])
    if use_beta:
        for j in range(5):
            a2[j] -= beta[j]
    F2 = np.empty(5)
    pair_forces_for_accelerations_into(a2, q2[0], v2[5], v2[3], v2[4], geo, consts, F2)
    return _voltage_for_end_state(q2, F2, A, B, q_grid, psi_next, f0, u_max, weights, floor_gaps,
                                  floor_min, geo, wanted, V, requested, nu)


@njit
def voltage_measure(currents: Array, q_meas: Array, A: Array, B: Array, U: Array, psi_next: Array,
                    q_grid: Array, weights: Array, floor_gaps: Array, floor_min: float, geo: Array,
                    nu: Array) -> bool:
    """Section 6, steps 1-2 (``VoltageFlatnessController.step``): flux linkages (32) from the
    measured currents (a non-finite one keeps its prediction), the flux over the period (33)
    under the applied voltage ``U`` and its mean accelerations (30) into ``nu``.  ``psi_next``
    becomes the flux at the period's end.  Returns whether the measured position was finite."""
    n = A.shape[0]
    gaps = np.empty((1, 10))
    ok = bounded_air_gaps_rows(q_meas.reshape((1, 6)), floor_gaps, floor_min, geo, gaps)
    psi_grid = np.empty((n, 10))
    for c in range(10):
        psi_k = 2.0 * geo[ROW_K, c] * currents[c] / gaps[0, c]
        if not math.isfinite(psi_k):
            psi_k = psi_next[c]
        for i in range(n):
            psi_grid[i, c] = A[i, c] * psi_k + B[i, c] * U[c]
    mean_flux_accelerations_into(psi_grid, q_grid, weights, geo, nu)
    for c in range(10):
        psi_next[c] = psi_grid[n - 1, c]
    return ok


#: layout of the result row of :func:`voltage_sample` (offsets; each block as in LawResult)
VS_V, VS_REQUESTED, VS_WANTED, VS_NU, VS_Q_HAT, VS_V_HAT, VS_BETA, VS_R0, VS_SIZE = (
    0, 10, 20, 30, 35, 41, 47, 52, 58)


@njit
def _correct(o: CArray, y: complex, nu: complex) -> None:
    o[0], o[1], o[2] = _obs_correct(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], o[9], o[10],
                                    o[11], y, nu)


@njit
def _predict(o: CArray, nu: complex) -> tuple[complex, complex, complex]:
    # observer_predict: the step with zero gain
    return _obs_correct(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], 0j, 0j, 0j, o[0], nu)


@njit
def _observe_finite(y: Array, q_meas: Array, nu: Array, obs_x: CArray, obs_p: CArray, obs_chi: CArray,
                    D_applied: float, Ta: float, theta1: float, q_hat: Array, v_hat: Array,
                    beta: Array) -> tuple[float, float]:
    """``DiscreteFlatnessController._observe`` and ``_estimate`` for finite samples: the three
    observer steps of section 5.3 (:func:`~maglev_control.observer.observer_correct`, rows
    :attr:`SubsystemObserver.packed` updated in place) driven by ``nu`` and the measured
    coordinates ``q_meas``, the spin predicted with the applied torque; writes the estimate
    ``q_hat, v_hat, beta`` and returns ``(phi_hat, omega_hat)``."""
    _correct(obs_x, complex(q_meas[0]), complex(nu[0]))
    _correct(obs_p, complex(q_meas[1], q_meas[2]), complex(nu[1], nu[2]))
    _correct(obs_chi, complex(q_meas[3], q_meas[4]), complex(nu[3], nu[4]))
    omega = y[5]
    alpha = D_applied / theta1
    phi_hat = y[6] + omega * Ta + 0.5 * alpha * Ta * Ta
    omega_hat = omega + alpha * Ta
    ox, op, oc = obs_x, obs_p, obs_chi
    q_hat[0], q_hat[1], q_hat[2], q_hat[3], q_hat[4] = ox[0].real, op[0].real, op[0].imag, oc[0].real, oc[0].imag
    v_hat[0], v_hat[1], v_hat[2], v_hat[3], v_hat[4] = ox[1].real, op[1].real, op[1].imag, oc[1].real, oc[1].imag
    beta[0], beta[1], beta[2], beta[3], beta[4] = ox[2].real, op[2].real, op[2].imag, oc[2].real, oc[2].imag
    q_hat[5] = phi_hat
    v_hat[5] = omega_hat
    return phi_hat, omega_hat


@njit
def _measured_coordinates(y: Array, l_mv: float, l_mh: float) -> Array:
    """``(X, Y, Z, psi, theta, 0)`` from ``y = (X, Y_mv, Y_mh, Z_mv, Z_mh, ...)`` by (4)."""
    Yc, Zc, psi, theta = _coordinates(y[1], y[2], y[3], y[4], l_mv, l_mh)
    q = np.empty(6)
    q[0], q[1], q[2], q[3], q[4], q[5] = y[0], Yc, Zc, psi, theta, 0.0
    return q


#: layout of the result row of :func:`current_sample` (offsets)
CS_CURRENTS, CS_REQUESTED, CS_NU, CS_Q_HAT, CS_V_HAT, CS_BETA, CS_R0, CS_SIZE = (
    0, 10, 20, 25, 31, 37, 42, 48)


@njit
def current_sample(y: Array, nu_applied: Array, obs_x: CArray, obs_p: CArray, obs_chi: CArray,
                   D_applied: float, t_next: float, Ta: float, l_mv: float, l_mh: float,
                   taus: Array, ref_initial: Array, ref_moves: Array, ref_ellipse: Array,
                   E3: Array, use_beta: bool, quasi: bool, weights: Array, i_max: float,
                   floor_gaps: Array, floor_min: float, geo: Array, consts: Array, out: Array,
                   nu_law: bool) -> tuple[float, bool, int, int, float, float]:
    """One whole sample of the current controller (``DiscreteFlatnessController.step``) when
    every sample is finite and it is not the first: the coordinates (4), the observer steps
    driven by the mean accelerations ``nu_applied`` of the input applied now
    (:func:`_observe_finite`), then :func:`discrete_law` at ``t_next``.

    ``y`` is ``(X, Y_mv, Y_mh, Z_mv, Z_mh, omega, phi)``; results go to ``out`` (offsets
    ``CS_*``).  Returns ``(D_phi, saturated, both_on, status, phi_hat, omega_hat)``.
    """
    q_meas = _measured_coordinates(y, l_mv, l_mh)
    q_hat = out[CS_Q_HAT:CS_Q_HAT + 6]
    v_hat = out[CS_V_HAT:CS_V_HAT + 6]
    beta = out[CS_BETA:CS_BETA + 5]
    phi_hat, omega_hat = _observe_finite(y, q_meas, nu_applied, obs_x, obs_p, obs_chi, D_applied, Ta,
                                         consts[CONST_THETA1], q_hat, v_hat, beta)
    D_phi, saturated, both_on, status = discrete_law(
        t_next, taus, ref_initial, ref_moves, ref_ellipse, E3, q_hat, v_hat, beta, use_beta, quasi,
        weights, i_max, floor_gaps, floor_min, geo, consts, out[CS_REQUESTED:CS_REQUESTED + 10],
        out[CS_CURRENTS:CS_CURRENTS + 10], out[CS_NU:CS_NU + 5], out[CS_R0:CS_R0 + 6], nu_law)
    return D_phi, saturated, both_on, status, phi_hat, omega_hat


@njit
def voltage_sample(y: Array, currents: Array, obs_x: CArray, obs_p: CArray, obs_chi: CArray,
                   D_applied: float, t_next: float, Ta: float, l_mv: float, l_mh: float,
                   U: Array, psi_next: Array, q_grid: Array, A: Array, B: Array,
                   ref_initial: Array, ref_moves: Array, ref_ellipse: Array, E3: Array,
                   k0: float, k1: float, use_beta: bool, end_by_model: bool, h: float,
                   taus: Array, paper_flux: bool, f0: Array, u_max: float, weights: Array,
                   floor_gaps: Array, floor_min: float, geo: Array, consts: Array, out: Array,
                   nu_law: bool, nu_applied: Array
                   ) -> tuple[int, float, float, float, bool, int]:
    """One whole sample of the voltage controller (``VoltageFlatnessController.step``) when
    every position, rate and angle sample is finite and it is not the first sample.

    In this order: the coordinates (4) of the sensor signals; :func:`voltage_measure` over
    the period of ``U`` (``q_grid, A, B`` in, ``psi_next`` updated); the three observer steps
    of section 5.3 (:func:`~maglev_control.observer.observer_correct`; the rows ``obs_*`` are
    :attr:`SubsystemObserver.packed`, updated in place, the tilt observer's matrices already
    at the measured ``omega``); the spin prediction with the applied torque ``D_applied``;
    :func:`voltage_law_first` at ``t_next`` (``q_grid, A, B`` overwritten with the coming
    period); with ``end_by_model`` the end-state prediction
    (``_end_state_by_model``) and :func:`voltage_law_end`.  With ``nu_law`` (reading (b) of
    (30)) the observer is driven by ``nu_applied``, the law's own mean accelerations for the
    period of ``U``, and the law's ``nu`` written out is that reading again.

    ``y`` is ``(X, Y_mv, Y_mh, Z_mv, Z_mh, omega, phi)``.  The law's vectors and the estimate
    go to ``out`` (offsets ``VS_*``).  Returns ``(status, D_phi, phi_hat, omega_hat,
    saturated, both_on)``, status :data:`LAW_OK` or :data:`LAW_NONFINITE`.
    """
    q_meas = _measured_coordinates(y, l_mv, l_mh)
    nu_m = np.empty(5)
    voltage_measure(currents, q_meas, A, B, U, psi_next, q_grid, weights, floor_gaps, floor_min, geo,
                    nu_m)
    q_hat = out[VS_Q_HAT:VS_Q_HAT + 6]
    v_hat = out[VS_V_HAT:VS_V_HAT + 6]
    beta = out[VS_BETA:VS_BETA + 5]
    phi_hat, omega_hat = _observe_finite(y, q_meas, nu_applied if nu_law else nu_m, obs_x, obs_p,
                                         obs_chi, D_applied, Ta, consts[CONST_THETA1], q_hat, v_hat,
                                         beta)
    alpha = D_applied / consts[CONST_THETA1]
    # the law for the period starting at t_next
    V = out[VS_V:VS_V + 10]
    requested = out[VS_REQUESTED:VS_REQUESTED + 10]
    wanted = out[VS_WANTED:VS_WANTED + 10]
    nu = out[VS_NU:VS_NU + 5]
    r_end = np.empty((3, 6))
    nu_of_law = np.empty(5)
    ok, D_phi = voltage_law_first(t_next, ref_initial, ref_moves, ref_ellipse, E3, q_hat, v_hat, beta,
                                  use_beta, h, taus, paper_flux, psi_next, f0, u_max, weights,
                                  floor_gaps, floor_min, geo, consts, q_grid, A, B, wanted, V,
                                  requested, nu, r_end, out[VS_R0:VS_R0 + 6], nu_of_law)
    if ok and end_by_model:
        # state at t_next + Ta predicted by the observer model under this voltage
        xx = _predict(obs_x, complex(nu[0]))
        xp = _predict(obs_p, complex(nu[1], nu[2]))
        xc = _predict(obs_chi, complex(nu[3], nu[4]))
        q2 = np.empty(6)
        v2 = np.empty(6)
        q2[0], q2[1], q2[2], q2[3], q2[4] = xx[0].real, xp[0].real, xp[0].imag, xc[0].real, xc[0].imag
        q2[5] = phi_hat + omega_hat * Ta + 0.5 * alpha * Ta * Ta
        v2[0], v2[1], v2[2], v2[3], v2[4] = xx[1].real, xp[1].real, xp[1].imag, xc[1].real, xc[1].imag
        v2[5] = omega_hat + alpha * Ta
        ok = voltage_law_end(q2, v2, r_end, k0, k1, beta, use_beta, A, B, q_grid, psi_next, f0, u_max,
                             weights, floor_gaps, floor_min, geo, consts, wanted, V, requested, nu)
    if nu_law:
        nu[:] = nu_of_law
    saturated = False
    both_on = 0
    for c in range(10):
        if abs(requested[c]) > u_max:
            saturated = True
    for j in range(5):
        if min(wanted[2 * j], wanted[2 * j + 1]) > 0.0:
            both_on += 1
    return (LAW_OK if ok else LAW_NONFINITE), D_phi, phi_hat, omega_hat, saturated, both_on
