"""An emulation of the motor controller's firmware (shared/specs/motor-link.md), for tests and the bench.

:class:`MockController` speaks the controller side of the protocol over a
pseudo-terminal it creates (``pty=True``, the default) or an existing serial
port (``port=PATH``):

* every valid host packet (DRIVE, STOP, PING, and any other type with a valid
  CRC and version) is ACKed at once (well within the spec's 20 ms) with its
  seq; result 0 accepted, 1 rejected (a DRIVE while the e-stop is engaged),
  2 unknown type;
* packets with a bad COBS frame, CRC, version or payload size, and oversize
  frames, are counted by reason and never ACKed;
* STATUS at 10 Hz from start, whatever the state;
* states: 0 idle (at start, after STOP, after the e-stop is released),
  1 driving (after a DRIVE), 2 failsafe stop (driving and no valid DRIVE or
  PING for 300 ms; left only by the next DRIVE), 3 e-stop (:meth:`set_estop`,
  or SIGUSR1 in the CLI).  The failsafe only applies while driving: idle after
  a STOP stays idle (see docs/motor-link.md).
* wheel speeds in STATUS: 0 unless driving; driving, a simple differential
  model of the DRIVE (forward = speed limit, turning toward positive heading
  and offset).

Motion (``motion``, a :class:`MotionModel`): called on each accepted DRIVE, on
each STOP and when the failsafe trips, so that a simulation can move a robot
(kinect_nav/sim, docs/sim.md).

Fault injection: ``drop`` (probability a received packet is lost before the
firmware sees it), ``corrupt_rx`` / ``corrupt_tx`` (probability one bit of a
received / sent packet is flipped), ``ack_delay_ms`` (ACKs are sent that late),
``disconnect_after_s`` (the pty is closed then, as on unplug).

Log (``log_path``, JSON lines, flushed per line; also kept in ``records``):
``{"t": seconds since start (monotonic), "type": "DRIVE"|"STOP"|"PING", "seq",
<fields>, "ack": result, "ack_ms": latency}`` per received packet (``"dropped":
true`` and no ACK for an injected drop), ``{"type": "UNKNOWN", "msg_type",
"seq", "ack": 2}``, ``{"type": "BAD", "reason"}`` (``"injected": true`` for an
injected corruption), ``{"type": "STATE", "from", "to", "cause"}`` and
``{"type": "DISCONNECT"}``.
"""

from __future__ import annotations

import errno
import heapq
import json
import logging
import math
import os
import random
import select
import threading
import time
import tty
from typing import Optional, Protocol

from firmware_io import protocol as P
from firmware_io.errors import LinkError, PortUnavailable

log = logging.getLogger(__name__)

STATUS_PERIOD_S = 0.1
FAILSAFE_S = 0.3
TRACK_WIDTH_M = 0.5


class MotionModel(Protocol):
    """What moves when the emulated firmware acts (``motion=`` of :class:`MockController`).

    Each hook gets ``t``, the controller's clock (monotonic seconds since start);
    a simulation may run on its own clock instead (kinect_nav/sim, docs/sim.md).
    Hooks are called with the controller's lock held: they must be quick.
    """

    def on_drive(self, drive: P.Drive, t: float) -> None: ...   # an accepted DRIVE
    def on_stop(self, reason: int, t: float) -> None: ...       # a STOP (motors stop at once)
    def on_failsafe(self, t: float) -> None: ...                # the 300 ms failsafe tripped


# --------------------------------------------------------------------------- transports

class _PtyTransport:
    """The controller end of a pseudo-terminal; the host opens ``path``."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # the line discipline is shared: no echo, no CR/LF mangling
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self._r, self._w = os.pipe()
        self.closed = False

    def read(self, timeout: float) -> bytes:
        if self.closed:
            raise OSError(errno.EBADF, "closed")
        ready, _, _ = select.select([self.master, self._r], [], [], timeout)
        if self.master not in ready:
            return b""
        try:
            return os.read(self.master, 4096)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except BlockingIOError:
            # the host does not read: like a UART without a listener, the bytes are lost
            pass

    def wake(self) -> None:
        try:
            os.write(self._w, b"x")
        except OSError:
            pass

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.wake()
        for fd in (self.master, self.slave, self._r, self._w):
            try:
                os.close(fd)
            except OSError:
                pass


class _SerialTransport:
    """An existing serial port (USB-serial adapter, one end of a socat pty pair, ...)."""

    def __init__(self, port: str, baudrate: int = 115200) -> None:
        import serial

        self.path = port
        try:
            self._s = serial.serial_for_url(port, baudrate=baudrate, timeout=0.05, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortUnavailable(f"cannot open serial port {port}: {exc}") from exc
        self.closed = False

    def read(self, timeout: float) -> bytes:
        n = self._s.in_waiting
        return self._s.read(max(1, min(n, 4096)))

    def write(self, data: bytes) -> None:
        import serial

        try:
            self._s.write(data)
        except serial.SerialTimeoutException:
            pass

    def wake(self) -> None:
        try:
            self._s.cancel_read()
        except Exception:  # noqa: BLE001
            pass

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self._s.close()
            except Exception:  # noqa: BLE001
                pass


# --------------------------------------------------------------------------- the controller

class MockController:
    """The emulated firmware; ``start()`` / ``stop()`` or a context manager."""

    def __init__(self, port: Optional[str] = None, *, link_path: Optional[str] = None,
                 log_path: Optional[str] = None, drop: float = 0.0, corrupt: float = 0.0,
                 corrupt_rx: Optional[float] = None, corrupt_tx: Optional[float] = None,
                 ack_delay_ms: float = 0.0, disconnect_after_s: Optional[float] = None,
                 battery_mv: int = 12600, baudrate: int = 115200, seed: Optional[int] = None,
                 keep_records: bool = True, motion: Optional[MotionModel] = None):
        for name, p in (("drop", drop), ("corrupt", corrupt), ("corrupt_rx", corrupt_rx),
                        ("corrupt_tx", corrupt_tx)):
            if p is not None and not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p!r}")
        if ack_delay_ms < 0:
            raise ValueError(f"ack_delay_ms must not be negative, got {ack_delay_ms!r}")
        self.port = port
        self.link_path = link_path
        self.log_path = log_path
        self.drop = float(drop)
        self.corrupt_rx = float(corrupt if corrupt_rx is None else corrupt_rx)
        self.corrupt_tx = float(corrupt if corrupt_tx is None else corrupt_tx)
        self.ack_delay_s = float(ack_delay_ms) / 1000.0
        self.disconnect_after_s = disconnect_after_s
        self.battery_mv = int(battery_mv)
        self.baudrate = baudrate
        self.keep_records = keep_records
        self.motion = motion
        self._rng = random.Random(seed)
        self._tx_rng = random.Random(None if seed is None else seed + 1)
        self._corrupted_tx: dict[str, int] = {}

        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._wlock = threading.Lock()
        self._log_lock = threading.Lock()
        self._transport = None
        self._logf = None
        self._threads: list[threading.Thread] = []
        self._stopping = False
        self.disconnected = threading.Event()
        self.t0 = 0.0

        self._state = P.ControllerState.IDLE
        self._estop = False
        self._last_keepalive = -math.inf
        self._last_drive: Optional[P.Drive] = None
        self._seq = 0
        self._acks: list[tuple[float, int, int, int]] = []  # heap of delayed ACKs (due, n, seq, result)
        self._ack_n = 0
        self._decoder = P.StreamDecoder(accept=P.HOST_TYPES, on_drop=self._on_drop)
        self._rx_time = 0.0
        self.records: list[dict] = []
        self.counters = {"DRIVE": 0, "STOP": 0, "PING": 0, "UNKNOWN": 0, "acked": 0, "rejected": 0,
                         "dropped": 0, "corrupted_rx": 0, "status_sent": 0, "bad": 0}

    # ------------------------------------------------------------------ lifecycle

    @property
    def path(self) -> str:
        """The port the host should open (the pty slave, or ``port``)."""
        return self._transport.path if self._transport else (self.port or "")

    def start(self) -> "MockController":
        if self.port:
            self._transport = _SerialTransport(self.port, self.baudrate)
        else:
            try:
                self._transport = _PtyTransport()
            except OSError as exc:
                raise LinkError(f"cannot create a pseudo-terminal: {exc}") from exc
        if self.log_path:
            try:
                self._logf = open(self.log_path, "w", encoding="utf-8")
            except OSError as exc:
                self._transport.close()
                raise LinkError(f"cannot write log {self.log_path}: {exc}") from exc
        if self.link_path:
            self._make_link()
        self.t0 = time.monotonic()
        self._next_status = self.t0
        for target, name in ((self._rx_main, "rx"), (self._tick_main, "tick")):
            th = threading.Thread(target=target, name=f"mock-controller-{name}", daemon=True)
            self._threads.append(th)
            th.start()
        log.info("mock controller on %s", self.path)
        return self

    def __enter__(self) -> "MockController":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop the threads, close the port (as an unplug does), remove the link, close the log."""
        with self._cond:
            if self._stopping:
                return
            self._stopping = True
            self._cond.notify_all()
        if self._transport is not None:
            self._transport.wake()
        for th in self._threads:
            if th is not threading.current_thread():
                th.join(2.0)
        self._close_port()
        with self._log_lock:
            if self._logf is not None:
                self._logf.close()
                self._logf = None

    def _make_link(self) -> None:
        tmp = f"{self.link_path}.tmp{os.getpid()}"
        try:
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self._transport.path, tmp)
            os.replace(tmp, self.link_path)  # atomic re-point, as udev does
        except OSError as exc:
            self._transport.close()
            raise LinkError(f"cannot create symlink {self.link_path}: {exc}") from exc

    def _remove_link(self) -> None:
        if not self.link_path or self._transport is None:
            return
        try:
            if os.readlink(self.link_path) == self._transport.path:
                os.unlink(self.link_path)
        except OSError:
            pass

    def _close_port(self) -> None:
        if self._transport is None or self._transport.closed:
            return
        self._remove_link()
        with self._wlock:
            self._transport.close()

    # ------------------------------------------------------------------ public state

    @property
    def state(self) -> int:
        with self._lock:
            return self._state

    @property
    def last_drive(self) -> Optional[P.Drive]:
        with self._lock:
            return self._last_drive

    def set_estop(self, engaged: bool) -> None:
        """Engage (state 3, DRIVE rejected) or release (state 0) the emergency stop."""
        with self._cond:
            self._estop = bool(engaged)
            if engaged:
                self._set_state(P.ControllerState.ESTOP, "estop")
            elif self._state == P.ControllerState.ESTOP:
                self._set_state(P.ControllerState.IDLE, "estop released")
            self._cond.notify_all()

    def snapshot(self) -> dict:
        with self._lock:
            d = dict(self.counters)
            d["corrupted_tx"] = sum(self._corrupted_tx.values())
            d["corrupted_tx_by_type"] = dict(self._corrupted_tx)
            d["bad_by_reason"] = {k: v for k, v in self._decoder.drops.items() if k != "type"}
            d["state"] = self._state
            return d

    def wait_for(self, predicate, timeout: float = 5.0, poll: float = 0.01) -> bool:
        """Poll ``predicate(self)`` until true or ``timeout`` (for tests)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate(self):
                return True
            time.sleep(poll)
        return bool(predicate(self))

    # ------------------------------------------------------------------ internals

    def _now(self) -> float:
        return time.monotonic() - self.t0

    def _record(self, rec: dict) -> None:
        with self._log_lock:
            if self.keep_records:
                self.records.append(rec)
            if self._logf is not None:
                self._logf.write(json.dumps(rec, separators=(",", ":")) + "\n")
                self._logf.flush()

    def _set_state(self, new: int, cause: str, emit: bool = True) -> Optional[dict]:
        """Change state (caller holds the lock); ``emit=False``: return the log record instead."""
        old = self._state
        if new == old:
            return None
        self._state = new
        rec = {"t": round(self._now(), 6), "type": "STATE", "from": old, "to": new,
               "from_name": P.state_label(old), "to_name": P.state_label(new), "cause": cause}
        log.info("state %s -> %s (%s)", P.state_label(old), P.state_label(new), cause)
        if emit:
            self._record(rec)
            return None
        return rec

    def _send(self, message: P.Message) -> None:
        # Only the write lock here: the rx thread calls this holding the state lock.
        with self._wlock:
            if self._transport is None or self._transport.closed:
                return
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFF
            raw = P.raw_packet(message, seq)
            if self.corrupt_tx and self._tx_rng.random() < self.corrupt_tx:
                raw = _flip_bit(raw, self._tx_rng)
                self._corrupted_tx[message.NAME] = self._corrupted_tx.get(message.NAME, 0) + 1
            try:
                self._transport.write(P.frame(raw))
            except OSError as exc:
                log.warning("write failed: %s", exc)

    def _on_drop(self, err) -> None:
        """A frame the decoder rejected (called with the lock held, from feed)."""
        t = round(self._rx_time - self.t0, 6)
        if err.reason == "type" and err.seq is not None:
            self.counters["UNKNOWN"] += 1
            self._ack(err.seq, P.AckResult.UNKNOWN_TYPE, {"t": t, "type": "UNKNOWN", "msg_type": err.type,
                                                     "seq": err.seq})
            return
        self.counters["bad"] += 1
        self._record({"t": t, "type": "BAD", "reason": err.reason})

    def _ack(self, seq: int, result: int, rec: dict) -> None:
        rec["ack"] = result
        if self.ack_delay_s > 0:
            due = self._rx_time + self.ack_delay_s
            with self._cond:
                self._ack_n += 1
                heapq.heappush(self._acks, (due, self._ack_n, seq, result))
                self._cond.notify_all()
            rec["ack_delayed_ms"] = round(self.ack_delay_s * 1000, 3)
        else:
            self._send(P.Ack(seq, result))
            rec["ack_ms"] = round((time.monotonic() - self._rx_time) * 1000.0, 3)
        self.counters["acked"] += 1
        if result == P.AckResult.REJECTED:
            self.counters["rejected"] += 1
        self._record(rec)

    def _handle(self, pkt: P.Packet) -> None:
        """A valid host packet (lock held)."""
        m = pkt.message
        rec = {"t": round(self._rx_time - self.t0, 6), "type": m.NAME, "seq": pkt.seq}
        rec.update(m.fields())
        self.counters[m.NAME] += 1
        if isinstance(m, P.Drive):
            if self._estop:
                self._ack(pkt.seq, P.AckResult.REJECTED, rec)
                return
            self._last_keepalive = self._rx_time
            self._last_drive = m
            if self.motion is not None:
                self.motion.on_drive(m, self._rx_time - self.t0)
            # act first, then acknowledge; the log keeps time order (packet, then state)
            state_rec = self._set_state(P.ControllerState.DRIVING, "drive", emit=False)
            self._ack(pkt.seq, P.AckResult.ACCEPTED, rec)
            if state_rec:
                self._record(state_rec)
        elif isinstance(m, P.Ping):
            self._last_keepalive = self._rx_time
            self._ack(pkt.seq, P.AckResult.ACCEPTED, rec)
        elif isinstance(m, P.Stop):
            state_rec = None if self._estop else self._set_state(P.ControllerState.IDLE, f"stop({m.reason})", emit=False)
            if self.motion is not None:
                self.motion.on_stop(m.reason, self._rx_time - self.t0)
            self._ack(pkt.seq, P.AckResult.ACCEPTED, rec)
            if state_rec:
                self._record(state_rec)
        self._cond.notify_all()

    def _feed(self, data: bytes) -> None:
        # One packet at a time so drop/corrupt injection applies per packet.
        start = 0
        while start < len(data):
            end = data.find(b"\x00", start)
            piece = data[start:] if end < 0 else data[start:end + 1]
            start = len(data) if end < 0 else end + 1
            with self._cond:
                if end >= 0 and (self.drop or self.corrupt_rx):
                    piece = self._inject(piece)
                    if piece is None:
                        continue
                for pkt in self._decoder.feed(piece):
                    self._handle(pkt)

    def _inject(self, piece: bytes) -> Optional[bytes]:
        """Apply drop/corruption to a frame ending in 0x00 (lock held)."""
        body = bytes(self._decoder._buf) + piece[:-1]
        if not body:
            return piece
        try:
            pkt = P.decode_packet(body, P.HOST_TYPES)
        except Exception:  # noqa: BLE001 - already bad: let the decoder count it
            return piece
        if self.drop and self._rng.random() < self.drop:
            self._decoder.reset()
            self.counters["dropped"] += 1
            rec = {"t": round(self._rx_time - self.t0, 6), "type": pkt.message.NAME, "seq": pkt.seq}
            rec.update(pkt.message.fields())
            rec["dropped"] = True
            self._record(rec)
            return None
        if self.corrupt_rx and self._rng.random() < self.corrupt_rx:
            self._decoder.reset()
            self.counters["corrupted_rx"] += 1
            self.counters["bad"] += 1
            self._decoder.drops["crc"] += 1
            self._record({"t": round(self._rx_time - self.t0, 6), "type": "BAD", "reason": "crc",
                          "injected": True})
            return None
        return piece

    def _rx_main(self) -> None:
        tr = self._transport
        while True:
            with self._lock:
                if self._stopping:
                    return
            try:
                data = tr.read(0.05)
            except Exception as exc:  # noqa: BLE001 - closed or vanished port
                if not self._stopping and not tr.closed:
                    log.warning("read failed: %s", exc)
                return
            if data:
                self._rx_time = time.monotonic()
                self._feed(data)

    def _status_message(self) -> P.Status:
        """Lock held."""
        left = right = 0
        if self._state == P.ControllerState.DRIVING and self._last_drive is not None:
            d = self._last_drive
            v = float(min(d.speed_limit_mm_s, P.I16_MAX))
            omega = 1.5 * d.heading_mrad / 1000.0 + 2.0 * d.offset_mm / 1000.0  # rad/s, + = left
            diff = omega * TRACK_WIDTH_M / 2.0 * 1000.0
            left = int(max(P.I16_MIN, min(P.I16_MAX, round(v - diff))))
            right = int(max(P.I16_MIN, min(P.I16_MAX, round(v + diff))))
        return P.Status(self._state, max(0, min(P.U16_MAX, self.battery_mv)), left, right, 0)

    def _tick_main(self) -> None:
        disconnect_at = None if self.disconnect_after_s is None else self.t0 + float(self.disconnect_after_s)
        while True:
            due_acks = []
            status = None
            with self._cond:
                if self._stopping:
                    return
                now = time.monotonic()
                if self._state == P.ControllerState.DRIVING and now - self._last_keepalive >= FAILSAFE_S:
                    self._set_state(P.ControllerState.FAILSAFE, "failsafe")
                    if self.motion is not None:
                        self.motion.on_failsafe(now - self.t0)
                while self._acks and self._acks[0][0] <= now:
                    due_acks.append(heapq.heappop(self._acks))
                if now >= self._next_status:
                    status = self._status_message()
                    self.counters["status_sent"] += 1
                    self._next_status += STATUS_PERIOD_S
                    if self._next_status <= now:  # fell behind: keep the phase, skip the missed ones
                        self._next_status += math.ceil((now - self._next_status) / STATUS_PERIOD_S) \
                            * STATUS_PERIOD_S
                if disconnect_at is not None and now >= disconnect_at:
                    disconnect_at = None
                    do_disconnect = True
                else:
                    do_disconnect = False
            for _, _, seq, result in due_acks:
                self._send(P.Ack(seq, result))
            if status is not None:
                self._send(status)
            if do_disconnect:
                self._record({"t": round(self._now(), 6), "type": "DISCONNECT"})
                log.info("disconnecting (simulated unplug)")
                self._close_port()
                self.disconnected.set()
            with self._cond:
                if self._stopping:
                    return
                now = time.monotonic()
                wake = self._next_status
                if self._state == P.ControllerState.DRIVING:
                    wake = min(wake, self._last_keepalive + FAILSAFE_S)
                if self._acks:
                    wake = min(wake, self._acks[0][0])
                if disconnect_at is not None:
                    wake = min(wake, disconnect_at)
                if wake > now:
                    self._cond.wait(wake - now)


def _flip_bit(raw: bytes, rng: random.Random) -> bytes:
    b = bytearray(raw)
    i = rng.randrange(len(b) * 8)
    b[i // 8] ^= 1 << (i % 8)
    return bytes(b)
