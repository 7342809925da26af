"""Stages 1-2: valid points and the corridor candidates; beyond the paper, this frame's floor.

:class:`FloorPoints` keeps the points whose depth is in range (1) and at floor
height for the calibrated mount (2).  With ``fit``, it also fits this frame's
floor plane to them, measures every point's height above it (a tight tolerance
replaces the calibrated one), and marks what stands in the corridor for the
blocked and obstacle tests.  :class:`WindowCandidates` is the colour-only
baseline's stand-in: a window at the bottom centre of the image is floor.
"""

from __future__ import annotations

import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.candidates import corridor_candidates, fit_floor_plane, floor_residual
from kinect_nav.detect.points import valid_points
from kinect_nav.detect.state import FrameState


class FloorPoints:
    name = "points"

    def __init__(self, cfg: DetectConfig, fit: bool = False, keep_height: bool = False):
        self.cfg = cfg
        self.fit = fit
        self.keep_height = keep_height

    def __call__(self, st: FrameState) -> bool:
        cfg, g = self.cfg, st.geom
        st.valid = valid_points(st.depth_s, cfg.depth_min_m, cfg.depth_max_m)
        st.lap("points")
        st.cand = corridor_candidates(st.depth_s, st.valid, g.small, g.mount, cfg.floor_tolerance_m)
        st.lap("candidates")
        if self.fit:
            self._fit(st)
            st.lap("floor_fit")
        st.n_cand = int(np.count_nonzero(st.cand))
        st.put_debug(candidates=st.cand)
        return st.n_cand >= cfg.min_candidates

    def _fit(self, st: FrameState) -> None:
        cfg, g = self.cfg, st.geom
        valid, depth_s = st.valid, st.depth_s
        st.plane = fit_floor_plane(depth_s, st.cand, g.small, g.mount)
        resid = floor_residual(depth_s, g.small, g.mount, st.plane)
        st.height = resid.copy() if self.keep_height else None
        np.abs(resid, out=resid)
        off_floor = resid > np.float32(cfg.floor_fine_tolerance_m)
        st.cand = valid & ~off_floor
        if cfg.depth_veto:
            st.veto = valid & off_floor
        # for the blocked test: also what stands closer than depth_min_m (a person, a cart right
        # in front of the sensor has no valid depth but is not floor)
        near_off = off_floor & (depth_s > 0) & (depth_s < np.float32(cfg.depth_min_m))
        # what blocks stands higher than block_min_height_m: weeds, a hose or debris lying in the
        # corridor are off the floor plane but do not end it
        tall = resid > np.float32(max(cfg.block_min_height_m, cfg.floor_fine_tolerance_m))
        st.blocking = (valid & tall) | near_off


class WindowCandidates:
    """The colour-only baseline: no depth; the bottom-centre window is taken as floor."""

    name = "points"

    def __init__(self, cfg: DetectConfig):
        self.cfg = cfg

    def __call__(self, st: FrameState) -> bool:
        hs, ws = st.geom.hs, st.geom.ws
        cand = np.zeros((hs, ws), bool)
        cand[int(hs * 0.8):, int(ws * 0.4): int(ws * 0.6)] = True
        st.cand = cand
        st.lap("points")
        st.lap("candidates")
        st.n_cand = int(np.count_nonzero(cand))
        st.put_debug(candidates=cand)
        return st.n_cand >= self.cfg.min_candidates
