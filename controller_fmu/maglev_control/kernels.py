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
from maglev_shaft.kernels import (air_gaps_into, bearing_accelerations_into, currents_for_pair_forces_into,
                                  pair_forces_for_accelerations_into, pair_forces_from_currents_into,
                                  pair_forces_from_flux_into)

from .trajectory import ellipse_terms, polynomial_p_clipped

__all__ = ["LAW_OK", "LAW_NONFINITE", "discrete_law", "mean_flux_accelerations", "reference_grid"]

_poly = njit(polynomial_p_clipped)
_ellipse = njit(ellipse_terms)

Array = NDArray[np.float64]

LAW_OK = 0
#: a predicted position is not finite (``ShaftModel.bounded_air_gaps`` raises)
LAW_NONFINITE = 1


@njit
def discrete_law(E3: Array, r: Array, rd: Array, rdd: Array, q_hat: Array, v_hat: Array,
                 beta: Array, use_beta: bool, quasi: bool, weights: Array, i_max: float,
                 floor_gaps: Array, floor_min: float, geo: Array, consts: Array
                 ) -> tuple[Array, Array, float, Array, bool, int, int]:
    """Constant coil currents of one period by the mean-value (10)-(12) or quasi-continuous law.

    Parameters
    ----------
    E3 : array, shape (n, 3, 2)
        ``exp(A_e tau_i)`` of the error dynamics (7), (12) and the row ``(-k0, -k1)`` of it
        (``e'' = -k0 e - k1 e'``).
    r, rd, rdd : array, shape (n, 6)
        Reference and derivatives at ``t + tau_i``.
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
    """
    n = r.shape[0]
    q = np.empty((n, 6))
    v = np.empty((n, 6))
    a = np.empty((n, 6))
    e = np.empty(6)
    ed = np.empty(6)
    for j in range(6):
        e[j] = q_hat[j] - r[0, j]
        ed[j] = v_hat[j] - rd[0, j]
    # (12): error at tau_i, positions q = r + e, rates, accelerations a = r'' + e'' (6)
    for i in range(n):
        for j in range(6):
            q[i, j] = r[i, j] + (E3[i, 0, 0] * e[j] + E3[i, 0, 1] * ed[j])
            v[i, j] = rd[i, j] + (E3[i, 1, 0] * e[j] + E3[i, 1, 1] * ed[j])
            a[i, j] = rdd[i, j] + (E3[i, 2, 0] * e[j] + E3[i, 2, 1] * ed[j])
    # air gaps at the predicted positions, bounded as ShaftModel.bounded_air_gaps
    gaps = np.empty((n, 10))
    gmin = np.inf
    for i in range(n):
        air_gaps_into(q[i], geo, gaps[i])
        for c in range(10):
            g = gaps[i, c]
            if not g >= gmin:       # also catches NaN
                gmin = g
    if not gmin > floor_min:
        for i in range(n):
            for c in range(10):
                if not math.isfinite(gaps[i, c]):
                    return (np.zeros(10), np.zeros(10), 0.0, np.zeros(5), False, 0, LAW_NONFINITE)
        for i in range(n):
            for c in range(10):
                gaps[i, c] = max(gaps[i, c], floor_gaps[c])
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
    return requested, currents, D_phi, nu, saturated, both_on, LAW_OK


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
