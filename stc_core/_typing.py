"""Array aliases used across the package: one definition of each."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
"""Float64 array of any shape."""
IntArray = NDArray[np.int64]
"""Int64 array of any shape (indices, counts)."""
BoolArray = NDArray[np.bool_]
"""Boolean mask of any shape."""
