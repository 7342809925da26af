"""Beyond the paper, the decision: the proposals verified in the floor plane.

Proposals come from every source: the paper's edges (the bridge stage's lines,
with their grown pixels), long Canny segments on the floor, the height steps of
the floor-height region, and the lines of the rows' foot points
(:mod:`kinect_nav.detect.proposals`); where no pair of those verifies, the long
segments of the chromaticity's edges too (two materials of one brightness).  Each
is measured on this frame's floor and the best verified pair is the corridor
(:mod:`kinect_nav.detect.verify`).
Where none verifies and the steering remembers the corridor's width, the floor
lines parallel to a clear edge at that width are proposed too (the other edge,
broken or faint).
Where this frame's floor disagrees with the calibrated mount by more than
``mount_drift_deg`` / ``mount_drift_m`` (a bumped camera), the edges are measured
on this frame's floor.  No verified pair: no edges, whatever the paper's steps
proposed (the frame is then not steered by); the paper's pair is kept, unverified
and at score 0, only where it runs into an obstacle ahead, so the obstacle is
reported.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.bridge import fit_line
from kinect_nav.detect.proposals import (boundary_lines, floor_segments, material_lines, overhead_lines, overhead_points,
                                        parallel_lines)
from kinect_nav.detect.edges import canny_on_line
from kinect_nav.detect.sources import WIDTH_SEARCH_TERM, Source
from kinect_nav.detect.state import EMPTY, FrameState
from kinect_nav.detect.verify import (FloorMaps, choose_pair, effective_mount, floor_edges,
                                      local_texture, mount_drift, same_floor_line, score_pair)
from kinect_nav.geometry import horizon_row


def _distinct(props, g, tol_px: float = 3.0):
    """The proposals without repeats: a line within ``tol_px`` of an earlier one at two rows of the
    floor (the first proposal wins: the paper's edges, which carry their pixels, come first)."""
    # (ImageLine.col's float64 arithmetic in Python floats: the same IEEE operations, without numpy's
    # per-call cost)
    p0, p1 = float(g.r0 + 0.3 * (g.intr.height - g.r0)), float(g.intr.height - 1.0)
    out, cols = [], []
    for p in props:
        a, b = float(p[0].a), float(p[0].b)
        c0, c1 = a * p0 + b, a * p1 + b
        if not any(abs(c0 - q0) < tol_px and abs(c1 - q1) < tol_px for q0, q1 in cols):
            out.append(p)
            cols.append((c0, c1))
    return out


def _raster(line, lo: int, hi: int, width: int, height: int):
    """(rows, cols) of the image line's pixels from row ``lo`` to ``hi``, one per row, inside the image."""
    rows = np.arange(max(int(lo), 0), min(int(hi), height - 1) + 1, dtype=np.intp)
    cols = np.rint(line.col(rows)).astype(np.intp)
    keep = (cols >= 0) & (cols < width)
    return rows[keep], cols[keep]


#: a pair of the cheap proposals scoring this high, with no rival, is decided without the floor segments
CLEAR_SCORE = 0.75

#: below this best score the material boundaries are proposed too
WEAK_SCORE = 0.4

#: the chromaticity channels (Lab a, b: 8 bits, neutral at 128) are stretched this many times about
#: neutral before their Canny: a soil path beside grey gravel differs by about 5 in each
CHROMA_GAIN = 8.0
#: the Canny thresholds of the stretched chromaticity: its noise is stretched too.  At (30, 90) a
#: third of the reduced cells vote in its Hough transform (the stretched noise).  (45, 135) was tried
#: (twenty-second session): a fifth voted, the pass cost a fifth less, the tuning sets' and a
#: held-out round's totals were the same, but in the closed loop two of seed 9881's rows stood still
#: 1.6 m and 0.8 m sooner (docs/sim.md); not kept
CHROMA_CANNY = (30.0, 90.0)


@functools.cache
def _chroma_lut(gain: float) -> np.ndarray:
    """The 8-bit lookup table that stretches a Lab chromaticity channel ``gain`` times about neutral."""
    return np.clip((np.arange(256, dtype=np.float32) - 128.0) * gain + 128.0, 0, 255).astype(np.uint8)


#: the widths looked at around the remembered one are this far apart (m)
PARALLEL_WIDTH_STEP_M = 0.01


def _distinct_on_floor(edges, dx_m: float = 0.03, dangle_deg: float = 1.0):
    """The measured proposals without repeats on the floor: an edge on (nearly) the same floor line
    as an earlier one carries the same evidence (the first wins: the paper's edges come first)."""
    out = []
    for e in edges:
        if not any(same_floor_line(e, o, dx_m=dx_m, dangle_deg=dangle_deg) for o in out):
            out.append(e)
    return out


class Verify:
    name = "verify"

    def __init__(self, cfg: DetectConfig, width_range: tuple, obstacle_ahead):
        self.cfg = cfg
        self.width_range = width_range
        self.obstacle_ahead = obstacle_ahead   # (off_floor, left, right, geom, shape) -> metres or None
        self._seed_key = self._seed_win = None

    def __call__(self, st: FrameState) -> bool:
        cfg, g = self.cfg, st.geom
        intr, mount, r0, s = g.intr, g.mount, g.r0, g.s
        drift = mount_drift(st.plane, mount)
        use = mount
        if max(abs(drift[0]), abs(drift[1])) > cfg.mount_drift_deg or abs(drift[2]) > cfg.mount_drift_m:
            use = effective_mount(st.plane, mount)
        st.mount_drift, st.mount_used = drift, use
        # the reduced grey image: the local texture and the floor segments' edge directions
        grey = cv2.cvtColor(np.ascontiguousarray(st.color_s), cv2.COLOR_RGB2GRAY)
        texture = local_texture(st.color_s, grey=grey)
        # the fronts of flat structure standing over the floor (a bench's top), on the calibrated floor
        overhead = overhead_lines(overhead_points(st.depth, g.intr, g.mount, st.plane), g.intr, g.mount, st.plane,
                                  depth=st.depth)
        maps = FloorMaps(st.height, st.valid, st.color_q, st.canny, r0, s, intr, use, texture, st.depth,
                         [f for _, f in overhead] if use is mount else None)
        if use is mount:
            h_a, h_b = g.horizon_line
        else:
            h0, h1 = horizon_row(intr, use, 0.0), horizon_row(intr, use, float(intr.width - 1))
            h_a, h_b = ((h1 - h0) / max(intr.width - 1, 1), h0) if math.isfinite(h0) and math.isfinite(h1) \
                else (0.0, -math.inf)
        horizon = lambda u: h_a * float(u) + h_b  # noqa: E731  (full-image rows)
        def decide(props):
            found = _distinct_on_floor([fe for fe in floor_edges(_distinct(props, g), maps, horizon,
                                                                 cfg.verify_line_height_m) if fe is not None])
            return found, choose_pair(found, maps, width_range=self.width_range,
                                      max_angle_deg=cfg.verify_max_angle_deg,
                                      block_height_m=cfg.block_min_height_m, min_on_floor=cfg.verify_min_on_floor)

        # the cheap proposals first (the paper's edges, the foot lines, the height steps); the floor
        # segments (a Hough transform) are added unless those already give a clear corridor
        props = self._proposals(st, [line for line, _ in overhead])
        edges, best = decide(props)
        if cfg.floor_segments and (best is None or best[2].score < CLEAR_SCORE or "rival" in best[2].terms
                                   or "ambiguous" in best[2].terms):
            props = props + self._segments(st, grey)
            edges, best = decide(props)
        # no pair at all, and the steering remembers the corridor's width: the other edge of a clear
        # one is looked for where that width puts it (a broken or faint edge no source proposed)
        if cfg.width_search_m > 0 and st.width_hint is not None and not self._verified(best):
            more = self._parallel(edges, maps, st.width_hint)
            if more:
                props = props + more
                edges, best = decide(props)
        # the edges of the chromaticity where no pair of the lines found so far verifies: two
        # materials of one brightness (a soil path beside gravel) have no edge in the grey image
        if cfg.chroma_segments and not self._verified(best):
            more = self._chroma(st)
            if more:
                props = props + more
                edges, best = decide(props)
        # the boundaries of the robot's own floor material where the lines found so far leave the
        # corridor unconfirmed (their cells place an edge less exactly than the lines above)
        if cfg.material_lines and (best is None or best[2].score < WEAK_SCORE):
            more = self._materials(st, texture)
            if more:
                edges, best = decide(props + more)
        st.put_debug(proposals=[(fe.source, fe.line, tuple(round(x, 2) for x in fe.on_floor)) for fe in edges])
        if not self._verified(best):
            st.score, st.pair_terms = (best[2].score, best[2].terms) if best is not None else (0.0, None)
            left, right = st.sides[0].line, st.sides[1].line
            if left is not None and right is not None and st.blocking is not None and \
                    self.obstacle_ahead(st.blocking, left, right, g, st.color.shape[:2]) is not None:
                st.score = 0.0            # the paper's pair runs into an obstacle: say so
            else:
                for work in st.sides:
                    work.rows, work.cols, work.n_root, work.line = EMPTY, EMPTY, 0, None
            st.lap(self.name)
            return True
        far_lo = int(math.ceil(max(min(horizon(0.0), horizon(float(intr.width - 1))) - r0, 0.0)
                               + cfg.extend_horizon_gap_px))
        pair = list(best[:2])
        for k in (0, 1):
            if pair[k].pixels is None:
                # the paper's own edge where it is nearly the same line and verifies nearly as
                # well: its grown pixels are the edge (the paper's output, edge by edge)
                pair[k] = self._paper_twin(pair, k, edges, maps, best[2].score)
        for work, fe in zip(st.sides, pair):
            if fe.pixels is not None:
                rows, cols = fe.pixels
                line = fe.line
            else:
                roi_line = dataclasses.replace(fe.line, b=fe.line.b + fe.line.a * r0)
                rr, cc = canny_on_line(st.canny, roi_line, far_lo, st.canny.shape[0] - 1, cfg.bridge_tolerance_px)
                rows, cols = rr + r0, cc
                if rows.size < cfg.min_edge_pixels:
                    # a verified floor line with (nearly) no image edge along it (a bench's front
                    # over the floor beneath it, a row's foot in the shade): the line itself where it
                    # lies on the floor is the edge
                    rows, cols = _raster(fe.line, max(far_lo + r0, fe.line.row_min), fe.line.row_max, intr.width,
                                         intr.height)
                lo, hi = (int(rows.min()), int(rows.max())) if rows.size else (fe.line.row_min, fe.line.row_max)
                line = dataclasses.replace(fe.line, n=int(rows.size), n_inliers=int(rows.size),
                                           row_min=min(lo, fe.line.row_min), row_max=max(hi, fe.line.row_max))
            work.rows, work.cols, work.n_root, work.line = rows, cols, max(cfg.min_root_pixels, 1), line
        st.score, st.pair_terms = best[2].score, best[2].terms
        if Source.PARALLEL in (best[0].source, best[1].source):
            # an edge found at the width the steering remembers: this frame's width is the memory's
            # own, no second measurement of it (steering.WidthTrack does not count it)
            st.pair_terms = {**st.pair_terms, WIDTH_SEARCH_TERM: True}
        st.lap(self.name)
        return True

    def _paper_twin(self, pair, k, edges, maps, score):
        cfg = self.cfg
        for e in edges:
            if e.pixels is None or not same_floor_line(e, pair[k], dx_m=0.08, dangle_deg=2.0):
                continue
            if same_floor_line(e, pair[k], dangle_deg=1.5):
                return e
            trial = list(pair)
            trial[k] = e
            ps = score_pair(trial[0], trial[1], maps, edges, width_range=self.width_range,
                            max_angle_deg=cfg.verify_max_angle_deg, block_height_m=cfg.block_min_height_m,
                            min_on_floor=cfg.verify_min_on_floor)
            if ps is not None and ps.score >= 0.9 * score:
                return e
        return pair[k]

    def _proposals(self, st: FrameState, under_fronts: list):
        """(image line, source, pixels or None) of the cheap proposals, full-image coordinates
        (``under_fronts``: the image lines of the floor under the fronts of structure over it)."""
        cfg, g = self.cfg, st.geom
        props = [(w.line, Source.PAPER, (w.rows, w.cols)) for w in st.sides if w.line is not None]
        for work in st.sides:
            # the feet of the rows' faces (the floor's end under leaves, bags, pots)
            if work.foot is not None and work.foot[0].size >= 12:
                fr_, fc_ = work.foot
                fl = fit_line(fr_, fc_, threshold=cfg.bridge_tolerance_px, iterations=24, max_points=200)
                if fl is not None and fl.n_inliers >= 0.4 * fr_.size:
                    props.append((fl, Source.FOOT, None))
        props += [(line, Source.HEIGHT_STEP, None) for line in boundary_lines(st.cand, g.s, g.r0)]
        props += [(line, Source.OVERHEAD, None) for line in under_fronts]
        return props

    def _verified(self, best) -> bool:
        """A best pair (:func:`choose_pair`'s) that is a corridor: it scores ``verify_min_score``."""
        return best is not None and best[2].score >= self.cfg.verify_min_score

    def _parallel(self, edges, maps, width: float):
        """The floor lines parallel to the strongest measured edges, ``width`` (within
        ``width_search_m``) away, that have an image edge along them, as proposals."""
        r = self.cfg.width_search_m
        widths = np.arange(width - r, width + r + 1e-9, PARALLEL_WIDTH_STEP_M)
        lo, hi = self.width_range
        widths = widths[(widths >= lo) & (widths <= hi)]
        return [(line, Source.PARALLEL, None) for line in parallel_lines(edges, maps, widths)]

    def _materials(self, st: FrameState, texture):
        """The side boundaries of the robot's own floor material as proposals (full-image coordinates)."""
        g, cfg = st.geom, self.cfg
        seed = self._seed(g)
        if seed is None:
            return []
        app = np.concatenate([st.color_q.astype(np.float32), texture[..., None]], axis=2)
        standing = st.valid & (st.height > np.float32(cfg.block_min_height_m))
        return [(line, Source.MATERIAL, None) for line in material_lines(app, standing, seed, g.s, g.r0,
                                                                              st.canny)]

    def _seed(self, g):
        """(row slice, col slice) of the reduced grid where the robot's own floor is read: straight
        ahead of the sensor at the nearest floor the camera sees (cached per geometry)."""
        if self._seed_key != g:
            self._seed_key, self._seed_win = g, None
            if g.nearest_floor_y is not None:
                u, v, ahead = g.floor_ahead([g.nearest_floor_y + 0.15])
                if bool(ahead[0]) and np.isfinite(u[0]) and np.isfinite(v[0]):
                    rc = int((float(v[0]) - g.r0) / g.s)
                    cc = int(float(u[0]) / g.s)
                    half_w, half_h = max(3, g.ws // 40), max(2, g.hs // 40)
                    if half_h <= rc < g.hs - half_h and half_w <= cc < g.ws - half_w:
                        self._seed_win = (slice(rc - half_h, g.hs), slice(cc - half_w, cc + half_w + 1))
        return self._seed_win

    def _chroma(self, st: FrameState):
        """The long segments of the chromaticity's edges on the floor as proposals: Canny
        (CHROMA_CANNY) of each of the Lab a and b channels, stretched CHROMA_GAIN times about neutral
        and median-filtered as the grey image is, the two edge maps as one, each cell voting in the
        direction of the channel whose gradient is the stronger there (full-image coordinates)."""
        g, cfg = st.geom, self.cfg
        lab = cv2.cvtColor(np.ascontiguousarray(st.color_roi), cv2.COLOR_RGB2LAB)
        above = self._structure(st)
        edges, reduced = None, []
        for ch in (1, 2):
            c = cv2.medianBlur(cv2.LUT(np.ascontiguousarray(lab[..., ch]), _chroma_lut(CHROMA_GAIN)),
                               cfg.median_ksize)
            e = cv2.Canny(c, CHROMA_CANNY[0], CHROMA_CANNY[1])
            edges = e if edges is None else cv2.bitwise_or(edges, e)
            reduced.append(cv2.resize(c, (g.ws, g.hs), interpolation=cv2.INTER_AREA) if g.s > 1 else c)
        return [(line, Source.CHROMA, None) for line in floor_segments(edges, above, tuple(reduced), g.s, g.r0)]

    def _segments(self, st: FrameState, grey: np.ndarray):
        """The long Canny segments on the floor as proposals (full-image coordinates; ``grey``: the
        reduced grey image)."""
        g = st.geom
        return [(line, Source.SEGMENT, None) for line in floor_segments(st.canny, self._structure(st), grey, g.s,
                                                                         g.r0)]

    def _structure(self, st: FrameState) -> np.ndarray:
        """The reduced grid's cells of structure, whose edges are not the floor's: any depth reading
        (nearer than the depth range too) standing above the floor."""
        return (st.depth_s > 0) & (st.height > np.float32(self.cfg.verify_line_height_m))
