"""The status reporter: the periodic status line, systemd's STATUS= and the readiness text.

Every ``daemon.status_interval_s`` :meth:`StatusReporter.emit` logs one
``key=value`` line on the ``kinect_nav.daemon.status`` logger (see
:mod:`.stats` for its keys) and sends a short ``STATUS=`` to systemd.
:meth:`StatusReporter.readiness` is the text of ``READY=1``: ``running: ...``
or ``degraded: ...`` naming what is down.
"""

from __future__ import annotations

import logging
import time
from typing import Optional

from kinect_nav.daemon.camera import CameraSupervisor
from kinect_nav.daemon.gcwatch import GcWatch
from kinect_nav.daemon.sdnotify import Notifier
from kinect_nav.daemon.stats import LoopStats
from kinect_nav.daemon.watchdog import LinkWatchdog

status_log = logging.getLogger("kinect_nav.daemon.status")


class StatusReporter:
    """Renders what the loop, the camera and the link count (see the module docstring)."""

    def __init__(self, stats: LoopStats, camera: CameraSupervisor, link: LinkWatchdog, notifier: Notifier,
                 interval_s: float, gcwatch: Optional[GcWatch] = None):
        self.stats = stats
        self.gcwatch = gcwatch
        self.camera = camera
        self.link = link
        self.notifier = notifier
        self.interval_s = interval_s
        self._next = time.monotonic() + interval_s

    def camera_text(self) -> str:
        return "ok" if self.camera.is_up else "reopening"

    def readiness(self) -> str:
        degraded = []
        if not self.camera.is_up:
            degraded.append("camera not open (retrying, robot stopped)")
        if not self.link.up:
            degraded.append(f"motor link {self.link.port} down (retrying, robot stopped)")
        if degraded:
            return "degraded: " + "; ".join(degraded)
        return f"running: camera {self.camera.config.capture.backend}, motor link {self.link.port}"

    def dropped(self) -> int:
        """Frames never processed: overtaken in the source or in the hand-off."""
        cap = self.camera.stats()
        return (cap.dropped if cap is not None else 0) + self.camera.handoff.dropped

    def due(self, now: float) -> bool:
        return now >= self._next

    def emit(self, now: float) -> str:
        """Log the status line and send STATUS=; returns the line."""
        link_stats = self.link.link.stats() if self.link.link is not None else None
        line = self.stats.status_line(link_stats, self.link.up, self.dropped(), self.camera_text(), now,
                                      self.camera.frame_period_s(),
                                      gc_window=self.gcwatch.window() if self.gcwatch is not None else None)
        status_log.info("%s", line)
        self.notifier.status(self.stats.short_status(bool(self.link.up), self.camera_text()))
        self._next = now + self.interval_s
        return line
