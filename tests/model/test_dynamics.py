"""maglev_shaft.dynamics: the extended state's pieces in closed form (run as Python:
``.py_func``).  The right-hand side as a whole is checked by invariants and finite differences
of the integrated plant in tests/plant/test_simulator.py."""
from __future__ import annotations

import math

import pytest

from maglev_shaft.dynamics import amplifier_current


@pytest.mark.parametrize("tau, T", [(1e-4, 2e-4), (5e-4, 1e-3), (1e-3, 1e-5)])
def test_the_amplifier_current_solves_the_first_order_loop(tau: float, T: float) -> None:
    """``i(tau) = i_cmd + (i_start - i_cmd) exp(-tau/T)`` solves ``i' = (i_cmd - i)/T``: its
    central difference in ``tau`` is the right-hand side, and it starts at ``i_start``."""
    current = amplifier_current.py_func
    cmd, i_start, h = 1.3, -0.4, 1e-9
    assert current(cmd, i_start, 0.0, T) == pytest.approx(i_start, rel=1e-15)
    i = current(cmd, i_start, tau, T)
    rate = (current(cmd, i_start, tau + h, T) - current(cmd, i_start, tau - h, T)) / (2 * h)
    assert rate == pytest.approx((cmd - i) / T, rel=1e-5)
    assert current(cmd, i_start, tau, 0.0) == cmd and math.isclose(current(cmd, i_start, 1e3 * T, T), cmd)
