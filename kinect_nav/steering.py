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
prediction, each line fit's inlier ratio, and the detector's verification
score of the pair (``Detection.score``).

Temporal filter (:class:`Steering` composes three parts):

* :class:`AlphaBetaFilter` on (heading, offset) per sequence, with the frames'
  timestamps;
* :class:`OutlierGate`: a measurement further than the gates
  (``steering.gate_heading_deg`` / ``gate_offset_m``, widened by
  ``gate_heading_rate_deg_s`` / ``gate_offset_rate_m_s`` times the time since
  the last frame) from the prediction is an outlier: the frame reports its own
  measurement at half confidence and the filter coasts; after
  ``outlier_reset_frames`` consecutive outliers the filter restarts on the new
  value (the scene really changed).  Within the gates, a measurement further from
  the prediction than the same view moves between two frames
  (``steering.continuity_heading_deg`` / ``continuity_offset_m``, widened by the
  same rates) is another view (a recording of separate poses, a new row): the
  frame reports its own measurement, marked down by its jump, and the track
  restarts on it; only a change within those limits is smoothed into the track,
  so the filter never drags a new view toward an old one.  Disagreeing with the track counts against a
  frame only once ``track_support_frames`` consecutive frames have agreed with
  it: a track that only one frame stands for says nothing about the next frame
  (the filter restarts on that frame, at its own confidence), so frames that
  are each their own view (a recording of separate poses) are not marked down
  for disagreeing with one another; within the gates, the confidence falls with
  the jump in proportion to the support;
* :class:`HoldPolicy`, a bounded hold: when only ONE edge is found (or the pair
  is implausible and the track clearly predicts one of its edges) and a good
  two-edge estimate is at most ``hold_frames`` frames old, the centre line is
  placed half the remembered width from that edge, at reduced confidence.
  Nothing is held over what ends the corridor (:attr:`Reason.ends_corridor`).

With no edge at all nothing is reported (``detected`` false, with a
:class:`Reason`): the estimate is never invented from nothing.  The first frame
(or a single frame alone) is its own estimate.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from kinect_nav.config import SteeringConfig
from kinect_nav.detect.sources import WIDTH_SEARCH_TERM
from kinect_nav.geometry import pixels_to_floor
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.side import SIDES, Side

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


class Reason(str, enum.Enum):
    """Why an estimate is not detected (its value is the replay line's ``reason`` string)."""

    NONE = ""
    NO_EDGES = "no edges"
    NO_LEFT_EDGE = "no left edge"
    NO_RIGHT_EDGE = "no right edge"
    EDGES_CROSS = "edges cross"
    DIRECTIONS_DISAGREE = "edge directions disagree"
    IMPLAUSIBLE_WIDTH = "implausible corridor width"
    EDGES_TOO_SHORT = "edges too short"
    CORRIDOR_BLOCKED = "corridor blocked"
    OBSTACLE_AHEAD = "obstacle ahead"
    LOW_CONFIDENCE = "low confidence"

    @staticmethod
    def missing(side: Side) -> "Reason":
        return Reason.NO_LEFT_EDGE if side is Side.LEFT else Reason.NO_RIGHT_EDGE

    @property
    def ends_corridor(self) -> bool:
        """Something ends the corridor: no estimate is held over it."""
        return self in (Reason.OBSTACLE_AHEAD, Reason.CORRIDOR_BLOCKED)

    @property
    def pair_failure(self) -> bool:
        """Both edges were seen but do not make a plausible pair (one of them may still be right)."""
        return self in (Reason.EDGES_CROSS, Reason.DIRECTIONS_DISAGREE, Reason.IMPLAUSIBLE_WIDTH)

    def __str__(self) -> str:
        return self.value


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
    reason: Reason = Reason.NONE
    left: Optional[FloorLine] = None
    right: Optional[FloorLine] = None
    from_width: bool = False     # an edge was found at the remembered width (detect.width_search_m)

    def line(self, side: Side) -> Optional[FloorLine]:
        return self.left if side is Side.LEFT else self.right

    def __post_init__(self) -> None:
        self.reason = Reason(self.reason)  # a reason given as its string becomes the enum

    def extras(self) -> dict:
        out = {}
        if self.width_m is not None:
            out["width_m"] = round(float(self.width_m), 4)
        if self.held:
            out["held"] = True
        if self.outlier:
            out["outlier"] = True
        if not self.detected and self.reason:
            out["reason"] = self.reason.value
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


#: the verification's one-material share (``uniform``: the least share of the corridor's own
#: material over the strips along the pair) at and above which it takes nothing from the confidence
ONE_MATERIAL_FULL = 0.9


def one_material_factor(terms: Optional[dict]) -> float:
    """What the inside's one-material share says of a pair: ``sqrt(min(1, uniform / 0.9))``, 1.0 for
    a pair that was not verified (``terms`` None).

    The pair's score only falls below a share of 0.6; between 0.6 and 0.9 a strip along the
    corridor is partly of another surface (a band of other pavers, a sunlit strip, the foil between
    the path and the row), which is where an edge placed on that strip's boundary steers 10-15 cm
    off.  Chosen on the tuning data of docs/accuracy.md (round 4)."""
    if not terms or "uniform" not in terms:
        return 1.0
    return math.sqrt(min(1.0, max(0.0, float(terms["uniform"])) / ONE_MATERIAL_FULL))


def _ramp(x: float, lo: float, hi: float) -> float:
    """0 at lo, 1 at hi (linear, clipped)."""
    if hi <= lo:
        return 1.0 if x >= hi else 0.0
    return float(min(1.0, max(0.0, (x - lo) / (hi - lo))))


class AlphaBetaFilter:
    """An alpha-beta filter on the state (heading, offset): position ``x``, rate ``v``.

    ``x`` is None until :meth:`start`; rates are bounded to 1 rad/s and 0.5 m/s."""

    RATE_LIMIT = (np.array([-1.0, -0.5]), np.array([1.0, 0.5]))

    def __init__(self, alpha: float, beta: float):
        self.alpha, self.beta = alpha, beta
        self.reset()

    def reset(self) -> None:
        self.x: Optional[np.ndarray] = None
        self.v = np.zeros(2)
        self.t: Optional[float] = None

    @property
    def started(self) -> bool:
        return self.x is not None

    def dt(self, timestamp: Optional[float]) -> float:
        """Seconds since the last update (1/30 s without timestamps), clipped to [1 ms, 1 s]."""
        if timestamp is not None and self.t is not None:
            return float(np.clip(timestamp - self.t, 1e-3, 1.0))
        return 1.0 / 30.0

    def predict(self, dt: float) -> np.ndarray:
        return self.x + self.v * dt

    def start(self, z: np.ndarray, timestamp: Optional[float]) -> None:
        """Restart on the measurement z, at rest."""
        self.x = z.astype(np.float64)
        self.v = np.zeros(2)
        self.t = timestamp

    def coast(self, xp: np.ndarray, timestamp: Optional[float]) -> None:
        """Move to the prediction xp without a measurement (the rate is kept)."""
        self.x, self.t = xp, timestamp

    def correct(self, xp: np.ndarray, r: np.ndarray, dt: float, timestamp: Optional[float]) -> None:
        """The alpha-beta step from the prediction xp with the innovation r."""
        self.x = xp + self.alpha * r
        self.v = self.v + (self.beta / dt) * r
        self.v = np.clip(self.v, *self.RATE_LIMIT)
        self.t = timestamp

    def nudge(self, xp: np.ndarray, r: np.ndarray, timestamp: Optional[float]) -> None:
        """Half-way from the prediction xp toward a weak (held) measurement; the rate is kept."""
        self.x = xp + 0.5 * r
        self.t = timestamp


class OutlierGate:
    """The gates around the filter's prediction, the count of consecutive outliers (after
    ``outlier_reset_frames`` the scene really changed) and the track's support.

    The gates are ``gate_heading_deg`` / ``gate_offset_m``, widened by ``rates`` (heading rad/s,
    offset m/s: what the robot can move) times ``dt``, the time since the last frame (:meth:`limits`).
    ``support`` counts the consecutive frames that agreed with the track since it started: a
    track below ``support_frames`` is one frame's say, and a frame disagreeing with it is not
    evidence against that frame (the track restarts on it instead)."""

    def __init__(self, gate_heading_deg: float, gate_offset_m: float, reset_frames: int,
                 support_frames: int = 0, rates: tuple = (0.0, 0.0), continuity: Optional[tuple] = None):
        self.base = np.array([math.radians(gate_heading_deg), gate_offset_m])
        # the same view moving on: (heading deg, offset m), at most the gates themselves
        self.continuity = self.base.copy() if continuity is None else \
            np.minimum(np.array([math.radians(continuity[0]), continuity[1]]), self.base)
        self.rates = np.array(rates, dtype=np.float64)
        self.reset_frames = reset_frames
        self.support_frames = support_frames
        self.outliers = 0
        self.support = 0

    def limits(self, dt: float = 0.0) -> np.ndarray:
        """The gates (heading rad, offset m) for a frame ``dt`` seconds after the last one."""
        return self.base + self.rates * dt

    def jump(self, r: np.ndarray, dt: float = 0.0) -> float:
        """The innovation in gate units (the largest of heading and offset); > 1 is an outlier."""
        return float(np.max(np.abs(r) / self.limits(dt)))

    def within(self, r: np.ndarray, dt: float = 0.0) -> bool:
        return bool(np.all(np.abs(r) <= self.limits(dt)))

    def continuous(self, r: np.ndarray, dt: float = 0.0) -> bool:
        """The innovation is what the same view moving on gives in ``dt`` (the continuity limits,
        widened by the rates as the gates are): beyond it the camera sees another view (a jump of
        the recording, a new row) or the measurement is wrong, and a track of the old view is
        no evidence for the next frame."""
        return bool(np.all(np.abs(r) <= self.continuity + self.rates * dt))

    @property
    def supported(self) -> float:
        """How far the track's support counts, 0 (just started) to 1 (``support_frames`` agreed)."""
        if self.support_frames <= 0:
            return 1.0
        return min(1.0, self.support / self.support_frames)

    def outlier(self) -> bool:
        """Count one more outlier; True when the filter should restart on it."""
        self.outliers += 1
        return self.outliers >= self.reset_frames

    def agreed(self) -> None:
        """A frame within the gates: the outlier run ends and the track gains support."""
        self.outliers = 0
        self.support += 1

    def clear(self) -> None:
        """A new track: no outliers, no support."""
        self.outliers = 0
        self.support = 0


def smoothed_width(old: Optional[float], width: Optional[float]) -> Optional[float]:
    """A remembered corridor width updated with a measured one (0.7 old, 0.3 new); a missing or
    non-positive measurement leaves it as it was."""
    if width is None or width <= 0:
        return old
    return width if old is None else 0.7 * old + 0.3 * width


#: how much the width of one corridor measured in different frames differs with no edge wrong
#: (tuning sets, round 9: a correctly steered frame's width, as Steering.measure gives it, against
#: the median of the 3 detected frames before it, 0.7 cm median, 4.4 cm at the 90th percentile):
#: up to this, a width says nothing against a frame
WIDTH_NOISE_M = 0.05

#: frames steered by in a row, their widths measured from edges found in the image and agreeing
#: within WIDTH_NOISE_M, before the detector looks for a missing edge at the remembered width
WIDTH_CONFIRMATIONS = 2

#: a frame this much more confident than the last frame steered by (the one whose width the memory
#: took last) is not judged by the memory's width: the stronger of two measurements that disagree
#: decides (round 13: a bench row's wrong frame at 0.67 halved the true pair's 0.97 after it)
WIDTH_OVERRIDE_MARGIN = 0.2


class WidthTrack:
    """The corridor's width as the frames steered by measured it, and what a frame's own width says
    against it.

    A row's corridor keeps its width from one frame to the next, whatever the pose, so a frame that
    measures another width has one of its edges on another line (a seam, a hose, a shadow, the far
    side of the foil) and its offset wrong by half the difference, its heading still right.  Its
    confidence falls as ``1 - 0.5 j ** 2`` with ``j = (dw - WIDTH_NOISE_M) / (jump_m - WIDTH_NOISE_M)``
    (nothing within the measurement's own noise), and is halved beyond ``jump_m``; not where the
    frame is WIDTH_OVERRIDE_MARGIN more confident than the last frame the memory took.
    Only frames steered by (at ``width_memory_confidence``, not outliers) are remembered (0.7 old,
    0.3 new); the width is used for more than this factor (the detector's search, the hold-up of a
    weak frame) only once :attr:`confirmed`.  The memory ends with the track (the hold expired, a reset), and ``reset_frames``
    frames that only their width kept from being steered by, with no frame steered by between
    them (frames not steered by for another reason do not break the count), and that agree with
    each other within ``jump_m``, replace it (the corridor did change: a wider bay), as the outlier
    gate restarts the filter.  ``jump_m`` 0 turns it off.  A persistent pair on another line of
    marginal confidence replaces it too: in drive-test seed 9901 three narrow pairs on a hose
    (docs/sim.md) did, and the narrow pairs were then steered by."""

    def __init__(self, jump_m: float, reset_frames: int = 3):
        self.jump_m = jump_m
        self.reset_frames = max(1, reset_frames)
        self.reset()

    def reset(self) -> None:
        self.width: Optional[float] = None
        self.confidence = 0.0        # the confidence of the last frame steered by
        self._against: list[float] = []
        self._measured = 0           # frames steered by in a row that measured the memory's width

    @property
    def noise_m(self) -> float:
        """The width difference that says nothing (WIDTH_NOISE_M, at most half of ``jump_m``)."""
        return min(WIDTH_NOISE_M, 0.5 * self.jump_m)

    def _difference(self, width: Optional[float]) -> Optional[float]:
        """How far this frame's width is from the remembered one (None: nothing to compare, or off)."""
        if self.width is None or width is None or self.jump_m <= 0:
            return None
        return abs(width - self.width)

    def agrees(self, width: Optional[float]) -> bool:
        """This frame's width is the remembered one, within the measurement's own noise."""
        dw = self._difference(width)
        return dw is not None and dw <= self.noise_m

    def factor(self, width: Optional[float], confidence: float = 0.0) -> float:
        """What this frame's width leaves of its ``confidence`` (1.0 without a remembered width, or
        where the frame is WIDTH_OVERRIDE_MARGIN more confident than the memory's last frame)."""
        dw = self._difference(width)
        if dw is None or dw <= self.noise_m or confidence >= self.confidence + WIDTH_OVERRIDE_MARGIN:
            return 1.0
        j = (dw - self.noise_m) / (self.jump_m - self.noise_m)
        return 0.5 if j > 1.0 else 1.0 - 0.5 * j * j

    def steered(self, width: Optional[float], confidence: float = 0.0, measured: bool = True) -> None:
        """A frame steered by (at ``confidence``): its width joins the memory.  ``measured`` False:
        one of its edges was found at the remembered width (the detector's width search), so its
        width is the memory's own and confirms nothing; it joins the memory all the same."""
        self._against = []
        self.confidence = float(confidence)
        if measured and width is not None:
            agree = self.width is not None and abs(width - self.width) <= self.noise_m
            self._measured = self._measured + 1 if agree else 1
        self.width = smoothed_width(self.width, width)

    @property
    def confirmed(self) -> bool:
        """The memory holds a width that WIDTH_CONFIRMATIONS frames steered by in a row measured
        (within the measurement's noise), each from edges found in the image: only then does the
        detector look for a missing edge at it (``remembered_width``), and only then does a weak
        frame that measures it keep track_carry of the last steered frame's confidence.  One
        frame's width, if that frame was wrong (an edge on a shadow's line, the far side of a
        strip of foil), would otherwise find the same wrong edge again on the next frames, and
        each of them would be steered by as a frame that agrees with the memory."""
        return self.width is not None and self._measured >= WIDTH_CONFIRMATIONS

    def held_back(self, width: Optional[float]) -> None:
        """A frame that only its width kept from being steered by."""
        if width is None or width <= 0:
            return
        self._against = (self._against + [width])[-self.reset_frames:]
        if len(self._against) == self.reset_frames and max(self._against) - min(self._against) <= self.jump_m:
            self.width = float(np.median(self._against))
            self._measured = 1      # one width, of frames that agree within jump_m only
            self._against = []


class HoldPolicy:
    """Bounded hold from one edge: frames since the last good two-edge estimate, the smoothed
    corridor width, and how a single edge places the centre line."""

    def __init__(self, hold_frames: int, min_edge_length_m: float):
        self.hold_frames = hold_frames
        self.min_edge_length_m = min_edge_length_m
        self.reset()

    def reset(self) -> None:
        self.since_good = 10 ** 9
        self.width: Optional[float] = None

    def good(self) -> None:
        self.since_good = 0

    def miss(self) -> None:
        self.since_good += 1

    @property
    def expired(self) -> bool:
        return self.since_good > self.hold_frames

    def note_width(self, width: Optional[float]) -> None:
        """Smooth the measured corridor width (:func:`smoothed_width`)."""
        self.width = smoothed_width(self.width, width)

    def centre_from(self, side: Side, line: FloorLine) -> np.ndarray:
        """(heading, offset) of the centre line half the remembered width from one edge."""
        heading = line.heading
        return np.array([heading, line.x0 + side.sign * 0.5 * self.width / max(math.cos(heading), 0.5)])

    def side_to_hold(self, est: Estimate, xp: np.ndarray, gate: OutlierGate, dt: float) -> Optional[Side]:
        """The edge to hold on: the only one seen, or, of an implausible pair, the one the track
        predicts (within half the gates) while the other is outside them; None otherwise."""
        if (est.left is None) != (est.right is None):
            return Side.LEFT if est.left is not None else Side.RIGHT
        if est.left is None or not est.reason.pair_failure:
            return None
        jumps = {side: gate.jump(self.centre_from(side, est.line(side)) - xp, dt) for side in SIDES}
        good = min(jumps, key=jumps.get)
        if jumps[good] <= 0.5 and jumps[good.other] > 1.0:
            return good
        return None

    def confidence(self, line: FloorLine) -> float:
        """Half, falling to a quarter over the hold, times the held edge's length factor."""
        frac = 1.0 - 0.5 * (self.since_good - 1) / max(self.hold_frames, 1)  # 1 .. 0.5
        return 0.5 * frac * _ramp(line.length, 0.3 * self.min_edge_length_m, self.min_edge_length_m)


class Steering:
    """Heading/offset with confidence and a temporal filter (one sequence): the single-frame
    :meth:`measure`, an :class:`AlphaBetaFilter` behind an :class:`OutlierGate`, and a
    :class:`HoldPolicy` for frames with one usable edge."""

    def __init__(self, cfg: SteeringConfig, calibration: Calibration):
        self.cfg = cfg
        self.calibration = calibration
        self.filter = AlphaBetaFilter(cfg.filter_alpha, cfg.filter_beta)
        self.gate = OutlierGate(cfg.gate_heading_deg, cfg.gate_offset_m, cfg.outlier_reset_frames,
                                cfg.track_support_frames,
                                (math.radians(cfg.gate_heading_rate_deg_s), cfg.gate_offset_rate_m_s),
                                (cfg.continuity_heading_deg, cfg.continuity_offset_m))
        self.hold = HoldPolicy(cfg.hold_frames, cfg.min_edge_length_m)
        self.widths = WidthTrack(cfg.width_jump_m if cfg.filter else 0.0, cfg.outlier_reset_frames)
        self._carry = 0.0          # what the track holds the next agreeing frame up to

    def reset(self) -> None:
        self.filter.reset()
        self.gate.clear()
        self.hold.reset()
        self.widths.reset()
        self._carry = 0.0

    @property
    def remembered_width(self) -> Optional[float]:
        """The corridor width the frames steered by measured (:class:`WidthTrack`), or None: no
        such frame since the track began, the width not confirmed (:attr:`WidthTrack.confirmed`),
        or the width track off (``width_jump_m`` 0, or no filter).  The detector looks for a
        missing edge there (``detect.width_search_m``)."""
        return self.widths.width if self.widths.jump_m > 0 and self.widths.confirmed else None

    def skip(self) -> None:
        """A frame without data (bad frame): it counts towards the hold limit."""
        self.hold.miss()

    @property
    def track(self) -> Optional[tuple[float, float]]:
        """The filter's current (heading_rad, offset_m), None without a track."""
        x = self.filter.x
        return None if x is None else (float(x[0]), float(x[1]))

    # ------------------------------------------------------------------ measurement
    def measure(self, det) -> Estimate:
        """The single-frame estimate (no filter) from a Detection; its confidence includes the
        detector's verification score ``det.score``."""
        cfg = self.cfg
        h = det.edges.shape[0]
        calib = self.calibration.scaled_to(det.edges.shape[1], h)
        if det.mount is not None and det.mount is not calib.mount:
            calib = calib.with_mount(det.mount)  # this frame's floor, where it drifted
        L = floor_line(det.left.line, calib, h, det.horizon_row)
        R = floor_line(det.right.line, calib, h, det.horizon_row)
        if L is None or R is None:
            reason = Reason.NO_EDGES if L is None and R is None else Reason.missing(Side.LEFT if L is None
                                                                                     else Side.RIGHT)
            return Estimate(False, None, None, 0.0, reason=reason, left=L, right=R)
        hl, hr = L.heading, R.heading
        heading = 0.5 * (hl + hr)
        # lateral position of each edge at the sensor, measured perpendicular to the centre line
        c = math.cos(heading)
        width = L.x0 * c - R.x0 * c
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
        conf *= det.score * one_material_factor(det.pair_terms)  # the pair's verification in the floor plane
        est = Estimate(True, heading, offset, conf, width, raw_heading_rad=heading, raw_offset_m=offset,
                       left=L, right=R, from_width=bool(det.pair_terms and det.pair_terms.get(WIDTH_SEARCH_TERM)))
        if width <= 0 or ddir > cfg.max_direction_diff_deg or not (wmin <= width <= wmax):
            est.detected = False
            est.reason = (Reason.EDGES_CROSS if width <= 0 else
                          Reason.DIRECTIONS_DISAGREE if ddir > cfg.max_direction_diff_deg else
                          Reason.IMPLAUSIBLE_WIDTH)
        elif f_len == 0.0:
            est.detected = False
            est.reason = Reason.EDGES_TOO_SHORT
        elif det.blocked is not None and det.blocked > cfg.max_corridor_blocked:
            est.detected = False
            est.reason = Reason.CORRIDOR_BLOCKED

        if det.blocked is not None:
            est.confidence *= 1.0 - _ramp(det.blocked, 0.5 * cfg.max_corridor_blocked, cfg.max_corridor_blocked)
        if det.obstacle_m is not None:
            # whatever else is wrong with the pair: something fills the corridor ahead
            est.detected = False
            est.reason = Reason.OBSTACLE_AHEAD
        return est

    # ------------------------------------------------------------------ filter
    def update(self, det, timestamp: float | None = None) -> Estimate:
        """The filtered estimate of this frame: a two-edge measurement goes through the gate
        into the filter; without one, the hold policy may place the centre from one edge."""
        est = self.measure(det)
        dt = self.filter.dt(timestamp)
        if est.detected:
            # the corridor keeps its width: a frame of another width has an edge on another line
            f = self.widths.factor(est.width_m, est.confidence)
            est.confidence *= f
            est, agreement = self._filtered(est, dt, timestamp)
            self._held_up(est, agreement, f)
            est = self._final(est)
            self._carry = 0.0 if est.outlier else self.cfg.track_carry * est.confidence
            self._remember_width(est, f)
            return est
        self.hold.miss()
        self._carry = 0.0
        held = self._held(est, dt, timestamp)
        if held is not None:
            return self._final(held)
        if self.hold.expired:
            self.filter.reset()
            self.widths.reset()
        return est

    def _held_up(self, est: Estimate, agreement: float, f: float) -> None:
        """A weak frame held up by what came before it: one that agrees with a confirmed track
        (within the continuity limits) keeps at least track_carry of the previous frame's
        confidence, as far as its ``agreement`` (the track's support and the closeness of the
        agreement) and its width factor ``f`` allow; one that measures the remembered width (a
        second, separate check of its edges, on separate poses of one row too) keeps track_carry
        of the last steered frame's, once that width is confirmed (:attr:`WidthTrack.confirmed`:
        one frame's width, if that frame was wrong, would hold up the frames that repeat it)."""
        if agreement > 0.0:
            est.confidence = max(est.confidence, self._carry * agreement * f)
        if not est.outlier and self.widths.confirmed and self.widths.agrees(est.width_m):
            est.confidence = max(est.confidence, self.cfg.track_carry * self.widths.confidence)

    def _remember_width(self, est: Estimate, f: float) -> None:
        """The frames confident enough to steer by at width_memory_confidence (not min_confidence:
        every frame's confidence is the same whatever threshold reads it) join the width memory;
        one that only its width factor ``f`` kept below it counts towards replacing the memory."""
        if est.outlier or est.reason not in (Reason.NONE, Reason.LOW_CONFIDENCE):
            return
        bar = self.cfg.width_memory_confidence
        if est.confidence >= bar:
            self.widths.steered(est.width_m, est.confidence, measured=not est.from_width)
        elif f < 1.0 and est.confidence >= f * bar:
            self.widths.held_back(est.width_m)

    def _filtered(self, est: Estimate, dt: float, timestamp) -> tuple[Estimate, float]:
        """A detected measurement through the gate and the filter, and how far it agreed with a
        confirmed track (the track's support times ``1 - jump**2``; 0.0 where it restarted the
        track or was an outlier)."""
        f, gate = self.filter, self.gate
        agreement = 0.0
        z = np.array([est.heading_rad, est.offset_m])
        if not self.cfg.filter or not f.started or self.hold.expired:
            self._restart(z, timestamp)
        else:
            xp = f.predict(dt)
            r = z - xp
            jump = gate.jump(r, dt)
            support = gate.supported
            if jump > 1.0 and support < 1.0:
                # no frame has confirmed the track yet: it says nothing against this frame
                self._restart(z, timestamp)
            elif jump > 1.0:
                est.confidence *= 0.5
                if gate.outlier():
                    self._restart(z, timestamp)
                else:
                    # an outlier: the filter keeps its state; the frame reports its own
                    # measurement (a sudden real change must not be masked by a stale
                    # prediction) at a confidence that says it disagrees with the track
                    f.coast(xp, timestamp)
                    est.outlier = True
                    return est, agreement
            else:
                est.confidence *= 1.0 - 0.5 * support * jump ** 2
                if gate.continuous(r, dt):
                    agreement = support * (1.0 - jump * jump)
                    gate.agreed()
                    f.correct(xp, r, dt, timestamp)
                    self.hold.good()
                    est.heading_rad, est.offset_m = float(f.x[0]), float(f.x[1])
                else:
                    # within the gates but more than the view moves between frames: the frame's own
                    # measurement (smoothing it into the old track would lag), marked down by its
                    # jump as above, and a new track from it
                    self._restart(z, timestamp)
        self.hold.note_width(est.width_m)
        return est, agreement

    def _held(self, est: Estimate, dt: float, timestamp) -> Optional[Estimate]:
        """The bounded hold (never over what ends the corridor), or None."""
        hold, f = self.hold, self.filter
        if not (self.cfg.filter and f.started and hold.width is not None and not hold.expired
                and not est.reason.ends_corridor):
            return None
        xp = f.predict(dt)
        side = hold.side_to_hold(est, xp, self.gate, dt)
        if side is None:
            return None
        line = est.line(side)
        z = hold.centre_from(side, line)
        r = z - xp
        if not self.gate.within(r, dt):
            return None
        f.nudge(xp, r, timestamp)
        return Estimate(True, float(f.x[0]), float(f.x[1]), hold.confidence(line), hold.width, held=True,
                        raw_heading_rad=float(z[0]), raw_offset_m=float(z[1]), left=est.left, right=est.right)

    def _restart(self, z: np.ndarray, timestamp) -> None:
        self.filter.start(z, timestamp)
        self.hold.good()
        self.gate.clear()

    def _final(self, est: Estimate) -> Estimate:
        est.confidence = float(min(1.0, max(0.0, est.confidence)))
        if est.detected and est.confidence < self.cfg.min_confidence:
            est.detected = False
            est.reason = est.reason or Reason.LOW_CONFIDENCE
        if not est.detected:
            est.heading_rad = est.offset_m = None
        return est
