"""Logging for the daemon: one line per record on stderr, fit for journald.

Under systemd (``$JOURNAL_STREAM`` set: stderr is connected to the journal)
each line starts with an sd-daemon(3) priority prefix such as ``<6>`` so that
journald records the right level and no timestamp is printed (the journal
adds its own).  Elsewhere: ``2026-12-13T14:00:00.123Z INFO name: message``.
No colours, no multi-line records (a traceback is folded into one line).
"""

from __future__ import annotations

import logging
import os
import sys
import time

#: logging level -> syslog priority (sd-daemon(3))
_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3, logging.CRITICAL: 2}


def under_journald(env=None) -> bool:
    """True when stderr is the journal stream systemd set up (``$JOURNAL_STREAM`` = dev:inode)."""
    env = os.environ if env is None else env
    value = env.get("JOURNAL_STREAM", "")
    if not value or ":" not in value:
        return False
    try:
        dev, ino = (int(x) for x in value.split(":", 1))
        st = os.fstat(sys.stderr.fileno())
    except (ValueError, OSError, AttributeError):
        return False
    return st.st_dev == dev and st.st_ino == ino


class OneLineFormatter(logging.Formatter):
    def __init__(self, journald: bool):
        super().__init__()
        self.journald = journald

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.exc_info:
            msg += " | " + self.formatException(record.exc_info).replace("\n", " | ")
        msg = msg.replace("\n", " ")
        if self.journald:
            prio = _PRIORITY.get(record.levelno, 6 if record.levelno < logging.WARNING else 3)
            return f"<{prio}>{record.name}: {msg}"
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
        return f"{stamp}.{int(record.msecs):03d}Z {record.levelname} {record.name}: {msg}"


def setup_logging(level: str | int = "INFO", stream=None) -> None:
    """Replace the root handlers with one stderr handler in the daemon's format."""
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(OneLineFormatter(journald=under_journald()))
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    root.addHandler(handler)
    root.setLevel(logging.WARNING)
    logging.getLogger("kinect_nav").setLevel(level)
    # the link logs every controller state change at INFO (several a second when the policy
    # alternates DRIVE and STOP): in the journal only its warnings, unless debugging
    numeric = level if isinstance(level, int) else logging.getLevelName(level)
    logging.getLogger("firmware_io").setLevel(logging.DEBUG if numeric <= logging.DEBUG else logging.WARNING)
