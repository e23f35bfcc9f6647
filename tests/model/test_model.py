"""Unit tests of the pure shaft model (maglev_shaft): eqs. (1)-(5), (8), (31)-(33).

Expected values are derived by hand in this file from docs/design.md section 3 (the equations)
and section 4 (the default parameters), never from running the code under test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_shaft import (
    COILS,
    N_COILS,
    PAIRS,
    AirGapClosedError,
    BackupBearings,
    ParameterError,
    ShaftModel,
    ShaftParameters,
)

G = 9.81
M = 6.0
THETA1, THETA2 = 3.0e-3, 5.5e-2
L_FV, L_FH = 0.11, 0.13
L_MV, L_MH = 0.135, 0.155
K_RADIAL, K_AXIAL = 3.8e-6, 9.5e-6
SIGMA_RADIAL, SIGMA_AXIAL = 0.5e-3, 1.0e-3
R_RADIAL, R_AXIAL = 1.0, 1.2


@pytest.fixture(scope="module")
def model() -> ShaftModel:
    return ShaftModel(ShaftParameters())


# ---------------------------------------------------------------------- hand-written equations
def hand_displacements(q: np.ndarray) -> dict[str, float]:
    """Eq. (3) of docs/design.md section 3, coil by coil."""
    X, Y, Z, psi, theta = q[:5]
    s = {
        "x_p": X, "x_n": -X,
        "vy_p": Y + L_FV * theta, "vy_n": -(Y + L_FV * theta),
        "hy_p": Y - L_FH * theta, "hy_n": -(Y - L_FH * theta),
        "vz_p": Z - L_FV * psi, "vz_n": -(Z - L_FV * psi),
        "hz_p": Z + L_FH * psi, "hz_n": -(Z + L_FH * psi),
    }
    return s


def hand_k_sigma(c: str) -> tuple[float, float]:
    return (K_AXIAL, SIGMA_AXIAL) if c.startswith("x") else (K_RADIAL, SIGMA_RADIAL)


def hand_accelerations(q: np.ndarray, v: np.ndarray, i: np.ndarray, D_phi: float) -> np.ndarray:
    """Eqs. (1)-(3) written out: coil forces, pair forces, rigid-body equations (1a)-(1f)."""
    s = hand_displacements(q)
    F = {}
    for c, ic in zip(COILS, i, strict=True):
        k, sigma = hand_k_sigma(c)
        F[c] = k * ic ** 2 / (sigma - s[c]) ** 2
    Fx = F["x_p"] - F["x_n"]
    Fvy, Fhy = F["vy_p"] - F["vy_n"], F["hy_p"] - F["hy_n"]
    Fvz, Fhz = F["vz_p"] - F["vz_n"], F["hz_p"] - F["hz_n"]
    X = q[0]
    psi_d, theta_d, omega = v[3], v[4], v[5]
    return np.array([
        Fx / M,
        (Fvy + Fhy) / M - G,
        (Fvz + Fhz) / M,
        (-(L_FV - X) * Fvz + (L_FH + X) * Fhz - THETA1 * omega * theta_d) / THETA2,
        ((L_FV - X) * Fvy - (L_FH + X) * Fhy + THETA1 * omega * psi_d) / THETA2,
        D_phi / THETA1,
    ])


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positions inside the backup clearances, random velocities, spin up to 1000 rad/s."""
    q = np.array([rng.uniform(-2.5e-4, 2.5e-4), rng.uniform(-1e-4, 1e-4), rng.uniform(-1e-4, 1e-4),
                  rng.uniform(-5e-4, 5e-4), rng.uniform(-5e-4, 5e-4), rng.uniform(-10, 10)])
    v = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                  rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-1000, 1000)])
    return q, v


# ---------------------------------------------------------------------- defaults (section 4)
def test_default_parameters_are_those_of_design_section_4() -> None:
    flat = ShaftParameters().to_flat()
    expected = {"m": M, "Theta1": THETA1, "Theta2": THETA2, "l_fv": L_FV, "l_fh": L_FH,
                "l_mv": L_MV, "l_mh": L_MH, "g_x": 0.0, "g_y": -G, "g_z": 0.0}
    for c in COILS:
        radial = not c.startswith("x")
        expected[f"k_{c}"] = K_RADIAL if radial else K_AXIAL
        expected[f"sigma_{c}"] = SIGMA_RADIAL if radial else SIGMA_AXIAL
        expected[f"R_{c}"] = R_RADIAL if radial else R_AXIAL
    assert flat == pytest.approx(expected, rel=1e-15)
    assert set(flat) == set(expected)
    b = BackupBearings()
    assert (b.clearance_radial, b.clearance_axial) == (0.25e-3, 0.30e-3)


def test_flat_round_trip_and_with_values() -> None:
    p = ShaftParameters().with_values(m=7.5, k_hz_n=4.0e-6)
    assert p.m == 7.5
    assert p.k[COILS.index("hz_n")] == 4.0e-6
    assert p.k[COILS.index("hz_p")] == K_RADIAL
    assert ShaftParameters.from_flat(p.to_flat()) == p


# ---------------------------------------------------------------------- hover, eqs. (5) and (8)
def test_models_compare_by_their_parameters() -> None:
    """The derived arrays (``k``, ``sigma``, ``R``, ``packed``) follow the parameters: two models
    of equal parameters are equal (and hash alike), other parameters make another model."""
    a, b = ShaftModel(ShaftParameters()), ShaftModel(ShaftParameters())
    assert a == b and hash(a) == hash(b)
    other = ShaftModel(ShaftParameters(m=7.0))
    assert a != other
    assert np.array_equal(a.packed, b.packed) and not np.array_equal(a.packed, other.packed)
    assert "packed" not in repr(a)


def test_hover_currents_by_hand(model: ShaftModel) -> None:
    i = model.hover_currents()
    assert i.shape == (N_COILS,)
    F_v = M * G * L_FH / (L_FV + L_FH)     # the v bearing carries the larger share (l_fh > l_fv)
    F_h = M * G * L_FV / (L_FV + L_FH)
    i_v = math.sqrt(F_v / K_RADIAL) * SIGMA_RADIAL
    i_h = math.sqrt(F_h / K_RADIAL) * SIGMA_RADIAL
    idx = {c: n for n, c in enumerate(COILS)}
    assert i[idx["vy_p"]] == pytest.approx(i_v, rel=1e-12)
    assert i[idx["hy_p"]] == pytest.approx(i_h, rel=1e-12)
    assert i[idx["vy_p"]] == pytest.approx(1.448, abs=1e-3)      # "about 1.45 A per v coil"
    assert i[idx["hy_p"]] == pytest.approx(1.332, abs=1e-3)
    for c in ("x_p", "x_n", "vy_n", "hy_n", "vz_p", "vz_n", "hz_p", "hz_n"):
        assert i[idx[c]] == 0.0, c


def test_hover_currents_give_zero_acceleration(model: ShaftModel) -> None:
    q = np.zeros(6)
    v = np.zeros(6)
    i = model.hover_currents()
    gaps = model.air_gaps(q)
    F = model.pair_forces(model.coil_forces(i, gaps))
    a = model.accelerations(q, v, F, 0.0)
    assert np.max(np.abs(a)) < 1e-9
    assert np.max(np.abs(hand_accelerations(q, v, i, 0.0))) < 1e-9


# ---------------------------------------------------------------------- geometry (3), sensors (4)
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


# ---------------------------------------------------------------------- allocation (5), (8)
def test_allocation_round_trip_random_states(model: ShaftModel) -> None:
    rng = np.random.default_rng(20240607)
    for _ in range(300):
        q, v = random_state(rng)
        a = rng.uniform(-300.0, 300.0, size=6)
        F, D_phi = model.pair_forces_for_accelerations(a, q[0], v[5], v[3], v[4])
        gaps = model.air_gaps(q)
        i = model.currents_for_pair_forces(F, gaps)
        assert np.all(i >= 0.0)
        for j in range(len(PAIRS)):
            ip, in_ = i[2 * j], i[2 * j + 1]
            assert ip == 0.0 or in_ == 0.0, (PAIRS[j], ip, in_)
            assert (ip > 0.0) == (F[j] > 0.0) and (in_ > 0.0) == (F[j] < 0.0)
        F_back = model.pair_forces(model.coil_forces(i, gaps))
        np.testing.assert_allclose(F_back, F, rtol=1e-12, atol=1e-12 * np.max(np.abs(F)))
        acc = model.accelerations(q, v, F_back, float(D_phi))
        scale = np.max(np.abs(a))
        np.testing.assert_allclose(acc, a, rtol=1e-9, atol=1e-9 * scale)
        # independent check: the hand-written equations of motion (1) with these currents
        np.testing.assert_allclose(hand_accelerations(q, v, i, float(D_phi)), a, rtol=1e-9, atol=1e-9 * scale)


def test_allocation_vectorised_matches_scalar(model: ShaftModel) -> None:
    rng = np.random.default_rng(7)
    states = [random_state(rng) for _ in range(8)]
    a = rng.uniform(-300, 300, size=(8, 6))
    X = np.array([q[0] for q, _ in states])
    om = np.array([v[5] for _, v in states])
    pd = np.array([v[3] for _, v in states])
    td = np.array([v[4] for _, v in states])
    F, D = model.pair_forces_for_accelerations(a, X, om, pd, td)
    assert F.shape == (8, 5) and D.shape == (8,)
    for n in range(8):
        Fn, Dn = model.pair_forces_for_accelerations(a[n], X[n], om[n], pd[n], td[n])
        np.testing.assert_allclose(F[n], Fn, rtol=1e-14)
        assert D[n] == pytest.approx(float(Dn), rel=1e-14)
    gaps = model.air_gaps(np.stack([q for q, _ in states]))
    i = model.currents_for_pair_forces(F, gaps)
    assert i.shape == (8, N_COILS)


def test_bearing_accelerations_lever_arms_by_hand(model: ShaftModel) -> None:
    F = np.array([1.0, 2.0, 3.0, 5.0, 7.0])     # (F_x, F_vy, F_hy, F_vz, F_hz)
    X = 1e-4
    a = model.bearing_accelerations(X, F)
    Q = [1.0, 5.0, 12.0, -(L_FV - X) * 5.0 + (L_FH + X) * 7.0, (L_FV - X) * 2.0 - (L_FH + X) * 3.0]
    expected = [Q[0] / M, Q[1] / M - G, Q[2] / M, Q[3] / THETA2, Q[4] / THETA2]
    np.testing.assert_allclose(a, expected, rtol=1e-14)


# ---------------------------------------------------------------------- flux law (31)-(33)
def test_flux_law(model: ShaftModel) -> None:
    rng = np.random.default_rng(11)
    k = np.array([K_AXIAL] * 2 + [K_RADIAL] * 8)
    R = np.array([R_AXIAL] * 2 + [R_RADIAL] * 8)
    for _ in range(20):
        q, _ = random_state(rng)
        gaps = model.air_gaps(q)
        i = rng.uniform(0.0, 8.0, size=N_COILS)
        psi = model.flux_from_current(i, gaps)
        np.testing.assert_allclose(psi, 2.0 * k * i / gaps, rtol=1e-14)            # eq. (32)
        np.testing.assert_allclose(model.current_from_flux(psi, gaps), i, rtol=1e-13)
        F = model.coil_forces(i, gaps)
        np.testing.assert_allclose(F, k * i ** 2 / gaps ** 2, rtol=1e-14)          # eq. (2)
        np.testing.assert_allclose(model.coil_forces_from_flux(psi), F, rtol=1e-13)  # F = Psi^2/(4k)
        np.testing.assert_allclose(psi ** 2 / (4.0 * k), F, rtol=1e-13)
        u = rng.uniform(-300, 300, size=N_COILS)
        np.testing.assert_allclose(model.flux_rate(psi, u, gaps), u - R * i, rtol=1e-12, atol=1e-12)  # eq. (31)
        np.testing.assert_allclose(model.flux_decay_rate(gaps), R * gaps / (2.0 * k), rtol=1e-14)


def test_joule_power(model: ShaftModel) -> None:
    i = np.arange(N_COILS, dtype=float)
    R = np.array([R_AXIAL] * 2 + [R_RADIAL] * 8)
    assert model.joule_power(i) == pytest.approx(float(np.sum(R * i ** 2)), rel=1e-15)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize("changes, name", [
    ({"m": float("nan")}, "m"),
    ({"m": float("inf")}, "m"),
    ({"m": 0.0}, "m"),
    ({"m": -1.0}, "m"),
    ({"Theta2": float("-inf")}, "Theta2"),
    ({"k_vy_p": 0.0}, "k_vy_p"),
    ({"k_x_n": -3.0e-6}, "k_x_n"),
    ({"sigma_hz_p": 0.0}, "sigma_hz_p"),
    ({"sigma_x_p": -1e-3}, "sigma_x_p"),
    ({"R_vz_n": float("nan")}, "R_vz_n"),
    ({"g_y": float("nan")}, "g_y"),
])
def test_parameter_validation(changes: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        ShaftParameters.from_flat(changes)
    with pytest.raises(ValueError):
        ShaftParameters().with_values(**changes)


def test_parameter_validation_misc() -> None:
    assert issubclass(ParameterError, ValueError)
    with pytest.raises(ParameterError, match="mass"):
        ShaftParameters.from_flat({"mass": 6.0})
    with pytest.raises(ParameterError):
        ShaftParameters(m=-2.0)
    with pytest.raises(ParameterError):
        ShaftParameters(k=(1e-6,) * 9)
    # gravity may point anywhere (not a positive quantity)
    assert ShaftParameters.from_flat({"g_y": 9.81, "g_x": -3.0}).g_x == -3.0


def test_backup_bearing_validation(model: ShaftModel) -> None:
    BackupBearings().validate(model)
    for bad in (BackupBearings(clearance_radial=SIGMA_RADIAL), BackupBearings(clearance_radial=0.6e-3),
                BackupBearings(clearance_axial=SIGMA_AXIAL), BackupBearings(k_td=0.0),
                BackupBearings(d_td=float("nan")), BackupBearings(clearance_radial=-1e-4)):
        with pytest.raises(ParameterError):
            bad.validate(model)
    # the clearance is compared with the smallest radial gap
    small = ShaftModel(ShaftParameters().with_values(sigma_hz_n=0.2e-3))
    with pytest.raises(ParameterError, match="clearance_radial"):
        BackupBearings().validate(small)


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
