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

__all__ = ["MU0", "coil_force", "coil_force_gradients", "current_from_flux", "flux_decay_rate", "flux_from_current",
           "flux_rate", "flux_transition_grid", "force_from_flux", "incremental_inductance", "joule_losses",
           "pair_force", "pair_forces_from_currents", "pair_forces_from_flux", "ripple_mean_square",
           "saturation_current_factor", "saturation_force_factor", "turns_from_force_constant"]

#: permeability of vacuum [V s/(A m)]
MU0 = 4.0e-7 * math.pi


_K = MODEL.at("k")


@njit
def coil_force(k, i, gap):
    """Attractive force ``F = k i^2 / (sigma - s)^2`` [N] of one coil, eq. (2)."""
    return k * (i * i) / (gap * gap)


@njit
def coil_force_gradients(k, i, gap):
    """The force law (2) of one coil differentiated at a current and a gap ``gap = sigma - s``:
    ``(dF/di, dF/ds) = (2 k i/(sigma - s)^2 [N/A], 2 k i^2/(sigma - s)^3 [N/m])``."""
    return 2.0 * k * i / gap ** 2, 2.0 * k * i * i / gap ** 3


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
def incremental_inductance(k, gap):
    """``L = dPsi/di = 2 k/(sigma - s)`` [H] of the flux law (32) at a held gap."""
    return 2.0 * k / gap


@njit
def ripple_mean_square(value, amplitude):
    """Mean of ``(value + r)^2`` over a period of a triangle ``r`` of the given amplitude:
    ``value^2 + amplitude^2/3``.  The force (2) of a current (and ``Psi^2/(4 k)`` of a flux)
    with PWM ripple, averaged over the switching period, is the force of this mean square."""
    return value * value + amplitude * amplitude / 3.0


# -- saturation of the iron (not in the paper) ------------------------------------------
# The paper's magnet: two pole faces of area A each, N turns, gap field B = mu0 N i/(2 (sigma - s)),
# flux linkage Psi = N A B, force F = B^2 A/mu0; hence k = mu0 N^2 A/4 (2), (32).  With iron that
# saturates, the gap field is B = B_sat x/(1 + |x|^n)^(1/n) of the linear field's ratio
# x = B_lin/B_sat (a generalized Frohlich knee, sharpness n: linear for |x| << 1, B -> B_sat), so
# F = k i^2/(sigma - s)^2 (B/B_lin)^2 and, for a given flux, i = i_lin(Psi) B_lin/B.  One curve B(x)
# for every gap: the iron's share of the magnetomotive force is lumped into it (a simplification).


@njit
def turns_from_force_constant(k, area):
    """Turns ``N = sqrt(4 k/(mu0 A))`` of a magnet with the force constant ``k = mu0 N^2 A/4``
    of (2) and the pole face area ``A`` [m^2] (each of its two poles)."""
    return math.sqrt(4.0 * k / (MU0 * area))


@njit
def saturation_force_factor(x, n):
    """``(B/B_lin)^2 = (1 + |x|^n)^(-2/n)``: the force (2) of the linear field ratio
    ``x = B_lin/B_sat = mu0 N i/(2 (sigma - s) B_sat)`` scaled by the saturation knee."""
    return (1.0 + abs(x) ** n) ** (-2.0 / n)


@njit
def saturation_current_factor(y, n):
    """``B_lin/B = (1 - |y|^n)^(-1/n)`` for the field ratio ``y = B/B_sat = Psi/(N A B_sat)``: the
    current of a flux (32) scaled by the knee (the inverse of :func:`saturation_force_factor`'s
    curve; ``|y| < 1``, kept below ``1 - 1e-12``)."""
    return max(1.0 - abs(y) ** n, 1e-12) ** (-1.0 / n)


@njit
def joule_losses(R, i):
    """Joule losses ``sum_c R_c i_c^2`` [W] of the coils with resistances ``R`` and currents
    ``i`` (1-D, summed in coil order)."""
    p = 0.0
    for c in range(i.shape[0]):
        p += R[c] * (i[c] * i[c])
    return p


@njit
def pair_force(F_p, F_n):
    """Pair force ``F_p - F_n`` [N] of (1): the pull of the pair's ``p`` coil less that of its ``n`` coil."""
    return F_p - F_n


@njit
def pair_forces_from_currents(m: Array, i: Array, gaps: Array, F: Array) -> None:
    """Pair forces ``F_p - F_n`` (1) of the coil currents ``i`` by the force law (2)."""
    for j in range(5):
        F[j] = pair_force(coil_force(m[_K + 2 * j], i[2 * j], gaps[2 * j]),
                          coil_force(m[_K + 2 * j + 1], i[2 * j + 1], gaps[2 * j + 1]))


@njit
def pair_forces_from_flux(m: Array, psi: Array, F: Array) -> None:
    """Pair forces ``F_p - F_n`` (1) of the flux linkages ``psi``, ``F = Psi^2/(4k)``."""
    for j in range(5):
        F[j] = pair_force(force_from_flux(m[_K + 2 * j], psi[2 * j]),
                          force_from_flux(m[_K + 2 * j + 1], psi[2 * j + 1]))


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
