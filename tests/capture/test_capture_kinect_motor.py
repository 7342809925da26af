"""The Kinect motor device over pyusb, against a fake pyusb backend (an IBackend
subclass emulating the device), never by patching pyusb."""

from __future__ import annotations

import numpy as np
import pytest
import usb.core

from kinect_nav.capture.fake_kinect_usb import FakeKinectMotorBackend
from kinect_nav.capture.kinect_motor import (
    KinectMotor,
    accel_to_gravity_cam,
    accel_to_tilt_roll,
    parse_state,
    tilt_roll_to_accel,
)
from kinect_nav.errors import MotorDeviceError
from kinect_nav.geometry import Mount


def test_fake_backend_is_found_by_pyusb_itself():
    dev = usb.core.find(idVendor=0x045E, idProduct=0x02B0, backend=FakeKinectMotorBackend())
    assert dev is not None and dev.idProduct == 0x02B0
    assert usb.core.find(idVendor=0x045E, idProduct=0x02AE, backend=FakeKinectMotorBackend()) is None


def test_set_tilt_sends_twice_the_angle_as_int16_and_clamps():
    fake = FakeKinectMotorBackend()
    with KinectMotor(backend=fake) as m:
        assert m.set_tilt(10) == 10
        assert m.set_tilt(-10.5) == -10.5
        assert m.set_tilt(45) == 31
        assert m.set_tilt(-90) == -31
    tilts = [e for e in fake.log if e[1] == 0x31]
    assert [(e[0], e[2], e[3], e[4]) for e in tilts] == [
        (0x40, 20, 0, b""), (0x40, 0xFFEB, 0, b""), (0x40, 62, 0, b""), (0x40, 0xFFC2, 0, b"")]
    assert fake.motor_deg == -31
    with KinectMotor(backend=fake) as m, pytest.raises(ValueError):
        m.set_tilt(float("nan"))


def test_led_values():
    fake = FakeKinectMotorBackend()
    with KinectMotor(backend=fake) as m:
        for v in (0, 1, 6):
            m.set_led(v)
            assert fake.led == v
        for bad in (-1, 7, 1.5, True):
            with pytest.raises(ValueError):
                m.set_led(bad)
    assert [(e[0], e[1], e[2]) for e in fake.log if e[1] == 0x06] == [(0x40, 6, 0), (0x40, 6, 1), (0x40, 6, 6)]


def test_parse_state_is_big_endian_with_angle_and_status():
    st = parse_state(bytes([0, 0, 0x00, 0x10, 0x03, 0x33, 0xFF, 0xF0, 0x14, 0x04]))
    assert st.accel_counts == (16, 819, -16)
    assert st.accel_mps2[1] == pytest.approx(9.80665)
    assert st.motor_angle_deg == 10.0 and st.status == 4 and st.moving
    assert parse_state(bytes([0] * 8 + [0x80, 0])).motor_angle_deg is None
    with pytest.raises(MotorDeviceError):
        parse_state(b"\x00" * 9)


@pytest.mark.parametrize("base_tilt,roll,motor", [(0, 0, 0), (20, 0, 0), (20, 5, 0), (5, -8, -10), (25, 3, 12)])
def test_live_tilt_and_roll_from_the_accelerometer(base_tilt, roll, motor):
    fake = FakeKinectMotorBackend(base_tilt_down_deg=base_tilt, base_roll_deg=roll)
    with KinectMotor(backend=fake) as m:
        m.set_tilt(motor)
        st = m.read_state()
        tilt, r = m.tilt_roll()
    assert st.motor_angle_deg == motor
    assert tilt == pytest.approx(base_tilt - motor, abs=0.15)  # 1/819 g quantisation
    assert r == pytest.approx(roll, abs=0.15)
    assert fake.open_handles == 0


@pytest.mark.parametrize("tilt,roll", [(0, 0), (15, 0), (0, 10), (30, -7), (-10, 4)])
def test_accelerometer_axes_agree_with_the_mount_convention(tilt, roll):
    # gravity from the accelerometer convention == the mount's world down in camera coordinates
    g_cam = np.array(accel_to_gravity_cam(tilt_roll_to_accel(tilt, roll)))
    down_cam = Mount(0.5, tilt, roll).world_to_camera() @ np.array([0.0, 0.0, -1.0])
    assert np.allclose(g_cam / np.linalg.norm(g_cam), down_cam, atol=1e-9)
    t2, r2 = accel_to_tilt_roll(tilt_roll_to_accel(tilt, roll))
    assert (t2, r2) == (pytest.approx(tilt, abs=1e-9), pytest.approx(roll, abs=1e-9))


def test_level_kinect_reads_plus_one_g_on_y():
    ax, ay, az = tilt_roll_to_accel(0, 0)
    assert (ax, az) == (0.0, -0.0) and ay == pytest.approx(9.80665)
    # looking down: the forward axis points below the horizon, up has a backward (-z) component
    assert tilt_roll_to_accel(20, 0)[2] < 0
    # left side raised: +x (the sensor's left) gets an upward component
    assert tilt_roll_to_accel(0, 10)[0] > 0


def test_absent_device_is_a_clear_error():
    with pytest.raises(MotorDeviceError, match="no device 045e:02b0 found"):
        KinectMotor(backend=FakeKinectMotorBackend(present=False)).open()


def test_permission_problem_points_to_the_udev_rule():
    with pytest.raises(MotorDeviceError, match="permission denied.*60-kinect-nav.rules"):
        KinectMotor(backend=FakeKinectMotorBackend(permission_denied=True)).open()


def test_unplugged_while_open():
    fake = FakeKinectMotorBackend()
    m = KinectMotor(backend=fake).open()
    fake.unplug()
    with pytest.raises(MotorDeviceError, match="device gone"):
        m.read_state()
    m.close()
