"""Stage 6: the root edges, where the two binary maps share their side boundaries.

``kind``: ``"paper"`` (the boundaries the two regions share), ``"inward"`` (beyond
the paper: the first floor pixel inward of the colour boundary, within
``inward_search_px``) or ``"boundary"`` (the colour-only baseline: the dominant
region's own side boundaries).  With ``split``, the pixels are assigned to the
left or right edge by the corridor region's centre line instead of by the side of
the region they bound.
"""

from __future__ import annotations

import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.edges import region_centre_line, root_edges, root_edges_inward, side_boundaries
from kinect_nav.detect.state import FrameState


class RootEdges:
    name = "root_edges"

    def __init__(self, cfg: DetectConfig, kind: str = "paper", split: bool = False):
        if kind not in ("paper", "inward", "boundary"):
            raise ValueError(f"root edge kind {kind!r}")
        self.cfg = cfg
        self.kind = kind
        self.split = split

    def __call__(self, st: FrameState) -> bool:
        cfg = self.cfg
        if self.kind == "boundary":
            rl, rr = side_boundaries(st.region_b)
        elif self.kind == "inward":
            rl, rr = root_edges_inward(st.region_a, st.region_b, cfg.root_slack_px,
                                       -(-cfg.inward_search_px // st.geom.s), at=cfg.root_at,
                                       sides=(st.region_sides("a"), st.region_sides("b")))
        else:
            rl, rr = root_edges(st.region_a, st.region_b, slack=cfg.root_slack_px)
        if self.split:
            st.centre = region_centre_line(st.region_b if self.kind == "boundary" else st.region_a)
            rl, rr = st.split_sides(rl, rr)
        st.root_maps = (rl, rr)
        st.lap(self.name)
        st.put_debug(candidate_map=st.region_a, dominant_map=st.region_b, root_edges=rl | rr)
        return True


def upsample_pixels(ri: np.ndarray, ci: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Reduced-image pixels to the full-resolution rows they cover, at the boundary column."""
    if s == 1:
        return ri.astype(np.intp), ci.astype(np.intp)
    rows = (ri[:, None] * s + np.arange(s)[None, :]).ravel()
    cols = np.repeat(ci * s + (s - 1) // 2, s)
    return rows.astype(np.intp), cols.astype(np.intp)
