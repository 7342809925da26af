"""Stage 2: the corridor candidate set (points at floor height).

A point belongs to the candidate set when its height in the paper's frame (Z up,
tilt and roll of the mount removed) lies within ``floor_tolerance_m`` of the
calibrated floor, Z = -mount.height_m (the paper's [-0.6, -0.4] m for a 0.5 m
mount and 0.1 m tolerance).
"""

from __future__ import annotations

import numpy as np

from kinect_nav.geometry import Intrinsics, Mount, world_heights

_FACTOR_CACHE: dict = {}


def height_factor(intr: Intrinsics, mount: Mount) -> np.ndarray:
    """Per-pixel factor F with height Z = F * depth (float32, cached per calibration).

    Z is linear in the z-depth along each pixel's ray, so
    ``geometry.world_heights`` of a unit depth map is the whole per-calibration
    work; each frame then costs one multiply.
    """
    key = (intr, mount)
    f = _FACTOR_CACHE.get(key)
    if f is None:
        f = world_heights(np.ones((intr.height, intr.width), np.float32), intr, mount).astype(np.float32)
        f.setflags(write=False)
        if len(_FACTOR_CACHE) > 16:
            _FACTOR_CACHE.clear()
        _FACTOR_CACHE[key] = f
    return f


def corridor_candidates(depth_m: np.ndarray, valid: np.ndarray, intr: Intrinsics, mount: Mount,
                        floor_tolerance_m: float) -> np.ndarray:
    """Boolean mask: valid points whose height is within the tolerance of -mount.height_m.

    ``intr`` must describe ``depth_m``'s pixel grid (use ``Intrinsics.scaled`` for
    a reduced image).
    """
    z = height_factor(intr, mount) * np.asarray(depth_m, dtype=np.float32)
    z += np.float32(mount.height_m)
    np.abs(z, out=z)
    return (z <= np.float32(floor_tolerance_m)) & valid
