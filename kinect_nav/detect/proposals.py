"""Proposal sources beyond the paper's region boundaries: edge lines for the verification.

* :func:`floor_segments`: long straight Canny segments on the floor (a probabilistic
  Hough transform over the Canny pixels that do not stand above the floor), each
  refitted on all the Canny pixels along it: a change of material at floor height
  (a path's edge on foil) has no height step, but it is a long straight line;
* :func:`boundary_lines`: the side boundaries of the floor-height region (height
  steps in depth), one robust line per side.

Every proposal is an :class:`~kinect_nav.detect.bridge.ImageLine` in full-image
coordinates; :mod:`kinect_nav.detect.verify` decides which of them are edges.
"""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.detect.bridge import ImageLine, fit_line
from kinect_nav.detect.edges import canny_on_line, side_boundaries
from kinect_nav.detect.regions import largest_component


def _line_from_segment(x1, y1, x2, y2) -> ImageLine | None:
    dy, dx = float(y2 - y1), float(x2 - x1)
    if abs(dy) < 0.25 * abs(dx) or abs(dy) < 8:
        return None     # near-horizontal: a cross line, not a corridor edge
    a = dx / dy
    b = x1 - a * y1
    return ImageLine(a, b, 0, 0, int(min(y1, y2)), int(max(y1, y2)), 0.0)


def _refit(seg: ImageLine, pixels, tolerance: float) -> ImageLine | None:
    """Least squares on the pixels along ``seg`` (``pixels(line)`` gives them), twice (the second
    round on the refitted line's own band): the segment is a good start, so no random sampling."""
    line = seg
    for _ in range(2):
        r, c = pixels(line)
        n = int(r.size)
        if n < 8:
            return None
        r = r.astype(np.float64)
        c = c.astype(np.float64)
        rm, cm = r.mean(), c.mean()
        dr = r - rm
        den = float(np.dot(dr, dr))
        if den < 1e-9:
            return None
        a = float(np.dot(dr, c - cm)) / den
        line = ImageLine(a, cm - a * rm, n, n, int(r.min()), int(r.max()),
                         float(np.sqrt(np.mean((c - (a * r + cm - a * rm)) ** 2))))
    return line


def floor_segments(canny: np.ndarray, above_floor: np.ndarray, s: int, r0: int, *, max_lines: int = 6,
                   min_length: int = 40, tolerance: float = 2.0) -> list[ImageLine]:
    """Long Canny lines on the floor (full-image coordinates).

    ``canny``: the ROI's Canny map (full resolution); ``above_floor``: reduced-grid
    mask of pixels whose depth stands above the floor (their Canny pixels are
    structure: stems, leaves, faces).  Each Hough segment is refitted on the Canny
    pixels within ``tolerance`` of it over the whole ROI, so a line broken by a leaf
    or a shadow is one line; near-duplicates are merged (the longer support wins)."""
    hh, ww = canny.shape
    hs, ws = above_floor.shape
    # the Hough transform on the reduced grid (the Canny map pooled to it, a quarter of the pixels to
    # vote), without the cells that stand above the floor; the lines are refitted at full resolution
    pooled = cv2.resize(canny[: hs * s, : ws * s], (ws, hs), interpolation=cv2.INTER_AREA)
    pooled = np.where((pooled > 0) & ~above_floor, np.uint8(255), np.uint8(0))
    segs = cv2.HoughLinesP(pooled, 1, np.pi / 180, threshold=15, minLineLength=min_length // s, maxLineGap=5)
    if segs is None:
        return []
    segs = np.asarray(segs).reshape(-1, 4).astype(np.float64) * s + (s - 1) / 2.0
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    order = np.argsort(-length)

    def on_floor_pixels(line):
        """The full-resolution Canny pixels along ``line`` that do not stand above the floor."""
        rr, cc = canny_on_line(canny, line, 0, hh - 1, tolerance)
        keep = ~above_floor[np.minimum(rr // s, hs - 1), np.minimum(cc // s, ws - 1)]
        return rr[keep], cc[keep]

    out: list[ImageLine] = []
    probe = np.array([0.25 * hh, 0.75 * hh])
    for k in order[: 2 * max_lines]:
        x1, y1, x2, y2 = (float(x) for x in segs[k])
        seg = _line_from_segment(x1, y1, x2, y2)
        if seg is None or any(np.all(np.abs(seg.col(probe) - o.col(probe)) < 4.0) for o in out):
            continue    # near-horizontal, or a piece of a line already found
        line = _refit(seg, on_floor_pixels, tolerance)
        if line is None or line.n < min_length // 2 or abs(line.a) > 6.0:
            continue
        if any(np.all(np.abs(line.col(probe) - o.col(probe)) < 4.0) for o in out):
            continue
        out.append(line)
        if len(out) >= max_lines:
            break
    return [ImageLine(l.a, l.b - l.a * r0, l.n, l.n_inliers, l.row_min + r0, l.row_max + r0, l.rms) for l in out]


def boundary_lines(floor: np.ndarray, s: int, r0: int, tolerance: float = 2.0) -> list[ImageLine]:
    """One robust line per side boundary of the largest floor-height region (full-image coordinates)."""
    region = largest_component(floor)
    if not region.any():
        return []
    out = []
    for m, shift in zip(side_boundaries(region), (0, s - 1)):
        ri, ci = np.nonzero(m)
        if ri.size < 8:
            continue
        line = fit_line(ri, ci, threshold=max(1.0, tolerance / s), iterations=24, max_points=200)
        if line is None or line.n_inliers < 0.4 * ri.size:
            continue
        # reduced (ri, ci) -> full image: row = ri*s + (s-1)/2 + r0, col = ci*s + shift
        a = line.a
        b = line.b * s + shift - a * ((s - 1) / 2.0 + r0)
        out.append(ImageLine(a, b, line.n * s, line.n_inliers * s, int(line.row_min * s + r0),
                             int(line.row_max * s + s - 1 + r0), line.rms * s))
    return out
