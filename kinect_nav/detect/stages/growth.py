"""Stages 8-9: corresponding edges on the Canny map and the directional growth from them.

The root-edge pixels (reduced) go to full resolution; each seeds the Canny
pixels within ``column_tolerance`` of it (8; ``inward``: also up to
``inward_search_px`` into the corridor, beyond the paper).  Beyond the paper,
``guard`` keeps the growth within ``guard_px`` of the dominant region's side
boundary, so it cannot climb a leaf (the band also serves the bridge stage).
The directional growth (9) follows the Canny pixels from the seeds.
"""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.arrays import nonzero2
from kinect_nav.detect.edges import corresponding_pixels, corresponding_pixels_inward
from kinect_nav.detect.growth import directional_growth
from kinect_nav.detect.stages.roots import upsample_pixels
from kinect_nav.detect.state import FrameState
from kinect_nav.side import SIDES, Side


def upsample_mask(m: np.ndarray, s: int) -> np.ndarray:
    """A 0/1 uint8 map of the reduced grid as a 0/255 map of the full grid, each cell an s x s block
    (what ``cv2.resize(m, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST) * 255`` gives).  For
    s = 2 each value becomes two equal bytes of one uint16 (0 or 0xffff) and each row is repeated:
    ~8x cheaper than the resize."""
    if s == 2:
        return np.repeat(m.astype(np.uint16) * np.uint16(0xFFFF), 2, axis=0).view(np.uint8)
    h, w = m.shape
    return cv2.resize(m, (w * s, h * s), interpolation=cv2.INTER_NEAREST) * np.uint8(255)


class Growth:
    name = "growth"

    def __init__(self, cfg: DetectConfig, inward: bool = False, guard: bool = False, boundary_sides: bool = False):
        self.cfg = cfg
        self.inward = inward
        self.guard = guard
        self.boundary_sides = boundary_sides or guard

    def __call__(self, st: FrameState) -> bool:
        cfg, s, canny = self.cfg, st.geom.s, st.canny
        for side, root in zip(SIDES, st.root_maps):
            ri, ci = nonzero2(root)
            fr, fc = upsample_pixels(ri, ci, s)
            if side is Side.RIGHT:
                fc = fc + (s - 1)  # the last floor column of a right-boundary pixel's block
            tol = cfg.column_tolerance + (s - 1)
            if self.inward:
                px = corresponding_pixels_inward(fr, fc, canny, tol, cfg.inward_search_px, side.value)
            else:
                px = corresponding_pixels(fr, fc, canny, tol)
            work = st.side(side)
            work.seeds, work.n_root, work.root_px, work.allowed = px, int(ri.size), (fr, fc), canny
        st.lap("corresponding")
        # the dominant-colour region's side boundaries, split by the centre line: the guard band
        # and the bridge stage's boundary fill both use them
        if self.boundary_sides:
            st.region_b_sides = st.split_sides(*st.region_sides("b"))
        if self.guard:
            k = np.ones((2 * cfg.guard_px + 1, 2 * cfg.guard_px + 1), np.uint8)
            hh, ww = canny.shape
            for work, g in zip(st.sides, st.region_b_sides):
                g = upsample_mask(cv2.dilate(g.view(np.uint8), k), s)    # 0 / 255, full resolution
                if g.shape != (hh, ww):
                    g = cv2.copyMakeBorder(g, 0, hh - g.shape[0], 0, ww - g.shape[1], cv2.BORDER_REPLICATE)
                # (canny is 0 / 255: its AND with a 0 / 255 mask is the masked copy, cheaper)
                work.allowed = cv2.bitwise_and(canny, g)
        st.lap("guard")
        for side in SIDES:
            work = st.side(side)
            work.rows, work.cols = directional_growth(work.allowed, work.seeds[0], work.seeds[1], side.value)
        st.lap(self.name)
        return True
