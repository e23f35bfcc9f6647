"""maglev_shaft.layout: the packed-array layouts the compiled code reads."""
from __future__ import annotations

import numpy as np
import pytest
from kernel_loops import M, P

from maglev_shaft.layout import MODEL, Layout


def test_layouts_are_generated_without_gaps_or_overlaps() -> None:
    from maglev_control.estimation import LAW, OUT, STATE
    from maglev_control.observer import OBSERVER
    from maglev_control.voltage_law import GRID

    for layout in (MODEL, LAW, OUT, STATE, OBSERVER, GRID):
        covered = np.zeros(layout.size, int)
        for name in layout.blocks:
            covered[layout.slice(name)] += 1
        assert np.all(covered == 1), layout.name
    packed = M.packed
    assert MODEL.view(packed, "m") == P.m and np.array_equal(MODEL.view(packed, "sigma"), np.array(P.sigma))
    with pytest.raises(ValueError):
        Layout("bad", [("a", 1), ("a", 2)])
