"""The motion model: the documented steering law, exact arcs, STOP and the failsafe on both clocks."""

from __future__ import annotations

import math

import pytest

from firmware_io import protocol as P
from kinect_nav.sim.motion import RobotPose, SteeringLaw, Unicycle, arc, arc_about
from kinect_nav.sim.report import Footprint

LAW = SteeringLaw(speed_m_s=0.4, gain_heading=1.5, gain_offset=2.0, max_yaw_rate_rad_s=math.radians(30))


def drive(heading_rad=0.0, offset_m=0.0, speed_mm_s=400):
    return P.Drive(round(heading_rad * 1000), round(offset_m * 1000), speed_mm_s, 255, True, True)


def test_law_turns_toward_the_corridor_and_clips():
    v, w = LAW.command(0.1, 0.0, 1.0)
    assert v == pytest.approx(0.4) and w == pytest.approx(0.15)          # far end to the left: turn left
    assert LAW.command(0.0, -0.05, 1.0)[1] == pytest.approx(-0.1)        # centre line to the right: turn right
    assert LAW.command(1.0, 1.0, 1.0)[1] == pytest.approx(math.radians(30))
    assert LAW.command(-1.0, 0.0, 1.0)[1] == pytest.approx(-math.radians(30))
    assert LAW.command(0.0, 0.0, 0.25)[0] == pytest.approx(0.25)          # the DRIVE's speed limit caps v


def test_arc_is_exact():
    p = arc(RobotPose(0.0, 0.0, 0.0), 0.4, 0.0, 2.0)
    assert (p.x, p.y, p.yaw_rad) == pytest.approx((0.0, 0.8, 0.0))
    # a quarter circle to the left (radius 1 m): forward +Y ends pointing +X (left), at (1, 1)
    q = arc(RobotPose(0.0, 0.0, 0.0), 1.0, 1.0, math.pi / 2)
    assert (q.x, q.y, q.yaw_rad) == pytest.approx((1.0, 1.0, math.pi / 2))
    # many short steps give the same arc
    r = RobotPose(0.0, 0.0, 0.0)
    for _ in range(100):
        r = arc(r, 1.0, 1.0, math.pi / 200)
    assert (r.x, r.y) == pytest.approx((q.x, q.y), abs=1e-9)


def test_a_drive_holds_until_the_next_command_on_the_sim_clock():
    m = Unicycle(LAW, RobotPose(0.0, 0.0, 0.0))
    m.on_drive(drive(), t=123.0)              # lockstep: the controller's own time is ignored
    assert m.advance_to(0.1) == RobotPose(0.0, pytest.approx(0.04), 0.0)
    m.on_drive(drive(), t=0.0)
    assert m.advance_to(0.2).y == pytest.approx(0.08)
    assert m.commands == 2


def test_stop_halts_at_once_until_the_next_drive():
    m = Unicycle(LAW, RobotPose(0.0, 0.0, 0.0))
    m.on_drive(drive(heading_rad=0.1), 0.0)
    m.advance_to(0.1)
    m.on_stop(P.STOP_LOW_CONFIDENCE, 0.0)
    at_stop = m.advance_to(0.1)
    assert m.advance_to(5.0) == at_stop and not m.driving and m.v == 0.0
    m.on_drive(drive(), 0.0)
    assert m.advance_to(5.1).y > at_stop.y


def test_sim_clock_failsafe_halts_after_300ms_without_drive():
    m = Unicycle(LAW, RobotPose(0.0, 0.0, 0.0))
    m.on_drive(drive(), 0.0)
    p = m.advance_to(2.0)                     # no further command: the robot drives 0.3 s, then stops
    assert p.y == pytest.approx(0.4 * 0.3)
    assert m.failsafe_trips == 1 and not m.driving


def test_wall_failsafe_is_counted_but_moves_nothing_in_lockstep():
    m = Unicycle(LAW, RobotPose(0.0, 0.0, 0.0))
    m.on_drive(drive(), 0.0)
    m.on_failsafe(0.5)                        # a slow renderer on the wall clock
    assert m.advance_to(0.1).y == pytest.approx(0.04)
    assert m.wall_failsafes == 1 and m.failsafe_trips == 0


def test_free_running_model_follows_the_controller_clock_and_its_failsafe():
    m = Unicycle(LAW, RobotPose(0.0, 0.0, 0.0), lockstep=False)
    m.on_drive(drive(), 1.0)
    m.on_drive(drive(), 1.2)                  # integrated 1.0 -> 1.2 on the way
    assert m.pose.y == pytest.approx(0.08)
    m.on_failsafe(1.4)
    assert m.pose.y == pytest.approx(0.16) and not m.driving
    assert m.advance_to(3.0).y == pytest.approx(0.16)


def test_the_law_closes_a_damped_loop_from_an_offset_and_turned_start():
    # ideal estimates (heading = -yaw, offset = -x / cos yaw, recordings.md) at 10 Hz
    m = Unicycle(LAW, RobotPose(0.08, 0.0, math.radians(5)))
    xs = []
    for k in range(1, 201):
        p = m.pose
        m.on_drive(drive(-p.yaw_rad, -p.x / math.cos(p.yaw_rad)), 0.0)
        xs.append(m.advance_to(k * 0.1).x)
    assert abs(xs[-1]) < 0.002                                   # converged after 8 m
    assert min(xs) > -0.03                                       # well damped: a small overshoot only


def test_a_robot_turning_about_its_axle_swings_the_camera_not_about_it():
    """With the pivot (a differential drive's axle midpoint) d behind the camera, a turn on the spot
    moves the camera on a circle of radius d about the pivot; with d = 0 the camera stays where it
    is; driving straight, the two are the same."""
    start = RobotPose(0.1, 2.0, 0.0)
    turned = arc_about(start, 0.0, 1.0, math.pi / 2, pivot_behind_m=0.35)   # a quarter turn left, on the spot
    assert (turned.x, turned.y, turned.yaw_rad) == pytest.approx((0.1 + 0.35, 2.0 - 0.35, math.pi / 2))
    assert arc_about(start, 0.0, 1.0, 0.5) == arc(start, 0.0, 1.0, 0.5)
    assert arc_about(start, 0.4, 0.0, 1.0, 0.35) == RobotPose(0.1, pytest.approx(2.4), 0.0)
    # the model integrates about the pivot it is given
    m = Unicycle(LAW, start, pivot_behind_m=0.35)
    m.on_drive(drive(heading_rad=0.2), 0.0)
    p = m.advance_to(0.25)                                       # within the failsafe's 0.3 s
    want = arc_about(start, 0.4, 0.3, 0.25, 0.35)                # omega = 1.5 * 0.2
    assert (p.x, p.y, p.yaw_rad) == pytest.approx((want.x, want.y, want.yaw_rad))
    assert abs(p.x - arc(start, 0.4, 0.3, 0.25).x) > 0.02        # the camera swings out: d * omega * t


def test_the_trailing_body_swings_less_about_a_mid_body_axle():
    """The same turn back toward the centre line from 7 cm off and turned 5 degrees: about the
    camera, the footprint's rear corner on the outside of the turn swings out toward the row;
    about the footprint's middle it swings out less."""
    fp = Footprint(0.7, 0.5, 0.0)
    worst = {}
    for d in (0.0, 0.35):
        m = Unicycle(LAW, RobotPose(-0.07, 0.0, math.radians(-5)), pivot_behind_m=d)
        xs = []
        for k in range(1, 41):
            p = m.pose
            m.on_drive(drive(-p.yaw_rad, -p.x / math.cos(p.yaw_rad)), 0.0)
            p = m.advance_to(k * 0.1)
            xs.append(min(c[0] for c in fp.corners(p.x, p.y, p.yaw_rad)))
        worst[d] = min(xs)
    assert worst[0.35] > worst[0.0] + 0.01
