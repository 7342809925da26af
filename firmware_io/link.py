"""The host end of the motor-controller link (shared/specs/motor-link.md).

:class:`MotorLink` owns a serial port opened with ``serial.serial_for_url``
(a device path, a pty path or a URL such as ``loop://`` all work) and two
threads: a *writer* that sends commands, PINGs, tracks ACK deadlines and
reconnects, and a *reader* that decodes ACK and STATUS packets.  The caller's
thread never blocks on the link.

Public API (what the daemon calls)::

    from firmware_io.link import MotorLink

    link = MotorLink("/dev/motor-controller")       # or MotorLink.from_config(cfg.serial)
    link.start()                                     # opens the port (PortUnavailable if it cannot)
    link.drive(heading_rad, offset_m, speed_limit_mm_s, confidence, left_seen, right_seen)
    link.stop(reason)                                # protocol.STOP_* (0 requested .. 4 low confidence)
    link.status                                      # StatusReport(status, seq, received_at, age_s) or None
    link.connected                                   # bool: port open and not declared lost
    link.stats()                                     # LinkStats, a frozen snapshot
    link.close()                                     # sends STOP(shutdown), closes the port

    with MotorLink(port) as link: ...               # start() / close()

Behaviour:

* ``drive()``/``stop()`` only put the message in a mailbox and return.  The
  mailbox has one DRIVE slot (a newer DRIVE replaces one not yet sent; counted
  as ``superseded``) and one STOP slot (a STOP discards a pending DRIVE; a
  pending STOP is sent before a DRIVE queued after it).  A DRIVE still unsent
  after the controller's failsafe window (0.3 s, e.g. while reconnecting) is
  discarded as ``stale``; a STOP is delivered however late.
* Every packet gets the next seq (0..255, wrapping) and must be ACKed within
  ``ack_timeout_s`` (50 ms), else it counts as ``missed``; an ACK arriving later
  is counted as ``late_acks`` and does not undo the miss.  ACK results 1
  (rejected, e-stop) and 2 (unknown type) count as acknowledged and in
  ``rejected``/``unknown_type``.
* A PING is sent whenever nothing was sent for ``ping_interval_s`` (100 ms).
* ``missed_acks_lost`` (5) consecutive misses, or any serial error, is a lost
  link: the port is closed and reopened after 0.5 s, doubling to 5 s while
  reopening fails or the reopened link never sees an ACK; each successful
  reopen counts in ``reconnects``.  The path is reopened by name, so a device
  node that disappears and reappears (or a re-pointed symlink) is picked up.
* ``close()`` sends STOP(3 shutdown) and waits up to ``ack_timeout_s`` for its ACK.
* Every timeout uses ``time.monotonic``.  No DTR/RTS ioctl is required (a
  pty refuses them; pyserial's own attempt at open is tolerated).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
import dataclasses
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, Optional

from firmware_io import protocol as P
from firmware_io.errors import EncodeError, LinkError, PortUnavailable

log = logging.getLogger(__name__)

#: A DRIVE not sent within this long is no longer the host's intent (the
#: controller's failsafe window): it is discarded rather than sent late.  A
#: STOP is always delivered, however late: stopping is always safe.
COMMAND_MAX_AGE_S = 0.3


@dataclass(frozen=True)
class StatusReport:
    """The latest STATUS from the controller and when it arrived (``time.monotonic``)."""

    status: P.Status
    seq: int
    received_at: float

    @property
    def age_s(self) -> float:
        return time.monotonic() - self.received_at

    @property
    def state(self) -> int:
        return self.status.state


@dataclass(frozen=True)
class LinkStats:
    """A consistent snapshot of the link counters (see the module docstring)."""

    connected: bool
    sent: int
    sent_drive: int
    sent_stop: int
    sent_ping: int
    acknowledged: int
    rejected: int
    unknown_type: int
    missed: int
    late_acks: int
    consecutive_missed: int
    superseded: int
    stale: int
    crc_errors: int
    decode_errors: int
    drops: Mapping[str, int]
    status_received: int
    reconnects: int
    links_lost: int
    serial_errors: int
    rtt_samples: int
    rtt_p50_ms: Optional[float]
    rtt_p99_ms: Optional[float]
    rtt_max_ms: Optional[float]

    def summary(self) -> str:
        def ms(v: Optional[float]) -> str:
            return "n/a" if v is None else f"{v:.2f} ms"
        return (f"sent {self.sent} (DRIVE {self.sent_drive}, STOP {self.sent_stop}, PING {self.sent_ping}), "
                f"acknowledged {self.acknowledged}, missed {self.missed}, "
                f"round trip p50 {ms(self.rtt_p50_ms)} p99 {ms(self.rtt_p99_ms)}, "
                f"reconnects {self.reconnects}, CRC errors {self.crc_errors}, "
                f"decode errors {self.decode_errors}")

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["drops"] = dict(self.drops)
        return d


def percentile(sorted_values: list[float], p: float) -> Optional[float]:
    """Nearest-rank percentile of an ascending list (None if empty)."""
    if not sorted_values:
        return None
    k = max(1, math.ceil(p / 100.0 * len(sorted_values)))
    return sorted_values[min(k, len(sorted_values)) - 1]


def _os_reason(exc: BaseException) -> str:
    """The most specific text of an open failure (pyserial wraps the OSError)."""
    inner = exc.__context__ if isinstance(exc.__context__, OSError) else exc
    if isinstance(inner, OSError) and inner.strerror:
        return inner.strerror
    return str(exc)


@dataclass
class _Pending:
    seq: int
    name: str
    sent_at: float


class MotorLink:
    """The host side of the motor-controller link; see the module docstring."""

    def __init__(self, port: str, baudrate: int = 115200, bytesize: int = 8, parity: str = "N",
                 stopbits: float = 1, rtscts: bool = False, exclusive: bool = True,
                 ack_timeout_s: float = 0.05, missed_acks_lost: int = 5, ping_interval_s: float = 0.1,
                 reconnect_initial_s: float = 0.5, reconnect_max_s: float = 5.0,
                 write_timeout_s: float = 0.5, rtt_window: int = 10000):
        if not port:
            raise PortUnavailable("no serial port given")
        for name, value in (("ack_timeout_s", ack_timeout_s), ("ping_interval_s", ping_interval_s),
                            ("reconnect_initial_s", reconnect_initial_s), ("reconnect_max_s", reconnect_max_s),
                            ("write_timeout_s", write_timeout_s)):
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        if missed_acks_lost < 1:
            raise ValueError(f"missed_acks_lost must be at least 1, got {missed_acks_lost!r}")
        self.port = str(port)
        self.baudrate = int(baudrate)
        self.bytesize = int(bytesize)
        self.parity = str(parity)
        self.stopbits = stopbits
        self.rtscts = bool(rtscts)
        self.exclusive = bool(exclusive)
        self.ack_timeout_s = float(ack_timeout_s)
        self.missed_acks_lost = int(missed_acks_lost)
        self.ping_interval_s = float(ping_interval_s)
        self.reconnect_initial_s = float(reconnect_initial_s)
        self.reconnect_max_s = max(float(reconnect_max_s), self.reconnect_initial_s)
        self.write_timeout_s = float(write_timeout_s)
        #: grace before the writer expires an ACK deadline, so an ACK already
        #: received (its arrival time is what counts) is not misjudged
        self._expiry_grace_s = min(0.005, self.ack_timeout_s / 4)

        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._t0 = time.monotonic()
        self._serial = None
        self._gen = 0
        self._lost_reason: Optional[str] = None
        self._ever_connected = False
        self._acked_since_open = False
        self._started = False
        self._closing = False
        self._closed = False
        self._writer: Optional[threading.Thread] = None
        self._reader: Optional[threading.Thread] = None

        self._drive_slot: Optional[tuple[P.Drive, float]] = None
        self._stop_slot: Optional[tuple[P.Stop, float]] = None
        self._pending: dict[int, _Pending] = {}
        self._seq = 0
        self._last_sent = -math.inf
        self._final_stop_seq: Optional[int] = None

        self._decoder = P.StreamDecoder(accept=P.CONTROLLER_TYPES)
        self._status: Optional[StatusReport] = None
        self._rtts: deque[float] = deque(maxlen=int(rtt_window))
        self._rtt_version = 0
        self._rtt_cache: Optional[tuple] = None
        self._c = dict(sent=0, sent_drive=0, sent_stop=0, sent_ping=0, acknowledged=0, rejected=0,
                       unknown_type=0, missed=0, late_acks=0, consecutive_missed=0, superseded=0, stale=0,
                       status_received=0, reconnects=0, links_lost=0, serial_errors=0)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_config(cls, serial_cfg, **overrides) -> "MotorLink":
        """A link from a :class:`kinect_nav.config.SerialConfig` (``overrides`` win, e.g. ``port=``)."""
        kwargs = dict(
            port=serial_cfg.port, baudrate=serial_cfg.baudrate, bytesize=serial_cfg.bytesize,
            parity=serial_cfg.parity, stopbits=serial_cfg.stopbits, rtscts=serial_cfg.rtscts,
            exclusive=serial_cfg.exclusive, ack_timeout_s=serial_cfg.ack_timeout_ms / 1000.0,
            missed_acks_lost=serial_cfg.missed_acks_lost, ping_interval_s=serial_cfg.ping_interval_ms / 1000.0,
            reconnect_initial_s=serial_cfg.reconnect_initial_s, reconnect_max_s=serial_cfg.reconnect_max_s,
        )
        kwargs.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**kwargs)

    # ------------------------------------------------------------------ public API

    def start(self, require_port: bool = True) -> "MotorLink":
        """Open the port and start the threads.

        ``require_port=True``: raise :class:`PortUnavailable` if the first open
        fails.  ``False``: keep retrying in the background with back-off.
        """
        with self._lock:
            if self._closed:
                raise LinkError("the link is closed")
            if self._started:
                return self
            self._started = True
        try:
            self._connect()
        except PortUnavailable as exc:
            if require_port:
                with self._lock:
                    self._started = False
                raise
            log.warning("%s; retrying in the background", exc)
        self._writer = threading.Thread(target=self._writer_main, name=f"motorlink-writer:{self.port}",
                                        daemon=True)
        self._writer.start()
        return self

    def __enter__(self) -> "MotorLink":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def drive(self, heading_rad: float, offset_m: float, speed_limit_mm_s: float, confidence: float,
              left_seen: bool = True, right_seen: bool = True) -> None:
        """Queue a DRIVE (rounded and clamped, see :meth:`protocol.Drive.from_floats`); never blocks."""
        self.send(P.Drive.from_floats(heading_rad, offset_m, speed_limit_mm_s, confidence, left_seen, right_seen))

    def stop(self, reason: int = P.STOP_REQUESTED) -> None:
        """Queue a STOP with ``reason`` (0..4); discards a DRIVE not yet sent; never blocks."""
        self.send(P.Stop(reason))

    def send(self, message: P.Message) -> None:
        """Queue a prebuilt :class:`~protocol.Drive` or :class:`~protocol.Stop`; never blocks."""
        if not isinstance(message, (P.Drive, P.Stop)):
            raise EncodeError(f"only DRIVE and STOP can be queued, got {message!r}")
        now = time.monotonic()
        with self._cond:
            if self._closing or self._closed:
                raise LinkError("the link is closed")
            if isinstance(message, P.Stop):
                if self._drive_slot is not None:
                    self._c["superseded"] += 1
                    self._drive_slot = None
                if self._stop_slot is not None:
                    self._c["superseded"] += 1
                self._stop_slot = (message, now)
            else:
                if self._drive_slot is not None:
                    self._c["superseded"] += 1
                self._drive_slot = (message, now)
            self._cond.notify_all()

    @property
    def status(self) -> Optional[StatusReport]:
        """The latest STATUS (with ``age_s``), or None before the first one."""
        with self._lock:
            return self._status

    @property
    def connected(self) -> bool:
        """The port is open and the link has not been declared lost."""
        with self._lock:
            return self._serial is not None and self._lost_reason is None

    def stats(self) -> LinkStats:
        """A consistent, frozen snapshot of the counters."""
        with self._lock:
            c = dict(self._c)
            drops = dict(self._decoder.drops)
            connected = self._serial is not None and self._lost_reason is None
            version = self._rtt_version
            cached = self._rtt_cache
            rtts = list(self._rtts) if cached is None or cached[0] != version else None
        if rtts is not None:  # new samples since the last call: sort outside the lock
            rtts.sort()
            cached = (version, len(rtts),
                      None if not rtts else percentile(rtts, 50) * 1000.0,
                      None if not rtts else percentile(rtts, 99) * 1000.0,
                      None if not rtts else rtts[-1] * 1000.0)
            with self._lock:
                if self._rtt_version == version:
                    self._rtt_cache = cached
        _, n, p50, p99, mx = cached
        return LinkStats(
            connected=connected, **c,
            crc_errors=drops.get("crc", 0), decode_errors=sum(drops.values()),
            drops=MappingProxyType(drops), rtt_samples=n,
            rtt_p50_ms=p50, rtt_p99_ms=p99, rtt_max_ms=mx,
        )

    def close(self, send_stop: bool = True, timeout: float = 2.0) -> None:
        """Send STOP(shutdown) (unless ``send_stop`` is False), wait for its ACK briefly, close the port."""
        with self._cond:
            if self._closed or self._closing:
                already = True
            else:
                already = False
                self._closing = True
                self._drive_slot = None
                if send_stop and self._serial is not None and self._lost_reason is None:
                    self._stop_slot = (P.Stop(P.STOP_SHUTDOWN), time.monotonic())
                    self._final_stop_seq = -1  # "to be sent"
                else:
                    if send_stop and self._started:
                        log.warning("closing %s: link down, STOP(shutdown) not sent", self.port)
                    self._stop_slot = None
                self._cond.notify_all()
        if already:
            if self._writer is not None and self._writer is not threading.current_thread():
                self._writer.join(timeout)
            return
        writer = self._writer
        if writer is not None:
            writer.join(timeout)
            if writer.is_alive():  # pragma: no cover - a wedged driver
                log.error("writer thread of %s did not finish within %.1f s", self.port, timeout)
        self._disconnect(None)
        with self._cond:
            self._closed = True

    # ------------------------------------------------------------------ port lifecycle

    def _open_serial(self):
        import serial

        kwargs = dict(baudrate=self.baudrate, bytesize=self.bytesize, parity=self.parity,
                      stopbits=self.stopbits, rtscts=self.rtscts, dsrdtr=False, xonxoff=False,
                      timeout=0.05, write_timeout=self.write_timeout_s)
        try:
            try:
                port = serial.serial_for_url(self.port, do_not_open=True, exclusive=self.exclusive, **kwargs)
            except TypeError:  # a URL handler without the exclusive option
                port = serial.serial_for_url(self.port, do_not_open=True, **kwargs)
            port.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortUnavailable(f"cannot open serial port {self.port}: {_os_reason(exc)}") from exc
        try:
            port.reset_input_buffer()
        except (serial.SerialException, OSError):  # pragma: no cover - tolerated
            pass
        return port

    def _connect(self) -> None:
        port = self._open_serial()
        with self._cond:
            self._gen += 1
            gen = self._gen
            self._serial = port
            self._lost_reason = None
            self._acked_since_open = False
            self._pending.clear()
            self._c["consecutive_missed"] = 0
            self._decoder.reset()
            if self._ever_connected:
                self._c["reconnects"] += 1
            self._ever_connected = True
            self._last_sent = -math.inf  # probe the controller with a PING at once
        self._reader = threading.Thread(target=self._reader_main, args=(port, gen),
                                        name=f"motorlink-reader:{self.port}", daemon=True)
        self._reader.start()
        log.info("motor link open on %s", self.port)

    def _declare_lost(self, gen: int, reason: str, serial_error: bool = False) -> None:
        """Mark connection ``gen`` lost (caller holds the lock)."""
        if gen != self._gen or self._lost_reason is not None or self._serial is None:
            return
        self._lost_reason = reason
        self._c["links_lost"] += 1
        if serial_error:
            self._c["serial_errors"] += 1
        self._cond.notify_all()
        if self._closing:
            log.info("motor link on %s ended while closing: %s", self.port, reason)
        else:
            log.warning("motor link on %s lost: %s", self.port, reason)

    def _disconnect(self, reason: Optional[str]) -> None:
        with self._cond:
            port = self._serial
            self._serial = None
            self._gen += 1
            # packets still waiting for an ACK will never get one on this port
            self._c["missed"] += len(self._pending)
            self._pending.clear()
            if reason is not None and self._lost_reason is None:
                self._lost_reason = reason
        if port is None:
            return
        try:
            port.cancel_read()
        except Exception:  # noqa: BLE001 - best effort: not every backend has it
            pass
        reader = self._reader
        if reader is not None and reader is not threading.current_thread():
            reader.join(1.0)
        try:
            port.close()
        except Exception as exc:  # noqa: BLE001 - a vanished device may fail to close
            log.debug("closing %s: %s", self.port, exc)

    # ------------------------------------------------------------------ threads

    def _reader_main(self, port, gen: int) -> None:
        import serial

        while True:
            with self._lock:
                if gen != self._gen or self._lost_reason is not None:
                    return
            try:
                waiting = port.in_waiting
                data = port.read(max(1, min(waiting, 4096)))
            except (serial.SerialException, OSError, TypeError, AttributeError, ValueError) as exc:
                with self._cond:
                    self._declare_lost(gen, f"read failed: {exc}", serial_error=True)
                return
            if not data:
                continue
            t = time.monotonic()
            with self._cond:
                if gen != self._gen:
                    return
                for pkt in self._decoder.feed(data):
                    self._handle(pkt, t)

    def _handle(self, pkt: P.Packet, t: float) -> None:
        """Process one controller packet (caller holds the lock)."""
        m = pkt.message
        if isinstance(m, P.Ack):
            p = self._pending.pop(m.acked_seq, None)
            if p is None:
                self._c["late_acks"] += 1
                log.debug("ACK for seq %d, not pending (late or unknown)", m.acked_seq)
                return
            rtt = t - p.sent_at
            if rtt > self.ack_timeout_s:
                self._miss(p, late=True)
                return
            self._c["acknowledged"] += 1
            self._c["consecutive_missed"] = 0
            self._acked_since_open = True
            self._rtts.append(rtt)
            self._rtt_version += 1
            if m.result == P.ACK_REJECTED:
                self._c["rejected"] += 1
            elif m.result == P.ACK_UNKNOWN_TYPE:
                self._c["unknown_type"] += 1
                log.warning("controller does not know %s (seq %d)", p.name, p.seq)
            if p.seq == self._final_stop_seq:
                self._cond.notify_all()
        elif isinstance(m, P.Status):
            old = self._status
            self._status = StatusReport(m, pkt.seq, t)
            self._c["status_received"] += 1
            if old is None or old.status.state != m.state:
                level = logging.WARNING if m.state in (P.STATE_FAILSAFE, P.STATE_ESTOP) else logging.INFO
                log.log(level, "controller state %s -> %s",
                        "none" if old is None else old.status.state_name, m.state_name)

    def _miss(self, p: _Pending, late: bool = False) -> None:
        self._c["missed"] += 1
        self._c["consecutive_missed"] += 1
        if late:
            self._c["late_acks"] += 1
        log.debug("no ACK within %.0f ms for %s seq %d%s", self.ack_timeout_s * 1000, p.name, p.seq,
                  " (late ACK)" if late else "")
        if self._c["consecutive_missed"] >= self.missed_acks_lost:
            self._declare_lost(self._gen, f"{self._c['consecutive_missed']} consecutive packets without ACK")

    def _expire(self, now: float) -> Optional[float]:
        """Count expired ACK deadlines; return the next deadline (caller holds the lock)."""
        nxt = None
        limit = self.ack_timeout_s + self._expiry_grace_s
        for seq in list(self._pending):
            p = self._pending[seq]
            deadline = p.sent_at + limit
            if now >= deadline:
                del self._pending[seq]
                self._miss(p)
            elif nxt is None or deadline < nxt:
                nxt = deadline
        return nxt

    def _take_command(self, now: float) -> Optional[P.Message]:
        """The next queued command to send (caller holds the lock)."""
        for slot in ("_stop_slot", "_drive_slot"):
            item = getattr(self, slot)
            if item is None:
                continue
            setattr(self, slot, None)
            msg, queued_at = item
            if slot == "_drive_slot" and now - queued_at > COMMAND_MAX_AGE_S:
                self._c["stale"] += 1
                log.debug("discarding %s queued %.0f ms ago", msg.NAME, (now - queued_at) * 1000)
                continue
            return msg
        return None

    def _writer_main(self) -> None:
        delay = self.reconnect_initial_s  # the wait before the next open attempt
        try:
            while True:
                with self._cond:
                    if self._closing:
                        return
                    have_port = self._serial is not None
                if not have_port:
                    log.info("reopening %s in %g s", self.port, delay)
                    if self._wait_closing(delay):
                        return
                    delay = min(delay * 2, self.reconnect_max_s)
                    try:
                        self._connect()
                    except PortUnavailable as exc:
                        log.info("%s", exc)
                        continue
                reason = self._serve()
                if reason is None:  # closing
                    return
                with self._lock:
                    healthy = self._acked_since_open
                self._disconnect(reason)
                if healthy:  # a link that worked starts the back-off afresh
                    delay = self.reconnect_initial_s
        finally:
            self._disconnect(None)

    def _wait_closing(self, seconds: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: self._closing, timeout=seconds)

    def _serve(self) -> Optional[str]:
        """Send on the open port until the link is lost (returns the reason) or closing (None)."""
        import serial

        while True:
            with self._cond:
                while True:
                    now = time.monotonic()
                    if self._lost_reason is not None:
                        return self._lost_reason
                    next_deadline = self._expire(now)
                    if self._lost_reason is not None:
                        return self._lost_reason
                    msg = self._take_command(now)
                    if msg is not None:
                        break
                    if self._closing:
                        if self._final_stop_seq is not None and self._final_stop_seq >= 0 \
                                and self._final_stop_seq in self._pending:
                            # wait for the final STOP's ACK (or its deadline)
                            self._cond.wait(max(0.0, (next_deadline or now) - now) + 0.001)
                            continue
                        return None
                    if now - self._last_sent >= self.ping_interval_s:
                        msg = P.Ping(int((now - self._t0) * 1000) & P.U32_MAX)
                        break
                    wake = self._last_sent + self.ping_interval_s
                    if next_deadline is not None:
                        wake = min(wake, next_deadline)
                    self._cond.wait(max(0.0, wake - now))
                seq = self._seq
                self._seq = (self._seq + 1) & 0xFF
                data = P.encode_packet(msg, seq)
                port, gen = self._serial, self._gen
                sent_at = time.monotonic()
                self._pending[seq] = _Pending(seq, msg.NAME, sent_at)
                self._last_sent = sent_at
                self._c["sent"] += 1
                self._c["sent_" + msg.NAME.lower()] += 1
                if self._closing and isinstance(msg, P.Stop):
                    self._final_stop_seq = seq
            try:
                port.write(data)
            except (serial.SerialException, OSError, TypeError, AttributeError, ValueError) as exc:
                with self._cond:
                    if self._pending.pop(seq, None) is not None:  # not sent after all
                        self._c["sent"] -= 1
                        self._c["sent_" + msg.NAME.lower()] -= 1
                    self._declare_lost(gen, f"write failed: {exc}", serial_error=True)
