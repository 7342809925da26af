"""What the daemon needs of its collaborators, as ``typing.Protocol`` classes.

The real pieces are :class:`kinect_nav.capture.CaptureSource` (any backend),
:class:`kinect_nav.pipeline.Pipeline` and :class:`firmware_io.link.MotorLink`;
the daemon's factories build them from the configuration.  Anything with
these methods and attributes can stand in (the unit tests' scripted ones).
"""

from __future__ import annotations

from typing import Optional, Protocol

from firmware_io.link import LinkStats
from firmware_io.session import LinkCounters
from kinect_nav.capture.base import CaptureStats
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame


class FrameSource(Protocol):
    """A camera: :class:`kinect_nav.capture.base.CaptureSource`.  Its ``nominal_period_s`` (the
    frame period it declares before any frame, or None) is optional: the supervisor reads it with
    a default, so a source without it is taken as the Kinect's 30 fps until the period is measured."""

    @property
    def calibration(self) -> Calibration: ...

    def open(self) -> None: ...

    def read(self, timeout_s: float) -> Frame: ...

    def close(self) -> None: ...

    def stats(self) -> CaptureStats: ...


class FrameResult(Protocol):
    """What the policy reads of one processed frame (:class:`kinect_nav.pipeline.Result`)."""

    @property
    def detected(self) -> bool: ...

    @property
    def heading_rad(self) -> Optional[float]: ...

    @property
    def offset_m(self) -> Optional[float]: ...

    @property
    def confidence(self) -> float: ...

    @property
    def left_seen(self) -> bool: ...

    @property
    def right_seen(self) -> bool: ...


class ProcessedFrame(FrameResult, Protocol):
    """A pipeline's result: a :class:`FrameResult` with the frame's problem, if any."""

    @property
    def error(self) -> Optional[str]: ...

    @property
    def extras(self) -> dict: ...


class FramePipeline(Protocol):
    """The detector plus steering: :class:`kinect_nav.pipeline.Pipeline`."""

    def process(self, frame: Frame) -> ProcessedFrame: ...

    def reset(self) -> None: ...

    def warm_up(self) -> float:
        """Build what the first frame would build (per-calibration tables); the seconds it took."""
        ...


class Link(Protocol):
    """The motor link: :class:`firmware_io.link.MotorLink`."""

    @property
    def connected(self) -> bool: ...

    def start(self, require_port: bool = True) -> "Link": ...

    def drive(self, heading_rad: float, offset_m: float, speed_limit_mm_s: float, confidence: float,
              left_seen: bool = True, right_seen: bool = True) -> None: ...

    def stop(self, reason: int) -> None: ...

    def counters(self) -> LinkCounters: ...

    def stats(self) -> LinkStats: ...

    def close(self, send_stop: bool = True) -> None: ...
