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

from kinect_nav.detect.edges import band_hits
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


_DRAWS: dict = {}


def _draws(seed: int, iterations: int) -> np.ndarray:
    """The RANSAC draws (iterations x 2 uniform numbers in [0, 1)) of a seed, made once: a fit
    is deterministic and creating a generator per fit costs more than the fit's arithmetic."""
    u = _DRAWS.get((seed, iterations))
    if u is None:
        u = np.random.default_rng(seed).random((iterations, 2))
        u.setflags(write=False)
        _DRAWS[(seed, iterations)] = u
    return u


_PAIRS: dict = {}


def _pair_draws(seed: int, iterations: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The draws as ranks among ``m`` sorted points: ``(u * q).astype(intp)`` of the first column
    (a rank in the lowest q = int(0.4 m)) and ``(m - q) + (u * q).astype(intp)`` of the second (a
    rank in the highest q), made once per m."""
    got = _PAIRS.get((seed, iterations, m))
    if got is None:
        u = _draws(seed, iterations)
        q = max(1, int(0.4 * m))
        got = (u[:, 0] * q).astype(np.intp), (m - q) + (u[:, 1] * q).astype(np.intp)
        for a in got:
            a.setflags(write=False)
        if len(_PAIRS) > 4096:
            _PAIRS.clear()
        _PAIRS[(seed, iterations, m)] = got
    return got


_SPREAD: dict = {}


def _spread(n: int, k: int) -> np.ndarray:
    """``np.linspace(0, n - 1, k).astype(intp)``, made once per (n, k) (linspace costs ~30 us)."""
    got = _SPREAD.get((n, k))
    if got is None:
        got = np.linspace(0, n - 1, k).astype(np.intp)
        got.setflags(write=False)
        if len(_SPREAD) > 1024:
            _SPREAD.clear()
        _SPREAD[(n, k)] = got
    return got


def fit_line(rows: np.ndarray, cols: np.ndarray, threshold: float = 2.0, iterations: int = 40,
             seed: int = 0, max_points: int = 256, slope_hint: float | None = None,
             slope_tol: float = 0.35) -> ImageLine | None:
    """Robust (RANSAC + least squares) fit of col = a*row + b; None with fewer than 8 pixels."""
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    n = r.size
    if n < 8:
        return None
    subset = n > max_points
    if subset:
        if r.max() - r.min() < 4:   # (np.ptp)
            return None
        # an evenly spread subset (deterministic; cheaper than a random choice without replacement)
        sel = _spread(n, max_points)
        rs, cs = r[sel], c[sel]
        order = np.argsort(rs, kind="stable")
    else:
        rs, cs = r, c
        order = np.argsort(rs, kind="stable")
        if rs[order[-1]] - rs[order[0]] < 4:   # (np.ptp: the sorted ends are the min and the max)
            return None
    m = rs.size
    # pairs that span the edge: one point from the lower rows, one from the upper rows (a line
    # through two points far apart is well determined; near pairs waste iterations)
    lo, hi = _pair_draws(seed, iterations, m)
    i = order[lo]
    j = order[hi]
    ri = rs[i]
    dr = rs[j] - ri          # >= 0: j's rank is above i's
    good = dr >= 2
    if not good.all():
        if not good.any():
            return None
        i, j, ri, dr = i[good], j[good], ri[good], dr[good]
    ci = cs[i]
    a = (cs[j] - ci) / dr
    b = ci - a * ri
    if slope_hint is not None:  # only hypotheses near the expected direction
        near = np.abs(a - slope_hint) <= slope_tol
        if not near.any():
            return None
        a, b = a[near], b[near]
    # residuals |c - (a r + b)| of every hypothesis (one (k, m) temporary, the same arithmetic)
    res = np.multiply.outer(a, rs)
    res += b[:, None]
    np.subtract(cs, res, out=res)
    np.abs(res, out=res)
    hits = res <= threshold
    score = hits.sum(axis=1, dtype=np.int32)   # (counts: exact in any integer type)
    k = int(np.argmax(score))
    ak, bk = float(a[k]), float(b[k])
    # least-squares refinement on the inliers, twice.  Without a subset, the best hypothesis's
    # row of ``hits`` is its inlier mask (the same arithmetic).  When the second mask is the
    # first, the second solution is the first (the same inputs) and its residuals are known.
    inl = hits[k] if not subset else np.abs(c - (ak * r + bk)) <= threshold
    ri_, ci_ = r[inl], c[inl]
    sol = _lsq(ri_, ci_)
    if sol is None:
        return _summarise(ak, bk, r, c, threshold)
    ak, bk = sol
    res = c - (ak * r + bk)
    inl2 = np.abs(res) <= threshold
    if inl2.tobytes() == inl.tobytes():
        return _summarised(ak, bk, r, res, inl2, ri_)
    ri_ = r[inl2]
    sol = _lsq(ri_, c[inl2])
    if sol is None:
        return _summarised(ak, bk, r, res, inl2, ri_)
    if sol == (ak, bk):   # (the line of ``res``; its own values kept, signed zeros and all)
        return _summarised(sol[0], sol[1], r, res, inl2, ri_)
    ak, bk = sol
    return _summarise(ak, bk, r, c, threshold)


def _lsq(r: np.ndarray, c: np.ndarray):
    """Least-squares (a, b) of c = a r + b in closed form, None if degenerate."""
    n = r.size
    if n < 4:
        return None
    rm, cm = r.sum() / n, c.sum() / n     # (== r.mean(), c.mean(), bit for bit)
    dr = r - rm
    var = float(dr @ dr)
    if var < 1.0:
        return None
    a = float(dr @ (c - cm)) / var
    return a, float(cm - a * rm)


def _summarise(a: float, b: float, r: np.ndarray, c: np.ndarray, threshold: float) -> ImageLine:
    res = c - (a * r + b)
    inl = np.abs(res) <= threshold
    return _summarised(a, b, r, res, inl, None)


def _summarised(a: float, b: float, r: np.ndarray, res: np.ndarray, inl: np.ndarray,
                ri: np.ndarray | None) -> ImageLine:
    """The line's summary from its residuals ``res`` and inlier mask (``ri``: ``r[inl]`` if known)."""
    if ri is None:
        n_in = int(np.count_nonzero(inl))
        if not n_in:
            return ImageLine(a, b, int(r.size), 0, 0, 0, float("inf"))
        ri = r[inl]
    else:
        n_in = int(ri.size)
        if not n_in:
            return ImageLine(a, b, int(r.size), 0, 0, 0, float("inf"))
    x = res[inl]
    rms = float(np.sqrt(np.square(x).sum() / n_in))      # (== sqrt(mean(x ** 2)))
    return ImageLine(a, b, int(r.size), n_in, int(ri.min()), int(ri.max()), rms)


def refine_line(line: ImageLine, rows: np.ndarray, cols: np.ndarray, threshold: float) -> ImageLine:
    """One least-squares step of an existing fit on a (larger) pixel set."""
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    inl = np.abs(c - line.col(r)) <= threshold
    sol = _lsq(r[inl], c[inl])
    a, b = sol if sol is not None else (line.a, line.b)
    return _summarise(a, b, r, c, threshold)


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
    cc = centre[:, None] + np.arange(-t, t + 1)[None, :]
    return band_hits(np.asarray(allowed), rows, cc, (cc >= 0) & (cc < w))


def innermost_line(rows: np.ndarray, cols: np.ndarray, side: str, threshold: float = 2.0,
                   min_pixels: int = 30, band: float = 6.0, max_slope_diff: float = 0.3,
                   min_span_ratio: float = 0.3, slope_hint: float | None = None) -> ImageLine | None:
    """The robust line of an edge, preferring the innermost of several parallel candidates.

    Through a gap in a row, the floor beside the corridor and the next row's
    grow-bags are visible: their boundary is a second line, parallel to the
    true edge and farther out, and sometimes longer.  The corridor edge is the
    inner one: after each fit, if enough pixels lie inward of the line (beyond
    ``band``) to make a line of their own, nearly parallel (image slopes within
    ``max_slope_diff``) and at least ``min_span_ratio`` as long in rows, that line
    is taken instead.
    """
    r = np.asarray(rows)
    c = np.asarray(cols)
    line = fit_line(r, c, threshold=threshold, slope_hint=slope_hint)
    for _ in range(2):
        if line is None:
            return None
        off = c - line.col(r)
        inner = off > band if side == "left" else off < -band
        n_inner = int(inner.sum())
        if n_inner < min_pixels:
            return line
        ri, ci = r[inner], c[inner]
        # a candidate's rows are some of these pixels' rows: if they span too few rows, no
        # candidate can be long enough (the answer of fitting it, without the fit; int() as in
        # the candidate's row_min/row_max, monotone, so this span bounds the candidate's)
        span = line.row_max - line.row_min
        if int(ri.max()) - int(ri.min()) < min_span_ratio * span:
            return line
        cand = fit_line(ri, ci, threshold=threshold, slope_hint=slope_hint)
        if cand is None or cand.n_inliers < min_pixels or cand.n_inliers < 0.5 * n_inner:
            return line
        # a second corridor-edge candidate is parallel to the first and long: not a bag end,
        # a stain or a shadow stub
        cspan = cand.row_max - cand.row_min
        if abs(cand.a - line.a) > max_slope_diff or cspan < min_span_ratio * span:
            return line
        line = cand
        r, c = ri, ci
    return line


def bridge_gaps(allowed: np.ndarray, rows: np.ndarray, cols: np.ndarray, side: str, row_lo: int, row_hi: int,
                tolerance: float = 2.0, regrow: bool = False, min_pixels: int = 30, band: float = 6.0,
                slope_hint: float | None = None) -> tuple[np.ndarray, np.ndarray, ImageLine | None]:
    """Fit the grown edge robustly, collect the allowed pixels along the fitted line: the bridged edge.

    With ``regrow`` the collected pixels also seed a new directional growth
    (kept only near the line); without it (default, cheaper) the band itself is
    the continuation, which on a straight edge is the same set.
    """
    line = innermost_line(rows, cols, side, threshold=tolerance, min_pixels=min_pixels, band=band,
                          slope_hint=slope_hint)
    if line is None or line.n_inliers < 8:
        return rows, cols, line
    sr, sc = line_band_seeds(line, allowed, tolerance, row_lo, row_hi)
    if sr.size == 0:
        return rows, cols, line
    if regrow:
        gr, gc = directional_growth(allowed, sr, sc, side)
        near = np.abs(gc - line.col(gr)) <= 3 * tolerance
        sr = np.concatenate([sr, gr[near]])
        sc = np.concatenate([sc, gc[near]])
    rows = np.concatenate([rows, sr])
    cols = np.concatenate([cols, sc])
    return rows, cols, refine_line(line, rows, cols, tolerance)
