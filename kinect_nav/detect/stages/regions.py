"""Stages 4-5: the corridor-candidate-binary map and the dominant-colour-binary map.

The paper keeps the largest region of each.  Beyond it: every floor-height piece
of the dominant colour inside the dominant-colour region is corridor
(``pieces``: depth blotches split the floor-height region), holes are filled and
the dominant region is closed (``tidy``).
"""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.arrays import masked
from kinect_nav.detect.regions import (dominant_binary_map, fill_holes, is_dominant, largest_component,
                                      select_labels)
from kinect_nav.detect.state import FrameState


class Regions:
    name = "dominant_map"

    def __init__(self, cfg: DetectConfig, paper: bool = False, pieces: bool = False):
        self.cfg = cfg
        self.paper = paper
        self.pieces = pieces

    def __call__(self, st: FrameState) -> bool:
        cfg = self.cfg
        pidx, dom, cand = st.pidx, st.dom, st.cand
        pieces = None
        dom_mask = is_dominant(pidx, dom)
        if self.pieces:
            # (the labels of connectedComponentsWithStats, the areas by one bincount: cheaper)
            n_lab, labels = cv2.connectedComponents((dom_mask & cand).view(np.uint8), connectivity=8,
                                                    ltype=cv2.CV_32S)
            area = np.bincount(labels.ravel(), minlength=n_lab)
            area[0] = 0
            region_a = labels == int(np.argmax(area)) if n_lab > 1 else np.zeros(cand.shape, bool)
            pieces = (n_lab, labels, area)
        else:
            region_a = largest_component(dom_mask & cand)
        st.lap("candidate_map")
        keep = "largest" if self.paper else cfg.dominant_region
        region_b = dominant_binary_map(pidx, dom, region_a, keep, exclude=st.veto, dominant_mask=dom_mask)
        if pieces is not None:
            n_lab, labels, area = pieces
            if n_lab > 2:
                inside = np.bincount(masked(labels, region_b), minlength=n_lab) > 0
                keep_lab = inside & (area >= max(1.0, cfg.candidate_piece_share * float(area.max())))
                keep_lab[0] = False
                region_a = select_labels(labels, keep_lab)
        if not self.paper:
            region_a = fill_holes(region_a)
            region_b = fill_holes(region_b)
            if cfg.region_close_px > 0:
                k = 2 * cfg.region_close_px + 1
                region_b = cv2.morphologyEx(region_b.view(np.uint8), cv2.MORPH_CLOSE,
                                            np.ones((k, k), np.uint8)).view(bool)
        st.region_a, st.region_b = region_a, region_b
        st.lap(self.name)
        return True
