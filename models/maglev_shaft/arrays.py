"""The array types of the project's annotations (one definition for every package)."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["Array", "CArray"]

#: a real (float64) array of any shape
Array = NDArray[np.float64]
#: a complex (complex128) array of any shape
CArray = NDArray[np.complex128]
