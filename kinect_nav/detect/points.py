"""Stage 1: the valid 3D points (depth within the trusted range of the sensor)."""

from __future__ import annotations

import numpy as np


def valid_points(depth_m: np.ndarray, depth_min_m: float, depth_max_m: float) -> np.ndarray:
    """Boolean mask of pixels whose depth lies within [depth_min_m, depth_max_m].

    The paper keeps only 1.2-3.8 m, where the Kinect v1's depth error is
    acceptable; no reading (0), NaN and inf are never valid.
    """
    d = np.asarray(depth_m, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        return (d >= np.float32(depth_min_m)) & (d <= np.float32(depth_max_m))
