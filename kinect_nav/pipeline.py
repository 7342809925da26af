"""The shared per-frame API: one RGB-D frame in, one steering estimate out.

Both ``kinect-nav replay`` and the navigation daemon call :class:`Pipeline`,
so the daemon's DRIVE commands are exactly what replay reports for the same
frames and configuration.

>>> pipe = Pipeline(config, recording.calibration)
>>> for frame in recording:
...     result = pipe.process(frame)          # never raises on a bad frame
...     print(result.to_json())

:meth:`Pipeline.process` runs the corridor edge detector
(:mod:`kinect_nav.detect`) and the steering estimate with its temporal filter
(:mod:`kinect_nav.steering`).  A bad frame (``frame.ok`` false, no depth, wrong
shape or dtype) gives ``detected False``, ``confidence 0`` and ``error`` set; it
does not reset the temporal filter (a short dropout is bridged).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from kinect_nav.config import Config
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Result:
    """The outcome of one frame (see shared/specs/replay-output.md for the JSON keys)."""

    index: int
    timestamp: float
    detected: bool
    heading_rad: Optional[float]
    offset_m: Optional[float]
    confidence: float
    left_seen: bool
    right_seen: bool
    ms: float
    edges: Optional[np.ndarray] = None          # uint8 (H, W): 0 background, 1 left edge, 2 right edge
    stage_ms: dict = field(default_factory=dict)
    debug: Optional[dict] = None                # intermediate maps when process(debug=True)
    error: Optional[str] = None
    extras: dict = field(default_factory=dict)  # diagnostic values (width_m, held, ...), JSON-safe

    def to_json(self) -> dict:
        """The replay-output.md keys, then the extras (left_seen, right_seen, error when bad)."""
        out = {
            "frame": int(self.index),
            "timestamp": float(self.timestamp),
            "detected": bool(self.detected),
            "heading_rad": None if self.heading_rad is None else float(self.heading_rad),
            "offset_m": None if self.offset_m is None else float(self.offset_m),
            "confidence": float(self.confidence),
            "ms": round(float(self.ms), 3),
            "left_seen": bool(self.left_seen),
            "right_seen": bool(self.right_seen),
        }
        if self.error is not None:
            out["error"] = str(self.error)
        for k, v in self.extras.items():
            if k not in out:
                out[k] = v
        return out


def _frame_problem(frame: Frame, calib: Calibration) -> Optional[str]:
    if frame is None:
        return "no frame"
    if not frame.ok:
        return str(frame.error)
    color, depth = frame.color, frame.depth
    if color is None:
        return "no colour image"
    if depth is None:
        return "no depth image paired with this colour frame"
    if not isinstance(color, np.ndarray) or color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        return f"colour image must be HxWx3 uint8, got {getattr(color, 'shape', None)} {getattr(color, 'dtype', None)}"
    if not isinstance(depth, np.ndarray) or depth.shape != color.shape[:2]:
        return f"depth shape {getattr(depth, 'shape', None)} does not match colour {color.shape[:2]}"
    if color.shape[0] < 16 or color.shape[1] < 16:
        return f"image too small: {color.shape[1]}x{color.shape[0]}"
    return None


class Pipeline:
    """Corridor edge detection plus steering estimate, frame by frame."""

    def __init__(self, config: Config, calibration: Calibration):
        from kinect_nav.detect import Detector
        from kinect_nav.steering import Steering

        self.config = config
        self.calibration = calibration
        self.detector = Detector(config.detect, calibration,
                                 (config.steering.corridor_width_min_m, config.steering.corridor_width_max_m))
        self.steering = Steering(config.steering, calibration)

    def reset(self) -> None:
        """Forget the temporal filter state (start of a new sequence)."""
        self.steering.reset()

    def warm_up(self) -> float:
        """Process two made-up frames of this calibration (a flat floor with a path on it, and the
        same floor without one) and forget them; returns the seconds it took.

        The per-calibration tables (floor heights per pixel, the palette's look-ups) are built on the
        first frame that needs them (the palette's tables alone took 34 ms of a 60 ms first frame,
        against 10 ms for the frames after it), and OpenCV and numpy pay a first-call cost in each
        function they run.  The path frame runs every stage; the open floor has no clear corridor,
        so the verification also runs the proposal sources it tries only then (the floor segments,
        the floor-material boundaries: 11 ms of a first real frame's 25 ms verification when only
        the path frame had run).  The daemon calls this when the camera comes up, so its first
        DRIVE is as fresh as the rest; replay calls it before its first frame, so each frame's
        ``ms`` is that frame's own work.  The tables are pure functions of the calibration and
        the steering's track is reset: the results of real frames do not change."""
        t0 = time.perf_counter()
        for path in (True, False):
            rgb, depth = _warm_up_frame(self.calibration, with_path=path)
            self.process(Frame(index=0, timestamp=0.0, color=rgb, depth=depth))
        self.reset()
        return time.perf_counter() - t0

    def process(self, frame: Frame, debug: bool = False) -> Result:
        t0 = time.perf_counter()
        index = int(getattr(frame, "index", -1) or 0) if frame is not None else -1
        ts = getattr(frame, "timestamp", 0.0) if frame is not None else 0.0
        try:
            ts = float(ts)
            if not math.isfinite(ts):
                ts = 0.0
        except (TypeError, ValueError):
            ts = 0.0
        problem = _frame_problem(frame, self.calibration)
        if problem is not None:
            self.steering.skip()
            return Result(index, ts, False, None, None, 0.0, False, False,
                          (time.perf_counter() - t0) * 1e3, None, {}, None, problem)
        try:
            color = frame.color
            depth = frame.depth
            if depth.dtype != np.float32:
                depth = depth.astype(np.float32)
            # the corridor width the steering remembers: where no pair verifies, the detector looks
            # for the other edge of a clear one there
            det = self.detector.detect(color, depth, debug=debug, width_hint=self.steering.remembered_width)
            t1 = time.perf_counter()
            est = self.steering.update(det, timestamp=ts)
            extras = est.extras()
            if det.blocked is not None:
                extras["blocked"] = round(float(det.blocked), 3)
            if det.obstacle_m is not None:
                extras["obstacle_m"] = round(float(det.obstacle_m), 2)
            if det.mount_drift is not None:
                extras["score"] = round(float(det.score), 3)
                extras["mount_drift"] = [round(float(det.mount_drift[0]), 2), round(float(det.mount_drift[1]), 2),
                                         round(float(det.mount_drift[2]), 3)]
            if det.colour_gains is not None:
                extras["colour_gains"] = [round(x, 3) for x in det.colour_gains]
            stage_ms = dict(det.stage_ms)
            stage_ms["steering"] = (time.perf_counter() - t1) * 1e3
            dbg = None
            if debug:
                dbg = dict(det.debug or {})
                dbg["estimate"] = est
                dbg["pair"] = (det.left.line, det.right.line, det.score)
                dbg["pair_terms"] = det.pair_terms
            return Result(
                index, ts, est.detected,
                est.heading_rad if est.detected else None,
                est.offset_m if est.detected else None,
                float(est.confidence), det.left_seen, det.right_seen,
                (time.perf_counter() - t0) * 1e3, det.edges, stage_ms, dbg, None, extras,
            )
        except Exception as exc:  # a bug or a truly odd frame must not stop the robot's loop
            log.exception("frame %s: detector failed", index)
            self.steering.skip()
            return Result(index, ts, False, None, None, 0.0, False, False,
                          (time.perf_counter() - t0) * 1e3, None, {}, None,
                          f"detector failed: {type(exc).__name__}: {exc}")


def _warm_up_frame(calibration: Calibration, with_path: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(rgb, depth) of a flat floor seen from the calibrated mount, a 0.9 m path of one colour
    between two of another (``with_path`` False: the path's colour everywhere): cheap to make (a
    few float32 operations on the per-calibration factors the detector builds anyway).  The
    detector finds the path, so every stage runs on it; on the open floor it finds no clear
    corridor, so the verification also tries the proposal sources it keeps for that."""
    from kinect_nav.detect.candidates import height_factor

    intr, mount = calibration.color, calibration.mount
    Fz = height_factor(intr, mount)                                # Z = Fz * depth (cached per calibration)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.float32(-mount.height_m) / Fz
    floor = np.isfinite(depth) & (depth > 0) & (depth < 8.0)
    depth[~floor] = 0.0
    # the path: within 0.45 m of the optical axis' column at each row's floor distance (lateral
    # X = (u - cx) / fx * depth for a camera without roll: near enough for a warm-up)
    u = np.arange(intr.width, dtype=np.float32)[None, :]
    path = floor & (np.abs((u - np.float32(intr.cx)) / np.float32(intr.fx) * depth) <= np.float32(0.45)) \
        if with_path else floor
    rgb = np.empty(depth.shape + (3,), np.uint8)
    rgb[...] = (60, 110, 45)                                       # the rows' green
    rgb[path] = (150, 130, 110)                                    # the path
    rgb[~floor] = (200, 210, 220)                                  # above the horizon
    return rgb, depth
