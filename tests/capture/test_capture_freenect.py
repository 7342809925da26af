"""The freenect backend: through Debian's fakenect library (a subprocess, as
LD_LIBRARY_PATH is read at process start) it yields exactly the frames the files
backend reads from the same fakenect-layout recording; plus the pairing rule."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kinect_nav.capture.freenect import ArrivalPairer, PlaybackPairer, fakenect_env, fakenect_library_dir
from kinect_nav.capture.freenect.source import ColourImage, DepthImage
from kinect_nav.capture.files import FilesSource
from kinect_nav.geometry import Extrinsics, Intrinsics, Mount, metres_to_raw
from kinect_nav.recordings import Calibration, FakenectWriter

FAKENECT = fakenect_library_dir()
needs_fakenect = pytest.mark.skipif(FAKENECT is None, reason="Debian's fakenect library (libfreenect-bin) "
                                                             "is not installed")

# reads every frame through open_capture(backend=freenect, keep_all) and saves them
DUMP = r"""
import sys, numpy as np
from kinect_nav.capture import open_capture
from kinect_nav.config import load_config
from kinect_nav.errors import EndOfStream
cam = open_capture(load_config(None, ["capture.backend=freenect"]), keep_all=True)
frames = []
with cam:
    while True:
        try:
            frames.append(cam.read(10.0))
        except EndOfStream:
            break
st = cam.stats()
np.savez(sys.argv[1],
         index=np.array([f.index for f in frames]),
         timestamp=np.array([f.timestamp for f in frames]),
         color=np.stack([f.color for f in frames]),
         has_depth=np.array([f.depth is not None for f in frames]),
         depth=np.stack([f.depth if f.depth is not None else np.zeros((480, 640), np.float32) for f in frames]),
         accel=np.array([f.accel if f.accel is not None else (np.nan,) * 3 for f in frames]),
         dropped=st.dropped, delivered=st.delivered,
         fx=cam.calibration.color.fx)
"""


def floor_raw(i: int, rng: np.random.Generator) -> np.ndarray:
    """Raw disparity of a floor 0.8 m below, seen 15 deg down, with a box; IR camera grid."""
    v, u = np.mgrid[0:480, 0:640].astype(np.float64)
    ray_y = (v - 242.7) / 591.0
    t, h = np.radians(15.0), 0.8
    with np.errstate(divide="ignore"):
        z = h / (ray_y * np.cos(t) + np.sin(t))  # floor: y_world = h
    z[(z <= 0) | (z > 8)] = 0
    z[200:300, 250 + 5 * i:350 + 5 * i] = 1.4 + 0.01 * i  # a box moving right
    z[rng.random(z.shape) < 0.02] = 0                     # speckle of missing readings
    return metres_to_raw(z)


def write_fakenect(path: Path, times, depth_offsets=None, calib: Calibration | None = None,
                   no_depth=()) -> None:
    rng = np.random.default_rng(3)
    with FakenectWriter(path, calib) as w:
        for i, t in enumerate(times):
            color = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
            raw = None if i in no_depth else floor_raw(i, rng)
            dt = None if depth_offsets is None else t + depth_offsets[i]
            w.write(color, raw, t, sensor_stamp=1000 * i, accel=(0.2, -9.6 + 0.01 * i, 1.1),
                    depth_timestamp=dt)
    if depth_offsets is not None:
        # FakenectWriter writes d- before r-; a recorder writes in time order
        idx = path / "INDEX.txt"
        names = [s for s in idx.read_text().split("\n") if s]
        names.sort(key=lambda s: (float(s.split("-")[1]), s[0] != "a"))
        idx.write_text("\n".join(names) + "\n")


def play(path: Path, tmp: Path) -> dict:
    out = tmp / "dump.npz"
    r = subprocess.run([sys.executable, "-c", DUMP, str(out)], env=fakenect_env(str(path)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return dict(np.load(out))


def files_frames(path: Path) -> list:
    with FilesSource(path, realtime=False) as cam:
        return list(cam)


def assert_same(got: dict, expected: list) -> None:
    assert int(got["dropped"]) == 0
    assert list(got["index"]) == [f.index for f in expected]
    assert np.allclose(got["timestamp"], [f.timestamp for f in expected], rtol=0, atol=1e-6)
    for k, f in enumerate(expected):
        assert np.array_equal(got["color"][k], f.color), f"colour of frame {f.index} differs"
        assert bool(got["has_depth"][k]) == (f.depth is not None), f"depth pairing of frame {f.index} differs"
        if f.depth is not None:
            assert np.array_equal(got["depth"][k], f.depth), f"registered depth of frame {f.index} differs"
        if f.accel is None:
            assert np.all(np.isnan(got["accel"][k]))
        else:
            assert np.allclose(got["accel"][k], f.accel)


@needs_fakenect
def test_fakenect_playback_equals_files_backend(tmp_path):
    rec = tmp_path / "rec"
    write_fakenect(rec, [5000.0 + i / 30 for i in range(12)], no_depth={4})
    got = play(rec, tmp_path)
    expected = files_frames(rec)
    assert len(expected) == 12 and expected[4].depth is None and expected[3].depth is not None
    assert_same(got, expected)


@needs_fakenect
def test_fakenect_playback_uses_the_recordings_calibration(tmp_path):
    calib = Calibration(Intrinsics(640, 480, 518.9, 519.5, 325.6, 253.7), Mount(0.9, 12.0, 1.0),
                        Intrinsics(640, 480, 582.6, 582.7, 313.0, 238.4),
                        Extrinsics.from_arrays(np.eye(3), [-0.025, -0.0007, 0.0003]))
    rec = tmp_path / "rec"
    write_fakenect(rec, [100.0 + i / 30 for i in range(5)], calib=calib)
    got = play(rec, tmp_path)
    assert float(got["fx"]) == pytest.approx(518.9)
    assert_same(got, files_frames(rec))


@needs_fakenect
def test_fakenect_pairs_the_nearest_depth_like_the_reader(tmp_path):
    # unsynchronised streams: depth 25 ms before or 8 ms after colour, recorded in time order
    n = 8
    offsets = [-0.025 if i % 2 else 0.008 for i in range(n)]
    rec = tmp_path / "rec"
    write_fakenect(rec, [300.0 + i * 0.066 for i in range(n)], depth_offsets=offsets)
    expected = files_frames(rec)
    # the reader pairs colour i with its own depth when 8 ms after, none when 25 ms before
    assert [f.depth is not None for f in expected] == [i % 2 == 0 for i in range(n)]
    assert_same(play(rec, tmp_path), expected)


def test_fakenect_without_fakenect_path_is_a_clear_error(tmp_path):
    if FAKENECT is None:
        pytest.skip("Debian's fakenect library (libfreenect-bin) is not installed")
    env = fakenect_env(str(tmp_path))
    del env["FAKENECT_PATH"]
    code = ("from kinect_nav.cli import main; import sys; "
            "sys.exit(main(['record', sys.argv[1], '--backend', 'freenect', '--frames', '1']))")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out")], env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    assert "FAKENECT_PATH is not set" in r.stderr and "Traceback" not in r.stderr


def test_real_libfreenect_without_a_kinect_is_backend_unavailable():
    code = r"""
import sys
from kinect_nav.capture.freenect import FreenectSource
from kinect_nav.recordings import default_calibration
from kinect_nav.errors import BackendUnavailable
try:
    FreenectSource(default_calibration("fakenect")).open()
except BackendUnavailable as e:
    print("UNAVAILABLE", e); sys.exit(0)
print("OPENED"); sys.exit(3)
"""
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "FAKENECT_PATH")}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    if r.returncode == 3:
        pytest.skip("a real Kinect is attached")
    assert r.returncode == 0, r.stderr
    msg = r.stdout
    assert "UNAVAILABLE" in msg
    assert ("apt-get install libfreenect0.5" in msg) or ("60-kinect-nav.rules" in msg)


# --------------------------------------------------------------------------- the pairers, no library
# (the rule itself: tests/capture/test_capture_pairing.py)


def _c(t: float, i: int) -> ColourImage:
    return ColourImage(t, 1000 + t, i, 0, np.zeros((1, 1, 3), np.uint8))


def _d(name: str, t: float = 0.0) -> DepthImage:
    return DepthImage(t, 0.0, np.full((1, 1), ord(name[0]), np.uint16))


def test_arrival_pairer_releases_due_frames_only_when_the_queue_has_room():
    out = []
    room = [False]
    p = ArrivalPairer(out.append, has_room=lambda: room[0])
    p.depth(_d("a", 10.000))
    p.colour(_c(10.0005, 0))
    assert out == []
    assert p.deadline() == pytest.approx(10.001)  # no nearer depth can come after 0.5 ms
    p.flush_due(10.0011)
    assert out == []                               # a full queue: the due frame waits (nothing dropped)
    room[0] = True
    p.flush_due(10.0011)
    assert len(out) == 1 and out[0].depth.raw[0, 0] == ord("a")
    p.colour(_c(10.100, 1))
    p.depth(_d("b", 10.108))                       # 8 ms after: released at once by the event thread
    assert out[-1].index == 1 and out[-1].depth.raw[0, 0] == ord("b")
    p.colour(_c(10.200, 2))
    p.flush()
    assert out[-1].index == 2 and out[-1].depth is None


def test_playback_pairer_follows_the_readers_rule_whatever_the_arrival_times():
    out = []
    # recorded TIMEs: r0 with d0 (same), r1 with d1 8 ms LATER, r2 none within 20 ms, r3 with d2 (tie: earlier)
    rgb = [1.000, 1.100, 1.200, 1.300]
    dep = [1.000, 1.108, 1.290, 1.310]
    p = PlaybackPairer(out.append, rgb, dep)
    assert p.partner == [0, 1, None, 2]
    # playback order d0 r0 r1 d1 r2 d2 r3 d3, with arbitrary (load-distorted) arrival times
    p.depth(_d("a", 5.0))
    p.colour(_c(9.0, 0))
    assert out[-1].depth.raw[0, 0] == ord("a")
    p.colour(_c(9.1, 1))
    assert len(out) == 1                       # waits for d1, which plays after it
    p.depth(_d("b", 9.9))
    assert out[-1].index == 1 and out[-1].depth.raw[0, 0] == ord("b")
    p.colour(_c(10.0, 2))
    assert out[-1].index == 2 and out[-1].depth is None
    p.depth(_d("c", 10.5))
    p.colour(_c(10.6, 3))
    assert out[-1].index == 3 and out[-1].depth.raw[0, 0] == ord("c")
    p.flush()
    assert [c.index for c in out] == [0, 1, 2, 3]


@needs_fakenect
def test_fakenect_playback_of_a_synth_recording_equals_files_backend(tmp_path):
    import importlib.util

    from kinect_nav.cli import main

    if importlib.util.find_spec("kinect_nav.cli.synth") is None:
        pytest.skip("kinect-nav synth is not available")
    rec = tmp_path / "synth"
    assert main(["synth", str(rec), "--scenario", "roll_right", "--frames", "5", "--layout", "fakenect"]) == 0
    expected = files_frames(rec)
    assert len(expected) == 5 and all(f.depth is not None for f in expected)
    assert_same(play(rec, tmp_path), expected)


LOST = r"""
import sys
import kinect_nav.capture.freenect.source as fm
from kinect_nav.recordings import default_calibration
from kinect_nav.errors import DeviceLost
fm.is_fakenect = lambda lib: False  # the library's end of data, seen as a real Kinect's USB failure
src = fm.FreenectSource(default_calibration("fakenect"), keep_all=True)
n = 0
src.open()
try:
    while True:
        src.read(10.0); n += 1
except DeviceLost as e:
    print("LOST", n, e)
src.close()
src.open()                      # reopen after DeviceLost
try:
    src.read(10.0)
except DeviceLost:
    print("LOST AGAIN")         # fakenect 0.5.3 cannot rewind: the reopened device ends at once
src.close()
print("REOPENS", src.stats().reopens)
"""


@needs_fakenect
def test_device_lost_is_raised_and_the_source_reopens(tmp_path):
    rec = tmp_path / "rec"
    write_fakenect(rec, [10.0 + i / 30 for i in range(3)])
    r = subprocess.run([sys.executable, "-c", LOST], env=fakenect_env(str(rec)), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "LOST 3 freenect capture: Kinect 0 lost" in r.stdout
    assert "LOST AGAIN" in r.stdout and "REOPENS 1" in r.stdout


def test_check_playable_reports_missing_and_truncated_files(tmp_path):
    from kinect_nav.capture.freenect import check_playable

    rec = tmp_path / "rec"
    write_fakenect(rec, [1.0, 1.033, 1.066])
    names = (rec / "INDEX.txt").read_text().split()
    assert check_playable(str(rec)) == []
    (rec / names[1]).unlink()
    r = next(n for n in names if n.startswith("r-"))
    (rec / r).write_bytes((rec / r).read_bytes()[:1000])
    problems = check_playable(str(rec))
    assert len(problems) == 2
    assert any("missing" in p for p in problems) and any("truncated" in p for p in problems)
