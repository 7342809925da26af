"""The serial transport of the motor link: open a port by name, read it in a thread, write to it.

:class:`SerialTransport` knows nothing of packets.  :meth:`SerialTransport.connect`
opens the port (``serial.serial_for_url``: a device path, a pty path or a URL
such as ``loop://``) and returns a :class:`Connection`, whose reader thread
hands every chunk of bytes to ``on_bytes(connection, data, arrival)`` and the
first read error to ``on_error(connection, error)``; after either the error or
:meth:`Connection.close` it calls nothing more.  A lost connection is never
reused: the link opens a new one by name, so a device node that disappears
and reappears (or a re-pointed symlink) is picked up.

Errors at the boundary: an open that fails is :class:`PortUnavailable` (the
most specific OS reason in its text); a write that fails is :class:`LinkError`;
both ``raise ... from`` pyserial's exception.  No DTR/RTS ioctl is required (a
pty refuses them; pyserial's own attempt at open is tolerated).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional

from firmware_io.errors import LinkError, PortUnavailable

log = logging.getLogger(__name__)

#: how long a blocking read waits before checking whether the connection was closed
READ_POLL_S = 0.05


@dataclass(frozen=True)
class SerialSettings:
    """How to open the port (the ``serial`` section of the configuration, in pyserial's terms)."""

    port: str
    baudrate: int = 115200
    bytesize: int = 8
    parity: str = "N"
    stopbits: float = 1
    rtscts: bool = False
    exclusive: bool = True
    write_timeout_s: float = 0.5


def _os_reason(exc: BaseException) -> str:
    """The most specific text of an open failure (pyserial wraps the OSError)."""
    inner = exc.__context__ if isinstance(exc.__context__, OSError) else exc
    if isinstance(inner, OSError) and inner.strerror:
        return inner.strerror
    return str(exc)


class Connection:
    """One opened port and its reader thread (see the module docstring)."""

    def __init__(self, port, name: str, on_bytes: Callable[["Connection", bytes, float], None],
                 on_error: Callable[["Connection", Exception], None]):
        self._port = port
        self.name = name
        self._on_bytes = on_bytes
        self._on_error = on_error
        self._closed = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name=f"motorlink-reader:{name}", daemon=True)

    def start(self) -> "Connection":
        self._reader.start()
        return self

    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    def write(self, data: bytes) -> None:
        """Write ``data``; :class:`LinkError` if the port fails (or was closed)."""
        import serial

        try:
            self._port.write(data)
        except (serial.SerialException, OSError, TypeError, AttributeError, ValueError) as exc:
            raise LinkError(f"write failed: {exc}") from exc

    def close(self) -> None:
        """Stop the reader (no callback after this returns, unless called from the reader) and close the port."""
        if self._closed.is_set():
            return
        import serial

        self._closed.set()
        try:
            self._port.cancel_read()
        except (AttributeError, serial.SerialException, OSError):  # best effort: not every pyserial backend has it
            pass
        if self._reader.is_alive() and self._reader is not threading.current_thread():
            self._reader.join(1.0)
        try:
            self._port.close()
        except (serial.SerialException, OSError) as exc:  # a vanished device may fail to close
            log.debug("closing %s: %s", self.name, exc)

    def _read_loop(self) -> None:
        import serial

        port = self._port
        while not self._closed.is_set():
            try:
                waiting = port.in_waiting
                data = port.read(max(1, min(waiting, 4096)))
            except (serial.SerialException, OSError, TypeError, AttributeError, ValueError) as exc:
                if not self._closed.is_set():
                    self._on_error(self, LinkError(f"read failed: {exc}"))
                return
            if data and not self._closed.is_set():
                self._on_bytes(self, data, time.monotonic())


class SerialTransport:
    """Opens connections to one port name (see the module docstring)."""

    def __init__(self, settings: SerialSettings):
        if not settings.port:
            raise PortUnavailable("no serial port given")
        self.settings = settings

    @property
    def name(self) -> str:
        return self.settings.port

    def open_port(self):
        """The opened pyserial object (:class:`PortUnavailable` if it cannot be opened)."""
        import serial

        s = self.settings
        kwargs = dict(baudrate=s.baudrate, bytesize=s.bytesize, parity=s.parity, stopbits=s.stopbits,
                      rtscts=s.rtscts, dsrdtr=False, xonxoff=False, timeout=READ_POLL_S,
                      write_timeout=s.write_timeout_s)
        try:
            # every pyserial handler (device, loop://, socket://, rfc2217://) takes `exclusive`
            port = serial.serial_for_url(s.port, do_not_open=True, exclusive=s.exclusive, **kwargs)
            port.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortUnavailable(f"cannot open serial port {s.port}: {_os_reason(exc)}") from exc
        try:
            port.reset_input_buffer()
        except (serial.SerialException, OSError):  # pragma: no cover - tolerated
            pass
        return port

    def connect(self, on_bytes: Callable[[Connection, bytes, float], None],
                on_error: Callable[[Connection, Exception], None]) -> Connection:
        """Open the port and start reading it (:class:`PortUnavailable` if it cannot be opened)."""
        return Connection(self.open_port(), self.name, on_bytes, on_error).start()
