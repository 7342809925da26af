"""Writers, round trips, an independent reader written from the spec, and bad input."""

import os
import re

import cv2
import numpy as np
import pytest

from kinect_nav.errors import ConfigError, RecordingError
from kinect_nav.geometry import KINECT_DEPTH_INTRINSICS, Mount, metres_to_raw, raw_to_metres
from kinect_nav.recordings import (
    Calibration,
    FakenectWriter,
    TumWriter,
    default_calibration,
    detect_layout,
    load_calibration,
    open_recording,
)
from kinect_nav.recordings.reader import pack_tilt_state, parse_tilt_state


def frames(n=4, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        color = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
        depth = rng.uniform(0.5, 4.0, (480, 640)).astype(np.float32)
        depth[rng.random((480, 640)) < 0.1] = 0
        out.append((color, depth, 1700000000.0 + i / 30.0, (0.1 * i, -9.8, 0.3)))
    return out


def test_tum_round_trip(tmp_path):
    cal = Calibration(mount=Mount(0.62, 11.5, -2.0))
    data = frames()
    with TumWriter(tmp_path / "rec", cal) as w:
        for c, d, t, a in data:
            w.write(c, d, t, a)
    rec = open_recording(tmp_path / "rec")
    assert rec.layout == "tum" and len(rec) == len(data)
    assert rec.calibration.mount == Mount(0.62, 11.5, -2.0)
    for f, (c, d, t, a) in zip(rec, data):
        assert f.ok and np.array_equal(f.color, c)
        assert np.allclose(f.depth, np.rint(d.astype(np.float64) * 5000) / 5000, atol=1e-6)
        assert f.timestamp == pytest.approx(t, abs=1e-6)
        assert f.accel == pytest.approx(a, abs=1e-6)
    assert rec.problems == []


def test_fakenect_round_trip_and_registration(tmp_path):
    cal = default_calibration("fakenect", Mount(0.5, 5, 0))
    data = frames(3)
    with FakenectWriter(tmp_path / "fk", cal) as w:
        for i, (c, d, t, a) in enumerate(data):
            w.write(c, metres_to_raw(d), t, sensor_stamp=1000 + i, accel=a)
    rec = open_recording(tmp_path / "fk")
    assert rec.layout == "fakenect" and len(rec) == 3
    for f, (c, d, t, a) in zip(rec, data):
        assert np.array_equal(f.color, c)
        expected = rec.convert_depth(metres_to_raw(d))
        assert np.array_equal(f.depth, expected)
        assert f.accel == pytest.approx(a, abs=9.81 / 819)  # one accelerometer count


def test_tilt_state_struct():
    blob = pack_tilt_state((0.0, 9.80665, -9.80665 / 2), tilt_angle_raw=-6, status=4)
    assert len(blob) == 12  # sizeof(freenect_raw_tilt_state) on x86-64 and ARM
    (ax, ay, az), angle, status = parse_tilt_state(blob)
    assert (ax, ay) == (0.0, pytest.approx(9.80665)) and az == pytest.approx(-9.80665 / 2, abs=0.01)
    assert angle == -6 and status == 4


# ------------------------------------------------------------------ independent reader from the spec

def spec_read_tum(path):
    def lst(name):
        out = []
        for line in open(path / name):
            if line.startswith("#") or not line.strip():
                continue
            t, p = line.split()[:2]
            out.append((float(t), p))
        return out
    rgb, depth = lst("rgb.txt"), lst("depth.txt")
    res = []
    for t, p in rgb:
        best = min(depth, key=lambda e: abs(e[0] - t)) if depth else None
        img = cv2.imread(str(path / p))[..., ::-1]
        d = None
        if best and abs(best[0] - t) <= 0.020:
            d = cv2.imread(str(path / best[1]), cv2.IMREAD_UNCHANGED) / 5000.0
        res.append((t, img, d))
    return res


def spec_read_fakenect_raw(path):
    res = []
    names = [n.strip() for n in open(path / "INDEX.txt") if n.strip()]
    for n in names:
        m = re.match(r"([rda])-([0-9.]+)-(\d+)\.", n)
        data = open(path / n, "rb").read()
        if m.group(1) == "a":
            continue
        nl = data.index(b"\n")
        header = data[:nl].split()
        w, h = int(header[1]), int(header[2])
        if m.group(1) == "r":
            assert header == [b"P6", b"640", b"480", b"255"]
            res.append(("r", float(m.group(2)), np.frombuffer(data[nl + 1:], np.uint8).reshape(h, w, 3)))
        else:
            assert header == [b"P5", b"640", b"480", b"65535"]
            res.append(("d", float(m.group(2)), np.frombuffer(data[nl + 1:], "<u2").reshape(h, w)))
    return res


def test_independent_tum_reader_agrees(tmp_path):
    data = frames(3, seed=4)
    with TumWriter(tmp_path / "rec", Calibration()) as w:
        for c, d, t, a in data:
            w.write(c, d, t)
    mine = list(open_recording(tmp_path / "rec"))
    theirs = spec_read_tum(tmp_path / "rec")
    assert len(mine) == len(theirs)
    for f, (t, img, d) in zip(mine, theirs):
        assert f.timestamp == pytest.approx(t) and np.array_equal(f.color, img)
        assert np.allclose(f.depth, d, atol=1e-6)


def test_independent_fakenect_reader_agrees(tmp_path):
    data = frames(2, seed=5)
    with FakenectWriter(tmp_path / "fk") as w:
        for c, d, t, a in data:
            w.write(c, metres_to_raw(d), t)
    theirs = spec_read_fakenect_raw(tmp_path / "fk")
    assert [k for k, _, _ in theirs] == ["d", "r", "d", "r"]  # depth first, as fakenect plays it
    for (c, d, t, a), (_, td, raw), (_, tr, rgb) in zip(data, theirs[0::2], theirs[1::2]):
        assert td == pytest.approx(t) and tr == pytest.approx(t)
        assert np.array_equal(rgb, c) and np.array_equal(raw, metres_to_raw(d))


# ------------------------------------------------------------------ bad input

def test_bad_tum_frames_are_counted_and_skipped(tmp_path):
    data = frames(5, seed=2)
    with TumWriter(tmp_path / "rec", Calibration()) as w:
        for c, d, t, a in data:
            w.write(c, d, t)
    rec_dir = tmp_path / "rec"
    names = sorted(os.listdir(rec_dir / "rgb"))
    # 1: truncated colour image, 2: missing depth image, 3: wrong size colour
    p = rec_dir / "rgb" / names[1]
    p.write_bytes(p.read_bytes()[:500])
    os.remove(rec_dir / "depth" / names[2])
    cv2.imwrite(str(rec_dir / "rgb" / names[3]), np.zeros((240, 320, 3), np.uint8))
    with open(rec_dir / "rgb.txt", "a") as f:
        f.write("not-a-number rgb/x.png\n")
    with open(rec_dir / "depth.txt", "a") as f:
        f.write("1800000000.0 depth/orphan.png\n")  # no colour partner
    rec = open_recording(rec_dir)
    got = list(rec)
    assert len(got) == 5 and [f.index for f in got] == list(range(5))
    assert [f.ok for f in got] == [True, False, False, False, True]
    assert "truncated" in got[1].error or "unreadable" in got[1].error
    assert "missing depth" in got[2].error
    assert "320x240" in got[3].error
    reasons = " | ".join(r for _, r in rec.problems)
    assert "unreadable line" in reasons and "no colour image" in reasons
    assert rec.bad_count == 5


def test_colour_without_depth_partner_is_reported_without_depth(tmp_path):
    with TumWriter(tmp_path / "rec", Calibration()) as w:
        c, d, t, a = frames(1)[0]
        w.write(c, d, t)
        w.write(c, None, t + 1.0)  # no depth within 20 ms
    got = list(open_recording(tmp_path / "rec"))
    assert got[0].depth is not None and got[1].ok and got[1].depth is None


def test_bad_fakenect_frames(tmp_path):
    data = frames(3, seed=3)
    with FakenectWriter(tmp_path / "fk") as w:
        for c, d, t, a in data:
            w.write(c, metres_to_raw(d), t)
    d = tmp_path / "fk"
    names = (d / "INDEX.txt").read_text().split()
    ppm = d / names[1]
    ppm.write_bytes(ppm.read_bytes()[:1000])      # truncated colour
    pgm = d / names[2]
    pgm.write_bytes(b"P5 320 240 65535\n" + bytes(320 * 240 * 2))  # wrong size depth
    with open(d / "INDEX.txt", "a") as f:
        f.write("garbage line\n")
    rec = open_recording(d)
    got = list(rec)
    assert [f.ok for f in got] == [False, False, True]
    assert "truncated" in got[0].error and "320x240" in got[1].error
    assert any("unreadable index line" in r for _, r in rec.problems)


def test_not_a_recording(tmp_path):
    with pytest.raises(RecordingError, match="neither rgb.txt"):
        open_recording(tmp_path)
    with pytest.raises(RecordingError, match="no such recording"):
        detect_layout(tmp_path / "absent")
    (tmp_path / "f").write_text("x")
    with pytest.raises(RecordingError, match="not a directory"):
        detect_layout(tmp_path / "f")


def test_layout_from_files_not_name(tmp_path):
    with TumWriter(tmp_path / "fakenect_recording", Calibration()) as w:
        c, d, t, a = frames(1)[0]
        w.write(c, d, t)
    assert detect_layout(tmp_path / "fakenect_recording") == "tum"


def test_calibration_file_errors_and_fallbacks(tmp_path):
    p = tmp_path / "calibration.yaml"
    p.write_text("mount:\n  height_m: 0.7\n")
    cal = load_calibration(p, default_calibration("tum"))
    assert cal.mount.height_m == 0.7 and cal.mount.tilt_down_deg == 0.0 and cal.color.fx == 525.0
    p.write_text("color:\n  fx: -3\n")
    with pytest.raises(ConfigError, match=r"calibration.yaml: color.fx: must be positive"):
        load_calibration(p, default_calibration("tum"))
    p.write_text("depth_to_color:\n  rotation: [[1, 0], [0, 1]]\n")
    with pytest.raises(ConfigError, match="depth_to_color.rotation"):
        load_calibration(p, default_calibration("fakenect"))
    p.write_text("mount:\n  hight_m: 0.5\n")
    with pytest.raises(ConfigError, match="did you mean 'mount.height_m'"):
        load_calibration(p, default_calibration("tum"))


def test_writer_refuses_existing_recording(tmp_path):
    TumWriter(tmp_path / "r", Calibration()).close()
    with pytest.raises(RecordingError, match="already holds a recording"):
        TumWriter(tmp_path / "r", Calibration())
