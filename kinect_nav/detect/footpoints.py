"""Beyond the paper: the foot of the rows' faces, from depth.

The floor-height region (within ``floor_fine_tolerance_m`` of the floor plane)
runs up the rows' vertical faces (grow-bags, pots, pipe-rails, bench legs):
in an image row, a face point at height z lies farther out than the face's
foot on the floor, by about (u - cx) * z / h pixels for a camera at height h
(10 px at the image sides for 2 cm and a 0.5 m mount).  Its boundary, and the
Canny lines of the bags' tops and seams found from it, are therefore outward
of the true edge.  Where floor and face have the same colour (concrete and a
pale bag, soil and soil-coloured pots) nothing in the image marks the foot.

Depth does: every face point just outward of the floor-height boundary,
dropped vertically onto the fitted floor plane, lands on the face's foot
line, which is the corridor edge.  Projected back into the image these foot
points are pixels of the edge (the first floor pixel of their row), whatever
the colours.  Points higher than ``max_height_m`` are not taken: a leaf
hanging over the edge is not a face, and the floor under it is visible up to
the leaf's outline (which is what the edge is there).
"""

from __future__ import annotations

import numpy as np

from kinect_nav.detect.arrays import nonzero2
from kinect_nav.detect.candidates import world_factors
from kinect_nav.geometry import Intrinsics, Mount, world_to_pixel


def face_foot_points(depth: np.ndarray, height: np.ndarray, boundary: np.ndarray, side: str,
                     intr: Intrinsics, mount: Mount, plane, min_height_m: float, max_height_m: float,
                     reach: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Image (row, col) float arrays of the foot points of one side (``depth``'s pixel grid).

    ``boundary`` marks the floor region's side-boundary pixels (the first floor
    pixel from the row side); the ``reach`` pixels outward of each are
    candidates: valid depth and a height above the plane in
    (``min_height_m``, ``max_height_m``].  ``height`` is the signed height above
    ``plane`` (Z = a X + b Y + c in the paper's frame).
    """
    e = np.zeros(0, np.float64)
    ri, ci = nonzero2(boundary)
    if ri.size == 0:
        return e, e
    h, w = depth.shape
    step = -1 if side == "left" else 1
    k = np.arange(1, reach + 1) * step
    rr = np.repeat(ri, k.size)
    cc = (ci[:, None] + k[None, :]).ravel()
    ok = (cc >= 0) & (cc < w)
    # (flat gathers: the same values as depth[rr, cc] etc., several times cheaper)
    flat = (rr * w + cc)[ok]
    d = np.ascontiguousarray(depth).ravel().take(flat)
    z = np.ascontiguousarray(height).ravel().take(flat)
    face = (d > 0) & (z > np.float32(min_height_m)) & (z <= np.float32(max_height_m))
    flat, d = flat[face], d[face].astype(np.float64)
    if flat.size == 0:
        return e, e
    F = world_factors(intr, mount)
    X = F[0].ravel().take(flat) * d
    Y = F[1].ravel().take(flat) * d
    a, b, c = plane
    P = np.stack([X, Y, a * X + b * Y + c], axis=1)
    u, v, zc = world_to_pixel(P, intr, mount)
    good = (zc > 0) & np.isfinite(u) & np.isfinite(v)
    return v[good], u[good]

