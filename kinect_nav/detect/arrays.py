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


def unique_ints(a: np.ndarray) -> np.ndarray:
    """``np.unique`` of an integer array (flattened, sorted, each value once) by one sort and one
    comparison of neighbours: the same array, ~8x cheaper on a few hundred values than numpy 2.x's
    ``np.unique`` (which hashes first)."""
    a = np.sort(np.asarray(a).ravel())
    if a.size < 2:
        return a
    keep = np.empty(a.size, bool)
    keep[0] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]


def masked(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``values[mask]`` for a 2-D boolean ``mask`` of ``values``' first two dimensions."""
    h, w = mask.shape
    v = np.ascontiguousarray(values).reshape((h * w,) + values.shape[2:])
    return v.take(np.flatnonzero(mask), axis=0)


def gather(a: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """``a[r, c]`` of a 2-D (or 3-D: per-pixel vectors) map at the flat indices ``r * width + c``: a
    ``take`` (what the fancy index gives, ~2-3x cheaper on this numpy)."""
    if not a.flags.c_contiguous:
        a = np.ascontiguousarray(a)
    if a.ndim == 2:
        return a.reshape(-1).take(flat)
    return a.reshape((-1,) + a.shape[2:]).take(flat, axis=0)


#: np.arange(n) as float64, by n (for :func:`linspace`)
_ARANGES: dict = {}


def linspace(lo, hi, n: int) -> np.ndarray:
    """``np.linspace(lo, hi, n)`` of two floats, ``n >= 2``, by its own arithmetic (``k * step + lo``,
    the last value ``hi``): the same values at a fraction of its cost."""
    if n < 2:
        return np.linspace(lo, hi, n)
    ar = _ARANGES.get(n)
    if ar is None:
        ar = _ARANGES[n] = np.arange(n, dtype=np.float64)
    lo, hi = float(lo), float(hi)
    y = ar * ((hi - lo) / (n - 1))
    y += lo
    y[-1] = hi
    return y
