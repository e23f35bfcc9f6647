"""maglev_shaft.rigid_body: eqs. (1a)-(1f), the bearing accelerations."""
from __future__ import annotations

import numpy as np
from hand_model import L_FH, L_FV, THETA2, G, M

from maglev_shaft import ShaftModel


def test_bearing_accelerations_lever_arms_by_hand(model: ShaftModel) -> None:
    F = np.array([1.0, 2.0, 3.0, 5.0, 7.0])     # (F_x, F_vy, F_hy, F_vz, F_hz)
    X = 1e-4
    a = model.bearing_accelerations(X, F)
    Q = [1.0, 5.0, 12.0, -(L_FV - X) * 5.0 + (L_FH + X) * 7.0, (L_FV - X) * 2.0 - (L_FH + X) * 3.0]
    expected = [Q[0] / M, Q[1] / M - G, Q[2] / M, Q[3] / THETA2, Q[4] / THETA2]
    np.testing.assert_allclose(a, expected, rtol=1e-14)
