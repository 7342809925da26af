"""Stage: the region of interest (the rows below the horizon), reduced by ``work_scale``."""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.detect.state import FrameState


class Prepare:
    name = "resize"

    def __call__(self, st: FrameState) -> bool:
        g = st.geom
        st.color_roi = st.color[g.r0:]
        if g.s > 1:
            st.color_s = cv2.resize(st.color_roi, (g.ws, g.hs), interpolation=cv2.INTER_AREA)
            st.depth_s = np.ascontiguousarray(st.depth[g.r0: g.r0 + g.hs * g.s: g.s, : g.ws * g.s: g.s])
        else:
            st.color_s, st.depth_s = st.color_roi, st.depth[g.r0:]
        st.put_debug(roi_row=np.array([g.r0]), scale=np.array([g.s]))
        st.lap(self.name)
        return True
