"""Beyond the paper: per-row refinement of an edge onto the floor's own colour step.

The grown and bridged edge pixels are Canny pixels near the edge.  On grow-bag
rows the strongest Canny lines are the bags' top edges and end seams; the
floor/bag boundary itself (concrete against a pale bag face) is often too weak
for Canny, so the edge is made of bag lines a few pixels outward of the floor,
or of nothing near the sensor.  The robust line through them is nearly right
(parallel), but its pixels are not on the floor's boundary.

The edge pixel of a row is where the floor begins: the column at which the
colour steps from "not floor" (outward) to "floor" (inward).  Per row of the
line's supported span, within ``window`` columns of the line, the distance of
every pixel's colour to the floor's reference colour is taken (in a
chromaticity + weak brightness space, like the octree's: a shaded strip of
floor is still floor), and the pixel with the largest outward-minus-inward
step is the row's edge pixel, when that step is at least ``min_step``.  The
line is then refitted on these pixels.  One vectorised gather over
rows x window pixels.
"""

from __future__ import annotations

import numpy as np

from kinect_nav.detect.bridge import ImageLine, fit_line

#: brightness weight of the refinement's colour distance (chromaticity counts fully)
BRIGHTNESS_WEIGHT = 0.35


def colour_features(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) float32: chromaticity r, g scaled to 0..765 and brightness (R+G+B)/3 weighted."""
    x = np.asarray(rgb, np.float32)
    # dark pixels stay near grey; (x0 + x1) + x2 == x.sum(axis=-1) bit for bit, ~6x cheaper
    s = ((x[..., 0] + x[..., 1]) + x[..., 2]) + np.float32(30.0)
    out = np.empty(x.shape[:-1] + (3,), np.float32)
    # (channel by channel: the same arithmetic, without numpy looping over a 2- or 3-long axis)
    for ch in (0, 1):
        out[..., ch] = x[..., ch] / s * np.float32(765.0)
    out[..., 2] = (s - 30.0) * np.float32(BRIGHTNESS_WEIGHT / 3.0)
    return out


def refine_edge(image: np.ndarray, floor_ref: np.ndarray, line: ImageLine, side: str, window: int = 6,
                min_step: float = 6.0, row_lo: int | None = None, row_hi: int | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row, the column near ``line`` where the colour steps onto the floor.

    ``image`` is the (blurred) colour image the line's rows and columns refer to,
    ``floor_ref`` the floor's reference colour (RGB).  Returns (rows, cols, step)
    of the rows whose best step is at least ``min_step``; for the left edge the
    floor lies to the right of the pixel's left neighbour, mirrored on the right.
    The returned column is the first floor pixel (the truth's convention).
    """
    h, w = image.shape[:2]
    lo = max(int(line.row_min if row_lo is None else row_lo), 0)
    hi = min(int(line.row_max if row_hi is None else row_hi), h - 1)
    e = np.zeros(0, np.intp)
    if hi <= lo:
        return e, e, np.zeros(0, np.float32)
    rows = np.arange(lo, hi + 1)
    centre = np.rint(line.col(rows)).astype(np.intp)
    off = np.arange(-window - 1, window + 2)
    cols = centre[:, None] + off[None, :]
    inside = (cols >= 1) & (cols < w - 1)
    cc = np.clip(cols, 0, w - 1)
    # (a flat take of whole pixels: the same values as image[rows[:, None], cc], cheaper)
    img = np.ascontiguousarray(image)
    f = colour_features(img.reshape(h * w, -1).take(cc + (rows * w)[:, None], axis=0))   # (n, k, 3)
    ref = colour_features(np.asarray(floor_ref, np.float32)[None, :])[0]
    # distance to the floor colour; (sq0 + sq1) + sq2 == sq.sum(axis=-1) bit for bit (numpy reduces a
    # 3-long axis left to right), channel by channel (no numpy loop over the 3-long axis)
    d = (f[..., 0] - ref[0]) ** 2
    d += (f[..., 1] - ref[1]) ** 2
    d += (f[..., 2] - ref[2]) ** 2
    np.sqrt(d, out=d)
    d = np.where(inside, d, np.float32(np.nan))
    if side == "left":   # outward = smaller column: step d[c-1] - d[c] at the first floor pixel c
        step = d[:, :-1] - d[:, 1:]
        cand = cols[:, 1:]
    else:                # outward = larger column: the first floor pixel c has d[c+1] large
        step = d[:, 1:] - d[:, :-1]
        cand = cols[:, :-1]
    step = np.nan_to_num(step, nan=-1.0)
    k = np.argmax(step, axis=1)
    best = step[np.arange(rows.size), k]
    keep = best >= min_step
    return rows[keep], cand[np.arange(rows.size), k][keep], best[keep].astype(np.float32)


def refined_line(image: np.ndarray, floor_ref: np.ndarray, line: ImageLine, side: str, window: int,
                 min_step: float, threshold: float, min_pixels: int, min_share: float = 0.4
                 ) -> tuple[np.ndarray, np.ndarray, ImageLine] | None:
    """Refine an edge onto the floor's colour step and refit its line; None when the step is
    not found on at least ``min_share`` of the span's rows (keep the unrefined edge)."""
    r, c, _ = refine_edge(image, floor_ref, line, side, window, min_step)
    span = max(line.row_max - line.row_min + 1, 1)
    if r.size < max(min_pixels, min_share * span):
        return None
    new = fit_line(r, c, threshold=threshold, slope_hint=line.a, slope_tol=0.15)
    if new is None or new.n_inliers < max(min_pixels, 0.5 * r.size):
        return None
    near = np.abs(c - new.col(r)) <= threshold
    return r[near], c[near], new
