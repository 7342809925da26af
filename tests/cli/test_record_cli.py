"""``kinect-nav record``: fakenect playback recorded to TUM and replayed gives the
same frames; clean stop on SIGTERM; options and errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kinect_nav.capture.freenect import fakenect_env, fakenect_library_dir
from kinect_nav.cli import main
from kinect_nav.geometry import Extrinsics, Intrinsics, Mount, metres_to_raw
from kinect_nav.recordings import Calibration, FakenectWriter, TumWriter, open_recording

KINECT_NAV = [sys.executable, "-m", "kinect_nav"]


def fakenect_recording(path: Path, n: int, calib: Calibration | None = None, no_depth=()) -> None:
    rng = np.random.default_rng(11)
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    with FakenectWriter(path, calib) as w:
        for i in range(n):
            color = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
            z = 0.7 / np.clip((v - 240.0) / 590.0 * np.cos(0.3) + np.sin(0.3), 1e-3, None)
            z[z > 6] = 0
            z[150:260, 200 + 4 * i:320 + 4 * i] = 1.2 + 0.02 * i
            raw = None if i in no_depth else metres_to_raw(z)
            w.write(color, raw, 2000.0 + i / 30, sensor_stamp=i, accel=(0.3, -9.5, 2.0 + 0.01 * i))


@pytest.mark.skipif(fakenect_library_dir() is None, reason="Debian's fakenect library (libfreenect-bin) "
                                                              "is not installed")
def test_record_from_fakenect_replays_the_same_frames(tmp_path):
    calib = Calibration(Intrinsics(640, 480, 520.0, 521.0, 322.0, 250.0), Mount(0.75, 14.0, -2.0),
                        Intrinsics(640, 480, 585.0, 584.0, 316.0, 240.0),
                        Extrinsics.from_arrays(np.eye(3), [-0.0245, 0.0, 0.0]))
    src, out = tmp_path / "src", tmp_path / "out"
    fakenect_recording(src, 15, calib, no_depth={6})
    r = subprocess.run(KINECT_NAV + ["record", str(out), "--backend", "freenect"], env=fakenect_env(str(src)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "recorded 15 frames" in r.stderr and "dropped 0" in r.stderr
    original = list(open_recording(src))
    replay = open_recording(out)
    assert replay.layout == "tum"
    assert replay.calibration.color == calib.color and replay.calibration.mount == calib.mount
    got = list(replay)
    assert len(got) == len(original) == 15
    for a, b in zip(got, original):
        assert a.ok
        assert np.array_equal(a.color, b.color)
        assert (a.depth is None) == (b.depth is None)
        if b.depth is not None:
            assert np.max(np.abs(a.depth - b.depth)) <= 0.5 / 5000 + 1e-6  # TUM's 1/5000 m steps
            assert np.array_equal(a.depth > 0, b.depth > 0)
        assert np.allclose(a.accel, b.accel, atol=1e-5)
    # under fakenect the recorded TIME of each colour file is kept
    assert [round(f.timestamp, 6) for f in got] == [round(f.timestamp, 6) for f in original]


def make_tum(path: Path, n: int, interval: float) -> None:
    intr = Intrinsics(80, 60, 66.0, 66.0, 39.5, 29.5)
    rng = np.random.default_rng(2)
    with TumWriter(path, Calibration(intr, Mount(0.6, 8.0, 0.0))) as w:
        for i in range(n):
            w.write(rng.integers(0, 256, (60, 80, 3), dtype=np.uint8), np.full((60, 80), 1.0 + i * 0.001, np.float32),
                    100.0 + i * interval)


def test_record_files_backend_with_frame_limit(tmp_path, capsys):
    make_tum(tmp_path / "src", 10, 0.033)
    code = main(["record", str(tmp_path / "out"), "--backend", "files", "--frames", "4",
                 "--set", f"capture.path={tmp_path / 'src'}", "--set", "capture.realtime=false"])
    assert code == 0
    assert "recorded 4 frames" in capsys.readouterr().err
    got = list(open_recording(tmp_path / "out"))
    src = list(open_recording(tmp_path / "src"))
    assert len(got) == 4
    for a, b in zip(got, src):
        assert np.array_equal(a.color, b.color) and a.timestamp == b.timestamp
        assert np.allclose(a.depth, b.depth, atol=1e-4)


def test_record_seconds_limit(tmp_path, capsys):
    make_tum(tmp_path / "src", 200, 0.05)  # 10 s of recording, paced
    code = main(["record", str(tmp_path / "out"), "--seconds", "0.5", "--set", f"capture.path={tmp_path / 'src'}"])
    assert code == 0
    n = len(open_recording(tmp_path / "out"))
    assert 1 <= n < 200
    assert "0.5 s" in capsys.readouterr().err


def test_sigterm_stops_cleanly_with_every_written_frame_intact(tmp_path):
    make_tum(tmp_path / "src", 400, 0.02)  # 8 s paced
    out = tmp_path / "out"
    p = subprocess.Popen(KINECT_NAV + ["record", str(out), "--set", f"capture.path={tmp_path / 'src'}"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # wait until some frames are on disk
            idx = out / "rgb.txt"
            if idx.is_file() and sum(1 for s in idx.read_text().splitlines() if s and s[0] != "#") >= 5:
                break
            time.sleep(0.05)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "stopped by SIGTERM" in err and "Traceback" not in err
    rec = open_recording(out)
    frames = list(rec)
    assert 5 <= len(frames) < 400
    assert all(f.ok and f.depth is not None for f in frames) and rec.problems == []
    assert not list(out.rglob(".*.tmp*"))  # no half-written temporary files
    assert f"recorded {len(frames)} frames" in err


def test_record_errors_are_one_line(tmp_path, capsys):
    make_tum(tmp_path / "src", 3, 0.033)
    assert main(["record", str(tmp_path / "o1"), "--frames", "0"]) == 2
    assert main(["record", str(tmp_path / "src"), "--set", f"capture.path={tmp_path / 'src'}"]) == 1
    err = capsys.readouterr().err
    assert "--frames must be at least 1" in err and "already holds a recording" in err
    assert "Traceback" not in err
