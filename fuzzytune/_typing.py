"""Type aliases shared across fuzzytune."""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
ArrayLike: TypeAlias = npt.ArrayLike

__all__ = ["FloatArray", "ArrayLike"]
