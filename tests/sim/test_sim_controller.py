"""The mock controller's motion hook, driven by the real host link over a real pty."""

from __future__ import annotations

import math

import pytest

from firmware_io import protocol as P
from firmware_io.link import MotorLink
from firmware_io.mock import MockController
from kinect_nav.sim.motion import RobotPose, SteeringLaw, Unicycle


@pytest.fixture
def robot():
    model = Unicycle(SteeringLaw(), RobotPose(0.0, 0.0, 0.0), lockstep=False)
    mock = MockController(motion=model, keep_records=False).start()
    link = MotorLink(mock.path, exclusive=False).start()
    yield mock, link, model
    link.close(send_stop=False)
    mock.stop()


def test_drive_moves_and_stop_halts_through_the_link(robot):
    mock, link, model = robot
    link.drive(0.1, 0.0, 400, 1.0, True, True)
    assert mock.wait_for(lambda m: model.driving)
    assert model.v == pytest.approx(0.4) and model.omega == pytest.approx(0.15)
    link.stop(P.STOP_LOW_CONFIDENCE)
    assert mock.wait_for(lambda m: m.state == P.STATE_IDLE and not model.driving)
    assert model.v == 0.0 and model.last_command == f"stop({P.STOP_LOW_CONFIDENCE})"


def test_the_failsafe_halts_the_robot_when_the_host_goes_silent(robot):
    mock, link, model = robot
    link.drive(0.0, 0.0, 400, 1.0, True, True)
    assert mock.wait_for(lambda m: model.driving)
    link.close(send_stop=False)               # a dead host: no STOP, no more PING
    assert mock.wait_for(lambda m: m.state == P.STATE_FAILSAFE, timeout=3.0)
    assert not model.driving and model.failsafe_trips >= 1
    y = model.pose.y
    assert model.advance_to(model.t + 1.0).y == y
    assert math.isfinite(y) and y > 0.0
