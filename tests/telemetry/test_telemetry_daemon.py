"""The daemon with telemetry: a Foxglove client connecting and disconnecting 100 times during a run
costs no DRIVE (files backend, every frame processed, the mock controller on a pty)."""

from __future__ import annotations

import re
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("foxglove")
mcap_reader = pytest.importorskip("mcap.reader")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "daemon"))

from daemon_e2e_helpers import (  # noqa: E402
    BENCH,
    Daemon,
    MockController,
    bench_sets,
    expected_commands,
    received_commands,
    replay,
    simple_drive,
    wait_for,
    wait_for_shutdown_stop,
)
from ws_client import FoxgloveClient  # noqa: E402

PATIENT_LINK = ("serial.ack_timeout_ms=1000", "serial.missed_acks_lost=1000")
CYCLES = 100


def _cycle_clients(port: int, done: list, errors: list) -> None:
    try:
        for _ in range(CYCLES):
            c = FoxgloveClient("127.0.0.1", port)
            topics = c.wait_for_topics(["/camera/color/compressed", "/motor/command"])
            c.subscribe([topics["/camera/color/compressed"], topics["/motor/command"]])
            while c.recv()[0] != "message":  # one message, then away
                pass
            c.close()
            done.append(1)
    except Exception as exc:  # reported by the test
        errors.append(exc)


def test_clients_coming_and_going_cost_no_drive(tmp_path):
    rec = simple_drive(tmp_path / "drive", frames=30, fps=15.0)
    lines = replay(rec, tmp_path / "replay.jsonl", config=BENCH)
    expected = expected_commands(lines)
    assert sum(1 for c in expected if c[0] == "DRIVE") > 20
    ctl = MockController(tmp_path / "ctl.jsonl")
    mcap = tmp_path / "run.mcap"
    try:
        d = Daemon(tmp_path, bench_sets(rec, ctl.path, False, True, *PATIENT_LINK, f"telemetry.mcap={mcap}",
                                        "telemetry.live=127.0.0.1:0"), config=BENCH)
        try:
            url = wait_for(lambda: re.search(r"ws://127\.0\.0\.1:(\d+)", d.stderr()), 60, "the live URL")
            done, errors = [], []
            t = threading.Thread(target=_cycle_clients, args=(int(url.group(1)), done, errors))
            t.start()
            t.join(timeout=240)
            assert not errors, errors
            assert len(done) == CYCLES
        finally:
            rc = d.terminate()
        assert rc == 0, d.stderr()
        wait_for_shutdown_stop(ctl)
    finally:
        ctl.stop()
    err = d.stderr()
    m = re.search(r"stopped: (\d+) frames, (\d+) DRIVE", err)
    assert m, err[-2000:]
    frames, drives = int(m.group(1)), int(m.group(2))
    assert frames > len(expected)  # the clients came and went over more than one pass
    # every frame processed got its DRIVE: the count is replay's for that many frames
    want = [expected[i % len(expected)] for i in range(frames)]
    assert drives == sum(1 for c in want if c[0] == "DRIVE")
    got = received_commands(ctl.records())
    assert got[: len(expected) // 2] == want[: len(expected) // 2]
    # the MCAP log holds every command the daemon queued
    with open(mcap, "rb") as fh:
        counts = {ch.topic: n for ch, n in ((c, 0) for c in ())}
        r = mcap_reader.make_reader(fh)
        for _s, ch, _m in r.iter_messages(topics=["/motor/command", "/daemon/status"]):
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
    assert counts.get("/motor/command", 0) >= frames and counts.get("/daemon/status", 0) >= 1
