"""The shaft model of section 2 for one parameter set: the packed form the compiled code reads
and array views of the equations for plots and tests.

Every equation lives once, as a scalar function in the module named by what it holds:

=========================  ==========================================================
:mod:`.geometry`           gaps (3), sensors (4) and their inverse
:mod:`.magnetics`          force law (2), flux linkage (32), flux dynamics (31)/(33)
:mod:`.rigid_body`         equations of motion (1), the inverse (5), unbalance
:mod:`.allocation`         coil currents for pair forces (8), the smooth split (section 6)
:mod:`.contact`            backup bearings (not in the paper)
:mod:`.amplifier`          slew limit and PWM ripple of the amplifiers (not in the paper)
:mod:`.filters`            eddy-current lag, anti-aliasing filter (not in the paper)
:mod:`.dynamics`           the plant's right-hand side (free flight, contact, amplifier lag)
=========================  ==========================================================

The methods of :class:`ShaftModel` call those functions: elementwise ones on whole arrays
(uncompiled, ``fn.py_func``), the others row by row.  No equation is written here.

Conventions
-----------
Generalized coordinates ``q = (X, Y, Z, psi, theta, phi)`` and velocities
``v = (X', Y', Z', psi', theta', omega)``; the mechanical state is ``(q, v)`` (12 values).
Coil quantities are ordered as :data:`~maglev_shaft.parameters.COILS`, pair quantities as
:data:`~maglev_shaft.parameters.PAIRS`.  Functions accept extra leading axes wherever noted.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from . import allocation, geometry, magnetics, rigid_body
from .arrays import Array
from .layout import MODEL
from .parameters import COILS, PAIRS, ShaftParameters
from .status import AirGapClosedError

__all__ = ["AirGapClosedError", "GAP_FLOOR", "ShaftModel", "Q_INDEX", "N_Q", "N_COILS", "N_PAIRS"]


#: Index of each generalized coordinate in ``q`` (and of its rate in ``v``).
Q_INDEX = {"X": 0, "Y": 1, "Z": 2, "psi": 3, "theta": 4, "phi": 5}
N_Q = 6
N_COILS = len(COILS)
N_PAIRS = len(PAIRS)
#: Default ``floor`` of :meth:`ShaftModel.bounded_air_gaps` (fraction of ``sigma``).
GAP_FLOOR = 0.05


def _rows(arr: Any, width: int) -> Array:
    """``arr`` as contiguous rows of ``width`` (a view of one row for 1-D input)."""
    return np.ascontiguousarray(np.asarray(arr, dtype=float).reshape(-1, width))


def _per_row(X: Any, n: int) -> Array:
    return np.broadcast_to(np.asarray(X, dtype=float).reshape(-1), (n,))


@dataclass(frozen=True)
class ShaftModel:
    """The shaft model of section 2 for one parameter set.

    Parameters
    ----------
    params : ShaftParameters
        Physical parameters (already validated).

    Attributes
    ----------
    packed : ndarray
        The parameters in the layout :data:`~maglev_shaft.layout.MODEL` (plant extras zero).
    k, sigma, R : ndarray, shape (10,)
        Per-coil parameters as arrays.
    """

    params: ShaftParameters
    # derived from params (so neither compared nor shown): equality and repr are those of params
    k: Array = field(init=False, repr=False, compare=False)
    sigma: Array = field(init=False, repr=False, compare=False)
    R: Array = field(init=False, repr=False, compare=False)
    packed: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        p = self.params
        object.__setattr__(self, "k", np.array(p.k))
        object.__setattr__(self, "sigma", np.array(p.sigma))
        object.__setattr__(self, "R", np.array(p.R))
        object.__setattr__(self, "packed", self.packed_with())

    def packed_with(self, **extras: float | Sequence[float] | Array) -> Array:
        """The packed model with some of the plant's extras of the layout set."""
        p = self.params
        return MODEL.pack({"m": p.m, "Theta1": p.Theta1, "Theta2": p.Theta2, "l_fv": p.l_fv, "l_fh": p.l_fh,
                           "l_mv": p.l_mv, "l_mh": p.l_mh, "g": (p.g_x, p.g_y, p.g_z), "k": p.k,
                           "sigma": p.sigma, "R": p.R, **extras})

    @property
    def S(self) -> Array:
        """The gap geometry (3) as the 10 x 6 matrix ``s = S q``: :meth:`displacements` of the
        unit coordinates (eq. (3) is linear in ``q``)."""
        return self.displacements(np.eye(N_Q)).T

    @property
    def gravity(self) -> Array:
        """``(g_x, g_y, g_z, 0, 0)``: gravity in the order of :meth:`bearing_accelerations`."""
        p = self.params
        return np.array([p.g_x, p.g_y, p.g_z, 0.0, 0.0])

    # ------------------------------------------------------------------ geometry (3)
    def displacements(self, q: Array) -> Array:
        """Displacements ``s_c`` of the ten coils, eq. (3) (:func:`maglev_shaft.geometry.bearing_displacements`,
        :func:`maglev_shaft.geometry.pair_displacements`); ``q`` shape (..., 6) -> (..., 10)."""
        q = np.asarray(q, dtype=float)
        pair = geometry.pair_displacements.py_func
        if q.ndim == 1:               # one state (the plants' outputs): the function on Python floats
            sp = geometry.bearing_displacements.py_func(*q[:5].tolist(), self.params.l_fv, self.params.l_fh)
            return np.array([v for x in sp for v in pair(x)])
        sp = geometry.bearing_displacements.py_func(q[..., 0], q[..., 1], q[..., 2], q[..., 3], q[..., 4],
                                                    self.params.l_fv, self.params.l_fh)
        out = np.empty(q.shape[:-1] + (N_COILS,))
        for j in range(N_PAIRS):
            out[..., 2 * j], out[..., 2 * j + 1] = pair(sp[j])
        return out

    def air_gaps(self, q: Array) -> Array:
        """Air gaps ``sigma_c - s_c`` [m] of the ten coils, eqs. (2)-(3)
        (:func:`maglev_shaft.geometry.air_gap`); shape (..., 10)."""
        return geometry.air_gap.py_func(self.sigma, self.displacements(q))

    def checked_air_gaps(self, q: Array) -> Array:
        """:meth:`air_gaps`, raising :class:`AirGapClosedError` (naming the coil) where one is closed."""
        gaps = self.air_gaps(q)
        if not gaps.min() > 0.0:                        # also catches NaN
            flat = np.atleast_2d(gaps)
            c = int(np.argmin(flat.min(axis=0)))
            raise AirGapClosedError(
                f"air gap of coil {COILS[c]} closed (sigma - s = {flat[:, c].min():.3e} m)")
        return gaps

    def bounded_air_gaps(self, q: Array, floor: float = GAP_FLOOR) -> Array:
        """Air gaps for a *predicted* position (:func:`maglev_shaft.geometry.bounded_air_gaps`),
        row by row.

        Raises
        ------
        AirGapClosedError
            For a non-finite position.
        """
        rows = _rows(q, N_Q)
        out = np.empty((rows.shape[0], N_COILS))
        for r in range(rows.shape[0]):
            if not geometry.bounded_air_gaps(self.packed, rows[r], floor, out[r]):
                raise AirGapClosedError("non-finite predicted position")
        return out.reshape(np.shape(q)[:-1] + (N_COILS,))

    # ------------------------------------------------------------------ magnetics (2), (31)-(33)
    def coil_forces(self, i: Array, gaps: Array) -> Array:
        """Coil forces [N] of the force law (2) (:func:`maglev_shaft.magnetics.coil_force`)."""
        return magnetics.coil_force.py_func(self.k, np.asarray(i, dtype=float), gaps)

    def flux_from_current(self, i: Array, gaps: Array) -> Array:
        """Flux linkages [V s], eq. (32)."""
        return magnetics.flux_from_current.py_func(self.k, np.asarray(i, dtype=float), gaps)

    def current_from_flux(self, psi: Array, gaps: Array) -> Array:
        """Coil currents [A], eq. (32) solved for ``i``."""
        return magnetics.current_from_flux.py_func(self.k, np.asarray(psi, dtype=float), gaps)

    def coil_forces_from_flux(self, psi: Array) -> Array:
        """Coil forces ``Psi^2/(4 k)`` [N], eqs. (2) and (32)."""
        return magnetics.force_from_flux.py_func(self.k, np.asarray(psi, dtype=float))

    def flux_rate(self, psi: Array, u: Array, gaps: Array) -> Array:
        """Flux derivative [V], eq. (33)."""
        return magnetics.flux_rate.py_func(np.asarray(u, dtype=float), self.R, self.k,
                                           np.asarray(psi, dtype=float), gaps)

    def flux_decay_rate(self, gaps: Array) -> Array:
        """Rate ``R (sigma - s)/(2 k)`` [1/s] of the linear flux ODE (33)."""
        return magnetics.flux_decay_rate.py_func(self.R, self.k, np.asarray(gaps, dtype=float))

    def flux_transition(self, gaps: Array, h: float) -> tuple[Array, Array]:
        """``A, B`` (n x 10) of :func:`maglev_shaft.magnetics.flux_transition_grid` for the air
        gaps (n x 10) on a grid of spacing ``h``."""
        rho = np.ascontiguousarray(self.flux_decay_rate(gaps), dtype=float)
        A = np.empty_like(rho)
        B = np.empty_like(rho)
        magnetics.flux_transition_grid(rho, float(h), A, B)
        return A, B

    def pair_forces(self, coil_forces: Array) -> Array:
        """Pair forces ``F_p - F_n`` [N] in :data:`PAIRS` order, eq. (1)
        (:func:`maglev_shaft.magnetics.pair_force`); shape (..., 5)."""
        f = np.asarray(coil_forces)
        return magnetics.pair_force.py_func(f[..., 0::2], f[..., 1::2])

    # ------------------------------------------------------------------ rigid body (1), (5)
    def bearing_accelerations(self, X: Array | float, pair_forces: Array) -> Array:
        """``(a_x, a_y, a_z, a_psi, a_theta)`` of the pair forces and gravity, eq. (5) without
        the gyroscopic terms (:func:`maglev_shaft.rigid_body.bearing_accelerations`); (..., 5)."""
        F = _rows(pair_forces, N_PAIRS)
        Xs = _per_row(X, F.shape[0])
        out = np.empty((F.shape[0], 5))
        for r in range(F.shape[0]):
            rigid_body.bearing_accelerations(self.packed, F[r], float(Xs[r]), out[r])
        return out.reshape(np.shape(pair_forces))

    def accelerations(self, q: Array, v: Array, pair_forces: Array, D_phi: float,
                      F_dist: Array | None = None) -> Array:
        """Second derivatives of ``q`` by (1a)-(1f) (:func:`maglev_shaft.rigid_body.accelerations`)."""
        out = np.empty(N_Q)
        F_ext = np.zeros(3) if F_dist is None else np.asarray(F_dist, dtype=float)
        rigid_body.accelerations(self.packed, np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                                 np.asarray(pair_forces, dtype=float), float(D_phi), F_ext, out)
        return out

    def pair_forces_for_accelerations(self, a: Array, X: Array | float, omega: Array | float,
                                      psi_dot: Array | float, theta_dot: Array | float
                                      ) -> tuple[Array, Array]:
        """Solve (5) for the pair forces and the motor torque, row by row.

        Parameters
        ----------
        a : array, shape (..., 6)
            Auxiliary accelerations ``(a_x, a_y, a_z, alpha_psi, alpha_theta, alpha_phi)``.
        X, omega, psi_dot, theta_dot : float or array, shape (...)

        Returns
        -------
        pair_forces : ndarray, shape (..., 5)
        D_phi : ndarray, shape (...)
        """
        rows = _rows(a, N_Q)
        n = rows.shape[0]
        Xs, omegas, psi_dots, theta_dots = (_per_row(c, n) for c in (X, omega, psi_dot, theta_dot))
        F = np.empty((n, N_PAIRS))
        D = np.empty(n)
        for r in range(n):
            D[r] = rigid_body.pair_forces_for_accelerations(self.packed, rows[r], float(Xs[r]), float(omegas[r]),
                                                            float(psi_dots[r]), float(theta_dots[r]), F[r])
        lead = np.shape(a)[:-1]
        return F.reshape(lead + (N_PAIRS,)), D.reshape(lead)

    # ------------------------------------------------------------------ allocation (8)
    def currents_for_pair_forces(self, pair_forces: Array, gaps: Array) -> Array:
        """Coil currents (8) with one coil per pair energized, row by row; shape (..., 10)."""
        F = _rows(pair_forces, N_PAIRS)
        G = _rows(np.broadcast_to(gaps, np.shape(pair_forces)[:-1] + (N_COILS,)), N_COILS)
        out = np.empty((F.shape[0], N_COILS))
        for r in range(F.shape[0]):
            allocation.currents_for_pair_forces(self.packed, F[r], G[r], out[r])
        return out.reshape(np.shape(pair_forces)[:-1] + (N_COILS,))

    def smooth_force_floor(self, bias_current: float) -> Array:
        """``f0 = 2 k_p i_b^2/sigma_p^2`` per pair of :func:`maglev_shaft.allocation.smooth_split`
        (:func:`maglev_shaft.allocation.smooth_force_floor`)."""
        return allocation.smooth_force_floor.py_func(self.k[0::2], bias_current, self.sigma[0::2])

    def smooth_coil_forces(self, pair_forces: Array, bias_current: float) -> Array:
        """Coil forces of the differentiable split with bias current ``i_b`` (replaces (8)),
        :func:`maglev_shaft.allocation.smooth_split`; shape (..., 10)."""
        F = _rows(pair_forces, N_PAIRS)
        f0 = self.smooth_force_floor(bias_current)
        out = np.empty((F.shape[0], N_COILS))
        for r in range(F.shape[0]):
            allocation.smooth_split_pairs(F[r], f0, out[r])
        return out.reshape(np.shape(pair_forces)[:-1] + (N_COILS,))

    def currents_for_coil_forces(self, coil_forces: Array, gaps: Array) -> Array:
        """The force law (2) solved for the currents, ``i = sqrt(F/k) (sigma - s)``."""
        return allocation.current_for_force.py_func(self.k, np.asarray(coil_forces, dtype=float), gaps)

    # ------------------------------------------------------------------ sensors (4)
    def sensor_outputs(self, q: Array) -> Array:
        """Radial sensor signals ``(Y_mv, Y_mh, Z_mv, Z_mh)`` [m], eq. (4); shape (..., 4)."""
        q = np.asarray(q, dtype=float)
        p = self.params
        if q.ndim == 1:
            return np.array(self.sensor_values(*q[1:5].tolist()))
        return np.stack(geometry.sensor_signals.py_func(q[..., 1], q[..., 2], q[..., 3], q[..., 4],
                                                        p.l_mv, p.l_mh), axis=-1)

    def sensor_values(self, Y: float, Z: float, psi: float, theta: float) -> list[float]:
        """:meth:`sensor_outputs` of one state as Python floats ``[Y_mv, Y_mh, Z_mv, Z_mh]``, eq. (4)."""
        return list(geometry.sensor_signals.py_func(Y, Z, psi, theta, self.params.l_mv, self.params.l_mh))

    def coordinates_from_sensors(self, Y_mv: float, Y_mh: float, Z_mv: float, Z_mh: float
                                 ) -> tuple[float, float, float, float]:
        """Solve the sensor equations (4) for ``(Y, Z, psi, theta)``."""
        return geometry.sensor_coordinates.py_func(Y_mv, Y_mh, Z_mv, Z_mh, self.params.l_mv, self.params.l_mh)

    # ------------------------------------------------------------------ energy
    def joule_power(self, i: Array) -> float:
        """Joule losses ``sum_c R_c i_c^2`` [W]."""
        return float(magnetics.joule_losses.py_func(self.R, np.asarray(i, dtype=float)))

    def hover_currents(self) -> Array:
        """Currents of (5) and (8) that hold the shaft at rest at the centre against gravity."""
        F, _ = self.pair_forces_for_accelerations(np.zeros(N_Q), 0.0, 0.0, 0.0, 0.0)
        return self.currents_for_pair_forces(F, self.sigma.copy())
