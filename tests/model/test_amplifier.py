"""maglev_shaft.amplifier: the amplifier's limit, slew-rate bound and step, against their
closed forms (run as Python: ``.py_func``; tests/plant/test_simulator.py runs them in the plant)."""
from __future__ import annotations

import math

import pytest

from maglev_shaft import amplifier
from maglev_shaft.dynamics import amplifier_current

limited_command = amplifier.limited_command.py_func
slew_limited_rate = amplifier.slew_limited_rate.py_func
slew_limited_step = amplifier.slew_limited_step.py_func


def test_the_limit_clips_and_zero_is_no_limit() -> None:
    assert limited_command(2.5, 1.5) == 1.5 and limited_command(-2.5, 1.5) == -1.5
    assert limited_command(0.7, 1.5) == 0.7 and limited_command(-99.0, 0.0) == -99.0


def test_the_rate_is_the_first_order_loop_within_the_bus_bounds() -> None:
    R, L, T = 2.0, 0.01, 1e-4
    assert slew_limited_rate(1.0, 0.5, T, 1e6, R, L) == pytest.approx((1.0 - 0.5) / T, rel=1e-15)
    assert slew_limited_rate(5.0, 0.5, T, 48.0, R, L) == pytest.approx((48.0 - R * 0.5) / L, rel=1e-15)
    assert slew_limited_rate(-5.0, 0.5, T, 48.0, R, L) == pytest.approx((-48.0 - R * 0.5) / L, rel=1e-15)


def test_the_step_without_a_binding_bound_is_the_first_order_lag() -> None:
    """``i(T) = C + (i0 - C) exp(-T/tau)`` and the mean of ``i^2`` over the step by quadrature."""
    i0, C, tau, T = 0.2, 1.1, 2e-4, 1e-3
    end, mean_sq = slew_limited_step(i0, C, tau, 1e9, 1e9, T)
    assert end == pytest.approx(C + (i0 - C) * math.exp(-T / tau), rel=1e-14)
    assert end == pytest.approx(amplifier_current.py_func(C, i0, T, tau), rel=1e-14)
    n = 20000
    quad = sum((C + (i0 - C) * math.exp(-(j + 0.5) * T / n / tau)) ** 2 for j in range(n)) / n
    assert mean_sq == pytest.approx(quad, rel=1e-8)


def test_the_step_at_the_bound_is_a_straight_line_then_the_lag() -> None:
    """A large step first moves at the bound ``S`` until ``|C - i| = S tau``, then settles; a
    step too short to reach that point is the straight line alone."""
    i0, C, tau, S = 0.0, 5.0, 1e-4, 1e4
    t1 = (abs(C - i0) - S * tau) / S
    end, _ = slew_limited_step(i0, C, tau, S, S, t1 / 2)
    assert end == pytest.approx(i0 + S * t1 / 2, rel=1e-14)
    T = t1 + 3 * tau
    end, _ = slew_limited_step(i0, C, tau, S, S, T)
    i1 = i0 + S * t1
    assert end == pytest.approx(C + (i1 - C) * math.exp(-3.0), rel=1e-12)
    assert amplifier_current.py_func(C, i0, T, 0.0) == C           # T = 0: ideal
