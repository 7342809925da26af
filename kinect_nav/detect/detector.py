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

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Optional

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.bridge import ImageLine, bridge_gaps, fit_line
from kinect_nav.detect.candidates import corridor_candidates
from kinect_nav.detect.colorspace import quant_channels
from kinect_nav.detect.edges import canny_edges, corresponding_edges, root_edges, side_boundaries
from kinect_nav.detect.growth import directional_growth
from kinect_nav.detect.octree import NO_COLOR, color_codes, octree_quantize
from kinect_nav.detect.points import valid_points
from kinect_nav.detect.regions import candidate_binary_map, dominant_binary_map, largest_component
from kinect_nav.geometry import Intrinsics, Mount, horizon_row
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

    @property
    def left_seen(self) -> bool:
        return self.left.line is not None

    @property
    def right_seen(self) -> bool:
        return self.right.line is not None


_EMPTY = np.zeros(0, np.intp)


def _empty_side() -> EdgeSide:
    return EdgeSide(_EMPTY, _EMPTY, None, 0)


class Detector:
    """Corridor edges of one RGB-D frame (stateless across frames)."""

    def __init__(self, cfg: DetectConfig, calibration: Calibration):
        self.cfg = cfg
        self.calibration = calibration
        self._geom_key = None

    # ------------------------------------------------------------------ geometry cache
    def _geometry(self, h: int, w: int):
        intr = self.calibration.color
        if (intr.width, intr.height) != (w, h):
            intr = intr.scaled(w, h)
        key = (intr, self.calibration.mount, self.cfg.work_scale)
        if key != self._geom_key:
            s = self.cfg.work_scale
            hs, ws = h // s, w // s
            small = intr.scaled(ws, hs) if s > 1 else intr
            mount = self.calibration.mount
            hz = min(horizon_row(intr, mount, 0.0), horizon_row(intr, mount, float(w - 1)))
            if not math.isfinite(hz):
                hz = -1.0 if hz < 0 else float(h)
            r0 = int(np.clip(math.floor(hz) + 2, 0, h - 1))
            self._geom = (intr, small, mount, hz, r0, hs, ws)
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
        if s > 1:
            color_s = cv2.resize(color, (ws, hs), interpolation=cv2.INTER_AREA)
            depth_s = np.ascontiguousarray(depth[: hs * s: s, : ws * s: s])
        else:
            color_s, depth_s = color, depth
        lap("resize")

        # 1-2: valid points and the corridor candidate set
        if mode == "color_only":
            cand = np.zeros((hs, ws), bool)
            cand[int(hs * 0.85):, int(ws * 0.4): int(ws * 0.6)] = True
            lap("points")
            lap("candidates")
        else:
            valid = valid_points(depth_s, cfg.depth_min_m, cfg.depth_max_m)
            lap("points")
            cand = corridor_candidates(depth_s, valid, small, mount, cfg.floor_tolerance_m)
            lap("candidates")
        n_cand = int(np.count_nonzero(cand))
        if dbg is not None:
            dbg["candidates"] = cand
        edges = np.zeros((h, w), np.uint8)
        if n_cand < cfg.min_candidates:
            return Detection(edges, _empty_side(), _empty_side(), hz, n_cand, stage, dbg)

        if mode == "depth_only":
            region_a = largest_component(cand)
            lap("candidate_map")
            stage["quantise"] = 0.0
            stage["dominant_map"] = 0.0
            rl, rr = side_boundaries(region_a)
            lap("root_edges")
            if dbg is not None:
                dbg["candidate_map"] = region_a
                dbg["root_edges"] = rl | rr
            sides = []
            for m in (rl, rr):
                ri, ci = np.nonzero(m)
                fr, fc = self._upsample_pixels(ri, ci, s)
                keep = fr >= r0
                sides.append((fr[keep], fc[keep], ri.size))
            lap("growth")
            return self._finish(edges, sides, None, hz, r0, n_cand, stage, dbg, lap)

        # 3: dominant colour by octree quantisation of the candidates' colours
        space = "rgb" if mode == "paper" else cfg.color_space
        q = quant_channels(color_s, space, cfg.brightness_weight)
        codes = color_codes(q, cfg.octree_depth)
        palette = octree_quantize(codes[cand], q[cand], cfg.octree_depth, cfg.palette_colors,
                                  cfg.unseen_color_max_dist)
        dom = palette.dominant()
        pidx = palette.lut[codes]
        lap("quantise")
        # 4: corridor-candidate-binary map
        region_a = candidate_binary_map(pidx, cand, dom)
        lap("candidate_map")
        # 5: dominant-colour-binary map
        keep = "largest" if mode == "paper" else cfg.dominant_region
        region_b = dominant_binary_map(pidx, dom, region_a, keep)
        if mode == "full" and cfg.region_close_px > 0:
            k = 2 * cfg.region_close_px + 1
            region_b = cv2.morphologyEx(region_b.view(np.uint8), cv2.MORPH_CLOSE,
                                        np.ones((k, k), np.uint8)).view(bool)
        lap("dominant_map")
        # 6: root edges
        if mode == "color_only":
            rl, rr = side_boundaries(region_b)
            rl[: max(0, int(hz / s) + 1)] = False
            rr[: max(0, int(hz / s) + 1)] = False
        else:
            rl, rr = root_edges(region_a, region_b, slack=cfg.root_slack_px)
        lap("root_edges")
        if dbg is not None:
            dbg["palette_index"] = pidx
            dbg["palette_means"] = palette.means
            dbg["dominant"] = np.array([dom])
            dbg["candidate_map"] = region_a
            dbg["dominant_map"] = region_b
            dbg["root_edges"] = rl | rr
        # 7: Canny on the rows below the horizon, full resolution
        canny = canny_edges(color[r0:], cfg.median_ksize, cfg.canny_low, cfg.canny_high)
        lap("canny")
        if dbg is not None:
            full = np.zeros((h, w), np.uint8)
            full[r0:] = canny
            dbg["canny"] = full
        # 8: corresponding edges, then 9: directional growth, (10: bridging)
        sides = []
        guard_on = mode in ("full", "color_only") and cfg.guard_px > 0
        corr_ms = grow_ms = bridge_ms = 0.0
        for root, region_side in ((rl, 0), (rr, 1)):
            tc = time.perf_counter()
            ri, ci = np.nonzero(root)
            fr, fc = self._upsample_pixels(ri, ci, s)
            fr = fr - r0
            ok = fr >= 0
            fr, fc = fr[ok], fc[ok]
            corr = corresponding_edges(fr, fc, canny, cfg.column_tolerance + (s - 1))
            sr, sc = np.nonzero(corr)
            if guard_on:
                bl, br = side_boundaries(region_b)
                g = bl if region_side == 0 else br
                k = 2 * cfg.guard_px + 1
                g = cv2.dilate(g.view(np.uint8), np.ones((k, k), np.uint8))
                g = cv2.resize(g, (ws * s, hs * s), interpolation=cv2.INTER_NEAREST)
                if g.shape != (h, w):
                    g = cv2.copyMakeBorder(g, 0, h - g.shape[0], 0, w - g.shape[1], cv2.BORDER_REPLICATE)
                allowed = cv2.bitwise_and(canny, g[r0:] * 255)
            else:
                allowed = canny
            tg = time.perf_counter()
            corr_ms += (tg - tc) * 1e3
            side_name = "left" if region_side == 0 else "right"
            gr, gc = directional_growth(allowed, sr, sc, side_name)
            tb = time.perf_counter()
            grow_ms += (tb - tg) * 1e3
            if mode in ("full", "color_only") and cfg.bridge_gaps and gr.size:
                gr, gc, _ = bridge_gaps(allowed, gr, gc, side_name, 0, h - r0 - 1, cfg.bridge_tolerance_px)
            bridge_ms += (time.perf_counter() - tb) * 1e3
            sides.append((gr + r0, gc, int(ri.size)))
        stage["corresponding"] = corr_ms
        stage["growth"] = grow_ms
        stage["bridge"] = bridge_ms
        t = time.perf_counter()
        return self._finish(edges, sides, canny, hz, r0, n_cand, stage, dbg, lap)

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _upsample_pixels(ri: np.ndarray, ci: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
        """Reduced-image pixels to the full-resolution pixels they cover (rows), at their left column."""
        if s == 1:
            return ri.astype(np.intp), ci.astype(np.intp)
        rows = (ri[:, None] * s + np.arange(s)[None, :]).ravel()
        cols = np.repeat(ci * s + (s - 1) // 2, s)
        return rows.astype(np.intp), cols.astype(np.intp)

    def _finish(self, edges, sides, canny, hz, r0, n_cand, stage, dbg, lap) -> Detection:
        cfg = self.cfg
        out = []
        for label, (rows, cols, n_root) in zip((1, 2), sides):
            if rows.size:
                # one entry per pixel; a pixel already labelled by the other side keeps its label
                flat = np.unique(rows.astype(np.int64) * edges.shape[1] + cols)
                rows, cols = (flat // edges.shape[1]).astype(np.intp), (flat % edges.shape[1]).astype(np.intp)
                free = edges[rows, cols] == 0
                edges[rows[free], cols[free]] = label
            line = None
            if rows.size >= cfg.min_edge_pixels and n_root >= cfg.min_root_pixels:
                line = fit_line(rows, cols, threshold=cfg.bridge_tolerance_px)
                if line is not None and (line.n_inliers < cfg.min_edge_pixels
                                         or line.n_inliers < cfg.min_inlier_ratio * line.n):
                    line = None
            out.append(EdgeSide(rows, cols, line, n_root))
        lap("fit")
        if dbg is not None:
            dbg["edges"] = edges
        return Detection(edges, out[0], out[1], hz, n_cand, stage, dbg)
