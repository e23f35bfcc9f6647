"""Magnetics: force law (2), flux linkage (32), flux dynamics (31)/(33) and their solution.

Scalar functions per coil (floats, or numpy arrays when called uncompiled), plus the loops
over the five pairs the plant and the controllers call.  ``k`` [N m^2/A^2], ``gap = sigma - s``
[m], ``R`` [Ohm].
"""
from __future__ import annotations

import math

from ._jit import njit
from .arrays import Array
from .layout import MODEL

__all__ = ["coil_force", "current_from_flux", "flux_decay_rate", "flux_from_current",
           "flux_rate", "flux_transition_grid", "force_from_flux", "pair_forces_from_currents",
           "pair_forces_from_flux"]


_K = MODEL.at("k")


@njit
def coil_force(k, i, gap):
    """Attractive force ``F = k i^2 / (sigma - s)^2`` [N] of one coil, eq. (2)."""
    return k * (i * i) / (gap * gap)


@njit
def flux_from_current(k, i, gap):
    """Flux linkage ``Psi = 2 k i / (sigma - s)`` [V s], eq. (32)."""
    return 2.0 * k * i / gap


@njit
def current_from_flux(k, psi, gap):
    """Coil current ``i = Psi (sigma - s) / (2 k)`` [A], eq. (32) solved for ``i``."""
    return psi * gap / (2.0 * k)


@njit
def force_from_flux(k, psi):
    """Coil force ``F = Psi^2 / (4 k)`` [N], eqs. (2) and (32) combined."""
    return psi * psi / (4.0 * k)


@njit
def flux_decay_rate(R, k, gap):
    """Rate ``R (sigma - s) / (2 k)`` [1/s] of the linear flux ODE (33)."""
    return R * gap / (2.0 * k)


@njit
def flux_rate(V, R, k, psi, gap):
    """Flux derivative ``Psi' = V - R Psi (sigma - s) / (2 k)`` [V], eqs. (31)/(33)."""
    return V - R * current_from_flux(k, psi, gap)


@njit
def pair_forces_from_currents(m: Array, i: Array, gaps: Array, F: Array) -> None:
    """Pair forces ``F_p - F_n`` (1) of the coil currents ``i`` by the force law (2)."""
    for j in range(5):
        F[j] = (coil_force(m[_K + 2 * j], i[2 * j], gaps[2 * j])
                - coil_force(m[_K + 2 * j + 1], i[2 * j + 1], gaps[2 * j + 1]))


@njit
def pair_forces_from_flux(m: Array, psi: Array, F: Array) -> None:
    """Pair forces ``F_p - F_n`` (1) of the flux linkages ``psi``, ``F = Psi^2/(4k)``."""
    for j in range(5):
        F[j] = force_from_flux(m[_K + 2 * j], psi[2 * j]) - force_from_flux(m[_K + 2 * j + 1], psi[2 * j + 1])


@njit
def flux_transition_grid(rho: Array, h: float, A: Array, B: Array) -> None:
    """Solution of the flux ODE (33) for a constant voltage on the grid ``t_i = t_0 + i h``.

    ``Psi_c(t_i) = A_i Psi_c(t_0) + B_i V_c`` from the decay rates ``rho`` (n x 10) of
    :func:`flux_decay_rate` at the grid points: on each interval the mean of the end rates,
    ``d = rho_mid h``, solved exactly there (exact for a constant gap, second order in ``h``
    for a moving shaft; the paper's (34) approximates ``B`` by ``V Ta``), by the recurrence
    ``A_i = A_{i-1} e``, ``B_i = B_{i-1} e + (1 - e)/rho_mid`` with ``e = exp(-d)``.
    ``A_0 = 1``, ``B_0 = 0``.
    """
    n = rho.shape[0]
    for c in range(rho.shape[1]):
        A[0, c] = 1.0
        B[0, c] = 0.0
        for i in range(1, n):
            rho_mid = 0.5 * (rho[i, c] + rho[i - 1, c])
            em = math.expm1(-rho_mid * h)           # e - 1
            A[i, c] = A[i - 1, c] * (1.0 + em)
            B[i, c] = B[i - 1, c] * (1.0 + em) - em / rho_mid
