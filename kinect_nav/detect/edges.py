"""Stages 6-8: root edges, Canny edges and the corresponding edges."""

from __future__ import annotations

import cv2
import numpy as np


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
    left[:, 1:] = r[:, 1:] & ~r[:, :-1]
    right[:, :-1] = r[:, :-1] & ~r[:, 1:]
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
    flat = np.unique(flat)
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
