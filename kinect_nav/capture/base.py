"""The capture interface every backend implements.

A :class:`CaptureSource` is a context manager.  ``read(timeout_s)`` returns the
NEWEST frame available: a frame that arrived while the consumer was busy and
was overtaken by a newer one is dropped and counted in ``stats().dropped``, as
a live camera does.  Frames are :class:`kinect_nav.recordings.Frame` with
``arrival = time.monotonic()`` taken when the frame reached the process.

Errors (all :class:`kinect_nav.errors.CaptureError`):

* :class:`~kinect_nav.errors.CaptureTimeout`: nothing arrived within ``timeout_s``;
* :class:`~kinect_nav.errors.DeviceLost`: the device went away; ``close()`` and
  ``open()`` again (the daemon's back-off loop) to reopen it;
* :class:`~kinect_nav.errors.EndOfStream`: a finite recording ended (not looping);
* :class:`~kinect_nav.errors.BackendUnavailable`: the library or device is missing
  (raised by ``open()``), with the Debian package to install.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Optional

from kinect_nav.errors import CaptureError, CaptureTimeout, DeviceLost, EndOfStream
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame

if TYPE_CHECKING:
    from kinect_nav.config import Config

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CaptureStats:
    """A snapshot of a source's counters (cumulative over reopens)."""

    delivered: int = 0   # frames returned by read() (bad ones included)
    dropped: int = 0     # frames overtaken by a newer one before the consumer read them
    bad: int = 0         # delivered frames with .ok False
    reopens: int = 0     # successful open() calls after the first
    loops: int = 0       # files backend: completed passes over the recording
    depthless: int = 0   # delivered colour frames with no depth partner

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class _Counters:
    """Mutable counters behind a lock; ``snapshot()`` gives a :class:`CaptureStats`."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.delivered = self.dropped = self.bad = self.reopens = self.loops = self.depthless = 0

    def snapshot(self) -> CaptureStats:
        with self.lock:
            return CaptureStats(self.delivered, self.dropped, self.bad, self.reopens, self.loops, self.depthless)

    def count_delivered(self, frame: Frame) -> None:
        with self.lock:
            self.delivered += 1
            if not frame.ok:
                self.bad += 1
            elif frame.depth is None:
                self.depthless += 1


class CaptureSource:
    """Base class: a source of RGB-D frames (see the module docstring)."""

    backend = ""

    def __init__(self) -> None:
        self._counters = _Counters()
        self._opened_once = False
        self._is_open = False

    # ----------------------------------------------------------------- interface
    @classmethod
    def from_config(cls, config: "Config", keep_all: bool = False) -> "CaptureSource":
        """The source the configuration describes, not yet opened (the one constructor
        :func:`kinect_nav.capture.open_capture` calls).  ``keep_all``: queue every frame
        instead of keeping only the newest.  Raises :class:`~kinect_nav.errors.ConfigError`
        for a setting the backend cannot use."""
        raise NotImplementedError  # pragma: no cover - abstract

    @property
    def calibration(self) -> Calibration:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def nominal_period_s(self) -> Optional[float]:
        """The frame period the source declares before any frame is read (a recording's
        timestamps), or None where it does not know it (a camera: the daemon assumes the
        Kinect's 30 fps until it has measured the period).  Never raises."""
        return None

    def open(self) -> None:
        if self._is_open:
            return
        self._open()
        self._is_open = True
        if self._opened_once:
            with self._counters.lock:
                self._counters.reopens += 1
        self._opened_once = True

    def read(self, timeout_s: float) -> Frame:
        if not self._is_open:
            raise CaptureError(f"{self.backend} capture: read() before open()")
        frame = self._read(max(0.0, float(timeout_s)))
        self._counters.count_delivered(frame)
        return frame

    def close(self) -> None:
        if not self._is_open:
            return
        self._is_open = False
        self._close()

    def stats(self) -> CaptureStats:
        return self._counters.snapshot()

    @property
    def is_open(self) -> bool:
        return self._is_open

    def __enter__(self) -> "CaptureSource":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __iter__(self):
        """Frames until the end of the stream (a convenience for tools, not the daemon)."""
        while True:
            try:
                yield self.read(timeout_s=5.0)
            except EndOfStream:
                return

    # ----------------------------------------------------------------- for subclasses
    def _open(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _read(self, timeout_s: float) -> Frame:  # pragma: no cover - abstract
        raise NotImplementedError

    def _close(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _count_dropped(self, n: int = 1) -> None:
        with self._counters.lock:
            self._counters.dropped += n


class LatestSlot:
    """A one-frame mailbox between a producer thread and the consumer.

    ``put`` replaces an undelivered frame (counted as dropped); with ``keep_all``
    it queues instead (up to ``max_queue``, beyond which the oldest is dropped),
    for consumers that must see every frame (``kinect-nav record``).
    ``finish(exc)`` marks the end: ``get`` raises ``exc`` once the slot is empty.
    ``who`` prefixes ``get``'s :class:`CaptureTimeout` message (``"freenect capture"``).
    """

    def __init__(self, on_drop, keep_all: bool = False, max_queue: int = 256, who: str = ""):
        self._cond = threading.Condition()
        self._items: list = []
        self._end: Optional[BaseException] = None
        self._on_drop = on_drop
        self.keep_all = keep_all
        self.max_queue = max_queue
        self.block_when_full = False  # keep_all: wait for room instead of dropping the oldest
        self._aborted = False
        self.who = who

    def has_room(self) -> bool:
        with self._cond:
            return len(self._items) < (self.max_queue if self.keep_all else 1) or not self.keep_all

    def abort(self) -> None:
        """Wake producers blocked in put (closing)."""
        with self._cond:
            self._aborted = True
            self._cond.notify_all()

    def put(self, item) -> None:
        with self._cond:
            limit = self.max_queue if self.keep_all else 1
            if self.keep_all and self.block_when_full:
                while len(self._items) >= limit and not self._aborted:
                    self._cond.wait(0.1)
            while len(self._items) >= limit:
                self._items.pop(0)
                self._on_drop(1)
            self._items.append(item)
            self._cond.notify_all()

    def finish(self, exc: BaseException) -> None:
        with self._cond:
            if self._end is None:
                self._end = exc
            self._cond.notify_all()

    def reset(self) -> None:
        with self._cond:
            self._items.clear()
            self._end = None
            self._aborted = False

    def pending(self) -> int:
        with self._cond:
            return len(self._items)

    def get(self, timeout_s: float, what: str = "frame"):
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not self._items:
                if self._end is not None:
                    raise self._end
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CaptureTimeout(f"{self.who + ': ' if self.who else ''}no {what} within {timeout_s:.3f} s")
                self._cond.wait(left)
            item = self._items.pop(0)
            self._cond.notify_all()
            return item

    def wait_for_space(self, stop: threading.Event, poll_s: float = 0.05) -> None:
        """Block while the queue is full (keep_all producers that may pause, e.g. files)."""
        with self._cond:
            while self.keep_all and len(self._items) >= self.max_queue and not stop.is_set():
                self._cond.wait(poll_s)


class DecodingSlot:
    """Raw captures in, decoded frames out, with the source's decoding thread between.

    The device's thread ``put``\\s raw captures (copied buffers) and never waits
    for decoding; the decoding thread takes the newest raw capture, ``decode``\\s
    it into a :class:`Frame` (disparity to metres, registration) and puts it in
    the frame mailbox; the consumer's ``get`` only takes the newest decoded frame.
    A capture overtaken before it was decoded, or a frame before it was read,
    is dropped and counted (``on_drop``), as with one :class:`LatestSlot`.  With
    ``keep_all`` both queue; the decoder then waits for room, and the raw queue
    drops its oldest beyond ``max_queue`` (or, with ``block_when_full``, makes
    ``put`` wait: fakenect playback just plays later).  ``finish(exc)`` ends the
    stream after what was put; ``get`` raises ``exc`` then.  A decoding failure
    (a bug) is logged and ends the stream with :class:`DeviceLost`, so the
    source can be reopened.
    """

    def __init__(self, decode: Callable[[object], Frame], on_drop, keep_all: bool = False,
                 max_queue: int = 90, who: str = ""):
        self._decode = decode
        self.raw = LatestSlot(on_drop, keep_all=keep_all, max_queue=max_queue, who=who)
        self.frames = LatestSlot(on_drop, keep_all=keep_all, max_queue=4, who=who)
        self.frames.block_when_full = keep_all
        self.who = who
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    @property
    def block_when_full(self) -> bool:
        return self.raw.block_when_full

    @block_when_full.setter
    def block_when_full(self, value: bool) -> None:
        self.raw.block_when_full = value

    def start(self) -> None:
        """Empty both mailboxes and start the decoding thread (on open)."""
        self.raw.reset()
        self.frames.reset()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"{self.who or 'capture'}-decode", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the decoding thread and wake whoever waits for room (on close)."""
        self._stop.set()
        self.raw.abort()
        self.frames.abort()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            if self._thread.is_alive():
                log.warning("%s: decoding thread did not stop within %.0f s", self.who, timeout_s)
            self._thread = None

    def put(self, raw) -> None:
        self.raw.put(raw)

    def has_room(self) -> bool:
        return self.raw.has_room()

    def finish(self, exc: BaseException) -> None:
        self.raw.finish(exc)

    def abort(self) -> None:
        """Wake a producer blocked in ``put`` (closing)."""
        self.raw.abort()

    def get(self, timeout_s: float) -> Frame:
        return self.frames.get(timeout_s)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                raw = self.raw.get(0.1)
            except CaptureTimeout:
                continue
            except CaptureError as end:  # the end the producer set with finish()
                self.frames.finish(end)
                return
            try:
                frame = self._decode(raw)
            except Exception as exc:  # a bug: end the stream (reopenable), never hang the consumer
                log.exception("%s: decoding failed", self.who)
                self.frames.finish(DeviceLost(f"{self.who}: decoding failed ({exc})"))
                return
            self.frames.put(frame)
