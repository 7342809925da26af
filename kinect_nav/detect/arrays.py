"""Fast equivalents of a few numpy idioms on image-sized maps (same results, bit for bit).

With numpy 2.x on this project's maps (a few ten thousand pixels), ``np.nonzero``
of a 2-D map costs ~10x ``np.flatnonzero`` of the same map, and indexing with a
dense 2-D boolean mask ~4x a ``take`` of its flat indices (measured:
benchmarks/bench_detect.py, docs/performance.md).  These helpers give the same
arrays, in the same raster order, the cheap way.
"""

from __future__ import annotations

import numpy as np


def nonzero2(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D map: (rows, cols) intp arrays in raster order."""
    m = np.ascontiguousarray(mask)
    flat = np.flatnonzero(m)
    return np.divmod(flat, m.shape[1])


def masked(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``values[mask]`` for a 2-D boolean ``mask`` of ``values``' first two dimensions."""
    h, w = mask.shape
    v = np.ascontiguousarray(values).reshape((h * w,) + values.shape[2:])
    return v.take(np.flatnonzero(mask), axis=0)
