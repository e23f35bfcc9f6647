"""Compiled single-sample kernels of the model's hot paths (eqs. 1-3, 5, 8, 31-33).

:class:`~maglev_shaft.model.ShaftModel` is the vectorized numpy form of the equations and
the reference; the kernels here evaluate the same equations for one sample at a time with
scalar loops, which numba compiles (:mod:`maglev_shaft._jit`), so that one fixed-step
Runge-Kutta step or one control law costs microseconds instead of dozens of numpy calls.
They take the model's precomputed matrices packed by :func:`pack_model` (``ShaftModel.ST``,
``W01``, ``C01T``, ``sigma``, ``k``, ``R``, ...), so geometry and parameters are defined once,
in ``ShaftModel``.  The tests check every kernel against the numpy form (to rounding) and run
them uncompiled as well.  Two equations exist only here: the smooth allocation
(:func:`smooth_split`) and the flux transition (:func:`flux_transition_grid`), which the
``ShaftModel`` methods call.

* building blocks (used by the plant and by :mod:`maglev_control.kernels`): gaps (3), bounded
  gaps, bearing accelerations (1), the inverse (5), the allocation (8), pair forces from
  currents (2) and from flux (32), currents and flux of coil forces;
* the plant: :func:`rk_free_flight`, free flight (no backup-bearing contact) with held inputs,
  ideal current amplifiers or voltage inputs, external force and static unbalance.  Whatever
  leaves that scope (a contact, an amplifier lag) is reported by the status code and
  integrated by the numpy path.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ._jit import njit

__all__ = ["CONTACT", "FREE", "NONFINITE_INPUT", "NONFINITE_STATE", "pack_model", "pack_plant",
           "plant_step", "rk_free_flight", "sensor_coordinates", "shaft_rhs_free"]

Array = NDArray[np.float64]

#: status codes of the kernels
FREE = 0
CONTACT = 1
NONFINITE_INPUT = 2
NONFINITE_STATE = 3


#: rows of the packed geometry of :func:`pack_model` (10 columns, one per coil or pair/axis)
_ST, _SIGMA, _K, _R, _W01, _GRAVITY, _INERTIA, _INV_SQRT_K, _C01T = 0, 6, 7, 8, 9, 14, 15, 16, 17
#: entries of the packed constants (:func:`pack_model`, then :func:`pack_plant`)
_M, _THETA1, _THETA2, _CLEAR_AX, _CLEAR_R2, _UNB_E, _UNB_ANGLE = range(7)
#: public names of the rows/entries other kernel modules read
ROW_K, ROW_R, CONST_THETA1 = _K, _R, _THETA1


def pack_model(model) -> tuple[Array, Array]:
    """The model's matrices and constants in the two arrays the kernels take.

    ``geometry`` (22 x 10): rows 0-5 ``ShaftModel.ST`` (eq. 3), 6 ``sigma``, 7 ``k``, 8 ``R``,
    9-13 ``W01`` (pair forces to accelerations, eq. 1), 14 ``gravity`` and 15 ``inertia``
    (first 5 columns), 16 ``1/sqrt(k)`` (eq. 8), 17-21 ``C01T`` (accelerations to pair forces,
    eq. 5).  ``constants``: ``m, Theta1, Theta2``.  (Few arguments keep a compiled call cheap.)
    """
    p = model.params
    geo = np.zeros((22, 10))
    geo[_ST:_ST + 6] = model.ST
    geo[_SIGMA], geo[_K], geo[_R] = model.sigma, model.k, model.R
    geo[_W01:_W01 + 5] = model.W01
    geo[_GRAVITY, :5] = model.gravity
    geo[_INERTIA, :5] = model.inertia
    geo[_INV_SQRT_K] = model.inv_sqrt_k
    geo[_C01T:_C01T + 5] = model.C01T
    return geo, np.array([p.m, p.Theta1, p.Theta2])


def pack_plant(model, clearance_axial: float, clearance_radial: float, unbalance_e: float = 0.0,
               unbalance_angle: float = 0.0) -> tuple[Array, Array]:
    """:func:`pack_model` with the plant's constants appended: the axial clearance, the squared
    radial clearance, the unbalance eccentricity and angle."""
    geo, consts = pack_model(model)
    return geo, np.concatenate((consts, [clearance_axial, clearance_radial ** 2, unbalance_e,
                                         unbalance_angle]))


def sensor_coordinates(Y_mv: float, Y_mh: float, Z_mv: float, Z_mh: float, l_mv: float,
                       l_mh: float) -> tuple[float, float, float, float]:
    """The sensor equations (4) solved for ``(Y, Z, psi, theta)`` (scalars; plain Python for
    ``ShaftModel.coordinates_from_sensors``, compiled inside the voltage kernel)."""
    L = l_mv + l_mh
    theta = (Y_mv - Y_mh) / L
    psi = (Z_mh - Z_mv) / L
    Y = (l_mh * Y_mv + l_mv * Y_mh) / L
    Z = (l_mh * Z_mv + l_mv * Z_mh) / L
    return Y, Z, psi, theta


@njit
def air_gaps_into(q: Array, geo: Array, out: Array) -> None:
    """Air gaps ``sigma_c - s_c``, ``s = S q``, eqs. (2)-(3) (``ShaftModel.air_gaps``)."""
    for c in range(10):
        s = 0.0
        for j in range(6):
            s += q[j] * geo[_ST + j, c]
        out[c] = geo[_SIGMA, c] - s


@njit
def bounded_air_gaps_rows(q: Array, floor_gaps: Array, floor_min: float, geo: Array, out: Array) -> bool:
    """``ShaftModel.bounded_air_gaps`` of the rows of ``q`` (m x 6) into ``out`` (m x 10).

    If any gap is below ``floor_min`` (= ``floor * min(sigma)``) all gaps are raised to at
    least ``floor_gaps`` (= ``floor * sigma``).  Returns False for a non-finite position.
    """
    m = q.shape[0]
    gmin = np.inf
    for i in range(m):
        air_gaps_into(q[i], geo, out[i])
        for c in range(10):
            if not out[i, c] >= gmin:          # also catches NaN
                gmin = out[i, c]
    if not gmin > floor_min:
        for i in range(m):
            for c in range(10):
                if not math.isfinite(out[i, c]):
                    return False
        for i in range(m):
            for c in range(10):
                out[i, c] = max(out[i, c], floor_gaps[c])
    return True


@njit
def flux_of_coil_forces_into(coil_forces: Array, gaps: Array, geo: Array, currents: Array,
                             flux: Array) -> None:
    """Currents ``i = sqrt(F/k) (sigma - s)`` of the force law (2) and their flux linkages
    ``Psi = 2 k i/(sigma - s)`` (32) (``ShaftModel.currents_for_coil_forces``,
    ``ShaftModel.flux_from_current``)."""
    for c in range(10):
        currents[c] = math.sqrt(coil_forces[c] / geo[_K, c]) * gaps[c]
        flux[c] = 2.0 * geo[_K, c] * currents[c] / gaps[c]


@njit
def bearing_accelerations_into(pair_forces: Array, X: float, geo: Array, out: Array) -> None:
    """``(a_x, a_y, a_z, a_psi, a_theta)`` of bearing forces and gravity, eq. (1) without the
    gyroscopic terms (``ShaftModel.bearing_accelerations``); lever arms linear in ``X``."""
    for i in range(5):
        r0 = 0.0
        r1 = 0.0
        for j in range(5):
            r0 += pair_forces[j] * geo[_W01 + j, i]
            r1 += pair_forces[j] * geo[_W01 + j, 5 + i]
        out[i] = r0 + X * r1 + geo[_GRAVITY, i]


@njit
def pair_forces_for_accelerations_into(a: Array, X: float, omega: float, psi_dot: float,
                                       theta_dot: float, geo: Array, consts: Array,
                                       out: Array) -> float:
    """Solve (5) for the pair forces (into ``out``) and return the motor torque
    (``ShaftModel.pair_forces_for_accelerations`` for one sample)."""
    Theta1, Theta2 = consts[_THETA1], consts[_THETA2]
    ratio = Theta1 / Theta2
    w = np.empty(5)
    for i in range(5):
        w[i] = (a[i] - geo[_GRAVITY, i]) * geo[_INERTIA, i]
    w[3] -= Theta2 * (-ratio * omega * theta_dot)
    w[4] -= Theta2 * (ratio * omega * psi_dot)
    for i in range(5):
        r0 = 0.0
        r1 = 0.0
        for j in range(5):
            r0 += w[j] * geo[_C01T + j, i]
            r1 += w[j] * geo[_C01T + j, 5 + i]
        out[i] = r0 + X * r1
    return Theta1 * a[5]


@njit
def pair_forces_from_currents_into(currents: Array, gaps: Array, geo: Array, out: Array) -> None:
    """Pair forces ``F_p - F_n`` of the force law (2) ``F_c = k_c i_c^2/(sigma_c - s_c)^2``
    (``ShaftModel.pair_forces(ShaftModel.coil_forces(i, gaps))``)."""
    for j in range(5):
        out[j] = (geo[_K, 2 * j] * (currents[2 * j] / gaps[2 * j]) ** 2
                  - geo[_K, 2 * j + 1] * (currents[2 * j + 1] / gaps[2 * j + 1]) ** 2)


@njit
def pair_forces_from_flux_into(psi: Array, geo: Array, out: Array) -> None:
    """Pair forces ``F_p - F_n`` with ``F_c = Psi_c^2/(4 k_c)``, eqs. (2) and (32)
    (``ShaftModel.pair_forces(ShaftModel.coil_forces_from_flux(psi))``)."""
    for j in range(5):
        out[j] = psi[2 * j] ** 2 / (4.0 * geo[_K, 2 * j]) - psi[2 * j + 1] ** 2 / (4.0 * geo[_K, 2 * j + 1])


@njit
def smooth_split(F: Array, f0: Array, out: Array) -> None:
    """The differentiable split of the pair forces ``F`` (rows of 5) into coil forces ``out``
    (rows of 10) of ``ShaftModel.smooth_coil_forces`` (its only implementation):
    ``x = F/f0``; ``F_n = f0 (2 - x)^2/8`` for ``|x| < 2``, ``0`` for ``x >= 2``, ``-F`` for
    ``x <= -2``; ``F_p = F + F_n`` (``0`` for ``x <= -2``).  ``f0 = 0`` gives the split of (8).
    """
    for i in range(F.shape[0]):
        for j in range(5):
            f = F[i, j]
            if not f0[j] > 0.0:
                fp, fn = max(f, 0.0), max(-f, 0.0)
            else:
                x = f / f0[j]
                if x <= -2.0:
                    fp, fn = 0.0, -f
                elif x >= 2.0:
                    fp, fn = f, 0.0
                else:
                    fn = f0[j] * (2.0 - x) ** 2 / 8.0
                    fp = f + fn
            out[i, 2 * j] = fp
            out[i, 2 * j + 1] = fn


@njit
def flux_transition_grid(rho: Array, h: float, A: Array, B: Array) -> None:
    """``A``, ``B`` of ``ShaftModel.flux_transition`` (its only implementation) from the decay
    rates ``rho`` (n x 10) on a grid of spacing ``h``: on each interval the mean of the end
    rates, ``d = rho_mid h``, ``A_i = exp(-sum d)``, ``B_i = A_i sum(exp(sum d)(1 - exp(-d))/rho_mid)``,
    evaluated by the recurrence ``A_i = A_{i-1} e``, ``B_i = B_{i-1} e + (1 - e)/rho_mid`` with
    ``e = exp(-d)`` (one ``expm1`` per interval).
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


@njit
def currents_for_pair_forces_into(pair_forces: Array, gaps: Array, geo: Array, out: Array) -> None:
    """Eq. (8), one coil per pair: ``i = sqrt(|F|/k) (sigma - s)`` on the coil pulling in the
    direction of ``F``, 0 on the other (``ShaftModel.currents_for_pair_forces``)."""
    for j in range(5):
        F = pair_forces[j]
        root = math.sqrt(abs(F))
        if F > 0.0:
            out[2 * j] = root * geo[_INV_SQRT_K, 2 * j] * gaps[2 * j]
            out[2 * j + 1] = 0.0
        else:
            out[2 * j] = 0.0
            out[2 * j + 1] = root * geo[_INV_SQRT_K, 2 * j + 1] * gaps[2 * j + 1]


@njit
def shaft_rhs_free(x: Array, dx: Array, voltage: bool, coil: Array, D_phi: float, F_dist: Array,
                   geo: Array, consts: Array, work: Array) -> int:
    """State derivative of the free shaft into ``dx``; returns :data:`CONTACT` or :data:`FREE`.

    Eq. (3) ``s = S q``; eq. (2) ``F_c = k_c i_c^2/(sigma_c - s_c)^2`` (``coil`` holds
    ``k_c i_c^2``) or, with ``voltage``, eqs. (2)/(32) ``F_c = Psi_c^2/(4 k_c)`` (``coil`` holds
    the voltages); pair forces ``F_p - F_n``; eqs. (1a)-(1f) with the lever arms linear in
    ``X`` (``W01`` of ``ShaftModel``), gravity, the external force ``F_dist`` plus the static
    unbalance force of ``ShaftModel.unbalance_force``, the gyroscopic terms and the spin;
    with ``voltage`` the flux law (33) ``Psi' = V - R Psi (sigma - s)/(2 k)``.

    ``dx`` is left unspecified when a backup-bearing plane is beyond its clearance (the test
    of ``BackupBearings.in_contact``); the caller must then use the contact model.  ``geo``
    and ``consts`` come from :func:`pack_plant`; ``work`` is scratch space of 20 values.
    """
    k, R = geo[_K], geo[_R]
    m, Theta1, Theta2 = consts[_M], consts[_THETA1], consts[_THETA2]
    unbalance_e, unbalance_angle = consts[_UNB_E], consts[_UNB_ANGLE]
    gaps = work[:10]
    air_gaps_into(x, geo, gaps)
    if _beyond_clearance(x, geo, consts):
        return CONTACT
    fpair = work[10:15]
    if voltage:
        pair_forces_from_flux_into(x[12:22], geo, fpair)
    else:
        for j in range(5):
            fpair[j] = (coil[2 * j] / (gaps[2 * j] * gaps[2 * j])
                        - coil[2 * j + 1] / (gaps[2 * j + 1] * gaps[2 * j + 1]))
    for i in range(6):
        dx[i] = x[6 + i]
    bearing_accelerations_into(fpair, x[0], geo, dx[6:11])
    fy, fz = F_dist[1], F_dist[2]
    if unbalance_e > 0.0:
        tu = x[5] + unbalance_angle
        w2 = x[11] * x[11]
        alpha = D_phi / Theta1
        fy += m * unbalance_e * (w2 * math.cos(tu) + alpha * math.sin(tu))
        fz += m * unbalance_e * (w2 * math.sin(tu) - alpha * math.cos(tu))
    dx[6] += F_dist[0] * (1.0 / m)
    dx[7] += fy * (1.0 / m)
    dx[8] += fz * (1.0 / m)
    ratio = Theta1 / Theta2
    omega = x[11]
    dx[9] += -ratio * omega * x[10]
    dx[10] += ratio * omega * x[9]
    dx[11] = D_phi / Theta1
    if voltage:
        for c in range(10):
            dx[12 + c] = coil[c] - R[c] * (x[12 + c] * gaps[c] / (2.0 * k[c]))
    return FREE


@njit
def _beyond_clearance(x: Array, geo: Array, consts: Array) -> bool:
    """``BackupBearings.in_contact`` for the state ``x``: displacements (3) of the coils
    ``x_p, vy_p, hy_p, vz_p, hz_p`` against the axial and radial clearances."""
    s0 = s1 = s2 = s3 = s4 = 0.0
    for j in range(6):
        s0 += x[j] * geo[_ST + j, 0]
        s1 += x[j] * geo[_ST + j, 2]
        s2 += x[j] * geo[_ST + j, 4]
        s3 += x[j] * geo[_ST + j, 6]
        s4 += x[j] * geo[_ST + j, 8]
    r2 = consts[_CLEAR_R2]
    return abs(s0) > consts[_CLEAR_AX] or s1 * s1 + s3 * s3 > r2 or s2 * s2 + s4 * s4 > r2


@njit
def rk_free_flight(x0: Array, n_steps: int, hA: Array, hB: Array, voltage: bool, coil: Array,
                   D_phi: float, F_dist: Array, geo: Array, consts: Array) -> tuple[Array, int, bool]:
    """``n_steps`` explicit Runge-Kutta steps of :func:`shaft_rhs_free` with held inputs.

    ``hA`` (strictly lower triangular, stages x stages) and ``hB`` are the Butcher tableau
    scaled by the step.  Returns the new state, :data:`FREE` and whether the new state is
    beyond a backup-bearing clearance; or ``x0``, :data:`CONTACT` and ``True`` as soon as a
    stage meets a backup bearing.
    """
    nx = x0.size
    ns = hB.size
    K = np.empty((ns, nx))
    x = x0.copy()
    xs = np.empty(nx)
    work = np.empty(20)
    for _ in range(n_steps):
        for s in range(ns):
            for c in range(nx):
                acc = 0.0
                for l in range(s):
                    acc += hA[s, l] * K[l, c]
                xs[c] = x[c] + acc
            if shaft_rhs_free(xs, K[s], voltage, coil, D_phi, F_dist, geo, consts, work) != FREE:
                return x0, CONTACT, True
        for c in range(nx):
            acc = 0.0
            for s in range(ns):
                acc += hB[s] * K[s, c]
            x[c] += acc
    return x, FREE, _beyond_clearance(x, geo, consts)


@njit
def plant_step(x0: Array, n_steps: int, hA: Array, hB: Array, voltage: bool, coil: Array,
               i_max: float, D_phi: float, F_dist: Array, geo: Array, consts: Array
               ) -> tuple[Array, int, bool]:
    """One communication step of the plant with ideal amplifiers (``ShaftSimulator.step``).

    Checks the inputs, limits current commands to ``+-i_max`` (``i_max > 0``), forms
    ``k i^2`` and runs :func:`rk_free_flight`.  Returns the new state, a status
    (:data:`FREE`, :data:`CONTACT` - integrate the step with the contact model -,
    :data:`NONFINITE_INPUT`, :data:`NONFINITE_STATE`; the state is ``x0`` unless FREE) and
    whether the new state is beyond a backup-bearing clearance.
    """
    ok = math.isfinite(D_phi)
    for c in range(coil.size):
        ok = ok and math.isfinite(coil[c])
    for c in range(F_dist.size):
        ok = ok and math.isfinite(F_dist[c])
    if not ok:
        return x0, NONFINITE_INPUT, False
    if voltage:
        u = coil
    else:
        u = np.empty(coil.size)
        for c in range(coil.size):
            i = min(max(coil[c], -i_max), i_max) if i_max > 0.0 else coil[c]
            u[c] = geo[_K, c] * (i * i)
    x, status, end_contact = rk_free_flight(x0, n_steps, hA, hB, voltage, u, D_phi, F_dist, geo, consts)
    if status != FREE:
        return x0, status, True
    for c in range(x.size):
        if not math.isfinite(x[c]):
            return x0, NONFINITE_STATE, False
    return x, FREE, end_contact
