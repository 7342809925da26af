"""The lock-step clock between the simulated controller and the sim capture backend.

The ``kinect-nav sim`` process owns the simulated robot (:class:`~.motion.Unicycle`,
fed by the mock controller) and serves this clock on a Unix socket; the daemon's
``sim`` capture backend is its only client.  One JSON line each way per frame::

    capture -> clock   {"frame": k}
    clock -> capture   {"step": k, "t": k/fps, "x": ..., "y": ..., "yaw_rad": ..., "end": null}

Before answering request k (k > 0) the clock waits until the controller has
received the host's command for the previous frame (a DRIVE or STOP: the daemon
sends one per frame), at most ``step_timeout_s`` of wall time; then it advances
the simulated time by one frame period, integrating that command, and answers
with the pose.  Frame k is therefore rendered at the pose after k periods of
integrated commands however long rendering and detection take.  Request 0 waits
for the host's first packet (the link is up) instead.

``end`` is set (and stays set) once the run is over: the goal reached, the robot
standing still for ``end_after_stop_s``, the end wall hit, or the time limit; the
capture backend then ends the stream and the daemon exits as at the end of a
recording.  Every step is appended to ``samples`` (the trajectory of the report).
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
from typing import Callable, Optional

from kinect_nav.errors import DeviceLost, EndOfStream
from kinect_nav.sim.motion import Unicycle
from kinect_nav.sim.report import Footprint, RunEnd
from kinect_nav.sim.world import SimWorld

log = logging.getLogger(__name__)

#: the client waits this much longer than the clock's own step timeout
CLIENT_SLACK_S = 30.0


class LockStepClock:
    """The server side (see the module docstring); ``start()`` / ``close()``."""

    def __init__(self, path: str, model: Unicycle, world: SimWorld, fps: float, footprint: Footprint,
                 step_timeout_s: float, end_after_stop_s: float, time_limit_s: float,
                 host_seen: Callable[[], bool]):
        self.path = path
        self.model = model
        self.world = world
        self.dt = 1.0 / fps
        self.footprint = footprint
        self.step_timeout_s = step_timeout_s
        self.end_after_stop_s = end_after_stop_s
        self.time_limit_s = time_limit_s
        self.host_seen = host_seen
        self.samples: list[dict] = []
        self.missed_commands = 0
        self.end: Optional[RunEnd] = None
        self.finished = threading.Event()
        self._step = 0
        self._commands_seen = 0
        self._stopped_since: Optional[float] = None
        self._sock: Optional[socket.socket] = None
        self._thread: Optional[threading.Thread] = None
        self._closing = False

    def start(self) -> "LockStepClock":
        if os.path.exists(self.path):
            os.unlink(self.path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.bind(self.path)
        self._sock.listen(1)
        self._sock.settimeout(0.2)
        self._thread = threading.Thread(target=self._serve, name="sim-clock", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._closing = True
        if self._thread is not None:
            self._thread.join(2.0)
        if self._sock is not None:
            self._sock.close()
        try:
            os.unlink(self.path)
        except OSError:
            pass

    # ---------------------------------------------------------------- serving
    def _serve(self) -> None:
        while not self._closing:
            try:
                conn, _ = self._sock.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            with conn:
                conn.settimeout(None)
                reader = conn.makefile("r", encoding="utf-8")
                for line in reader:
                    if self._closing:
                        return
                    try:
                        json.loads(line)
                    except ValueError:
                        log.warning("sim clock: malformed request %r", line[:80])
                        break
                    reply = self.step()
                    try:
                        conn.sendall((json.dumps(reply) + "\n").encode("utf-8"))
                    except OSError:
                        break

    def step(self) -> dict:
        """Wait for the previous frame's command, advance one period, return the pose (see above)."""
        if self.end is not None:
            return self._reply()
        if self._step == 0:
            deadline = time.monotonic() + self.step_timeout_s
            while not self.host_seen() and time.monotonic() < deadline:
                time.sleep(0.005)
        else:
            want = self._commands_seen + 1
            if not self.model.wait_for_commands(want, self.step_timeout_s):
                self.missed_commands += 1
                log.warning("sim clock: no command for frame %d within %.1f s; the clock goes on",
                            self._step - 1, self.step_timeout_s)
        self._commands_seen = self.model.commands
        t = self._step * self.dt
        self.model.advance_to(t)
        snap = self.model.snapshot()
        snap["step"] = self._step
        self.samples.append(snap)
        self._check_end(snap)
        reply = self._reply()
        self._step += 1
        return reply

    def _reply(self) -> dict:
        s = dict(self.samples[-1]) if self.samples else {}
        s["end"] = None if self.end is None else self.end.value
        return s

    def _check_end(self, s: dict) -> None:
        w = self.world
        moving = s["v"] > 0.0
        if moving:
            self._stopped_since = None
        elif self._stopped_since is None:
            self._stopped_since = s["t"]
        front = self.footprint.front_y(s["x"], s["y"], s["yaw_rad"])
        if s["y"] >= w.goal_y and not w.row_end:
            self.end = RunEnd.GOAL
        elif front >= w.end_wall_y:
            self.end = RunEnd.WALL
        elif self._stopped_since is not None and s["t"] - self._stopped_since >= self.end_after_stop_s:
            self.end = RunEnd.STOOD_STILL
        elif s["t"] >= self.time_limit_s:
            self.end = RunEnd.TIME_LIMIT
        if self.end is not None:
            log.info("sim clock: run over at t = %.1f s (%s)", s["t"], self.end.value)
            self.finished.set()


class LockStepClient:
    """The capture side: ``request(k)`` returns the clock's reply for frame k.

    A clock that went away (the simulation ended) is the end of the stream.
    """

    def __init__(self, path: str, step_timeout_s: float):
        self.path = path
        self.timeout_s = step_timeout_s + CLIENT_SLACK_S
        self._sock: Optional[socket.socket] = None
        self._reader = None

    def connect(self) -> None:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            s.connect(self.path)
        except OSError as exc:
            s.close()
            raise DeviceLost(f"sim capture: cannot reach the simulation clock at {self.path}: {exc}") from exc
        s.settimeout(self.timeout_s)
        self._sock = s
        self._reader = s.makefile("r", encoding="utf-8")

    def request(self, frame: int) -> dict:
        try:
            self._sock.sendall((json.dumps({"frame": frame}) + "\n").encode("utf-8"))
            line = self._reader.readline()
        except socket.timeout as exc:
            raise DeviceLost(f"sim capture: the simulation clock did not answer within {self.timeout_s:.0f} s") \
                from exc
        except OSError as exc:
            raise EndOfStream(f"sim capture: the simulation clock went away ({exc})") from exc
        if not line:
            raise EndOfStream("sim capture: the simulation clock went away")
        return json.loads(line)

    def close(self) -> None:
        for c in (self._reader, self._sock):
            if c is not None:
                try:
                    c.close()
                except OSError:
                    pass
        self._reader = self._sock = None
