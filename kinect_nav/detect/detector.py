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

Modes (``detect.mode``): ``full`` (default), ``paper``, ``depth_only`` and ``color_only``, each
a composition of the same stages (:mod:`kinect_nav.detect.compositions`, docs/algorithm.md).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.bridge import ImageLine
from kinect_nav.detect.compositions import compose
from kinect_nav.detect.state import FrameGeometry, FrameState
from kinect_nav.geometry import Mount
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
    blocked: Optional[float] = None        # share of the corridor between the edges that stands above the floor
    obstacle_m: Optional[float] = None     # distance of something filling the corridor within the look-ahead
    score: float = 1.0                     # the pair's verification score in [0, 1] (1.0: not verified)
    mount_drift: Optional[tuple] = None    # this frame's floor minus the calibrated mount: (tilt deg, roll deg, m)
    colour_gains: Optional[tuple] = None   # the colour cast taken out of the frame: (R, G, B) gains, or None
    mount: Optional[Mount] = None          # the mount the edges were measured with (None: the calibrated one)
    pair_terms: Optional[dict] = None      # the verification's terms of the chosen pair

    @property
    def left_seen(self) -> bool:
        return self.left.line is not None

    @property
    def right_seen(self) -> bool:
        return self.right.line is not None


_EMPTY = np.zeros(0, np.intp)


def _empty_side() -> EdgeSide:
    return EdgeSide(_EMPTY, _EMPTY, None, 0)


def _tune_malloc() -> None:
    """Keep freed image buffers in the heap (glibc).

    Every frame allocates the same few hundred-kilobyte temporaries; with
    glibc's defaults they are mmap'd and returned to the kernel at each free,
    and the page faults of touching them again cost ~10x the arithmetic (1.3 ms
    instead of 0.15 ms for the colour conversion).  Raising the mmap and trim
    thresholds keeps them in the heap: memory stays bounded by the peak.
    """
    global _MALLOC_TUNED
    if _MALLOC_TUNED:
        return
    _MALLOC_TUNED = True
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
        libc.mallopt(M_MMAP_THRESHOLD, 64 * 1024 * 1024)
        libc.mallopt(M_TRIM_THRESHOLD, 256 * 1024 * 1024)
    except (OSError, AttributeError, TypeError):  # not glibc: nothing to tune
        pass


_MALLOC_TUNED = False


class Detector:
    """Corridor edges of one RGB-D frame (stateless across frames).

    The stages of ``detect.mode``'s composition (:mod:`kinect_nav.detect.compositions`)
    run in order on a :class:`~kinect_nav.detect.state.FrameState`; the finish turns it
    into a :class:`Detection`.  ``width_range``: the plausible corridor widths (metres)
    the verification accepts (``steering.corridor_width_min_m``/``max_m``).  What it knows of
    earlier frames comes in with each call: ``width_hint``, the corridor width the steering
    remembers (the verification looks for a missing edge there, ``detect.width_search_m``)."""

    def __init__(self, cfg: DetectConfig, calibration: Calibration, width_range: tuple = (0.4, 1.6)):
        self.cfg = cfg
        self.calibration = calibration
        self.width_range = (float(width_range[0]), float(width_range[1]))
        self.stages, self.finish = compose(cfg, self.width_range)
        self._geom_key = self._geom = None
        _tune_malloc()

    def geometry(self, h: int, w: int) -> FrameGeometry:
        """The frame geometry of an h x w frame (cached per calibration and size)."""
        key = (w, h, self.calibration.color, self.calibration.mount, self.cfg.work_scale)
        if key != self._geom_key:
            intr = self.calibration.scaled_to(w, h).color
            self._geom = FrameGeometry.of(intr, self.calibration.mount, self.cfg.work_scale)
            self._geom_key = key
        return self._geom

    def detect(self, color: np.ndarray, depth: np.ndarray, debug: bool = False,
               width_hint: Optional[float] = None) -> Detection:
        h, w = color.shape[:2]
        g = self.geometry(h, w)
        st = FrameState(g, color, depth, {} if debug else None, width_hint=width_hint)
        for stage in self.stages:
            if not stage(st):
                return Detection(np.zeros((h, w), np.uint8), _empty_side(), _empty_side(), g.horizon, st.n_cand,
                                 st.stage_ms, st.debug)
        edges, sides, blocked, obstacle = self.finish(st)
        left, right = (EdgeSide(rows, cols, line, n_root) for rows, cols, n_root, line in sides)
        det = Detection(edges, left, right, g.horizon, st.n_cand, st.stage_ms, st.debug, blocked, obstacle)
        det.colour_gains = st.colour_gains
        if st.mount_drift is not None:
            det.score, det.mount_drift, det.mount, det.pair_terms = \
                st.score, st.mount_drift, st.mount_used, st.pair_terms
        return det
