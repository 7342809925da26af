"""Stages 6-8: root edges, Canny edges and the corresponding edges."""

from __future__ import annotations

import cv2
import math

import numpy as np

from kinect_nav.detect.arrays import unique_ints


def side_boundaries(region: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right boundary pixels of a region (bool maps).

    A left-boundary pixel is inside the region with its left neighbour outside
    (the region lies to its right); mirrored for the right boundary.  Pixels on
    the image's left/right border are not boundaries (the image ends there,
    not the region), nor are top and bottom boundaries (no horizontal step).
    """
    r = np.asarray(region, bool)
    left = np.zeros_like(r)
    right = np.zeros_like(r)
    # (a & ~b of bools is a > b: one ufunc into the output, no temporaries)
    np.greater(r[:, 1:], r[:, :-1], out=left[:, 1:])
    np.greater(r[:, :-1], r[:, 1:], out=right[:, :-1])
    return left, right


def root_edges(candidate_region: np.ndarray, dominant_region: np.ndarray, slack: int = 1
               ) -> tuple[np.ndarray, np.ndarray]:
    """Stage 6: the edges the two regions have in common, split into (left, right).

    A left root-edge pixel is a left-boundary pixel of the candidate region
    that lies within ``slack`` pixels (in its row) of a left-boundary pixel of
    the dominant-colour region; the same on the right.  The candidate region's
    boundaries where depth ends (near and far limits, depth holes) are inside
    the dominant-colour region and so are not common: only the corridor's true
    side edges remain.
    """
    al, ar = side_boundaries(candidate_region)
    bl, br = side_boundaries(dominant_region)
    if slack > 0:
        k = np.ones((1, 2 * slack + 1), np.uint8)
        bl = cv2.dilate(bl.view(np.uint8), k).view(bool)
        br = cv2.dilate(br.view(np.uint8), k).view(bool)
    return al & bl, ar & br


def canny_edges(rgb: np.ndarray, median_ksize: int, low: float, high: float) -> np.ndarray:
    """Stage 7: Canny edges (uint8 0/255) of the median-filtered grey image."""
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    if median_ksize > 1:
        grey = cv2.medianBlur(grey, median_ksize)
    return cv2.Canny(grey, low, high, L2gradient=False)


def corresponding_pixels(rows: np.ndarray, cols: np.ndarray, canny: np.ndarray, tolerance: int
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Stage 8 as pixel lists: for each root-edge pixel (i, j), the Canny pixels of row i
    in columns [j - tol, j + tol], each pixel once, in raster order (rows, cols)."""
    rows = np.asarray(rows, np.intp)
    cols = np.asarray(cols, np.intp)
    if rows.size == 0:
        e = np.zeros(0, np.intp)
        return e, e
    h, w = canny.shape
    off = np.arange(-tolerance, tolerance + 1)
    c = (cols[:, None] + off[None, :]).ravel()
    r = np.repeat(rows, off.size)
    ok = (c >= 0) & (c < w) & (r >= 0) & (r < h)
    flat = r[ok] * w + c[ok]
    flat = flat[canny.ravel()[flat] > 0]
    flat = unique_ints(flat)
    return (flat // w).astype(np.intp), (flat % w).astype(np.intp)


def corresponding_edges(rows: np.ndarray, cols: np.ndarray, canny: np.ndarray, tolerance: int) -> np.ndarray:
    """Stage 8: for each root-edge pixel (i, j), the Canny pixels of row i in [j - tol, j + tol].

    Vectorised over the root pixels and the 2 tol + 1 column offsets.  Returns a
    bool map the size of ``canny``.  (The paper's pseudo-code loops k from
    j - tol to j + tol - 1; the symmetric interval of its text is used.)
    """
    out = np.zeros(canny.shape, bool)
    r, c = corresponding_pixels(rows, cols, canny, tolerance)
    out[r, c] = True
    return out


# --------------------------------------------------------------------------- beyond the paper


def _shift_dilate(m: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """out[i, j] = any(m[i, j + k] for k in lo..hi)."""
    k = hi - lo + 1
    kernel = np.ones((1, k), np.uint8)
    # cv2.dilate: dst(j) = max over kernel columns c of src(j + c - anchor)
    return cv2.dilate(m.view(np.uint8), kernel, anchor=(-lo, 0), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0).view(bool)


def root_edges_inward(candidate_region: np.ndarray, dominant_region: np.ndarray, slack: int = 1,
                      inward: int = 7, at: str = "colour", sides: tuple | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Root edges where the two regions' side boundaries may be up to ``inward`` pixels apart.

    The floor-height (candidate) region runs a little way up the rows' vertical
    faces (grow-bags, pots, pipe-rails): everything within the height tolerance
    is "floor".  Its side boundary therefore lies OUTWARD of the true edge, by a
    few pixels at the far end and more near the sensor.  The dominant-colour
    boundary is at the true edge wherever the colours differ.  A left root-edge
    pixel is a left boundary pixel of the dominant-colour region with a left
    boundary pixel of the candidate region at most ``inward`` pixels to its
    left (or ``slack`` to its right); mirrored on the right.  ``at="colour"``
    puts the root pixel on the colour boundary; ``at="height"`` on the
    floor-height boundary (outward of the true edge by at most the face's
    image width at the fine tolerance), from where the corresponding-edge
    search looks inward: this also finds the edge when a shaded strip along
    the rows' base pulls the colour boundary inward.  ``sides``: the two regions'
    ``side_boundaries`` when the caller has them.
    """
    (al, ar), (bl, br) = sides if sides is not None else (side_boundaries(candidate_region),
                                                          side_boundaries(dominant_region))
    if at == "colour":
        # left: A's boundary at column j + k, k in [-inward, slack]
        return bl & _shift_dilate(al, -inward, slack), br & _shift_dilate(ar, -slack, inward)
    # at the floor-height boundary: B's boundary at j + k, k in [-slack, inward]
    return al & _shift_dilate(bl, -slack, inward), ar & _shift_dilate(br, -inward, slack)


def corresponding_pixels_inward(rows: np.ndarray, cols: np.ndarray, canny: np.ndarray, tolerance: int,
                                inward: int, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Per root pixel, one Canny pixel of its row in [j - tol, j + tol + inward] (left side;
    mirrored on the right): the nearest, where an inward pixel at distance k counts as
    an outward one at k/2.  Unique pixels, raster order."""
    rows = np.asarray(rows, np.intp)
    cols = np.asarray(cols, np.intp)
    if rows.size == 0:
        e = np.zeros(0, np.intp)
        return e, e
    h, w = canny.shape
    # candidates in order of preference: nearest first, an inward pixel before an outward one
    # at half the distance (the floor-height boundary lies outward of the true edge; foliage
    # texture just outside the floor must not win)
    d = np.arange(-tolerance, tolerance + inward + 1)                  # + = inward (left side)
    cost = np.where(d >= 0, d, -2 * d)
    d = d[np.argsort(cost, kind="stable")]
    off = d if side == "left" else -d
    c = cols[:, None] + off[None, :]
    inside = (c >= 0) & (c < w)
    cc = np.minimum(np.maximum(c, 0), w - 1)     # (np.clip of ints, without its wrapper's cost)
    # (a flat take: the same pixels as canny[rows[:, None], cc], several times cheaper)
    hit = (np.ascontiguousarray(canny).ravel().take(cc + (rows * w)[:, None]) > 0) & inside
    anyhit = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    r = rows[anyhit]
    cs = cc[anyhit, first[anyhit]]
    flat = unique_ints(r * w + cs)
    return (flat // w).astype(np.intp), (flat % w).astype(np.intp)


_ARANGE32: dict = {}


def _aranges_f32(n: int) -> np.ndarray:
    """``np.arange(n, dtype=np.float32)``, made once per n (read-only)."""
    a = _ARANGE32.get(n)
    if a is None:
        a = _ARANGE32[n] = np.arange(n, dtype=np.float32)
        a.setflags(write=False)
    return a


def region_centre_line(region: np.ndarray) -> tuple[float, float] | None:
    """The region's centre column per row as a line col = a * row + b (weighted least squares).

    The corridor floor's centre line is a straight line in the image; left-edge
    pixels lie left of it and right-edge pixels right of it, which keeps a
    notch or hole in a region (whose sides also have left and right
    boundaries) from feeding the wrong edge.  None without 3 rows of support.
    """
    r = np.ascontiguousarray(region, bool)
    h, w = r.shape
    # pixels per row, and the sum of their columns: integers, exact in float32 in any order (the
    # same values as a per-row float32 product on the rows kept; one pass over the map)
    r32 = r.view(np.uint8).astype(np.float32)
    n = cv2.reduce(r32, 1, cv2.REDUCE_SUM).ravel().astype(np.float64)
    rows = np.flatnonzero(n >= 2)
    if rows.size < 3:
        return None
    colsum = (r32 @ _aranges_f32(w)).take(rows)
    wts = n.take(rows)
    mean = colsum / wts
    # (np.average's arithmetic, without its checks)
    scl = wts.sum()
    rm = np.multiply(rows, wts, dtype=np.float64).sum() / scl
    cm = np.multiply(mean, wts, dtype=np.float64).sum() / scl
    var = np.sum(wts * (rows - rm) ** 2)
    if var <= 0:
        return 0.0, float(cm)
    a = float(np.sum(wts * (rows - rm) * (mean - cm)) / var)
    return a, float(cm - a * rm)


def split_by_centre(left: np.ndarray, right: np.ndarray, line: tuple[float, float] | None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Drop left-boundary pixels right of the centre line and right-boundary pixels left of it."""
    if line is None:
        return left, right
    is_left = centre_side_mask(left.shape, line)
    return left & is_left, right & ~is_left


def centre_side_mask(shape: tuple, line: tuple[float, float]) -> np.ndarray:
    """The pixels left of the centre line col = a * row + b (bool map of ``shape``)."""
    h, w = shape
    centre = line[0] * np.arange(h, dtype=np.float32) + np.float32(line[1])
    cols = np.arange(w, dtype=np.float32)
    return cols[None, :] < centre[:, None]


def band_hits(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, ok: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """The nonzero pixels of ``image`` at (rows[i], cols[i, k]) where ``ok[i, k]``, in (i, k)
    order: one flat gather instead of 2-D boolean indexing (the same pixels, the same order)."""
    h, w = image.shape
    flat = cols + (rows * w)[:, None]
    flat[~ok] = 0
    img = np.ascontiguousarray(image).ravel()
    idx = np.flatnonzero(ok & (img.take(flat) != 0))
    return rows.take(idx // cols.shape[1]), cols.ravel().take(idx)


def canny_on_line(canny, line, lo, hi, tol):
    """The Canny pixels within ``tol`` of ``line`` in rows lo..hi (an edge placed by depth takes the
    image's own edge pixels along it, wherever the colour regions end).  Only the few columns
    around the line are read in each row."""
    lo, hi = max(int(lo), 0), min(int(hi), canny.shape[0] - 1)
    if hi < lo:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    rows = np.arange(lo, hi + 1)
    centre = line.col(rows)
    k = int(math.ceil(tol))
    cols = np.rint(centre).astype(np.intp)[:, None] + np.arange(-k, k + 1)[None, :]
    ok = (cols >= 0) & (cols < canny.shape[1]) & (np.abs(cols - centre[:, None]) <= tol)
    return band_hits(canny, rows, cols, ok)
