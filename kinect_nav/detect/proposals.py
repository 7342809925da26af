"""Proposal sources beyond the paper's region boundaries: edge lines for the verification.

* :func:`floor_segments`: long straight Canny segments on the floor (a probabilistic
  Hough transform over the Canny pixels that do not stand above the floor), each
  refitted on all the Canny pixels along it: a change of material at floor height
  (a path's edge on foil) has no height step, but it is a long straight line;
* :func:`boundary_lines`: the side boundaries of the floor-height region (height
  steps in depth), one robust line per side;
* :func:`material_lines`: the side boundaries of the floor of the corridor's own
  material, read where the robot stands (a change of material at floor height).

Every proposal is an :class:`~kinect_nav.detect.bridge.ImageLine` in full-image
coordinates; :mod:`kinect_nav.detect.verify` decides which of them are edges.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from kinect_nav.detect.arrays import nonzero2
from kinect_nav.detect.bridge import ImageLine, fit_line
from kinect_nav.detect.edges import canny_on_line, side_boundaries
from kinect_nav.detect.regions import component_overlapping, largest_component
from kinect_nav.detect.verify import TEXTURE_WINDOW, same_material


def _line_from_segment(x1, y1, x2, y2) -> ImageLine | None:
    dy, dx = float(y2 - y1), float(x2 - x1)
    if abs(dy) < 0.25 * abs(dx) or abs(dy) < 8:
        return None     # near-horizontal: a cross line, not a corridor edge
    a = dx / dy
    b = x1 - a * y1
    return ImageLine(a, b, 0, 0, int(min(y1, y2)), int(max(y1, y2)), 0.0)


def _fit_pixels(r: np.ndarray, c: np.ndarray) -> ImageLine | None:
    """Least squares col = a * row + b on integer pixel coordinates in row order; None below 8
    pixels.  The means are integer sums over the count (what ``mean`` of these integers gives)."""
    n = int(r.size)
    if n < 8:
        return None
    rm, cm = np.float64(int(r.sum()) / n), np.float64(int(c.sum()) / n)
    r = r.astype(np.float64)
    c = c.astype(np.float64)
    dr = r - rm
    den = float(np.dot(dr, dr))
    if den < 1e-9:
        return None
    a = float(np.dot(dr, c - cm)) / den
    res = c - (a * r + cm - a * rm)
    return ImageLine(a, cm - a * rm, n, n, int(r[0]), int(r[-1]), math.sqrt(float(np.square(res).sum()) / n))


class _FloorPixels:
    """The full-resolution Canny pixels within ``tolerance`` of image lines (ROI coordinates) that
    do not stand above the floor: in row order, and in each row in column order (as
    :func:`~kinect_nav.detect.edges.canny_on_line` over all the ROI's rows gives them, without the
    cells of ``above_floor``).  Several lines are read in one pass of array operations, from one
    mask of the floor's Canny pixels made once."""

    def __init__(self, canny: np.ndarray, above_floor: np.ndarray, s: int, tolerance: float):
        hh, ww = canny.shape
        hs, ws = above_floor.shape
        above = above_floor.take(np.minimum(np.arange(hh) // s, hs - 1), axis=0) \
            .take(np.minimum(np.arange(ww) // s, ws - 1), axis=1)
        self.on_floor = ((canny > 0) & ~above).ravel()
        self.ww, self.tol = ww, tolerance
        self.rows = np.arange(hh)
        self.rows_f = self.rows.astype(np.float64)
        self.offsets = np.arange(-int(math.ceil(tolerance)), int(math.ceil(tolerance)) + 1)

    def masks(self, a: np.ndarray, b: np.ndarray):
        """(mask, cols), each (lines, rows, offsets): which of the columns around each line hold one."""
        ww = self.ww
        centre = a[:, None] * self.rows_f[None, :] + b[:, None]
        cols = np.rint(centre).astype(np.intp)[..., None] + self.offsets
        ok = (cols >= 0) & (cols < ww) & (np.abs(cols - centre[..., None]) <= self.tol)
        flat = np.minimum(np.maximum(cols, 0), ww - 1)
        flat += (self.rows * ww)[:, None]
        ok &= self.on_floor.take(flat)
        return ok, cols

    def of(self, mask: np.ndarray, cols: np.ndarray):
        """(rows, cols) of one line's mask (rows, offsets), in raster order (a ``take`` of the mask's
        flat indices: what boolean indexing gives, ~4x cheaper on this numpy)."""
        idx = np.flatnonzero(mask)
        return idx // mask.shape[1], cols.reshape(-1).take(idx)


def floor_segments(canny: np.ndarray, above_floor: np.ndarray, s: int, r0: int, *, max_lines: int = 6,
                   min_length: int = 40, tolerance: float = 2.0) -> list[ImageLine]:
    """Long Canny lines on the floor (full-image coordinates).

    ``canny``: the ROI's Canny map (full resolution); ``above_floor``: reduced-grid
    mask of pixels whose depth stands above the floor (their Canny pixels are
    structure: stems, leaves, faces).  Each Hough segment is refitted on the Canny
    pixels within ``tolerance`` of it over the whole ROI, twice (the second round on the
    refitted line's own band: the segment is a good start, so no random sampling), so a
    line broken by a leaf or a shadow is one line; near-duplicates are merged (the longer
    support wins).  The first round's pixels of every candidate segment are read at once."""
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
    cands = [_line_from_segment(*(float(x) for x in segs[k])) for k in order[: 2 * max_lines]]
    steep = [seg for seg in cands if seg is not None]
    if not steep:
        return []
    pix = _FloorPixels(canny, above_floor, s, tolerance)
    first_mask, first_cols = pix.masks(np.array([l.a for l in steep]), np.array([l.b for l in steep]))
    first = {id(seg): k for k, seg in enumerate(steep)}

    p0, p1 = 0.25 * hh, 0.75 * hh

    def near(line, o) -> bool:
        """Within 4 px of an earlier line at a quarter and three quarters of the ROI's rows."""
        return abs(line.a * p0 + line.b - (o.a * p0 + o.b)) < 4.0 and abs(line.a * p1 + line.b - (o.a * p1 + o.b)) < 4.0

    out: list[ImageLine] = []
    for seg in cands:
        if seg is None or any(near(seg, o) for o in out):
            continue    # near-horizontal, or a piece of a line already found
        k = first[id(seg)]
        line = _fit_pixels(*pix.of(first_mask[k], first_cols[k]))
        if line is not None:
            m, c = pix.masks(np.array([line.a]), np.array([line.b]))
            line = _fit_pixels(*pix.of(m[0], c[0]))
        if line is None or line.n < min_length // 2 or abs(line.a) > 6.0:
            continue
        if any(near(line, o) for o in out):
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
        ri, ci = nonzero2(m)
        if ri.size < 8:
            continue
        line = fit_line(ri, ci, threshold=max(1.0, tolerance / s), iterations=24, max_points=200)
        if line is None or line.n_inliers < 0.4 * ri.size:
            continue
        out.append(_to_full(line, s, r0, shift))
    return out


def _to_full(line: ImageLine, s: int, r0: int, shift: float) -> ImageLine:
    """A reduced-grid line (row ri, col ci) in full-image coordinates: row = ri*s + (s-1)/2 + r0,
    col = ci*s + shift."""
    a = line.a
    b = line.b * s + shift - a * ((s - 1) / 2.0 + r0)
    return ImageLine(a, b, line.n * s, line.n_inliers * s, int(line.row_min * s + r0),
                     int(line.row_max * s + s - 1 + r0), line.rms * s)


def material_lines(appearance: np.ndarray, standing: np.ndarray, seed: tuple, s: int, r0: int,
                   canny: np.ndarray | None = None, tolerance: float = 2.0,
                   min_rows: int = 10) -> list[ImageLine]:
    """The side boundaries of the floor of the corridor's own material (full-image coordinates).

    ``appearance``: (hs, ws, 4) float32 reduced colour and texture; ``standing``: reduced
    cells whose depth stands above the floor; ``seed``: (row slice, col slice) of the floor
    the robot stands on (the corridor's material is read there with the verification's test
    of one material, :func:`~kinect_nav.detect.verify.same_material`: brightness kept, a
    shadow allowed).
    The region is the connected floor of that material through the seed; its outermost
    column per row is a boundary (holes, a hose or weeds on the path, do not count), except
    where it reaches the image's border.  A change of material at floor height (a path
    between foil, gravel beside paving) has no height step and may have no long Canny line;
    it is a boundary of this region.  One robust line per side, placed on the image's own
    edge pixels along it where ``canny`` (the ROI's full-resolution map) has them: the
    region's cells blur the boundary by a cell or two."""
    hs, ws = standing.shape
    win = appearance[seed]
    free = ~standing[seed]
    if int(free.sum()) < 12:
        return []
    ref = np.median(win[free], axis=0)
    # the material test and its colour tests alone (read again below), in one pass
    same, colour_same = same_material(appearance.reshape(-1, appearance.shape[2]), ref, with_colour=True)
    same = same.reshape(hs, ws) & ~standing
    same = cv2.morphologyEx(same.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    seed_mask = np.zeros((hs, ws), bool)
    seed_mask[seed] = True
    region = component_overlapping(same, seed_mask & (same > 0))
    if not region[seed].any():
        return []
    # the texture is read over a window (TEXTURE_WINDOW cells), which straddles the boundary
    # near it: there the cells are judged on colour and brightness alone
    near = cv2.dilate(region.astype(np.uint8), np.ones((TEXTURE_WINDOW, TEXTURE_WINDOW), np.uint8)) > 0
    region |= near & colour_same.reshape(hs, ws) & ~standing
    rows = np.flatnonzero(region.any(axis=1))
    if rows.size < min_rows:
        return []
    sub = region[rows]
    left = np.argmax(sub, axis=1)
    right = ws - 1 - np.argmax(sub[:, ::-1], axis=1)
    out = []
    for cols, keep, shift in ((left, left > 0, 0.0), (right, right < ws - 1, s - 1.0)):
        ri, ci = rows[keep], cols[keep]
        if ri.size < min_rows:
            continue
        line = fit_line(ri, ci, threshold=max(1.0, tolerance / s), iterations=24, max_points=200)
        if line is None or line.n_inliers < 0.4 * ri.size:
            continue
        full = _to_full(line, s, r0, shift)
        if canny is not None:
            full = _on_canny(full, canny, r0, tolerance + s) or full
        out.append(full)
    return out


def _on_canny(line: ImageLine, canny: np.ndarray, r0: int, tolerance: float) -> ImageLine | None:
    """``line`` (full image) refitted on the Canny pixels within ``tolerance`` of it over its own
    rows, where they are a third of its rows or more and the refit stays within the band."""
    lo, hi = line.row_min - r0, line.row_max - r0
    roi = ImageLine(line.a, line.b + line.a * r0, line.n, line.n_inliers, lo, hi, line.rms)
    fit = roi
    for _ in range(2):   # the second round on the refitted line's own band
        fit = _fit_pixels(*canny_on_line(canny, fit, lo, hi, tolerance))
        if fit is None:
            return None
    if fit is None or fit.n < max(8, (hi - lo + 1) // 3):
        return None
    probe = np.array([float(lo), float(hi)])
    if np.any(np.abs(fit.col(probe) - roi.col(probe)) > tolerance):
        return None
    return ImageLine(fit.a, fit.b - fit.a * r0, fit.n, fit.n_inliers, line.row_min, line.row_max, fit.rms)
