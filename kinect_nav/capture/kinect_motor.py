"""The Kinect v1's motor/LED/accelerometer USB device (045e:02b0) over pyusb.

Control transfers (as libfreenect's tilt.c does them):

* tilt: bmRequestType 0x40, bRequest 0x31, wValue = 2 x degrees as int16 (the
  angle is limited to +/-31 deg; positive tilts the sensor UP), no data;
* LED: 0x40, 0x06, wValue 0..6 (off, green, red, yellow, blink green, -, blink
  red/yellow), no data;
* state: 0xC0, 0x32, 10 bytes: big-endian int16 accelerometer x, y, z at bytes
  2-7 (819 counts per g), byte 8 the motor angle x 2 (int8; -128 = unknown),
  byte 9 the motor status (0 stopped, 1 at a limit, 4 moving).

Accelerometer axes.  The KXSD9 reports specific force (at rest: +1 g pointing
UP).  libfreenect passes the raw axes on unchanged (freenect_get_mks_accel
only scales them); a level Kinect at rest reads about (0, +819, 0) counts (as
libfreenect users report; no Kinect on the build machine), i.e. the
accelerometer's +y is the sensor's up.  The Microsoft SDK documents the
same device's frame as right-handed with +z along the viewing direction and
reports the level sensor as (0, -1 g, 0) (it returns gravity, the negated
specific force), which makes +x the sensor's LEFT.  So in the camera frame
(x right, y down, z forward) the measured up vector is (-ax, -ay, +az) and
gravity (down) is (ax, ay, -az); :func:`accel_to_tilt_roll` feeds that to
:func:`kinect_nav.geometry.gravity_to_tilt_roll`.  Looking down by t and
rolling the left side up by r reads (g sin r cos t, g cos r cos t, -g sin t).

The device needs read/write access: the udev rule systemd/60-kinect-nav.rules
grants it to the service's group.  libfreenect claims the same device when the
``freenect`` backend opens the Kinect with its motor subdevice; use one or the
other at a time.
"""

from __future__ import annotations

import errno
import logging
import math
import struct
from dataclasses import dataclass
from typing import Optional

from kinect_nav.errors import MotorDeviceError
from kinect_nav.geometry import gravity_to_tilt_roll

log = logging.getLogger(__name__)

VENDOR_ID = 0x045E
PRODUCT_ID = 0x02B0
COUNTS_PER_G = 819.0
GRAVITY = 9.80665
MAX_TILT_DEG = 31.0
LED_OFF, LED_GREEN, LED_RED, LED_YELLOW, LED_BLINK_GREEN, LED_BLINK_RED_YELLOW = 0, 1, 2, 3, 4, 6
STATUS_STOPPED, STATUS_LIMIT, STATUS_MOVING = 0x00, 0x01, 0x04
UDEV_HINT = "install the udev rule systemd/60-kinect-nav.rules (see systemd/install.sh) and re-plug the Kinect"

REQ_OUT, REQ_IN = 0x40, 0xC0
REQ_LED, REQ_TILT, REQ_STATE = 0x06, 0x31, 0x32
_STATE = struct.Struct(">2x3hbB")  # 10 bytes: 2 unused, x, y, z (big-endian int16), angle (int8), status


@dataclass(frozen=True)
class TiltState:
    accel_counts: tuple[int, int, int]
    accel_mps2: tuple[float, float, float]
    motor_angle_deg: Optional[float]  # None when the device reports it unknown (-128)
    status: int

    @property
    def moving(self) -> bool:
        return self.status == STATUS_MOVING

    def tilt_roll(self) -> tuple[float, float]:
        """(tilt_down_deg, roll_deg) of the sensor from gravity."""
        return accel_to_tilt_roll(self.accel_mps2)


def parse_state(data: bytes) -> TiltState:
    if len(data) != _STATE.size:
        raise MotorDeviceError(f"Kinect motor: state reply is {len(data)} bytes, expected {_STATE.size}")
    x, y, z, angle, status = _STATE.unpack(bytes(data))
    k = GRAVITY / COUNTS_PER_G
    return TiltState((x, y, z), (x * k, y * k, z * k), None if angle == -128 else angle / 2.0, status)


def accel_to_gravity_cam(accel) -> tuple[float, float, float]:
    """Kinect accelerometer (ax, ay, az) -> the direction of gravity in camera coordinates."""
    ax, ay, az = (float(a) for a in accel)
    return (ax, ay, -az)


def accel_to_tilt_roll(accel) -> tuple[float, float]:
    """(tilt_down_deg, roll_deg) from a Kinect accelerometer sample (any units)."""
    g = accel_to_gravity_cam(accel)
    if math.hypot(*g) < 1e-9:
        raise ValueError("accelerometer sample is zero")
    return gravity_to_tilt_roll(g)


def tilt_roll_to_accel(tilt_down_deg: float, roll_deg: float, g: float = GRAVITY) -> tuple[float, float, float]:
    """The accelerometer sample (m/s^2) of a sensor at rest with this tilt and roll."""
    t, r = math.radians(tilt_down_deg), math.radians(roll_deg)
    return (g * math.sin(r) * math.cos(t), g * math.cos(r) * math.cos(t), -g * math.sin(t))


class KinectMotor:
    """The motor device; ``backend`` is a pyusb backend (default: libusb)."""

    def __init__(self, backend=None, index: int = 0, timeout_ms: int = 1000):
        self.backend = backend
        self.index = index
        self.timeout_ms = timeout_ms
        self._dev = None

    def open(self) -> "KinectMotor":
        try:
            import usb.core
        except ImportError as exc:  # pragma: no cover - pyusb is a dependency
            raise MotorDeviceError("Kinect motor: pyusb is not installed (pip install pyusb)") from exc
        try:
            devices = list(usb.core.find(find_all=True, idVendor=VENDOR_ID, idProduct=PRODUCT_ID,
                                         backend=self.backend))
        except usb.core.NoBackendError as exc:
            raise MotorDeviceError("Kinect motor: no USB backend (libusb) available; "
                                   "install it: apt-get install libusb-1.0-0") from exc
        except usb.core.USBError as exc:
            raise self._translate(exc, "listing USB devices") from exc
        if len(devices) <= self.index:
            raise MotorDeviceError(
                f"Kinect motor: no device {VENDOR_ID:04x}:{PRODUCT_ID:04x} found"
                + (f" at index {self.index} ({len(devices)} present)" if devices else "")
                + "; is the Kinect plugged in and powered (its 12 V adapter)? "
                  "A model-1473 Kinect has no separate motor device")
        self._dev = devices[self.index]
        self.read_state()  # opens the device: permission problems show here
        log.info("Kinect motor: device %04x:%04x on bus %s address %s", VENDOR_ID, PRODUCT_ID,
                 self._dev.bus, self._dev.address)
        return self

    def close(self) -> None:
        if self._dev is not None:
            try:
                import usb.util

                usb.util.dispose_resources(self._dev)
            except Exception:  # pragma: no cover - best effort
                pass
            self._dev = None

    def __enter__(self) -> "KinectMotor":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- commands
    def set_tilt(self, degrees: float) -> float:
        """Move the motor to ``degrees`` (positive = up), clamped to +/-31; returns the angle sent."""
        if not math.isfinite(degrees):
            raise ValueError(f"tilt must be a finite angle, got {degrees!r}")
        deg = max(-MAX_TILT_DEG, min(MAX_TILT_DEG, float(degrees)))
        if deg != degrees:
            log.warning("Kinect motor: tilt %.1f deg limited to %.1f", degrees, deg)
        value = int(round(2 * deg)) & 0xFFFF  # int16 two's complement in wValue
        self._ctrl(REQ_OUT, REQ_TILT, value, b"", "setting the tilt")
        return deg

    def set_led(self, option: int) -> None:
        if isinstance(option, bool) or not isinstance(option, int) or not 0 <= option <= 6:
            raise ValueError(f"LED option must be an integer 0..6, got {option!r}")
        self._ctrl(REQ_OUT, REQ_LED, option, b"", "setting the LED")

    def read_state(self) -> TiltState:
        data = self._ctrl(REQ_IN, REQ_STATE, 0, _STATE.size, "reading the accelerometer")
        return parse_state(bytes(data))

    def tilt_roll(self) -> tuple[float, float]:
        """The sensor's live (tilt_down_deg, roll_deg) from gravity."""
        return self.read_state().tilt_roll()

    # ----------------------------------------------------------------- transport
    def _ctrl(self, rtype: int, req: int, value: int, data, what: str):
        if self._dev is None:
            raise MotorDeviceError("Kinect motor: not open")
        import usb.core

        try:
            return self._dev.ctrl_transfer(rtype, req, value, 0, data, timeout=self.timeout_ms)
        except usb.core.USBError as exc:
            raise self._translate(exc, what) from exc

    @staticmethod
    def _translate(exc, what: str) -> MotorDeviceError:
        code = getattr(exc, "errno", None)
        text = str(exc)
        if code == errno.EACCES or code == errno.EPERM or "Access denied" in text:
            return MotorDeviceError(f"Kinect motor: permission denied {what} ({text}); {UDEV_HINT}")
        if code == errno.ENODEV or "No such device" in text:
            return MotorDeviceError(f"Kinect motor: device gone while {what} ({text}); is it still plugged in?")
        if code == errno.EBUSY or "Resource busy" in text:
            return MotorDeviceError(f"Kinect motor: device busy while {what} ({text}); "
                                    f"is libfreenect (the freenect backend) holding it?")
        return MotorDeviceError(f"Kinect motor: USB error {what}: {text}")
