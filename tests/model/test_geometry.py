"""maglev_shaft.geometry: air gaps, eq. (3), and sensor outputs, eq. (4)."""
from __future__ import annotations

import numpy as np
import pytest
from hand_model import L_FH, L_MH, L_MV, SIGMA_AXIAL, SIGMA_RADIAL, random_state

from maglev_shaft import COILS, AirGapClosedError, ShaftModel, ShaftParameters


def test_gap_geometry_against_eq_3() -> None:
    rng = np.random.default_rng(3)
    p = ShaftParameters().with_values(l_fv=0.09, l_fh=0.15, sigma_vz_n=0.6e-3, sigma_x_p=1.1e-3)
    model = ShaftModel(p)
    for _ in range(20):
        q, _ = random_state(rng)
        X, Y, Z, psi, theta = q[:5]
        s_hand = {
            "x_p": X, "x_n": -X,
            "vy_p": Y + 0.09 * theta, "vy_n": -(Y + 0.09 * theta),
            "hy_p": Y - 0.15 * theta, "hy_n": -(Y - 0.15 * theta),
            "vz_p": Z - 0.09 * psi, "vz_n": -(Z - 0.09 * psi),
            "hz_p": Z + 0.15 * psi, "hz_n": -(Z + 0.15 * psi),
        }
        s = model.displacements(q)
        gaps = model.air_gaps(q)
        for n, c in enumerate(COILS):
            sigma = {"vz_n": 0.6e-3, "x_p": 1.1e-3, "x_n": SIGMA_AXIAL}.get(c, SIGMA_RADIAL)
            assert s[n] == pytest.approx(s_hand[c], rel=1e-12, abs=1e-18), c
            assert gaps[n] == pytest.approx(sigma - s_hand[c], rel=1e-12), c
        # the spin angle phi does not move any gap
        q2 = q.copy()
        q2[5] += 1.234
        np.testing.assert_array_equal(model.displacements(q2), s)


def test_sensor_outputs_against_eq_4_and_inverse(model: ShaftModel) -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, _ = random_state(rng)
        X, Y, Z, psi, theta = q[:5]
        expected = [Y + L_MV * theta, Y - L_MH * theta, Z - L_MV * psi, Z + L_MH * psi]
        out = model.sensor_outputs(q)
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-18)
        Y2, Z2, psi2, theta2 = model.coordinates_from_sensors(*out)
        np.testing.assert_allclose([Y2, Z2], [Y, Z], rtol=0, atol=1e-18)
        np.testing.assert_allclose([psi2, theta2], [psi, theta], rtol=1e-12, atol=1e-18)
    # vectorised over leading axes
    qs = np.stack([random_state(rng)[0] for _ in range(5)])
    np.testing.assert_allclose(model.sensor_outputs(qs), [model.sensor_outputs(q) for q in qs], rtol=1e-15)


def test_checked_air_gaps_raises_for_closed_gap(model: ShaftModel) -> None:
    q = np.zeros(6)
    np.testing.assert_allclose(model.checked_air_gaps(q), [SIGMA_AXIAL] * 2 + [SIGMA_RADIAL] * 8)
    q[1] = SIGMA_RADIAL                 # Y = sigma closes the gap of vy_p and hy_p exactly
    with pytest.raises(AirGapClosedError, match="vy_p|hy_p"):
        model.checked_air_gaps(q)
    q = np.zeros(6)
    q[2] = -0.7e-3                      # Z beyond sigma in the negative direction: vz_n, hz_n
    with pytest.raises(AirGapClosedError, match="vz_n|hz_n"):
        model.checked_air_gaps(q)
    q = np.zeros(6)
    q[4] = SIGMA_RADIAL / L_FH * 1.01   # tilt: s_hy,n = l_fh theta > sigma closes hy_n only
    with pytest.raises(AirGapClosedError, match="hy_n"):
        model.checked_air_gaps(q)
    q = np.zeros(6)
    q[0] = 1.2e-3                       # axial
    with pytest.raises(AirGapClosedError, match="x_p"):
        model.checked_air_gaps(q)
    q = np.zeros(6)
    q[1] = float("nan")
    with pytest.raises(AirGapClosedError):
        model.checked_air_gaps(q)
