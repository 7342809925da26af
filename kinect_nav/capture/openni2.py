"""The ``openni2`` backend: OpenNI2 devices (Asus Xtion, PrimeSense Carmine, a
Kinect through libfreenect's OpenNI2 driver) via the ``openni`` package and
Debian's libOpenNI2.

* initialised with the library's directory (``/usr/lib/<multiarch>``, where
  Debian's ``libopenni2-0`` puts ``libOpenNI2.so``; ``OPENNI2_REDIST`` overrides);
* ``capture.device`` is the device URI (empty: the first device);
  ``b"Dummy"`` opens OpenNI2's DummyDevice driver, which needs no hardware
  (depth in 1 mm units and RGB888 at 320x240, 30 fps);
* 640x480 at 30 fps is chosen when the device offers it, else its current mode;
* the device's depth-to-colour registration (``IMAGE_REGISTRATION_DEPTH_TO_COLOR``)
  is switched on where supported; otherwise depth is registered in software
  with :func:`kinect_nav.geometry.register_depth` and the calibration;
* depth in mm (or 100 um) becomes float32 metres, 0 = no reading, in the
  source's decoding thread (:class:`~kinect_nav.capture.base.DecodingSlot`:
  the stream reader never waits for it, ``read`` returns decoded frames);
* intrinsics come from ``capture.calibration`` when given, else from the
  streams' field of view, else the Kinect v1 defaults scaled to the resolution;
* pairing: :mod:`kinect_nav.capture.pairing`'s rule (nearest depth within
  20 ms, ties to the earlier) on the device's timestamps (one clock for both
  streams); a colour frame waits until its partner is certain by the newest
  timestamp read from either stream, or until the streams pause for 0.1 s;
* timestamps: ``Frame.timestamp`` is the wall clock at arrival, ``arrival`` is
  ``time.monotonic()``; the device's microsecond stamp is in ``Frame.source``;
* streams are stopped, then ~0.1 s later destroyed (closing at once may crash).
"""

from __future__ import annotations

import logging
import math
import os
import sysconfig
import threading
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from kinect_nav.capture import live_calibration
from kinect_nav.capture.base import CaptureSource, DecodingSlot
from kinect_nav.capture.pairing import StreamPairer
from kinect_nav.config import Config
from kinect_nav.errors import BackendUnavailable, DeviceLost
from kinect_nav.geometry import KINECT_COLOR_INTRINSICS, KINECT_DEPTH_INTRINSICS, KINECT_DEPTH_TO_COLOR, \
    Intrinsics, register_depth
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame

log = logging.getLogger(__name__)

INSTALL_HINT = "apt-get install libopenni2-0 (and pip install openni)"
STOP_SETTLE_S = 0.1


def library_dirs() -> list[str]:
    dirs = []
    if os.environ.get("OPENNI2_REDIST"):
        dirs.append(os.environ["OPENNI2_REDIST"])
    arch = sysconfig.get_config_var("MULTIARCH")
    if arch:
        dirs.append(f"/usr/lib/{arch}")
    dirs += ["/usr/lib", "/usr/local/lib"]
    return dirs


def intrinsics_from_fov(width: int, height: int, hfov: float, vfov: float) -> Intrinsics:
    fx = (width / 2.0) / math.tan(hfov / 2.0)
    fy = (height / 2.0) / math.tan(vfov / 2.0)
    return Intrinsics(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0)


@dataclass
class _Colour:
    t_mono: float
    t_wall: float
    index: int
    stamp: int  # device microseconds
    rgb: np.ndarray
    depth: Optional[np.ndarray] = None  # the partner: raw uint16 in device units, in the depth stream's grid


class OpenNI2Source(CaptureSource):
    """``calibration``: the live calibration (:func:`~kinect_nav.capture.live_calibration`);
    ``from_file``: it came from ``capture.calibration`` (its intrinsics are used, scaled to the
    device's resolution) rather than the defaults (replaced by the streams' field of view)."""

    backend = "openni2"

    def __init__(self, calibration: Calibration, device: str = "", keep_all: bool = False,
                 from_file: bool = False):
        super().__init__()
        self._base_calibration = calibration
        self._from_file = from_file
        self.uri = device.encode() if device else None
        self.keep_all = keep_all
        self._slot = DecodingSlot(self._to_frame, self._count_dropped, keep_all=keep_all, max_queue=90,
                                  who="openni2 capture")
        self._calibration: Optional[Calibration] = None
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._dev = self._ds = self._cs = None
        self._hw_registration = False
        self._depth_scale = 0.001
        self._colour_count = 0

    @classmethod
    def from_config(cls, config: Config, keep_all: bool = False) -> "OpenNI2Source":
        """``capture.device`` (a URI; empty: the first device) and ``capture.calibration``."""
        return cls(live_calibration(config), device=config.capture.device, keep_all=keep_all,
                   from_file=bool(config.capture.calibration))

    # ----------------------------------------------------------------- calibration
    @property
    def calibration(self) -> Calibration:
        if self._calibration is None:
            return self._base_calibration  # until open() knows the device's resolution
        return self._calibration

    def _make_calibration(self, cw: int, ch: int, dw: int, dh: int) -> Calibration:
        base = self._base_calibration
        if self._from_file:
            color = base.color if (base.color.width, base.color.height) == (cw, ch) else base.color.scaled(cw, ch)
            depth = base.depth or KINECT_DEPTH_INTRINSICS
            depth = depth if (depth.width, depth.height) == (dw, dh) else depth.scaled(dw, dh)
            return Calibration(color, base.mount, depth, base.depth_to_color or KINECT_DEPTH_TO_COLOR)
        color = self._fov_intrinsics(self._cs, cw, ch) or KINECT_COLOR_INTRINSICS.scaled(cw, ch)
        depth = self._fov_intrinsics(self._ds, dw, dh) or KINECT_DEPTH_INTRINSICS.scaled(dw, dh)
        if self._hw_registration:
            depth = color
        return Calibration(color, base.mount, depth, KINECT_DEPTH_TO_COLOR)

    @staticmethod
    def _fov_intrinsics(stream, w: int, h: int) -> Optional[Intrinsics]:
        try:
            hfov, vfov = stream.get_horizontal_fov(), stream.get_vertical_fov()
        except Exception:  # the DummyDevice does not implement the property
            return None
        if not (0.1 < hfov < 3.0 and 0.1 < vfov < 3.0):
            return None
        return intrinsics_from_fov(w, h, hfov, vfov)

    # ----------------------------------------------------------------- open / close
    def _open(self) -> None:
        try:
            from openni import openni2
            from openni import _openni2 as c_api
            from openni.utils import OpenNIError
        except ImportError as exc:
            raise BackendUnavailable(f"openni2 capture: the 'openni' Python package is missing; "
                                     f"install {INSTALL_HINT}") from exc
        self._openni2, self._c_api, self._err = openni2, c_api, OpenNIError
        if not openni2.is_initialized():
            try:
                openni2.initialize([d for d in library_dirs() if os.path.isdir(d)])
            except Exception as exc:
                raise BackendUnavailable(f"openni2 capture: cannot load libOpenNI2 ({str(exc).splitlines()[0]}); "
                                         f"install {INSTALL_HINT}") from exc
        try:
            self._dev = openni2.Device(self.uri) if self.uri else openni2.Device.open_any()
        except OpenNIError as exc:
            what = f"device {self.uri.decode()!r}" if self.uri else "any device"
            raise BackendUnavailable(f"openni2 capture: cannot open {what} ({exc}); check the USB connection "
                                     f"and permissions (udev rule systemd/60-kinect-nav.rules)") from exc
        try:
            self._ds = self._dev.create_depth_stream()
            self._cs = self._dev.create_color_stream()
            self._choose_mode(self._ds, depth=True)
            self._choose_mode(self._cs, depth=False)
            reg = c_api.OniImageRegistrationMode.ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR
            self._hw_registration = False
            try:
                if self._dev.is_image_registration_mode_supported(reg):
                    self._dev.set_image_registration_mode(reg)
                    self._hw_registration = True
            except OpenNIError as exc:
                log.warning("openni2 capture: depth-to-colour registration not available (%s)", exc)
            try:
                self._dev.set_depth_color_sync_enabled(True)
            except OpenNIError:
                pass
            dm, cm = self._ds.get_video_mode(), self._cs.get_video_mode()
            fmt = c_api.OniPixelFormat
            if dm.pixelFormat == fmt.ONI_PIXEL_FORMAT_DEPTH_1_MM:
                self._depth_scale = 0.001
            elif dm.pixelFormat == fmt.ONI_PIXEL_FORMAT_DEPTH_100_UM:
                self._depth_scale = 0.0001
            else:
                raise BackendUnavailable(f"openni2 capture: unsupported depth format {dm.pixelFormat}")
            if cm.pixelFormat != fmt.ONI_PIXEL_FORMAT_RGB888:
                raise BackendUnavailable(f"openni2 capture: unsupported colour format {cm.pixelFormat}")
            self._calibration = self._make_calibration(cm.resolutionX, cm.resolutionY,
                                                       dm.resolutionX, dm.resolutionY)
            self._ds.start()
            self._cs.start()
        except BaseException:
            self._teardown()
            raise
        self._slot.start()
        self._colour_count = 0
        self._stop.clear()
        self._thread = threading.Thread(target=self._produce, name="capture-openni2", daemon=True)
        self._thread.start()
        info = self._dev.get_device_info()
        log.info("openni2 capture: %s (%s) depth %dx%d colour %dx%d, registration %s", info.uri, info.vendor,
                 dm.resolutionX, dm.resolutionY, cm.resolutionX, cm.resolutionY,
                 "in the device" if self._hw_registration else "in software")

    def _choose_mode(self, stream, depth: bool) -> None:
        fmt = self._c_api.OniPixelFormat
        want = (fmt.ONI_PIXEL_FORMAT_DEPTH_1_MM,) if depth else (fmt.ONI_PIXEL_FORMAT_RGB888,)
        try:
            modes = list(stream.get_sensor_info().videoModes)
        except Exception:
            return
        for m in modes:
            if (m.resolutionX, m.resolutionY, m.fps) == (640, 480, 30) and m.pixelFormat in want:
                try:
                    stream.set_video_mode(m)
                except self._err as exc:
                    log.warning("openni2 capture: cannot set 640x480: %s", exc)
                return

    def _close(self) -> None:
        self._stop.set()
        self._slot.abort()  # wake a producer waiting for room (keep_all)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._slot.stop()
        self._teardown()

    def _teardown(self) -> None:
        for s in (self._ds, self._cs):
            if s is not None:
                try:
                    s.stop()
                except Exception:
                    pass
        if self._ds is not None or self._cs is not None:
            time.sleep(STOP_SETTLE_S)  # destroying a stream right after stopping it may crash
        for s in (self._ds, self._cs):
            if s is not None:
                try:
                    s.close()
                except Exception:
                    pass
        self._ds = self._cs = None
        if self._dev is not None:
            try:
                self._dev.close()
            except Exception:
                pass
            self._dev = None

    # ----------------------------------------------------------------- producer
    def _produce(self) -> None:
        """Read both streams and pair them with :class:`~kinect_nav.capture.pairing.StreamPairer`
        on the device's timestamps (seconds); the stream clock is the newest timestamp read
        from either stream.  A pause of 0.1 s releases a colour frame still waiting."""
        openni2 = self._openni2
        streams = [self._ds, self._cs]
        pairer: StreamPairer[_Colour, np.ndarray] = StreamPairer()
        clock = float("-inf")

        def release(done) -> None:
            for p in done:
                p.colour.depth = p.depth
                self._slot.put(p.colour)

        try:
            while not self._stop.is_set():
                ready = openni2.wait_for_any_stream(streams, timeout=0.1)
                if ready is None:
                    release(pairer.flush())
                    continue
                f = ready.read_frame()
                t_mono, t_wall = time.monotonic(), time.time()
                t = int(f.timestamp) * 1e-6
                clock = max(clock, t)
                if ready is self._ds:
                    release(pairer.depth(t, self._grab_depth(f)))
                else:
                    h, w = f.height, f.width
                    rgb = np.frombuffer(f.get_buffer_as_uint8(), np.uint8, count=h * w * 3).reshape(h, w, 3).copy()
                    release(pairer.colour(t, _Colour(t_mono, t_wall, self._colour_count, int(f.timestamp), rgb)))
                    self._colour_count += 1
                release(pairer.release_due(clock))
            release(pairer.flush())
        except self._err as exc:
            log.warning("openni2 capture: device lost: %s", exc)
            self._slot.finish(DeviceLost(f"openni2 capture: device lost ({exc}); it can be reopened"))
        except Exception as exc:  # pragma: no cover - a bug: end the stream, never hang
            log.exception("openni2 capture: producer failed")
            self._slot.finish(DeviceLost(f"openni2 capture: producer failed ({exc})"))

    @staticmethod
    def _grab_depth(f) -> np.ndarray:
        h, w = f.height, f.width
        return np.frombuffer(f.get_buffer_as_uint16(), np.uint16, count=h * w).reshape(h, w).copy()

    def _read(self, timeout_s: float) -> Frame:
        return self._slot.get(timeout_s)

    def _to_frame(self, p: _Colour) -> Frame:
        """Depth to metres, registered to colour (in software unless the device does it); in the
        decoding thread (``DecodingSlot``), so that ``read`` only takes decoded frames."""
        cal = self._calibration
        depth = None
        if p.depth is not None:
            depth = p.depth.astype(np.float32) * np.float32(self._depth_scale)
            if not self._hw_registration:
                depth = register_depth(depth, cal.depth, cal.color, cal.depth_to_color)
            elif depth.shape != p.rgb.shape[:2]:  # registered by the device, at another resolution
                import cv2

                depth = cv2.resize(depth, (p.rgb.shape[1], p.rgb.shape[0]), interpolation=cv2.INTER_NEAREST)
        return Frame(index=p.index, timestamp=p.t_wall, color=p.rgb, depth=depth, accel=None,
                     depth_timestamp=p.t_wall if depth is not None else None,
                     source=f"openni2:{p.stamp}", arrival=p.t_mono)
