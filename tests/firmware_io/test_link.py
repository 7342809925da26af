"""MotorLink against the mock controller over real pseudo-terminals."""

from __future__ import annotations

import logging
import math
import os
import re
import threading
import time

import pytest
from fio_helpers import records, wait_until

from firmware_io import protocol as P
from firmware_io.errors import FirmwareIOError, LinkError, PortUnavailable
from firmware_io.link import LinkStats, MotorLink, StatusReport, percentile
from firmware_io.mock import MockController
from firmware_io.transport import SerialSettings, SerialTransport
from kinect_nav.config import SerialConfig


def _host_packets(mock):
    return [r for r in records(mock) if r["type"] in ("DRIVE", "STOP", "PING") and not r.get("dropped")]


def test_drive_fields_arrive_exactly(mock):
    with MotorLink(mock.path) as link:
        link.drive(0.1234, -0.0456, 321.6, 0.5, True, False)
        assert wait_until(lambda: mock.last_drive is not None, 2.0)
        assert mock.last_drive == P.Drive(123, -46, 322, 128, True, False)
        link.drive(-40.0, 40.0, 1e9, 1.0, False, True)  # clamped, never wrapped
        assert wait_until(lambda: mock.last_drive.heading_mrad == -32768, 2.0)
        assert mock.last_drive == P.Drive(-32768, 32767, 65535, 255, False, True)
        assert wait_until(lambda: link.stats().acknowledged >= 2, 2.0)
    rec = [r for r in records(mock, "DRIVE")][0]
    assert (rec["heading_mrad"], rec["offset_mm"], rec["speed_limit_mm_s"], rec["confidence"],
            rec["left_seen"], rec["right_seen"]) == (123, -46, 322, 128, True, False)


def test_status_stats_and_stop_shutdown_on_close(mock):
    link = MotorLink(mock.path).start()
    try:
        assert link.connected
        for _ in range(15):
            link.drive(0.05, 0.01, 250, 0.9, True, True)
            time.sleep(1 / 30)
        assert wait_until(lambda: link.status is not None and link.status.state == P.STATE_DRIVING, 2.0)
        rep = link.status
        assert isinstance(rep, StatusReport)
        assert rep.status.battery_mv == 12600 and 0 <= rep.age_s < 1.0
        assert rep.status.right_wheel_mm_s > rep.status.left_wheel_mm_s
        st = link.stats()
        assert isinstance(st, LinkStats) and st.connected
        assert st.sent_drive >= 10 and st.acknowledged >= 1 and st.status_received >= 1
        assert st.rtt_samples >= 1 and st.rtt_p50_ms is not None
        assert 0 < st.rtt_p50_ms <= st.rtt_p99_ms <= st.rtt_max_ms  # ordered; how long depends on the load
        with pytest.raises(Exception):
            st.sent = 0  # frozen
    finally:
        link.close()
    assert not link.connected
    assert wait_until(lambda: _host_packets(mock)[-1]["type"] == "STOP")
    stop = _host_packets(mock)[-1]
    assert stop["type"] == "STOP" and stop["reason"] == P.STOP_SHUTDOWN
    assert "ack" in stop
    assert mock.state == P.STATE_IDLE
    st = link.stats()
    assert st.sent_stop == 1 and st.sent == st.sent_drive + st.sent_ping + st.sent_stop
    # every packet the mock saw is accounted for; the final STOP's ACK was waited for
    assert st.sent == len(_host_packets(mock))
    assert st.acknowledged + st.missed == st.sent
    with pytest.raises(LinkError):
        link.drive(0, 0, 0, 0)
    link.close()  # idempotent


def test_ping_keeps_a_quiet_link_alive(mock):
    with MotorLink(mock.path) as link:
        link.drive(0, 0, 100, 1.0)
        time.sleep(1.2)  # the host processes no frames, the link is alive
        assert mock.state == P.STATE_DRIVING
        assert not [r for r in records(mock, "STATE") if r["to"] == P.STATE_FAILSAFE]
        pings = [r for r in records(mock, "PING")]
        assert len(pings) >= 8
        gaps = sorted(b["t"] - a["t"] for a, b in zip(pings, pings[1:]))
        # about every 100 ms (the host's timer, seen by the controller; margins for load)
        assert 0.095 <= gaps[len(gaps) // 2] <= 0.140, gaps
        uptimes = [r["host_uptime_ms"] for r in pings]
        assert uptimes == sorted(uptimes) and uptimes[-1] - uptimes[0] >= 700
        assert 0 <= link.stats().sent_ping - len(pings) <= 1  # one may be in flight


def test_no_ping_while_commands_flow(mock):
    with MotorLink(mock.path) as link:
        time.sleep(0.15)  # the PING at open
        before = link.stats().sent_ping
        for _ in range(20):
            link.drive(0, 0, 100, 1.0)
            time.sleep(0.03)
        assert link.stats().sent_ping - before <= 2  # (a sleep stretched past 100 ms by load)


def test_failsafe_trips_when_the_host_goes_silent(mock):
    link = MotorLink(mock.path).start()
    for _ in range(10):
        link.drive(0.0, 0.0, 200, 1.0)
        time.sleep(1 / 30)
    link.close(send_stop=False)  # the host dies: no STOP, no more PINGs
    assert wait_until(lambda: mock.state == P.STATE_FAILSAFE, 2.0)
    last = _host_packets(mock)[-1]
    trip = [r for r in records(mock, "STATE") if r["to"] == P.STATE_FAILSAFE][0]
    # measured in the controller's own log: 300 ms after the last packet, plus at most 50
    assert 0.300 <= trip["t"] - last["t"] <= 0.350, (last, trip)


def test_newest_drive_replaces_unsent_one_and_drive_never_blocks(tmp_path):
    link = MotorLink(str(tmp_path / "absent"), reconnect_initial_s=0.05, reconnect_max_s=0.1)
    link.start(require_port=False)
    try:
        assert not link.connected
        for i in range(1000):
            link.drive(i / 1000, 0, 100, 1.0)  # nowhere to go: returns at once
        st = link.stats()
        assert st.superseded == 999 and st.sent == 0
        # a command that waited longer than the failsafe window is stale, never sent
        time.sleep(0.35)
        with MockController(link_path=str(tmp_path / "absent")) as m:
            assert wait_until(lambda: link.connected, 3.0)
            assert wait_until(lambda: link.stats().stale == 1, 1.0)
            time.sleep(0.1)
            assert m.last_drive is None
            link.drive(0.5, 0, 100, 1.0)
            assert wait_until(lambda: m.last_drive is not None, 2.0)
            assert m.last_drive.heading_mrad == 500
    finally:
        link.close()


def test_stop_is_sent_before_a_later_drive(mock):
    with MotorLink(mock.path) as link:
        time.sleep(0.05)
        link.stop(P.STOP_LOW_CONFIDENCE)
        link.drive(0.2, 0, 100, 1.0)
        assert wait_until(lambda: mock.last_drive is not None, 2.0)
    assert wait_until(lambda: records(mock, "DRIVE"))
    pkts = [r for r in _host_packets(mock) if r["type"] != "PING"]
    assert [(r["type"], r.get("reason")) for r in pkts[:2]] == [("STOP", 4), ("DRIVE", None)]


def test_stop_discards_an_unsent_drive_and_is_never_stale(tmp_path):
    link = MotorLink(str(tmp_path / "absent"), reconnect_initial_s=0.05)
    link.start(require_port=False)
    try:
        link.drive(0.1, 0, 100, 1.0)
        link.stop(P.STOP_CORRIDOR_LOST)
        time.sleep(0.35)  # older than the failsafe window: a STOP is still delivered
        with MockController(link_path=str(tmp_path / "absent")) as m:
            assert wait_until(lambda: len(records(m, "STOP")) == 1, 3.0)
            time.sleep(0.1)
            assert records(m, "DRIVE") == []
            assert records(m, "STOP")[0]["reason"] == 1
            assert link.stats().superseded == 1
    finally:
        link.close()


def test_missed_acks_are_counted_and_five_in_a_row_lose_the_link():
    with MockController(ack_delay_ms=80) as m:  # every ACK arrives too late
        link = MotorLink(m.path, reconnect_initial_s=0.1, reconnect_max_s=0.2).start()
        try:
            assert wait_until(lambda: link.stats().links_lost >= 1, 3.0)
            st = link.stats()
            assert st.missed >= 5 and st.acknowledged == 0
            assert st.late_acks >= 1
            # it reopens the same path and carries on (and loses it again)
            assert wait_until(lambda: link.stats().reconnects >= 1, 3.0)
        finally:
            link.close(send_stop=False)


def test_rejected_acks_keep_the_link(mock):
    mock.set_estop(True)
    with MotorLink(mock.path) as link:
        for _ in range(10):
            link.drive(0, 0, 100, 1.0)
            time.sleep(0.03)
        assert wait_until(lambda: link.stats().rejected >= 8, 2.0)
        assert link.connected and link.stats().links_lost == 0
        assert wait_until(lambda: link.status is not None and link.status.state == P.STATE_ESTOP, 1.0)


def test_dropped_and_corrupted_packets_are_counted_and_never_acked(tmp_path):
    with MockController(drop=0.2, corrupt=0.1, seed=7) as m:
        link = MotorLink(m.path, missed_acks_lost=10_000).start()  # keep one connection: exact accounting
        try:
            for _ in range(60):
                link.drive(0.1, 0.0, 200, 1.0)
                time.sleep(1 / 30)
            time.sleep(0.15)
        finally:
            link.close()
        time.sleep(0.05)
    st = link.stats()
    snap = m.snapshot()
    assert snap["dropped"] >= 3 and snap["corrupted_rx"] >= 1 and snap["corrupted_tx"] >= 1
    # the mock never acknowledged a dropped or corrupted packet
    for r in records(m):
        if r.get("dropped") or r["type"] == "BAD":
            assert "ack" not in r
    assert snap["acked"] == snap["DRIVE"] + snap["PING"] + snap["STOP"]
    # the host saw every corrupted frame as a CRC error (but a STATUS sent before the port
    # was opened, flushed by the open, or after it was closed)...
    assert snap["corrupted_tx"] - 2 <= st.crc_errors <= snap["corrupted_tx"]
    assert st.decode_errors == st.crc_errors
    # ...and every packet without a valid ACK as missed (scheduling can only add misses)
    lost_acks = snap["dropped"] + snap["corrupted_rx"] + snap["corrupted_tx_by_type"].get("ACK", 0)
    assert st.sent == snap["acked"] + snap["dropped"] + snap["corrupted_rx"]
    assert st.missed >= lost_acks
    assert st.acknowledged + st.missed == st.sent
    assert st.acknowledged <= snap["acked"] - snap["corrupted_tx_by_type"].get("ACK", 0)


def test_recovers_after_controller_restart_behind_repointed_symlink(tmp_path):
    path = str(tmp_path / "motor-controller")
    m1 = MockController(link_path=path).start()
    link = MotorLink(path).start()  # the spec's back-off: 0.5 s first
    try:
        link.drive(0.1, 0, 100, 1.0)
        assert wait_until(lambda: m1.last_drive is not None, 2.0)
        m1.stop()  # killed: its pty goes away
        assert wait_until(lambda: not link.connected, 2.0)
        assert link.stats().serial_errors == 1 and link.stats().links_lost == 1
        for _ in range(5):
            link.drive(0.2, 0, 100, 1.0)  # never blocks while down
        m2 = MockController(link_path=path).start()  # a new pty; udev re-points the link
        try:
            assert wait_until(lambda: link.connected, 3.0)
            link.drive(0.3, 0, 100, 1.0)
            assert wait_until(lambda: m2.last_drive is not None and m2.last_drive.heading_mrad == 300, 2.0)
            assert link.stats().reconnects == 1
        finally:
            link.close()
            m2.stop()
        assert records(m2, "STOP")[-1]["reason"] == P.STOP_SHUTDOWN
    finally:
        link.close()
        m1.stop()


def test_device_node_disappears_and_reappears_with_backoff(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="firmware_io.link")
    path = str(tmp_path / "motor-controller")
    m1 = MockController(link_path=path).start()
    link = MotorLink(path, reconnect_initial_s=0.05, reconnect_max_s=0.2).start()
    try:
        assert wait_until(lambda: link.stats().acknowledged >= 1, 2.0)
        m1.stop()  # the node vanishes
        assert not os.path.lexists(path)
        time.sleep(1.0)
        waits = [float(x) for x in re.findall(r"reopening \S+ in ([0-9.]+) s", caplog.text)]
        # 0.05 s before the first attempt, then doubling up to the 0.2 s cap
        assert waits[:4] == [0.05, 0.1, 0.2, 0.2], waits
        with MockController(link_path=path) as m2:
            assert wait_until(lambda: link.connected, 2.0)
            link.drive(0.01, 0, 1, 0)
            assert wait_until(lambda: m2.last_drive is not None, 2.0)
            link.close()
    finally:
        link.close()
        m1.stop()


def test_backoff_starts_at_initial_and_caps(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="firmware_io.link")
    link = MotorLink(str(tmp_path / "never"), reconnect_initial_s=0.02, reconnect_max_s=0.1)
    link.start(require_port=False)
    time.sleep(0.6)
    link.close()
    waits = [float(x) for x in re.findall(r"reopening \S+ in ([0-9.]+) s", caplog.text)]
    assert waits[:5] == [0.02, 0.04, 0.08, 0.1, 0.1], waits


def test_default_backoff_is_the_specs():
    link = MotorLink("loop://")
    assert (link.ack_timeout_s, link.missed_acks_lost, link.ping_interval_s,
            link.reconnect_initial_s, link.reconnect_max_s) == (0.05, 5, 0.1, 0.5, 5.0)


def test_nonexistent_port_is_port_unavailable():
    with pytest.raises(PortUnavailable) as info:
        MotorLink("/dev/no-such-motor-controller").start()
    assert info.value.exit_code == 3 and isinstance(info.value, FirmwareIOError)
    assert "/dev/no-such-motor-controller" in str(info.value)
    assert isinstance(info.value.__cause__, Exception)


def test_exclusive_open_refuses_a_second_user(mock):
    with MotorLink(mock.path):
        with pytest.raises(PortUnavailable):
            MotorLink(mock.path).start()
        other = MotorLink(mock.path, exclusive=False).start()  # exclusivity can be switched off
        other.close(send_stop=False)


def test_loop_url_works_and_its_echo_is_not_an_ack():
    link = MotorLink("loop://", reconnect_initial_s=0.05).start()
    try:
        link.drive(0, 0, 0, 0)
        assert wait_until(lambda: link.stats().links_lost >= 1, 3.0)
        st = link.stats()
        assert st.acknowledged == 0 and st.missed >= 5
        assert st.drops["type"] >= 1  # our own DRIVE/PINGs came back: not controller types
    finally:
        link.close(send_stop=False)


def test_from_config():
    cfg = SerialConfig(port="loop://", baudrate=57600, ack_timeout_ms=40.0, missed_acks_lost=3,
                       ping_interval_ms=80.0, reconnect_initial_s=0.25, reconnect_max_s=2.0, exclusive=False)
    link = MotorLink.from_config(cfg)
    assert (link.port, link.baudrate, link.ack_timeout_s, link.missed_acks_lost, link.ping_interval_s,
            link.reconnect_initial_s, link.reconnect_max_s, link.exclusive) == (
        "loop://", 57600, 0.04, 3, 0.08, 0.25, 2.0, False)
    assert MotorLink.from_config(cfg, port="/dev/x").port == "/dev/x"
    assert MotorLink.from_config(cfg, port=None).port == "loop://"


def test_works_without_dtr_rts_on_a_pty(mock):
    """A pty refuses the modem-control ioctls; the link never needs them."""
    import serial

    s = serial.Serial(mock.path)
    with pytest.raises((serial.SerialException, OSError)):
        s.dtr = True  # what the link must not depend on
        s._update_dtr_state()
    s.close()
    with MotorLink(mock.path) as link:
        assert wait_until(lambda: link.stats().acknowledged >= 1, 2.0)


def test_send_validation_and_nan():
    link = MotorLink("loop://")
    with pytest.raises(FirmwareIOError):
        link.drive(math.nan, 0, 0, 0)
    with pytest.raises(FirmwareIOError):
        link.send(P.Ping(0))  # PINGs are the link's own business
    with pytest.raises(ValueError):
        MotorLink("loop://", ack_timeout_s=0)
    with pytest.raises(PortUnavailable):
        MotorLink("")


def test_caller_thread_never_waits_on_a_stuck_port(mock):
    """The writer is stuck inside a write: drive() and stop() still return at once."""
    release = threading.Event()
    entered = threading.Event()

    class StuckTransport(SerialTransport):
        def open_port(self):
            port = super().open_port()
            real_write = port.write

            def write(data):
                entered.set()
                release.wait(10.0)
                return real_write(data)

            port.write = write
            return port

    link = MotorLink(mock.path, transport=StuckTransport(SerialSettings(mock.path))).start()
    try:
        assert entered.wait(2.0)  # the opening PING is stuck in write()
        done = threading.Event()

        def caller():
            for i in range(1000):
                link.drive(i / 1000, 0, 100, 1.0)
            link.stats()
            _ = link.status, link.connected
            done.set()

        th = threading.Thread(target=caller)
        th.start()
        assert done.wait(5.0), "drive() blocked behind a stuck write"
        th.join()
        assert link.stats().superseded == 999
        release.set()
        assert wait_until(lambda: mock.last_drive is not None, 2.0)
        assert mock.last_drive.heading_mrad == 999  # the newest one
    finally:
        release.set()
        link.close()


def test_percentile():
    assert percentile([], 50) is None
    assert percentile([1.0], 99) == 1.0
    xs = [float(i) for i in range(1, 101)]
    assert percentile(xs, 50) == 50.0 and percentile(xs, 99) == 99.0 and percentile(xs, 100) == 100.0
