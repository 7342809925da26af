"""What the detector's stages share: the frame's geometry and its working state.

:class:`FrameGeometry` is computed once per calibration and frame size (the
region of interest below the horizon, the reduced grid, the horizon line);
:class:`FrameState` carries one frame through the stages of a composition
(:mod:`kinect_nav.detect.compositions`): each stage reads what earlier stages
left in it and adds its own results.  Coordinates: ``ROI`` rows count from the
first row of the region of interest (``r0``); reduced-grid cells are ``s`` full
pixels on a side.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Optional

import numpy as np

from kinect_nav.geometry import Intrinsics, Mount, horizon_row, pixels_to_floor, world_to_pixel
from kinect_nav.side import Side

EMPTY = np.zeros(0, np.intp)


@dataclass(frozen=True)
class FrameGeometry:
    """Per-calibration geometry of a frame size (cached by the detector)."""

    intr: Intrinsics          # full-image colour intrinsics
    small: Intrinsics         # the reduced region of interest's intrinsics
    mount: Mount
    horizon: float            # the highest horizon row across the image
    r0: int                   # first full-image row of the region of interest
    hs: int                   # reduced ROI height and width
    ws: int
    s: int                    # reduction factor
    horizon_line: tuple       # (a, b): horizon row = a * u + b (full image)

    @staticmethod
    def of(intr: Intrinsics, mount: Mount, s: int) -> "FrameGeometry":
        w, h = intr.width, intr.height
        h0, h1 = horizon_row(intr, mount, 0.0), horizon_row(intr, mount, float(w - 1))
        hz = min(h0, h1)
        if not math.isfinite(hz):
            hz = -1.0 if hz < 0 else float(h)
        # the region of interest: the rows below the horizon (the floor cannot be above it)
        r0 = int(np.clip(math.floor(hz) + 2, 0, h - 4 * s))
        r0 -= r0 % s
        roi = Intrinsics(w, h - r0, intr.fx, intr.fy, intr.cx, intr.cy - r0)
        hs, ws = (h - r0) // s, w // s
        small = roi.scaled(ws, hs) if s > 1 else roi
        line = ((h1 - h0) / max(w - 1, 1), h0) if math.isfinite(h0) and math.isfinite(h1) else (0.0, math.inf)
        return FrameGeometry(intr, small, mount, hz, r0, hs, ws, s, line)

    @cached_property
    def nearest_floor_y(self) -> Optional[float]:
        """Y (m) of the floor seen at the bottom centre of the image, straight ahead; None where
        that pixel does not see the floor (per geometry, computed once)."""
        _, y, ok = pixels_to_floor(np.array([self.intr.cx]), np.array([self.intr.height - 1.0]),
                                   self.intr, self.mount)
        return float(y[0]) if bool(ok[0]) else None

    def floor_ahead(self, ys) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, in front) of the floor points straight ahead of the sensor (X = 0) at ``ys``:
        full-image pixel coordinates, and whether the point is in front of the camera."""
        ys = np.asarray(ys, np.float64)
        P = np.stack([np.zeros_like(ys), ys, np.full_like(ys, -self.mount.height_m)], axis=1)
        u, v, zc = world_to_pixel(P, self.intr, self.mount)
        return u, v, zc > 0

    def horizon_roi(self, u) -> float:
        """The horizon's ROI row at column u (the horizon is a straight image line)."""
        a, b = self.horizon_line
        return a * float(u) + b - self.r0


@dataclass
class SideWork:
    """One side's edge while the stages work on it (ROI rows until the bridge stage ends)."""

    rows: np.ndarray = field(default_factory=lambda: EMPTY)
    cols: np.ndarray = field(default_factory=lambda: EMPTY)
    n_root: int = 0
    line: object = None       # ImageLine or None
    root_px: tuple = (EMPTY, EMPTY)     # the root edge's pixels at full resolution (ROI rows)
    seeds: tuple = (EMPTY, EMPTY)       # the corresponding (seed) pixels of the growth
    allowed: Optional[np.ndarray] = None  # the Canny map the growth may use
    foot: Optional[tuple] = None        # the rows' foot points on this side (ROI rows, cols)
    foot_inner: Optional[tuple] = None  # those of faces that end the floor
    inner: object = None                # an inner-row-line candidate (rows, cols, line)


@dataclass
class FrameState:
    """One frame on its way through the stages."""

    geom: FrameGeometry
    color: np.ndarray                  # full RGB frame
    depth: np.ndarray                  # full depth, metres (float32)
    debug: Optional[dict] = None
    width_hint: Optional[float] = None      # the corridor width the steering remembers (m)
    stage_ms: dict = field(default_factory=dict)
    color_roi: Optional[np.ndarray] = None
    color_s: Optional[np.ndarray] = None    # reduced ROI colour
    depth_s: Optional[np.ndarray] = None    # reduced ROI depth
    valid: Optional[np.ndarray] = None      # depth in range
    cand: Optional[np.ndarray] = None       # corridor candidates (floor height)
    n_cand: int = 0
    plane: Optional[tuple] = None           # this frame's floor Z = aX + bY + c (calibrated frame)
    height: Optional[np.ndarray] = None     # signed height above that floor (reduced ROI)
    veto: Optional[np.ndarray] = None       # off the floor (not dominant colour)
    blocking: Optional[np.ndarray] = None   # what stands in the corridor (blocked / obstacle tests)
    color_q: Optional[np.ndarray] = None    # the reduced colour the palette was built from
    pidx: Optional[np.ndarray] = None       # palette index per reduced pixel
    dom: object = None                      # dominant palette colour(s)
    region_a: Optional[np.ndarray] = None   # corridor-candidate-binary map
    region_b: Optional[np.ndarray] = None   # dominant-colour-binary map
    centre: object = None                   # the corridor region's centre line (reduced)
    canny: Optional[np.ndarray] = None      # Canny of the ROI, full resolution
    region_b_sides: Optional[tuple] = None  # the dominant region's side boundaries, split by the centre
    root_maps: Optional[tuple] = None       # the root edges (left, right), reduced grid
    sides: list = field(default_factory=lambda: [SideWork(), SideWork()])
    in_full_rows: bool = False              # sides' rows are full-image rows (after the bridge stage)
    score: float = 1.0
    mount_drift: Optional[tuple] = None
    colour_gains: Optional[tuple] = None     # the colour cast taken out of ``color`` (R, G, B gains), if any
    mount_used: Optional[Mount] = None
    pair_terms: Optional[dict] = None
    _t: float = field(default_factory=time.perf_counter)
    _cache: dict = field(default_factory=dict)

    def region_sides(self, which: str) -> tuple:
        """``edges.side_boundaries`` of ``region_a`` ("a") or ``region_b`` ("b"), computed once per
        frame (the root edges, the guard band and the foot points all use them; read-only)."""
        got = self._cache.get(which)
        if got is None:
            from kinect_nav.detect.edges import side_boundaries
            got = self._cache[which] = side_boundaries(self.region_a if which == "a" else self.region_b)
        return got

    def split_sides(self, left: np.ndarray, right: np.ndarray) -> tuple:
        """``edges.split_by_centre(left, right, self.centre)``, the centre's side mask made once."""
        if self.centre is None:
            return left, right
        is_left = self._cache.get("is_left")
        if is_left is None:
            from kinect_nav.detect.edges import centre_side_mask
            is_left = self._cache["is_left"] = centre_side_mask(left.shape, self.centre)
        return left & is_left, right & ~is_left

    def lap(self, name: str) -> None:
        """Record the time since the last lap as stage ``name``."""
        now = time.perf_counter()
        self.stage_ms[name] = (now - self._t) * 1e3
        self._t = now

    def side(self, side: Side) -> SideWork:
        return self.sides[side.index]

    def put_debug(self, **maps) -> None:
        if self.debug is not None:
            self.debug.update(maps)
