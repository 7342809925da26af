"""The mock controller against the spec, driven packet by packet by a raw host over a real pty."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time

import pytest
from fio_helpers import RawHost, records, wait_until

from firmware_io import protocol as P
from firmware_io.mock import MockController


def _raw(version, mtype, seq, payload, crc=None):
    body = bytes([version, mtype, seq]) + payload
    return body + struct.pack("<H", P.crc16(body) if crc is None else crc)


def test_every_valid_host_packet_is_acked_with_its_seq_within_20ms(mock, host):
    for msg in (P.Ping(12), P.Drive(10, -20, 300, 200, True, False), P.Ping(34), P.Stop(0),
                P.Drive(0, 0, 0, 0), P.Stop(4)):
        seq = host.send(msg)
        ack = host.wait_ack(seq)
        assert ack == P.Ack(seq, P.ACK_ACCEPTED), msg
    # (the log record of a packet is written just after its ACK)
    assert wait_until(lambda: len([r for r in records(mock) if r["type"] in ("DRIVE", "STOP", "PING")]) == 6)
    recs = [r for r in records(mock) if r["type"] in ("DRIVE", "STOP", "PING")]
    assert [r["type"] for r in recs] == ["PING", "DRIVE", "PING", "STOP", "DRIVE", "STOP"]
    # the mock's own measurement from receipt to ACK written
    assert all(r["ack"] == 0 and r["ack_ms"] <= 20.0 for r in recs), recs


def test_seq_wraps_and_any_seq_is_acked(mock, host):
    for seq in (254, 255, 0, 1, 128):
        host.send(P.Ping(1), seq=seq)
        assert host.wait_ack(seq) == P.Ack(seq, 0)


def test_drive_fields_are_logged_exactly(mock, host):
    d = P.Drive(-32768, 32767, 65535, 255, False, True)
    seq = host.send(d)
    assert host.wait_ack(seq)
    assert wait_until(lambda: records(mock, "DRIVE"))
    rec = records(mock, "DRIVE")[-1]
    assert rec["seq"] == seq
    assert {k: rec[k] for k in ("heading_mrad", "offset_mm", "speed_limit_mm_s", "confidence",
                                "left_seen", "right_seen")} == d.fields()
    assert mock.last_drive == d


def test_status_at_10_hz_with_its_own_seq_counter(mock, host):
    got = host.pump(1.55)
    statuses = [(t, p) for t, p in got if isinstance(p.message, P.Status)]
    # 10 Hz over 1.55 s: 15 or 16 on time; generous margins for a loaded machine
    assert 12 <= len(statuses) <= 18, len(statuses)
    seqs = [p.seq for _, p in statuses]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:])), seqs
    assert all(p.message.state == P.STATE_IDLE and p.message.battery_mv == 12600 for _, p in statuses)
    assert all(p.message.left_wheel_mm_s == 0 == p.message.right_wheel_mm_s for _, p in statuses)


def test_controller_seq_counts_acks_and_statuses_together(mock, host):
    for _ in range(5):
        host.wait_ack(host.send(P.Ping(0)))
    host.pump(0.25)
    seqs = [p.seq for _, p in host.received]
    assert len(seqs) >= 7
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:])), seqs


def test_failsafe_trips_300ms_after_last_keepalive(mock, host):
    host.wait_ack(host.send(P.Drive(0, 0, 200, 255, True, True)))
    for _ in range(6):  # keep alive with PINGs for a while: no failsafe
        time.sleep(0.08)
        host.wait_ack(host.send(P.Ping(1)))
    assert mock.state == P.STATE_DRIVING
    assert wait_until(lambda: mock.state == P.STATE_FAILSAFE, 2.0)
    last = [r for r in records(mock) if r["type"] in ("DRIVE", "PING")][-1]
    trip = [r for r in records(mock, "STATE") if r["to"] == P.STATE_FAILSAFE]
    assert len(trip) == 1 and trip[0]["from"] == P.STATE_DRIVING and trip[0]["cause"] == "failsafe"
    delay = trip[0]["t"] - last["t"]
    assert 0.300 <= delay <= 0.350, delay
    # STATUS reports it; a PING does not leave failsafe, the next DRIVE does
    host.pump(0.25)
    assert host.statuses()[-1][1].state == P.STATE_FAILSAFE
    host.wait_ack(host.send(P.Ping(2)))
    host.pump(0.05)
    assert mock.state == P.STATE_FAILSAFE
    host.wait_ack(host.send(P.Drive(0, 0, 200, 255, True, True)))
    assert mock.state == P.STATE_DRIVING


def test_stop_idles_at_once_until_next_drive_and_no_failsafe_from_idle(mock, host):
    host.wait_ack(host.send(P.Drive(100, 0, 300, 255, True, True)))
    host.pump(0.15)
    s = host.statuses()[-1][1]
    assert s.state == P.STATE_DRIVING and s.right_wheel_mm_s > s.left_wheel_mm_s > 0  # turning left
    host.wait_ack(host.send(P.Stop(P.STOP_CORRIDOR_LOST)))
    assert mock.state == P.STATE_IDLE
    st = records(mock, "STATE")[-1]
    assert (st["from"], st["to"], st["cause"]) == (1, 0, "stop(1)")
    host.pump(0.5)  # silent for longer than the failsafe: idle stays idle
    assert mock.state == P.STATE_IDLE
    assert host.statuses()[-1][1].state == P.STATE_IDLE
    assert host.statuses()[-1][1].left_wheel_mm_s == 0
    host.wait_ack(host.send(P.Ping(0)))
    assert mock.state == P.STATE_IDLE
    host.wait_ack(host.send(P.Drive(0, 0, 100, 10)))
    assert mock.state == P.STATE_DRIVING


def test_stop_from_failsafe_goes_idle(mock, host):
    host.wait_ack(host.send(P.Drive(0, 0, 100, 10)))
    assert wait_until(lambda: mock.state == P.STATE_FAILSAFE, 2.0)
    host.wait_ack(host.send(P.Stop(0)))
    assert mock.state == P.STATE_IDLE


def test_unknown_type_is_acked_with_result_2(mock, host):
    host.send_raw(P.frame(_raw(1, 0x42, 99, b"\x01\x02\x03")))
    assert host.wait_ack(99) == P.Ack(99, P.ACK_UNKNOWN_TYPE)
    # a controller-to-host type sent to the controller is not a command it knows either
    host.send_raw(P.encode_packet(P.Status(1), 100))
    assert host.wait_ack(100) == P.Ack(100, P.ACK_UNKNOWN_TYPE)
    assert mock.state == P.STATE_IDLE
    assert wait_until(lambda: len(records(mock, "UNKNOWN")) == 2)
    unk = records(mock, "UNKNOWN")
    assert [(r["msg_type"], r["seq"], r["ack"]) for r in unk] == [(0x42, 99, 2), (0x81, 100, 2)]


@pytest.mark.parametrize("raw,reason", [
    (P.frame(_raw(1, 0x01, 7, struct.pack("<hhHBB", 1, 2, 3, 4, 3), crc=0)), "crc"),
    (P.frame(_raw(2, 0x03, 7, b"\x00" * 4)), "version"),
    (P.frame(_raw(1, 0x01, 7, b"\x00" * 7)), "size"),
    (P.frame(_raw(1, 0x03, 7, b"\x00" * 5)), "size"),
    (P.frame(b"\x01\x03\x07"), "short"),
    (b"\x05\x01\x02\x00", "cobs"),
    (b"\x07" * 200 + b"\x00", "oversize"),
])
def test_bad_packets_are_counted_and_never_acked(mock, host, raw, reason):
    host.wait_ack(host.send(P.Drive(0, 0, 100, 10)))
    host.send_raw(raw)
    assert wait_until(lambda: mock.snapshot()["bad_by_reason"][reason] == 1)
    host.pump(0.1)
    assert not [a for a in host.acks() if a.acked_seq == 7]
    assert mock.snapshot()["bad_by_reason"][reason] == 1
    assert records(mock, "BAD")[-1]["reason"] == reason
    assert "ack" not in records(mock, "BAD")[-1]
    # a bad packet is no keep-alive: the failsafe still trips
    assert wait_until(lambda: mock.state == P.STATE_FAILSAFE, 2.0)
    # and the stream recovers at once
    seq = host.send(P.Ping(5))
    assert host.wait_ack(seq) == P.Ack(seq, 0)


def test_estop_rejects_drive(mock, host):
    host.wait_ack(host.send(P.Drive(0, 0, 100, 10)))
    mock.set_estop(True)
    assert mock.state == P.STATE_ESTOP
    assert host.wait_ack(host.send(P.Drive(0, 0, 100, 10))).result == P.ACK_REJECTED
    assert host.wait_ack(host.send(P.Ping(0))).result == P.ACK_ACCEPTED
    assert host.wait_ack(host.send(P.Stop(0))).result == P.ACK_ACCEPTED
    host.pump(0.45)
    assert mock.state == P.STATE_ESTOP  # no failsafe, no idle while e-stopped
    assert host.statuses()[-1][1].state == P.STATE_ESTOP
    mock.set_estop(False)
    assert mock.state == P.STATE_IDLE
    assert host.wait_ack(host.send(P.Drive(0, 0, 100, 10))).result == P.ACK_ACCEPTED
    assert mock.state == P.STATE_DRIVING
    assert wait_until(lambda: mock.snapshot()["acked"] == 5)
    assert mock.snapshot()["rejected"] == 1


def test_injected_drop_is_never_acked(tmp_path):
    with MockController(drop=1.0, seed=3) as m:
        h = RawHost(m.path)
        try:
            seq = h.send(P.Drive(1, 2, 3, 4))
            assert h.wait_ack(seq, 0.2) is None
            assert m.state == P.STATE_IDLE
            rec = records(m, "DRIVE")[-1]
            assert rec["dropped"] is True and "ack" not in rec
            assert m.snapshot()["dropped"] == 1 and m.snapshot()["acked"] == 0
        finally:
            h.close()


def test_injected_rx_corruption_is_counted_as_crc_and_never_acked():
    with MockController(corrupt_rx=1.0, seed=3) as m:
        h = RawHost(m.path)
        try:
            assert h.wait_ack(h.send(P.Ping(0)), 0.2) is None
            snap = m.snapshot()
            assert snap["corrupted_rx"] == 1 and snap["bad_by_reason"]["crc"] == 1 and snap["acked"] == 0
            assert records(m, "BAD")[-1] == {"t": records(m, "BAD")[-1]["t"], "type": "BAD", "reason": "crc",
                                             "injected": True}
        finally:
            h.close()


def test_injected_tx_corruption_reaches_the_host_as_crc_errors():
    with MockController(corrupt_tx=1.0, seed=3) as m:
        h = RawHost(m.path)
        try:
            h.send(P.Ping(0))
            assert wait_until(lambda: h.pump(0.02) is not None and h.decoder.drops["crc"] >= 3, 5.0)
            assert wait_until(lambda: m.snapshot()["corrupted_tx_by_type"].get("ACK") == 1, 2.0)
            assert h.received == []  # nothing valid arrives
            sent_before = m.snapshot()["corrupted_tx"]
            h.pump(0.03)  # what was sent by now has arrived
            # (the STATUS sent at start, before the host opened the port, is flushed by the open)
            assert sent_before - 1 <= h.decoder.drops["crc"] <= m.snapshot()["corrupted_tx"]
            assert m.snapshot()["corrupted_tx_by_type"]["ACK"] == 1
        finally:
            h.close()


def test_ack_delay():
    with MockController(ack_delay_ms=60) as m:
        h = RawHost(m.path)
        try:
            t = time.monotonic()
            seq = h.send(P.Ping(0))
            assert h.wait_ack(seq, 1.0) == P.Ack(seq, 0)
            assert time.monotonic() - t >= 0.055
            assert records(m, "PING")[-1]["ack_delayed_ms"] == 60.0
        finally:
            h.close()


def test_symlink_created_repointed_and_removed(tmp_path):
    link = str(tmp_path / "motor")
    os.symlink("/nonexistent", link)  # a stale link is re-pointed
    with MockController(link_path=link) as m1:
        assert os.readlink(link) == m1.path
        with MockController(link_path=link) as m2:
            assert os.readlink(link) == m2.path
        assert not os.path.lexists(link)
    assert not os.path.lexists(link)  # m1 does not remove a link it no longer owns (already gone)


def test_stopping_an_older_mock_leaves_the_new_link(tmp_path):
    link = str(tmp_path / "motor")
    m1 = MockController(link_path=link).start()
    m2 = MockController(link_path=link).start()
    m1.stop()
    assert os.readlink(link) == m2.path
    m2.stop()
    assert not os.path.lexists(link)


def test_disconnect_after_closes_the_pty():
    with MockController(disconnect_after_s=0.3) as m:
        h = RawHost(m.path)
        try:
            assert m.disconnected.wait(2.0)
            with pytest.raises(Exception):
                for _ in range(50):
                    h.port.read(10)
                    h.port.write(b"\x00")
            assert records(m)[-1]["type"] == "DISCONNECT"
        finally:
            h.close()


def test_log_file_is_json_lines_flushed_per_line(mock, host, tmp_path):
    host.wait_ack(host.send(P.Drive(5, 6, 7, 8, True, True)))
    host.wait_ack(host.send(P.Stop(2)))
    log = tmp_path / "mock.jsonl"
    assert wait_until(lambda: len(log.read_text().splitlines()) == 4)
    lines = log.read_text().splitlines()  # read while the mock still runs
    recs = [json.loads(x) for x in lines]
    assert [r["type"] for r in recs] == ["DRIVE", "STATE", "STOP", "STATE"]
    assert recs[0] | {"t": 0, "ack_ms": 0} == {"t": 0, "type": "DRIVE", "seq": 0, "heading_mrad": 5,
                                               "offset_mm": 6, "speed_limit_mm_s": 7, "confidence": 8,
                                               "left_seen": True, "right_seen": True, "ack": 0, "ack_ms": 0}
    assert recs[1]["from"] == 0 and recs[1]["to"] == 1
    assert recs[2]["reason"] == 2
    assert all(isinstance(r["t"], float) and r["t"] >= 0 for r in recs)
    assert [r["t"] for r in recs] == sorted(r["t"] for r in recs)


def test_invalid_options():
    with pytest.raises(ValueError):
        MockController(drop=1.5)
    with pytest.raises(ValueError):
        MockController(ack_delay_ms=-1)


# --------------------------------------------------------------------------- as a subprocess

def _cli(*args):
    return [sys.executable, "-m", "kinect_nav", *args]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_pty_prints_path_first_and_runs_until_signal(tmp_path, sig):
    log = tmp_path / "m.jsonl"
    link = tmp_path / "motor"
    proc = subprocess.Popen(_cli("mock-controller", "--pty", "--log", str(log), "--link", str(link)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline().split()
        assert first[0] == "PTY" and first[1].startswith("/dev/")
        assert os.readlink(link) == first[1]
        h = RawHost(str(link))
        try:
            seq = h.send(P.Drive(1, 2, 3, 4, True, False))
            assert h.wait_ack(seq, 2.0) == P.Ack(seq, 0)
            h.pump(0.15)
            assert h.statuses() and h.statuses()[-1][1].state == P.STATE_DRIVING
            h.pump(0.5)  # quiet: the failsafe trips
            assert h.statuses()[-1][1].state == P.STATE_FAILSAFE
        finally:
            h.close()
        assert proc.poll() is None
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert not os.path.lexists(link)
    recs = [json.loads(x) for x in log.read_text().splitlines()]
    drive = [r for r in recs if r["type"] == "DRIVE"][0]
    assert (drive["heading_mrad"], drive["offset_mm"], drive["speed_limit_mm_s"], drive["confidence"],
            drive["left_seen"], drive["right_seen"]) == (1, 2, 3, 4, True, False)
    assert any(r["type"] == "STATE" and r["to"] == 1 for r in recs)
    assert any(r["type"] == "STATE" and r["to"] == 2 for r in recs)  # the failsafe after we went quiet


def test_cli_port_mode_and_disconnect_after(tmp_path):
    with MockController() as outer:  # a pty to serve as "an existing port"
        proc = subprocess.run(_cli("mock-controller", "--port", outer.path, "--disconnect-after", "0.5"),
                              capture_output=True, text=True, timeout=20)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == f"PORT {outer.path}"


def test_cli_bad_port_is_one_line_exit_3():
    proc = subprocess.run(_cli("mock-controller", "--port", "/dev/does-not-exist-42"),
                          capture_output=True, text=True, timeout=20)
    assert proc.returncode == 3
    assert proc.stderr.strip().count("\n") == 0 and "does-not-exist-42" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_bad_probability_is_a_usage_error():
    proc = subprocess.run(_cli("mock-controller", "--drop", "1.5"), capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2 and "probability" in proc.stderr
