"""Rigid-body dynamics of the shaft (1), its inverse (5) and the static unbalance.

Generalized coordinates ``q = (X, Y, Z, psi, theta, phi)``, velocities
``v = (X', Y', Z', psi', theta', omega)``; pair forces ``F = (F_x, F_vy, F_hy, F_vz, F_hz)``
(``F_p - F_n`` of each pair).  ``m`` is the packed model (:data:`~maglev_shaft.layout.MODEL`).
"""
from __future__ import annotations

import math

from ._jit import njit
from .arrays import Array
from .layout import MODEL

__all__ = ["accelerations", "bearing_accelerations", "gyroscopic_accelerations",
           "pair_forces_for_accelerations", "unbalance_force"]


_M, _THETA1, _THETA2, _L_FV, _L_FH, _G = MODEL.offsets("m", "Theta1", "Theta2", "l_fv", "l_fh", "g")


@njit
def gyroscopic_accelerations(Theta1, Theta2, omega, psi_dot, theta_dot):
    """Gyroscopic terms of (1d)/(1e): ``(-Theta1 omega theta'/Theta2, Theta1 omega psi'/Theta2)``."""
    ratio = Theta1 / Theta2
    return -ratio * omega * theta_dot, ratio * omega * psi_dot


@njit
def bearing_accelerations(m: Array, F: Array, X: float, a: Array) -> None:
    """``(a_x, a_y, a_z, a_psi, a_theta)`` of the pair forces ``F`` and gravity, eqs. (5), (14)-(16)
    (the right-hand sides of (1a)-(1e) without the gyroscopic terms), into ``a``:
    ``m a_x = F_x + m g_x``, ``m a_y = F_vy + F_hy + m g_y``, ``m a_z = F_vz + F_hz + m g_z``,
    ``Theta2 a_psi = -(l_fv - X) F_vz + (l_fh + X) F_hz``,
    ``Theta2 a_theta = (l_fv - X) F_vy - (l_fh + X) F_hy``."""
    mass, Theta2 = m[_M], m[_THETA2]
    arm_v, arm_h = m[_L_FV] - X, m[_L_FH] + X
    a[0] = F[0] / mass + m[_G]
    a[1] = (F[1] + F[2]) / mass + m[_G + 1]
    a[2] = (F[3] + F[4]) / mass + m[_G + 2]
    a[3] = (-arm_v * F[3] + arm_h * F[4]) / Theta2
    a[4] = (arm_v * F[1] - arm_h * F[2]) / Theta2


@njit
def unbalance_force(mass, eccentricity, angle, phi, omega, alpha):
    """Force ``(F_y, F_z)`` [N] on the geometric centre from a static mass unbalance.

    The centre of mass sits at ``e (cos t_u, sin t_u)`` from the geometric centre,
    ``t_u = phi + angle``; Newton for the centre of mass written for the geometric centre
    gives ``m e (omega^2 cos t_u + alpha sin t_u, omega^2 sin t_u - alpha cos t_u)``,
    ``alpha = phi''``.  Balance grade ``G = e omega``.  Couple unbalance is not modelled.
    """
    tu = phi + angle
    c, s = math.cos(tu), math.sin(tu)
    w2 = omega * omega
    return mass * eccentricity * (w2 * c + alpha * s), mass * eccentricity * (w2 * s - alpha * c)


@njit
def accelerations(m: Array, q: Array, v: Array, F: Array, D_phi: float, F_ext: Array, acc: Array) -> None:
    """Second derivatives of ``q`` by the equations of motion (1a)-(1f) into ``acc`` (6):
    :func:`bearing_accelerations` of the pair forces ``F``, the external force ``F_ext`` at G
    (3 values, along x, y, z), the gyroscopic terms and ``Theta1 phi'' = D_phi``."""
    bearing_accelerations(m, F, q[0], acc)
    mass = m[_M]
    for j in range(3):
        acc[j] += F_ext[j] / mass
    g_psi, g_theta = gyroscopic_accelerations(m[_THETA1], m[_THETA2], v[5], v[3], v[4])
    acc[3] += g_psi
    acc[4] += g_theta
    acc[5] = D_phi / m[_THETA1]


@njit
def pair_forces_for_accelerations(m: Array, a: Array, X: float, omega: float, psi_dot: float,
                                  theta_dot: float, F: Array) -> float:
    """Solve (5) for the pair forces (into ``F``) and return the motor torque ``D_phi``.

    ``a = (a_x, a_y, a_z, alpha_psi, alpha_theta, alpha_phi)``.  With the generalized forces
    demanded by (5), ``w = (m (a - g), Theta2 (alpha - gyroscopic terms))``, and
    ``L = l_fv + l_fh``: ``F_x = w_x``, ``F_vy = ((l_fh + X) w_y + w_theta)/L``,
    ``F_hy = w_y - F_vy``, ``F_hz = ((l_fv - X) w_z + w_psi)/L``, ``F_vz = w_z - F_hz``.
    """
    mass, Theta1, Theta2 = m[_M], m[_THETA1], m[_THETA2]
    g_psi, g_theta = gyroscopic_accelerations(Theta1, Theta2, omega, psi_dot, theta_dot)
    wy = mass * (a[1] - m[_G + 1])
    wz = mass * (a[2] - m[_G + 2])
    w_psi = Theta2 * (a[3] - g_psi)
    w_theta = Theta2 * (a[4] - g_theta)
    L = m[_L_FV] + m[_L_FH]
    F[0] = mass * (a[0] - m[_G])
    F[1] = ((m[_L_FH] + X) * wy + w_theta) / L
    F[2] = wy - F[1]
    F[4] = ((m[_L_FV] - X) * wz + w_psi) / L
    F[3] = wz - F[4]
    return Theta1 * a[5]
