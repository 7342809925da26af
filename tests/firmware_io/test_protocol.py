"""The wire codec against the spec (shared/specs/motor-link.md), byte for byte."""

from __future__ import annotations

import math
import struct

import pytest
from cobs import cobs as ref_cobs
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from firmware_io import protocol as P
from firmware_io.errors import DecodeError, EncodeError, FirmwareIOError

i16 = st.integers(-32768, 32767)
u8 = st.integers(0, 255)
u16 = st.integers(0, 65535)
u32 = st.integers(0, 2**32 - 1)

drives = st.builds(P.Drive, i16, i16, u16, u8, st.booleans(), st.booleans())
stops = st.builds(P.Stop, u8)
pings = st.builds(P.Ping, u32)
acks = st.builds(P.Ack, u8, u8)
statuses = st.builds(P.Status, u8, u16, i16, i16, u8)
messages = st.one_of(drives, stops, pings, acks, statuses)
packets = st.builds(P.Packet, u8, messages)

#: no per-example deadline: a loaded 2-core machine must not make these flaky
NO_DEADLINE = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- CRC and COBS

def test_crc_check_value():
    assert P.crc16(b"123456789") == 0x29B1


def test_crc_is_ccitt_false_bitwise():
    """An independent bitwise CRC-16/CCITT-FALSE agrees with crc16."""
    def slow(data: bytes) -> int:
        crc = 0xFFFF
        for byte in data:
            crc ^= byte << 8
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
                crc &= 0xFFFF
        return crc
    for data in (b"", b"\x00", b"\xff" * 7, bytes(range(64)), b"123456789"):
        assert P.crc16(data) == slow(data)


@NO_DEADLINE
@given(st.binary(max_size=1100))
def test_cobs_encode_matches_reference(data):
    enc = P.cobs_encode(data)
    assert enc == ref_cobs.encode(data)
    assert 0 not in enc
    assert P.cobs_decode(enc) == data


@pytest.mark.parametrize("data", [b"", b"\x00", b"\x00\x00", b"\x11\x22\x00\x33", bytes(range(1, 255)),
                                  bytes(range(1, 256)), bytes([1]) * 253, bytes([1]) * 254, bytes([1]) * 255,
                                  bytes([1]) * 254 + b"\x00", b"\x00" + bytes([7]) * 600])
def test_cobs_edge_cases_match_reference(data):
    assert P.cobs_encode(data) == ref_cobs.encode(data)
    assert P.cobs_decode(ref_cobs.encode(data)) == data


@NO_DEADLINE
@given(st.binary(max_size=300))
def test_cobs_decode_agrees_with_reference_on_any_input(data):
    try:
        want = ref_cobs.decode(data)
    except ref_cobs.DecodeError:
        with pytest.raises(DecodeError) as info:
            P.cobs_decode(data)
        assert info.value.reason == "cobs"
    else:
        assert P.cobs_decode(data) == want


def test_known_spec_vectors():
    """Hand-assembled packets: the layout of the spec table, little-endian."""
    body = bytes([1, 0x01, 7]) + struct.pack("<hhHBB", 100, -50, 300, 128, 0b11)
    raw = body + struct.pack("<H", P.crc16(body))
    drive = P.Drive(100, -50, 300, 128, True, True)
    assert P.raw_packet(drive, 7) == raw
    assert P.encode_packet(drive, 7) == ref_cobs.encode(raw) + b"\x00"
    assert P.encode_packet(P.Stop(3), 0) == ref_cobs.encode(
        bytes([1, 2, 0, 3]) + struct.pack("<H", P.crc16(bytes([1, 2, 0, 3])))) + b"\x00"
    ping = bytes([1, 3, 255]) + struct.pack("<I", 0xDEADBEEF)
    assert P.raw_packet(P.Ping(0xDEADBEEF), 255) == ping + struct.pack("<H", P.crc16(ping))
    ack = bytes([1, 0x80, 9, 41, 2])
    assert P.decode_packet(ref_cobs.encode(ack + struct.pack("<H", P.crc16(ack)))) == P.Packet(9, P.Ack(41, 2))
    status = bytes([1, 0x81, 200]) + struct.pack("<BHhhB", 2, 12345, -100, 250, 0x81)
    pkt = P.decode_packet(ref_cobs.encode(status + struct.pack("<H", P.crc16(status))))
    assert pkt == P.Packet(200, P.Status(2, 12345, -100, 250, 0x81))
    assert pkt.message.state_name == "failsafe"


def test_payload_sizes_are_the_specs():
    assert {m.NAME: m.FORMAT.size for m in P.MESSAGE_TYPES.values()} == {
        "DRIVE": 8, "STOP": 1, "PING": 4, "ACK": 2, "STATUS": 8}
    assert {m.NAME: m.TYPE for m in P.MESSAGE_TYPES.values()} == {
        "DRIVE": 0x01, "STOP": 0x02, "PING": 0x03, "ACK": 0x80, "STATUS": 0x81}


# --------------------------------------------------------------------------- messages

@NO_DEADLINE
@given(packets)
def test_every_message_round_trips(pkt):
    wire = P.encode_packet(pkt.message, pkt.seq)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    assert len(P.cobs_decode(wire[:-1])) <= P.MAX_PACKET
    assert P.decode_packet(wire[:-1]) == pkt
    assert P.StreamDecoder().feed(wire) == [pkt]


@NO_DEADLINE
@given(st.lists(packets, max_size=20), st.data())
def test_stream_of_packets_split_anywhere(pkts, data):
    wire = b"".join(P.encode_packet(p.message, p.seq) for p in pkts)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=10)))
    dec = P.StreamDecoder()
    out = []
    prev = 0
    for c in cuts + [len(wire)]:
        out += dec.feed(wire[prev:c])
        prev = c
    assert out == pkts
    assert dec.dropped == 0


def test_drive_clamps_heading_and_offset_never_wraps():
    d = P.Drive(40000, -40000, 0, 0)
    assert (d.heading_mrad, d.offset_mm) == (32767, -32768)
    back = P.decode_packet(P.encode_packet(d, 1)[:-1]).message
    assert (back.heading_mrad, back.offset_mm) == (32767, -32768)


@pytest.mark.parametrize("heading,offset,want_h,want_o", [
    (0.0, 0.0, 0, 0),
    (0.1234, -0.0456, 123, -46),
    (0.0005, -0.0005, 1, -1),          # half away from zero
    (32.767, -32.768, 32767, -32768),
    (40.0, -40.0, 32767, -32768),      # clamped
    (-1e9, 1e9, -32768, 32767),
    (math.inf, -math.inf, 32767, -32768),
])
def test_drive_from_floats_rounds_and_clamps(heading, offset, want_h, want_o):
    d = P.Drive.from_floats(heading, offset, 250.4, 0.5, True, False)
    assert (d.heading_mrad, d.offset_mm) == (want_h, want_o)
    assert d.speed_limit_mm_s == 250 and d.confidence == 128
    assert d.left_seen and not d.right_seen and d.flags == 1


def test_drive_from_floats_speed_and_confidence_ranges():
    assert P.Drive.from_floats(0, 0, -5, -0.2).speed_limit_mm_s == 0
    assert P.Drive.from_floats(0, 0, 1e6, 7).speed_limit_mm_s == 65535
    assert P.Drive.from_floats(0, 0, 0, -0.2).confidence == 0
    assert P.Drive.from_floats(0, 0, 0, 1.0).confidence == 255
    assert P.Drive.from_floats(0, 0, 0, 3.0).confidence == 255
    assert P.Drive.from_floats(0, 0, 0, 0.0, False, True).flags == 2
    for bad in (dict(heading_rad=math.nan), dict(offset_m=math.nan), dict(confidence=math.nan),
                dict(speed_limit_mm_s=math.nan), dict(heading_rad="x")):
        kwargs = dict(heading_rad=0.0, offset_m=0.0, speed_limit_mm_s=0.0, confidence=0.0) | bad
        with pytest.raises(EncodeError):
            P.Drive.from_floats(**kwargs)


@NO_DEADLINE
@given(st.floats(allow_nan=False), st.floats(allow_nan=False))
def test_drive_from_floats_is_monotonic_clamp(h, o):
    d = P.Drive.from_floats(h, o, 100, 0.5)
    assert -32768 <= d.heading_mrad <= 32767 and -32768 <= d.offset_mm <= 32767
    if h > 0:
        assert d.heading_mrad >= 0
    if h < 0:
        assert d.heading_mrad <= 0
    if abs(h) < 30:
        assert abs(d.heading_mrad - h * 1000) <= 0.5 + 1e-6


@pytest.mark.parametrize("make", [
    lambda: P.Drive(0, 0, 70000, 0), lambda: P.Drive(0, 0, -1, 0), lambda: P.Drive(0, 0, 0, 256),
    lambda: P.Drive(0.5, 0, 0, 0), lambda: P.Stop(256), lambda: P.Stop(-1), lambda: P.Ping(2**32),
    lambda: P.Ack(256, 0), lambda: P.Status(0, 70000), lambda: P.Status(0, 0, 40000),
    lambda: P.Stop(True),
])
def test_out_of_range_fields_are_encode_errors(make):
    with pytest.raises(EncodeError):
        make()


def test_encode_rejects_bad_seq_and_non_messages():
    with pytest.raises(EncodeError):
        P.encode_packet(P.Stop(0), 256)
    with pytest.raises(EncodeError):
        P.encode_packet("DRIVE", 0)  # type: ignore[arg-type]
    assert issubclass(EncodeError, FirmwareIOError) and issubclass(DecodeError, FirmwareIOError)


def _raw(version, mtype, seq, payload, crc=None):
    body = bytes([version, mtype, seq]) + payload
    return body + struct.pack("<H", P.crc16(body) if crc is None else crc)


@pytest.mark.parametrize("raw,reason", [
    (_raw(2, 0x02, 0, b"\x00"), "version"),
    (_raw(0, 0x02, 0, b"\x00"), "version"),
    (_raw(1, 0x42, 5, b"\x00"), "type"),
    (_raw(1, 0x02, 0, b""), "size"),
    (_raw(1, 0x02, 0, b"\x00\x00"), "size"),
    (_raw(1, 0x01, 0, b"\x00" * 7), "size"),
    (_raw(1, 0x81, 0, b"\x00" * 9), "size"),
    (_raw(1, 0x02, 0, b"\x00", crc=0x1234), "crc"),
    (b"\x01\x02\x00\x00", "short"),
    (bytes([1, 2, 3]) + b"\x00" * 62, "oversize"),
])
def test_strict_validation(raw, reason):
    with pytest.raises(DecodeError) as info:
        P.decode_packet(P.cobs_encode(raw))
    assert info.value.reason == reason
    dec = P.StreamDecoder()
    assert dec.feed(P.frame(raw)) == []
    assert dec.drops[reason] == 1 and dec.dropped == 1


def test_unknown_type_error_carries_seq_and_type():
    with pytest.raises(DecodeError) as info:
        P.decode_packet(P.cobs_encode(_raw(1, 0x42, 77, b"abc")))
    assert (info.value.reason, info.value.seq, info.value.type) == ("type", 77, 0x42)
    # a known type this receiver does not accept is also "type"
    with pytest.raises(DecodeError) as info:
        P.decode_packet(P.encode_packet(P.Ack(1, 0), 3)[:-1], accept=P.HOST_TYPES)
    assert (info.value.reason, info.value.seq, info.value.type) == ("type", 3, 0x80)


def test_reserved_drive_flag_bits_are_ignored():
    raw = _raw(1, 0x01, 0, struct.pack("<hhHBB", 1, 2, 3, 4, 0xFE))
    d = P.decode_packet(P.cobs_encode(raw)).message
    assert d == P.Drive(1, 2, 3, 4, False, True)


# --------------------------------------------------------------------------- the stream decoder

@NO_DEADLINE
@given(st.lists(st.binary(max_size=200), max_size=20))
def test_random_byte_streams_never_raise(chunks):
    dec = P.StreamDecoder(on_drop=lambda e: None)
    for c in chunks:
        for pkt in dec.feed(c):
            assert isinstance(pkt, P.Packet)
            # anything accepted re-encodes to a valid packet
            assert P.decode_packet(P.encode_packet(pkt.message, pkt.seq)[:-1]) == pkt


@NO_DEADLINE
@given(packets)
def test_a_flipped_bit_anywhere_in_the_packet_is_rejected(pkt):
    raw = P.raw_packet(pkt.message, pkt.seq)
    for bit in range(len(raw) * 8):
        bad = bytearray(raw)
        bad[bit // 8] ^= 1 << (bit % 8)
        dec = P.StreamDecoder()
        assert dec.feed(P.frame(bytes(bad))) == [], f"bit {bit} flipped was accepted"
        assert dec.dropped == 1


@NO_DEADLINE
@given(packets)
def test_a_flipped_bit_anywhere_in_the_frame_is_rejected(pkt):
    """Flips in the COBS-encoded bytes (code bytes too) never yield a packet."""
    wire = P.encode_packet(pkt.message, pkt.seq)
    for bit in range((len(wire) - 1) * 8):
        bad = bytearray(wire)
        bad[bit // 8] ^= 1 << (bit % 8)
        dec = P.StreamDecoder()
        got = dec.feed(bytes(bad))
        assert got == [], f"bit {bit} flipped in the frame was accepted: {got}"
        assert dec.dropped >= 1


@NO_DEADLINE
@given(st.lists(packets, min_size=1, max_size=12), st.data())
def test_entering_a_stream_at_any_offset_recovers_at_next_delimiter(pkts, data):
    frames = [P.encode_packet(p.message, p.seq) for p in pkts]
    wire = b"".join(frames)
    k = data.draw(st.integers(0, len(wire)))
    starts = []
    pos = 0
    for f in frames:
        starts.append(pos)
        pos += len(f)
    expected = [p for p, s in zip(pkts, starts) if s >= k]
    got = P.StreamDecoder().feed(wire[k:])
    # every packet that starts at or after the entry point arrives, in order; the cut
    # frame (if any) is rejected (a CRC collision on a fragment would add one in front)
    assert got[len(got) - len(expected):] == expected
    assert len(got) - len(expected) in (0, 1)
    if len(got) > len(expected):  # pragma: no cover - needs a 1-in-65536 CRC collision
        assume(False)


def test_garbage_then_packets_resynchronise():
    pkt = P.Packet(4, P.Ack(3, 0))
    wire = P.encode_packet(pkt.message, pkt.seq)
    dec = P.StreamDecoder()
    assert dec.feed(b"\xff\x13garbage" + b"\x00" + wire + b"\x01\x02\x03\x00\x00" + wire) == [pkt, pkt]
    assert dec.dropped == 2


def test_oversize_frame_is_dropped_and_stream_recovers():
    pkt = P.Packet(9, P.Stop(1))
    wire = P.encode_packet(pkt.message, pkt.seq)
    dec = P.StreamDecoder()
    # an endless frame without delimiter, fed in pieces: memory stays bounded
    for _ in range(100):
        assert dec.feed(b"\x05" * 100) == []
        assert len(dec._buf) <= P.MAX_FRAME
    assert dec.feed(b"\x00" + wire) == [pkt]
    assert dec.drops["oversize"] == 1 and dec.dropped == 1
    # exactly MAX_FRAME encoded bytes is not oversize (a 64-byte packet fits)
    dec2 = P.StreamDecoder()
    assert dec2.feed(b"\x01" * P.MAX_FRAME + b"\x00") == []
    assert dec2.drops["oversize"] == 0
    assert dec2.feed(b"\x01" * (P.MAX_FRAME + 1) + b"\x00") == []
    assert dec2.drops["oversize"] == 1


def test_empty_frames_are_ignored_uncounted():
    dec = P.StreamDecoder()
    assert dec.feed(b"\x00\x00\x00") == []
    assert dec.dropped == 0


def test_on_drop_sees_every_drop():
    seen = []
    dec = P.StreamDecoder(on_drop=seen.append)
    dec.feed(b"\x01\x01\x00" + P.frame(_raw(1, 0x02, 0, b"\x00", crc=1)) + P.frame(_raw(1, 0x55, 8, b"")))
    assert [e.reason for e in seen] == ["short", "crc", "type"]
    assert seen[2].seq == 8
