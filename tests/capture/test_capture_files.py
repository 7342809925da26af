"""The files capture backend: order, pacing, looping, drops, bad frames, errors."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from kinect_nav.capture import open_capture
from kinect_nav.capture.files import FilesSource
from kinect_nav.config import load_config
from kinect_nav.errors import BackendUnavailable, CaptureTimeout, ConfigError, EndOfStream, RecordingError
from kinect_nav.geometry import Intrinsics, Mount
from kinect_nav.recordings import Calibration, TumWriter, open_recording

SMALL = Intrinsics(64, 48, 52.5, 52.5, 31.5, 23.5)


def make_tum(path: Path, n: int, interval: float, t0: float = 1000.0) -> list[float]:
    calib = Calibration(SMALL, Mount(0.6, 10.0, 0.0))
    rng = np.random.default_rng(7)
    times = [t0 + i * interval for i in range(n)]
    with TumWriter(path, calib) as w:
        for i, t in enumerate(times):
            color = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
            color[0, 0] = (i, i, i)  # frame number in the first pixel
            depth = np.full((48, 64), 1.0 + 0.01 * i, np.float32)
            w.write(color, depth, t, accel=(0.0, -9.8, 0.0))
    return times


def read_all(cam, timeout: float = 2.0, pause: float = 0.0) -> list:
    """Every frame the source gives until EndOfStream (``pause`` s after each: a slow consumer)."""
    got = []
    while True:
        try:
            got.append(cam.read(timeout))
        except EndOfStream:
            return got
        if pause:
            time.sleep(pause)


def test_not_realtime_yields_every_frame_in_order(tmp_path):
    make_tum(tmp_path / "rec", 12, 0.033)
    expected = list(open_recording(tmp_path / "rec"))
    with FilesSource(tmp_path / "rec", realtime=False) as cam:
        got = [cam.read(1.0) for _ in range(12)]
        with pytest.raises(EndOfStream):
            cam.read(1.0)
        st = cam.stats()
    assert [f.index for f in got] == list(range(12))
    for a, b in zip(got, expected):
        assert a.timestamp == b.timestamp
        assert np.array_equal(a.color, b.color)
        assert np.array_equal(a.depth, b.depth)
        assert a.accel == b.accel
    assert st.delivered == 12 and st.dropped == 0 and st.bad == 0
    assert all(g.arrival > 0 for g in got)
    assert cam.calibration.mount == Mount(0.6, 10.0, 0.0)


def test_not_realtime_loop_restarts_indices(tmp_path):
    make_tum(tmp_path / "rec", 5, 0.033)
    with FilesSource(tmp_path / "rec", realtime=False, loop=True) as cam:
        got = [cam.read(1.0) for _ in range(13)]
        st = cam.stats()
    assert [f.index for f in got] == [0, 1, 2, 3, 4] * 2 + [0, 1, 2]
    assert st.loops == 2
    arrivals = [f.arrival for f in got]
    assert arrivals == sorted(arrivals)


def test_realtime_paces_frames_by_their_timestamps(tmp_path):
    times = make_tum(tmp_path / "rec", 8, 0.06)
    with FilesSource(tmp_path / "rec", realtime=True) as cam:
        got = read_all(cam)
        st = cam.stats()
    # a fast consumer gets the frames (a heavily loaded machine may still drop a few)
    assert st.delivered + st.dropped == len(times)
    assert st.delivered >= len(times) // 2
    t0, a0 = times[got[0].index], got[0].arrival
    # never released before its recorded time.  The schedule starts when the producer does, and the
    # first frame is stamped once it is decoded, which on a loaded machine is a few ms late: so a
    # later frame may arrive up to that much less than its recorded gap after the first.  A source
    # that did not pace would deliver all of them within a few ms (the frames are 60 ms apart).
    slack = 0.02
    for f in got[1:]:
        assert f.arrival - a0 >= (times[f.index] - t0) - slack
    assert got[-1].arrival - a0 >= 0.06 * (got[-1].index - got[0].index) - slack


def test_realtime_slow_consumer_sees_drops_like_a_camera(tmp_path):
    n = 30
    make_tum(tmp_path / "rec", n, 0.02)
    with FilesSource(tmp_path / "rec", realtime=True) as cam:
        got = read_all(cam, pause=0.1)  # a consumer five times slower than the camera
        st = cam.stats()
    idx = [f.index for f in got]
    assert idx == sorted(set(idx))           # newest first, never an old frame after a newer one
    assert st.dropped > 0
    assert st.delivered + st.dropped == n    # every frame either delivered or counted as dropped
    assert st.delivered == len(got)


def test_realtime_loop_keeps_going_with_restarting_indices(tmp_path):
    make_tum(tmp_path / "rec", 4, 0.02)
    with FilesSource(tmp_path / "rec", realtime=True, loop=True) as cam:
        got = [cam.read(2.0) for _ in range(10)]
        st = cam.stats()
    assert st.loops >= 1
    idx = [f.index for f in got]
    assert max(idx) <= 3 and any(b < a for a, b in zip(idx, idx[1:]))  # wrapped around
    assert [f.arrival for f in got] == sorted(f.arrival for f in got)


def test_realtime_timeout_when_the_next_frame_is_far(tmp_path):
    make_tum(tmp_path / "rec", 2, 5.0)
    cam = FilesSource(tmp_path / "rec", realtime=True)
    cam.open()
    try:
        assert cam.read(2.0).index == 0
        t = time.monotonic()
        with pytest.raises(CaptureTimeout):
            cam.read(0.05)
        assert time.monotonic() - t >= 0.05
    finally:
        cam.close()


@pytest.mark.parametrize("realtime", [False, True])
def test_bad_frames_are_passed_through(tmp_path, realtime):
    make_tum(tmp_path / "rec", 6, 0.03)
    victim = sorted((tmp_path / "rec" / "rgb").glob("*.png"))[2]
    victim.write_bytes(victim.read_bytes()[:40])  # truncated PNG
    with FilesSource(tmp_path / "rec", realtime=realtime) as cam:
        got = read_all(cam)
        st = cam.stats()
    bad = [f for f in got if not f.ok]
    if not realtime:
        assert [f.index for f in got] == list(range(6))
    assert [f.index for f in bad] == [2]
    assert "colour" in bad[0].error and bad[0].color is None
    assert st.bad == 1


def test_open_capture_files_errors(tmp_path):
    with pytest.raises(ConfigError, match="capture.path"):
        open_capture(load_config(None, ["capture.backend=files"]))
    cam = open_capture(load_config(None, [f"capture.path={tmp_path / 'nothing'}"]))
    with pytest.raises(BackendUnavailable, match="no such recording") as exc:
        cam.open()
    assert isinstance(exc.value, RecordingError)  # the daemon treats an unreadable recording as a config mistake


def test_open_capture_files_uses_config(tmp_path):
    make_tum(tmp_path / "rec", 3, 0.03)
    cfg = load_config(None, [f"capture.path={tmp_path / 'rec'}", "capture.realtime=false", "capture.loop=true"])
    cam = open_capture(cfg)
    assert isinstance(cam, FilesSource) and not cam.realtime and cam.loop
    with cam:
        assert [cam.read(1.0).index for _ in range(4)] == [0, 1, 2, 0]
    # reopen after close starts again and counts the reopen
    with cam:
        assert cam.read(1.0).index == 0
    assert cam.stats().reopens == 1


def test_a_recording_declares_its_frame_period_from_its_timestamps(tmp_path):
    """The files source's nominal period is the median gap of the recording's timestamps (the daemon
    judges its first DRIVEs late against it, not against the Kinect's 30 fps); a one-frame recording
    declares 30 fps."""
    make_tum(tmp_path / "rec15", 6, 1.0 / 15.0)
    make_tum(tmp_path / "one", 1, 0.033)
    assert FilesSource(tmp_path / "rec15", realtime=True).nominal_period_s == pytest.approx(1.0 / 15.0, abs=1e-6)
    assert FilesSource(tmp_path / "rec15", realtime=False).nominal_period_s == pytest.approx(1.0 / 15.0, abs=1e-6)
    assert FilesSource(tmp_path / "one").nominal_period_s == pytest.approx(1.0 / 30.0)
