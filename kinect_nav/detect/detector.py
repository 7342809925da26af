"""The corridor edge detector: the paper's stages 1-9 plus gap bridging and lighting robustness.

:class:`Detector` runs the stages of this package on one frame and returns a
:class:`Detection`: the final edge label map (0 background, 1 left edge, 2
right edge, the output of the directional growth before any line fitting),
the robust image line of each edge (used by :mod:`kinect_nav.steering`),
per-stage timings and, on request, the intermediate maps.

Speed (see docs/performance.md): the depth and colour stages (1-6) run on a
2x reduced image (320x240 for a Kinect frame), where they lose nothing that
matters: the root edges are only seeds, refined on the full-resolution Canny
map.  Canny (7) runs at full resolution on the rows below the horizon only
(the floor, hence the corridor edges, cannot be above it).  Per-calibration
tables (the height factor of every pixel, the horizon) are cached.

Modes (``detect.mode``):

* ``full`` (default): the paper plus the additions below;
* ``paper``: the paper's algorithm as published (RGB octree, largest region,
  growth on the bare Canny map, no bridging);
* ``depth_only``: baseline without colour: the edges are the side boundaries
  of the largest connected candidate (floor-height) region;
* ``color_only``: baseline without depth: the dominant colour of a window at
  the bottom centre of the image (assumed floor), its connected region's side
  boundaries as root edges, then the same Canny growth as ``full``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Optional

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.bridge import ImageLine, bridge_gaps, fit_line
from kinect_nav.detect.candidates import corridor_candidates, fit_floor_plane, floor_residual
from kinect_nav.detect.colorspace import quant_channels
from kinect_nav.detect.edges import (canny_edges, corresponding_pixels, corresponding_pixels_inward, root_edges,
                                    region_centre_line, root_edges_inward, side_boundaries,
                                    split_by_centre)
from kinect_nav.detect.growth import directional_growth
from kinect_nav.detect.octree import NO_COLOR, color_codes, octree_quantize
from kinect_nav.detect.points import valid_points
from kinect_nav.detect.footpoints import face_foot_points, on_floor_boundary
from kinect_nav.detect.proposals import boundary_lines, floor_segments
from kinect_nav.detect.refine import refined_line
from kinect_nav.detect.verify import FloorMaps, choose_pair, effective_mount, floor_edge, mount_drift
from kinect_nav.detect.regions import (candidate_binary_map, dominant_binary_map, dominant_set,
                                      fill_holes, is_dominant, largest_component)
from kinect_nav.geometry import Intrinsics, Mount, horizon_row, pixels_to_floor, world_to_pixel
from kinect_nav.recordings.calibration import Calibration

log = logging.getLogger(__name__)


@dataclass
class EdgeSide:
    """One corridor edge: its final pixels (full resolution) and robust image line."""

    rows: np.ndarray
    cols: np.ndarray
    line: Optional[ImageLine]
    n_root: int = 0

    @property
    def n(self) -> int:
        return int(self.rows.size)


@dataclass
class Detection:
    edges: np.ndarray                      # uint8 (H, W) 0/1/2
    left: EdgeSide
    right: EdgeSide
    horizon_row: float
    n_candidates: int
    stage_ms: dict = field(default_factory=dict)
    debug: Optional[dict] = None
    blocked: Optional[float] = None        # share of the corridor between the edges that stands above the floor
    obstacle_m: Optional[float] = None     # distance of something filling the corridor within the look-ahead
    score: float = 1.0                     # the pair's verification score in [0, 1] (1.0: not verified)
    mount_drift: Optional[tuple] = None    # this frame's floor minus the calibrated mount: (tilt deg, roll deg, m)
    mount: Optional[Mount] = None          # the mount the edges were measured with (None: the calibrated one)
    pair_terms: Optional[dict] = None      # the verification's terms of the chosen pair

    @property
    def left_seen(self) -> bool:
        return self.left.line is not None

    @property
    def right_seen(self) -> bool:
        return self.right.line is not None


_EMPTY = np.zeros(0, np.intp)


def _same_floor_line(a, b, dx_m: float = 0.04, dangle_deg: float = 1.5) -> bool:
    """Two verified edges on the same floor line (at 1-3 m ahead)."""
    ys = np.array([1.0, 3.0])
    return bool(np.all(np.abs(a.x_at(ys) - b.x_at(ys)) <= dx_m)) and \
        abs(math.degrees(a.angle - b.angle)) <= dangle_deg


def _empty_side() -> EdgeSide:
    return EdgeSide(_EMPTY, _EMPTY, None, 0)


def _tune_malloc() -> None:
    """Keep freed image buffers in the heap (glibc).

    Every frame allocates the same few hundred-kilobyte temporaries; with
    glibc's defaults they are mmap'd and returned to the kernel at each free,
    and the page faults of touching them again cost ~10x the arithmetic (1.3 ms
    instead of 0.15 ms for the colour conversion).  Raising the mmap and trim
    thresholds keeps them in the heap: memory stays bounded by the peak.
    """
    global _MALLOC_TUNED
    if _MALLOC_TUNED:
        return
    _MALLOC_TUNED = True
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
        libc.mallopt(M_MMAP_THRESHOLD, 64 * 1024 * 1024)
        libc.mallopt(M_TRIM_THRESHOLD, 256 * 1024 * 1024)
    except (OSError, AttributeError, TypeError):  # not glibc: nothing to tune
        pass


_MALLOC_TUNED = False


class Detector:
    """Corridor edges of one RGB-D frame (stateless across frames)."""

    def __init__(self, cfg: DetectConfig, calibration: Calibration, width_range: tuple = (0.4, 1.6)):
        self.cfg = cfg
        self.calibration = calibration
        self.width_range = (float(width_range[0]), float(width_range[1]))
        self._geom_key = None
        self._ahead_key = self._ahead = None
        _tune_malloc()

    # ------------------------------------------------------------------ geometry cache
    def _geometry(self, h: int, w: int):
        """(full intrinsics, reduced ROI intrinsics, mount, horizon row, ROI first row r0, hs, ws)."""
        intr = self.calibration.color
        if (intr.width, intr.height) != (w, h):
            intr = intr.scaled(w, h)
        key = (intr, self.calibration.mount, self.cfg.work_scale)
        if key != self._geom_key:
            s = self.cfg.work_scale
            mount = self.calibration.mount
            hz = min(horizon_row(intr, mount, 0.0), horizon_row(intr, mount, float(w - 1)))
            if not math.isfinite(hz):
                hz = -1.0 if hz < 0 else float(h)
            # the region of interest: the rows below the horizon (the floor cannot be above it)
            r0 = int(np.clip(math.floor(hz) + 2, 0, h - 4 * s))
            r0 -= r0 % s
            roi = Intrinsics(w, h - r0, intr.fx, intr.fy, intr.cx, intr.cy - r0)
            hs, ws = (h - r0) // s, w // s
            small = roi.scaled(ws, hs) if s > 1 else roi
            self._geom = (intr, small, mount, hz, r0, hs, ws)
            h0, h1 = horizon_row(intr, mount, 0.0), horizon_row(intr, mount, float(w - 1))
            if math.isfinite(h0) and math.isfinite(h1):
                self._horizon_line = ((h1 - h0) / max(w - 1, 1), h0)
            else:
                self._horizon_line = (0.0, math.inf)
            self._geom_key = key
        return self._geom

    # ------------------------------------------------------------------ main
    def detect(self, color: np.ndarray, depth: np.ndarray, debug: bool = False) -> Detection:
        cfg = self.cfg
        mode = cfg.mode
        h, w = color.shape[:2]
        intr, small, mount, hz, r0, hs, ws = self._geometry(h, w)
        s = cfg.work_scale
        t = time.perf_counter()
        stage: dict[str, float] = {}

        def lap(name: str) -> None:
            nonlocal t
            now = time.perf_counter()
            stage[name] = (now - t) * 1e3
            t = now

        dbg: dict[str, np.ndarray] | None = {} if debug else None
        color_roi = color[r0:]
        if s > 1:
            color_s = cv2.resize(color_roi, (ws, hs), interpolation=cv2.INTER_AREA)
            depth_s = np.ascontiguousarray(depth[r0: r0 + hs * s: s, : ws * s: s])
        else:
            color_s, depth_s = color_roi, depth[r0:]
        lap("resize")

        # 1-2: valid points and the corridor candidate set
        if mode == "color_only":
            cand = np.zeros((hs, ws), bool)
            cand[int(hs * 0.8):, int(ws * 0.4): int(ws * 0.6)] = True
            lap("points")
            lap("candidates")
        else:
            valid = valid_points(depth_s, cfg.depth_min_m, cfg.depth_max_m)
            lap("points")
            cand = corridor_candidates(depth_s, valid, small, mount, cfg.floor_tolerance_m)
            lap("candidates")
        veto = blocking = None
        plane = height_s = None
        if mode == "full" and cfg.floor_fit:
            # beyond the paper: this frame's floor plane, a tight tolerance around it
            plane = fit_floor_plane(depth_s, cand, small, mount)
            resid = floor_residual(depth_s, small, mount, plane)
            height_s = resid.copy() if (cfg.foot_points or cfg.verify) else None
            np.abs(resid, out=resid)
            off_floor = resid > np.float32(cfg.floor_fine_tolerance_m)
            cand = valid & ~off_floor
            if cfg.depth_veto:
                veto = valid & off_floor
            # for the blocked test: also what stands closer than depth_min_m (a person, a cart
            # right in front of the sensor has no valid depth but is not floor)
            near_off = off_floor & (depth_s > 0) & (depth_s < np.float32(cfg.depth_min_m))
            # what blocks stands higher than block_min_height_m: weeds, a hose or debris lying in
            # the corridor are off the floor plane but do not end it
            tall = resid > np.float32(max(cfg.block_min_height_m, cfg.floor_fine_tolerance_m))
            blocking = (valid & tall) | near_off
            lap("floor_fit")
        n_cand = int(np.count_nonzero(cand))
        if dbg is not None:
            dbg["roi_row"] = np.array([r0])
            dbg["scale"] = np.array([s])
            dbg["candidates"] = cand
        edges = np.zeros((h, w), np.uint8)
        if n_cand < cfg.min_candidates:
            return Detection(edges, _empty_side(), _empty_side(), hz, n_cand, stage, dbg)

        if mode == "depth_only":
            region_a = largest_component(cand)
            lap("candidate_map")
            rl, rr = side_boundaries(region_a)
            lap("root_edges")
            if dbg is not None:
                dbg["candidate_map"] = region_a
                dbg["root_edges"] = rl | rr
            sides = []
            for m, shift in ((rl, 0), (rr, s - 1)):
                ri, ci = np.nonzero(m)
                fr, fc = self._upsample_pixels(ri, ci, s)
                sides.append((fr + r0, fc + shift, ri.size, None))
            lap("growth")
            return self._finish(edges, sides, hz, n_cand, stage, dbg, lap, valid & ~cand, r0, s)

        # 3: dominant colour by octree quantisation of the candidates' colours
        space = "rgb" if mode == "paper" else cfg.color_space
        if mode != "paper" and cfg.color_blur_px > 1:
            color_q = cv2.blur(color_s, (cfg.color_blur_px, cfg.color_blur_px))
        else:
            color_q = color_s
        q = quant_channels(color_q, space, cfg.brightness_weight)
        codes = color_codes(q, cfg.octree_depth)
        palette = octree_quantize(codes[cand], None, cfg.octree_depth, cfg.palette_colors,
                                  cfg.unseen_color_max_dist)
        dom = palette.dominant()
        pidx = palette.lut[codes]
        if mode != "paper" and cfg.dominant_merge_share > 0:
            ccount = np.bincount(pidx[cand], minlength=256)[: palette.size]
            dom_set = dominant_set(palette.means, ccount, dom, cfg.dominant_merge_share,
                                   cfg.dominant_merge_chroma)
            dom = dom if len(dom_set) == 1 else dom_set
        lap("quantise")
        # 4: corridor-candidate-binary map
        pieces = None
        if mode == "full" and cfg.candidates_in_region:
            dom_mask = is_dominant(pidx, dom)
            n_lab, labels, stats, _ = cv2.connectedComponentsWithStats((dom_mask & cand).view(np.uint8),
                                                                       connectivity=8, ltype=cv2.CV_32S)
            area = stats[:, cv2.CC_STAT_AREA].copy()
            area[0] = 0
            region_a = labels == int(np.argmax(area)) if n_lab > 1 else np.zeros(cand.shape, bool)
            pieces = (n_lab, labels, area, dom_mask)
        else:
            region_a = candidate_binary_map(pidx, cand, dom)
        lap("candidate_map")
        # 5: dominant-colour-binary map
        keep = "largest" if mode == "paper" else cfg.dominant_region
        region_b = dominant_binary_map(pidx, dom, region_a, keep, exclude=veto)
        if mode == "full" and cfg.candidates_in_region:
            # beyond the paper: depth blotches split the floor-height region; every floor-height
            # piece of the dominant colour inside the (connected) dominant-colour region is corridor
            # (a piece of floor-height dominant colour lies wholly inside one dominant-colour region)
            n_lab, labels, area, dom_mask = pieces
            if n_lab > 2:
                inside = np.bincount(labels[region_b], minlength=n_lab) > 0
                keep_lab = inside & (area >= max(1.0, cfg.candidate_piece_share * float(area.max())))
                keep_lab[0] = False
                region_a = keep_lab[labels]
        if mode != "paper":
            region_a = fill_holes(region_a)
            region_b = fill_holes(region_b)
        if mode != "paper" and cfg.region_close_px > 0:
            k = 2 * cfg.region_close_px + 1
            region_b = cv2.morphologyEx(region_b.view(np.uint8), cv2.MORPH_CLOSE,
                                        np.ones((k, k), np.uint8)).view(bool)
        lap("dominant_map")
        # 6: root edges
        inward = mode == "full" and cfg.inward_search_px > 0
        if mode == "color_only":
            rl, rr = side_boundaries(region_b)
        elif inward:
            rl, rr = root_edges_inward(region_a, region_b, cfg.root_slack_px, -(-cfg.inward_search_px // s),
                                       at=cfg.root_at)
        else:
            rl, rr = root_edges(region_a, region_b, slack=cfg.root_slack_px)
        centre = None
        if mode != "paper":
            centre = region_centre_line(region_a if mode != "color_only" else region_b)
            rl, rr = split_by_centre(rl, rr, centre)
        lap("root_edges")
        if dbg is not None:
            dbg["palette_index"] = pidx
            dbg["palette_means"] = palette.means
            dbg["dominant"] = np.atleast_1d(np.asarray(dom))
            dbg["candidate_map"] = region_a
            dbg["dominant_map"] = region_b
            dbg["root_edges"] = rl | rr
        # 7: Canny on the rows below the horizon, full resolution
        canny = canny_edges(color_roi, cfg.median_ksize, cfg.canny_low, cfg.canny_high)
        lap("canny")
        if dbg is not None:
            dbg["canny"] = canny
        # 8: corresponding edges
        guard_on = mode != "paper" and cfg.guard_px > 0
        roots = []
        for root, side_name in ((rl, "left"), (rr, "right")):
            ri, ci = np.nonzero(root)
            fr, fc = self._upsample_pixels(ri, ci, s)
            if side_name == "right":
                fc = fc + (s - 1)  # the last floor column of a right-boundary pixel's block
            tol = cfg.column_tolerance + (s - 1)
            if inward:
                px = corresponding_pixels_inward(fr, fc, canny, tol, cfg.inward_search_px, side_name)
            else:
                px = corresponding_pixels(fr, fc, canny, tol)
            roots.append((px, int(ri.size), (fr, fc)))
        lap("corresponding")
        allowed_maps = [canny, canny]
        # the dominant-colour region's side boundaries, split by the centre line: the guard band
        # and the boundary fill both use them
        need_b = guard_on or (mode == "full" and cfg.boundary_fill)
        region_b_sides = split_by_centre(*side_boundaries(region_b), centre) if need_b else None
        if guard_on:
            k = np.ones((2 * cfg.guard_px + 1, 2 * cfg.guard_px + 1), np.uint8)
            hh, ww = canny.shape
            allowed_maps = []
            for g in region_b_sides:
                g = cv2.dilate(g.view(np.uint8), k)
                g = cv2.resize(g, (ws * s, hs * s), interpolation=cv2.INTER_NEAREST)
                if g.shape != (hh, ww):
                    g = cv2.copyMakeBorder(g, 0, hh - g.shape[0], 0, ww - g.shape[1], cv2.BORDER_REPLICATE)
                allowed_maps.append(cv2.bitwise_and(canny, canny, mask=g))
        side_b = region_b_sides if mode == "full" and cfg.boundary_fill else None
        lap("guard")
        # 9: directional growth
        grown = []
        for (sr, sc), side_name, allowed in zip((r[0] for r in roots), ("left", "right"), allowed_maps):
            grown.append(directional_growth(allowed, sr, sc, side_name))
        lap("growth")
        # 10: bridging breaks along the robust edge line (beyond the paper)
        sides = []
        blur_full = floor_ref = None
        foot = None
        foot_inner: list = []
        inners: list = []
        if mode == "full" and cfg.foot_points and height_s is not None:
            fl, fr_ = split_by_centre(*side_boundaries(region_a), centre)
            foot = []
            for bmap, side_name in ((fl, "left"), (fr_, "right")):
                v, u = face_foot_points(depth_s, height_s, bmap, side_name, small, mount, plane,
                                        cfg.floor_fine_tolerance_m, cfg.foot_max_height_m)
                foot.append(((v + 0.5) * s - 0.5, (u + 0.5) * s - 0.5))
                # the inner row line takes only the feet of faces that end the floor
                keep = on_floor_boundary(v, u, region_a, side_name) if cfg.foot_on_boundary else \
                    np.ones(v.size, bool)
                foot_inner.append((foot[-1][0][keep], foot[-1][1][keep]))
        for (gr, gc), side_name, allowed, (_, n_root, root_px) in zip(grown, ("left", "right"), allowed_maps,
                                                                          roots):
            line = inner = None
            if mode == "full" and cfg.root_pixels_as_edges and root_px[0].size and gr.size < 3 * cfg.min_edge_pixels:
                # where Canny misses a low-contrast edge (little grown), the root edge itself
                # (the first floor pixel of the colour boundary) is an edge pixel
                gr = np.concatenate([gr, root_px[0]])
                gc = np.concatenate([gc, root_px[1]])
            # the root edge (the floor's own boundary) tells the edge's direction: a line
            # through bag ends or a stain is not a candidate
            hint = None
            if mode != "paper" and root_px[0].size >= 16:
                rl_ = fit_line(root_px[0], root_px[1], threshold=2 * s + 1.0)
                if rl_ is not None and rl_.n_inliers >= 0.4 * root_px[0].size:
                    hint = rl_.a
            if mode != "paper" and cfg.bridge_gaps and gr.size:
                gr, gc, line = bridge_gaps(allowed, gr, gc, side_name, 0, canny.shape[0] - 1,
                                           cfg.bridge_tolerance_px, min_pixels=cfg.min_edge_pixels,
                                           band=max(cfg.edge_band_px, 2 * cfg.bridge_tolerance_px),
                                           slope_hint=hint)
                if line is not None and cfg.edge_band_px > 0:
                    near = np.abs(gc - line.col(gr)) <= cfg.edge_band_px
                    gr, gc = gr[near], gc[near]
                refined = None
                if line is not None and foot is not None:
                    refined = self._foot_line(foot[0 if side_name == "left" else 1], line, gr, gc, s, canny)
                if line is not None and mode == "full" and cfg.refine_edges and refined is None:
                    if blur_full is None:
                        blur_full = cv2.blur(color_roi, (3, 3))
                        floor_ref = color_q[region_a].mean(axis=0) if region_a.any() else None
                    if floor_ref is not None:
                        refined = refined_line(blur_full, floor_ref, line, side_name, cfg.refine_window_px,
                                               cfg.refine_min_step, cfg.bridge_tolerance_px, cfg.min_edge_pixels)
                if refined is not None:
                    gr, gc, line = refined
                if line is not None and foot is not None and cfg.inner_row_line:
                    inner = self._inner_line(foot_inner[0 if side_name == "left" else 1], line, side_name, canny)
                if line is not None and side_b is not None and refined is None:
                    gr, gc = self._boundary_fill(gr, gc, side_b[0 if side_name == "left" else 1], line, s,
                                                 side_name, max(cfg.edge_band_px, 2 * cfg.bridge_tolerance_px))
            if line is None and foot is not None and cfg.foot_fallback:
                # beyond the paper: no usable Canny edge on this side (low contrast, texture, a
                # break at the wrong place), but the rows' faces stand on the floor: their
                # foot points alone give the edge
                fb = self._foot_only(foot[0 if side_name == "left" else 1], hint, canny, s)
                if fb is not None:
                    gr, gc, line = fb
            inners.append(inner)
            sides.append([gr, gc, n_root, line])
        h_a, h_b = self._horizon_line
        horizon_at = lambda u: h_a * float(u) + h_b - r0  # noqa: E731  (the horizon is a straight image line)
        if any(i is not None for i in inners):
            self._take_inner_lines(sides, inners, horizon_at)
        if mode == "full" and cfg.vanishing_rescue:
            self._vanishing_rescue(sides, allowed_maps, foot, horizon_at, canny.shape)
        for sd in sides:
            gr, gc, n_root, line = sd
            if line is not None and mode == "full" and cfg.extend_edges:
                # beyond the paper: the edge goes on past the pixels found, to the horizon and
                # to the image's bottom; the Canny pixels right on its line there are its pixels
                # (the far part beyond the depth range has no root edge to grow from)
                far_lo = int(math.ceil(max(hz - r0, 0.0) + cfg.extend_horizon_gap_px))
                er, ec = [], []
                for lo, hi in ((far_lo, line.row_min - 1), (line.row_max + 1, canny.shape[0] - 1)):
                    if hi >= lo:
                        r_, c_ = self._canny_on_line(canny, line, lo, hi, cfg.extend_tolerance_px)
                        er.append(r_)
                        ec.append(c_)
                if er:
                    gr, gc = np.concatenate([gr] + er), np.concatenate([gc] + ec)
            if line is not None:
                line = dataclasses.replace(line, b=line.b - line.a * r0, row_min=line.row_min + r0,
                                           row_max=line.row_max + r0)
            sd[0], sd[1], sd[3] = gr + r0, gc, line
        lap("bridge")
        verified = None
        if mode == "full" and cfg.verify and height_s is not None:
            verified = self._verify(sides, plane, height_s, valid, depth_s, color_q, canny, cand, r0, s, intr,
                                    mount, dbg, blocking, (h, w), foot)
            sides = verified[0]
            lap("verify")
        det = self._finish(edges, sides, hz, n_cand, stage, dbg, lap, blocking if blocking is not None else veto,
                           r0, s)
        if verified is not None:
            det.score, det.mount_drift, det.mount, det.pair_terms = verified[1:]
        return det

    def _verify(self, sides, plane, height_s, valid, depth_s, colour, canny, cand, r0, s, intr, mount, dbg, blocking,
                shape, foot=None):
        """Beyond the paper, the decision: every proposal (the paper's edges, long floor segments,
        the height steps) is measured on the floor and the best verified pair is the corridor
        (verify.py).  Returns (sides, score, mount drift, mount used, the pair's terms)."""
        cfg = self.cfg
        drift = mount_drift(plane, mount)
        use = mount
        if max(abs(drift[0]), abs(drift[1])) > cfg.mount_drift_deg or abs(drift[2]) > cfg.mount_drift_m:
            use = effective_mount(plane, mount)
        maps = FloorMaps(height_s, valid, colour, canny, r0, s, intr, use)
        if use is mount:
            h_a, h_b = self._horizon_line
        else:
            h0, h1 = horizon_row(intr, use, 0.0), horizon_row(intr, use, float(intr.width - 1))
            h_a, h_b = ((h1 - h0) / max(intr.width - 1, 1), h0) if math.isfinite(h0) and math.isfinite(h1) \
                else (0.0, -math.inf)
        horizon = lambda u: h_a * float(u) + h_b  # noqa: E731
        props = [(line, "paper", (gr, gc)) for gr, gc, _, line in sides if line is not None]
        if cfg.floor_segments:
            # structure: any depth reading (nearer than the depth range too) standing above the floor
            above = (depth_s > 0) & (height_s > np.float32(cfg.verify_line_height_m))
            props += [(l, "segment", None) for l in floor_segments(canny, above, s, r0)]
        props += [(l, "height_step", None) for l in boundary_lines(cand, s, r0)]
        for fr_, fc_ in (foot or ()):
            # the feet of the rows' faces (the floor's end under leaves, bags, pots)
            if fr_.size >= 12:
                fl = fit_line(fr_, fc_, threshold=cfg.bridge_tolerance_px, iterations=24, max_points=200)
                if fl is not None and fl.n_inliers >= 0.4 * fr_.size:
                    props.append((dataclasses.replace(fl, b=fl.b - fl.a * r0, row_min=fl.row_min + r0,
                                                      row_max=fl.row_max + r0), "foot", None))
        edges = [fe for fe in (floor_edge(l, src, maps, horizon, cfg.verify_line_height_m, pixels=px)
                               for l, src, px in props) if fe is not None]
        best = choose_pair(edges, maps, width_range=self.width_range, max_angle_deg=cfg.verify_max_angle_deg,
                           block_height_m=cfg.block_min_height_m, min_on_floor=cfg.verify_min_on_floor)
        if dbg is not None:
            dbg["proposals"] = [(fe.source, fe.line, tuple(round(x, 2) for x in fe.on_floor)) for fe in edges]
        if best is None or best[2].score < cfg.verify_min_score:
            score, terms = (best[2].score, best[2].terms) if best is not None else (0.0, None)
            if sides[0][3] is not None and sides[1][3] is not None and blocking is not None and \
                    cfg.obstacle_lookahead_m > 0 and \
                    self.obstacle_ahead(blocking, sides[0][3], sides[1][3], r0, s, shape) is not None:
                return sides, 0.0, drift, use, terms    # the paper's pair runs into an obstacle: say so
            empty = [[_EMPTY, _EMPTY, 0, None], [_EMPTY, _EMPTY, 0, None]]
            return empty, score, drift, use, terms
        out = []
        far_lo = int(math.ceil(max(min(horizon(0.0), horizon(float(intr.width - 1))) - r0, 0.0)
                               + cfg.extend_horizon_gap_px))
        for fe in best[:2]:
            if fe.pixels is None:
                # the paper's own edge where it is the same line: its grown pixels are the edge
                fe = next((e for e in edges if e.pixels is not None and _same_floor_line(e, fe)), fe)
            if fe.pixels is not None:
                rows, cols = fe.pixels
                line = fe.line
            else:
                roi_line = dataclasses.replace(fe.line, b=fe.line.b + fe.line.a * r0)
                rr, cc = self._canny_on_line(canny, roi_line, far_lo, canny.shape[0] - 1, cfg.bridge_tolerance_px)
                rows, cols = rr + r0, cc
                lo, hi = (int(rows.min()), int(rows.max())) if rows.size else (fe.line.row_min, fe.line.row_max)
                line = dataclasses.replace(fe.line, n=int(rows.size), n_inliers=int(rows.size),
                                           row_min=min(lo, fe.line.row_min), row_max=max(hi, fe.line.row_max))
            out.append([rows, cols, max(cfg.min_root_pixels, 1), line])
        return out, best[2].score, drift, use, best[2].terms

    # ------------------------------------------------------------------ helpers
    def _foot_line(self, foot, line, gr, gc, s, canny):
        """Beyond the paper: the edge on the foot of the rows' faces (footpoints.py), when enough
        foot points lie near the edge's line: their line (near the old direction), the foot
        points and the grown pixels on it.  None: keep the edge as it is."""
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
        cr, cc = self._canny_on_line(canny, new, lo, hi, tol)
        rows = np.concatenate([pr, gr[keep], cr])
        cols = np.concatenate([pc, gc[keep], cc])
        new = dataclasses.replace(new, n=int(rows.size), n_inliers=int(rows.size), row_min=lo, row_max=hi)
        return rows, cols, new

    @staticmethod
    def _canny_on_line(canny, line, lo, hi, tol):
        """The Canny pixels within ``tol`` of ``line`` in rows lo..hi (an edge placed by depth
        takes the image's own edge pixels along it, wherever the colour regions end).  Only the
        few columns around the line are read in each row."""
        lo, hi = max(int(lo), 0), min(int(hi), canny.shape[0] - 1)
        if hi < lo:
            return np.zeros(0, np.intp), np.zeros(0, np.intp)
        rows = np.arange(lo, hi + 1)
        centre = line.col(rows)
        k = int(math.ceil(tol))
        cols = np.rint(centre).astype(np.intp)[:, None] + np.arange(-k, k + 1)[None, :]
        rr = np.broadcast_to(rows[:, None], cols.shape)
        ok = (cols >= 0) & (cols < canny.shape[1]) & (np.abs(cols - centre[:, None]) <= tol)
        rr, cols = rr[ok], cols[ok]
        hit = canny[rr, cols] > 0
        return rr[hit], cols[hit]

    @staticmethod
    def _horizon_miss(a: ImageLine, b: ImageLine, horizon) -> float:
        """How far (rows) from the horizon two image lines cross; inf if they do not.  Lines
        parallel on the floor cross on the horizon.  ``horizon(u)``: the horizon's row at column u."""
        da = a.a - b.a
        if abs(da) < 1e-6:
            return math.inf
        row = (b.b - a.b) / da
        hz = horizon(a.col(row))
        return abs(row - hz) if math.isfinite(hz) else math.inf

    def _take_inner_lines(self, sides, inners, horizon):
        """Replace a side's line by its inner candidate when that candidate and the other side's
        line meet at the horizon (a corridor's edges are parallel on the floor).  The candidate
        is the foot of faces standing inward of the line: the line was then on the next row out
        (seen through a gap), on the top of the row's bags, or on a wall beneath a bench (whose
        legs stand on the corridor's edge); the corridor ends at the first face."""
        tol = self.cfg.inner_line_horizon_px
        for k in (0, 1):
            cand, other = inners[k], sides[1 - k][3]
            if cand is None or other is None or sides[k][3] is None:
                continue
            new, old = cand[2], sides[k][3]
            if new.n < self.cfg.min_edge_pixels or \
                    new.row_max - new.row_min < max(20, 0.25 * (old.row_max - old.row_min)):
                continue   # too short to overrule the edge
            if self._horizon_miss(new, other, horizon) <= tol:
                sides[k][0], sides[k][1], sides[k][3] = cand

    def _lookahead_rows(self, shape, r0):
        """(distances, image rows, usable) of the look-ahead cross-sections (per calibration)."""
        h, w = shape
        intr = self.calibration.color
        if (intr.width, intr.height) != (w, h):
            intr = intr.scaled(w, h)
        mount = self.calibration.mount
        _, y_bottom, ok_b = pixels_to_floor(np.array([intr.cx]), np.array([h - 1.0]), intr, mount)
        y0 = float(y_bottom[0]) if bool(ok_b[0]) else 0.5
        L = float(self.cfg.obstacle_lookahead_m)
        if L <= y0 + 0.2:
            return None
        ys = np.linspace(max(y0, 0.3), L, 16)
        P = np.stack([np.zeros_like(ys), ys, np.full_like(ys, -mount.height_m)], axis=1)
        _, v, zc = world_to_pixel(P, intr, mount)
        good = (zc > 0) & np.isfinite(v) & (v >= r0) & (v <= h - 1)
        if good.sum() < 2:
            return None
        return ys, np.where(good, v, float(r0)), good

    def _vanishing_rescue(self, sides, allowed_maps, foot, horizon, shape):
        """Beyond the paper: a corridor's edges are parallel on the floor, so their image lines
        meet on the horizon.  When they do not (one edge ran onto a leaf, a side path, a bag
        line) or one side has no line, the side with the better line sets the vanishing point
        (its crossing of the horizon) and the other side's line is refitted *through* it, from
        that side's pixels: its grown pixels, its foot points and the Canny pixels of its guard
        band.  One free parameter (the slope) is found by a vote, then refined on the inliers."""
        cfg = self.cfg
        tol = cfg.bridge_tolerance_px
        lines = [sides[0][3], sides[1][3]]

        def score(line):
            if line is None:
                return 0.0
            return (line.n_inliers / max(line.n, 1)) * (line.row_max - line.row_min)

        def vanishing(line):
            row = horizon(line.col(0.0))
            for _ in range(3):  # the horizon's row at the line's column there (roll tilts it)
                if not math.isfinite(row):
                    return None
                row = horizon(line.col(row))
            return (row, float(line.col(row))) if math.isfinite(row) else None

        if lines[0] is not None and lines[1] is not None and \
                self._horizon_miss(lines[0], lines[1], horizon) <= cfg.inner_line_horizon_px:
            return
        k_strong = 0 if score(lines[0]) >= score(lines[1]) else 1
        strong = lines[k_strong]
        if strong is None or strong.n_inliers < 0.6 * strong.n or \
                strong.row_max - strong.row_min < 3 * cfg.min_edge_pixels:
            return
        vp = vanishing(strong)
        if vp is None:
            return
        k = 1 - k_strong
        side = "left" if k == 0 else "right"
        vr, vc = vp
        ar, ac = np.nonzero(allowed_maps[k])
        parts_r = [sides[k][0], ar]
        parts_c = [sides[k][1], ac]
        if foot is not None and foot[k][0].size:
            parts_r.append(np.rint(foot[k][0]).astype(np.intp))
            parts_c.append(np.rint(foot[k][1]).astype(np.intp))
        r = np.concatenate(parts_r).astype(np.float64)
        c = np.concatenate(parts_c).astype(np.float64)
        below = r > vr + cfg.extend_horizon_gap_px
        r, c = r[below], c[below]
        if r.size < cfg.min_edge_pixels:
            return
        a = (c - vc) / (r - vr)
        sign = -1.0 if side == "left" else 1.0
        ok = a * sign > 0.05
        r, c, a = r[ok], c[ok], a[ok]
        if r.size < cfg.min_edge_pixels:
            return
        bins = np.floor(a / 0.01).astype(np.int64)
        bins -= bins.min()
        votes = np.bincount(bins)
        votes = np.convolve(votes, np.ones(3, np.int64), "same")
        best = int(np.argmax(votes))
        a_hat = float(np.median(a[np.abs(bins - best) <= 1]))
        for _ in range(2):
            inl = np.abs(c - (vc + a_hat * (r - vr))) <= tol
            if inl.sum() < cfg.min_edge_pixels:
                return
            dr = r[inl] - vr
            a_hat = float(np.sum(dr * (c[inl] - vc)) / np.sum(dr * dr))
        inl = np.abs(c - (vc + a_hat * (r - vr))) <= tol
        inl &= (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
        rows, cols = r[inl].astype(np.intp), c[inl].astype(np.intp)
        if rows.size < cfg.min_edge_pixels or int(rows.max() - rows.min()) < 2 * cfg.min_edge_pixels:
            return
        rms = float(np.sqrt(np.mean((c[inl] - (vc + a_hat * (r[inl] - vr))) ** 2)))
        # duplicate pixels (a grown pixel that is also a foot point) are merged by _finish
        sides[k][0], sides[k][1] = rows, cols
        sides[k][3] = ImageLine(a_hat, vc - a_hat * vr, int(rows.size), int(rows.size), int(rows.min()),
                                int(rows.max()), rms)

    def _inner_line(self, foot, line, side, canny):
        """Beyond the paper: floor seen through a gap in a row (or a side path) puts the edge on
        the next row out; the row's own faces beyond the gap then stand inward of that line.
        When enough foot points inward of ``line`` lie on one line, that line is a candidate
        (its foot points and the Canny pixels on it; :meth:`_take_inner_lines` decides).
        None: no candidate."""
        cfg = self.cfg
        fr, fc = foot
        if fr.size == 0:
            return None
        tol = cfg.bridge_tolerance_px
        inward = 1.0 if side == "left" else -1.0
        sel = (fc - line.col(fr)) * inward > 3 * tol
        need = max(cfg.min_edge_pixels // 2, 12)
        new = None
        if int(sel.sum()) >= need:
            new = fit_line(fr[sel], fc[sel], threshold=tol)
            if new is not None and new.n_inliers < max(need, cfg.inner_line_inliers * int(sel.sum())):
                new = None
        if new is None and cfg.foot_line_candidate and fr.size >= 2 * need:
            # no faces inward: the feet of all this side's faces, when they make a line that is
            # not the edge's (the edge then runs on a floor seam, a stain or a bag joint)
            sel = np.ones(fr.size, bool)
            if np.count_nonzero(np.abs(fc - line.col(fr)) <= 2 * tol) >= 0.8 * fr.size:
                return None  # most feet are on the edge already: it is their line
            new = fit_line(fr, fc, threshold=tol, iterations=24, max_points=160)
            if new is None or new.n_inliers < max(2 * need, cfg.inner_line_inliers * fr.size):
                return None
            ends = np.array([new.row_min, new.row_max], np.float64)
            if np.max(np.abs(new.col(ends) - line.col(ends))) <= 2 * tol:
                return None  # the same line
        if new is None:
            return None
        return self._edge_on_line(fr[sel], fc[sel], new, canny, need)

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
        cr, cc = self._canny_on_line(canny, line, lo, hi, tol)
        rows, cols = np.concatenate([pr, cr]), np.concatenate([pc, cc])
        line = dataclasses.replace(line, n=int(rows.size), n_inliers=int(rows.size), row_min=lo, row_max=hi)
        return rows, cols, line

    def _foot_only(self, foot, hint, canny, s):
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
        """Beyond the paper: rows where the Canny edge is missing (low contrast, a ragged leaf
        outline) take the dominant-colour region's own boundary pixel, when it lies near the
        edge's line: the first floor pixel from the row side (ROI coordinates)."""
        ri, ci = np.nonzero(boundary)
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

    @staticmethod
    def _upsample_pixels(ri: np.ndarray, ci: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
        """Reduced-image pixels to the full-resolution rows they cover, at the boundary column."""
        if s == 1:
            return ri.astype(np.intp), ci.astype(np.intp)
        rows = (ri[:, None] * s + np.arange(s)[None, :]).ravel()
        cols = np.repeat(ci * s + (s - 1) // 2, s)
        return rows.astype(np.intp), cols.astype(np.intp)

    @staticmethod
    def corridor_blocked(off_floor: np.ndarray, left: ImageLine, right: ImageLine, r0: int, s: int
                         ) -> Optional[float]:
        """Share of sample points between the two edge lines (10-90 % across, over the rows both
        edges cover) whose valid depth stands above the floor: high when an obstacle, a wall or
        a row head stands between the "edges" (far floor without depth does not count)."""
        lo = max(left.row_min, right.row_min, r0)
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

    def _finish(self, edges, sides, hz, n_cand, stage, dbg, lap, off_floor=None, r0=0, s=1) -> Detection:
        cfg = self.cfg
        out = []
        w = edges.shape[1]
        for label, (rows, cols, n_root, line) in zip((1, 2), sides):
            if rows.size:
                # one entry per pixel; a pixel already labelled by the other side keeps its label
                flat = np.unique(rows.astype(np.int64) * w + cols)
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
                    band = max(cfg.edge_band_px, cfg.bridge_tolerance_px) if self.cfg.mode != "paper" \
                        else cfg.bridge_tolerance_px
                    support = int(np.count_nonzero(np.abs(cols - line.col(rows)) <= band))
                    if support < cfg.min_edge_pixels or support < cfg.min_inlier_ratio * rows.size:
                        line = None
            out.append(EdgeSide(rows, cols, line, n_root))
        blocked = obstacle = None
        if off_floor is not None and out[0].line is not None and out[1].line is not None:
            blocked = self.corridor_blocked(off_floor, out[0].line, out[1].line, r0, s)
            if cfg.mode == "full" and cfg.obstacle_lookahead_m > 0:
                obstacle = self.obstacle_ahead(off_floor, out[0].line, out[1].line, r0, s, edges.shape)
        lap("fit")
        if dbg is not None:
            dbg["edges"] = edges
        return Detection(edges, out[0], out[1], hz, n_cand, stage, dbg, blocked, obstacle)

    def obstacle_ahead(self, off_floor: np.ndarray, left: ImageLine, right: ImageLine, r0: int, s: int,
                       shape) -> Optional[float]:
        """Beyond the paper: the distance of something filling the corridor within
        ``obstacle_lookahead_m``, or None.

        The edges end where an obstacle (a cart, a person, a box, the row's end) hides the
        floor, so the area between them may never reach it.  Here the two edge lines are
        followed (extended if need be) to cross-sections of the floor 1.2 x ... lookahead
        metres ahead: where the floor should be seen between the edges, a cross-section whose
        points (10-90 % across) mostly stand above the floor (``obstacle_share``) is blocked;
        two blocked in a row are an obstacle."""
        cfg = self.cfg
        key = (shape, self.calibration.color, self.calibration.mount, cfg.obstacle_lookahead_m, r0)
        if self._ahead_key != key:
            self._ahead_key, self._ahead = key, self._lookahead_rows(shape, r0)
        if self._ahead is None:
            return None
        ys, v, good = self._ahead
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
