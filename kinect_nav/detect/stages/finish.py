"""The end of every composition: edge labels, the edges' lines, blocked and obstacle tests.

:class:`Finish` writes the edge map (replay-output.md: 1 left, 2 right; a pixel
claimed by both sides keeps the left label), fits each side's line where no stage
gave one, and drops an edge with too little support.  With both edges, the
corridor between them is tested for what stands in it (:func:`corridor_blocked`)
and, beyond the paper, followed ahead for an obstacle (:class:`ObstacleLookahead`).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Optional

import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.arrays import unique_ints
from kinect_nav.detect.bridge import ImageLine, fit_line
from kinect_nav.detect.state import FrameGeometry, FrameState


#: the blocked test looks at the floor up to this far ahead (the Kinect's depth range): beyond it
#: the edge lines converge on the vanishing point and cross, which is no evidence of a blockage
BLOCKED_RANGE_M = 6.0


@lru_cache(maxsize=16)
def _blocked_far_row(g: FrameGeometry) -> float:
    """The image row of the floor BLOCKED_RANGE_M straight ahead (once per geometry)."""
    _, v, ahead = g.floor_ahead([BLOCKED_RANGE_M])
    return float(v[0]) if bool(ahead[0]) and np.isfinite(v[0]) else 0.0


def corridor_blocked(off_floor: np.ndarray, left: ImageLine, right: ImageLine, r0: int, s: int,
                     far_row: float = 0.0) -> Optional[float]:
    """Share of sample points between the two edge lines (10-90 % across, over the rows both
    edges cover below ``far_row``) whose valid depth stands above the floor: high when an
    obstacle, a wall or a row head stands between the "edges" (far floor without depth does
    not count)."""
    lo = max(left.row_min, right.row_min, r0, int(np.ceil(far_row)))
    hi = min(left.row_max, right.row_max)
    if hi - lo < 8:
        return None
    rows = np.linspace(lo, hi, 16)
    cl, cr = left.col(rows), right.col(rows)
    fr = np.linspace(0.1, 0.9, 9)
    cols = cl[:, None] + (cr - cl)[:, None] * fr[None, :]
    rr = np.repeat(rows, fr.size)
    ri = np.clip(((rr - r0) / s).astype(np.intp), 0, off_floor.shape[0] - 1)
    ci = np.clip((cols.ravel() / s).astype(np.intp), 0, off_floor.shape[1] - 1)
    ok = (cr > cl)[:, None].repeat(fr.size, axis=1).ravel()
    return float(np.mean(off_floor[ri, ci] | ~ok))


class ObstacleLookahead:
    """The distance of something filling the corridor within ``obstacle_lookahead_m``, or None.

    The edges end where an obstacle (a cart, a person, a box, the row's end) hides the floor,
    so the area between them may never reach it.  The two edge lines are followed (extended
    if need be) to cross-sections of the floor up to the look-ahead: where the floor should
    be seen between the edges, a cross-section whose points (10-90 % across) mostly stand
    above the floor (``obstacle_share``) is blocked; two blocked in a row are an obstacle.
    The cross-sections' image rows are computed once per geometry."""

    def __init__(self, cfg: DetectConfig):
        self.cfg = cfg
        self._key = self._rows = None

    def _lookahead_rows(self, g: FrameGeometry, shape):
        h, w = shape
        y0 = g.nearest_floor_y if g.nearest_floor_y is not None else 0.5
        L = float(self.cfg.obstacle_lookahead_m)
        if L <= y0 + 0.2:
            return None
        ys = np.linspace(max(y0, 0.3), L, 16)
        _, v, ahead = g.floor_ahead(ys)
        good = ahead & np.isfinite(v) & (v >= g.r0) & (v <= h - 1)
        if good.sum() < 2:
            return None
        return ys, np.where(good, v, float(g.r0)), good

    def __call__(self, off_floor: np.ndarray, left: ImageLine, right: ImageLine, g: FrameGeometry,
                 shape) -> Optional[float]:
        cfg = self.cfg
        key = (shape, g, cfg.obstacle_lookahead_m)
        if self._key != key:
            self._key, self._rows = key, self._lookahead_rows(g, shape)
        if self._rows is None:
            return None
        ys, v, good = self._rows
        r0, s = g.r0, g.s
        cl, cr = left.col(v), right.col(v)
        fr = np.linspace(0.1, 0.9, 9)
        cols = cl[:, None] + (cr - cl)[:, None] * fr[None, :]
        ri = np.clip(((v - r0) / s).astype(np.intp), 0, off_floor.shape[0] - 1)
        ci = np.clip((np.nan_to_num(cols) / s).astype(np.intp), 0, off_floor.shape[1] - 1)
        share = off_floor[ri[:, None], ci].mean(axis=1)
        blocked = good & (cr > cl) & (share >= cfg.obstacle_share)
        pair = blocked[1:] & blocked[:-1]
        if not pair.any():
            return None
        return float(ys[int(np.argmax(pair))])


class Finish:
    """Labels, lines, support; blocked and (optionally) obstacle tests."""

    def __init__(self, cfg: DetectConfig, support_band: float, obstacle: Optional[ObstacleLookahead] = None):
        self.cfg = cfg
        self.support_band = support_band
        self.obstacle = obstacle

    def __call__(self, st: FrameState):
        """(edge map, [(rows, cols, n_root, line) per side], blocked, obstacle_m)."""
        cfg, g = self.cfg, st.geom
        h, w = st.color.shape[:2]
        edges = np.zeros((h, w), np.uint8)
        out = []
        for label, work in zip((1, 2), st.sides):
            rows, cols, n_root, line = work.rows, work.cols, work.n_root, work.line
            if rows.size:
                # one entry per pixel; a pixel already labelled by the other side keeps its label
                flat = unique_ints(rows.astype(np.int64) * w + cols)
                rows, cols = (flat // w).astype(np.intp), (flat % w).astype(np.intp)
                free = edges[rows, cols] == 0
                edges[rows[free], cols[free]] = label
            if rows.size < cfg.min_edge_pixels or n_root < cfg.min_root_pixels:
                line = None
            else:
                if line is None:
                    line = fit_line(rows, cols, threshold=cfg.bridge_tolerance_px)
                if line is not None:
                    # support: pixels within the edge band (a ragged leaf outline is still an edge)
                    support = int(np.count_nonzero(np.abs(cols - line.col(rows)) <= self.support_band))
                    if support < cfg.min_edge_pixels or support < cfg.min_inlier_ratio * rows.size:
                        line = None
            out.append((rows, cols, n_root, line))
        blocked = obstacle = None
        off_floor = st.blocking if st.blocking is not None else st.veto
        if off_floor is not None and out[0][3] is not None and out[1][3] is not None:
            blocked = corridor_blocked(off_floor, out[0][3], out[1][3], g.r0, g.s, _blocked_far_row(g))
            if self.obstacle is not None and cfg.obstacle_lookahead_m > 0:
                obstacle = self.obstacle(off_floor, out[0][3], out[1][3], g, (h, w))
        st.lap("fit")
        st.put_debug(edges=edges)
        return edges, out, blocked, obstacle
