"""End to end: sd_notify messages of the real daemon on a real datagram socket; SIGHUP reloads."""

from __future__ import annotations

import signal
import socket
import time

import pytest

from daemon_e2e_helpers import BENCH, Daemon, MockController, bench_sets, simple_drive, wait_for

WATCHDOG_S = 1.0


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return simple_drive(tmp_path_factory.mktemp("rec") / "drive", frames=20, fps=15.0)


class Receiver:
    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.setblocking(False)
        self.messages: list[tuple[float, dict]] = []

    def poll(self) -> list[tuple[float, dict]]:
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return self.messages
            fields = dict(line.split("=", 1) for line in data.decode().strip().split("\n"))
            self.messages.append((time.monotonic(), fields))

    def close(self) -> None:
        self.sock.close()

    def has(self, key, value=None, after=0) -> bool:
        return any(key in f and (value is None or f[key] == value) for _, f in self.poll()[after:])


def test_daemon_e2e_notify_ready_watchdog_status_and_reload(tmp_path, drive):
    rx = Receiver(tmp_path / "notify.sock")
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(BENCH.read_text())
    ctl = MockController(tmp_path / "ctl.jsonl")
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": str(int(WATCHDOG_S * 1e6))}
    d = Daemon(tmp_path, bench_sets(drive, ctl.path, True, True), config=cfg, env_extra=env)
    try:
        wait_for(lambda: rx.has("READY", "1"), 60, "READY=1")
        wait_for(lambda: sum(1 for _, f in rx.poll() if "WATCHDOG" in f) >= 8, 30, "8 watchdog pings")
        wait_for(lambda: any("STATUS" in f and "fps" in f["STATUS"] for _, f in rx.poll()), 30, "a live STATUS")
        # SIGHUP with an invalid file: refused, old configuration kept, still running and pinging
        cfg.write_text("daemon:\n  min_confidence: 7\n")
        n = len(rx.poll())
        d.proc.send_signal(signal.SIGHUP)
        wait_for(lambda: rx.poll() and "reload refused" in d.stderr(), 30, "the refused reload")
        wait_for(lambda: rx.has("WATCHDOG", "1", after=n + 2), 30, "watchdog pings after the refused reload")
        # SIGHUP with a valid change: reloaded
        cfg.write_text(BENCH.read_text() + "  speed_max_mm_s: 300\n")
        n = len(rx.poll())
        d.proc.send_signal(signal.SIGHUP)
        wait_for(lambda: rx.has("RELOADING", "1", after=n), 30, "RELOADING=1")
        wait_for(lambda: rx.poll() and "configuration reloaded (daemon)" in d.stderr(), 30, "the reload")
        wait_for(lambda: rx.has("READY", "1", after=n), 30, "READY=1 after the reload")
        assert "differs from daemon.min_confidence" not in d.stderr()
        # a reload that parts the daemon's threshold from replay's says so, as a start does
        cfg.write_text(BENCH.read_text() + "  min_confidence: 0.6\n")
        d.proc.send_signal(signal.SIGHUP)
        wait_for(lambda: "differs from daemon.min_confidence" in d.stderr(), 30, "the threshold warning")
        assert d.proc.poll() is None
    finally:
        rc = d.terminate()
        ctl.stop()
    assert rc == 0, d.stderr()
    msgs = rx.poll()
    rx.close()
    first = msgs[0][1]
    assert first["READY"] == "1" and "STATUS" in first and first["STATUS"].startswith("running")
    assert "STOPPING" in msgs[-1][1]
    # watchdog pings between READY and STOPPING, at about half the interval, never a gap of a whole one
    pings = [t for t, f in msgs if "WATCHDOG" in f]
    gaps = [b - a for a, b in zip(pings, pings[1:])]
    assert max(gaps) < WATCHDOG_S, gaps
    median = sorted(gaps)[len(gaps) // 2]
    assert WATCHDOG_S * 0.4 <= median <= WATCHDOG_S * 0.75, gaps
    assert all(f.get("WATCHDOG") == "1" for _, f in msgs if "WATCHDOG" in f)
    kinds = [next(iter(f)) for _, f in msgs]
    assert kinds.index("READY") < kinds.index("WATCHDOG") < len(kinds) - 1


def test_daemon_e2e_notify_degraded_when_the_link_is_absent(tmp_path, drive):
    """No controller at all: READY=1 anyway (the robot is kept stopped), STATUS says what is degraded."""
    rx = Receiver(tmp_path / "notify.sock")
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": str(int(WATCHDOG_S * 1e6))}
    d = Daemon(tmp_path, bench_sets(drive, str(tmp_path / "no-such-tty"), True, True), config=BENCH,
               env_extra=env)
    try:
        wait_for(lambda: rx.has("READY", "1"), 60, "READY=1")
        ready = next(f for _, f in rx.poll() if "READY" in f)
        assert ready["STATUS"].startswith("degraded") and "motor link" in ready["STATUS"]
        wait_for(lambda: sum(1 for _, f in rx.poll() if "WATCHDOG" in f) >= 3, 30, "watchdog pings")
    finally:
        rc = d.terminate()
        rx.close()
    assert rc == 0, d.stderr()
