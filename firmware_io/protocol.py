"""The wire codec of the motor-controller link, version 1 (shared/specs/motor-link.md).

Layers, bottom up:

* :func:`cobs_encode` / :func:`cobs_decode`: Consistent Overhead Byte Stuffing
  (own implementation, byte-identical to the ``cobs`` package).
* :func:`crc16`: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection,
  xorout 0); ``crc16(b"123456789") == 0x29B1``.
* The messages, one frozen dataclass per type: :class:`Drive`, :class:`Stop`,
  :class:`Ping` (host to controller), :class:`Ack`, :class:`Status`
  (controller to host).  Constructing one validates it (:class:`EncodeError`);
  ``Drive`` clamps heading and offset to the i16 range (never wraps).
  :meth:`Drive.from_floats` builds one from the estimator's floats.
* The vocabulary as ``IntEnum`` classes, defined once: :class:`StopReason`,
  :class:`AckResult`, :class:`ControllerState` (``.label`` gives the spec's
  words; the ``STOP_*``/``ACK_*``/``STATE_*`` names are their members).
* :func:`encode_packet` (message + seq -> a framed, delimited packet) and
  :func:`decode_packet` (one frame's bytes without the delimiter -> a
  :class:`Packet`, or :class:`DecodeError` whose ``reason`` names the check that
  failed: ``cobs``, ``oversize``, ``short``, ``crc``, ``version``, ``type``,
  ``size``).
* :class:`StreamDecoder`: feeds arbitrary chunks of a byte stream, returns the
  valid packets, resynchronises at every 0x00, drops oversize frames and counts
  every drop by reason.  It never raises on input.

Decoded packet layout: version (1), type (1), seq (1), payload (fixed size per
type, little-endian), CRC-16 of everything before it (2, little-endian).
"""

from __future__ import annotations

import binascii
import dataclasses
import enum
import math
import struct
from dataclasses import dataclass, field
from typing import Callable, ClassVar, Iterable, Optional, Union

from firmware_io.errors import DecodeError, EncodeError

__all__ = [
    "VERSION", "MAX_PACKET", "MAX_FRAME", "DELIMITER",
    "DRIVE", "STOP", "PING", "ACK", "STATUS",
    "HOST_TYPES", "CONTROLLER_TYPES", "MESSAGE_TYPES",
    "StopReason", "AckResult", "ControllerState",
    "STOP_REQUESTED", "STOP_CORRIDOR_LOST", "STOP_SENSOR_FAULT", "STOP_SHUTDOWN", "STOP_LOW_CONFIDENCE",
    "STOP_REASON_NAMES", "ACK_ACCEPTED", "ACK_REJECTED", "ACK_UNKNOWN_TYPE", "ACK_RESULT_NAMES",
    "STATE_IDLE", "STATE_DRIVING", "STATE_FAILSAFE", "STATE_ESTOP", "STATE_NAMES", "state_label", "stop_label",
    "I16_MIN", "I16_MAX",
    "cobs_encode", "cobs_decode", "crc16",
    "Message", "Drive", "Stop", "Ping", "Ack", "Status", "Packet",
    "encode_packet", "decode_packet", "frame", "StreamDecoder", "DROP_REASONS",
]

VERSION = 1
#: Largest decoded packet (header + payload + CRC) the spec allows.
MAX_PACKET = 64
#: Largest COBS-encoded frame (without its delimiter) of a MAX_PACKET packet.
MAX_FRAME = MAX_PACKET + (MAX_PACKET + 253) // 254
DELIMITER = 0x00

HEADER = struct.Struct("<BBB")
CRC = struct.Struct("<H")

DRIVE = 0x01
STOP = 0x02
PING = 0x03
ACK = 0x80
STATUS = 0x81

class StopReason(enum.IntEnum):
    """The reason byte of a STOP (motor-link.md).  The one definition: the policy, the
    daemon's status line, the demo and the mock controller all use it."""

    REQUESTED = 0
    CORRIDOR_LOST = 1
    SENSOR_FAULT = 2
    SHUTDOWN = 3
    LOW_CONFIDENCE = 4

    @property
    def label(self) -> str:
        """The spec's words, for people: ``"corridor lost"``."""
        return self.name.lower().replace("_", " ")

    @property
    def key(self) -> str:
        """The counter key of the daemon's statistics: ``"corridor_lost"``."""
        return self.name.lower()


class AckResult(enum.IntEnum):
    """The result byte of an ACK."""

    ACCEPTED = 0
    REJECTED = 1       # e-stop engaged
    UNKNOWN_TYPE = 2

    @property
    def label(self) -> str:
        return self.name.lower().replace("_", " ")


class ControllerState(enum.IntEnum):
    """The state byte of a STATUS."""

    IDLE = 0
    DRIVING = 1
    FAILSAFE = 2
    ESTOP = 3

    @property
    def label(self) -> str:
        """``"idle"``, ``"driving"``, ``"failsafe"``, ``"e-stop"`` (the words of the logs and JSON)."""
        return "e-stop" if self is ControllerState.ESTOP else self.name.lower()


def state_label(state: int) -> str:
    """The label of a state byte, ``unknown(N)`` for a value the spec does not define."""
    try:
        return ControllerState(state).label
    except ValueError:
        return f"unknown({state})"


def stop_label(reason: int) -> str:
    """The label of a STOP reason byte, the number itself for one the spec does not define."""
    try:
        return StopReason(reason).label
    except ValueError:
        return str(reason)


# the module-level names of the enum members (older code and tests use them)
STOP_REQUESTED = StopReason.REQUESTED
STOP_CORRIDOR_LOST = StopReason.CORRIDOR_LOST
STOP_SENSOR_FAULT = StopReason.SENSOR_FAULT
STOP_SHUTDOWN = StopReason.SHUTDOWN
STOP_LOW_CONFIDENCE = StopReason.LOW_CONFIDENCE
STOP_REASON_NAMES = {r.value: r.label for r in StopReason}

ACK_ACCEPTED = AckResult.ACCEPTED
ACK_REJECTED = AckResult.REJECTED
ACK_UNKNOWN_TYPE = AckResult.UNKNOWN_TYPE
ACK_RESULT_NAMES = {r.value: r.label for r in AckResult}

STATE_IDLE = ControllerState.IDLE
STATE_DRIVING = ControllerState.DRIVING
STATE_FAILSAFE = ControllerState.FAILSAFE
STATE_ESTOP = ControllerState.ESTOP
STATE_NAMES = {s.value: s.label for s in ControllerState}

I16_MIN, I16_MAX = -32768, 32767
U8_MAX, U16_MAX, U32_MAX = 0xFF, 0xFFFF, 0xFFFFFFFF

#: Every reason a :class:`StreamDecoder` drops a frame for.
DROP_REASONS = ("cobs", "oversize", "short", "crc", "version", "type", "size")


# --------------------------------------------------------------------------- COBS, CRC

def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (the result holds no 0x00; the delimiter is not added)."""
    data = bytes(data)
    out = bytearray()
    start = 0
    final_zero = True  # the last block ended with a (virtual) zero: emit a closing block
    for idx, byte in enumerate(data):
        if byte == 0:
            final_zero = True
            out.append(idx - start + 1)
            out += data[start:idx]
            start = idx + 1
        elif idx - start == 0xFD:  # a full block of 254 non-zero bytes
            final_zero = False
            out.append(0xFF)
            out += data[start:idx + 1]
            start = idx + 1
    if start != len(data) or final_zero:
        out.append(len(data) - start + 1)
        out += data[start:]
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS frame (without its delimiter); :class:`DecodeError` ``cobs`` if malformed."""
    data = bytes(data)
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise DecodeError("cobs", f"COBS: zero byte at offset {i} inside a frame")
        end = i + code
        if end > n:
            raise DecodeError("cobs", f"COBS: block at offset {i} claims {code - 1} bytes, {n - i - 1} left")
        block = data[i + 1:end]
        if 0 in block:
            raise DecodeError("cobs", f"COBS: zero byte at offset {i + 1 + block.index(0)} inside a frame")
        out += block
        i = end
        if code < 0xFF and i < n:
            out.append(0)
    return bytes(out)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``."""
    return binascii.crc_hqx(bytes(data), 0xFFFF)


# --------------------------------------------------------------------------- messages

def _check_int(name: str, value: object, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise EncodeError(f"{name} must be an integer, got {value!r}")
    if not lo <= value <= hi:
        raise EncodeError(f"{name} = {value} is out of range [{lo}, {hi}]")


def _clamp_i16(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise EncodeError(f"{name} must be an integer, got {value!r}")
    return max(I16_MIN, min(I16_MAX, value))


def _round_half_away(x: float) -> float:
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


def _scaled_int(name: str, value: float, scale: float, lo: int, hi: int) -> int:
    """round(value * scale) clamped to [lo, hi]; NaN is an EncodeError, +-inf clamps."""
    try:
        x = float(value) * scale
    except (TypeError, ValueError) as exc:
        raise EncodeError(f"{name} must be a number, got {value!r}") from exc
    if math.isnan(x):
        raise EncodeError(f"{name} is NaN")
    if x >= hi:
        return hi
    if x <= lo:
        return lo
    return int(max(lo, min(hi, _round_half_away(x))))


class Message:
    """Base of the message dataclasses: ``TYPE`` (wire type), ``NAME``, ``FORMAT`` (payload struct)."""

    TYPE: ClassVar[int]
    NAME: ClassVar[str]
    FORMAT: ClassVar[struct.Struct]

    def payload(self) -> bytes:  # pragma: no cover - overridden
        raise NotImplementedError

    @classmethod
    def from_payload(cls, payload: bytes) -> "Message":  # pragma: no cover - overridden
        raise NotImplementedError

    def fields(self) -> dict:
        """The message's fields as a plain dict (for logs)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True)
class Drive(Message):
    """DRIVE (0x01): a steering correction.  Heading and offset are clamped to i16."""

    TYPE: ClassVar[int] = DRIVE
    NAME: ClassVar[str] = "DRIVE"
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<hhHBB")

    heading_mrad: int
    offset_mm: int
    speed_limit_mm_s: int
    confidence: int  # 0..255
    left_seen: bool = False
    right_seen: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "heading_mrad", _clamp_i16("heading_mrad", self.heading_mrad))
        object.__setattr__(self, "offset_mm", _clamp_i16("offset_mm", self.offset_mm))
        _check_int("speed_limit_mm_s", self.speed_limit_mm_s, 0, U16_MAX)
        _check_int("confidence", self.confidence, 0, U8_MAX)
        object.__setattr__(self, "left_seen", bool(self.left_seen))
        object.__setattr__(self, "right_seen", bool(self.right_seen))

    @classmethod
    def from_floats(cls, heading_rad: float, offset_m: float, speed_limit_mm_s: float,
                    confidence: float, left_seen: bool = True, right_seen: bool = True) -> "Drive":
        """A DRIVE from the estimator's units: radians, metres, mm/s, confidence 0..1.

        Each value is rounded half away from zero and clamped to its wire range
        (heading/offset to i16, speed to 0..65535, confidence*255 to 0..255);
        NaN raises :class:`EncodeError`.
        """
        return cls(
            heading_mrad=_scaled_int("heading_rad", heading_rad, 1000.0, I16_MIN, I16_MAX),
            offset_mm=_scaled_int("offset_m", offset_m, 1000.0, I16_MIN, I16_MAX),
            speed_limit_mm_s=_scaled_int("speed_limit_mm_s", speed_limit_mm_s, 1.0, 0, U16_MAX),
            confidence=_scaled_int("confidence", confidence, 255.0, 0, U8_MAX),
            left_seen=bool(left_seen),
            right_seen=bool(right_seen),
        )

    @property
    def flags(self) -> int:
        return (1 if self.left_seen else 0) | (2 if self.right_seen else 0)

    def payload(self) -> bytes:
        return self.FORMAT.pack(self.heading_mrad, self.offset_mm, self.speed_limit_mm_s,
                                self.confidence, self.flags)

    @classmethod
    def from_payload(cls, payload: bytes) -> "Drive":
        h, o, v, c, flags = cls.FORMAT.unpack(payload)
        # Bits 2..7 of flags are reserved: ignored on receipt, never set on send.
        return cls(h, o, v, c, bool(flags & 1), bool(flags & 2))


@dataclass(frozen=True)
class Stop(Message):
    """STOP (0x02): stop at once.  ``reason``: 0 requested, 1 corridor lost, 2 sensor fault,
    3 shutdown, 4 low confidence (any u8 is carried; the host sends only 0..4)."""

    TYPE: ClassVar[int] = STOP
    NAME: ClassVar[str] = "STOP"
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<B")

    reason: int = STOP_REQUESTED

    def __post_init__(self) -> None:
        _check_int("reason", self.reason, 0, U8_MAX)

    def payload(self) -> bytes:
        return self.FORMAT.pack(self.reason)

    @classmethod
    def from_payload(cls, payload: bytes) -> "Stop":
        return cls(*cls.FORMAT.unpack(payload))


@dataclass(frozen=True)
class Ping(Message):
    """PING (0x03): keep-alive carrying the host's uptime in ms (mod 2**32)."""

    TYPE: ClassVar[int] = PING
    NAME: ClassVar[str] = "PING"
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<I")

    host_uptime_ms: int = 0

    def __post_init__(self) -> None:
        _check_int("host_uptime_ms", self.host_uptime_ms, 0, U32_MAX)

    def payload(self) -> bytes:
        return self.FORMAT.pack(self.host_uptime_ms)

    @classmethod
    def from_payload(cls, payload: bytes) -> "Ping":
        return cls(*cls.FORMAT.unpack(payload))


@dataclass(frozen=True)
class Ack(Message):
    """ACK (0x80): ``result`` 0 accepted, 1 rejected (e-stop engaged), 2 unknown type."""

    TYPE: ClassVar[int] = ACK
    NAME: ClassVar[str] = "ACK"
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<BB")

    acked_seq: int
    result: int = ACK_ACCEPTED

    def __post_init__(self) -> None:
        _check_int("acked_seq", self.acked_seq, 0, U8_MAX)
        _check_int("result", self.result, 0, U8_MAX)

    def payload(self) -> bytes:
        return self.FORMAT.pack(self.acked_seq, self.result)

    @classmethod
    def from_payload(cls, payload: bytes) -> "Ack":
        return cls(*cls.FORMAT.unpack(payload))


@dataclass(frozen=True)
class Status(Message):
    """STATUS (0x81), 10 Hz: state (0 idle, 1 driving, 2 failsafe, 3 e-stop), battery, wheels, faults."""

    TYPE: ClassVar[int] = STATUS
    NAME: ClassVar[str] = "STATUS"
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<BHhhB")

    state: int
    battery_mv: int = 0
    left_wheel_mm_s: int = 0
    right_wheel_mm_s: int = 0
    fault_bits: int = 0

    def __post_init__(self) -> None:
        _check_int("state", self.state, 0, U8_MAX)
        _check_int("battery_mv", self.battery_mv, 0, U16_MAX)
        _check_int("left_wheel_mm_s", self.left_wheel_mm_s, I16_MIN, I16_MAX)
        _check_int("right_wheel_mm_s", self.right_wheel_mm_s, I16_MIN, I16_MAX)
        _check_int("fault_bits", self.fault_bits, 0, U8_MAX)

    @property
    def state_name(self) -> str:
        return state_label(self.state)

    def payload(self) -> bytes:
        return self.FORMAT.pack(self.state, self.battery_mv, self.left_wheel_mm_s,
                                self.right_wheel_mm_s, self.fault_bits)

    @classmethod
    def from_payload(cls, payload: bytes) -> "Status":
        return cls(*cls.FORMAT.unpack(payload))


MessageT = Union[Drive, Stop, Ping, Ack, Status]
MESSAGE_TYPES: dict[int, type] = {m.TYPE: m for m in (Drive, Stop, Ping, Ack, Status)}
HOST_TYPES = frozenset({DRIVE, STOP, PING})  # what a controller accepts
CONTROLLER_TYPES = frozenset({ACK, STATUS})  # what a host accepts


@dataclass(frozen=True)
class Packet:
    """A decoded packet: the sender's ``seq`` and the message."""

    seq: int
    message: MessageT


# --------------------------------------------------------------------------- packets

def encode_packet(message: Message, seq: int) -> bytes:
    """The bytes on the wire for ``message`` with sequence number ``seq``: COBS frame + 0x00."""
    return frame(raw_packet(message, seq))


def raw_packet(message: Message, seq: int) -> bytes:
    """The decoded packet bytes (header, payload, CRC), before COBS."""
    if not isinstance(message, Message) or type(message) not in MESSAGE_TYPES.values():
        raise EncodeError(f"not a motor-link message: {message!r}")
    _check_int("seq", seq, 0, U8_MAX)
    body = HEADER.pack(VERSION, message.TYPE, seq) + message.payload()
    return body + CRC.pack(crc16(body))


def frame(raw: bytes) -> bytes:
    """COBS-encode a decoded packet and append the delimiter."""
    return cobs_encode(raw) + b"\x00"


def decode_packet(encoded: bytes, accept: Optional[Iterable[int]] = None) -> Packet:
    """Decode one COBS frame (without the 0x00 delimiter) strictly.

    ``accept``: the message types this receiver understands (default: all five).
    Raises :class:`DecodeError` with ``reason`` ``oversize``, ``cobs``,
    ``short``, ``crc``, ``version``, ``type`` (valid CRC and version but a type
    not in ``accept``; ``seq``/``type`` attributes are set so a controller can
    ACK it with result 2) or ``size`` (payload size wrong for the type).
    """
    if len(encoded) > MAX_FRAME:
        raise DecodeError("oversize", f"frame of {len(encoded)} encoded bytes exceeds {MAX_FRAME}")
    raw = cobs_decode(encoded)
    return parse_raw(raw, accept)


def parse_raw(raw: bytes, accept: Optional[Iterable[int]] = None) -> Packet:
    """Validate and parse a decoded (post-COBS) packet; see :func:`decode_packet`."""
    n = len(raw)
    if n > MAX_PACKET:
        raise DecodeError("oversize", f"packet of {n} bytes exceeds {MAX_PACKET}")
    if n < HEADER.size + CRC.size:
        raise DecodeError("short", f"packet of {n} bytes is shorter than header and CRC ({HEADER.size + CRC.size})")
    body, (got,) = raw[:-2], CRC.unpack(raw[-2:])
    want = crc16(body)
    if got != want:
        raise DecodeError("crc", f"CRC mismatch: packet says 0x{got:04X}, computed 0x{want:04X}")
    version, mtype, seq = HEADER.unpack(body[:3])
    if version != VERSION:
        raise DecodeError("version", f"unknown protocol version {version} (expected {VERSION})")
    cls = MESSAGE_TYPES.get(mtype)
    if cls is None or (accept is not None and mtype not in accept):
        raise DecodeError("type", f"unknown message type 0x{mtype:02X} (seq {seq})", seq=seq, type=mtype)
    payload = body[3:]
    if len(payload) != cls.FORMAT.size:
        raise DecodeError("size", f"{cls.NAME} payload of {len(payload)} bytes, expected {cls.FORMAT.size}")
    try:
        message = cls.from_payload(payload)
    except EncodeError as exc:  # pragma: no cover - every unpacked value is in range
        raise DecodeError("size", f"{cls.NAME} payload invalid: {exc}") from exc
    return Packet(seq, message)


@dataclass
class StreamDecoder:
    """Incremental decoder of a delimited COBS byte stream.

    ``feed(chunk)`` returns the packets completed by ``chunk`` (any split of the
    stream gives the same packets).  A frame is dropped (and counted in
    ``drops[reason]``) if it is malformed; a frame growing past ``MAX_FRAME``
    bytes is dropped as ``oversize`` and everything up to the next 0x00 is
    discarded.  Empty frames (consecutive delimiters) are ignored, uncounted.
    ``on_drop(error)``, if set, is called with each drop's :class:`DecodeError`.
    """

    accept: Optional[frozenset] = None
    on_drop: Optional[Callable[[DecodeError], None]] = None
    drops: dict = field(default_factory=lambda: {r: 0 for r in DROP_REASONS})
    packets: int = 0
    _buf: bytearray = field(default_factory=bytearray, repr=False)
    _overflow: bool = field(default=False, repr=False)

    @property
    def dropped(self) -> int:
        return sum(self.drops.values())

    def reset(self) -> None:
        """Forget a partial frame (e.g. after reopening the port)."""
        self._buf.clear()
        self._overflow = False

    def _drop(self, err: DecodeError) -> None:
        self.drops[err.reason] = self.drops.get(err.reason, 0) + 1
        if self.on_drop is not None:
            self.on_drop(err)

    def feed(self, data: bytes) -> list[Packet]:
        out: list[Packet] = []
        buf = self._buf
        start = 0
        data = bytes(data)
        n = len(data)
        while start < n:
            end = data.find(b"\x00", start)
            chunk_end = n if end < 0 else end
            if not self._overflow:
                buf += data[start:chunk_end]
                if len(buf) > MAX_FRAME:
                    self._overflow = True
                    buf.clear()
            if end < 0:
                break
            # a delimiter: close the frame
            if self._overflow:
                self._overflow = False
                self._drop(DecodeError("oversize", f"frame longer than {MAX_FRAME} encoded bytes"))
            elif buf:
                try:
                    pkt = decode_packet(bytes(buf), self.accept)
                except DecodeError as err:
                    self._drop(err)
                else:
                    self.packets += 1
                    out.append(pkt)
            buf.clear()
            start = end + 1
        return out
