"""Compiled kernel of the discrete current law (paper eqs. 5-8, 10-12, 30) for one period.

:meth:`DiscreteFlatnessController.control` calls :func:`discrete_law`; the numpy composition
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
                                  pair_forces_from_flux_into)

from .trajectory import ellipse_terms, polynomial_p_clipped

__all__ = ["LAW_OK", "LAW_NONFINITE", "discrete_law", "mean_flux_accelerations", "predict_grid",
           "reference_grid", "voltage_law_end", "voltage_law_first", "voltage_measure"]

_poly = njit(polynomial_p_clipped)
_ellipse = njit(ellipse_terms)

Array = NDArray[np.float64]

LAW_OK = 0
#: a predicted position is not finite (``ShaftModel.bounded_air_gaps`` raises)
LAW_NONFINITE = 1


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
def discrete_law(t: float, taus: Array, ref_initial: Array, ref_moves: Array, ref_ellipse: Array,
                 E3: Array, q_hat: Array, v_hat: Array,
                 beta: Array, use_beta: bool, quasi: bool, weights: Array, i_max: float,
                 floor_gaps: Array, floor_min: float, geo: Array, consts: Array
                 ) -> tuple[Array, Array, float, Array, bool, int, int, Array]:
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

    Returns
    -------
    requested, currents : ndarray, shape (10,)
        Mean (11) or quasi-continuous currents, before and after clipping at ``i_max``.
    D_phi : float
        Motor torque [N m].
    nu : ndarray, shape (5,)
        Mean accelerations (30) of the clipped currents at the predicted positions.
    saturated : bool
    both_on : int
        Sub-samples x pairs with both coils on (0 by construction of (8)).
    status : int
        :data:`LAW_OK` or :data:`LAW_NONFINITE` (the other results are then meaningless).
    r0 : ndarray, shape (6,)
        The reference at ``t``.
    """
    r, rd, rdd = reference_grid(t + taus, ref_initial, ref_moves, ref_ellipse)
    n = r.shape[0]
    q, v, a = predict_grid(E3, r, rd, rdd, q_hat, v_hat)
    # air gaps at the predicted positions, bounded as ShaftModel.bounded_air_gaps
    gaps = np.empty((n, 10))
    if not bounded_air_gaps_rows(q, floor_gaps, floor_min, geo, gaps):
        return (np.zeros(10), np.zeros(10), 0.0, np.zeros(5), False, 0, LAW_NONFINITE, r[0].copy())
    # (5) and (8) at the sub-samples used, their mean (11)
    m = 1 if quasi else n
    requested = np.zeros(10)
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
    currents = requested.copy()
    if saturated:
        for c in range(10):
            currents[c] = min(requested[c], i_max)
    # (30): mean accelerations of the applied currents at the predicted positions, force law (2)
    nu = np.zeros(5)
    acc = np.empty(5)
    for i in range(n):
        pair_forces_from_currents_into(currents, gaps[i], geo, F)
        bearing_accelerations_into(F, q[i, 0], geo, acc)
        for j in range(5):
            nu[j] += weights[i] * acc[j]
    return requested, currents, D_phi, nu, saturated, both_on, LAW_OK, r[0].copy()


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
def mean_flux_accelerations(psi_grid: Array, q_grid: Array, weights: Array, geo: Array) -> Array:
    """Mean accelerations (30) of the flux linkages ``psi_grid`` (n x 10) at the positions
    ``q_grid`` (n x 6): forces ``Psi^2/(4k)`` (2), (32), accelerations (1), weighted mean."""
    nu = np.zeros(5)
    F = np.empty(5)
    acc = np.empty(5)
    for i in range(psi_grid.shape[0]):
        pair_forces_from_flux_into(psi_grid[i], geo, F)
        bearing_accelerations_into(F, q_grid[i, 0], geo, acc)
        for j in range(5):
            nu[j] += weights[i] * acc[j]
    return nu


@njit
def _voltage_for_end_state(q_end: Array, F_end: Array, A: Array, B: Array, q_grid: Array,
                           psi_next: Array, f0: Array, u_max: float, weights: Array,
                           floor_gaps: Array, floor_min: float, geo: Array
                           ) -> tuple[Array, Array, Array, Array, bool]:
    """Section 6, steps 3-4: wanted flux (smooth allocation, (2), (32)) for the pair forces at
    the end position, the constant voltage reaching it over the flux map ``A``, ``B`` (33),
    its clipped value and the mean accelerations (30) it produces
    (``VoltageFlatnessController._wanted_flux`` and ``_solve_voltage``)."""
    n = A.shape[0]
    gaps = np.empty((1, 10))
    ok = bounded_air_gaps_rows(q_end.reshape((1, 6)), floor_gaps, floor_min, geo, gaps)
    cf = np.empty((1, 10))
    smooth_split(F_end.reshape((1, 5)), f0, cf)
    wanted = np.empty(10)
    psi_w = np.empty(10)
    flux_of_coil_forces_into(cf[0], gaps[0], geo, wanted, psi_w)
    requested = np.empty(10)
    V = np.empty(10)
    for c in range(10):
        requested[c] = (psi_w[c] - A[n - 1, c] * psi_next[c]) / B[n - 1, c]      # (35)
        V[c] = min(max(requested[c], -u_max), u_max)
    psi_grid = np.empty((n, 10))
    for i in range(n):
        for c in range(10):
            psi_grid[i, c] = A[i, c] * psi_next[c] + B[i, c] * V[c]
    return wanted, V, requested, mean_flux_accelerations(psi_grid, q_grid, weights, geo), ok


@njit
def voltage_law_first(t: float, ref_initial: Array, ref_moves: Array, ref_ellipse: Array,
                      E3: Array, q_hat: Array, v_hat: Array,
                      beta: Array, use_beta: bool, h: float, taus: Array, paper_flux: bool,
                      psi_next: Array, f0: Array, u_max: float, weights: Array, floor_gaps: Array,
                      floor_min: float, geo: Array, consts: Array):
    """First pass of the voltage law (``VoltageFlatnessController._voltage_law``).

    The reference (9) at ``t + tau_i`` (:func:`reference_grid`), the prediction (12)/(6) on
    the sub-samples, the pair forces (5) at the period's end, the flux map (33) over the
    predicted gaps (``paper_flux``: ``B = tau``, eq. 34) and :func:`_voltage_for_end_state`.
    Returns ``q_grid, A, B, D_mean, wanted, V, requested, nu, ok, r, rd, rdd``.
    """
    r, rd, rdd = reference_grid(t + taus, ref_initial, ref_moves, ref_ellipse)
    n = r.shape[0]
    q, v, a = predict_grid(E3, r, rd, rdd, q_hat, v_hat)
    D_sum = 0.0
    for i in range(n):
        D_sum += consts[CONST_THETA1] * a[i, 5]                     # Theta1 alpha_phi, (5)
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
    A = np.empty((n, 10))
    B = np.empty((n, 10))
    flux_transition_grid(rho, h, A, B)
    if paper_flux:
        for i in range(n):
            for c in range(10):
                B[i, c] = taus[i]
    wanted, V, requested, nu, ok2 = _voltage_for_end_state(q[n - 1], F_end, A, B, q, psi_next, f0, u_max,
                                                           weights, floor_gaps, floor_min, geo)
    return q, A, B, D_sum / n, wanted, V, requested, nu, ok and ok2, r, rd, rdd


@njit
def voltage_law_end(q2: Array, v2: Array, r2: Array, rd2: Array, rdd2: Array, k0: float, k1: float,
                    beta: Array, use_beta: bool, A: Array, B: Array, q_grid: Array, psi_next: Array,
                    f0: Array, u_max: float, weights: Array, floor_gaps: Array, floor_min: float,
                    geo: Array, consts: Array) -> tuple[Array, Array, Array, Array, bool]:
    """Second pass (``end_state = 0``): the law (6) at the period's end from the model-predicted
    state ``q2, v2``, the pair forces (5) and :func:`_voltage_for_end_state`."""
    a2 = np.empty(6)
    for j in range(6):
        a2[j] = rdd2[j] - k1 * (v2[j] - rd2[j]) - k0 * (q2[j] - r2[j])
    if use_beta:
        for j in range(5):
            a2[j] -= beta[j]
    F2 = np.empty(5)
    pair_forces_for_accelerations_into(a2, q2[0], v2[5], v2[3], v2[4], geo, consts, F2)
    return _voltage_for_end_state(q2, F2, A, B, q_grid, psi_next, f0, u_max, weights, floor_gaps,
                                  floor_min, geo)


@njit
def voltage_measure(currents: Array, q_meas: Array, A: Array, B: Array, U: Array, psi_next: Array,
                    q_grid: Array, weights: Array, floor_gaps: Array, floor_min: float, geo: Array
                    ) -> tuple[Array, Array, bool]:
    """Section 6, steps 1-2 (``VoltageFlatnessController.step``): flux linkages (32) from the
    measured currents (a non-finite one keeps its prediction), the flux over the period (33)
    under the applied voltage ``U`` and its mean accelerations (30).  Returns the flux at the
    period's end, ``nu`` and whether the measured position was finite."""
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
    return psi_grid[n - 1].copy(), mean_flux_accelerations(psi_grid, q_grid, weights, geo), ok
