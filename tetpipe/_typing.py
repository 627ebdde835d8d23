"""Type aliases used across tetpipe."""

from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Int32Array = NDArray[np.int32]
PathLike = Union[str, "os.PathLike[str]"]

__all__ = ["ArrayLike", "NDArray", "FloatArray", "IntArray", "Int32Array", "PathLike"]

import os  # noqa: E402  (only for the PathLike alias)
