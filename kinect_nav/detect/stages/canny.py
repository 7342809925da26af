"""Stage 7: Canny of the median-filtered grey image, on the rows below the horizon, full resolution."""

from __future__ import annotations

from kinect_nav.config import DetectConfig
from kinect_nav.detect.edges import canny_edges
from kinect_nav.detect.state import FrameState


class Canny:
    name = "canny"

    def __init__(self, cfg: DetectConfig):
        self.cfg = cfg

    def __call__(self, st: FrameState) -> bool:
        cfg = self.cfg
        st.canny = canny_edges(st.color_roi, cfg.median_ksize, cfg.canny_low, cfg.canny_high)
        st.lap(self.name)
        st.put_debug(canny=st.canny)
        return True
