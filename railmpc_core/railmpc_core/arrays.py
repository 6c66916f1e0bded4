"""The array types every railmpc module uses: float64 vectors and matrices (SI values)."""

import numpy as np
from numpy.typing import NDArray

Vector = NDArray[np.float64]
Matrix = NDArray[np.float64]
