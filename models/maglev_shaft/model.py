"""Equations of the electromagnetically levitated rotating shaft (paper eqs. 1-8, 14-16, 31-33).

Everything here is numpy (the smooth allocation and the flux transition delegate to their
compiled kernels in :mod:`maglev_shaft.kernels`): no FMI, no I/O, no state.  Plant and
controller both call these functions.  The single-sample kernels of the hot paths
(:mod:`maglev_shaft.kernels`) evaluate the same equations with scalar loops from this class's
matrices and are tested against these methods.

Conventions
-----------
Generalized coordinates ``q = (X, Y, Z, psi, theta, phi)`` and velocities
``v = (X', Y', Z', psi', theta', omega)``; the mechanical state is ``(q, v)`` (12 values).
Coil quantities are ordered as :data:`~maglev_shaft.parameters.COILS`, pair quantities as
:data:`~maglev_shaft.parameters.PAIRS`.  Functions accept extra leading axes (e.g. the
``n`` sub-samples of the mean-value discretization) wherever it is noted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .kernels import flux_transition_grid, sensor_coordinates, smooth_split
from .parameters import COILS, PAIRS, ShaftParameters

__all__ = ["AirGapClosedError", "GAP_FLOOR", "ShaftModel", "Q_INDEX", "N_Q", "N_COILS", "N_PAIRS"]

Array = NDArray[np.float64]

#: Index of each generalized coordinate in ``q`` (and of its rate in ``v``).
Q_INDEX = {"X": 0, "Y": 1, "Z": 2, "psi": 3, "theta": 4, "phi": 5}
N_Q = 6
N_COILS = len(COILS)
N_PAIRS = len(PAIRS)
#: Default ``floor`` of :meth:`ShaftModel.bounded_air_gaps` (fraction of ``sigma``).
GAP_FLOOR = 0.05


class AirGapClosedError(RuntimeError):
    """A coil air gap ``sigma - s`` reached zero: the force law (2) is not defined there."""


def _sensor_equations(p: ShaftParameters, Y: Array | float, Z: Array | float, psi: Array | float,
                      theta: Array | float) -> list[Array | float]:
    """``(Y_mv, Y_mh, Z_mv, Z_mh)`` of eq. (4) (floats or arrays)."""
    return [Y + p.l_mv * theta, Y - p.l_mh * theta, Z - p.l_mv * psi, Z + p.l_mh * psi]


@dataclass(frozen=True)
class ShaftModel:
    """The shaft model of section 2 for one parameter set, with precomputed arrays.

    Parameters
    ----------
    params : ShaftParameters
        Physical parameters (already validated).
    """

    params: ShaftParameters

    def __post_init__(self) -> None:
        p = self.params
        # Gap geometry (3): s = S q, one row per coil, columns (X, Y, Z, psi, theta, phi).
        S = np.zeros((N_COILS, N_Q))
        rows = {
            "x": (1.0, 0.0, 0.0, 0.0, 0.0),
            "vy": (0.0, 1.0, 0.0, 0.0, p.l_fv),
            "hy": (0.0, 1.0, 0.0, 0.0, -p.l_fh),
            "vz": (0.0, 0.0, 1.0, -p.l_fv, 0.0),
            "hz": (0.0, 0.0, 1.0, p.l_fh, 0.0),
        }
        for j, pair in enumerate(PAIRS):
            S[2 * j, :5] = rows[pair]
            S[2 * j + 1, :5] = [-r for r in rows[pair]]
        object.__setattr__(self, "S", S)
        object.__setattr__(self, "k", np.array(p.k))
        object.__setattr__(self, "inv_sqrt_k", 1.0 / np.sqrt(np.array(p.k)))
        object.__setattr__(self, "sigma", np.array(p.sigma))
        object.__setattr__(self, "R", np.array(p.R))
        # Pair force = F_p - F_n: P @ F_coil.
        P = np.zeros((N_PAIRS, N_COILS))
        for j in range(N_PAIRS):
            P[j, 2 * j], P[j, 2 * j + 1] = 1.0, -1.0
        object.__setattr__(self, "P", P)
        # Generalized forces of (1a)-(1e) are linear in the pair forces with lever arms
        # linear in X:  Q = (B0 + X B1) F,  F = (F_x, F_vy, F_hy, F_vz, F_hz).
        B0 = np.array([
            [1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 1.0],
            [0.0, 0.0, 0.0, -p.l_fv, p.l_fh],
            [0.0, p.l_fv, -p.l_fh, 0.0, 0.0],
        ])
        B1 = np.zeros((5, 5))
        B1[3, 3], B1[3, 4] = 1.0, 1.0      # -(l_fv - X) F_vz + (l_fh + X) F_hz
        B1[4, 1], B1[4, 2] = -1.0, -1.0    # (l_fv - X) F_vy - (l_fh + X) F_hy
        object.__setattr__(self, "B0T", np.ascontiguousarray(B0.T))
        object.__setattr__(self, "B1T", np.ascontiguousarray(B1.T))
        object.__setattr__(self, "inertia_inv", np.array([1.0 / p.m] * 3 + [1.0 / p.Theta2] * 2))
        object.__setattr__(self, "gravity", np.array([p.g_x, p.g_y, p.g_z, 0.0, 0.0]))
        object.__setattr__(self, "ST", np.ascontiguousarray(S.T))
        object.__setattr__(self, "inertia", np.array([p.m] * 3 + [p.Theta2] * 2))
        # Inverse of (5) for the pair forces: with L = l_fv + l_fh and the summed forces
        # F_y = F_vy + F_hy, F_z = F_vz + F_hz and moments M_theta, M_psi,
        #   F_vy = ((l_fh + X) F_y + M_theta)/L,  F_hy = F_y - F_vy,
        #   F_hz = ((l_fv - X) F_z + M_psi)/L,    F_vz = F_z - F_hz.
        L = p.l_fv + p.l_fh
        C0 = np.zeros((5, 5))
        C1 = np.zeros((5, 5))
        C0[0, 0] = 1.0
        C0[1, 1], C0[1, 4] = p.l_fh / L, 1.0 / L
        C0[2, 1], C0[2, 4] = 1.0 - p.l_fh / L, -1.0 / L
        C0[4, 2], C0[4, 3] = p.l_fv / L, 1.0 / L
        C0[3, 2], C0[3, 3] = 1.0 - p.l_fv / L, -1.0 / L
        C1[1, 1], C1[2, 1] = 1.0 / L, -1.0 / L
        C1[4, 2], C1[3, 2] = -1.0 / L, 1.0 / L
        object.__setattr__(self, "C01T", np.ascontiguousarray(np.hstack([C0.T, C1.T])))
        # pair forces -> accelerations: ((B0 + X B1)^T) diag(1/inertia), split in X
        inv = np.array([1.0 / p.m] * 3 + [1.0 / p.Theta2] * 2)
        object.__setattr__(self, "W01", np.ascontiguousarray(np.hstack([B0.T * inv, B1.T * inv])))

    # Attributes created in __post_init__ (declared for type checkers).
    S: Array = None  # type: ignore[assignment]
    k: Array = None  # type: ignore[assignment]
    inv_sqrt_k: Array = None  # type: ignore[assignment]
    sigma: Array = None  # type: ignore[assignment]
    R: Array = None  # type: ignore[assignment]
    P: Array = None  # type: ignore[assignment]
    B0T: Array = None  # type: ignore[assignment]
    B1T: Array = None  # type: ignore[assignment]
    inertia_inv: Array = None  # type: ignore[assignment]
    gravity: Array = None  # type: ignore[assignment]
    ST: Array = None  # type: ignore[assignment]
    inertia: Array = None  # type: ignore[assignment]
    C01T: Array = None  # type: ignore[assignment]
    W01: Array = None  # type: ignore[assignment]

    # ------------------------------------------------------------------ geometry (3)
    def displacements(self, q: Array) -> Array:
        """Displacements ``s_c`` of the shaft from each coil's magnetic centre, eq. (3).

        Parameters
        ----------
        q : array_like, shape (..., 6)
            Generalized coordinates.

        Returns
        -------
        ndarray, shape (..., 10)
        """
        return np.asarray(q) @ self.ST

    def air_gaps(self, q: Array) -> Array:
        """Air gaps ``sigma_c - s_c`` [m] of the ten coils, eqs. (2)-(3); shape (..., 10)."""
        return self.sigma - self.displacements(q)

    def checked_air_gaps(self, q: Array) -> Array:
        """Air gaps of :meth:`air_gaps`, raising where one is closed.

        Raises
        ------
        AirGapClosedError
            If any gap is <= 0 (the force law (2) would be singular).
        """
        gaps = self.sigma - np.asarray(q) @ self.ST
        if not gaps.min() > 0.0:                        # also catches NaN
            flat = np.atleast_2d(gaps)
            c = int(np.argmin(flat.min(axis=0)))
            raise AirGapClosedError(
                f"air gap of coil {COILS[c]} closed (sigma - s = {flat[:, c].min():.3e} m)")
        return gaps

    def bounded_air_gaps(self, q: Array, floor: float = GAP_FLOOR) -> Array:
        """Air gaps for a *predicted* position, kept at least ``floor * sigma``.

        A controller's prediction (e.g. of an unstable loop, or after a touchdown) can place the
        shaft beyond a magnet, where (2) has no meaning; the real shaft is held back by the
        backup bearings.  Bounding the gap keeps the law defined (its currents are then limited
        by the current limit) instead of failing.  The plant always uses :meth:`checked_air_gaps`.
        """
        gaps = self.sigma - np.asarray(q) @ self.ST
        if not gaps.min() > floor * self.sigma.min():
            if not np.all(np.isfinite(gaps)):
                raise AirGapClosedError("non-finite predicted position")
            gaps = np.maximum(gaps, floor * self.sigma)
        return gaps

    # ------------------------------------------------------------------ magnetics (2), (31)-(33)
    def coil_forces(self, i: Array, gaps: Array) -> Array:
        """Attractive coil forces ``F_c = k_c i_c^2 / (sigma_c - s_c)^2`` [N], eq. (2)."""
        return self.k * (np.asarray(i) / gaps) ** 2

    def flux_from_current(self, i: Array, gaps: Array) -> Array:
        """Flux linkages ``Psi_c = 2 k_c i_c / (sigma_c - s_c)`` [V s], eq. (32)."""
        return 2.0 * self.k * np.asarray(i) / gaps

    def current_from_flux(self, psi: Array, gaps: Array) -> Array:
        """Coil currents ``i_c = Psi_c (sigma_c - s_c) / (2 k_c)`` [A], inverse of eq. (32)."""
        return np.asarray(psi) * gaps / (2.0 * self.k)

    def coil_forces_from_flux(self, psi: Array) -> Array:
        """Coil forces ``F_c = Psi_c^2 / (4 k_c)`` [N], eqs. (2) and (32) combined."""
        return np.asarray(psi) ** 2 / (4.0 * self.k)

    def flux_rate(self, psi: Array, u: Array, gaps: Array) -> Array:
        """Flux derivative ``Psi_c' = V_c - R_c Psi_c (sigma_c - s_c)/(2 k_c)`` [V], eq. (33)."""
        return np.asarray(u) - self.R * self.current_from_flux(psi, gaps)

    def flux_decay_rate(self, gaps: Array) -> Array:
        """Rate ``R_c (sigma_c - s_c) / (2 k_c)`` [1/s] of the linear flux ODE (33)."""
        return self.R * gaps / (2.0 * self.k)

    def flux_transition(self, gaps: Array, h: float) -> tuple[Array, Array]:
        """Solution of the linear flux ODE (33) on a time grid for a constant voltage.

        ``Psi_c(t_i) = A_i Psi_c(t_0) + B_i V_c`` on the grid ``t_i = t_0 + i h``.  On each
        sub-interval the decay rate ``rho_c = R_c (sigma_c - s_c)/(2 k_c)`` is taken as the mean
        of its end values and the ODE is solved exactly there, so the result is exact for a
        constant gap and second-order accurate in ``h`` for a moving shaft.  (The paper's (34)
        approximates ``B`` by ``V Ta``.)

        Parameters
        ----------
        gaps : array, shape (n, 10)
            Air gaps at the grid points (``n >= 1``).
        h : float
            Grid spacing [s].

        Returns
        -------
        A, B : ndarray, shape (n, 10)
            ``A_0 = 1``, ``B_0 = 0``.
        """
        rho = np.ascontiguousarray(self.flux_decay_rate(np.asarray(gaps)), dtype=float)
        A = np.empty_like(rho)
        B = np.empty_like(rho)
        flux_transition_grid(rho, float(h), A, B)        # compiled (maglev_shaft.kernels)
        return A, B

    def pair_forces(self, coil_forces: Array) -> Array:
        """Pair forces ``F_. = F_.,p - F_.,n`` [N] in :data:`PAIRS` order, eq. (1); shape (..., 5)."""
        f = np.asarray(coil_forces)
        return f[..., 0::2] - f[..., 1::2]

    # ------------------------------------------------------------------ rigid body (1), (5), (14)-(16)
    def generalized_forces(self, X: Array | float, pair_forces: Array) -> Array:
        """Generalized bearing forces on ``(X, Y, Z, psi, theta)``, the right-hand sides of (1a)-(1e).

        ``(F_x, F_vy + F_hy, F_vz + F_hz, -(l_fv - X) F_vz + (l_fh + X) F_hz,
        (l_fv - X) F_vy - (l_fh + X) F_hy)``, without gravity and gyroscopic terms.

        Parameters
        ----------
        X : float or array, shape (...)
            Axial position (the lever arms depend on it).
        pair_forces : array, shape (..., 5)
        """
        F = np.asarray(pair_forces)
        if F.ndim == 1:
            return F @ self.B0T + X * (F @ self.B1T)
        return F @ self.B0T + np.asarray(X)[..., None] * (F @ self.B1T)

    def bearing_accelerations(self, X: Array | float, pair_forces: Array) -> Array:
        """Accelerations due to bearing forces and gravity, ``(a_x, a_y, a_z, a_psi, a_theta)``.

        Eq. (5) without the gyroscopic terms, i.e. (14)-(16): ``a_p = a_y + j a_z`` includes
        gravity, ``a_chi = a_psi + j a_theta`` of (16) excludes the gyroscopic coupling.
        """
        r = np.asarray(pair_forces) @ self.W01          # (B0 + X B1) F / inertia, split in X
        if r.ndim == 1:
            return r[:5] + X * r[5:] + self.gravity
        return r[..., :5] + np.asarray(X)[..., None] * r[..., 5:] + self.gravity

    def accelerations(self, q: Array, v: Array, pair_forces: Array, D_phi: float,
                      F_dist: Array | None = None) -> Array:
        """Second derivatives of ``q`` from the equations of motion (1a)-(1f).

        ``m X'' = F_x + m g_x``, ``m Y'' = F_vy + F_hy + m g_y``, ``m Z'' = F_vz + F_hz + m g_z``,
        ``Theta2 psi'' = -(l_fv - X) F_vz + (l_fh + X) F_hz - Theta1 phi' theta'``,
        ``Theta2 theta'' = (l_fv - X) F_vy - (l_fh + X) F_hy + Theta1 phi' psi'``,
        ``Theta1 phi'' = D_phi``.

        Parameters
        ----------
        q, v : array, shape (6,)
        pair_forces : array, shape (5,)
            Total pair forces (magnetic plus any backup-bearing contact force).
        D_phi : float
            Motor torque [N m].
        F_dist : array, shape (3,), optional
            External force at G [N] along x, y, z.
        """
        return self._rigid_body(self.bearing_accelerations(float(q[0]), pair_forces), v, D_phi, F_dist)

    def accelerations_from_coil_forces(self, q: Array, v: Array, coil_forces: Array, D_phi: float,
                                       F_dist: Array | None = None) -> Array:
        """:meth:`accelerations` for coil forces, the plant's hot path.

        Equal to ``accelerations(q, v, pair_forces(coil_forces), D_phi, F_dist)``: the lever
        arms of (1d)/(1e) (linear in ``X``) and the inertias are folded into one 5x10 matrix
        built from the same matrices as :meth:`generalized_forces`.
        """
        r = (coil_forces[0::2] - coil_forces[1::2]) @ self.W01       # pair forces first: exact symmetry
        return self._rigid_body(r[:5] + float(q[0]) * r[5:] + self.gravity, v, D_phi, F_dist)

    def _rigid_body(self, acc5: Array, v: Array, D_phi: float, F_dist: Array | None) -> Array:
        """Complete (1): external force at G, gyroscopic terms, spin; ``acc5`` is modified."""
        p = self.params
        if F_dist is not None:
            acc5[:3] += np.asarray(F_dist) * (1.0 / p.m)
        gyro_psi, gyro_theta = self.gyroscopic_accelerations(float(v[5]), float(v[3]), float(v[4]))
        out = np.empty(N_Q)
        out[:5] = acc5
        out[3] += gyro_psi
        out[4] += gyro_theta
        out[5] = D_phi / p.Theta1
        return out

    def gyroscopic_accelerations(self, omega: Array | float, psi_dot: Array | float,
                                 theta_dot: Array | float) -> tuple[Array, Array]:
        """Gyroscopic terms ``(-Theta1 w theta'/Theta2, +Theta1 w psi'/Theta2)`` of (1d)/(1e)."""
        ratio = self.params.Theta1 / self.params.Theta2
        return -ratio * omega * theta_dot, ratio * omega * psi_dot  # type: ignore[return-value]

    def unbalance_force(self, phi: float, omega: float, alpha: float, eccentricity: float,
                        angle: float = 0.0) -> tuple[float, float]:
        """Force [N] on the shaft's geometric centre from a static mass unbalance.

        The centre of mass sits at ``e (cos t_u, sin t_u)`` in the ``(y, z)`` plane from the
        geometric centre, ``t_u = phi + angle`` rotating with the shaft.  Newton for the centre
        of mass, written for the geometric centre (whose coordinates the model uses), gives the
        extra force ``m e (omega^2 cos t_u + alpha sin t_u, omega^2 sin t_u - alpha cos t_u)``
        with ``alpha = phi''``.  Balance grade ``G = e omega`` (G2.5: 2.5 mm/s).  Dynamic (couple)
        unbalance is not modelled.
        """
        m = self.params.m
        tu = phi + angle
        c, s = np.cos(tu), np.sin(tu)
        w2 = omega * omega
        return (m * eccentricity * (w2 * c + alpha * s), m * eccentricity * (w2 * s - alpha * c))

    # ------------------------------------------------------------------ inverse maps (5), (8)
    def pair_forces_for_accelerations(self, a: Array, X: Array | float, omega: Array | float,
                                      psi_dot: Array | float, theta_dot: Array | float
                                      ) -> tuple[Array, Array]:
        """Solve the linear system (5) for the pair forces and the motor torque.

        Parameters
        ----------
        a : array, shape (..., 6)
            Auxiliary accelerations ``(a_x, a_y, a_z, alpha_psi, alpha_theta, alpha_phi)``.
        X, omega, psi_dot, theta_dot : float or array, shape (...)
            Axial position (lever arms) and the rates in the gyroscopic terms.

        Returns
        -------
        pair_forces : ndarray, shape (..., 5)
            ``(F_x, F_vy, F_hy, F_vz, F_hz)`` [N].
        D_phi : ndarray, shape (...)
            Motor torque [N m].
        """
        p = self.params
        a = np.asarray(a)
        gyro_psi, gyro_theta = self.gyroscopic_accelerations(omega, psi_dot, theta_dot)
        # generalized forces demanded by (5): w = (m (a - g), Theta2 (alpha - gyroscopic terms))
        w = (a[..., :5] - self.gravity) * self.inertia
        w[..., 3] -= p.Theta2 * gyro_psi
        w[..., 4] -= p.Theta2 * gyro_theta
        # w = (B0 + X B1) F  =>  F = (C0 + X C1) w, the inverse being linear in X as well
        r = w @ self.C01T
        if r.ndim == 1:
            F = r[:5] + X * r[5:]
        else:
            F = r[..., :5] + np.asarray(X)[..., None] * r[..., 5:]
        return F, p.Theta1 * a[..., 5]

    def currents_for_pair_forces(self, pair_forces: Array, gaps: Array) -> Array:
        """Coil currents for the pair forces with one coil per pair energized, eq. (8).

        For ``F >= 0``: ``i_p = sqrt(F/k_p) (sigma_p - s_p)``, ``i_n = 0``; for ``F < 0``:
        ``i_p = 0``, ``i_n = sqrt(-F/k_n) (sigma_n - s_n)``.  No bias currents.

        Parameters
        ----------
        pair_forces : array, shape (..., 5)
        gaps : array, shape (..., 10)
            Air gaps from :meth:`air_gaps` at the position where the force is wanted.
        """
        F = np.asarray(pair_forces)
        i = np.empty(F.shape[:-1] + (N_COILS,))
        root = np.sqrt(np.abs(F))                      # sqrt|F|, then to the pulling coil
        rp = root * (F > 0.0)
        i[..., 0::2] = rp * self.inv_sqrt_k[0::2] * gaps[..., 0::2]
        i[..., 1::2] = (root - rp) * self.inv_sqrt_k[1::2] * gaps[..., 1::2]
        return i

    def smooth_coil_forces(self, pair_forces: Array, bias_current: float) -> Array:
        """Coil forces of a differentiable split of the pair forces with bias (replaces (8)).

        For the voltage-controlled system the right-hand side of (8) must be differentiable at
        ``F = 0`` (paper section 6).  With ``f0 = 2 k_p i_b^2 / sigma_p^2`` (``i_b`` the bias
        current) and ``x = F / f0`` each pair is split as::

            F_n = f0 (2 - x)^2 / 8   for |x| <= 2,   0 for x >= 2,   -F for x <= -2,
            F_p = F + F_n.

        Properties: ``F_p - F_n = F`` exactly; ``F_p, F_n >= 0``; both are continuously
        differentiable in ``F`` (C^1; the second derivative jumps at ``|F| = 2 f0``); at ``F = 0``
        both coils carry ``f0/2``, i.e. the bias current ``i_b`` at the centred gap; for
        ``|F| >= 2 f0 = 4 k i_b^2/sigma^2`` only the coil pulling in the force direction is on,
        as with (8); ``i_b -> 0`` recovers (8).  The currents ``i = sqrt(F_c/k_c) (sigma_c - s_c)``
        are continuous with a kink where the opposite coil switches off.

        Parameters
        ----------
        pair_forces : array, shape (..., 5)
        bias_current : float
            ``i_b`` [A], >= 0.

        Returns
        -------
        ndarray, shape (..., 10)
            Coil forces ``F_c >= 0``.
        """
        F = np.asarray(pair_forces, dtype=float)
        f0 = 2.0 * self.k[0::2] * (bias_current / self.sigma[0::2]) ** 2
        rows = np.ascontiguousarray(F.reshape(-1, N_PAIRS))
        out = np.empty((rows.shape[0], N_COILS))
        smooth_split(rows, f0, out)                         # compiled (maglev_shaft.kernels)
        return out.reshape(F.shape[:-1] + (N_COILS,))

    def currents_for_coil_forces(self, coil_forces: Array, gaps: Array) -> Array:
        """Invert the force law (2): ``i_c = sqrt(F_c / k_c) (sigma_c - s_c)`` for ``F_c >= 0``."""
        return np.sqrt(np.asarray(coil_forces) / self.k) * gaps

    # ------------------------------------------------------------------ sensors (4)
    def sensor_outputs(self, q: Array) -> Array:
        """Radial sensor signals ``(Y_mv, Y_mh, Z_mv, Z_mh)`` [m], eq. (4); shape (..., 4)."""
        p = self.params
        q = np.asarray(q)
        if q.ndim == 1:                  # one state (the plant's hot path): scalar arithmetic
            Y, Z, psi, theta = q[1:5].tolist()
            return np.array(_sensor_equations(p, Y, Z, psi, theta))
        return np.stack(_sensor_equations(p, q[..., 1], q[..., 2], q[..., 3], q[..., 4]), axis=-1)

    def sensor_values(self, Y: float, Z: float, psi: float, theta: float) -> list[float]:
        """:meth:`sensor_outputs` of one state as Python floats ``[Y_mv, Y_mh, Z_mv, Z_mh]``, eq. (4)."""
        return _sensor_equations(self.params, Y, Z, psi, theta)  # type: ignore[return-value]

    def coordinates_from_sensors(self, Y_mv: float, Y_mh: float, Z_mv: float, Z_mh: float
                                 ) -> tuple[float, float, float, float]:
        """Solve the sensor equations (4) for ``(Y, Z, psi, theta)``."""
        return sensor_coordinates(Y_mv, Y_mh, Z_mv, Z_mh, self.params.l_mv, self.params.l_mh)

    # ------------------------------------------------------------------ energy
    def joule_power(self, i: Array) -> float:
        """Joule losses ``sum_c R_c i_c^2`` [W]."""
        return float(np.dot(self.R, np.asarray(i) ** 2))

    def hover_currents(self) -> Array:
        """Currents of (5) and (8) that hold the shaft at rest at the centre against gravity."""
        F, _ = self.pair_forces_for_accelerations(np.zeros(N_Q), 0.0, 0.0, 0.0, 0.0)
        return self.currents_for_pair_forces(F, self.sigma.copy())

