"""The drive/stop mailbox of the motor link: what the daemon asked for, until the writer sends it.

One DRIVE slot and one STOP slot:

* a newer DRIVE replaces one not yet sent (counted as ``superseded``);
* a STOP discards a pending DRIVE (``superseded``) and replaces a pending STOP;
* a pending STOP is taken before a DRIVE queued after it;
* a DRIVE still unsent ``max_drive_age_s`` after it was queued (the
  controller's failsafe window, e.g. while reconnecting) is discarded as
  ``stale``; a STOP is delivered however late: stopping is always safe.

No lock of its own: :class:`~firmware_io.link.MotorLink` calls it with its lock held.
"""

from __future__ import annotations

import logging
from typing import Optional, Union

from firmware_io import protocol as P
from firmware_io.session import LinkCounters

log = logging.getLogger("firmware_io.link")


class CommandMailbox:
    """The two slots (see the module docstring)."""

    def __init__(self, counters: LinkCounters, max_drive_age_s: float):
        self.counters = counters
        self.max_drive_age_s = float(max_drive_age_s)
        self._drive: Optional[tuple[P.Drive, float]] = None
        self._stop: Optional[tuple[P.Stop, float]] = None

    def put(self, message: Union[P.Drive, P.Stop], now: float) -> None:
        if isinstance(message, P.Stop):
            if self._drive is not None:
                self.counters.superseded += 1
                self._drive = None
            if self._stop is not None:
                self.counters.superseded += 1
            self._stop = (message, now)
        else:
            if self._drive is not None:
                self.counters.superseded += 1
            self._drive = (message, now)

    def replace_all(self, stop: Optional[P.Stop], now: float) -> None:
        """Empty both slots (uncounted) and queue ``stop`` if given (closing)."""
        self._drive = None
        self._stop = None if stop is None else (stop, now)

    def take(self, now: float) -> Optional[Union[P.Drive, P.Stop]]:
        """The next command to send, or None (a stale DRIVE is dropped and counted)."""
        if self._stop is not None:
            message, _ = self._stop
            self._stop = None
            return message
        if self._drive is not None:
            drive, queued_at = self._drive
            self._drive = None
            if now - queued_at > self.max_drive_age_s:
                self.counters.stale += 1
                log.debug("discarding DRIVE queued %.0f ms ago", (now - queued_at) * 1000)
                return None
            return drive
        return None
