"""The ``freenect`` backend's source: a Kinect v1 (or a fakenect playback) as a :class:`CaptureSource`.

RGB and 11-bit depth at MEDIUM (640x480, 30 fps) through libfreenect's callback
API (:mod:`~kinect_nav.capture.freenect.bindings`), with
``freenect_process_events_timeout`` in a thread.  Each callback copies its
buffer at once (libfreenect reuses it).

Under fakenect (:mod:`~kinect_nav.capture.freenect.fakenect`), which supports
only these two modes (asking for another aborts the process), replays the
recorded timing, and ends with ``freenect_process_events`` < 0 (0.5.3 does not
loop): that is :class:`EndOfStream` under fakenect and :class:`DeviceLost`
with a real device.

Pairing is :mod:`kinect_nav.capture.pairing`'s rule (a colour image with the
depth image nearest in time within 20 ms, ties to the earlier), so that a
fakenect recording played through here gives exactly the frames the ``files``
backend reads from it:

* under fakenect (:class:`PlaybackPairer`), the pairs are computed up front
  with :func:`~kinect_nav.capture.pairing.pair_times` from the recorded TIMEs
  in INDEX.txt (the k-th colour callback is the k-th ``r-`` line) and a colour
  frame whose partner plays later waits for it: exact and independent of the
  machine's load;
* with a real Kinect (:class:`ArrivalPairer`), by arrival time with
  :class:`~kinect_nav.capture.pairing.StreamPairer`: a colour frame is held
  until a nearer depth can no longer come, at most ``min(20 ms, age of the
  newest depth)``; depth delivered just after colour releases it at once.

Timestamps: libfreenect's callbacks get only the sensor's 32-bit stamp, not
fakenect's TIME.  With a real Kinect, ``Frame.timestamp`` is the wall clock
(``time.time()``) when the colour image reached the process, as
``fakenect-record`` would write it.  Under fakenect, which plays every line of
INDEX.txt in file order, the k-th colour callback is the k-th ``r-`` line, so
``Frame.timestamp`` is that file's recorded TIME (and ``depth_timestamp`` that
of the depth file): a recording played and re-recorded keeps its timestamps.
``arrival`` is always ``time.monotonic()`` at the callback.  ``Frame.index``
counts colour images since open (a dropped frame leaves a gap); under fakenect
it is the colour frame's index in the recording.  The 32-bit sensor stamp is in
``Frame.source`` (``"freenect:<stamp>"``).

Depth is converted with libfreenect's disparity formula and registered to the
colour image with :func:`kinect_nav.geometry.register_depth` and the
calibration in the source's decoding thread
(:class:`~kinect_nav.capture.base.DecodingSlot`), which takes the newest pair
the event thread released: the libusb thread never waits for decoding, and
``read()`` only takes the newest decoded frame, so the consumer never decodes.
"""

from __future__ import annotations

import ctypes
import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from kinect_nav.capture import live_calibration
from kinect_nav.capture.base import CaptureSource, DecodingSlot
from kinect_nav.capture.freenect import fakenect
from kinect_nav.capture.freenect.bindings import (
    CALLBACK,
    FREENECT_DEPTH_11BIT,
    FREENECT_DEVICE_CAMERA,
    FREENECT_DEVICE_MOTOR,
    FREENECT_LOG_WARNING,
    FREENECT_RESOLUTION_MEDIUM,
    FREENECT_VIDEO_RGB,
    HEIGHT,
    LIBUSB_ERROR_INTERRUPTED,
    UDEV_HINT,
    WIDTH,
    Timeval,
    is_fakenect,
    load_library,
)
from kinect_nav.capture.pairing import PAIR_TOLERANCE_S, StreamPairer, pair_times
from kinect_nav.config import Config
from kinect_nav.errors import BackendUnavailable, ConfigError, DeviceLost, EndOfStream
from kinect_nav.geometry import raw_to_metres, register_depth
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame
from kinect_nav.recordings.reader import COUNTS_PER_G, GRAVITY

log = logging.getLogger(__name__)

#: longest libusb event round of the event thread (it checks for close() between rounds)
EVENT_ROUND_S = 0.1


@dataclass(frozen=True)
class DepthImage:
    """A depth callback's copy: arrival (monotonic), its timestamp (wall clock or recorded TIME), raw disparity."""

    t_mono: float
    t_wall: float
    raw: np.ndarray


@dataclass
class ColourImage:
    """A colour callback's copy; ``depth`` is set by the pairer when it releases the image."""

    t_mono: float
    t_wall: float
    index: int
    stamp: int
    rgb: np.ndarray
    accel: Optional[tuple[float, float, float]] = None
    depth: Optional[DepthImage] = None


class ArrivalPairer:
    """:class:`~kinect_nav.capture.pairing.StreamPairer` on arrival (monotonic) times, emitting
    each released colour image with its partner set.

    Called by the event thread only: ``colour()``/``depth()`` from the callbacks,
    ``flush_due()`` between event rounds (which releases a due colour image only
    when ``has_room()`` says the queue can take it), ``flush()`` at the end.
    """

    def __init__(self, emit: Callable[[ColourImage], None], tolerance_s: float = PAIR_TOLERANCE_S,
                 has_room: Optional[Callable[[], bool]] = None):
        self.emit = emit
        self.has_room = has_room or (lambda: True)
        self._rule: StreamPairer[ColourImage, DepthImage] = StreamPairer(tolerance_s, keep=1)

    def _emit(self, done) -> None:
        for p in done:
            p.colour.depth = p.depth
            self.emit(p.colour)

    def deadline(self) -> Optional[float]:
        """Monotonic time after which the waiting colour image can be released."""
        return self._rule.deadline()

    def colour(self, c: ColourImage) -> None:
        self._emit(self._rule.colour(c.t_mono, c))

    def depth(self, d: DepthImage) -> None:
        self._emit(self._rule.depth(d.t_mono, d))

    def flush_due(self, now: float) -> None:
        if self.has_room():
            self._emit(self._rule.release_due(now))

    def flush(self) -> None:
        self._emit(self._rule.flush())

    def reset(self) -> None:
        self._rule.reset()


class PlaybackPairer:
    """Pairing under fakenect, exactly as the recording readers pair the same files.

    fakenect plays INDEX.txt line by line, so the k-th colour callback is the k-th
    ``r-`` line and the j-th depth callback the j-th ``d-`` line.  The pairs are
    computed up front from the recorded TIMEs with
    :func:`~kinect_nav.capture.pairing.pair_times` (the readers' rule); a colour
    image whose partner plays later waits for it.  Deterministic, whatever the
    machine's load.  Same methods as :class:`ArrivalPairer`.
    """

    def __init__(self, emit: Callable[[ColourImage], None], rgb_times: list[float], depth_times: list[float],
                 tolerance_s: float = PAIR_TOLERANCE_S):
        self.lock = threading.Lock()
        self.emit = emit
        self.partner: list[Optional[int]] = pair_times(rgb_times, depth_times, tolerance_s)
        self._depths: dict[int, DepthImage] = {}
        self._depth_count = 0
        self._waiting: list[ColourImage] = []

    def _ready(self) -> list[ColourImage]:
        out = []
        while self._waiting:
            c = self._waiting[0]
            j = self.partner[c.index] if c.index < len(self.partner) else None
            if j is not None and j >= self._depth_count:
                break  # its depth has not played yet
            c.depth = self._depths.get(j) if j is not None else None
            out.append(self._waiting.pop(0))
        # keep only depths a later colour image can still ask for
        need = [self.partner[c.index] for c in self._waiting if c.index < len(self.partner)]
        low = min([j for j in need if j is not None] + [self._depth_count - 4])
        for j in [j for j in self._depths if j < low]:
            del self._depths[j]
        return out

    def colour(self, c: ColourImage) -> None:
        with self.lock:
            self._waiting.append(c)
            out = self._ready()
        for x in out:
            self.emit(x)

    def depth(self, d: DepthImage) -> None:
        with self.lock:
            self._depths[self._depth_count] = d
            self._depth_count += 1
            out = self._ready()
        for x in out:
            self.emit(x)

    def deadline(self) -> Optional[float]:
        return None

    def flush_due(self, now: float) -> None:
        pass

    def flush(self) -> None:
        with self.lock:
            out, self._waiting = self._waiting, []
        for c in out:  # the partner never played (playback ended or was stopped)
            c.depth = None
            self.emit(c)

    def reset(self) -> None:
        with self.lock:
            self._waiting = []
            self._depths = {}
            self._depth_count = 0


class FreenectSource(CaptureSource):
    """A Kinect v1 through libfreenect, or the recording fakenect plays (see the module docstring).

    ``calibration`` registers depth to colour; ``device`` is the device index
    (empty: 0).
    """

    backend = "freenect"

    def __init__(self, calibration: Calibration, device: str = "", keep_all: bool = False):
        super().__init__()
        self._calibration = calibration
        try:
            self.device_index = int(device) if str(device).strip() else 0
        except ValueError as exc:
            raise BackendUnavailable(f"freenect capture: capture.device must be a device index, got {device!r}") \
                from exc
        self.keep_all = keep_all
        self._slot = DecodingSlot(self._to_frame, self._count_dropped, keep_all=keep_all, max_queue=90,
                                  who="freenect capture")
        self._pairer: ArrivalPairer | PlaybackPairer = ArrivalPairer(self._slot.put, has_room=self._slot.has_room)
        self._lib: Optional[ctypes.CDLL] = None
        self._ctx = ctypes.c_void_p()
        self._dev = ctypes.c_void_p()
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._callbacks: tuple = ()
        self._colour_count = 0
        self._depth_count = 0
        self._played: Optional[tuple[list[float], list[float]]] = None
        self._playback: Optional[Path] = None  # the recording fakenect plays
        self._fakenect = False
        self._accel_ok = True
        self._last_accel_poll = 0.0
        self._accel: Optional[tuple[float, float, float]] = None

    @classmethod
    def from_config(cls, config: Config, keep_all: bool = False) -> "FreenectSource":
        """``capture.device`` and the live calibration; under fakenect with ``capture.calibration``
        empty, the played recording's own ``calibration.yaml`` (as the files backend reads it)."""
        device = config.capture.device.strip()
        if device and not device.isdigit():
            raise ConfigError("<config>", "capture.device", f"the freenect backend takes a device index "
                                                            f"(0, 1, ...), got {device!r}")
        calib = live_calibration(config)
        if not config.capture.calibration:
            calib = fakenect.playback_calibration(calib)
        return cls(calib, device=device, keep_all=keep_all)

    @property
    def calibration(self) -> Calibration:
        return self._calibration

    # ----------------------------------------------------------------- open / close
    def _open(self) -> None:
        lib = load_library()
        self._lib = lib
        self._fakenect = is_fakenect(lib)
        # keep_all over fakenect: a full queue holds the playback back instead of dropping
        # (fakenect just plays later); with a real Kinect the USB thread must never wait
        self._slot.block_when_full = self.keep_all and self._fakenect
        # fakenect's freenect_init would exit() the process without a recording to play
        self._playback = fakenect.playback_recording() if self._fakenect else None
        self._ctx = ctypes.c_void_p()
        self._dev = ctypes.c_void_p()
        if lib.freenect_init(ctypes.byref(self._ctx), None) < 0:
            raise BackendUnavailable(f"freenect capture: freenect_init failed (libusb); {UDEV_HINT}")
        try:
            lib.freenect_set_log_level(self._ctx, FREENECT_LOG_WARNING)
            n = lib.freenect_num_devices(self._ctx)
            if n <= 0:
                raise BackendUnavailable(f"freenect capture: no Kinect found; {UDEV_HINT}")
            if self.device_index >= n:
                raise BackendUnavailable(f"freenect capture: device {self.device_index} requested, {n} found")
            self._open_device(lib)
            video = lib.freenect_find_video_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_VIDEO_RGB)
            depth = lib.freenect_find_depth_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_DEPTH_11BIT)
            for name, m, nbytes in (("video", video, WIDTH * HEIGHT * 3), ("depth", depth, WIDTH * HEIGHT * 2)):
                if not m.is_valid or (m.width, m.height, m.bytes) != (WIDTH, HEIGHT, nbytes):
                    raise BackendUnavailable(f"freenect capture: no 640x480 {name} mode "
                                             f"(got {m.width}x{m.height}, {m.bytes} bytes, valid={m.is_valid})")
            if lib.freenect_set_video_mode(self._dev, video) < 0 or lib.freenect_set_depth_mode(self._dev, depth) < 0:
                raise BackendUnavailable("freenect capture: the device refused RGB/11-bit modes")
            self._video_bytes, self._depth_bytes = video.bytes, depth.bytes
            self._callbacks = (CALLBACK(self._on_video), CALLBACK(self._on_depth))
            lib.freenect_set_video_callback(self._dev, self._callbacks[0])
            lib.freenect_set_depth_callback(self._dev, self._callbacks[1])
            self._pairer.reset()
            self._colour_count = 0
            self._depth_count = 0
            if self._playback is not None:
                self._played = fakenect.played_times(self._playback)
                fakenect.check_playable(self._playback)
                self._pairer = PlaybackPairer(self._slot.put, *self._played)
            else:
                self._played = None
                self._pairer = ArrivalPairer(self._slot.put, has_room=self._slot.has_room)
            self._accel = None
            if lib.freenect_start_depth(self._dev) < 0 or lib.freenect_start_video(self._dev) < 0:
                raise BackendUnavailable(f"freenect capture: cannot start the streams; {UDEV_HINT}")
        except BaseException:
            self._teardown()
            raise
        self._stop.clear()
        self._slot.start()
        self._thread = threading.Thread(target=self._events, name="capture-freenect", daemon=True)
        self._thread.start()
        log.info("freenect capture: device %d open%s", self.device_index,
                 f" (fakenect playback of {self._playback})" if self._fakenect else "")

    def _open_device(self, lib: ctypes.CDLL) -> None:
        # camera + motor (the accelerometer); a Kinect whose motor does not open
        # (model 1473, or the motor claimed by pyusb) is retried camera-only
        for subdevices in (FREENECT_DEVICE_CAMERA | FREENECT_DEVICE_MOTOR, FREENECT_DEVICE_CAMERA):
            lib.freenect_select_subdevices(self._ctx, subdevices)
            if lib.freenect_open_device(self._ctx, ctypes.byref(self._dev), self.device_index) >= 0:
                self._accel_ok = bool(subdevices & FREENECT_DEVICE_MOTOR)
                return
        raise BackendUnavailable(f"freenect capture: cannot open Kinect {self.device_index}; {UDEV_HINT}")

    def _close(self) -> None:
        self._stop.set()
        self._slot.abort()  # wake an event thread waiting for room
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            if self._thread.is_alive():
                log.warning("freenect capture: event thread did not stop within 5 s")
            self._thread = None
        self._slot.stop()
        self._teardown()

    def _teardown(self) -> None:
        lib = self._lib
        if lib is None:
            return
        if self._dev:
            lib.freenect_stop_depth(self._dev)
            lib.freenect_stop_video(self._dev)
            lib.freenect_close_device(self._dev)
            self._dev = ctypes.c_void_p()
        if self._ctx:
            lib.freenect_shutdown(self._ctx)
            self._ctx = ctypes.c_void_p()

    # ----------------------------------------------------------------- event thread
    def _events(self) -> None:
        """Process libusb events (at most 100 ms per round, less when a colour image waits
        for its pairing deadline, which this thread then releases itself)."""
        lib = self._lib
        end: BaseException
        while True:
            if self._stop.is_set():
                self._pairer.flush()
                return
            due = self._pairer.deadline()
            wait = EVENT_ROUND_S if due is None else min(EVENT_ROUND_S, max(0.0005, due - time.monotonic()))
            tv = Timeval(0, int(wait * 1e6))
            r = lib.freenect_process_events_timeout(self._ctx, ctypes.byref(tv))
            if r >= 0 or r == LIBUSB_ERROR_INTERRUPTED:
                self._pairer.flush_due(time.monotonic())
                self._poll_accel()
                continue
            if self._fakenect:
                end = EndOfStream(f"freenect capture: fakenect playback of {self._playback} "
                                  f"ended ({self._colour_count} colour frames)")
            else:
                end = DeviceLost(f"freenect capture: Kinect {self.device_index} lost "
                                 f"(freenect_process_events returned {r}); {UDEV_HINT}")
            break
        self._pairer.flush()
        log.info("%s", end)
        self._slot.finish(end)

    def _state_accel(self) -> Optional[tuple[float, float, float]]:
        st = self._lib.freenect_get_tilt_state(self._dev).contents
        x, y, z = st.accelerometer_x, st.accelerometer_y, st.accelerometer_z
        if x == 0 and y == 0 and z == 0:  # no sample yet
            return None
        k = GRAVITY / COUNTS_PER_G
        return (x * k, y * k, z * k)

    def _poll_accel(self) -> None:
        """Real Kinect: refresh the tilt state (a USB control transfer) at most every 0.1 s,
        from the event thread between event rounds (never inside a libusb callback)."""
        if self._fakenect or not self._accel_ok:
            return
        now = time.monotonic()
        if now - self._last_accel_poll < 0.1:
            return
        self._last_accel_poll = now
        if self._lib.freenect_update_tilt_state(self._dev) < 0:
            return
        self._accel = self._state_accel()

    def _read_accel(self) -> Optional[tuple[float, float, float]]:
        if self._fakenect:  # the state of the latest a- dump played (no USB involved)
            return self._state_accel()
        return self._accel

    def _on_video(self, dev, buf, stamp) -> None:
        t_mono, t_wall = time.monotonic(), time.time()
        if self._played is not None and self._colour_count < len(self._played[0]):
            t_wall = self._played[0][self._colour_count]  # fakenect: the recorded TIME of this r- file
        try:
            rgb = np.empty((HEIGHT, WIDTH, 3), np.uint8)
            ctypes.memmove(rgb.ctypes.data, buf, self._video_bytes)
            c = ColourImage(t_mono, t_wall, self._colour_count, int(stamp), rgb, self._read_accel())
            self._colour_count += 1
            self._pairer.colour(c)
        except Exception:  # never let an exception cross into C
            log.exception("freenect capture: video callback failed")

    def _on_depth(self, dev, buf, stamp) -> None:
        t_mono, t_wall = time.monotonic(), time.time()
        if self._played is not None and self._depth_count < len(self._played[1]):
            t_wall = self._played[1][self._depth_count]
        self._depth_count += 1
        try:
            raw = np.empty((HEIGHT, WIDTH), np.uint16)  # native order, as libfreenect delivers it
            ctypes.memmove(raw.ctypes.data, buf, self._depth_bytes)
            self._pairer.depth(DepthImage(t_mono, t_wall, raw))
        except Exception:
            log.exception("freenect capture: depth callback failed")

    # ----------------------------------------------------------------- consumer
    def _read(self, timeout_s: float) -> Frame:
        return self._slot.get(timeout_s)

    def _to_frame(self, c: ColourImage) -> Frame:
        """Disparity to metres, registered to colour: in the decoding thread (``DecodingSlot``)."""
        cal = self._calibration
        depth = None
        depth_t = None
        if c.depth is not None:
            depth = register_depth(raw_to_metres(c.depth.raw), cal.depth, cal.color, cal.depth_to_color)
            depth_t = c.depth.t_wall
        return Frame(index=c.index, timestamp=c.t_wall, color=c.rgb, depth=depth, accel=c.accel,
                     depth_timestamp=depth_t, source=f"freenect:{c.stamp}", arrival=c.t_mono)


