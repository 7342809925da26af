"""End to end: the daemon (a subprocess) driving the mock controller (a subprocess, on a pty).

DRIVEs at the frame rate, the same values as `kinect-nav replay`, STOP(shutdown) on SIGTERM.
"""

from __future__ import annotations

import subprocess

import pytest

from daemon_e2e_helpers import (
    wait_for_shutdown_stop,
    BENCH,
    ENV_BASE,
    Daemon,
    MockController,
    bench_sets,
    expected_commands,
    kinect_nav,
    received_commands,
    replay,
    simple_drive,
    wait_for,
)

FPS = 15.0
#: these tests are about the frame loop, not about declaring the link lost: on a loaded 2-core machine
#: five ACKs later than 50 ms in a row would make the link reconnect and drop commands meanwhile
PATIENT_LINK = ("serial.ack_timeout_ms=1000", "serial.missed_acks_lost=1000")


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    # frames 20..23: an obstacle fills the corridor (STOPs); 30, 31: corrupt colour files
    return simple_drive(tmp_path_factory.mktemp("rec") / "drive", frames=40, fps=FPS,
                        corrupt=(30, 31), lost=(20, 21, 22, 23))


def _have_replay() -> bool:
    proc = subprocess.run(kinect_nav("replay", "--help"), capture_output=True, env=ENV_BASE, timeout=60)
    return proc.returncode == 0


def test_daemon_e2e_drives_match_replay(tmp_path, drive):
    """Every frame processed (capture.realtime false): the DRIVE/STOP sequence is replay's, to the mrad/mm.

    The recording loops: each pass starts afresh (detector filter and policy reset), as replay does.
    """
    if not _have_replay():
        pytest.skip("kinect-nav replay is not available yet")
    lines = replay(drive, tmp_path / "replay.jsonl", config=BENCH)
    assert len(lines) == 40
    expected = expected_commands(lines)
    assert any(c[0] == "DRIVE" for c in expected) and any(c[0] == "STOP" for c in expected)
    passes = 2
    ctl = MockController(tmp_path / "ctl.jsonl")
    try:
        d = Daemon(tmp_path, bench_sets(drive, ctl.path, False, True, *PATIENT_LINK), config=BENCH)
        try:
            wait_for(lambda: len(ctl.commands()) >= passes * len(expected) + 10, 120, "two passes of commands")
        finally:
            rc = d.terminate()
        assert rc == 0, d.stderr()
        wait_for_shutdown_stop(ctl)
    finally:
        ctl.stop()
    got = received_commands(ctl.records())
    assert got[-1] == ("STOP", 3), got[-5:]
    want = expected * passes
    # the link keeps only the newest unsent command: with a link that keeps up nothing is lost, but allow
    # a superseded one on a loaded machine; what arrives must be replay's, in order
    head = got[: len(want)]
    it = iter(want)
    matched = sum(1 for g in head if any(g == e for e in it))
    assert matched >= 0.95 * len(want), f"only {matched} of {len(want)} match replay:\n{head}\n{want}"
    assert head[: len(expected) // 2] == want[: len(expected) // 2]  # the start, exactly
    assert "the recording starts again at frame 0" in d.stderr()


def test_daemon_e2e_rate_and_sigterm(tmp_path, drive):
    """Real time: one command per frame at the recording's rate, PINGs between, STOP(3) and exit 0 on SIGTERM."""
    ctl = MockController(tmp_path / "ctl.jsonl")
    try:
        d = Daemon(tmp_path, bench_sets(drive, ctl.path, True, True, *PATIENT_LINK), config=BENCH)
        try:
            wait_for(lambda: len(ctl.commands()) > 0, 60, "the first command")
            t0 = ctl.commands()[0]["t"]
            wait_for(lambda: ctl.commands()[-1]["t"] > t0 + 4.0, 60, "4 s of commands")
            assert d.proc.poll() is None, d.stderr()
        finally:
            rc = d.terminate()
        assert rc == 0, d.stderr()
        wait_for_shutdown_stop(ctl)
    finally:
        ctl.stop()
    recs = ctl.records()
    cmds = [r for r in recs if r["type"] in ("DRIVE", "STOP")]
    window = [r for r in cmds if t0 + 1.0 <= r["t"] <= t0 + 4.0]
    # paced by the recording's timestamps: never more commands than frames (a loaded machine only drops
    # frames, which the status line counts; how many it drops depends on the load, so no lower bound)
    rate = len(window) / 3.0
    assert rate <= 1.15 * FPS, f"{rate:.1f} commands/s for a {FPS} fps recording"
    assert any(r["type"] == "DRIVE" for r in window)
    # nothing is ever silent for the failsafe's 300 ms while the daemon runs, and it never trips
    packets = [r for r in recs if r["type"] in ("DRIVE", "STOP", "PING")]
    gaps = [b["t"] - a["t"] for a, b in zip(packets, packets[1:])]
    assert max(gaps) < 0.3, f"a {max(gaps) * 1000:.0f} ms silence on the link"
    assert not [r for r in recs if r["type"] == "STATE" and r["to"] == 2]
    # STOP(shutdown) is the last command
    assert cmds[-1]["type"] == "STOP" and cmds[-1]["reason"] == 3
    err = d.stderr()
    status = [ln for ln in err.splitlines() if " status fps=" in ln]
    assert status, err
    assert "\x1b" not in err
    for key in ("fps=", "detected=", "latency_p50_ms=", "latency_p99_ms=", "rtt_p50_ms=", "reconnects=",
                "drops=", "age_p50_ms=", "age_p99_ms=", "age_max_ms=", "late=", "period_ms=",
                "drift_tilt_deg=", "drift_roll_deg=", "drift_height_cm=", "gc_full=", "gc_max_ms="):
        assert key in status[-1]
    # one command per processed frame, and those commands reached the controller (the link may
    # supersede an unsent one by a newer one, so allow a few)
    last = dict(kv.split("=", 1) for kv in status[-1].split(" status ", 1)[1].split())
    counted = int(last["drive"]) + int(last["stop_low"]) + int(last["stop_lost"]) + int(last["stop_fault"])
    assert int(last["frames"]) > 0 and abs(counted - int(last["frames"])) <= 1, status[-1]
    assert len(cmds) >= 0.9 * counted, f"{len(cmds)} commands received, {counted} sent: {status[-1]}"
    # the frame age at send is measured on DRIVEs: a window with DRIVEs has its figures
    windowed = [dict(kv.split("=", 1) for kv in ln.split(" status ", 1)[1].split()) for ln in status]
    with_drives = [w for w in windowed if w["age_max_ms"] != "na"]
    assert with_drives and all(float(w["age_p50_ms"]) <= float(w["age_max_ms"]) for w in with_drives)
