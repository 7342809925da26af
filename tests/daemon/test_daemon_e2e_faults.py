"""End to end, with faults: kill -9, the controller unplugged and replugged, corrupt frames, a bad config."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time

import pytest

from daemon_e2e_helpers import (
    is_shutdown_stop,
    wait_for_shutdown_stop,
    BENCH,
    ENV_BASE,
    Daemon,
    MockController,
    bench_sets,
    kinect_nav,
    simple_drive,
    wait_for,
)


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return simple_drive(tmp_path_factory.mktemp("rec") / "drive", frames=30, fps=15.0)


def _driving(ctl) -> bool:
    return any(r.get("type") == "STATE" and r.get("to") == 1 for r in ctl.records())


def test_daemon_e2e_kill9_trips_the_controller_failsafe(tmp_path, drive):
    ctl = MockController(tmp_path / "ctl.jsonl")
    try:
        d = Daemon(tmp_path, bench_sets(drive, ctl.path, realtime=True, loop=True), config=BENCH)
        try:
            wait_for(lambda: _driving(ctl), 60, "the controller driving")
            d.proc.send_signal(signal.SIGKILL)
            d.proc.wait(10)
            t_kill = time.monotonic()
            wait_for(lambda: any(r.get("type") == "STATE" and r.get("to") == 2 for r in ctl.records()), 10,
                     "the failsafe stop (state 2)")
            assert time.monotonic() - t_kill < 5.0
        finally:
            d.kill()
    finally:
        ctl.stop()
    recs = ctl.records()
    trip = next(r for r in recs if r.get("type") == "STATE" and r.get("to") == 2)
    last_packet = max(r["t"] for r in recs if r["type"] in ("DRIVE", "STOP", "PING") and r["t"] < trip["t"])
    assert 0.25 <= trip["t"] - last_packet <= 0.6  # the 300 ms window, not a STOP from the host
    assert not any(is_shutdown_stop(r) for r in recs)


def test_daemon_e2e_controller_unplugged_and_replugged(tmp_path, drive):
    """The symlink is re-pointed to a new pty: the link reopens it by name and DRIVEs resume."""
    link = tmp_path / "motor-controller"
    first = MockController(tmp_path / "ctl1.jsonl", link)
    second = None
    d = Daemon(tmp_path, bench_sets(drive, str(link), True, True,
                                    "serial.reconnect_initial_s=0.2", "serial.reconnect_max_s=1.0"),
               config=BENCH)
    try:
        wait_for(lambda: _driving(first), 60, "the first controller driving")
        first.stop()  # unplug: the pty closes and the symlink goes away
        time.sleep(1.0)  # the daemon notices and backs off while nothing is there
        assert d.proc.poll() is None, d.stderr()
        t_plug = time.monotonic()
        second = MockController(tmp_path / "ctl2.jsonl", link)  # replug, under a new pty name
        wait_for(lambda: any(r["type"] == "DRIVE" for r in second.records()), 15,
                 "DRIVEs on the new controller")
        # within the back-off (<= 1 s here) plus a frame and a loaded machine's slack
        assert time.monotonic() - t_plug < 10.0
        assert d.proc.poll() is None
    finally:
        rc = d.terminate()
        if second is not None:
            second.stop()
        first.stop()
    assert rc == 0, d.stderr()
    err = d.stderr()
    assert re.search(r"reconnects=[1-9]", err), err[-2000:]


def test_daemon_e2e_corrupt_frames_are_survived(tmp_path):
    rec = simple_drive(tmp_path / "corrupt", frames=24, fps=15.0, corrupt=tuple(range(0, 24, 3)))
    ctl = MockController(tmp_path / "ctl.jsonl")
    try:
        d = Daemon(tmp_path, bench_sets(rec, ctl.path, realtime=False, loop=False), config=BENCH)
        rc = d.wait(120)
        wait_for_shutdown_stop(ctl)
    finally:
        ctl.stop()
    err = d.stderr()
    assert rc == 0, err
    assert "bad frame" in err
    status = [ln for ln in err.splitlines() if " status fps=" in ln]
    assert "bad=8" in status[-1], status[-1]
    assert "frames=24" in status[-1], status[-1]
    cmds = ctl.commands()
    assert any(r["type"] == "DRIVE" for r in cmds)  # the good frames between still drive


def test_daemon_e2e_stalled_camera_sends_sensor_fault_and_recovers(tmp_path):
    """Frames stop for 3 s (longer than capture.timeout_s): STOP(sensor fault), reopen, DRIVEs again."""
    rec = simple_drive(tmp_path / "stall", frames=16, fps=15.0, gap_after=7, gap_s=3.0)
    ctl = MockController(tmp_path / "ctl.jsonl")
    d = Daemon(tmp_path, bench_sets(rec, ctl.path, True, True, "capture.timeout_s=0.5",
                                    "capture.reopen_initial_s=0.2", "capture.reopen_max_s=0.4"), config=BENCH)
    try:
        def fault_then_drive():
            cmds = ctl.commands()
            i = next((k for k, r in enumerate(cmds) if r["type"] == "STOP" and r["reason"] == 2), None)
            return i is not None and any(r["type"] == "DRIVE" for r in cmds[i:])
        wait_for(fault_then_drive, 60, "STOP(sensor fault) then DRIVEs again")
        assert d.proc.poll() is None
    finally:
        rc = d.terminate()
        ctl.stop()
    assert rc == 0
    assert "camera failing" in d.stderr()
    # the controller was told at once and never left to its failsafe
    assert not any(r.get("type") == "STATE" and r.get("to") == 2 for r in ctl.records())


@pytest.mark.parametrize("args, key", [
    (["--set", "daemon.min_confidence=2"], "daemon.min_confidence"),
    (["--set", "capture.bakend=files"], "capture.bakend"),
    (["--config", "MISSING.yaml"], "MISSING.yaml"),
])
def test_daemon_e2e_invalid_config_refuses_to_start(tmp_path, args, key):
    proc = subprocess.run(kinect_nav("run", *args), capture_output=True, text=True, env=ENV_BASE,
                          cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert key in lines[0] and "Traceback" not in proc.stderr


def test_daemon_e2e_malformed_config_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("daemon:\n  min_confidence: [oops\n")
    proc = subprocess.run(kinect_nav("run", "--config", str(bad)), capture_output=True, text=True,
                          env=ENV_BASE, timeout=60)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_daemon_e2e_missing_recording_refuses_to_start(tmp_path):
    ctl = MockController(tmp_path / "ctl.jsonl")
    try:
        proc = subprocess.run(kinect_nav("run", "--config", str(BENCH), "--set", f"serial.port={ctl.path}",
                                         "--set", f"capture.path={tmp_path / 'nothing-here'}"),
                              capture_output=True, text=True, env=ENV_BASE, timeout=60)
        wait_for_shutdown_stop(ctl)
    finally:
        ctl.stop()
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1].startswith("kinect-nav: error:")
    assert "nothing-here" in proc.stderr and "Traceback" not in proc.stderr
