"""The ``freenect`` backend: a Kinect v1 through libfreenect 0.5, via ctypes.

Uses libfreenect's callback API (the sync wrapper ``libfreenect_sync`` is not
used: over fakenect it fails to load, drops frames and hangs at the end):
``freenect_init``, ``freenect_open_device``, ``freenect_find_video_mode`` /
``freenect_find_depth_mode`` (which return ``struct freenect_frame_mode`` BY
VALUE, declared below exactly as in libfreenect.h 0.5), RGB and 11-bit depth at
MEDIUM (640x480, 30 fps), callbacks, ``freenect_process_events_timeout`` in a
thread.  Each callback copies its buffer at once (libfreenect reuses it).

The same code plays a fakenect recording: start the process with
``LD_LIBRARY_PATH=/usr/lib/<multiarch>/fakenect FAKENECT_PATH=<recording>``
(the dynamic loader reads LD_LIBRARY_PATH only at process start).  fakenect
supports only these two modes (asking for another aborts the process), replays
the recorded timing, and ends with ``freenect_process_events`` < 0 (0.5.3 does
not loop): that is :class:`EndOfStream` under fakenect and :class:`DeviceLost`
with a real device.

Pairing follows the recording readers' rule (a colour image with the depth
image nearest in time within 20 ms, ties to the earlier), so that a fakenect
recording played through here gives exactly the frames the ``files`` backend
reads from it:

* under fakenect (:class:`PlaybackPairer`), the pairs are computed from the
  recorded TIMEs in INDEX.txt (the k-th colour callback is the k-th ``r-``
  line) and a colour frame whose partner plays later waits for it: exact and
  independent of the machine's load;
* with a real Kinect (:class:`Pairer`), by arrival time: a colour frame is held
  until a nearer depth can no longer come, at most ``min(20 ms, age of the
  newest depth)``; depth delivered just before colour releases it at once.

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
calibration, in ``read()`` (only frames the consumer takes cost the work).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from kinect_nav.capture.base import CaptureSource, LatestSlot
from kinect_nav.errors import BackendUnavailable, CaptureTimeout, DeviceLost, EndOfStream
from kinect_nav.geometry import raw_to_metres, register_depth
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame
from kinect_nav.recordings.reader import COUNTS_PER_G, GRAVITY, PAIR_TOLERANCE_S

log = logging.getLogger(__name__)

LIBRARY = "libfreenect.so.0.5"
INSTALL_HINT = "apt-get install libfreenect0.5 (and libfreenect-bin for fakenect playback)"
UDEV_HINT = "check the USB connection and permissions (udev rule systemd/60-kinect-nav.rules)"

# libfreenect.h 0.5 enums
FREENECT_RESOLUTION_MEDIUM = 1
FREENECT_VIDEO_RGB = 0
FREENECT_DEPTH_11BIT = 0
FREENECT_DEVICE_MOTOR = 0x01
FREENECT_DEVICE_CAMERA = 0x02
FREENECT_LOG_WARNING = 2
LIBUSB_ERROR_INTERRUPTED = -10

WIDTH, HEIGHT = 640, 480


class FrameMode(ctypes.Structure):
    """``freenect_frame_mode`` (libfreenect.h 0.5): 24 bytes, returned by value."""

    _fields_ = [
        ("reserved", ctypes.c_uint32),
        ("resolution", ctypes.c_int),          # freenect_resolution
        ("format", ctypes.c_int32),            # union {int32 dummy; video_format; depth_format}
        ("bytes", ctypes.c_int32),
        ("width", ctypes.c_int16),
        ("height", ctypes.c_int16),
        ("data_bits_per_pixel", ctypes.c_int8),
        ("padding_bits_per_pixel", ctypes.c_int8),
        ("framerate", ctypes.c_int8),
        ("is_valid", ctypes.c_int8),
    ]


class RawTiltState(ctypes.Structure):
    """``freenect_raw_tilt_state``: int16 x, y, z; int8 tilt_angle; tilt_status (enum)."""

    _fields_ = [("accelerometer_x", ctypes.c_int16), ("accelerometer_y", ctypes.c_int16),
                ("accelerometer_z", ctypes.c_int16), ("tilt_angle", ctypes.c_int8),
                ("tilt_status", ctypes.c_int)]


class Timeval(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_usec", ctypes.c_long)]


CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32)

_LIB: Optional[ctypes.CDLL] = None
_LIB_LOCK = threading.Lock()


def load_library() -> ctypes.CDLL:
    """libfreenect (or fakenect, by LD_LIBRARY_PATH) with its prototypes declared."""
    global _LIB
    with _LIB_LOCK:
        if _LIB is not None:
            return _LIB
        try:
            lib = ctypes.CDLL(LIBRARY)
        except OSError as exc:
            raise BackendUnavailable(f"freenect capture: cannot load {LIBRARY} ({exc}); "
                                     f"install it: {INSTALL_HINT}") from exc
        vp, i, P = ctypes.c_void_p, ctypes.c_int, ctypes.POINTER
        protos = {
            "freenect_init": (i, [P(vp), vp]),
            "freenect_shutdown": (i, [vp]),
            "freenect_set_log_level": (None, [vp, i]),
            "freenect_select_subdevices": (None, [vp, i]),
            "freenect_num_devices": (i, [vp]),
            "freenect_open_device": (i, [vp, P(vp), i]),
            "freenect_close_device": (i, [vp]),
            "freenect_find_video_mode": (FrameMode, [i, i]),
            "freenect_find_depth_mode": (FrameMode, [i, i]),
            "freenect_set_video_mode": (i, [vp, FrameMode]),
            "freenect_set_depth_mode": (i, [vp, FrameMode]),
            "freenect_set_video_callback": (None, [vp, CALLBACK]),
            "freenect_set_depth_callback": (None, [vp, CALLBACK]),
            "freenect_start_video": (i, [vp]),
            "freenect_start_depth": (i, [vp]),
            "freenect_stop_video": (i, [vp]),
            "freenect_stop_depth": (i, [vp]),
            "freenect_process_events_timeout": (i, [vp, P(Timeval)]),
            "freenect_update_tilt_state": (i, [vp]),
            "freenect_get_tilt_state": (P(RawTiltState), [vp]),
        }
        for name, (res, args) in protos.items():
            try:
                fn = getattr(lib, name)
            except AttributeError as exc:
                raise BackendUnavailable(f"freenect capture: {LIBRARY} lacks {name}: not libfreenect 0.5; "
                                         f"install {INSTALL_HINT}") from exc
            fn.restype = res
            fn.argtypes = args
        _LIB = lib
        return lib


def is_fakenect(lib: ctypes.CDLL) -> bool:
    """fakenect exports its helpers ``sleep_highres``/``get_time``; the real library does not."""
    return hasattr(lib, "sleep_highres")


@dataclass
class _Colour:
    t_mono: float
    t_wall: float
    index: int
    stamp: int
    rgb: np.ndarray
    accel: Optional[tuple[float, float, float]]
    depth: Optional[tuple[float, float, np.ndarray]]  # (t_mono, t_wall, raw) candidate partner


class Pairer:
    """Nearest-in-time pairing of colour and depth images within 20 ms (thread-safe).

    ``colour()``/``depth()``/``flush()`` are called by the event thread in arrival
    order and may block in ``emit`` (back-pressure); ``flush_due()`` is called by
    the consumer and never blocks: it releases a due colour frame only when the
    emission lock is free and ``has_room()`` says the queue can take it.
    """

    def __init__(self, emit, tolerance_s: float = PAIR_TOLERANCE_S, has_room=None):
        self.lock = threading.Lock()       # the pairing state
        self.emit_lock = threading.Lock()  # one emitter at a time: frames leave in order
        self.emit = emit
        self.has_room = has_room or (lambda: True)
        self.tol = tolerance_s
        self._pending: Optional[_Colour] = None
        self._last_depth: Optional[tuple[float, float, np.ndarray]] = None

    def _partner_gap(self, c: _Colour) -> float:
        return c.t_mono - c.depth[0] if c.depth is not None else float("inf")

    def _take(self) -> Optional[_Colour]:
        c = self._pending
        self._pending = None
        if c is not None and c.depth is not None and self._partner_gap(c) > self.tol:
            c.depth = None
        return c

    def deadline(self) -> Optional[float]:
        """Monotonic time after which the pending colour frame can be released."""
        with self.lock:
            c = self._pending
            if c is None:
                return None
            return c.t_mono + min(self.tol, self._partner_gap(c))

    def colour(self, c: _Colour) -> None:
        with self.emit_lock:
            with self.lock:
                out = self._take()
                c.depth = self._last_depth
                self._pending = c
            if out is not None:
                self.emit(out)

    def depth(self, t_mono: float, t_wall: float, raw: np.ndarray) -> None:
        with self.emit_lock:
            out = None
            with self.lock:
                d = (t_mono, t_wall, raw)
                c = self._pending
                if c is not None:
                    after = t_mono - c.t_mono
                    if after <= self.tol and after < self._partner_gap(c):
                        c.depth = d
                    out = self._take()
                self._last_depth = d
            if out is not None:
                self.emit(out)

    def flush_due(self, now: float) -> None:
        if not self.emit_lock.acquire(blocking=False):
            return  # the event thread is emitting (maybe waiting for room): let it
        try:
            if not self.has_room():
                return
            with self.lock:
                c = self._pending
                out = None
                if c is not None and now >= c.t_mono + min(self.tol, self._partner_gap(c)):
                    out = self._take()
            if out is not None:
                self.emit(out)
        finally:
            self.emit_lock.release()

    def flush(self) -> None:
        with self.emit_lock:
            with self.lock:
                out = self._take()
            if out is not None:
                self.emit(out)

    def reset(self) -> None:
        with self.lock:
            self._pending = None
            self._last_depth = None


class PlaybackPairer:
    """Pairing under fakenect, exactly as the recording readers pair the same files.

    fakenect plays INDEX.txt line by line, so the k-th colour callback is the k-th
    ``r-`` line and the j-th depth callback the j-th ``d-`` line.  The pairs are
    computed up front from the recorded TIMEs with the readers' rule (nearest depth
    within 20 ms, ties to the earlier); a colour frame whose partner plays later
    waits for it.  Deterministic, whatever the machine's load.
    """

    def __init__(self, emit, rgb_times: list[float], depth_times: list[float],
                 tolerance_s: float = PAIR_TOLERANCE_S):
        from kinect_nav.recordings.reader import nearest

        self.lock = threading.Lock()
        self.emit = emit
        order = sorted(range(len(depth_times)), key=lambda j: depth_times[j])
        sorted_t = [depth_times[j] for j in order]
        self.partner: list[Optional[int]] = []
        for t in rgb_times:
            if not sorted_t:
                self.partner.append(None)
                continue
            i = nearest(sorted_t, t)
            self.partner.append(order[i] if abs(sorted_t[i] - t) <= tolerance_s else None)
        self._depths: dict[int, tuple[float, float, np.ndarray]] = {}
        self._depth_count = 0
        self._waiting: list[_Colour] = []

    def _ready(self) -> list[_Colour]:
        out = []
        while self._waiting:
            c = self._waiting[0]
            j = self.partner[c.index] if c.index < len(self.partner) else None
            if j is not None and j >= self._depth_count:
                break  # its depth has not played yet
            c.depth = self._depths.get(j) if j is not None else None
            out.append(self._waiting.pop(0))
        # keep only depths a later colour frame can still ask for
        need = [self.partner[c.index] for c in self._waiting if c.index < len(self.partner)]
        low = min([j for j in need if j is not None] + [self._depth_count - 4])
        for j in [j for j in self._depths if j < low]:
            del self._depths[j]
        return out

    def colour(self, c: _Colour) -> None:
        with self.lock:
            self._waiting.append(c)
            out = self._ready()
        for x in out:
            self.emit(x)

    def depth(self, t_mono: float, t_wall: float, raw: np.ndarray) -> None:
        with self.lock:
            self._depths[self._depth_count] = (t_mono, t_wall, raw)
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
        self._slot = LatestSlot(self._count_dropped, keep_all=keep_all, max_queue=90)
        self._pairer = Pairer(self._slot.put, has_room=self._slot.has_room)
        self._lib: Optional[ctypes.CDLL] = None
        self._ctx = ctypes.c_void_p()
        self._dev = ctypes.c_void_p()
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._callbacks: tuple = ()
        self._colour_count = 0
        self._depth_count = 0
        self._played: Optional[tuple[list[float], list[float]]] = None
        self._fakenect = False
        self._accel_ok = True
        self._last_accel_poll = 0.0
        self._accel: Optional[tuple[float, float, float]] = None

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
        if self._fakenect and not os.environ.get("FAKENECT_PATH"):
            # fakenect's freenect_init would exit() the process
            raise BackendUnavailable("freenect capture: the fakenect library is loaded (LD_LIBRARY_PATH) "
                                     "but FAKENECT_PATH is not set; set it to a fakenect-layout recording")
        if self._fakenect and not os.path.isfile(os.path.join(os.environ["FAKENECT_PATH"], "INDEX.txt")):
            raise BackendUnavailable(f"freenect capture: FAKENECT_PATH={os.environ['FAKENECT_PATH']} "
                                     f"has no INDEX.txt (not a fakenect recording)")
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
            self._slot.reset()
            self._pairer.reset()
            self._colour_count = 0
            self._depth_count = 0
            self._played = played_times() if self._fakenect else None
            if self._fakenect:
                check_playable(os.environ["FAKENECT_PATH"])
            if self._played is not None:
                self._pairer = PlaybackPairer(self._slot.put, *self._played)
            else:
                self._pairer = Pairer(self._slot.put, has_room=self._slot.has_room)
            self._accel = None
            if lib.freenect_start_depth(self._dev) < 0 or lib.freenect_start_video(self._dev) < 0:
                raise BackendUnavailable(f"freenect capture: cannot start the streams; {UDEV_HINT}")
        except BaseException:
            self._teardown()
            raise
        self._stop.clear()
        self._thread = threading.Thread(target=self._events, name="capture-freenect", daemon=True)
        self._thread.start()
        log.info("freenect capture: device %d open%s", self.device_index,
                 f" (fakenect playback of {os.environ.get('FAKENECT_PATH')})" if self._fakenect else "")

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
        lib = self._lib
        tv = Timeval(0, 100_000)
        end: BaseException
        while True:
            if self._stop.is_set():
                self._pairer.flush()
                return
            r = lib.freenect_process_events_timeout(self._ctx, ctypes.byref(tv))
            if r >= 0 or r == LIBUSB_ERROR_INTERRUPTED:
                self._poll_accel()
                continue
            if self._fakenect:
                end = EndOfStream(f"freenect capture: fakenect playback of {os.environ.get('FAKENECT_PATH')} "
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
            c = _Colour(t_mono, t_wall, self._colour_count, int(stamp), rgb, self._read_accel(), None)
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
            self._pairer.depth(t_mono, t_wall, raw)
        except Exception:
            log.exception("freenect capture: depth callback failed")

    # ----------------------------------------------------------------- consumer
    def _read(self, timeout_s: float) -> Frame:
        deadline = time.monotonic() + timeout_s
        while True:
            self._pairer.flush_due(time.monotonic())
            due = self._pairer.deadline()
            left = deadline - time.monotonic()
            step = left if due is None else min(left, max(0.0, due - time.monotonic()) + 1e-4)
            try:
                c = self._slot.get(max(0.0, step))
            except CaptureTimeout:
                if time.monotonic() < deadline:
                    continue  # a pending colour frame became due: release it and look again
                raise CaptureTimeout(f"freenect capture: no frame within {timeout_s:.3f} s") from None
            return self._to_frame(c)

    def _to_frame(self, c: _Colour) -> Frame:
        cal = self._calibration
        depth = None
        depth_t = None
        if c.depth is not None:
            depth = register_depth(raw_to_metres(c.depth[2]), cal.depth, cal.color, cal.depth_to_color)
            depth_t = c.depth[1]
        return Frame(index=c.index, timestamp=c.t_wall, color=c.rgb, depth=depth, accel=c.accel,
                     depth_timestamp=depth_t, source=f"freenect:{c.stamp}", arrival=c.t_mono)


def played_times() -> tuple[list[float], list[float]]:
    """Under fakenect: the TIME of every r- and d- file of FAKENECT_PATH's INDEX.txt, in
    playback (file) order.  fakenect plays every line in order, so the k-th colour
    callback is the k-th r- line: its recorded TIME becomes ``Frame.timestamp``."""
    from kinect_nav.recordings.reader import _FAKENECT_NAME

    rgb: list[float] = []
    depth: list[float] = []
    try:
        lines = (Path(os.environ["FAKENECT_PATH"]) / "INDEX.txt").read_text(encoding="utf-8",
                                                                            errors="replace").splitlines()
    except (KeyError, OSError):
        return rgb, depth
    for line in lines:
        m = _FAKENECT_NAME.match(line.strip())
        if m and m.group(1) in "rd":
            (rgb if m.group(1) == "r" else depth).append(float(m.group(2)))
    return rgb, depth


def check_playable(recording: str) -> list[str]:
    """Warn about files fakenect cannot play: it exit()s the process on a missing file and
    reads past the end of a truncated one.  Returns the problems (also logged)."""
    problems = []
    root = Path(recording)
    try:
        names = [s.strip() for s in (root / "INDEX.txt").read_text(errors="replace").splitlines() if s.strip()]
    except OSError as exc:
        return [f"INDEX.txt: {exc}"]
    need = {"r": WIDTH * HEIGHT * 3, "d": WIDTH * HEIGHT * 2}
    for n, name in enumerate(names, 1):
        p = root / name
        try:
            size = p.stat().st_size
        except OSError:
            problems.append(f"INDEX.txt line {n}: {name} is missing (fakenect will end the process there)")
            continue
        if name[:1] in need and size < need[name[:1]]:
            problems.append(f"INDEX.txt line {n}: {name} is truncated ({size} bytes)")
    for msg in problems[:5]:
        log.warning("fakenect playback of %s: %s", recording, msg)
    if len(problems) > 5:
        log.warning("fakenect playback of %s: %d more unplayable files", recording, len(problems) - 5)
    return problems


def fakenect_library_dir() -> Optional[str]:
    """Debian's fakenect directory (``/usr/lib/<multiarch>/fakenect``), if installed."""
    import sysconfig

    candidates = []
    arch = sysconfig.get_config_var("MULTIARCH")
    if arch:
        candidates.append(f"/usr/lib/{arch}/fakenect")
    candidates += ["/usr/lib/fakenect", "/usr/local/lib/fakenect", "/usr/lib64/fakenect"]
    for d in candidates:
        if os.path.isfile(os.path.join(d, LIBRARY)):
            return d
    return None


def fakenect_env(recording: str, base: Optional[dict] = None) -> dict:
    """Environment for a child process that plays ``recording`` through fakenect."""
    d = fakenect_library_dir()
    if d is None:
        raise BackendUnavailable(f"fakenect library not found; install it: apt-get install libfreenect-bin")
    env = dict(os.environ if base is None else base)
    env["LD_LIBRARY_PATH"] = d + (os.pathsep + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["FAKENECT_PATH"] = str(recording)
    return env
