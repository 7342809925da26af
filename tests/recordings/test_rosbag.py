"""ROS bags as recordings: bags written with rosbags' own writers from synthetic recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbag_helpers import synth, write_bag  # noqa: E402

from kinect_nav.capture.files import FilesSource  # noqa: E402
from kinect_nav.config import load_config  # noqa: E402
from kinect_nav.errors import RecordingError, UsageError  # noqa: E402
from kinect_nav.recordings import BagOptions, detect_layout, open_recording  # noqa: E402
from kinect_nav.replay import replay  # noqa: E402


@pytest.fixture(scope="module")
def tum(tmp_path_factory):
    return synth(tmp_path_factory.mktemp("src") / "tum", "tum", frames=3)


@pytest.fixture(scope="module")
def fakenect(tmp_path_factory):
    return synth(tmp_path_factory.mktemp("src") / "fakenect", "fakenect", frames=2)


def _frames(rec):
    return [f for f in rec]


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap", "mcap-file"])
def test_bag_reads_like_its_source(tum, tmp_path, kind):
    bag = write_bag(tum, tmp_path / "bag", kind)
    assert detect_layout(bag) == "rosbag"
    src, rec = open_recording(tum), open_recording(bag)
    assert rec.layout == "rosbag" and len(rec) == len(src) == 3
    assert rec.topics.rgb == "/camera/color/image_raw"
    assert rec.topics.depth == "/camera/aligned_depth_to_color/image_raw" and rec.topics.registered
    assert rec.topics.info == "/camera/color/camera_info"
    assert rec.calibration.color == src.calibration.color      # from CameraInfo
    assert rec.calibration.mount == src.calibration.mount      # from calibration.yaml beside the bag
    assert rec.has_calibration_file
    for a, b in zip(_frames(src), _frames(rec)):
        assert b.ok, b.error
        assert b.index == a.index and b.timestamp == pytest.approx(a.timestamp, abs=1e-6)
        assert np.array_equal(a.color, b.color)
        assert np.abs(a.depth - b.depth).max() <= 0.0006  # 16UC1 millimetres vs TUM's 1/5000 m
    assert rec.problems == []


def test_colour_encodings(tum, tmp_path):
    src = _frames(open_recording(tum))
    for enc in ("bgr8", "png", "jpeg", "mono8"):
        bag = write_bag(tum, tmp_path / enc, "sqlite3", color=enc)
        got = _frames(open_recording(bag))
        for a, b in zip(src, got):
            assert b.ok, b.error
            diff = np.abs(a.color.astype(int) - b.color.astype(int))
            if enc in ("bgr8", "png"):
                assert diff.max() == 0
            elif enc == "jpeg":
                assert diff.mean() < 4.0
            else:  # grey in all three channels
                assert np.array_equal(b.color[..., 0], b.color[..., 2])


def test_32fc1_bag_replays_to_the_same_lines_as_tum(tum, tmp_path):
    bag = write_bag(tum, tmp_path / "bag", "mcap", depth_encoding="32FC1")
    cfg = load_config()
    replay(tum, cfg, tmp_path / "tum.jsonl", progress=False)
    replay(bag, cfg, tmp_path / "bag.jsonl", progress=False)

    def lines(p):
        out = []
        for line in p.read_text().splitlines():
            d = json.loads(line)
            d.pop("ms")
            out.append(d)
        return out

    a, b = lines(tmp_path / "tum.jsonl"), lines(tmp_path / "bag.jsonl")
    assert len(a) == 3 and a == b
    assert any(d["detected"] for d in a)  # the comparison covers real detections


def test_unregistered_depth_is_registered_through_tf_static(fakenect, tmp_path):
    bag = write_bag(fakenect, tmp_path / "bag", "ros1", depth_encoding="32FC1", registered=False)
    rec = open_recording(bag)
    assert not rec.topics.registered and rec.topics.depth_info == "/camera/depth/camera_info"
    src = open_recording(fakenect)
    e0, e1 = src.calibration.depth_to_color, rec.calibration.depth_to_color
    # the calibration's rotation is rounded to 6 digits; the quaternion holds the nearest true rotation
    assert np.allclose(e0.R, e1.R, atol=1e-5) and np.allclose(e0.t, e1.t, atol=1e-12)
    assert rec.calibration.depth == src.calibration.depth
    for a, b in zip(_frames(src), _frames(rec)):
        assert b.ok, b.error
        same = np.isclose(a.depth, b.depth, atol=1e-3)
        assert same.mean() > 0.999  # the same registration code on the same input


def test_unregistered_depth_without_tf_static_is_a_clear_error(fakenect, tmp_path):
    bag = write_bag(fakenect, tmp_path / "bag", "sqlite3", registered=False)
    # drop /tf_static: rewrite without it by filtering the topic out of a copy
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Writer

    out = tmp_path / "no_tf"
    with AnyReader([bag]) as r, Writer(out, version=9) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
                 for c in r.connections if c.topic != "/tf_static"}
        for c, t, raw in r.messages():
            if c.id in conns:
                w.write(conns[c.id], t, raw)
    with pytest.raises(RecordingError, match="camera_depth_optical_frame.*camera_color_optical_frame.*tf_static"):
        open_recording(out)


def test_corrupt_messages_are_reported_and_skipped(tum, tmp_path):
    bag = write_bag(tum, tmp_path / "bag", "sqlite3", corrupt={"color": {1}, "depth": {2}})
    rec = open_recording(bag)
    frames = _frames(rec)
    assert [f.index for f in frames] == [0, 1, 2]  # a corrupt colour message keeps its index
    assert frames[0].ok
    assert not frames[1].ok and "corrupt" in frames[1].error
    assert frames[2].ok and frames[2].depth is None  # its depth message was skipped
    reasons = " ".join(f"{what}: {why}" for what, why in rec.problems)
    assert "aligned_depth_to_color/image_raw[2]" in reasons and "/camera/color/image_raw[1]" in reasons


def test_no_depth_topic(tum, tmp_path):
    bag = write_bag(tum, tmp_path / "bag", "mcap", depth=False)
    with pytest.raises(RecordingError, match="no depth topic"):
        open_recording(bag)


def test_two_colour_topics_need_an_override(tum, tmp_path):
    bag = write_bag(tum, tmp_path / "bag", "sqlite3", second_color=True)
    with pytest.raises(UsageError, match=r"several colour topics \(/camera/color/image_raw, /camera/ir/image\).*"
                                         r"--rgb-topic"):
        open_recording(bag)
    rec = open_recording(bag, bag=BagOptions(rgb_topic="/camera/ir/image"))
    assert rec.topics.rgb == "/camera/ir/image" and len(rec) == 3
    with pytest.raises(UsageError, match="--rgb-topic /nope: not a colour topic"):
        open_recording(bag, bag=BagOptions(rgb_topic="/nope"))


def test_without_calibration_the_mount_is_the_configurations(tum, tmp_path, caplog):
    from kinect_nav.geometry import Mount

    bag = write_bag(tum, tmp_path / "bag", "sqlite3", calibration=False)
    rec = open_recording(bag, mount=Mount(0.9, 12.0, 0.0))
    assert not rec.has_calibration_file and rec.calibration.mount == Mount(0.9, 12.0, 0.0)
    assert "no calibration.yaml" in caplog.text
    cal = tmp_path / "cal.yaml"
    cal.write_text("color: {fx: 1.0}\nmount: {height_m: 0.7, tilt_down_deg: 3.0}\n")
    rec = open_recording(bag, bag=BagOptions(calibration=str(cal)))
    assert rec.calibration.mount == Mount(0.7, 3.0, 0.0)
    assert rec.calibration.color == open_recording(tum).calibration.color  # CameraInfo wins over color


def test_files_backend_plays_a_bag(tum, tmp_path):
    bag = write_bag(tum, tmp_path / "bag", "ros1")
    src = FilesSource(bag, realtime=False)
    src.open()
    got = []
    try:
        from kinect_nav.errors import EndOfStream

        while True:
            try:
                got.append(src.read(1.0))
            except EndOfStream:
                break
    finally:
        src.close()
    assert [f.index for f in got] == [0, 1, 2] and all(f.ok for f in got)


def test_replay_cli_errors_are_one_line(tum, tmp_path, capsys):
    from kinect_nav.cli import main

    bag = write_bag(tum, tmp_path / "bag", "sqlite3", second_color=True)
    cmd = ["replay", str(bag), "--jsonl", str(tmp_path / "o.jsonl")]
    assert main(cmd) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("kinect-nav: error: ") and "--rgb-topic" in err[-1]
    assert main(cmd + ["--rgb-topic", "/camera/color/image_raw"]) == 0
    assert len((tmp_path / "o.jsonl").read_text().splitlines()) == 3
    bag = write_bag(tum, tmp_path / "nodepth", "ros1", depth=False)
    assert main(["replay", str(bag), "--jsonl", str(tmp_path / "p.jsonl")]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith("no depth topic in this bag")
