"""Frames of a :class:`~.world.SimWorld` rendered at any robot pose.

The synthetic greenhouse's renderer (kinect_nav.synth) does the work: the
scene's geometry, textures and polygons are built once, when the renderer is
made; each frame only ray-casts and rasterises from the new pose and applies
the Kinect sensor models (colour noise, auto-exposure, structured-light depth).
Frames are TUM-style: depth registered to colour in metres, one render per frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame
from kinect_nav.sim.motion import RobotPose
from kinect_nav.sim.world import SimWorld
from kinect_nav.synth import scenarios as SC
from kinect_nav.synth.suite import FrameRenderer
from kinect_nav.synth.truth import Pose


class _PoseFrames(FrameRenderer):
    """The synth renderer with its poses set per frame; timestamps are the caller's (any scenario name)."""

    def timestamp(self, i: int) -> float:
        return 0.0


class PoseRenderer:
    """``frame(k, pose, t)``: frame k of the run, seen from ``pose`` at simulated time ``t``."""

    def __init__(self, world: SimWorld, width: int = 640, height: int = 480):
        self.world = world
        intr = TUM_DEFAULT_INTRINSICS.scaled(width, height)

        def span(n, mount, rng):
            # where the sensor will be (the scene's level of detail follows it)
            return [Pose(world.start_x, world.start_y, world.start_yaw_rad, mount),
                    Pose(0.0, min(world.goal_y, world.scene.row_end), 0.0, mount)]

        # positive=False: the world sets the rows' extent itself, the synth renderer must not lengthen them;
        # continuous (where the synth tree has it): auto-exposure follows with lag, as on a drive
        extra = {"continuous": True} if "continuous" in {f.name for f in dataclasses.fields(SC.Scenario)} else {}
        scenario = SC.Scenario(world.name, world.family, "simulated row", scene=world.scene, mount=world.mount,
                               poses=span, depth=world.depth, colour=world.colour, positive=False,
                               exposure_jitter=world.exposure_jitter, wb_jitter=world.wb_jitter, **extra)
        self._fr = _PoseFrames(scenario, world.seed, "tum", 2, color_intrinsics=intr)
        self.calibration: Calibration = self._fr.calibration

    def frame(self, k: int, pose: RobotPose, t: float) -> Frame:
        fr = self._fr
        p = Pose(pose.x, pose.y, pose.yaw_rad, self.world.mount)
        if hasattr(fr, "render_pose"):      # the synth renderer's own entry point for any pose
            out = fr.render_pose(p, k)
        else:
            if len(fr.poses) <= k:
                fr.poses.extend([None] * (k + 1 - len(fr.poses)))
            fr.poses[k] = p
            out = fr.frame(k)
            fr.poses[k] = None
        return Frame(index=k, timestamp=float(t), color=out["color"], depth=out["depth"].astype(np.float32),
                     accel=out["accel"], depth_timestamp=float(t), source=f"sim:{k}")
