"""The safety policy: what the daemon sends the motor controller for each frame.

One command per processed frame (shared/specs/motor-link.md), chosen by
:meth:`SafetyPolicy.decide` from the detector's result:

=====================================================  ==============================
situation                                              command
=====================================================  ==============================
detected, confidence >= ``daemon.min_confidence``      DRIVE(heading, offset, speed limit, confidence, flags)
detected, confidence <  ``daemon.min_confidence``      STOP(4 low confidence)
not detected (or a bad frame), fewer than              STOP(4 low confidence)
``daemon.lost_after_frames`` in a row
not detected, ``daemon.lost_after_frames`` or more     STOP(1 corridor lost)
in a row
camera failing / being reopened (no frame)             STOP(2 sensor fault)  (see :mod:`.loop`)
the daemon exits on purpose                            STOP(3 shutdown)      (sent by ``MotorLink.close``)
=====================================================  ==============================

Why STOP(low confidence) during a short dropout rather than "keep driving on
the last estimate": the detector's temporal filter (``steering.hold_frames``)
already bridges short dropouts and reports them as detections when it does;
when it reports *not detected*, nobody knows where the corridor is, and the
safe command is to stop at once.  The reason code tells the controller (and
whoever reads its log) that this is a transient uncertainty, not yet a lost
corridor.

The speed limit falls linearly with confidence: ``speed_min_mm_s`` at
``min_confidence`` up to ``speed_max_mm_s`` at 1.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

from firmware_io.protocol import StopReason
from kinect_nav.daemon.contracts import FrameResult

@dataclass(frozen=True)
class DriveCommand:
    heading_rad: float
    offset_m: float
    speed_limit_mm_s: float
    confidence: float
    left_seen: bool
    right_seen: bool


@dataclass(frozen=True)
class StopCommand:
    reason: StopReason

    @property
    def name(self) -> str:
        """The reason's key in the daemon's counters and status line (``corridor_lost``)."""
        return StopReason(self.reason).key


Command = Union[DriveCommand, StopCommand]


def speed_limit(confidence: float, min_confidence: float, speed_min: float, speed_max: float) -> float:
    """The forward speed limit for ``confidence`` (linear from min to max, clamped)."""
    if min_confidence >= 1.0:
        return float(speed_max)
    frac = (confidence - min_confidence) / (1.0 - min_confidence)
    frac = min(1.0, max(0.0, frac))
    return float(speed_min) + (float(speed_max) - float(speed_min)) * frac


class SafetyPolicy:
    """Turns detector results into DRIVE/STOP commands (see the module docstring).

    Stateful only in the count of consecutive frames without a detection;
    :meth:`reset` clears it (after the camera was reopened).
    """

    def __init__(self, daemon_cfg) -> None:
        self.cfg = daemon_cfg
        self.frames_without_detection = 0

    def reconfigure(self, daemon_cfg) -> None:
        """Apply a new ``daemon`` section (SIGHUP); the dropout count is kept."""
        self.cfg = daemon_cfg

    def reset(self) -> None:
        self.frames_without_detection = 0

    def decide(self, result: Optional[FrameResult]) -> Command:
        """The command for one processed frame; ``result`` None means a bad frame."""
        cfg = self.cfg
        detected = result is not None and bool(result.detected)
        heading = result.heading_rad if detected else None
        offset = result.offset_m if detected else None
        if detected and (heading is None or offset is None
                         or not math.isfinite(heading) or not math.isfinite(offset)):
            detected = False  # a detection without usable numbers is no detection
        if not detected:
            self.frames_without_detection += 1
            if self.frames_without_detection >= cfg.lost_after_frames:
                return StopCommand(StopReason.CORRIDOR_LOST)
            return StopCommand(StopReason.LOW_CONFIDENCE)
        self.frames_without_detection = 0
        confidence = float(result.confidence or 0.0)
        if not math.isfinite(confidence):
            confidence = 0.0
        confidence = min(1.0, max(0.0, confidence))
        if confidence < cfg.min_confidence:
            return StopCommand(StopReason.LOW_CONFIDENCE)
        return DriveCommand(
            heading_rad=float(heading), offset_m=float(offset),
            speed_limit_mm_s=speed_limit(confidence, cfg.min_confidence, cfg.speed_min_mm_s, cfg.speed_max_mm_s),
            confidence=confidence,
            left_seen=bool(result.left_seen),
            right_seen=bool(result.right_seen),
        )
