"""sd_notify(3), written by hand: readiness, watchdog and status for systemd.

The protocol is stable and tiny (systemd's "Interface Portability and
Stability" promise): the service manager passes the path of an ``AF_UNIX``
datagram socket in ``$NOTIFY_SOCKET``; the service sends newline-separated
``KEY=VALUE`` assignments in one datagram each time, e.g. ``READY=1``,
``WATCHDOG=1``, ``STATUS=...``, ``STOPPING=1``.  A path starting with ``@`` is
in the Linux abstract namespace (the ``@`` becomes a NUL byte).

``$WATCHDOG_USEC`` (microseconds) asks for ``WATCHDOG=1`` at least that often;
it applies only to the process named by ``$WATCHDOG_PID`` when that is set.
:meth:`Notifier.watchdog_due` paces pings at half the interval, as
sd_watchdog_enabled(3) recommends.

Without ``$NOTIFY_SOCKET`` (not under systemd, or ``Type=simple``) every call
is a cheap no-op.  The socket is non-blocking: a full receive queue (EAGAIN)
or a missing receiver loses that message, it never stalls the caller.  A
failed send is logged once at warning level and never raised: notification
must not break the navigation loop.

>>> n = Notifier.from_environment()
>>> n.ready(status="camera and link open")
>>> if n.watchdog_due(): n.watchdog()
"""

from __future__ import annotations

import logging
import os
import socket
import time
from typing import Mapping, Optional

log = logging.getLogger(__name__)


def _address(path: str) -> str | bytes:
    """The sockaddr for ``$NOTIFY_SOCKET``: ``@name`` is the abstract namespace."""
    if path.startswith("@"):
        return b"\0" + path[1:].encode()
    return path


def watchdog_interval_s(env: Mapping[str, str], pid: Optional[int] = None) -> Optional[float]:
    """The watchdog interval systemd asks this process for, in seconds, or None.

    None when ``$WATCHDOG_USEC`` is unset, not a positive integer, or when
    ``$WATCHDOG_PID`` names another process (sd_watchdog_enabled(3)).
    """
    raw = env.get("WATCHDOG_USEC", "")
    try:
        usec = int(raw)
    except ValueError:
        return None
    if usec <= 0:
        return None
    wpid = env.get("WATCHDOG_PID", "")
    if wpid:
        try:
            if int(wpid) != (os.getpid() if pid is None else pid):
                return None
        except ValueError:
            return None
    return usec / 1e6


class Notifier:
    """Sends sd_notify messages over ``$NOTIFY_SOCKET`` (a no-op without one)."""

    def __init__(self, socket_path: Optional[str] = None, watchdog_s: Optional[float] = None):
        self.socket_path = socket_path or None
        #: the interval systemd asked for (seconds), None when no watchdog is set
        self.watchdog_s = watchdog_s
        self.sent = 0
        self.errors = 0
        self.watchdog_pings = 0
        self._last_watchdog = -float("inf")
        self._sock: Optional[socket.socket] = None
        self._warned = False
        if self.socket_path:
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                # never block the frame loop: a receiver that does not drain its queue
                # (EAGAIN) costs a lost message, not a hung robot
                self._sock.setblocking(False)
            except OSError as exc:  # pragma: no cover - AF_UNIX always exists on Linux
                log.warning("cannot create the notify socket: %s", exc)
                self._sock = None

    @classmethod
    def from_environment(cls, env: Optional[Mapping[str, str]] = None, unset: bool = False) -> "Notifier":
        """A notifier for ``$NOTIFY_SOCKET``/``$WATCHDOG_USEC``/``$WATCHDOG_PID``.

        ``unset=True`` removes the variables from ``os.environ`` afterwards, so
        child processes do not inherit them (sd_notify's ``unset_environment``).
        """
        env = os.environ if env is None else env
        n = cls(env.get("NOTIFY_SOCKET") or None, watchdog_interval_s(env))
        if unset and env is os.environ:
            for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
                os.environ.pop(key, None)
        return n

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, **fields: object) -> bool:
        """Send ``KEY=VALUE`` lines (keyword names are upper-cased); True if sent.

        Newlines inside a value would start a new assignment, so they are
        replaced by spaces.
        """
        if self._sock is None:
            return False
        lines = []
        for key, value in fields.items():
            text = str(value).replace("\n", " ")
            lines.append(f"{key.upper()}={text}")
        data = ("\n".join(lines) + "\n").encode("utf-8", "replace")
        try:
            self._sock.sendto(data, _address(self.socket_path))
        except OSError as exc:
            self.errors += 1
            if not self._warned:
                self._warned = True
                log.warning("sd_notify to %s failed: %s (further failures are not logged)",
                            self.socket_path, exc)
            return False
        self.sent += 1
        return True

    def ready(self, status: Optional[str] = None) -> bool:
        fields: dict[str, object] = {"READY": 1}
        if status:
            fields["STATUS"] = status
        fields["MAINPID"] = os.getpid()
        return self.notify(**fields)

    def status(self, text: str) -> bool:
        return self.notify(STATUS=text)

    def reloading(self) -> bool:
        # MONOTONIC_USEC is required by Type=notify-reload (systemd 253+), harmless before
        return self.notify(RELOADING=1, MONOTONIC_USEC=int(time.clock_gettime(time.CLOCK_MONOTONIC) * 1e6))

    def stopping(self, status: Optional[str] = None) -> bool:
        fields: dict[str, object] = {"STOPPING": 1}
        if status:
            fields["STATUS"] = status
        return self.notify(**fields)

    @property
    def last_watchdog(self) -> float:
        """time.monotonic of the last WATCHDOG=1 sent (-inf before the first)."""
        return self._last_watchdog

    def watchdog_due(self, now: Optional[float] = None) -> bool:
        """True when a watchdog ping is due (half the interval since the last one)."""
        if self._sock is None or self.watchdog_s is None:
            return False
        now = time.monotonic() if now is None else now
        return now - self._last_watchdog >= self.watchdog_s / 2.0

    def watchdog(self, now: Optional[float] = None) -> bool:
        """Send ``WATCHDOG=1`` (call only when the loop is demonstrably healthy)."""
        now = time.monotonic() if now is None else now
        ok = self.notify(WATCHDOG=1)
        if ok:
            self._last_watchdog = now
            self.watchdog_pings += 1
        return ok

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
