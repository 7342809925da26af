"""The ``sim`` capture backend: each frame rendered from the simulated robot's pose.

``capture.backend: sim`` (set by ``kinect-nav sim``, docs/sim.md).  ``open()``
loads the world (``capture.sim.world``, written by ``kinect-nav sim``), builds the
scene once and connects to the lock-step clock (``capture.sim.socket``).  Each
``read()`` asks the clock for the next frame's pose (the clock waits for the
previous frame's command and advances the simulated time by one period), then
renders the frame there.  ``read`` renders synchronously and ignores its
timeout: a slow renderer is a slow camera, not a failing one, and the simulated
time does not move while it renders.  When the clock says the run is over, or
goes away, ``read`` raises :class:`~kinect_nav.errors.EndOfStream` and the
daemon exits as at the end of a recording.

Frame timestamps are the simulated time (k / fps); ``arrival`` is the monotonic
clock when rendering finished.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Optional

from kinect_nav.capture.base import CaptureSource
from kinect_nav.errors import ConfigError, EndOfStream
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame
from kinect_nav.sim.clock import LockStepClient
from kinect_nav.sim.motion import RobotPose
from kinect_nav.sim.render import PoseRenderer
from kinect_nav.sim.world import SimWorld

log = logging.getLogger(__name__)


class SimSource(CaptureSource):
    backend = "sim"

    def __init__(self, world_path: str, socket_path: str, width: int = 640, height: int = 480,
                 step_timeout_s: float = 10.0, keep_all: bool = False):
        super().__init__()
        self.world_path = world_path
        self.socket_path = socket_path
        self.width, self.height = width, height
        self.keep_all = keep_all   # every frame is delivered anyway: lock-step never drops one
        self._client = LockStepClient(socket_path, step_timeout_s)
        self._renderer: Optional[PoseRenderer] = None
        self._next = 0

    @classmethod
    def from_config(cls, config, keep_all: bool = False) -> "SimSource":
        s = config.capture.sim
        for key, value in (("world", s.world), ("socket", s.socket)):
            if not value:
                raise ConfigError("<config>", f"capture.sim.{key}",
                                  "is empty: the sim backend runs under kinect-nav sim, which sets it")
        if not Path(s.socket).exists():
            raise ConfigError("<config>", "capture.sim.socket", f"{s.socket}: no such socket (is kinect-nav sim "
                                                                "running?)")
        return cls(s.world, s.socket, s.width, s.height, s.step_timeout_s, keep_all)

    def _render(self) -> PoseRenderer:
        if self._renderer is None:
            self._renderer = PoseRenderer(SimWorld.load(self.world_path), self.width, self.height)
        return self._renderer

    @property
    def calibration(self) -> Calibration:
        return self._render().calibration

    def _open(self) -> None:
        self._render()
        self._client.connect()
        log.info("sim capture: %s at %dx%d, clock %s", self.world_path, self.width, self.height, self.socket_path)

    def _read(self, timeout_s: float) -> Frame:
        reply = self._client.request(self._next)
        if reply.get("end"):
            raise EndOfStream(f"sim capture: the run is over ({reply['end']})")
        k = int(reply["step"])
        self._next = k + 1
        frame = self._render().frame(k, RobotPose(reply["x"], reply["y"], reply["yaw_rad"]), reply["t"])
        frame.arrival = time.monotonic()
        return frame

    def _close(self) -> None:
        self._client.close()
