"""Beyond the paper (10): bridging breaks in the Canny edge.

The paper's growth stops at the first break of the Canny edge and loses the
rest of the edge behind it (its Fig. 7, last frame).  A straight corridor edge
on a flat floor is a straight line in the image (pinhole camera, lens
distortion ignored), so each edge is fitted robustly, from all of its grown
pixels, with a RANSAC line ``col = a * row + b`` (rows are the free variable:
corridor edges are far from horizontal in the image).  Then the Canny pixels
within ``tolerance`` of the fitted line, inside the allowed band, are taken as
new seeds and grown from again: growth resumes on the far side of every break.
The fit is refined by least squares on its inliers.  Deterministic: the RANSAC
samples come from a fixed-seed generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinect_nav.detect.growth import directional_growth


@dataclass(frozen=True)
class ImageLine:
    """col = a * row + b, fitted on ``n_inliers`` of ``n`` pixels, rows row_min..row_max."""

    a: float
    b: float
    n: int
    n_inliers: int
    row_min: int
    row_max: int
    rms: float

    def col(self, row):
        return self.a * np.asarray(row, np.float64) + self.b


def fit_line(rows: np.ndarray, cols: np.ndarray, threshold: float = 2.0, iterations: int = 64,
             seed: int = 0, max_points: int = 2000) -> ImageLine | None:
    """Robust (RANSAC + least squares) fit of col = a*row + b; None with fewer than 8 pixels."""
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    n = r.size
    if n < 8 or np.ptp(r) < 4:
        return None
    rng = np.random.default_rng(seed)
    if n > max_points:
        sel = rng.choice(n, max_points, replace=False)
        rs, cs = r[sel], c[sel]
    else:
        rs, cs = r, c
    m = rs.size
    i = rng.integers(0, m, iterations)
    j = rng.integers(0, m, iterations)
    dr = rs[j] - rs[i]
    good = np.abs(dr) >= 2
    if not good.any():
        return None
    i, j, dr = i[good], j[good], dr[good]
    a = (cs[j] - cs[i]) / dr
    b = cs[i] - a * rs[i]
    res = np.abs(cs[None, :] - (a[:, None] * rs[None, :] + b[:, None]))
    score = (res <= threshold).sum(axis=1)
    k = int(np.argmax(score))
    inl = np.abs(c - (a[k] * r + b[k])) <= threshold
    for _ in range(2):  # least-squares refinement on the inliers
        if inl.sum() < 4 or np.ptp(r[inl]) < 2:
            break
        A = np.stack([r[inl], np.ones(int(inl.sum()))], axis=1)
        sol, *_ = np.linalg.lstsq(A, c[inl], rcond=None)
        ak, bk = float(sol[0]), float(sol[1])
        inl = np.abs(c - (ak * r + bk)) <= threshold
        a[k], b[k] = ak, bk
    res_in = c[inl] - (a[k] * r[inl] + b[k])
    rms = float(np.sqrt(np.mean(res_in ** 2))) if res_in.size else float("inf")
    return ImageLine(float(a[k]), float(b[k]), int(n), int(inl.sum()),
                     int(r[inl].min()) if inl.any() else 0, int(r[inl].max()) if inl.any() else 0, rms)


def line_band_seeds(line: ImageLine, allowed: np.ndarray, tolerance: float, row_lo: int, row_hi: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Allowed pixels within ``tolerance`` columns of the line, rows row_lo..row_hi (inclusive)."""
    h, w = allowed.shape
    row_lo, row_hi = max(0, row_lo), min(h - 1, row_hi)
    if row_hi < row_lo:
        e = np.zeros(0, np.intp)
        return e, e
    rows = np.arange(row_lo, row_hi + 1)
    centre = np.rint(line.col(rows)).astype(np.intp)
    t = int(np.ceil(tolerance))
    rr = np.repeat(rows, 2 * t + 1)
    cc = (centre[:, None] + np.arange(-t, t + 1)[None, :]).ravel()
    ok = (cc >= 0) & (cc < w)
    rr, cc = rr[ok], cc[ok]
    hit = np.asarray(allowed)[rr, cc] != 0
    return rr[hit], cc[hit]


def bridge_gaps(allowed: np.ndarray, rows: np.ndarray, cols: np.ndarray, side: str, row_lo: int, row_hi: int,
                tolerance: float = 2.0) -> tuple[np.ndarray, np.ndarray, ImageLine | None]:
    """Fit the grown edge, re-seed along the fitted line and grow again: the bridged edge."""
    line = fit_line(rows, cols, threshold=tolerance)
    if line is None or line.n_inliers < 8:
        return rows, cols, line
    sr, sc = line_band_seeds(line, allowed, tolerance, row_lo, row_hi)
    if sr.size == 0:
        return rows, cols, line
    gr, gc = directional_growth(allowed, sr, sc, side)
    # keep only what stays near the line: growth from a new seed may wander into foliage
    near = np.abs(gc - line.col(gr)) <= 3 * tolerance
    rows = np.concatenate([rows, gr[near]])
    cols = np.concatenate([cols, gc[near]])
    line2 = fit_line(rows, cols, threshold=tolerance)
    return rows, cols, line2 or line
