"""Telemetry: the channels in an MCAP file (read back with the mcap library), the live server over
loopback (a plain Foxglove WebSocket client), dropping, rotation and the full-disk stop."""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.geometry import Mount, TUM_DEFAULT_INTRINSICS
from kinect_nav.recordings import Calibration

ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ with foxglove-sdk

foxglove = pytest.importorskip("foxglove")
mcap_reader = pytest.importorskip("mcap.reader")

from kinect_nav.pipeline import Result  # noqa: E402
from kinect_nav.recordings.frame import Frame  # noqa: E402
from kinect_nav.telemetry.publisher import Telemetry, command_fields, status_fields  # noqa: E402
from ws_client import SUBPROTOCOL, FoxgloveClient  # noqa: E402

sys.path.insert(0, str(ROOT / "tests" / "daemon"))
from daemon_e2e_helpers import simple_drive  # noqa: E402


@pytest.fixture(scope="module")
def tum(tmp_path_factory):
    return simple_drive(tmp_path_factory.mktemp("tele") / "tum", frames=3)


def _read_mcap(path: Path):
    with open(path, "rb") as fh:
        r = mcap_reader.make_reader(fh)
        summary = r.get_summary()
        chans = {c.topic: (summary.schemas[c.schema_id].name, c.message_encoding)
                 for c in summary.channels.values()}
        msgs = [(ch.topic, m.log_time, bytes(m.data)) for _s, ch, m in r.iter_messages(log_time_order=True)]
    return chans, msgs


def test_replay_mcap_holds_the_spec_channels(tum, tmp_path):
    from kinect_nav.cli import main

    out, jl = tmp_path / "run.mcap", tmp_path / "run.jsonl"
    assert main(["replay", str(tum), "--jsonl", str(jl), "--mcap", str(out), "--set", "telemetry.depth=true"]) == 0
    chans, msgs = _read_mcap(out)
    assert chans == {"/camera/color/compressed": ("foxglove.CompressedImage", "protobuf"),
                     "/camera/depth": ("foxglove.RawImage", "protobuf"),
                     "/corridor/overlay": ("foxglove.ImageAnnotations", "protobuf"),
                     "/corridor/estimate": ("kinect_nav.ReplayLine", "json"),
                     "/corridor/floor": ("foxglove.SceneUpdate", "protobuf")}
    lines = jl.read_text().splitlines()
    est = [(t, d) for topic, t, d in msgs if topic == "/corridor/estimate"]
    # exactly the replay line (the same keys and values; only ms, the processing time, differs between runs)
    assert [json.loads(d) for _, d in est] == [json.loads(x) for x in lines]
    assert [t for t, _ in est] == [int(round(json.loads(x)["timestamp"] * 1e9)) for x in lines]
    for topic in chans:
        assert sum(1 for t, _, _ in msgs if t == topic) == 3
    jpeg = next(d for t, _, d in msgs if t == "/camera/color/compressed")
    assert b"\xff\xd8\xff" in jpeg and b"kinect_color_optical" in jpeg


def test_live_server_over_loopback(tum, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "kinect_nav", "replay", str(tum), "--live", "127.0.0.1:0",
                             "--realtime", "--loop"], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        while "ws://" not in line:
            assert line, "no ws:// line on stderr"
            line = proc.stderr.readline()
        url = line.split()[-1]
        assert url.startswith("ws://127.0.0.1:")
        port = int(url.rsplit(":", 1)[1])
        client = FoxgloveClient("127.0.0.1", port)
        assert client.protocol == SUBPROTOCOL
        topics = client.wait_for_topics(["/camera/color/compressed", "/corridor/overlay", "/corridor/estimate",
                                         "/corridor/floor"])
        subs = client.subscribe([topics["/corridor/estimate"], topics["/camera/color/compressed"]])
        got: dict[int, list] = {1: [], 2: []}
        deadline = time.monotonic() + 60
        while (len(got[1]) < 4 or not got[2]) and time.monotonic() < deadline:
            op = client.recv()
            if op[0] == "message":
                got[op[1]].append(op[3])
        client.close()
        assert len(got[1]) >= 4 and got[2], "no messages received"
        frames = [json.loads(d)["frame"] for d in got[1]]
        assert set(frames) <= {0, 1, 2} and {"heading_rad", "offset_m", "confidence"} <= set(json.loads(got[1][0]))
        assert subs == {1: topics["/corridor/estimate"], 2: topics["/camera/color/compressed"]}
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()


def _tcfg(**kw):
    return dataclasses.replace(load_config().telemetry, **kw)


def _noise_frame(i: int, rng) -> tuple[Frame, Result]:
    color = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)  # noise: large JPEGs
    frame = Frame(index=i, timestamp=1.0 + i / 30, color=color, depth=np.ones((480, 640), np.float32))
    res = Result(i, 1.0 + i / 30, True, 0.01, 0.02, 0.9, True, True, 5.0)
    return frame, res


def test_encoder_behind_drops_frames_never_blocks(tmp_path):
    rng = np.random.default_rng(1)
    calib = Calibration(TUM_DEFAULT_INTRINSICS, Mount())
    tele = Telemetry(_tcfg(mcap=str(tmp_path / "d.mcap"), queue_frames=1), daemon=True, calibration=calib)
    frame, res = _noise_frame(0, rng)
    for i in range(40):
        tele.frame(frame, res)
    tele.close()
    s = tele.stats()
    assert s["frames"] == 40 and s["dropped"] > 0 and s["published"] + s["dropped"] == 40


def test_daemon_mcap_rotates_by_size_and_keeps_earlier_files(tmp_path):
    rng = np.random.default_rng(2)
    calib = Calibration(TUM_DEFAULT_INTRINSICS, Mount())
    base = tmp_path / "robot.mcap"
    base.write_bytes(b"an earlier run")
    tele = Telemetry(_tcfg(mcap=str(base), mcap_max_mb=1.0), daemon=True, calibration=calib, lossless=True)
    for i in range(12):
        tele.frame(*_noise_frame(i, rng))
    tele.command(_drive())
    tele.close()
    assert base.read_bytes() == b"an earlier run"
    files = sorted(tmp_path.glob("robot-*.mcap"))
    assert len(files) >= 2 and files[0].name == "robot-001.mcap"
    total = sum(sum(1 for t, _, _ in _read_mcap(f)[1] if t == "/camera/color/compressed") for f in files)
    assert total == 12


def test_low_disk_space_stops_mcap_logging_only(tmp_path, caplog):
    calib = Calibration(TUM_DEFAULT_INTRINSICS, Mount())
    rng = np.random.default_rng(3)
    tele = Telemetry(_tcfg(mcap=str(tmp_path / "x.mcap"), mcap_min_free_mb=1e6), daemon=True, calibration=calib)
    for i in range(3):
        tele.frame(*_noise_frame(i, rng))
        tele.command(_drive())
    tele.close()
    assert "MCAP logging stopped" in caplog.text and tele.stats()["mcap_stopped"]
    assert not (tmp_path / "x.mcap").exists()
    assert tele.stats()["published"] == 3  # the rest of the run went on


def _drive():
    from kinect_nav.daemon.policy import DriveCommand

    return DriveCommand(0.05, -0.02, 300, 0.8, True, True)


def test_command_and_status_fields():
    from firmware_io.protocol import StopReason
    from kinect_nav.daemon.policy import StopCommand

    STOP_SENSOR_FAULT = StopReason.SENSOR_FAULT

    d = command_fields(_drive(), 7)
    assert d == {"type": "DRIVE", "seq": 7, "heading_rad": 0.05, "offset_m": -0.02, "speed_mm_s": 300.0,
                 "confidence": 0.8, "reason": None, "reason_code": None}
    s = command_fields(StopCommand(STOP_SENSOR_FAULT), 8)
    assert s["type"] == "STOP" and s["reason"] == "sensor_fault" and s["reason_code"] == STOP_SENSOR_FAULT
    f = status_fields("status fps=29.8 frames=120 detected=97.5% drive=118 latency_p50_ms=na link=up")
    assert f == {"fps": 29.8, "frames": 120, "detected": 97.5, "drive": 118, "latency_p50_ms": None, "link": "up"}


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (every write: ENOSPC)")
def test_a_full_disk_stops_mcap_logging_with_a_warning(caplog):
    calib = Calibration(TUM_DEFAULT_INTRINSICS, Mount())
    rng = np.random.default_rng(4)
    tele = Telemetry(_tcfg(mcap="/dev/full", mcap_min_free_mb=0.0), daemon=False, calibration=calib, lossless=True)
    for i in range(4):
        tele.frame(*_noise_frame(i, rng))
    tele.close()
    assert tele.stats()["mcap_stopped"] == "the disk is full"
    assert caplog.text.count("MCAP logging stopped: the disk is full") == 1
    assert tele.stats()["published"] == 4
