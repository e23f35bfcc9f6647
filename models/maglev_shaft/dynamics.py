"""The plant's right-hand side: free flight, backup-bearing contact and amplifier lag in one.

State ``x = (q, v)`` (12 values) or, with coil voltages as inputs, ``(q, v, Psi)`` (22 values:
the flux linkages as states, eqs. (31)-(33)).  Inputs held over a communication step are
packed by :data:`INPUTS`.  ``m`` is the packed model (:data:`~maglev_shaft.layout.MODEL`,
with the plant's extras).
"""
from __future__ import annotations

import math

from ._jit import njit
from .arrays import Array
from .contact import beyond_clearance, contact_pair_forces
from .geometry import air_gaps
from .layout import MODEL, Layout
from .magnetics import coil_force, flux_rate, pair_forces_from_flux
from .rigid_body import accelerations, unbalance_force
from .status import CONTACT, GAP_CLOSED, OK

__all__ = ["INPUTS", "RHS_WORK", "amplifier_current", "shaft_rhs"]


#: inputs held over a communication step: coil currents (limited commands) or voltages, the
#: motor torque, the external force at G, the amplifier currents at the start of the step
INPUTS = Layout("inputs", [("coil", 10), ("D_phi", 1), ("F_dist", 3), ("i_amp", 10)])

_COIL, _D_PHI, _F_DIST, _I_AMP = INPUTS.offsets("coil", "D_phi", "F_dist", "i_amp")
#: scratch space of :func:`shaft_rhs` (allocated once by the caller)
RHS_WORK = Layout("rhs_work", [("gaps", 10), ("F", 5), ("contact", 5), ("F_ext", 3)])
_W_GAPS, _W_F, _W_FC, _W_FEXT = RHS_WORK.offsets("gaps", "F", "contact", "F_ext")
_MASS, _THETA1, _K, _R, _UNB_E, _UNB_ANGLE, _AMP_TAU, _VOLTAGE = MODEL.offsets(
    "m", "Theta1", "k", "R", "unbalance_e", "unbalance_angle", "amp_tau", "voltage")


@njit
def amplifier_current(command, i_start, tau, time_constant):
    """Current of a first-order amplifier ``i' = (i_cmd - i)/T`` ``tau`` after ``i_start`` under
    a held command: ``i_cmd + (i_start - i_cmd) exp(-tau/T)``; ``T = 0`` is ideal (``i_cmd``)."""
    if time_constant > 0.0:
        return command + (i_start - command) * math.exp(-tau / time_constant)
    return command


@njit
def shaft_rhs(m: Array, x: Array, u: Array, tau: float, dx: Array, work: Array) -> int:
    """State derivative ``dx`` of the shaft at ``tau`` after the start of the step.

    Eq. (3) gaps; eq. (2) forces of the coil currents (:func:`amplifier_current` of the held
    commands) or, with voltages in, of the flux states ``Psi^2/(4k)`` (32); backup-bearing
    contact forces where a plane is beyond its clearance (:mod:`maglev_shaft.contact`); the
    equations of motion (1) with the external force and the static unbalance; with voltages in,
    the flux law (33).  Returns :data:`~maglev_shaft.status.OK`,
    :data:`~maglev_shaft.status.CONTACT` (``dx`` includes the contact forces) or
    :data:`~maglev_shaft.status.GAP_CLOSED` (``dx`` undefined).  ``work``: scratch space of
    :data:`RHS_WORK`.
    """
    q = x[0:6]
    v = x[6:12]
    gaps = work[_W_GAPS:_W_GAPS + 10]
    air_gaps(m, q, gaps)
    F = work[_W_F:_W_F + 5]
    voltage = m[_VOLTAGE] != 0.0
    if voltage:
        pair_forces_from_flux(m, x[12:22], F)
    else:
        T = m[_AMP_TAU]
        for j in range(5):
            cp, cn = 2 * j, 2 * j + 1
            ip = amplifier_current(u[_COIL + cp], u[_I_AMP + cp], tau, T)
            i_n = amplifier_current(u[_COIL + cn], u[_I_AMP + cn], tau, T)
            F[j] = coil_force(m[_K + cp], ip, gaps[cp]) - coil_force(m[_K + cn], i_n, gaps[cn])
    status = OK
    if beyond_clearance(m, q):
        for c in range(10):
            if not gaps[c] > 0.0:
                return GAP_CLOSED
        Fc = work[_W_FC:_W_FC + 5]
        if contact_pair_forces(m, q, v, Fc):
            status = CONTACT
        for j in range(5):
            F[j] += Fc[j]
    F_ext = work[_W_FEXT:_W_FEXT + 3]
    for j in range(3):
        F_ext[j] = u[_F_DIST + j]
    D_phi = u[_D_PHI]
    if m[_UNB_E] > 0.0:
        fy, fz = unbalance_force(m[_MASS], m[_UNB_E], m[_UNB_ANGLE], x[5], x[11], D_phi / m[_THETA1])
        F_ext[1] += fy
        F_ext[2] += fz
    for j in range(6):
        dx[j] = v[j]
    accelerations(m, q, v, F, D_phi, F_ext, dx[6:12])
    if voltage:
        for c in range(10):
            dx[12 + c] = flux_rate(u[_COIL + c], m[_R + c], m[_K + c], x[12 + c], gaps[c])
    return status
