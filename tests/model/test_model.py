"""maglev_shaft.model: the model as a whole (equality, hover currents)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hand_model import K_RADIAL, L_FH, L_FV, SIGMA_RADIAL, G, M, hand_accelerations

from maglev_shaft import COILS, N_COILS, ShaftModel, ShaftParameters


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
