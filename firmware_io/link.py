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
    link.stop(reason)                                # a protocol.StopReason (0 requested .. 4 low confidence)
    link.status                                      # StatusReport(status, seq, received_at, age_s) or None
    link.connected                                   # bool: port open and not declared lost
    link.stats()                                     # LinkStats, a frozen snapshot (round-trip percentiles too)
    link.counters()                                  # LinkCounters, a copy (cheap: no percentiles)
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
* Parts, one job each: :class:`~firmware_io.transport.SerialTransport` (open
  by name, reader thread, write), :class:`~firmware_io.session.AckTracker`
  (seq, pending ACKs, round trips), :class:`~firmware_io.mailbox.CommandMailbox`
  (the DRIVE/STOP slots), :class:`~firmware_io.session.LinkCounters`, and the
  reopen wait from :class:`~firmware_io.backoff.Backoff`.  ``MotorLink`` holds
  one lock for all of them and runs the writer thread.
* Every timeout uses ``time.monotonic``.  No DTR/RTS ioctl is required (a
  pty refuses them; pyserial's own attempt at open is tolerated).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, Optional

from firmware_io import protocol as P
from firmware_io.backoff import Backoff
from firmware_io.errors import EncodeError, LinkError, PortUnavailable
from firmware_io.mailbox import CommandMailbox
from firmware_io.session import AckTracker, LinkCounters, percentile
from firmware_io.transport import Connection, SerialSettings, SerialTransport

__all__ = ["MotorLink", "LinkStats", "LinkCounters", "StatusReport", "percentile", "COMMAND_MAX_AGE_S"]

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


class MotorLink:
    """The host side of the motor-controller link; see the module docstring.

    ``transport``: the :class:`SerialTransport` to use instead of one built from
    the port settings (a subclass can wrap the opened port).
    """

    def __init__(self, port: str, baudrate: int = 115200, bytesize: int = 8, parity: str = "N",
                 stopbits: float = 1, rtscts: bool = False, exclusive: bool = True,
                 ack_timeout_s: float = 0.05, missed_acks_lost: int = 5, ping_interval_s: float = 0.1,
                 reconnect_initial_s: float = 0.5, reconnect_max_s: float = 5.0,
                 write_timeout_s: float = 0.5, rtt_window: int = 10000,
                 transport: Optional[SerialTransport] = None):
        for name, value in (("ack_timeout_s", ack_timeout_s), ("ping_interval_s", ping_interval_s),
                            ("reconnect_initial_s", reconnect_initial_s), ("reconnect_max_s", reconnect_max_s),
                            ("write_timeout_s", write_timeout_s)):
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        if missed_acks_lost < 1:
            raise ValueError(f"missed_acks_lost must be at least 1, got {missed_acks_lost!r}")
        self.transport = transport if transport is not None else SerialTransport(SerialSettings(
            port=str(port) if port else "", baudrate=int(baudrate), bytesize=int(bytesize), parity=str(parity),
            stopbits=stopbits, rtscts=bool(rtscts), exclusive=bool(exclusive),
            write_timeout_s=float(write_timeout_s)))
        self.ack_timeout_s = float(ack_timeout_s)
        self.missed_acks_lost = int(missed_acks_lost)
        self.ping_interval_s = float(ping_interval_s)
        self.backoff = Backoff(float(reconnect_initial_s), float(reconnect_max_s))

        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._t0 = time.monotonic()
        self._counters = LinkCounters()
        self._acks = AckTracker(self._counters, self.ack_timeout_s, rtt_window)
        self._mailbox = CommandMailbox(self._counters, COMMAND_MAX_AGE_S)
        self._decoder = P.StreamDecoder(accept=P.CONTROLLER_TYPES)
        self._conn: Optional[Connection] = None
        self._lost_reason: Optional[str] = None
        self._ever_connected = False
        self._started = False
        self._closing = False
        self._closed = False
        self._writer: Optional[threading.Thread] = None
        self._last_sent = -math.inf
        #: None: no final STOP; -1: queued, not yet sent; else its seq
        self._final_stop_seq: Optional[int] = None
        self._status: Optional[StatusReport] = None

    # ------------------------------------------------------------------ settings (read-only views)

    @property
    def port(self) -> str:
        return self.transport.settings.port

    @property
    def baudrate(self) -> int:
        return self.transport.settings.baudrate

    @property
    def exclusive(self) -> bool:
        return self.transport.settings.exclusive

    @property
    def reconnect_initial_s(self) -> float:
        return self.backoff.initial_s

    @property
    def reconnect_max_s(self) -> float:
        return self.backoff.max_s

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
        """Open the port and start the writer thread.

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

    def stop(self, reason: int = P.StopReason.REQUESTED) -> None:
        """Queue a STOP with ``reason`` (a :class:`~protocol.StopReason`); discards a DRIVE not yet sent."""
        self.send(P.Stop(reason))

    def send(self, message: P.Message) -> None:
        """Queue a prebuilt :class:`~protocol.Drive` or :class:`~protocol.Stop`; never blocks."""
        if not isinstance(message, (P.Drive, P.Stop)):
            raise EncodeError(f"only DRIVE and STOP can be queued, got {message!r}")
        now = time.monotonic()
        with self._cond:
            if self._closing or self._closed:
                raise LinkError("the link is closed")
            self._mailbox.put(message, now)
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
            return self._up()

    def counters(self) -> LinkCounters:
        """A copy of the counters (cheap: no percentiles)."""
        with self._lock:
            return self._counters.copy()

    def stats(self) -> LinkStats:
        """A consistent, frozen snapshot of the counters."""
        with self._lock:
            c = self._counters.copy()
            drops = dict(self._decoder.drops)
            connected = self._up()
            version, rtts = self._acks.rtt_samples()
            rtt = self._acks.cached_rtt() if rtts is None else None
        if rtt is None:  # new samples since the last call: sort outside the lock
            rtt = AckTracker.summarise(rtts)
            with self._lock:
                self._acks.store_rtt(version, rtt)
        return LinkStats(
            connected=connected, **dataclasses.asdict(c),
            crc_errors=drops.get("crc", 0), decode_errors=sum(drops.values()),
            drops=MappingProxyType(drops), rtt_samples=rtt.samples,
            rtt_p50_ms=rtt.p50_ms, rtt_p99_ms=rtt.p99_ms, rtt_max_ms=rtt.max_ms,
        )

    def close(self, send_stop: bool = True, timeout: float = 2.0) -> None:
        """Send STOP(shutdown) (unless ``send_stop`` is False), wait for its ACK briefly, close the port."""
        with self._cond:
            already = self._closed or self._closing
            if not already:
                self._closing = True
                if send_stop and self._up():
                    self._mailbox.replace_all(P.Stop(P.StopReason.SHUTDOWN), time.monotonic())
                    self._final_stop_seq = -1
                else:
                    if send_stop and self._started:
                        log.warning("closing %s: link down, STOP(shutdown) not sent", self.port)
                    self._mailbox.replace_all(None, time.monotonic())
                self._cond.notify_all()
        writer = self._writer
        if writer is not None and writer is not threading.current_thread():
            writer.join(timeout)
            if writer.is_alive() and not already:  # pragma: no cover - a wedged driver
                log.error("writer thread of %s did not finish within %.1f s", self.port, timeout)
        if already:
            return
        self._disconnect(None)
        with self._cond:
            self._closed = True

    # ------------------------------------------------------------------ connection lifecycle

    def _up(self) -> bool:
        """Connected and not declared lost (caller holds the lock)."""
        return self._conn is not None and self._lost_reason is None

    def _connect(self) -> None:
        conn = self.transport.connect(self._on_bytes, self._on_read_error)
        with self._cond:
            self._conn = conn
            self._lost_reason = None
            self._acks.reset()
            self._decoder.reset()
            if self._ever_connected:
                self._counters.reconnects += 1
            self._ever_connected = True
            self._last_sent = -math.inf  # probe the controller with a PING at once
        log.info("motor link open on %s", self.port)

    def _declare_lost(self, conn: Optional[Connection], reason: str, serial_error: bool = False) -> None:
        """Mark connection ``conn`` lost (caller holds the lock)."""
        if conn is None or conn is not self._conn or self._lost_reason is not None:
            return
        self._lost_reason = reason
        self._counters.links_lost += 1
        if serial_error:
            self._counters.serial_errors += 1
        self._cond.notify_all()
        if self._closing:
            log.info("motor link on %s ended while closing: %s", self.port, reason)
        else:
            log.warning("motor link on %s lost: %s", self.port, reason)

    def _disconnect(self, reason: Optional[str]) -> None:
        with self._cond:
            conn = self._conn
            self._conn = None
            self._acks.reset()  # packets still waiting for an ACK will never get one on this port
            if reason is not None and self._lost_reason is None:
                self._lost_reason = reason
        if conn is not None:
            conn.close()

    # ------------------------------------------------------------------ reader side (reader thread)

    def _on_bytes(self, conn: Connection, data: bytes, t: float) -> None:
        with self._cond:
            if conn is not self._conn:
                return
            for pkt in self._decoder.feed(data):
                self._handle(pkt, t)

    def _on_read_error(self, conn: Connection, exc: Exception) -> None:
        with self._cond:
            self._declare_lost(conn, str(exc), serial_error=True)

    def _handle(self, pkt: P.Packet, t: float) -> None:
        """Process one controller packet (caller holds the lock)."""
        m = pkt.message
        if isinstance(m, P.Ack):
            seq = self._acks.on_ack(m, t)
            if seq is None:
                self._check_misses()
            elif seq == self._final_stop_seq:
                self._cond.notify_all()
        elif isinstance(m, P.Status):
            old = self._status
            self._status = StatusReport(m, pkt.seq, t)
            self._counters.status_received += 1
            if old is None or old.status.state != m.state:
                level = (logging.WARNING if m.state in (P.ControllerState.FAILSAFE, P.ControllerState.ESTOP)
                         else logging.INFO)
                log.log(level, "controller state %s -> %s",
                        "none" if old is None else old.status.state_name, m.state_name)

    def _check_misses(self) -> None:
        missed = self._counters.consecutive_missed
        if missed >= self.missed_acks_lost:
            self._declare_lost(self._conn, f"{missed} consecutive packets without ACK")

    # ------------------------------------------------------------------ writer thread

    def _writer_main(self) -> None:
        delay: Optional[float] = None  # the wait before the next open attempt
        try:
            while True:
                with self._cond:
                    if self._closing:
                        return
                    have_port = self._conn is not None
                if not have_port:
                    delay = self.backoff.next(delay)
                    log.info("reopening %s in %g s", self.port, delay)
                    if self._wait_closing(delay):
                        return
                    try:
                        self._connect()
                    except PortUnavailable as exc:
                        log.info("%s", exc)
                        continue
                reason = self._serve()
                if reason is None:  # closing
                    return
                with self._lock:
                    healthy = self._acks.acked_since_reset
                self._disconnect(reason)
                if healthy:  # a link that worked starts the back-off afresh
                    delay = None
        finally:
            self._disconnect(None)

    def _wait_closing(self, seconds: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: self._closing, timeout=seconds)

    def _next_message(self) -> Optional[P.Message]:
        """Wait for the next packet to send (caller holds the lock); None when the link is lost or closing."""
        while True:
            now = time.monotonic()
            if self._lost_reason is not None:
                return None
            next_deadline = self._acks.expire(now)
            self._check_misses()
            if self._lost_reason is not None:
                return None
            msg = self._mailbox.take(now)
            if msg is not None:
                return msg
            if self._closing:
                if self._final_stop_seq is not None and self._final_stop_seq >= 0 \
                        and self._acks.is_pending(self._final_stop_seq):
                    # wait for the final STOP's ACK (or its deadline)
                    self._cond.wait(max(0.0, (next_deadline or now) - now) + 0.001)
                    continue
                return None
            if now - self._last_sent >= self.ping_interval_s:
                return P.Ping(int((now - self._t0) * 1000) & P.U32_MAX)
            wake = self._last_sent + self.ping_interval_s
            if next_deadline is not None:
                wake = min(wake, next_deadline)
            self._cond.wait(max(0.0, wake - now))

    def _serve(self) -> Optional[str]:
        """Send on the open connection until it is lost (returns the reason) or closing (None)."""
        while True:
            with self._cond:
                msg = self._next_message()
                if msg is None:
                    return self._lost_reason
                seq = self._acks.next_seq()
                data = P.encode_packet(msg, seq)
                conn = self._conn
                sent_at = time.monotonic()
                self._acks.sent(seq, msg, sent_at)
                self._last_sent = sent_at
                self._counters.count_sent(msg)
                if self._closing and isinstance(msg, P.Stop):
                    self._final_stop_seq = seq
            try:
                conn.write(data)
            except LinkError as exc:
                with self._cond:
                    if self._acks.unsend(seq):  # not sent after all
                        self._counters.count_sent(msg, -1)
                    self._declare_lost(conn, str(exc), serial_error=True)
