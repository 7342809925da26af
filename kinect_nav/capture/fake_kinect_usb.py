"""A fake pyusb backend emulating the Kinect v1 motor device (045e:02b0).

A :class:`usb.backend.IBackend` subclass: pass it as ``backend=`` to
``usb.core.find`` (or to :class:`kinect_nav.capture.kinect_motor.KinectMotor`).
It emulates the device's descriptors and its three vendor control requests
(tilt, LED, state), so the motor code is tested through pyusb's real code
paths, not by patching pyusb.  The emulated sensor sits on a base tilted
``base_tilt_down_deg`` and rolled ``base_roll_deg``; the motor angle (positive =
up) subtracts from the base's downward tilt, and the accelerometer reads the
resulting specific force in the Kinect's axes (see kinect_motor's docstring).

Failure modes: ``present=False`` (nothing on the bus), ``permission_denied``
(opening fails with EACCES, as without the udev rule), :meth:`unplug`
(transfers fail with ENODEV).
"""

from __future__ import annotations

import errno
import math
import struct
from types import SimpleNamespace

import usb.backend
import usb.core

from kinect_nav.capture.kinect_motor import (
    COUNTS_PER_G,
    MAX_TILT_DEG,
    PRODUCT_ID,
    REQ_IN,
    REQ_LED,
    REQ_OUT,
    REQ_STATE,
    REQ_TILT,
    STATUS_LIMIT,
    STATUS_STOPPED,
    VENDOR_ID,
)


class FakeKinectMotorBackend(usb.backend.IBackend):
    def __init__(self, present: bool = True, permission_denied: bool = False, base_tilt_down_deg: float = 0.0,
                 base_roll_deg: float = 0.0, accel_noise_counts: int = 0):
        super().__init__()
        self.present = present
        self.permission_denied = permission_denied
        self.base_tilt_down_deg = base_tilt_down_deg
        self.base_roll_deg = base_roll_deg
        self.accel_noise_counts = accel_noise_counts
        self.unplugged = False
        self.motor_deg = 0.0
        self.led = None
        self.status = STATUS_STOPPED
        self.log: list[tuple[int, int, int, int, bytes]] = []  # every control transfer received
        self.open_handles = 0

    # ----------------------------------------------------------------- test helpers
    def unplug(self) -> None:
        self.unplugged = True

    def sensor_tilt_down_deg(self) -> float:
        return self.base_tilt_down_deg - self.motor_deg

    def accel_counts(self) -> tuple[int, int, int]:
        t, r = math.radians(self.sensor_tilt_down_deg()), math.radians(self.base_roll_deg)
        up = (math.sin(r) * math.cos(t), math.cos(r) * math.cos(t), -math.sin(t))
        n = self.accel_noise_counts
        return tuple(int(round(COUNTS_PER_G * u)) + (n if i == 0 else 0) for i, u in enumerate(up))

    # ----------------------------------------------------------------- descriptors
    def enumerate_devices(self):
        if self.present and not self.unplugged:
            yield "kinect-motor-0"

    def get_device_descriptor(self, dev):
        return SimpleNamespace(
            bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=0, bDeviceSubClass=0, bDeviceProtocol=0,
            bMaxPacketSize0=64, idVendor=VENDOR_ID, idProduct=PRODUCT_ID, bcdDevice=0x0105, iManufacturer=1,
            iProduct=2, iSerialNumber=0, bNumConfigurations=1, address=7, bus=1, port_number=2,
            port_numbers=(2,), speed=2)

    def get_configuration_descriptor(self, dev, config):
        return SimpleNamespace(bLength=9, bDescriptorType=2, wTotalLength=18, bNumInterfaces=1,
                               bConfigurationValue=1, iConfiguration=0, bmAttributes=0xC0, bMaxPower=50,
                               extra_descriptors=[])

    def get_interface_descriptor(self, dev, intf, alt, config):
        return SimpleNamespace(bLength=9, bDescriptorType=4, bInterfaceNumber=0, bAlternateSetting=0,
                               bNumEndpoints=0, bInterfaceClass=0xFF, bInterfaceSubClass=0,
                               bInterfaceProtocol=0, iInterface=0, extra_descriptors=[])

    # ----------------------------------------------------------------- device access
    def open_device(self, dev):
        if self.unplugged:
            raise usb.core.USBError("No such device (it may have been disconnected)", -4, errno.ENODEV)
        if self.permission_denied:
            raise usb.core.USBError("Access denied (insufficient permissions)", -3, errno.EACCES)
        self.open_handles += 1
        return SimpleNamespace(dev=dev)

    def close_device(self, dev_handle):
        self.open_handles -= 1

    def get_configuration(self, dev_handle):
        return 1

    def set_configuration(self, dev_handle, config_value):
        pass

    def claim_interface(self, dev_handle, intf):
        pass

    def release_interface(self, dev_handle, intf):
        pass

    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        if self.unplugged:
            raise usb.core.USBError("No such device (it may have been disconnected)", -4, errno.ENODEV)
        payload = bytes(data) if bmRequestType == REQ_OUT else b""
        self.log.append((bmRequestType, bRequest, wValue, wIndex, payload))
        if bmRequestType == REQ_OUT and bRequest == REQ_TILT:
            angle = struct.unpack("<h", struct.pack("<H", wValue & 0xFFFF))[0] / 2.0
            self.motor_deg = max(-MAX_TILT_DEG, min(MAX_TILT_DEG, angle))
            self.status = STATUS_LIMIT if abs(angle) >= MAX_TILT_DEG else STATUS_STOPPED
            return 0
        if bmRequestType == REQ_OUT and bRequest == REQ_LED:
            if not 0 <= wValue <= 6:
                raise usb.core.USBError("Pipe error", -9, errno.EPIPE)
            self.led = wValue
            return 0
        if bmRequestType == REQ_IN and bRequest == REQ_STATE:
            x, y, z = self.accel_counts()
            reply = struct.pack(">2x3hbB", x, y, z, int(round(2 * self.motor_deg)), self.status)
            n = min(len(data), len(reply))
            data[:n] = type(data)(data.typecode, reply[:n])
            return n
        raise usb.core.USBError("Pipe error (request not supported)", -9, errno.EPIPE)
