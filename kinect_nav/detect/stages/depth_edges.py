"""The depth-only baseline: the edges are the side boundaries of the largest floor-height region."""

from __future__ import annotations

import numpy as np

from kinect_nav.detect.edges import side_boundaries
from kinect_nav.detect.regions import largest_component
from kinect_nav.detect.stages.roots import upsample_pixels
from kinect_nav.detect.state import FrameState


class DepthRegionEdges:
    name = "growth"

    def __call__(self, st: FrameState) -> bool:
        g = st.geom
        region_a = largest_component(st.cand)
        st.lap("candidate_map")
        rl, rr = side_boundaries(region_a)
        st.lap("root_edges")
        st.put_debug(candidate_map=region_a, root_edges=rl | rr)
        for work, m, shift in zip(st.sides, (rl, rr), (0, g.s - 1)):
            ri, ci = np.nonzero(m)
            fr, fc = upsample_pixels(ri, ci, g.s)
            work.rows, work.cols, work.n_root, work.line = fr + g.r0, fc + shift, int(ri.size), None
        st.in_full_rows = True
        # what is not floor, for the blocked test
        st.blocking = st.valid & ~st.cand
        st.lap(self.name)
        return True
