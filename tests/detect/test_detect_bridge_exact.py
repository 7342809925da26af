"""fit_line and innermost_line against their plain forms (the arithmetic before the shortcuts):
the shortcuts (reused inlier masks and residuals, the converged second refinement, the span
early-out) must give the same lines bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from kinect_nav.detect import bridge as B


def _plain_fit(rows, cols, threshold=2.0, iterations=40, seed=0, max_points=256, slope_hint=None,
               slope_tol=0.35):
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    n = r.size
    if n < 8 or r.max() - r.min() < 4:
        return None
    if n > max_points:
        sel = np.linspace(0, n - 1, max_points).astype(np.intp)
        rs, cs = r[sel], c[sel]
    else:
        rs, cs = r, c
    m = rs.size
    order = np.argsort(rs, kind="stable")
    q = max(1, int(0.4 * m))
    u = np.random.default_rng(seed).random((iterations, 2))
    i = order[(u[:, 0] * q).astype(np.intp)]
    j = order[(m - q) + (u[:, 1] * q).astype(np.intp)]
    ri, rj = rs[i], rs[j]
    dr = rj - ri
    good = np.abs(dr) >= 2
    if not good.any():
        return None
    i, j, ri, dr = i[good], j[good], ri[good], dr[good]
    a = (cs[j] - cs[i]) / dr
    b = cs[i] - a * ri
    if slope_hint is not None:
        near = np.abs(a - slope_hint) <= slope_tol
        if not near.any():
            return None
        a, b = a[near], b[near]
    score = [(np.abs(cs - (a[h] * rs + b[h])) <= threshold).sum() for h in range(a.size)]
    k = int(np.argmax(score))
    ak, bk = float(a[k]), float(b[k])
    for _ in range(2):
        inl = np.abs(c - (ak * r + bk)) <= threshold
        sol = B._lsq(r[inl], c[inl])
        if sol is None:
            break
        ak, bk = sol
    res = c - (ak * r + bk)
    inl = np.abs(res) <= threshold
    n_in = int(inl.sum())
    if not n_in:
        return B.ImageLine(ak, bk, int(r.size), 0, 0, 0, float("inf"))
    rms = float(np.sqrt(np.mean(res[inl] ** 2)))
    return B.ImageLine(ak, bk, int(r.size), n_in, int(r[inl].min()), int(r[inl].max()), rms)


def _plain_innermost(rows, cols, side, threshold=2.0, min_pixels=30, band=6.0, max_slope_diff=0.3,
                     min_span_ratio=0.3, slope_hint=None):
    r, c = np.asarray(rows), np.asarray(cols)
    line = B.fit_line(r, c, threshold=threshold, slope_hint=slope_hint)
    for _ in range(2):
        if line is None:
            return None
        off = c - line.col(r)
        inner = off > band if side == "left" else off < -band
        if int(inner.sum()) < min_pixels:
            return line
        cand = B.fit_line(r[inner], c[inner], threshold=threshold, slope_hint=slope_hint)
        if cand is None or cand.n_inliers < min_pixels or cand.n_inliers < 0.5 * int(inner.sum()):
            return line
        span, cspan = line.row_max - line.row_min, cand.row_max - cand.row_min
        if abs(cand.a - line.a) > max_slope_diff or cspan < min_span_ratio * span:
            return line
        line = cand
        r, c = r[inner], c[inner]
    return line


def _bits(line):
    if line is None:
        return None
    return tuple(np.float64(getattr(line, f)).tobytes() for f in ("a", "b", "n", "n_inliers", "row_min", "row_max", "rms"))


def _edge(rng, n, float_rows=False):
    a, b = rng.normal(0, 0.5), rng.normal(100, 30)
    r = rng.integers(0, 240, n)
    if rng.random() < 0.5:
        r = np.sort(r)
    c = np.rint(a * r + b + rng.normal(0, rng.uniform(0.2, 4), n)).astype(np.intp)
    out = rng.random(n) < rng.uniform(0, 0.6)
    c[out] = rng.integers(0, 320, int(out.sum()))
    if float_rows:
        r = r + rng.random(n)
    return a, r, c


@pytest.mark.parametrize("seed", range(4))
def test_fit_line_matches_plain_form(seed):
    rng = np.random.default_rng(seed)
    for _ in range(150):
        a, r, c = _edge(rng, int(rng.integers(5, 600)), float_rows=rng.random() < 0.3)
        kw = dict(threshold=float(rng.choice([1.0, 1.3, 2.0, 2.5, 5.0])))
        if rng.random() < 0.5:
            kw.update(slope_hint=a + rng.normal(0, 0.2), slope_tol=float(rng.choice([0.15, 0.35])))
        if rng.random() < 0.3:
            kw.update(iterations=24, max_points=200)
        assert _bits(B.fit_line(r, c, **kw)) == _bits(_plain_fit(r, c, **kw))


@pytest.mark.parametrize("seed", range(3))
def test_innermost_line_matches_plain_form(seed):
    rng = np.random.default_rng(100 + seed)
    for _ in range(100):
        side = "left" if rng.random() < 0.5 else "right"
        _, r, c = _edge(rng, int(rng.integers(40, 500)))
        # a second, parallel line farther in over some rows (sometimes short)
        k = int(rng.integers(0, 200))
        r2 = rng.integers(0, int(rng.integers(5, 240)), k)
        c2 = np.rint(np.interp(r2, np.sort(r), c[np.argsort(r, kind="stable")])).astype(np.intp)
        c2 += int(rng.integers(8, 40)) * (1 if side == "left" else -1)
        r, c = np.concatenate([r, r2]), np.concatenate([c, c2])
        assert _bits(B.innermost_line(r, c, side)) == _bits(_plain_innermost(r, c, side))
