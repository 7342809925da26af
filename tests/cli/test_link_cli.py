"""``kinect-nav link-test`` against ``kinect-nav mock-controller --pty``, both as subprocesses."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "kinect_nav", *args]


class Mock:
    """``kinect-nav mock-controller --pty`` in a subprocess."""

    def __init__(self, tmp: Path, name: str = "mock", *extra: str, link: Path | None = None):
        self.log = tmp / f"{name}.jsonl"
        args = ["mock-controller", "--pty", "--log", str(self.log), *extra]
        if link is not None:
            args += ["--link", str(link)]
        self.proc = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = self.proc.stdout.readline().split()
        assert first and first[0] == "PTY", first
        self.path = first[1]

    def records(self) -> list[dict]:
        try:
            text = self.log.read_text()
        except FileNotFoundError:
            return []
        return [json.loads(x) for x in text.splitlines() if x.endswith("}")]

    def host_packets(self) -> list[dict]:
        return [r for r in self.records() if r["type"] in ("DRIVE", "STOP", "PING") and not r.get("dropped")]

    def stop(self) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - a hung mock
            self.proc.kill()
            _, err = self.proc.communicate()
        return self.proc.returncode, err


@pytest.fixture
def mock(tmp_path):
    m = Mock(tmp_path)
    yield m
    m.stop()


def _wait(pred, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_link_test_drives_the_mock_and_reports(mock):
    proc = subprocess.run(
        _cli("link-test", "--port", mock.path, "--seconds", "1.0", "--heading-deg", "10", "--offset-m", "-0.2",
             "--speed-mm-s", "300", "--confidence", "0.5", "--json"),
        capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    st = json.loads(proc.stdout)
    # 30 Hz for 1 s (margins for a loaded machine)
    assert 20 <= st["sent_drive"] <= 40, st
    assert st["sent_stop"] == 1
    assert st["sent"] == st["sent_drive"] + st["sent_ping"] + st["sent_stop"]
    assert st["acknowledged"] + st["missed"] == st["sent"] and st["acknowledged"] >= st["sent"] - 3
    assert st["rtt_p50_ms"] is not None and st["rtt_p99_ms"] >= st["rtt_p50_ms"]
    assert st["reconnects"] == 0 and st["crc_errors"] == 0 and st["interrupted"] is False
    assert _wait(lambda: mock.host_packets() and mock.host_packets()[-1]["type"] == "STOP", 5)
    pkts = mock.host_packets()
    drives = [r for r in pkts if r["type"] == "DRIVE"]
    assert len(drives) == st["sent_drive"]
    assert {(r["heading_mrad"], r["offset_mm"], r["speed_limit_mm_s"], r["confidence"], r["left_seen"],
             r["right_seen"]) for r in drives} == {(175, -200, 300, 128, True, True)}
    assert pkts[-1]["reason"] == 3  # STOP(shutdown) at the end
    # stderr is not a tty: a status line per second, showing the controller's STATUS
    lines = [x for x in proc.stderr.splitlines() if "link up" in x]
    assert 1 <= len(lines) <= 3, proc.stderr
    assert "state 1 driving" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_link_test_text_statistics(mock):
    proc = subprocess.run(_cli("link-test", "--port", mock.path, "--seconds", "0.5", "--edges", "left"),
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    import re

    values = {}
    for line in out.splitlines():
        key, _, rest = line.partition(":")
        values[key] = rest
    assert set(values) >= {"sent", "acknowledged", "missed", "round trip", "reconnects", "CRC errors"}, out
    sent = int(values["sent"].split()[0])
    assert sent >= 10 and int(values["acknowledged"].split()[0]) >= sent - 2
    assert int(values["missed"].split()[0]) <= 2
    assert int(values["reconnects"].split()[0]) == 0 and int(values["CRC errors"].split()[0]) == 0
    p50, p99 = (float(x) for x in re.findall(r"p(?:50|99) ([0-9.]+) ms", values["round trip"]))
    assert 0 < p50 <= p99
    drives = [r for r in mock.records() if r["type"] == "DRIVE"]
    assert drives and all(r["left_seen"] and not r["right_seen"] for r in drives)


def _interrupted_link_test(mock, sig, drives: int, *extra: str) -> tuple[int, str, str]:
    """Run `link-test` against the mock, send ``sig`` once ``drives`` DRIVEs arrived: (rc, out, err)."""
    proc = subprocess.Popen(_cli("link-test", "--port", mock.path, "--seconds", "60", *extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait(lambda: len([r for r in mock.records() if r["type"] == "DRIVE"]) >= drives, 10)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err


def test_ctrl_c_sends_stop_and_prints_statistics(mock):
    rc, out, err = _interrupted_link_test(mock, signal.SIGINT, 5, "--json")
    assert rc == 0, err
    st = json.loads(out)
    assert st["interrupted"] is True and st["sent_stop"] == 1
    assert _wait(lambda: mock.host_packets()[-1]["type"] == "STOP", 5)
    assert mock.host_packets()[-1]["reason"] == 3


def test_sigterm_also_sends_stop(mock):
    rc, out, err = _interrupted_link_test(mock, signal.SIGTERM, 3)
    assert rc == 0, err
    assert "acknowledged" in out
    assert _wait(lambda: mock.host_packets()[-1]["type"] == "STOP", 5)


def test_killed_host_trips_the_failsafe(mock):
    proc = subprocess.Popen(_cli("link-test", "--port", mock.path, "--seconds", "60"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait(lambda: len([r for r in mock.records() if r["type"] == "DRIVE"]) >= 3, 10)
        proc.kill()  # no STOP
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert _wait(lambda: any(r["type"] == "STATE" and r["to"] == 2 for r in mock.records()), 5)
    last = mock.host_packets()[-1]
    trip = [r for r in mock.records() if r["type"] == "STATE" and r["to"] == 2][0]
    assert last["type"] in ("DRIVE", "PING")
    assert 0.300 <= trip["t"] - last["t"] <= 0.350


def test_unplug_and_replug_behind_a_symlink(tmp_path):
    """The controller is killed and a new one appears behind the re-pointed symlink."""
    link = tmp_path / "motor-controller"
    a = Mock(tmp_path, "a", link=link)
    b = None
    proc = subprocess.Popen(_cli("link-test", "--port", str(link), "--seconds", "60", "--json",
                                 "--set", "serial.reconnect_initial_s=0.1", "--set", "serial.reconnect_max_s=0.2"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait(lambda: len([r for r in a.records() if r["type"] == "DRIVE"]) >= 5, 20)
        os.kill(a.proc.pid, signal.SIGKILL)  # gone at once: the symlink dangles, as after an unplug
        a.proc.wait(10)
        time.sleep(0.3)
        b = Mock(tmp_path, "b", link=link)  # a new pty; the link re-pointed
        assert _wait(lambda: len([r for r in b.records() if r["type"] == "DRIVE"]) >= 5, 20)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        st = json.loads(out)
        assert st["reconnects"] == 1 and st["links_lost"] == 1 and st["serial_errors"] == 1
        assert _wait(lambda: b.host_packets()[-1]["type"] == "STOP", 5)
        assert b.host_packets()[-1]["reason"] == 3
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        a.stop()
        if b is not None:
            b.stop()


def test_mock_disconnect_after_is_seen_as_an_unplug(tmp_path):
    a = Mock(tmp_path, "a", "--disconnect-after", "3", link=tmp_path / "mc")
    try:
        proc = subprocess.run(_cli("link-test", "--port", a.path, "--seconds", "4", "--json",
                                   "--set", "serial.reconnect_initial_s=0.1"),
                              capture_output=True, text=True, timeout=60)
        assert a.proc.wait(timeout=10) == 0
    finally:
        a.stop()
    if "cannot open" in proc.stderr:  # pragma: no cover - the machine was too slow to start link-test
        pytest.skip("link-test started after the simulated unplug")
    assert proc.returncode == 0, proc.stderr
    st = json.loads(proc.stdout)
    assert st["links_lost"] == 1 and st["serial_errors"] == 1 and st["reconnects"] == 0
    assert "lost" in proc.stderr


def test_faults_are_counted(tmp_path):
    m = Mock(tmp_path, "faulty", "--drop", "0.1", "--corrupt", "0.1", "--seed", "5")
    try:
        proc = subprocess.run(_cli("link-test", "--port", m.path, "--seconds", "1.5", "--json"),
                              capture_output=True, text=True, timeout=30)
    finally:
        rc, err = m.stop()
    assert proc.returncode == 0, proc.stderr
    st = json.loads(proc.stdout)
    assert st["missed"] >= 1 and st["crc_errors"] >= 1
    assert "dropped" in err and rc == 0


def test_nonexistent_port_is_one_line_exit_3():
    proc = subprocess.run(_cli("link-test", "--port", "/dev/no-such-controller", "--seconds", "1"),
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 3
    assert proc.stderr.count("\n") == 1 and "/dev/no-such-controller" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_port_from_config_and_bad_config(tmp_path, mock):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"serial:\n  port: {mock.path}\n  ack_timeout_ms: 40\n")
    proc = subprocess.run(_cli("link-test", "--config", str(cfg), "--seconds", "0.3", "--json"),
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["acknowledged"] >= 1
    bad = subprocess.run(_cli("link-test", "--port", mock.path, "--set", "serial.baudrate=1"),
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "serial.baudrate" in bad.stderr


@pytest.mark.parametrize("args", [["--confidence", "2"], ["--seconds", "-1"], ["--heading-deg", "nan"]])
def test_bad_arguments_are_usage_errors(args):
    proc = subprocess.run(_cli("link-test", "--port", "loop://", *args), capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1
