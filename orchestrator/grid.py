"""The communication grid ``t_k = k * h``: which times and periods lie on it."""
from __future__ import annotations

import math

__all__ = ["GRID_RTOL", "MAX_STEPS", "on_grid"]

#: Relative tolerance of "is an integer multiple" checks (times on the grid, Ta / h, ...).
GRID_RTOL = 1e-9

#: Upper bound on the number of communication steps of one run.
MAX_STEPS = 100_000_000


def on_grid(value: float, step: float, rtol: float = GRID_RTOL) -> int | None:
    """``n`` if ``value == n * step`` within relative tolerance ``rtol`` on ``value/step``, else None."""
    ratio = value / step
    if not math.isfinite(ratio):
        return None
    n = round(ratio)
    if abs(ratio - n) <= rtol * max(1.0, abs(ratio)):
        return int(n)
    return None
