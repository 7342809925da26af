"""The steering estimate: corridor edges to heading, lateral offset and confidence.

Each edge's robust image line (:mod:`kinect_nav.detect.bridge`) is a straight
line on the floor: the two ends of its supported row span are projected onto
the floor plane (:func:`kinect_nav.geometry.pixels_to_floor`), giving the edge
as ``X = X0 + tan(h) * Y`` in the paper's frame (X left, Y forward).  The
centre line has the mean direction of the two edges and passes midway between
them; with the signs of shared/specs/recordings.md:

* ``heading_rad`` = atan2(dX, dY) of the centre line: positive when its far
  end lies to the left;
* ``offset_m`` = X of the centre line at Y = 0: positive when it lies left of
  the sensor.  Both positive = turn/move LEFT.

Confidence in [0, 1] is the product of: edge length on the floor (short edges
are poorly determined), the agreement of the two edges' directions, the
plausibility of the corridor width, the size of the jump from the filter's
prediction, and each line fit's inlier ratio.

Temporal filter: an alpha-beta filter on (heading, offset) per sequence, with
the frames' timestamps.  A measurement further than the gates
(``steering.gate_heading_deg`` / ``gate_offset_m``) from the prediction is an
outlier: the prediction is reported at reduced confidence and, after
``outlier_reset_frames`` consecutive outliers, the filter restarts on the new
value (the scene really changed).  Bounded hold: when only ONE edge is found
and a good two-edge estimate is at most ``hold_frames`` frames old, the centre
line is placed half the last measured width from the seen edge, at reduced
confidence.  With no edge at all nothing is reported (``detected`` false):
the estimate is never invented from nothing.  The first frame (or a single
frame alone) is its own estimate.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from kinect_nav.config import SteeringConfig
from kinect_nav.geometry import pixels_to_floor
from kinect_nav.recordings.calibration import Calibration

log = logging.getLogger(__name__)

#: edge points farther than this along the floor are ignored (a pixel there spans metres)
MAX_FLOOR_Y_M = 30.0


@dataclass(frozen=True)
class FloorLine:
    """An edge on the floor: X = x0 + slope * Y, seen from y_near to y_far."""

    x0: float
    slope: float
    y_near: float
    y_far: float
    inlier_ratio: float

    @property
    def heading(self) -> float:
        return math.atan(self.slope)

    @property
    def length(self) -> float:
        return (self.y_far - self.y_near) * math.sqrt(1.0 + self.slope ** 2)


@dataclass
class Estimate:
    detected: bool
    heading_rad: Optional[float]
    offset_m: Optional[float]
    confidence: float
    width_m: Optional[float] = None
    held: bool = False
    outlier: bool = False
    raw_heading_rad: Optional[float] = None
    raw_offset_m: Optional[float] = None
    reason: str = ""
    left: Optional[FloorLine] = None
    right: Optional[FloorLine] = None

    def extras(self) -> dict:
        out = {}
        if self.width_m is not None:
            out["width_m"] = round(float(self.width_m), 4)
        if self.held:
            out["held"] = True
        if self.outlier:
            out["outlier"] = True
        if not self.detected and self.reason:
            out["reason"] = self.reason
        return out


def floor_line(line, calib: Calibration, image_h: int, horizon: float) -> Optional[FloorLine]:
    """Project an image line's supported span onto the floor plane; None if it does not reach it."""
    if line is None:
        return None
    intr = calib.color
    lo = max(float(line.row_min), horizon + 3.0)
    hi = float(line.row_max)
    if hi - lo < 3:
        return None
    # sample the span: with roll the horizon is not one row, so the far end may look above it
    v = np.linspace(lo, hi, 24)
    u = line.col(v)
    X, Y, ok = pixels_to_floor(u, v, intr, calib.mount)
    ok &= Y < MAX_FLOOR_Y_M
    if ok.sum() < 2:
        return None
    X, Y = X[ok][[0, -1]], Y[ok][[0, -1]]
    dy = Y[0] - Y[1]  # lo row is farther
    if abs(dy) < 1e-6:
        return None
    slope = (X[0] - X[1]) / dy
    x0 = X[1] - slope * Y[1]
    return FloorLine(float(x0), float(slope), float(min(Y)), float(max(Y)),
                     line.n_inliers / max(line.n, 1))


def _ramp(x: float, lo: float, hi: float) -> float:
    """0 at lo, 1 at hi (linear, clipped)."""
    if hi <= lo:
        return 1.0 if x >= hi else 0.0
    return float(min(1.0, max(0.0, (x - lo) / (hi - lo))))


#: reasons that end the corridor: no estimate is held over them
_NO_HOLD = ("obstacle ahead", "corridor blocked")

#: reasons of a two-edge measurement whose pair is implausible (one edge may still be right)
_PAIR_FAILURES = ("edges cross", "edge directions disagree", "implausible corridor width")


class Steering:
    """Heading/offset with confidence and a temporal alpha-beta filter (one sequence)."""

    def __init__(self, cfg: SteeringConfig, calibration: Calibration):
        self.cfg = cfg
        self.calibration = calibration
        self.reset()

    def reset(self) -> None:
        self._x: Optional[np.ndarray] = None   # (heading, offset)
        self._v = np.zeros(2)
        self._t: Optional[float] = None
        self._since_good = 10 ** 9
        self._outliers = 0
        self._width: Optional[float] = None

    def skip(self) -> None:
        """A frame without data (bad frame): it counts towards the hold limit."""
        self._since_good += 1

    # ------------------------------------------------------------------ measurement
    def measure(self, det) -> Estimate:
        """The single-frame estimate (no filter) from a Detection."""
        cfg = self.cfg
        h = det.edges.shape[0]
        calib = self.calibration
        mount = det.mount if det.mount is not None else calib.mount  # this frame's floor, where it drifted
        if calib.color.height != h or mount is not calib.mount:
            calib = calib.__class__(calib.color.scaled(det.edges.shape[1], h), mount,
                                    calib.depth, calib.depth_to_color)
        L = floor_line(det.left.line, calib, h, det.horizon_row)
        R = floor_line(det.right.line, calib, h, det.horizon_row)
        if L is None or R is None:
            reason = "no edges" if L is None and R is None else ("no left edge" if L is None else "no right edge")
            return Estimate(False, None, None, 0.0, reason=reason, left=L, right=R)
        hl, hr = L.heading, R.heading
        heading = 0.5 * (hl + hr)
        # lateral position of each edge at the sensor, measured perpendicular to the centre line
        c, s_ = math.cos(heading), math.sin(heading)
        # a point (X, Y) is at signed distance X*c - Y*s from the centre line's direction through the origin
        dl = L.x0 * c
        dr = R.x0 * c
        width = dl - dr
        offset = 0.5 * (L.x0 + R.x0)
        # confidence factors
        min_len = max(cfg.min_edge_length_m, 1e-6)
        f_len = min(_ramp(L.length, 0.3 * min_len, min_len), _ramp(R.length, 0.3 * min_len, min_len))
        ddir = math.degrees(abs(hl - hr))
        f_dir = 1.0 - _ramp(ddir, 0.3 * cfg.max_direction_diff_deg, cfg.max_direction_diff_deg)
        wmin, wmax = cfg.corridor_width_min_m, cfg.corridor_width_max_m
        margin = 0.1 * (wmax - wmin)  # confidence falls over the last 10 % inside the plausible range
        f_w = min(_ramp(width, wmin, wmin + margin), 1.0 - _ramp(width, wmax - margin, wmax))
        f_fit = min(_ramp(L.inlier_ratio, 0.15, 0.5), _ramp(R.inlier_ratio, 0.15, 0.5))
        conf = f_len * f_dir * f_w * (0.4 + 0.6 * f_fit)  # a ragged (leafy) edge is still an edge
        conf *= det.score  # the pair's verification in the floor plane
        est = Estimate(True, heading, offset, conf, width, raw_heading_rad=heading, raw_offset_m=offset,
                       left=L, right=R)
        if width <= 0 or ddir > cfg.max_direction_diff_deg or not (wmin <= width <= wmax):
            est.detected = False
            est.reason = ("edges cross" if width <= 0 else
                          "edge directions disagree" if ddir > cfg.max_direction_diff_deg else
                          "implausible corridor width")
        elif f_len == 0.0:
            est.detected = False
            est.reason = "edges too short"
        elif det.blocked is not None and det.blocked > cfg.max_corridor_blocked:
            est.detected = False
            est.reason = "corridor blocked"

        if det.blocked is not None:
            est.confidence *= 1.0 - _ramp(det.blocked, 0.5 * cfg.max_corridor_blocked, cfg.max_corridor_blocked)
        if det.obstacle_m is not None:
            # whatever else is wrong with the pair: something fills the corridor ahead
            est.detected = False
            est.reason = "obstacle ahead"
        return est

    # ------------------------------------------------------------------ filter
    def update(self, det, timestamp: float | None = None) -> Estimate:
        cfg = self.cfg
        est = self.measure(det)
        dt = 1.0 / 30.0
        if timestamp is not None and self._t is not None:
            dt = float(np.clip(timestamp - self._t, 1e-3, 1.0))
        if est.detected:
            z = np.array([est.heading_rad, est.offset_m])
            if not cfg.filter or self._x is None or self._since_good > cfg.hold_frames:
                self._init(z, timestamp)
                est.width_m = est.width_m
            else:
                xp = self._x + self._v * dt
                r = z - xp
                gate = np.array([math.radians(cfg.gate_heading_deg), cfg.gate_offset_m])
                jump = float(np.max(np.abs(r) / gate))
                if jump > 1.0:
                    self._outliers += 1
                    if self._outliers >= cfg.outlier_reset_frames:
                        self._init(z, timestamp)
                        est.confidence *= 0.5
                    else:
                        # an outlier: the filter keeps its state; the frame reports its own
                        # measurement (a sudden real change must not be masked by a stale
                        # prediction) at a confidence that says it disagrees with the track
                        self._x, self._t = xp, timestamp
                        est.confidence *= 0.5
                        est.outlier = True
                        return self._final(est)
                else:
                    self._outliers = 0
                    a, b = cfg.filter_alpha, cfg.filter_beta
                    self._x = xp + a * r
                    self._v = self._v + (b / dt) * r
                    self._v = np.clip(self._v, [-1.0, -0.5], [1.0, 0.5])  # rad/s, m/s: bounded rates
                    self._t = timestamp
                    self._since_good = 0
                    est.heading_rad, est.offset_m = float(self._x[0]), float(self._x[1])
                    est.confidence *= 1.0 - 0.5 * jump ** 2
            if est.width_m is not None and est.width_m > 0:
                self._width = est.width_m if self._width is None else 0.7 * self._width + 0.3 * est.width_m
            return self._final(est)
        # not detected this frame: bounded hold from one edge (never over an obstacle)
        self._since_good += 1
        usable = cfg.filter and self._x is not None and self._width is not None \
            and self._since_good <= cfg.hold_frames and est.reason not in _NO_HOLD
        one = None
        if usable and (est.left is None) != (est.right is None):
            one = "left" if est.left is not None else "right"
        elif usable and est.left is not None and est.right is not None and est.reason in _PAIR_FAILURES:
            # both edges seen but the pair is implausible: one of them is not the corridor's
            # (a bench's back, a leaf, a bag line); the one the track predicts can be held on
            one = self._track_side(est, dt)
        if one is not None:
            line = est.left if one == "left" else est.right
            sign = -1.0 if one == "left" else 1.0
            heading = line.heading
            offset = line.x0 + sign * 0.5 * self._width / max(math.cos(heading), 0.5)
            xp = self._x + self._v * dt
            r = np.array([heading, offset]) - xp
            gate = np.array([math.radians(cfg.gate_heading_deg), cfg.gate_offset_m])
            if np.all(np.abs(r) <= gate):
                frac = 1.0 - 0.5 * (self._since_good - 1) / max(cfg.hold_frames, 1)  # 1 .. 0.5
                self._x = xp + 0.5 * r
                self._t = timestamp
                conf = 0.5 * frac * _ramp(line.length, 0.3 * cfg.min_edge_length_m, cfg.min_edge_length_m)
                held = Estimate(True, float(self._x[0]), float(self._x[1]), conf, self._width, held=True,
                                raw_heading_rad=heading, raw_offset_m=offset, left=est.left, right=est.right)
                return self._final(held)
        if self._since_good > cfg.hold_frames:
            self._x = None
        return est

    def _track_side(self, est: Estimate, dt: float) -> Optional[str]:
        """Of two edges that do not make a plausible pair, the one the track predicts (within
        half the gates) while the other is outside the gates; None when that is not clear."""
        cfg = self.cfg
        xp = self._x + self._v * dt
        gate = np.array([math.radians(cfg.gate_heading_deg), cfg.gate_offset_m])
        jumps = {}
        for name, line, sign in (("left", est.left, -1.0), ("right", est.right, 1.0)):
            off = line.x0 + sign * 0.5 * self._width / max(math.cos(line.heading), 0.5)
            jumps[name] = float(np.max(np.abs(np.array([line.heading, off]) - xp) / gate))
        good = min(jumps, key=jumps.get)
        bad = "right" if good == "left" else "left"
        if jumps[good] <= 0.5 and jumps[bad] > 1.0:
            return good
        return None

    def _init(self, z: np.ndarray, timestamp) -> None:
        self._x = z.astype(np.float64)
        self._v = np.zeros(2)
        self._t = timestamp
        self._since_good = 0
        self._outliers = 0

    def _final(self, est: Estimate) -> Estimate:
        est.confidence = float(min(1.0, max(0.0, est.confidence)))
        if est.detected and est.confidence < self.cfg.min_confidence:
            est.detected = False
            est.reason = est.reason or "low confidence"
        if not est.detected:
            est.heading_rad = est.offset_m = None if not est.detected else est.heading_rad
        return est
