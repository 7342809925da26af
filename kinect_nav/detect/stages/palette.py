"""Stage 3: the dominant colour of the corridor candidates by octree quantisation.

The paper quantises RGB; beyond it (``paper=False``) the colour is lightly
blurred against sensor noise, quantised in ``detect.color_space`` (chromaticity
with a weighted brightness), and palette colours close to the dominant one that
cover a fair share of the candidates join it (``dominant_merge_share``).
"""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.colorspace import quant_codes
from kinect_nav.detect.octree import octree_quantize
from kinect_nav.detect.regions import dominant_set
from kinect_nav.detect.state import FrameState


class Palette:
    name = "quantise"

    def __init__(self, cfg: DetectConfig, paper: bool = False):
        self.cfg = cfg
        self.paper = paper

    def __call__(self, st: FrameState) -> bool:
        cfg = self.cfg
        space = "rgb" if self.paper else cfg.color_space
        if not self.paper and cfg.color_blur_px > 1:
            st.color_q = cv2.blur(st.color_s, (cfg.color_blur_px, cfg.color_blur_px))
        else:
            st.color_q = st.color_s
        codes = quant_codes(st.color_q, space, cfg.brightness_weight, cfg.octree_depth)
        cand_idx = np.flatnonzero(st.cand)
        palette = octree_quantize(codes.ravel().take(cand_idx), None, cfg.octree_depth, cfg.palette_colors,
                                  cfg.unseen_color_max_dist)
        dom = palette.dominant()
        st.pidx = palette.lut.take(codes)
        if not self.paper and cfg.dominant_merge_share > 0:
            ccount = np.bincount(st.pidx.ravel().take(cand_idx), minlength=256)[: palette.size]
            dom_set = dominant_set(palette.means, ccount, dom, cfg.dominant_merge_share, cfg.dominant_merge_chroma)
            dom = dom if len(dom_set) == 1 else dom_set
        st.dom = dom
        st.put_debug(palette_index=st.pidx, palette_means=palette.means, dominant=np.atleast_1d(np.asarray(dom)))
        st.lap(self.name)
        return True
