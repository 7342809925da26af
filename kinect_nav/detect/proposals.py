"""Proposal sources beyond the paper's region boundaries: edge lines for the verification.

* :func:`floor_segments`: long straight Canny lines on the floor (a Hough transform in
  which each Canny pixel that does not stand above the floor votes for the lines along
  its own edge direction, :func:`oriented_lines`), each refitted on all the Canny pixels
  along it: a change of material at floor height (a path's edge on foil) has no height
  step, but it is a long straight line;
* :func:`boundary_lines`: the side boundaries of the floor-height region (height
  steps in depth), one robust line per side;
* :func:`material_lines`: the side boundaries of the floor of the corridor's own
  material, read where the robot stands (a change of material at floor height);
* :func:`parallel_lines`: where no pair verifies, the floor lines parallel to a clear edge at
  the corridor width the steering remembers, with an image edge along them (the other edge,
  broken or faint).

Every proposal is an :class:`~kinect_nav.detect.bridge.ImageLine` in full-image
coordinates; :mod:`kinect_nav.detect.verify` decides which of them are edges.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from kinect_nav.detect.arrays import linspace, nonzero2
from kinect_nav.detect.bridge import ImageLine, fit_line
from kinect_nav.detect.candidates import sparse_world_factors
from kinect_nav.detect.edges import canny_on_line, side_boundaries
from kinect_nav.detect.regions import component_overlapping, largest_component
from kinect_nav.detect.verify import TEXTURE_WINDOW, canny_shares, depth_agrees, same_material, sensor_outside
from kinect_nav.geometry import world_to_pixel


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


#: direction bins of the floor segments' Hough transform: each Canny cell votes only for the lines
#: within a bin of its own edge direction (read from the grey gradient), in the two nearest bins
ORIENTATION_BINS = 8

#: the votes (reduced cells along the line, in its direction) a floor segment needs
SEGMENT_VOTES = 25


def _gradient(images):
    """The Sobel gradient (gx, gy) of an image (float32), or, for a tuple of images (the channels
    of one edge map: the chromaticity's a and b), at each cell the gradient of the one whose
    gradient there is strongest (L1)."""
    if isinstance(images, np.ndarray):
        images = (images,)
    gx = gy = None
    for im in images:
        g = im.astype(np.float32)
        x = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
        y = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
        if gx is None:
            gx, gy = x, y
        else:
            stronger = (np.abs(x) + np.abs(y)) > (np.abs(gx) + np.abs(gy))
            gx, gy = np.where(stronger, x, gx), np.where(stronger, y, gy)
    return gx, gy


def oriented_lines(voters: np.ndarray, grey_s, keep: int, votes: int = SEGMENT_VOTES) -> list:
    """The strongest straight lines of the reduced grid's voting cells, (a, b) with col = a * row + b
    (reduced-grid coordinates), strongest first, at most ``keep``, none within 2 cells of a stronger
    one at a quarter and three quarters of the rows.

    Each cell votes only for the lines running along its own edge: the grey gradient's direction
    there puts it in the two nearest of ORIENTATION_BINS direction bins, and each bin is one
    standard Hough transform over the angles within a bin of its centre.  A textured floor (gravel,
    stone grain, sun flecks) has Canny cells of every direction: all of them voting together for
    every direction, random lines across the texture outvote the straight edge beside it, and a
    probabilistic transform takes its cells into those lines first; a straight edge's cells all
    share its direction.  Near-horizontal lines (cross lines, never a corridor's edge) are not
    looked for.  ``grey_s``: the image the edges are of, or a tuple of its channels
    (:func:`_gradient`)."""
    gx, gy = _gradient(grey_s)
    # the angle of the line's normal in [0, pi) (OpenCV's x cos(theta) + y sin(theta) = rho) is the
    # gradient's, read at the voting cells only
    flat = np.flatnonzero(voters)
    theta = np.mod(np.arctan2(gy.ravel().take(flat), gx.ravel().take(flat)), np.float32(np.pi))
    k = ORIENTATION_BINS
    lo = np.floor(theta * np.float32(k / np.pi)).astype(np.int32)
    hi = lo + 1
    lo[lo >= k] -= k
    hi[hi >= k] -= k
    step = np.pi / k
    found = []
    img = np.zeros(voters.size, np.uint8)
    for b in range(k):
        centre = b * step
        if abs(centre - np.pi / 2) < 0.99 * step:
            continue        # normals near vertical: near-horizontal lines
        cells = flat[(lo == b) | (hi == b)]
        if cells.size < votes:
            continue
        img[:] = 0
        img[cells] = 255
        t0, t1 = centre - step, centre + step
        # the angle range of the bin, split where it wraps around 0 = pi
        ranges = [(0.0, t1), (np.pi + t0, np.pi)] if t0 < 0 else \
            [(t0, np.pi), (0.0, t1 - np.pi)] if t1 > np.pi else [(t0, t1)]
        for a0, a1 in ranges:
            got = cv2.HoughLinesWithAccumulator(img.reshape(voters.shape), 1, np.pi / 180, votes,
                                                min_theta=a0, max_theta=a1)
            if got is not None:
                found.append(got.reshape(-1, 3))
    if not found:
        return []
    ls = np.concatenate(found).astype(np.float64)
    ls = ls[np.argsort(-ls[:, 2], kind="stable")]
    c, sn = np.cos(ls[:, 1]), np.sin(ls[:, 1])
    ok = np.abs(c) >= 0.2
    ls, c, sn = ls[ok], c[ok], sn[ok]
    a, b0 = -sn / c, ls[:, 0] / c
    h = float(voters.shape[0])
    xa, xb = b0 + a * 0.25 * h, b0 + a * 0.75 * h
    alive = np.ones(a.size, bool)
    out = []
    while len(out) < keep:
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        i0 = int(idx[0])
        out.append((float(a[i0]), float(b0[i0])))
        alive &= ~((np.abs(xa - xa[i0]) < 2.0) & (np.abs(xb - xb[i0]) < 2.0))
    return out


def floor_segments(canny: np.ndarray, above_floor: np.ndarray, grey_s: np.ndarray, s: int, r0: int, *,
                   max_lines: int = 6, min_length: int = 40, tolerance: float = 2.0) -> list[ImageLine]:
    """Long straight Canny lines on the floor (full-image coordinates).

    ``canny``: the ROI's Canny map (full resolution); ``above_floor``: reduced-grid mask of pixels
    whose depth stands above the floor (their Canny pixels are structure: stems, leaves, faces);
    ``grey_s``: the ROI's grey image on the reduced grid (its gradient gives each Canny cell's
    direction).  The strongest lines of :func:`oriented_lines` are each refitted on the Canny pixels
    within ``tolerance`` of it over the whole ROI, twice (the second round on the refitted line's own
    band: the Hough line is a good start, so no random sampling), so a line broken by a leaf or a
    shadow is one line; near-duplicates are merged (the stronger wins).  The first round's pixels of
    every candidate line are read at once."""
    hh, ww = canny.shape
    hs, ws = above_floor.shape
    # the Hough transform on the reduced grid (the Canny map pooled to it, a quarter of the pixels to
    # vote), without the cells that stand above the floor; the lines are refitted at full resolution
    pooled = cv2.resize(canny[: hs * s, : ws * s], (ws, hs), interpolation=cv2.INTER_AREA)
    found = oriented_lines((pooled > 0) & ~above_floor, grey_s, 2 * max_lines)
    # reduced cell (r, c) is centred on full-resolution pixel (s r + (s - 1) / 2, s c + (s - 1) / 2)
    half = (s - 1) / 2.0
    cands = [ImageLine(a, s * b + half * (1.0 - a), 0, 0, 0, hh - 1, 0.0) if abs(a) <= 4.0 else None
             for a, b in found]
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


#: overhead structure: what stands this high above the floor (a bench's top, a gutter, a trolley
#: rail on posts), not a face rising from it
OVERHEAD_BAND_M = (0.4, 1.3)

#: the directions (slopes dX/dY on the floor, from straight ahead) an overhead front is looked for in
_OVERHEAD_SLOPES = np.tan(np.radians(np.arange(-30.0, 30.5, 2.5)))


def overhead_points(depth: np.ndarray, intr, mount, plane, stride: int = 8, y_range: tuple = (0.6, 6.0)):
    """(X, Y, Z above the floor) of every ``stride``-th pixel's point OVERHEAD_BAND_M above this
    frame's floor, ``y_range`` ahead (the whole image: a bench top near the camera's height is at
    the horizon)."""
    F = sparse_world_factors(intr, mount, stride)
    d = depth[::stride, ::stride].ravel()
    ok = np.flatnonzero(d > 0)
    d = d.take(ok).astype(np.float64)
    X, Y, Zw = F[0].take(ok) * d, F[1].take(ok) * d, F[2].take(ok) * d
    a, b, c = plane
    Z = Zw - (a * X + b * Y + c)
    lo, hi = OVERHEAD_BAND_M
    keep = (Z > lo) & (Z < hi) & (Y >= y_range[0]) & (Y <= y_range[1])
    return X[keep], Y[keep], Z[keep]


#: how far beyond a front (m) the floor is looked for beneath the structure: over 40 cm, so that
#: leaves hanging from a bench's front down to the floor (hiding its first 15-20 cm) leave the floor
#: beyond them in view, while a row's base a little behind a canopy's front ends it there
FLOOR_BEYOND_M = (0.08, 0.16, 0.24, 0.32, 0.4)


def _floor_seen_beyond(depth, intr, mount, plane, x0, slope, sign, y0, y1, beyond=FLOOR_BEYOND_M) -> float:
    """The share of floor points ``beyond`` metres outward of the floor line X = x0 + slope Y
    (between Y = y0 and y1) that the depth image sees as floor (its depth there is theirs)."""
    ys = np.linspace(y0, y1, 12)
    a, b, c = plane
    X = np.concatenate([x0 + slope * ys + sign * d for d in beyond])
    Y = np.tile(ys, len(beyond))
    u, v, zc = world_to_pixel(np.stack([X, Y, a * X + b * Y + c], axis=1), intr, mount)
    in_view, _, agrees = depth_agrees(depth, u, v, zc, 0.05)
    if int(in_view.sum()) < 6:
        return 0.0
    return float(np.mean(agrees[in_view]))


#: a bench's front holds at least this share of the points standing over the floor beyond it, up to
#: FRONT_DEPTH_M out (see :func:`overhead_lines`)
FRONT_SHARE = 0.12
FRONT_DEPTH_M = 0.6


def overhead_lines(pts, intr, mount, plane, *, depth=None, level_m: float = 0.04, band_m: float = 0.04,
                   min_points: int = 20, min_span_m: float = 1.2, min_reach_m: float = 0.15,
                   min_floor_seen: float = 0.5, min_front_share: float = FRONT_SHARE) -> list[tuple]:
    """The floor lines under the inner front of flat overhead structure, one per side at most
    (full-image coordinates), from :func:`overhead_points`.

    A bench's top stands over the floor, which runs on beneath it in the corridor's own material:
    nothing on the floor marks the bench's front, so no other source proposes it.  On each side
    the points at the structure's most common height there (within ``level_m``: a bench top is
    flat, leaves over it are not at one height) are measured, for every direction of
    _OVERHEAD_SLOPES at once, across the line through the sensor in that direction; their
    innermost (a low percentile, at least ``min_reach_m`` out) is the front, and the direction gathering the most points within
    ``band_m`` of it over ``min_span_m`` of Y is the structure's.  Refitted on the points along it
    (none may stand inward of it), holding ``min_front_share`` of all the points over the floor just
    beyond it (a canopy's innermost leaves do not), with ``min_floor_seen`` of the floor points
    FLOOR_BEYOND_M beyond it seen as floor (the floor runs on beneath a bench), its floor
    line is the proposal: (image line, (x0, slope, side sign)) of each; the verification decides."""
    X, Y, Z = pts
    if X.size < min_points:
        return []
    lo = OVERHEAD_BAND_M[0]
    out = []
    zbin = ((Z - lo) / 0.02).astype(np.intp)
    for sign in (1.0, -1.0):
        # the structure's level on this side: the most common height (2 cm bins)
        m = sign * X > 0.0
        if int(m.sum()) < min_points:
            continue
        level = lo + 0.02 * (int(np.argmax(np.bincount(zbin[m]))) + 0.5)
        on_level = np.abs(Z - level) <= level_m
        if int(on_level.sum()) < min_points:
            continue
        xl, yl = X[on_level], Y[on_level]
        # across every direction at once: each row the points on this side of the line through the
        # sensor, sorted by their reach (the others at +inf)
        reach = sign * (xl[None, :] - _OVERHEAD_SLOPES[:, None] * yl[None, :])
        cnt_side = (reach > 0.0).sum(axis=1)
        srt = np.sort(np.where(reach > 0.0, reach, np.inf), axis=1)
        k3 = np.minimum((0.03 * cnt_side).astype(np.intp), xl.size - 1)
        edge = srt[np.arange(srt.shape[0]), k3]
        near = np.abs(reach - edge[:, None]) <= band_m
        cnt = near.sum(axis=1)
        span = np.where(near, yl[None, :], -np.inf).max(axis=1) - np.where(near, yl[None, :], np.inf).min(axis=1)
        ok = (cnt_side >= min_points) & np.isfinite(edge) & (edge >= min_reach_m) & (cnt >= min_points) & \
            (span >= min_span_m)
        if not ok.any():
            continue
        k = int(np.argmax(np.where(ok, cnt, -1)))
        mine = reach[k] > 0.0            # this side of that direction's line
        near = near[k][mine]
        xl, yl = xl[mine], yl[mine]
        xs, ys = xl[near], yl[near]
        for _ in range(3):   # the front's own line: refit on the innermost points along it
            A = np.stack([np.ones(xs.size), ys], axis=1)
            (x0, slope), *_ = np.linalg.lstsq(A, xs, rcond=None)
            r = sign * (xl - (x0 + slope * yl))        # outward of the line: +
            near = np.abs(r) <= band_m
            if int(near.sum()) < min_points:
                break
            xs, ys = xl[near], yl[near]
        if int(near.sum()) < min_points or float(np.mean(r < -band_m)) > 0.05 or \
                float(ys.max() - ys.min()) < min_span_m:
            continue      # points of the structure stand inward of its front: not one straight front
        y0, y1 = float(ys.min()), float(ys.max())
        # a bench's front is one straight edge of a rigid top: a good share of all that stands over
        # the floor just beyond it (any height of the band, up to FRONT_DEPTH_M out) lies on it; the
        # innermost leaves of a canopy leaning over the floor are a small share of leaves at every
        # height and depth
        r_all = sign * (X - (x0 + slope * Y))
        beyond = m & (Y >= y0) & (Y <= y1) & (r_all > -band_m) & (r_all < FRONT_DEPTH_M)
        if xs.size < min_front_share * max(int(beyond.sum()), 1):
            continue
        a, b, c = plane
        # the floor runs on under the structure (a bench): floor points just beyond the front
        # are seen as floor where the depth image shows them (over bags, stems or a bed they are not)
        if depth is not None and _floor_seen_beyond(depth, intr, mount, plane, x0, slope, sign, y0, y1) < min_floor_seen:
            continue
        P = np.array([[x0 + slope * y, y, a * (x0 + slope * y) + b * y + c] for y in (y0, y1)])
        u, v, zc = world_to_pixel(P, intr, mount)
        if not (np.all(zc > 0) and np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
            continue
        line = _line_from_segment(float(u[0]), float(v[0]), float(u[1]), float(v[1]))
        if line is not None:
            out.append((ImageLine(line.a, line.b, int(xs.size), int(xs.size), line.row_min, line.row_max, 0.0),
                        (float(x0), float(slope), sign)))
    return out


#: a floor line parallel to a clear edge is proposed where this share of its samples has a Canny
#: pixel within 2 px (and no width next to it has more)
PARALLEL_MIN_CANNY = 0.4


def parallel_lines(edges, maps, widths, *, max_anchors: int = 3, per_anchor: int = 2,
                   samples: int = 24) -> list[ImageLine]:
    """Floor lines parallel to the clearest measured ``edges``, one of ``widths`` away across
    the corridor, where the image has an edge along them (full-image coordinates).

    The two edges of a corridor are parallel on the floor and a corridor keeps its width.  Where
    one edge is clear and the other is broken or faint (leaves over it, a weak change of material),
    no proposal source may hold the other.  Here it is looked for along the floor lines parallel to
    each clear edge (Canny share >= 0.5 along it, 1 m long, on the floor as an edge), at each of
    ``widths`` (measured square to the edges) on the side the floor lies: the Canny share along each
    line (:func:`~kinect_nav.detect.verify.canny_shares`, within 2 px); each local maximum at
    PARALLEL_MIN_CANNY or above is a proposal, the strongest ``per_anchor`` per side.  The sensor
    must lie between the two lines (:func:`~kinect_nav.detect.verify.sensor_outside`, the rule
    :func:`~kinect_nav.detect.verify.pair_geometry` applies).
    The verification decides."""
    widths = np.asarray(widths, np.float64)
    anchors = [e for e in edges if e.canny >= 0.5 and e.length_m >= 1.0 and max(e.on_floor) >= 0.8]
    anchors.sort(key=lambda e: -e.canny * e.length_m)
    out: list[ImageLine] = []
    if widths.size == 0:
        return out
    floor_z = -maps.mount.height_m
    for e in anchors[:max_anchors]:
        ys = linspace(e.y_lo, e.y_hi, samples)
        cos_a = math.cos(e.angle)
        # on_floor[0]: the floor reaches the line from its right (a left edge): the other edge lies
        # to the right (-X); on_floor[1]: a right edge, the other to the left
        for sign, on in ((-1.0, e.on_floor[0]), (1.0, e.on_floor[1])):
            if on < 0.6:
                continue
            x0 = e.x0 + sign * widths / cos_a
            keep = ~sensor_outside(0.5 * (e.x0 + x0), widths, cos_a)
            if not keep.any():
                continue
            x0 = x0[keep]
            X = x0[:, None] + e.slope * ys[None, :]
            P = np.stack([X.ravel(), np.tile(ys, x0.size), np.full(X.size, floor_z)], axis=1)
            u, v, zc = world_to_pixel(P, maps.intr, maps.mount)
            u, v, zc = u.reshape(X.shape), v.reshape(X.shape), zc.reshape(X.shape)
            ok = (zc > 0) & np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u < maps.intr.width) & \
                (v >= maps.r0) & (v < maps.intr.height)
            u, v = np.where(ok, u, -1.0), np.where(ok, v, -1.0)
            share = np.where(ok.sum(axis=1) >= samples // 2, canny_shares(maps, u, v - maps.r0, ok), 0.0)
            peak = (share >= PARALLEL_MIN_CANNY) & (share >= np.r_[share[1:], -1.0]) & \
                (share >= np.r_[-1.0, share[:-1]])
            for k in np.flatnonzero(peak)[np.argsort(-share[peak], kind="stable")][:per_anchor]:
                seen = np.flatnonzero(ok[k])
                i0, i1 = int(seen[0]), int(seen[-1])
                line = _line_from_segment(float(u[k, i0]), float(v[k, i0]), float(u[k, i1]), float(v[k, i1]))
                if line is not None:
                    out.append(line)
    return out
