"""Backup (touchdown) bearings: the shaft cannot pass the touchdown clearance.

Not part of the paper's model; needed so that a simulation that loses levitation keeps
running instead of evaluating the force law (2) at a closed air gap.

Contact model
-------------
A stiff, damped, one-sided stop (Kelvin-Voigt with no adhesion) at each bearing plane:

* radial, planes ``v`` and ``h``: with the plane displacement ``(y, z) = (s_.y,p, s_.z,p)`` of
  eq. (3) and ``r = |(y, z)|``, the penetration ``d = r - c_r`` gives the normal force
  ``F_n = max(0, k_td d + d_td d')`` pointing back to the centre;
* axial: ``d = |X| - c_a``, same law along ``x``.

The contact forces enter the equations of motion (1) exactly like the magnetic pair forces
(same lever arms), so there is one rigid-body model.  Friction in the contact and the spin-up
of the backup bearing are not modelled (a simplification: a touchdown here stops the radial
motion but does not brake the spin).

Defaults: ``k_td = 2e8 N/m`` (a steel touchdown ring), ``d_td = 1.5e4 N s/m``.  The stop must
be stiffer than the magnetic pull rises when it closes the gap: with the gap ``g0 = sigma - c_r``
left at the stop, a coil current ``i`` is held only if ``i <= sqrt(4 k_td g0^3 / (27 k))``,
i.e. up to about 11 A for the radial coils here (above the 8 A current limit).  With half the
shaft mass on one plane the contact frequency is about 8200 rad/s, the damping ratio about
0.3 and the resting penetration under gravity about 0.16 um.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .model import ShaftModel
from .parameters import ParameterError

__all__ = ["BackupBearings", "BACKUP_SPECS"]

#: (name, default, unit, description) of the backup-bearing parameters.
BACKUP_SPECS: tuple[tuple[str, float, str, str], ...] = (
    ("clearance_radial", 0.25e-3, "m", "radial touchdown clearance of the backup bearings at the bearing planes"),
    ("clearance_axial", 0.30e-3, "m", "axial touchdown clearance of the backup bearing"),
    ("k_td", 2.0e8, "N/m", "contact stiffness of the backup bearings (stiff damped stop)"),
    ("d_td", 1.5e4, "N.s/m", "contact damping of the backup bearings"),
)


_NO_CONTACT = np.zeros(5)
_NO_CONTACT.flags.writeable = False


@dataclass(frozen=True)
class BackupBearings:
    """Touchdown clearances and contact law of the backup bearings (see module docstring)."""

    clearance_radial: float = 0.25e-3
    clearance_axial: float = 0.30e-3
    k_td: float = 2.0e8
    d_td: float = 1.5e4

    def validate(self, model: ShaftModel) -> None:
        """Check values and that the clearance keeps every magnetic air gap open.

        Raises
        ------
        ParameterError
        """
        for name, value in (("clearance_radial", self.clearance_radial),
                            ("clearance_axial", self.clearance_axial),
                            ("k_td", self.k_td), ("d_td", self.d_td)):
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(f"parameter {name} = {value!r} must be finite and > 0")
        radial_sigma = float(np.min(model.sigma[2:]))
        axial_sigma = float(np.min(model.sigma[:2]))
        if self.clearance_radial >= radial_sigma:
            raise ParameterError(
                f"clearance_radial = {self.clearance_radial} m must be smaller than the radial "
                f"air gaps sigma ({radial_sigma} m): the shaft would touch a magnet first")
        if self.clearance_axial >= axial_sigma:
            raise ParameterError(
                f"clearance_axial = {self.clearance_axial} m must be smaller than the axial "
                f"air gaps sigma ({axial_sigma} m)")

    def plane_displacements(self, model: ShaftModel, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(X, y_v, y_h, z_v, z_h)``: displacements at the bearing planes, eq. (3)."""
        return model.S[0::2] @ q

    def margins(self, model: ShaftModel, q: NDArray[np.float64]) -> tuple[float, float, float]:
        """Distances [m] to contact ``(axial, plane v, plane h)``; negative while in contact."""
        s = self.plane_displacements(model, q).tolist()
        return (self.clearance_axial - abs(s[0]),
                self.clearance_radial - math.hypot(s[1], s[3]),
                self.clearance_radial - math.hypot(s[2], s[4]))

    def in_contact(self, s: list[float]) -> bool:
        """Whether the coil displacements ``s`` (eq. (3), all ten, as a list) put any bearing
        plane beyond its clearance (the cheap test of the plant's hot path)."""
        cr2 = self.clearance_radial * self.clearance_radial
        return (abs(s[0]) > self.clearance_axial or s[2] * s[2] + s[6] * s[6] > cr2
                or s[4] * s[4] + s[8] * s[8] > cr2)

    def contact_pair_forces(self, model: ShaftModel, q: NDArray[np.float64],
                            v: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """Contact forces as equivalent pair forces ``(F_x, F_vy, F_hy, F_vz, F_hz)`` [N].

        Returns
        -------
        forces : ndarray, shape (5,)
            Read-only zeros when there is no contact.
        touching : bool
            True while any plane penetrates its clearance.
        """
        s = (q @ model.ST[:, 0::2]).tolist()
        if (abs(s[0]) <= self.clearance_axial
                and s[1] * s[1] + s[3] * s[3] <= self.clearance_radial ** 2
                and s[2] * s[2] + s[4] * s[4] <= self.clearance_radial ** 2):
            return _NO_CONTACT, False
        sd = (v @ model.ST[:, 0::2]).tolist()
        F = np.zeros(5)
        touching = False
        # axial stop
        d = abs(s[0]) - self.clearance_axial
        if d > 0.0:
            touching = True
            sign = 1.0 if s[0] > 0.0 else -1.0
            fn = self.k_td * d + self.d_td * sign * sd[0]
            if fn > 0.0:
                F[0] = -sign * fn
        # radial stops at planes v (y index 1, z index 3) and h (y index 2, z index 4)
        for iy, iz in ((1, 3), (2, 4)):
            r = math.hypot(s[iy], s[iz])
            d = r - self.clearance_radial
            if d > 0.0:
                touching = True
                ny, nz = s[iy] / r, s[iz] / r
                fn = self.k_td * d + self.d_td * (ny * sd[iy] + nz * sd[iz])
                if fn > 0.0:
                    F[iy] = -fn * ny
                    F[iz] = -fn * nz
        return F, touching
