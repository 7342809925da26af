"""The ``files`` backend: a recording (TUM or fakenect layout) as a camera.

* ``realtime`` (``capture.realtime: true``): a producer thread releases each
  frame at its recorded time (relative to the first frame), as a camera would;
  ``read`` returns the newest released frame, so a slow consumer sees drops
  exactly as with a live sensor.  When the producer itself falls more than a
  frame behind schedule (decoding slower than the recording's rate), it skips
  frames instead of slowing down, and counts them as dropped.
* not realtime: every frame in order, as fast as the consumer reads, no drops
  (replay equivalence, tests).
* ``loop``: start again after the last frame.  Frame indices and timestamps stay
  those of the recording (they restart on every pass, as replay-output.md
  defines ``frame`` as the index in the recording); ``stats().loops`` counts the
  passes, and ``arrival`` (monotonic) keeps increasing.

Bad frames of the recording are delivered as ``Frame`` with ``.ok`` False.
"""

from __future__ import annotations

import logging
import statistics
import threading
import time
from pathlib import Path
from typing import Iterator, Optional

from kinect_nav.capture import config_mount
from kinect_nav.capture.base import CaptureSource, LatestSlot
from kinect_nav.config import Config
from kinect_nav.errors import ConfigError, EndOfStream, RecordingError, RecordingUnavailable
from kinect_nav.geometry import Mount
from kinect_nav.recordings import Recording, open_recording
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame

log = logging.getLogger(__name__)

#: frame interval assumed for a one-frame recording
DEFAULT_INTERVAL_S = 1.0 / 30.0


def _interval(times: list) -> float:
    """The frame interval of a recording from its timestamps: the median gap between them,
    DEFAULT_INTERVAL_S for a one-frame recording."""
    gaps = [b - a for a, b in zip(times, times[1:]) if b > a]
    return statistics.median(gaps) if gaps else DEFAULT_INTERVAL_S


class FilesSource(CaptureSource):
    backend = "files"

    def __init__(self, path: str | Path, mount: Optional[Mount] = None, realtime: bool = True,
                 loop: bool = False, keep_all: bool = False, bag=None):
        super().__init__()
        self.bag = bag  # ROS bag topic overrides (kinect_nav.recordings.BagOptions), None = automatic
        self.path = Path(path)
        self.mount = mount
        self.realtime = realtime
        self.loop = loop
        self.keep_all = keep_all
        self._rec: Optional[Recording] = None
        self._nominal: Optional[float] = None
        self._iter: Optional[Iterator[Frame]] = None
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._slot = LatestSlot(self._count_dropped, keep_all=keep_all, max_queue=64, who="files capture")

    @classmethod
    def from_config(cls, config: Config, keep_all: bool = False) -> "FilesSource":
        """``capture.path``, ``realtime`` and ``loop``; ``sensor.mount`` is the fallback mount; the
        ``capture.*_topic`` overrides for a ROS bag."""
        from kinect_nav.recordings import BagOptions

        c = config.capture
        if not c.path:
            raise ConfigError("<config>", "capture.path", "is empty: the files backend needs a recording directory")
        return cls(c.path, mount=config_mount(config), realtime=c.realtime, loop=c.loop, keep_all=keep_all,
                   bag=BagOptions.from_config(config))

    # ----------------------------------------------------------------- recording
    def _recording(self) -> Recording:
        if self._rec is None:
            try:
                self._rec = open_recording(self.path, mount=self.mount, bag=self.bag)
            except RecordingError as exc:
                raise RecordingUnavailable(f"files capture: {exc}") from exc
        return self._rec

    @property
    def calibration(self) -> Calibration:
        return self._recording().calibration

    @property
    def recording(self) -> Recording:
        return self._recording()

    def __len__(self) -> int:
        return len(self._recording())

    @property
    def nominal_period_s(self) -> Optional[float]:
        """The recording's frame interval: the median gap between its timestamps (the rate it is
        played at in real time), read once; None while the recording cannot be read (it never
        raises: the daemon asks for it while it sends a STOP)."""
        if self._nominal is None:
            try:
                self._nominal = _interval(self._recording().timestamps())
            except RecordingUnavailable:
                return None
        return self._nominal

    # ----------------------------------------------------------------- CaptureSource
    def _open(self) -> None:
        rec = self._recording()
        log.info("files capture: %s (%s layout, %d frames, realtime=%s, loop=%s)",
                 self.path, rec.layout, len(rec), self.realtime, self.loop)
        self._stop.clear()
        self._slot.reset()
        self._iter = None
        if self.realtime:
            self._thread = threading.Thread(target=self._produce, name="capture-files", daemon=True)
            self._thread.start()

    def _close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._iter = None

    def _read(self, timeout_s: float) -> Frame:
        if self.realtime:
            return self._slot.get(timeout_s)
        return self._next_in_order()

    # ----------------------------------------------------------------- not realtime
    def _next_in_order(self) -> Frame:
        rec = self._recording()
        for _ in range(2):
            if self._iter is None:
                self._iter = rec.frames()
            frame = next(self._iter, None)
            if frame is not None:
                frame.arrival = time.monotonic()
                return frame
            self._iter = None
            if not self.loop or len(rec) == 0:
                raise EndOfStream(f"files capture: end of {self.path} ({len(rec)} frames)")
            with self._counters.lock:
                self._counters.loops += 1
        raise EndOfStream(f"files capture: {self.path} yields no frames")  # pragma: no cover

    # ----------------------------------------------------------------- realtime producer
    def _produce(self) -> None:
        try:
            self._produce_loop()
        except Exception as exc:  # a bug or an unreadable directory: end the stream, never hang
            log.exception("files capture: producer failed")
            self._slot.finish(EndOfStream(f"files capture: reading {self.path} failed: {exc}"))

    def _produce_loop(self) -> None:
        rec = self._recording()
        times = rec.timestamps()
        n = len(times)
        if n == 0:
            self._slot.finish(EndOfStream(f"files capture: {self.path} has no frames"))
            return
        rel = [t - times[0] for t in times]
        interval = _interval(rel)
        period = rel[-1] + interval  # one pass, including the gap before the next first frame
        base = time.monotonic()
        passes = 0
        while not self._stop.is_set():
            gen: Optional[Iterator[Frame]] = None
            for i in range(n):
                if self._stop.is_set():
                    return
                due = base + passes * period + rel[i]
                next_due = base + passes * period + (rel[i + 1] if i + 1 < n else period)
                if time.monotonic() > next_due and not self.keep_all:
                    # the producer is more than a frame late: a camera would not wait
                    self._count_dropped(1)
                    gen = None
                    continue
                if gen is None:
                    gen = rec.frames(start=i)
                frame = next(gen, None)
                if frame is None:  # pragma: no cover - the reader yields one frame per index
                    break
                wait = due - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    return
                frame.arrival = time.monotonic()
                if self.keep_all:
                    self._slot.wait_for_space(self._stop)
                self._slot.put(frame)
            if not self.loop:
                self._slot.finish(EndOfStream(f"files capture: end of {self.path} ({n} frames)"))
                return
            passes += 1
            with self._counters.lock:
                self._counters.loops += 1
