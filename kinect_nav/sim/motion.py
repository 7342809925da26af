"""The robot's motion: a unicycle driven by the DRIVE commands the mock controller accepts.

Steering law (:class:`SteeringLaw`), applied to each DRIVE (motor-link.md:
heading and offset positive toward the robot's left)::

    v     = min(speed_m_s, DRIVE speed_limit)                    forward speed (m/s)
    omega = clip(gain_heading * heading + gain_offset * offset,   yaw rate (rad/s, + = left)
                 -max_yaw_rate, +max_yaw_rate)

held until the next command.  With heading ~ -yaw and offset ~ -x near the centre
line this is a damped second-order loop: omega_n^2 = v * gain_offset,
2 zeta omega_n = gain_heading (defaults 1.5 and 2.0 at 0.4 m/s: omega_n = 0.89
rad/s, zeta = 0.84).  A STOP halts the robot at once (v = omega = 0) until the next
DRIVE; so does the failsafe (no DRIVE for ``FAILSAFE_S`` = 0.3 s).

The pose (:class:`RobotPose`) is the colour camera's position on the floor and the
robot's heading in the greenhouse frame (X left, Y along the corridor; yaw turned
left of +Y; forward = (sin yaw, cos yaw)).  The robot turns about a point
``pivot_behind_m`` behind the camera along its heading (``capture.sim.pivot_behind_camera_m``:
a differential drive's axle midpoint; 0, the default, turns it about the camera
itself, its body trailing behind).  Over an interval with constant (v, omega) that
point moves on the exact arc at forward speed v, and the camera stays
``pivot_behind_m`` ahead of it (:func:`arc_about`).

Clocks (:class:`Unicycle`): in ``lockstep`` mode the model has its own simulated
clock, advanced only by :meth:`Unicycle.advance_to` (the lock-step clock,
:mod:`.clock`); a command takes effect at the simulated time it arrives, and the
failsafe is evaluated on simulated time.  The controller's wall-clock failsafe is
then counted (``wall_failsafes``) but moves nothing: wall time does not exist in
the simulation, and a slow renderer must not stop the robot.  Without
``lockstep`` the model follows the controller's own clock (the ``t`` of each hook)
and the wall-clock failsafe halts it.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from firmware_io.mock import FAILSAFE_S


@dataclass(frozen=True)
class SteeringLaw:
    speed_m_s: float = 0.4
    gain_heading: float = 1.5
    gain_offset: float = 2.0
    max_yaw_rate_rad_s: float = math.radians(30.0)

    @staticmethod
    def from_config(sim_cfg) -> "SteeringLaw":
        return SteeringLaw(sim_cfg.speed_m_s, sim_cfg.gain_heading, sim_cfg.gain_offset,
                           math.radians(sim_cfg.max_yaw_rate_deg_s))

    def command(self, heading_rad: float, offset_m: float, speed_limit_m_s: float) -> tuple[float, float]:
        """(v m/s, omega rad/s) for one DRIVE."""
        v = max(0.0, min(self.speed_m_s, speed_limit_m_s))
        w = self.gain_heading * heading_rad + self.gain_offset * offset_m
        return v, max(-self.max_yaw_rate_rad_s, min(self.max_yaw_rate_rad_s, w))


@dataclass(frozen=True)
class RobotPose:
    x: float
    y: float
    yaw_rad: float


def arc(pose: RobotPose, v: float, omega: float, dt: float) -> RobotPose:
    """The pose after ``dt`` seconds at constant forward speed ``v`` and yaw rate ``omega``."""
    y0 = pose.yaw_rad
    y1 = y0 + omega * dt
    if abs(omega * dt) < 1e-9:
        return RobotPose(pose.x + v * dt * math.sin(y0), pose.y + v * dt * math.cos(y0), y1)
    r = v / omega
    return RobotPose(pose.x + r * (math.cos(y0) - math.cos(y1)), pose.y + r * (math.sin(y1) - math.sin(y0)), y1)


def arc_about(pose: RobotPose, v: float, omega: float, dt: float, pivot_behind_m: float = 0.0) -> RobotPose:
    """The camera's pose after ``dt`` seconds where the robot turns about a point ``pivot_behind_m``
    behind the camera (that point on the arc of :func:`arc`, the camera ahead of it)."""
    if pivot_behind_m == 0.0:
        return arc(pose, v, omega, dt)
    d = pivot_behind_m
    s0, c0 = math.sin(pose.yaw_rad), math.cos(pose.yaw_rad)
    p = arc(RobotPose(pose.x - d * s0, pose.y - d * c0, pose.yaw_rad), v, omega, dt)
    return RobotPose(p.x + d * math.sin(p.yaw_rad), p.y + d * math.cos(p.yaw_rad), p.yaw_rad)


class Unicycle:
    """The robot under the mock controller (a ``firmware_io.mock.MotionModel``; see the module docstring).

    ``commands`` counts the DRIVE and STOP packets received (the host sends one per
    frame); :meth:`wait_for_commands` lets the lock-step clock wait for a frame's command.
    """

    def __init__(self, law: SteeringLaw, start: RobotPose, lockstep: bool = True, pivot_behind_m: float = 0.0):
        self.law = law
        self.lockstep = lockstep
        self.pivot_behind_m = float(pivot_behind_m)
        self._cond = threading.Condition()
        self.pose = start
        self.t = 0.0
        self.v = 0.0
        self.omega = 0.0
        self.driving = False
        self.last_command = "none"
        self._last_drive_t = -math.inf
        self.commands = 0
        self.failsafe_trips = 0      # on the model's own clock
        self.wall_failsafes = 0      # the controller's wall-clock failsafe (lockstep: counted only)

    # ---------------------------------------------------------------- MotionModel hooks
    def on_drive(self, drive, t: float) -> None:
        v, w = self.law.command(drive.heading_mrad / 1000.0, drive.offset_mm / 1000.0,
                                drive.speed_limit_mm_s / 1000.0)
        with self._cond:
            if not self.lockstep:
                self._advance(t)
            self.v, self.omega, self.driving = v, w, True
            self._last_drive_t = self.t
            self.last_command = "drive"
            self.commands += 1
            self._cond.notify_all()

    def on_stop(self, reason: int, t: float) -> None:
        with self._cond:
            if not self.lockstep:
                self._advance(t)
            self._halt()
            self.last_command = f"stop({reason})"
            self.commands += 1
            self._cond.notify_all()

    def on_failsafe(self, t: float) -> None:
        with self._cond:
            if self.lockstep:
                self.wall_failsafes += 1
                return
            self._advance(t)
            if self.driving:
                self.failsafe_trips += 1
            self._halt()
            self.last_command = "failsafe"

    # ---------------------------------------------------------------- the clock
    def advance_to(self, t: float) -> RobotPose:
        """Integrate the motion up to time ``t`` (the failsafe applies on the way); the new pose."""
        with self._cond:
            self._advance(t)
            return self.pose

    def wait_for_commands(self, count: int, timeout_s: float) -> bool:
        """Block until at least ``count`` commands have arrived, or ``timeout_s`` (wall clock)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self.commands < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def snapshot(self) -> dict:
        with self._cond:
            p = self.pose
            return {"t": self.t, "x": p.x, "y": p.y, "yaw_rad": p.yaw_rad, "v": self.v, "omega": self.omega,
                    "driving": self.driving, "command": self.last_command}

    # ---------------------------------------------------------------- internals (lock held)
    def _halt(self) -> None:
        self.v = self.omega = 0.0
        self.driving = False

    def _advance(self, t: float) -> None:
        if t <= self.t:
            return
        if self.driving and t - self._last_drive_t >= FAILSAFE_S:
            trip = max(self.t, self._last_drive_t + FAILSAFE_S)
            self.pose = arc_about(self.pose, self.v, self.omega, trip - self.t, self.pivot_behind_m)
            self.t = trip
            self.failsafe_trips += 1
            self._halt()
            self.last_command = "failsafe"
        if self.driving:
            self.pose = arc_about(self.pose, self.v, self.omega, t - self.t, self.pivot_behind_m)
        self.t = t
