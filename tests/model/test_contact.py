"""maglev_shaft.contact: the backup bearings."""
from __future__ import annotations

import numpy as np
from hand_model import L_FH, L_FV

from maglev_shaft import BackupBearings, ShaftModel


def _contact(model: ShaftModel, b: BackupBearings, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, bool]:
    from maglev_shaft.contact import contact_pair_forces

    m = model.packed_with(clearance_radial=b.clearance_radial, clearance_axial=b.clearance_axial,
                          k_td=b.k_td, d_td=b.d_td)
    F = np.empty(5)
    touching = contact_pair_forces(m, q, v, F)
    return F, touching


def test_backup_contact_forces_by_hand(model: ShaftModel) -> None:
    b = BackupBearings()
    q = np.zeros(6)
    v = np.zeros(6)
    F, touching = _contact(model, b, q, v)
    assert not touching and not np.any(F)
    # plane v pushed down and sideways by d beyond the clearance, moving outward
    d = 2e-6
    ny, nz = -0.6, -0.8
    r = b.clearance_radial + d
    # Y, Z with theta, psi chosen so that plane h stays inside: pure offset of plane v
    # y_v = Y + l_fv theta, y_h = Y - l_fh theta -> y_h = 0 gives Y = l_fh theta
    theta = r * ny / (L_FV + L_FH)
    psi = -r * nz / (L_FV + L_FH)        # z_v = Z - l_fv psi, z_h = Z + l_fh psi = 0
    q = np.array([0.0, L_FH * theta, -L_FH * psi, psi, theta, 0.0])
    rate = 0.01                           # outward normal velocity of plane v
    v = np.array([0.0, L_FH * rate * ny / (L_FV + L_FH), -L_FH * (-rate * nz / (L_FV + L_FH)),
                  -rate * nz / (L_FV + L_FH), rate * ny / (L_FV + L_FH), 0.0])
    F, touching = _contact(model, b, q, v)
    assert touching
    fn = b.k_td * d + b.d_td * rate
    np.testing.assert_allclose(F, [0.0, -fn * ny, 0.0, -fn * nz, 0.0], rtol=1e-6, atol=1e-9)
