"""Beyond the paper: each side's grown pixels become an edge with a robust line.

The paper's growth stops at every break in the Canny edge (a leaf, a gap in the
row, a low-contrast stretch).  This stage, per side:

* fits the robust line of the grown pixels (the root edge's direction as a hint)
  and bridges the breaks along it (:func:`~kinect_nav.detect.bridge.bridge_gaps`);
* with ``full``: takes the root-edge pixels where Canny found little, moves the
  edge onto the foot of the rows' faces when their foot points lie near it,
  refines it onto the floor's colour step, fills rows without a Canny pixel from
  the dominant region's boundary, falls back on the foot points' line where no
  Canny line exists, and extends it along its line toward the horizon and the
  image bottom.

With ``bridging=False`` (the paper as published) the grown pixels are the edge.
The stage ends with every side's pixels and line in full-image rows.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.arrays import nonzero2
from kinect_nav.detect.bridge import ImageLine, bridge_gaps, fit_line
from kinect_nav.detect.edges import canny_on_line
from kinect_nav.detect.footpoints import face_foot_points
from kinect_nav.detect.refine import refined_line
from kinect_nav.detect.state import FrameState
from kinect_nav.side import SIDES


def masked_mean(image: np.ndarray, mask: np.ndarray):
    """``image[mask].mean(axis=0)`` of a uint8 (H, W, 3) image (float64 per channel), None for an
    empty mask.  The channel sums are integers, exact in float64 in any order, so the masked sums of
    OpenCV divided by the count are numpy's mean bit for bit, without gathering the pixels."""
    m = np.ascontiguousarray(mask).view(np.uint8)
    n = cv2.countNonZero(m)
    if not n:
        return None
    sums = cv2.sumElems(cv2.bitwise_and(image, image, mask=m))
    return np.array(sums[:3], np.float64) / n


class Bridge:
    name = "bridge"

    def __init__(self, cfg: DetectConfig, bridging: bool = True, full: bool = False):
        self.cfg = cfg
        self.bridging = bridging
        self.full = full

    def __call__(self, st: FrameState) -> bool:
        cfg, g = self.cfg, st.geom
        s, r0, canny = g.s, g.r0, st.canny
        full = self.full
        if full and cfg.foot_points and st.height is not None:
            self._foot_points(st)
        side_b = st.region_b_sides if full and cfg.boundary_fill else None
        blur_full = floor_ref = None
        for side in SIDES:
            work = st.side(side)
            gr, gc, root_px, allowed = work.rows, work.cols, work.root_px, work.allowed
            line = None
            foot = work.foot
            if full and cfg.root_pixels_as_edges and root_px[0].size and gr.size < 3 * cfg.min_edge_pixels:
                # where Canny misses a low-contrast edge (little grown), the root edge itself (the
                # first floor pixel of the colour boundary) is an edge pixel
                gr = np.concatenate([gr, root_px[0]])
                gc = np.concatenate([gc, root_px[1]])
            # the root edge (the floor's own boundary) tells the edge's direction: a line through
            # bag ends or a stain is not a candidate
            hint = None
            if self.bridging and root_px[0].size >= 16:
                rl_ = fit_line(root_px[0], root_px[1], threshold=2 * s + 1.0)
                if rl_ is not None and rl_.n_inliers >= 0.4 * root_px[0].size:
                    hint = rl_.a
            if self.bridging and cfg.bridge_gaps and gr.size:
                gr, gc, line = bridge_gaps(allowed, gr, gc, side.value, 0, canny.shape[0] - 1,
                                           cfg.bridge_tolerance_px, min_pixels=cfg.min_edge_pixels,
                                           band=max(cfg.edge_band_px, 2 * cfg.bridge_tolerance_px),
                                           slope_hint=hint)
                if line is not None and cfg.edge_band_px > 0:
                    near = np.abs(gc - line.col(gr)) <= cfg.edge_band_px
                    gr, gc = gr[near], gc[near]
                refined = None
                if line is not None and foot is not None:
                    refined = self._foot_line(foot, line, gr, gc, s, canny)
                if line is not None and full and cfg.refine_edges and refined is None:
                    if blur_full is None:
                        blur_full = cv2.blur(st.color_roi, (3, 3))
                        floor_ref = masked_mean(st.color_q, st.region_a)
                    if floor_ref is not None:
                        refined = refined_line(blur_full, floor_ref, line, side.value, cfg.refine_window_px,
                                               cfg.refine_min_step, cfg.bridge_tolerance_px, cfg.min_edge_pixels)
                if refined is not None:
                    gr, gc, line = refined
                if line is not None and side_b is not None and refined is None:
                    gr, gc = self._boundary_fill(gr, gc, side_b[side.index], line, s, side.value,
                                                 max(cfg.edge_band_px, 2 * cfg.bridge_tolerance_px))
            if line is None and foot is not None and cfg.foot_fallback:
                # no usable Canny edge on this side (low contrast, texture, a break at the wrong
                # place), but the rows' faces stand on the floor: their foot points alone give it
                fb = self.edge_from_feet(foot, hint, canny)
                if fb is not None:
                    gr, gc, line = fb
            work.rows, work.cols, work.line = gr, gc, line
        for work in st.sides:
            gr, gc, line = work.rows, work.cols, work.line
            if line is not None and full and cfg.extend_edges:
                # the edge goes on past the pixels found, to the horizon and to the image's bottom;
                # the Canny pixels right on its line there are its pixels (the far part beyond the
                # depth range has no root edge to grow from)
                far_lo = int(math.ceil(max(g.horizon - r0, 0.0) + cfg.extend_horizon_gap_px))
                er, ec = [], []
                for lo, hi in ((far_lo, line.row_min - 1), (line.row_max + 1, canny.shape[0] - 1)):
                    if hi >= lo:
                        r_, c_ = canny_on_line(canny, line, lo, hi, cfg.extend_tolerance_px)
                        er.append(r_)
                        ec.append(c_)
                if er:
                    gr, gc = np.concatenate([gr] + er), np.concatenate([gc] + ec)
            if line is not None:
                line = dataclasses.replace(line, b=line.b - line.a * r0, row_min=line.row_min + r0,
                                           row_max=line.row_max + r0)
            work.rows, work.cols, work.line = gr + r0, gc, line
            if work.foot is not None:
                work.foot = (work.foot[0] + r0, work.foot[1])
        st.in_full_rows = True
        st.lap(self.name)
        return True

    # ------------------------------------------------------------------ foot points
    def _foot_points(self, st: FrameState) -> None:
        """The foot points of the rows' faces on each side (full-resolution ROI coordinates)."""
        cfg, g = self.cfg, st.geom
        s = g.s
        fl, fr_ = st.split_sides(*st.region_sides("a"))
        for side, bmap in zip(SIDES, (fl, fr_)):
            v, u = face_foot_points(st.depth_s, st.height, bmap, side.value, g.small, g.mount, st.plane,
                                    cfg.floor_fine_tolerance_m, cfg.foot_max_height_m)
            st.side(side).foot = ((v + 0.5) * s - 0.5, (u + 0.5) * s - 0.5)

    def _foot_line(self, foot, line, gr, gc, s, canny):
        """The edge on the foot of the rows' faces (footpoints.py), when enough foot points lie
        near the edge's line: their line (near the old direction), the foot points and the grown
        pixels on it.  None: keep the edge as it is."""
        cfg = self.cfg
        fr, fc = foot
        if fr.size == 0:
            return None
        near = np.abs(fc - line.col(fr)) <= cfg.foot_band_px
        span_rows = (line.row_max - line.row_min + 1) / s
        if int(near.sum()) < max(cfg.min_edge_pixels // 2, 0.25 * span_rows):
            return None
        tol = cfg.bridge_tolerance_px
        new = fit_line(fr[near], fc[near], threshold=tol, slope_hint=line.a, slope_tol=0.15)
        if new is None or new.n_inliers < max(cfg.min_edge_pixels // 2, 0.5 * int(near.sum())):
            return None
        on = near & (np.abs(fc - new.col(fr)) <= tol)
        pr, pc = np.rint(fr[on]).astype(np.intp), np.rint(fc[on]).astype(np.intp)
        inside = (pr >= 0) & (pr < canny.shape[0]) & (pc >= 0) & (pc < canny.shape[1])
        pr, pc = pr[inside], pc[inside]
        keep = np.abs(gc - new.col(gr)) <= tol
        lo, hi = min(new.row_min, line.row_min), max(new.row_max, line.row_max)
        cr, cc = canny_on_line(canny, new, lo, hi, tol)
        rows = np.concatenate([pr, gr[keep], cr])
        cols = np.concatenate([pc, gc[keep], cc])
        new = dataclasses.replace(new, n=int(rows.size), n_inliers=int(rows.size), row_min=lo, row_max=hi)
        return rows, cols, new

    def _edge_on_line(self, fr, fc, line, canny, need):
        """An edge placed on ``line`` by foot points: the foot points on it (image pixels) and the
        Canny pixels along it over their rows; None with fewer than ``need`` foot pixels."""
        tol = self.cfg.bridge_tolerance_px
        on = np.abs(fc - line.col(fr)) <= tol
        pr, pc = np.rint(fr[on]).astype(np.intp), np.rint(fc[on]).astype(np.intp)
        hh, ww = canny.shape
        inside = (pr >= 0) & (pr < hh) & (pc >= 0) & (pc < ww)
        pr, pc = pr[inside], pc[inside]
        if pr.size < need:
            return None
        lo, hi = int(pr.min()), int(pr.max())
        cr, cc = canny_on_line(canny, line, lo, hi, tol)
        rows, cols = np.concatenate([pr, cr]), np.concatenate([pc, cc])
        line = dataclasses.replace(line, n=int(rows.size), n_inliers=int(rows.size), row_min=lo, row_max=hi)
        return rows, cols, line

    def edge_from_feet(self, foot, hint, canny):
        """The edge from its foot points alone (no Canny line): their robust line, near the root
        edge's direction when known, with the foot points and the Canny pixels on it."""
        cfg = self.cfg
        fr, fc = foot
        need = max(cfg.min_edge_pixels // 2, 8)
        if fr.size < need:
            return None
        tol = cfg.bridge_tolerance_px
        line = fit_line(fr, fc, threshold=tol, slope_hint=hint, slope_tol=0.15 if hint is not None else 0.35)
        if line is None or line.n_inliers < max(need, cfg.foot_fallback_inliers * fr.size):
            return None
        return self._edge_on_line(fr, fc, line, canny, need)

    @staticmethod
    def _boundary_fill(gr, gc, boundary, line, s, side, band):
        """Rows where the Canny edge is missing (low contrast, a ragged leaf outline) take the
        dominant-colour region's own boundary pixel, when it lies near the edge's line: the
        first floor pixel from the row side (ROI coordinates)."""
        ri, ci = nonzero2(boundary)
        if ri.size == 0:
            return gr, gc
        rows = (ri[:, None] * s + np.arange(s)[None, :]).ravel()
        cols = np.repeat(ci * s + (s - 1 if side == "right" else 0), s)
        near = np.abs(cols - line.col(rows)) <= band
        rows, cols = rows[near], cols[near]
        have = np.zeros(int(max(rows.max(initial=0), gr.max(initial=0))) + 1, bool)
        have[gr] = True
        new = ~have[rows]
        return np.concatenate([gr, rows[new]]), np.concatenate([gc, cols[new]])


__all__ = ["Bridge", "canny_on_line", "ImageLine"]
