"""Index arrays as small as the data allows: at 10M points an int64 index is 80 MB, an int32 one 40."""
from __future__ import annotations

import numpy as np


def compact_indices(values: np.ndarray, bound: int) -> np.ndarray:
    """`values` (all below `bound`) as int32 where `bound` allows it, else as int64. numpy indexes
    with either; arithmetic that could pass int32's range must widen first."""
    return np.asarray(values).astype(np.int32 if bound < 2**31 else np.int64, copy=False)
