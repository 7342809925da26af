"""The corridor as polylines: in colour-image pixels (the overlay) and on the floor (the 3D scene).

numpy and OpenCV; no Foxglove types.  Per side, the edge label map's pixels (1 = left,
2 = right) are fitted with one straight line ``u = a + b v`` (image) and, dropped
onto the floor plane, ``X = x0 + s Y`` (floor); the centre line is the frame's
estimate, ``X = offset + tan(heading) Y``, between :data:`CENTRE_NEAR_M` and
:data:`CENTRE_FAR_M` ahead.  The floor frame is the robot's, REP 103 axes
(x forward, y left, z up): the paper's (X left, Y forward) with x = Y, y = X.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from kinect_nav.geometry import pixels_to_floor, world_to_pixel
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.side import SIDES

CENTRE_NEAR_M = 0.5
CENTRE_FAR_M = 4.0
#: fewer edge pixels than this on a side: no line for it
MIN_PIXELS = 8


@dataclass(frozen=True)
class CorridorLines:
    """Polylines of one frame: (N, 2) pixel arrays and (N, 2) floor (x forward, y left) arrays, or None."""

    left_px: Optional[np.ndarray] = None
    right_px: Optional[np.ndarray] = None
    centre_px: Optional[np.ndarray] = None
    left_floor: Optional[np.ndarray] = None
    right_floor: Optional[np.ndarray] = None
    centre_floor: Optional[np.ndarray] = None


def centre_line_pixels(x0: float, slope: float, calib: Calibration, y0: float, y1: float,
                       samples: int = 24) -> np.ndarray:
    """The floor line X = x0 + slope * Y for Y in [y0, y1], projected to colour pixels (N, 2)."""
    ys = np.linspace(y0, y1, samples)
    xs = x0 + slope * ys
    pts = np.stack([xs, ys, np.full_like(ys, -calib.mount.height_m)], axis=1)
    u, v, z = world_to_pixel(pts, calib.color, calib.mount)
    ok = (z > 0.05) & np.isfinite(u) & np.isfinite(v)
    return np.stack([u[ok], v[ok]], axis=1)


def _fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares y = a + b x (x not constant)."""
    xm, ym = x.mean(), y.mean()
    dx = x - xm
    b = float((dx * (y - ym)).sum() / (dx * dx).sum())
    return float(ym - b * xm), b


def _side_lines(vs: np.ndarray, us: np.ndarray, calib: Calibration):
    """The image line (two end points) and the floor line of one side's edge pixels."""
    if vs.size < MIN_PIXELS or np.ptp(vs) < 2:
        return None, None
    v = vs.astype(np.float64)
    a, b = _fit(v, us.astype(np.float64))
    ends = np.array([v.min(), v.max()])
    px = np.stack([a + b * ends, ends], axis=1)
    X, Y, ok = pixels_to_floor(us, vs, calib.color, calib.mount)
    floor = None
    if ok.sum() >= MIN_PIXELS and np.ptp(Y[ok]) > 0.05:
        x0, s = _fit(Y[ok], X[ok])
        yy = np.array([Y[ok].min(), Y[ok].max()])
        floor = np.stack([yy, x0 + s * yy], axis=1)
    return px, floor


def corridor_lines(edges: Optional[np.ndarray], heading_rad: Optional[float], offset_m: Optional[float],
                   calib: Calibration) -> CorridorLines:
    """The two edges (from the label map) and the centre line (from the estimate) of one frame."""
    out: dict = {}
    if edges is not None:
        nz = cv2.findNonZero(edges)  # the edge pixels are few: one pass over the map for both sides
        pts = nz.reshape(-1, 2) if nz is not None else np.zeros((0, 2), np.int32)
        us_all, vs_all = pts[:, 0], pts[:, 1]
        labels = edges[vs_all, us_all]
        for side in SIDES:
            mine = labels == side.label
            px, floor = _side_lines(vs_all[mine], us_all[mine], calib)
            out[f"{side.value}_px"], out[f"{side.value}_floor"] = px, floor
    if heading_rad is not None and offset_m is not None:
        slope = math.tan(heading_rad)
        px = centre_line_pixels(offset_m, slope, calib, CENTRE_NEAR_M, CENTRE_FAR_M)
        out["centre_px"] = px if len(px) > 1 else None
        yy = np.array([CENTRE_NEAR_M, CENTRE_FAR_M])
        out["centre_floor"] = np.stack([yy, offset_m + slope * yy], axis=1)
    return CorridorLines(**out)
