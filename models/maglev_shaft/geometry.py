"""Gap geometry (3) and sensors (4) of the levitated shaft.

Scalar functions (floats in, floats out; numpy arrays work too when called uncompiled, which
is how :class:`~maglev_shaft.model.ShaftModel` gives array views).  Coil quantities are in
the order of :data:`~maglev_shaft.parameters.COILS`: pair ``j`` is coil ``2 j`` (``p``) and
``2 j + 1`` (``n``); pairs are ``(x, vy, hy, vz, hz)``.
"""
from __future__ import annotations

import math

from ._jit import njit
from .arrays import Array
from .layout import MODEL

__all__ = ["POSITION_SENSORS", "RADIAL_SENSORS", "SENSOR_NAMES", "SENSOR_SIGNALS",
           "SENSOR_UNITS", "air_gap", "air_gaps",
           "bearing_displacements", "bounded_air_gaps", "coil_displacements", "pair_displacements",
           "sensor_coordinates", "sensor_runout", "sensor_signals"]

#: The measured signals ``(name, unit, description)``: outputs of the plant FMUs and inputs of
#: the controller FMUs of these names, in this order (axial position, the radial sensor signals
#: (4), spin rate and angle).
SENSOR_SIGNALS: tuple[tuple[str, str, str], ...] = (
    ("X", "m", "measured axial position X"),
    ("Y_mv", "m", "measured displacement in y at sensor plane v, Y_mv = Y + l_mv theta, eq. (4)"),
    ("Y_mh", "m", "measured displacement in y at sensor plane h, Y_mh = Y - l_mh theta, eq. (4)"),
    ("Z_mv", "m", "measured displacement in z at sensor plane v, Z_mv = Z - l_mv psi, eq. (4)"),
    ("Z_mh", "m", "measured displacement in z at sensor plane h, Z_mh = Z + l_mh psi, eq. (4)"),
    ("omega", "rad/s", "measured spin rate omega = phi'"),
    ("phi", "rad", "measured spin angle phi"),
)
#: the names of :data:`SENSOR_SIGNALS`
SENSOR_NAMES: tuple[str, ...] = tuple(name for name, _, _ in SENSOR_SIGNALS)
#: the unit of each of :data:`SENSOR_NAMES`
SENSOR_UNITS: tuple[str, ...] = tuple(unit for _, unit, _ in SENSOR_SIGNALS)
#: the position sensors of :data:`SENSOR_NAMES` (the first five)
POSITION_SENSORS: tuple[str, ...] = SENSOR_NAMES[:5]
#: the radial sensors of eq. (4), :func:`sensor_signals`
RADIAL_SENSORS: tuple[str, ...] = SENSOR_NAMES[1:5]


_L_FV, _L_FH, _SIGMA = MODEL.offsets("l_fv", "l_fh", "sigma")


@njit
def bearing_displacements(X, Y, Z, psi, theta, l_fv, l_fh):
    """Displacements of the ``p`` coils of the five pairs, eq. (3):
    ``(s_x,p, s_vy,p, s_hy,p, s_vz,p, s_hz,p) = (X, Y + l_fv theta, Y - l_fh theta,
    Z - l_fv psi, Z + l_fh psi)``; the ``n`` coil of each pair has ``s_n = -s_p``
    (:func:`pair_displacements`)."""
    return X, Y + l_fv * theta, Y - l_fh * theta, Z - l_fv * psi, Z + l_fh * psi


@njit
def pair_displacements(s_p):
    """Displacements ``(s_p, s_n)`` of the two coils of a pair, eq. (3): ``s_n = -s_p``."""
    return s_p, -s_p


@njit
def air_gap(sigma, s):
    """Air gap ``sigma - s`` [m] of a coil of nominal gap ``sigma`` at the displacement ``s``
    (3), the gap of the force law (2)."""
    return sigma - s


@njit
def coil_displacements(m: Array, q: Array, s: Array) -> None:
    """Displacements ``s_c`` of all ten coils (3) at the coordinates ``q`` into ``s``."""
    sp = bearing_displacements(q[0], q[1], q[2], q[3], q[4], m[_L_FV], m[_L_FH])
    for j in range(5):
        s[2 * j], s[2 * j + 1] = pair_displacements(sp[j])


@njit
def air_gaps(m: Array, q: Array, gaps: Array) -> None:
    """Air gaps ``sigma_c - s_c`` [m] of the ten coils, eqs. (2)-(3), into ``gaps``."""
    coil_displacements(m, q, gaps)
    for c in range(10):
        gaps[c] = air_gap(m[_SIGMA + c], gaps[c])


@njit
def bounded_air_gaps(m: Array, q: Array, floor: float, gaps: Array) -> bool:
    """Air gaps of a *predicted* position, each kept at least ``floor sigma_c``.

    A controller's prediction can place the shaft beyond a magnet, where (2) has no meaning
    (the real shaft is held by the backup bearings); bounding keeps the law defined, its
    currents then limited by the current limit.  When no gap is below ``floor min(sigma)``
    the gaps are left as they are.  Returns False for a non-finite position.
    """
    air_gaps(m, q, gaps)
    gmin = math.inf
    smin = math.inf
    for c in range(10):
        if not math.isfinite(gaps[c]):
            return False
        gmin = min(gmin, gaps[c])
        smin = min(smin, m[_SIGMA + c])
    if not gmin > floor * smin:
        for c in range(10):
            gaps[c] = max(gaps[c], floor * m[_SIGMA + c])
    return True


@njit
def sensor_signals(Y, Z, psi, theta, l_mv, l_mh):
    """Radial sensor signals (4): ``(Y_mv, Y_mh, Z_mv, Z_mh) = (Y + l_mv theta, Y - l_mh theta,
    Z - l_mv psi, Z + l_mh psi)``."""
    return Y + l_mv * theta, Y - l_mh * theta, Z - l_mv * psi, Z + l_mh * psi


@njit
def sensor_runout(a1, p1, a2, p2, phi):
    """Runout [m] of one displacement sensor at the rotor angle ``phi`` (not in the paper):
    ``a1 cos(phi + p1) + a2 cos(2 phi + p2)``, the 1x and 2x lines of the geometric and
    electrical runout of the sensor track (form error, eccentricity, inhomogeneous conductivity
    or permeability; Schweitzer & Maslen, "Magnetic Bearings", Springer 2009, chapter on
    sensors), added to the sensor signal (4)."""
    return a1 * math.cos(phi + p1) + a2 * math.cos(2.0 * phi + p2)


@njit
def sensor_coordinates(Y_mv, Y_mh, Z_mv, Z_mh, l_mv, l_mh):
    """The sensor equations (4) solved for ``(Y, Z, psi, theta)``."""
    L = l_mv + l_mh
    theta = (Y_mv - Y_mh) / L
    psi = (Z_mh - Z_mv) / L
    Y = (l_mh * Y_mv + l_mv * Y_mh) / L
    Z = (l_mh * Z_mv + l_mv * Z_mh) / L
    return Y, Z, psi, theta
