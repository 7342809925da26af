"""What a run publishes for Foxglove: an MCAP log and a live WebSocket view (shared/specs/telemetry.md §2).

>>> tele = open_telemetry(config.telemetry, daemon=True)   # NullTelemetry when both outputs are off
>>> tele.frame(frame, result, calibration)                 # never blocks (daemon): queued, dropped when full
>>> tele.command(command)                                  # every DRIVE/STOP (daemon)
>>> tele.status(status_line)                               # the daemon's status line
>>> tele.close()

The encoder runs on its own thread (:mod:`.publisher`); the detection thread only
puts references in a bounded queue.  The channels, schemas and log times are those
of the spec; docs/telemetry.md tells how to open them in Foxglove.
"""

from __future__ import annotations

import logging
from typing import Any, Optional

from kinect_nav.errors import ConfigError, UsageError

log = logging.getLogger(__name__)

EXTRA_HINT = "needs the 'foxglove' extra: pip install 'kinect-nav[foxglove]'"
DEFAULT_HOST = "127.0.0.1"


def parse_live(text: str, source: str = "--live", key: str = "") -> tuple[str, int]:
    """``[HOST:]PORT`` to (host, port); the host defaults to loopback. Port 0: any free port.

    A malformed value is a ConfigError naming ``source`` (the flag, or the file) and ``key``.
    """
    host, sep, port = str(text).rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    host = host.strip("[]") or DEFAULT_HOST
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not 0 <= p <= 65535:
        raise ConfigError(source, key, f"{text!r} is not [HOST:]PORT (a port 0..65535)")
    return host, p


def require_foxglove(what: str) -> None:
    """Raise a one-line UsageError (exit 2) naming the extra when foxglove-sdk is missing."""
    try:
        import foxglove  # noqa: F401
    except ImportError as exc:
        raise UsageError(f"{what} {EXTRA_HINT}") from exc


class NullTelemetry:
    """Telemetry switched off: every call is a no-op."""

    enabled = False
    url: Optional[str] = None

    def frame(self, frame: Any, result: Any, calibration: Any = None, log_time_ns: Optional[int] = None) -> None:
        pass

    def command(self, command: Any, log_time_ns: Optional[int] = None) -> None:
        pass

    def status(self, line: str, log_time_ns: Optional[int] = None) -> None:
        pass

    def close(self) -> None:
        pass

    def stats(self) -> dict:
        return {}


def open_telemetry(tcfg: Any, *, daemon: bool, calibration: Any = None, lossless: bool = False,
                   url_stream: Any = None):
    """The outputs ``tcfg`` (a TelemetryConfig) asks for, started; NullTelemetry when none.

    ``daemon``: rotate the MCAP file by size and publish the daemon's channels.
    ``lossless``: wait for the encoder instead of dropping frames (an offline replay).
    ``url_stream``: where the ``ws://HOST:PORT`` line goes once the server listens (stderr).
    """
    if not tcfg.mcap and not tcfg.live:
        return NullTelemetry()
    require_foxglove("--live" if tcfg.live else "--mcap")
    from kinect_nav.telemetry.publisher import Telemetry

    return Telemetry(tcfg, daemon=daemon, calibration=calibration, lossless=lossless, url_stream=url_stream)
