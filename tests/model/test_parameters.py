"""maglev_shaft.parameters: the defaults of docs/design.md section 4, the flat form, validation."""
from __future__ import annotations

import pytest
from hand_model import (
    K_AXIAL,
    K_RADIAL,
    L_FH,
    L_FV,
    L_MH,
    L_MV,
    R_AXIAL,
    R_RADIAL,
    SIGMA_AXIAL,
    SIGMA_RADIAL,
    THETA1,
    THETA2,
    G,
    M,
)

from maglev_shaft import COILS, BackupBearings, ParameterError, ShaftModel, ShaftParameters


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
