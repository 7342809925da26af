"""The camera supervisor: the capture thread of the daemon, and the hand-off to the detection thread.

:class:`CameraSupervisor` owns the capture source.  Its thread reads and
decodes frames (``source.read``) and hands each one to the detection thread
through a :class:`FrameHandoff`; the detection thread never waits on the
camera, only on the hand-off.

* **Newest frame wins** (``capture.realtime: true``, and every live camera):
  a frame the detection thread has not taken yet is replaced by a newer one
  and counted as dropped; frames are never queued.
* **Every frame** (``capture.realtime: false``, an unpaced replay): the
  capture thread waits until the detection thread has taken the previous
  frame, so nothing is dropped (the daemon's commands then match
  ``kinect-nav replay`` frame by frame).

What the camera does reaches the detection thread in order, in the same
hand-off: a :class:`~kinect_nav.recordings.frame.Frame`, :class:`CameraDown`
(a read or an open failed: send STOP(sensor fault)), :class:`CameraUp` (the
camera is open again, with its calibration), :class:`StreamEnded` (a
recording that does not loop ended).

Retry is decided by the error's type (``retryable``, :mod:`kinect_nav.errors`):
at the first open, an error that is not retryable (a recording that cannot be
read, a configuration mistake) is raised to the caller, the daemon refuses to
start; once the camera has worked, every capture error is retried, with the
wait doubling from ``capture.reopen_initial_s`` to ``capture.reopen_max_s``
(one :class:`firmware_io.backoff.Backoff`), back to the first wait after a
success.  An unexpected exception in the capture thread is its outer edge:
logged with its traceback, counted in ``crashes``, and handled as a camera
failure (the source is closed and reopened).
"""

from __future__ import annotations

import logging
import statistics
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Optional, Union

from firmware_io.backoff import Backoff
from kinect_nav.capture.base import CaptureStats
from kinect_nav.daemon.contracts import FrameSource
from kinect_nav.errors import CaptureError, EndOfStream, KinectNavError
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame

log = logging.getLogger(__name__)

#: longest sleep of the capture thread while the camera is down (it keeps its heartbeat)
IDLE_STEP_S = 0.1
#: samples kept to estimate the camera's frame period
PERIOD_WINDOW = 64


@dataclass(frozen=True)
class CameraDown:
    """The camera failed (``failure``: a read failed) or a reopen attempt failed."""

    error: BaseException
    failure: bool


@dataclass(frozen=True)
class CameraUp:
    """The camera is open (again); the pipeline is rebuilt if the calibration changed."""

    calibration: Calibration
    reopened: bool


@dataclass(frozen=True)
class StreamEnded:
    error: EndOfStream


Event = Union[Frame, CameraDown, CameraUp, StreamEnded]


class FrameHandoff:
    """Frames and camera events from the capture thread to the detection thread, in order.

    ``put_frame`` replaces a frame not yet taken (``dropped`` += 1), unless
    ``every_frame``: then it waits until the previous frame was taken.  Events
    are never dropped.
    """

    def __init__(self, every_frame: bool):
        self.every_frame = every_frame
        self._cond = threading.Condition()
        self._items: deque[Event] = deque()
        self._closed = False
        self.dropped = 0

    def _frame_pending(self) -> bool:
        return bool(self._items) and isinstance(self._items[-1], Frame)

    def put_frame(self, frame: Frame) -> None:
        with self._cond:
            if self.every_frame:
                while self._frame_pending() and not self._closed:
                    self._cond.wait(0.1)
            elif self._frame_pending():
                self._items.pop()
                self.dropped += 1
            self._items.append(frame)
            self._cond.notify_all()

    def put_event(self, event: Event) -> None:
        with self._cond:
            self._items.append(event)
            self._cond.notify_all()

    def get(self, timeout_s: float) -> Optional[Event]:
        """The next frame or event, or None after ``timeout_s``."""
        with self._cond:
            if not self._items:
                self._cond.wait(timeout_s)
            if not self._items:
                return None
            item = self._items.popleft()
            self._cond.notify_all()
            return item

    def close(self) -> None:
        """Wake a capture thread waiting for room (stopping)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def reopen(self) -> None:
        """Accept frames again after :meth:`close` (items still queued are kept)."""
        with self._cond:
            self._closed = False


class CameraSupervisor:
    """The capture source, its thread and its reopen schedule (see the module docstring)."""

    def __init__(self, config, factory: Callable[[object], FrameSource]):
        self.config = config
        self.factory = factory
        self.handoff = FrameHandoff(every_frame=not config.capture.realtime)
        self.source: Optional[FrameSource] = None
        self.is_up = False
        self.failures = 0        # reads that failed
        self.reopens = 0         # successful opens after a failure
        self.crashes = 0         # unexpected exceptions caught at the thread's outer edge
        self._backoff = Backoff(config.capture.reopen_initial_s, config.capture.reopen_max_s)
        self._delay: Optional[float] = None
        self._next_open = 0.0
        self._ever_up = False
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._heartbeat = time.monotonic()
        self._gaps: deque[float] = deque(maxlen=PERIOD_WINDOW)
        self._last_frame: Optional[tuple[int, float, float]] = None

    # ------------------------------------------------------------------ control (detection thread)
    def open_first(self) -> bool:
        """The first open, in the caller's thread: True if the camera is open.

        A non-retryable error (:class:`~kinect_nav.errors.RecordingError`,
        :class:`~kinect_nav.errors.ConfigError`) is raised; a retryable one is
        logged and retried by the capture thread once started.
        """
        try:
            self._open()
        except KinectNavError as exc:
            if not exc.retryable:
                raise
            self._open_failed(exc)
            return False
        return True

    def start(self) -> None:
        self._stop.clear()
        self.handoff.reopen()
        self._thread = threading.Thread(target=self._main, name="capture", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the capture thread (it finishes its read, at most ``capture.timeout_s``) and close the source."""
        self._stop.set()
        self.handoff.close()
        thread = self._thread
        if thread is not None:
            thread.join(self.config.capture.timeout_s + 2.0)
            if thread.is_alive():  # pragma: no cover - a driver stuck in a read
                log.error("the capture thread did not stop within %.1f s", self.config.capture.timeout_s + 2.0)
        self._thread = None
        self._close()

    def restart(self, config) -> None:
        """New capture settings (SIGHUP): a new source, opened by the capture thread at once."""
        self.stop()
        self.config = config
        dropped = self.handoff.dropped
        self.handoff = FrameHandoff(every_frame=not config.capture.realtime)
        self.handoff.dropped = dropped  # the count is since start
        self._backoff = Backoff(config.capture.reopen_initial_s, config.capture.reopen_max_s)
        self._delay = None
        self._next_open = 0.0
        self.source = None
        self.is_up = False
        self.start()

    def alive(self, now: float) -> bool:
        """The capture thread is making progress (not stuck in a driver call)."""
        return now - self._heartbeat < self.config.capture.timeout_s + 2.0

    def stats(self) -> Optional[CaptureStats]:
        return self.source.stats() if self.source is not None else None

    def frame_period_s(self) -> Optional[float]:
        """The camera's frame period: the median of the last frames' time per frame index, or,
        until five frames have come, the period the source declares (a recording's timestamps;
        None for a camera, which the loop takes as the Kinect's 30 fps)."""
        gaps = list(self._gaps)
        if len(gaps) >= 4:
            return statistics.median(gaps)
        source = self.source
        return getattr(source, "nominal_period_s", None) if source is not None else None

    # ------------------------------------------------------------------ capture thread
    def _main(self) -> None:
        while not self._stop.is_set():
            self._heartbeat = time.monotonic()
            try:
                if not self.is_up:
                    self._wait_and_reopen()
                    continue
                self._read_one()
            except EndOfStream as exc:
                log.info("end of the recording")
                self.handoff.put_event(StreamEnded(exc))
                return
            except Exception as exc:  # the outer edge of the capture thread: log, count, reopen
                self.crashes += 1
                log.exception("capture thread: unexpected %s; reopening the camera", type(exc).__name__)
                self._read_failed(exc)

    def _read_one(self) -> None:
        try:
            frame = self.source.read(self.config.capture.timeout_s)
        except EndOfStream:
            raise
        except CaptureError as exc:
            self._read_failed(exc)
            return
        self._heartbeat = time.monotonic()
        if not frame.arrival:
            frame.arrival = self._heartbeat
        self._note_period(frame)
        self.handoff.put_frame(frame)

    def _note_period(self, frame: Frame) -> None:
        """One sample of the camera's frame period: the time per frame index between the last two
        frames delivered (from their timestamps, so frames dropped in between do not stretch it;
        from their arrivals when the source gives no timestamps)."""
        last = self._last_frame
        self._last_frame = (frame.index, frame.timestamp, frame.arrival)
        if last is None or frame.index <= last[0]:  # the first frame, or a looping recording restarting
            return
        steps = frame.index - last[0]
        span = frame.timestamp - last[1] if frame.timestamp and last[1] else frame.arrival - last[2]
        if span > 0:
            self._gaps.append(span / steps)

    def _wait_and_reopen(self) -> None:
        left = self._next_open - time.monotonic()
        if left > 0:
            self._stop.wait(min(IDLE_STEP_S, left))
            return
        try:
            self._open()
        except (KinectNavError, OSError) as exc:  # once the camera has worked, every error is retried
            self._open_failed(exc)

    # ------------------------------------------------------------------ the source
    def _open(self) -> None:
        if self.source is None:
            self.source = self.factory(self.config)
        self.source.open()
        calibration = self.source.calibration
        reopened = self._ever_up
        if reopened:
            self.reopens += 1
            log.warning("camera reopened")
        self._ever_up = True
        self.is_up = True
        self._delay = None
        self._last_frame = None
        self.handoff.put_event(CameraUp(calibration, reopened))

    def _open_failed(self, exc: BaseException) -> None:
        self._close()
        self._delay = self._backoff.next(self._delay)
        self._next_open = time.monotonic() + self._delay
        log.warning("camera unavailable: %s; next attempt in %.1f s", exc, self._delay)
        self.handoff.put_event(CameraDown(exc, failure=False))

    def _read_failed(self, exc: BaseException) -> None:
        self.failures += 1
        wait = self._backoff.next(self._delay)
        log.warning("camera failing: %s: %s; STOP(sensor fault), reopening in %.1f s",
                    type(exc).__name__, exc, wait)
        self._close()
        self._delay = wait
        self._next_open = time.monotonic() + wait
        self.handoff.put_event(CameraDown(exc, failure=True))

    def _close(self) -> None:
        self.is_up = False
        source = self.source
        if source is None:
            return
        try:
            source.close()
        except (KinectNavError, OSError) as exc:  # closing a broken device must not end the loop
            log.debug("closing the capture source: %s", exc)


__all__ = ["CameraSupervisor", "FrameHandoff", "CameraDown", "CameraUp", "StreamEnded", "Event"]
