"""Small array helpers shared by the coarse-graining modules."""

from __future__ import annotations

import numpy as np


def _floats(x) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (a kernel's argument; no copy when it is one)."""
    return np.ascontiguousarray(x, dtype=np.float64)


def _ints(x) -> np.ndarray:
    """``x`` as a C-contiguous int64 array (indices for a kernel; no copy when it is one)."""
    return np.ascontiguousarray(x, dtype=np.int64)


def by_column(x: np.ndarray, op) -> np.ndarray:
    """``op.reduce(x, axis=-1)`` for a short last axis, a column at a time from the first:
    ``out = x[..., 0]; out = op(out, x[..., k])`` for ``k = 1, 2, ...`` (numpy reduces a short
    last axis slowly; for ``np.add`` this is the order its sum adds a few components in, for
    ``np.maximum`` any order gives the same).  A fresh array."""
    out = x[..., 0].copy()
    for k in range(1, x.shape[-1]):
        op(out, x[..., k], out=out)
    return out
