"""The link watchdog: is the motor link up, and is its writer being served?

:class:`LinkWatchdog` owns the daemon's :class:`~kinect_nav.daemon.contracts.Link`:
it starts it (``start(require_port=False)``: a controller absent at start is
retried by the link with back-off, the robot is held stopped by the
controller's failsafe meanwhile), notices when it goes up or down (one
WARNING each way), and tells the loop whether its writer thread is alive:
when connected the writer sends at least a PING every 100 ms, so no packet
for :data:`LINK_STALL_S` means it is wedged and systemd's watchdog must not
be fed.
"""

from __future__ import annotations

import logging
import time
from typing import Callable, Optional

from kinect_nav.daemon.contracts import Link

log = logging.getLogger("kinect_nav.daemon.loop")

#: with the link connected, its writer sends at least a PING every 100 ms; no
#: packet for this long means the writer is wedged and the watchdog is withheld
LINK_STALL_S = 2.0


class LinkWatchdog:
    """The link, its up/down transitions and its liveness (see the module docstring)."""

    def __init__(self, factory: Callable[[object], Link], serial_cfg):
        self.factory = factory
        self.serial_cfg = serial_cfg
        self.link: Optional[Link] = None
        self.up: Optional[bool] = None
        self._sent = -1
        self._sent_at = time.monotonic()

    @property
    def port(self) -> str:
        return self.serial_cfg.port

    def start(self) -> None:
        self.link = self.factory(self.serial_cfg)
        self.link.start(require_port=False)
        self.up = self.link.connected

    def restart(self, serial_cfg) -> None:
        """New serial settings (SIGHUP): close the old link without STOP, open the new one."""
        if self.link is not None:
            self.link.close(send_stop=False)
        self.serial_cfg = serial_cfg
        self.start()

    def changed(self) -> bool:
        """Check the link's state; True (after logging it) when it went up or down since the last check."""
        up = self.link is not None and self.link.connected
        if up == self.up:
            return False
        if up:
            log.warning("motor link %s up", self.port)
        else:
            log.warning("motor link %s down: the link reconnects with back-off", self.port)
        self.up = up
        return True

    def served(self, now: float) -> bool:
        """The link's writer is alive: when connected it sends at least a PING every 100 ms."""
        if self.link is None:
            return False
        sent = self.link.counters().sent
        if sent != self._sent:
            self._sent = sent
            self._sent_at = now
            return True
        if not self.link.connected:
            return True  # reconnecting with back-off: nothing to send, nothing wedged
        return now - self._sent_at < LINK_STALL_S

    def flush(self, queued: int, timeout_s: float) -> None:
        """Let the link send the last commands (``queued`` in all) before close() replaces them with STOP(shutdown)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.link is not None and self.link.connected:
            c = self.link.counters()
            if c.sent_drive + c.sent_stop + c.superseded + c.stale >= queued:
                return
            time.sleep(0.005)

    def close(self) -> None:
        """STOP(shutdown) and close (the link waits briefly for the STOP's ACK)."""
        if self.link is not None:
            self.link.close()
