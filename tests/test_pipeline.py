"""The shared per-frame API used by replay and the daemon."""

import json
import math

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.pipeline import Pipeline, Result
from kinect_nav.recordings import Frame, default_calibration

CAL = default_calibration("tum")
SPEC_KEYS = {"frame": int, "timestamp": float, "detected": bool, "confidence": float, "ms": float}


@pytest.fixture(scope="module")
def scene():
    return render(SimpleScene(heading_rad=0.08, offset_m=0.05))


def test_detects_and_serialises(scene):
    rgb, depth, _ = scene
    r = Pipeline(load_config(None), CAL).process(Frame(7, 12.5, rgb, depth))
    assert isinstance(r, Result) and r.error is None
    assert r.detected and r.left_seen and r.right_seen
    assert r.heading_rad == pytest.approx(0.08, abs=0.01) and r.offset_m == pytest.approx(0.05, abs=0.02)
    assert 0 < r.confidence <= 1 and r.ms > 0
    assert r.edges.shape == (480, 640) and r.edges.dtype == np.uint8
    j = r.to_json()
    for k, t in SPEC_KEYS.items():
        assert isinstance(j[k], t), k
    assert j["frame"] == 7 and j["timestamp"] == 12.5
    assert isinstance(j["heading_rad"], float) and isinstance(j["offset_m"], float)
    assert j["left_seen"] is True and "error" not in j
    json.dumps(j, allow_nan=False)
    assert set(r.stage_ms) >= {"canny", "growth", "steering"}


@pytest.mark.parametrize("frame", [
    Frame.bad(3, 1.0, "truncated PNG"),
    Frame(3, 1.0, np.zeros((480, 640, 3), np.uint8), None),
    Frame(3, 1.0, np.zeros((480, 640, 3), np.uint8), np.zeros((240, 320), np.float32)),
    Frame(3, 1.0, np.zeros((480, 640), np.uint8), np.zeros((480, 640), np.float32)),
    Frame(3, 1.0, np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32)),
    Frame(3, float("nan"), np.zeros((480, 640, 3), np.float64), np.zeros((480, 640), np.float32)),
])
def test_bad_frames_never_raise(frame):
    r = Pipeline(load_config(None), CAL).process(frame)
    assert not r.detected and r.confidence == 0.0 and r.error
    j = r.to_json()
    assert j["error"] and j["heading_rad"] is None and j["offset_m"] is None and j["frame"] == 3
    json.dumps(j, allow_nan=False)


def test_negative_frames(scene):
    p = Pipeline(load_config(None), CAL)
    rgb, depth, _ = render(SimpleScene(obstacle_y_m=1.15))          # a box filling the corridor
    assert not p.process(Frame(0, 0.0, rgb, depth)).detected
    wall = np.full((480, 640, 3), 120, np.uint8)
    assert not p.process(Frame(1, 0.03, wall, np.full((480, 640), 0.9, np.float32))).detected
    assert not p.process(Frame(2, 0.06, wall, np.zeros((480, 640), np.float32))).detected  # no depth at all


def test_debug_maps_and_reset(scene):
    rgb, depth, _ = scene
    p = Pipeline(load_config(None), CAL)
    r = p.process(Frame(0, 0.0, rgb, depth), debug=True)
    assert {"candidates", "dominant_map", "canny", "estimate"} <= set(r.debug)
    assert p.process(Frame(1, 0.03, rgb, depth)).debug is None
    p.reset()
    assert p.steering.track is None


def test_same_frames_same_results(scene):
    rgb, depth, _ = scene
    a = Pipeline(load_config(None), CAL).process(Frame(0, 0.0, rgb, depth))
    b = Pipeline(load_config(None), CAL).process(Frame(0, 0.0, rgb, depth))
    assert a.heading_rad == b.heading_rad and a.offset_m == b.offset_m and np.array_equal(a.edges, b.edges)


@pytest.mark.realdata
def test_real_kinect_frames_do_not_break_the_pipeline(real_data):
    """The real TUM and NYU frames (an office and a room, no corridor): valid output, no corridor invented."""
    import cv2

    from kinect_nav.geometry import raw_to_metres, register_depth
    from kinect_nav.recordings import load_calibration
    from kinect_nav.recordings.pnm import read_pgm16_le, read_ppm

    color = cv2.cvtColor(cv2.imread(str(real_data / "TUM_color.png")), cv2.COLOR_BGR2RGB)
    depth = cv2.imread(str(real_data / "TUM_depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 5000.0
    frames = [(default_calibration("tum"), color, depth)]
    cal = load_calibration(real_data / "NYU_calibration.yaml", default_calibration("fakenect"))
    rgb = read_ppm(real_data / "NYU_color.ppm")
    d = register_depth(raw_to_metres(read_pgm16_le(real_data / "NYU_depth.pgm")), cal.depth, cal.color,
                       cal.depth_to_color)
    frames.append((cal, rgb, d))
    for calib, c, dep in frames:
        r = Pipeline(load_config(None), calib).process(Frame(0, 0.0, c, dep), debug=True)
        assert r.error is None
        assert r.edges.shape == c.shape[:2] and set(np.unique(r.edges)) <= {0, 1, 2}
        assert 0.0 <= r.confidence <= 1.0
        json.dumps(r.to_json(), allow_nan=False)


@pytest.mark.parametrize("obstacle_y,detected", [(1.5, False), (2.0, False), (6.0, True), (None, True)])
def test_an_obstacle_filling_the_corridor_within_the_lookahead_is_no_corridor(obstacle_y, detected):
    # the edges end where the box hides the floor, so the area between them never reaches it:
    # the look-ahead cross-sections do
    rgb, depth, _ = render(SimpleScene(obstacle_y_m=obstacle_y, heading_rad=0.05))
    j = Pipeline(load_config(None), CAL).process(Frame(0, 0.0, rgb, depth)).to_json()
    assert j["detected"] is detected
    if not detected:
        assert j["reason"] == "obstacle ahead"
        assert obstacle_y <= j["obstacle_m"] <= obstacle_y + 0.5
    else:
        assert "obstacle_m" not in j


def test_obstacle_lookahead_can_be_switched_off():
    rgb, depth, _ = render(SimpleScene(obstacle_y_m=2.0, heading_rad=0.05))
    j = Pipeline(load_config(None, ["detect.obstacle_lookahead_m=0"]), CAL).process(Frame(0, 0.0, rgb, depth)).to_json()
    assert j["detected"] and "obstacle_m" not in j


def test_warm_up_changes_no_result_and_forgets_its_frame():
    """The daemon warms the detector up on an analytic frame when the camera comes up: what real
    frames give afterwards is what they give without it, and the track starts on the first real frame."""
    cfg = load_config(None)
    frames = [Frame(i, i / 30.0, *render(SimpleScene(heading_rad=h, offset_m=o, shadow=sh, seed=i))[:2])
              for i, (h, o, sh) in enumerate([(0.1, -0.1, False), (0.12, -0.08, True), (-0.05, 0.1, False)])]
    cold = Pipeline(cfg, CAL)
    want = [cold.process(f).to_json() for f in frames]
    warm = Pipeline(cfg, CAL)
    took = warm.warm_up()
    assert took > 0 and warm.steering.track is None
    got = [warm.process(f).to_json() for f in frames]
    for g, w in zip(got, want):
        g.pop("ms"), w.pop("ms")
        assert g == w


def test_warm_up_runs_the_proposal_sources_tried_only_without_a_clear_corridor():
    """The floor segments and the floor-material boundaries are proposed only where the cheap
    proposals leave the corridor unclear; their first calls cost a first real frame 11 ms, so the
    warm-up's open floor (no path on it) runs them too."""
    from kinect_nav.detect.stages.verify import Verify

    pipe = Pipeline(load_config(None), CAL)
    verify = next(s for s in pipe.detector.stages if isinstance(s, Verify))
    called = []
    for name in ("_segments", "_materials"):
        def spy(*a, _f=getattr(verify, name), _n=name, **k):
            called.append(_n)
            return _f(*a, **k)
        setattr(verify, name, spy)
    pipe.warm_up()
    assert "_segments" in called and "_materials" in called


def test_a_frame_whose_other_edge_no_source_proposes_is_found_at_the_remembered_width(tmp_path):
    """A randomised plain row (seed 5, #14, four frames): its last frame's right edge is proposed by
    no source, and no pair verifies.  The steering remembers the corridor's width from the frames
    before it, and the floor line parallel to the clear edge at that width is the other edge:
    steered within the wrong-steer bounds.  With the search off, the frame is not detected."""
    from kinect_nav.recordings import open_recording
    from kinect_nav.synth.randomized import random_scenario
    from kinect_nav.synth.suite import generate_scenario
    sc = random_scenario(5, 14)
    out = tmp_path / sc.name
    generate_scenario(out, sc, 4, 5, sc.suite_layout)
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    got = {}
    for name, sets in (("on", []), ("off", ["detect.width_search_m=0"]),
                       ("no memory", ["steering.width_jump_m=0"])):
        rec = open_recording(out)
        pipe = Pipeline(load_config(None, sets), rec.calibration)
        got[name] = [pipe.process(f) for f in rec]
    before, last = got["on"][:3], got["on"][3]
    assert [r.confidence for r in before] == [r.confidence for r in got["off"][:3]]   # no memory used there
    assert not got["off"][3].detected
    assert not got["no memory"][3].detected     # the width track off: nothing remembered to search at
    assert last.detected and last.confidence >= 0.5
    assert abs(last.heading_rad - truth[3]["heading_rad"]) < math.radians(5)
    assert abs(last.offset_m - truth[3]["offset_m"]) < 0.10
