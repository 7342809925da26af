"""Steering estimate: signs, confidence, temporal filter."""

import math

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.detect import Detector
from kinect_nav.detect.bridge import ImageLine
from kinect_nav.detect.detector import Detection, EdgeSide
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.geometry import Mount, world_to_pixel
from kinect_nav.recordings import default_calibration
from kinect_nav.steering import Steering, floor_line

CAL = default_calibration("tum")


def _line_through(x0, slope, y0=1.3, y1=4.0, mount=Mount(), n=200):
    """The image line of the floor line X = x0 + slope * Y between Y = y0 and y1."""
    ys = np.array([y0, y1])
    pts = np.stack([x0 + slope * ys, ys, np.full(2, -mount.height_m)], axis=1)
    u, v, _ = world_to_pixel(pts, CAL.color, mount)
    a = (u[1] - u[0]) / (v[1] - v[0])
    b = u[0] - a * v[0]
    return ImageLine(a, b, n, n, int(np.ceil(v[1])), int(np.floor(v[0])), 0.5)


def _det(left, right, blocked=0.0):
    e = np.zeros((480, 640), np.uint8)
    empty = np.zeros(0, np.intp)
    return Detection(e, EdgeSide(empty, empty, left, 50), EdgeSide(empty, empty, right, 50), 239.5, 5000,
                     blocked=blocked)


@pytest.mark.parametrize("heading,offset", [(0.0, 0.0), (0.15, 0.0), (-0.15, 0.0), (0.0, 0.2), (0.1, -0.15)])
def test_signs_from_known_floor_lines(heading, offset):
    # corridor centre X = offset + tan(heading) Y, width 0.9 (X is LEFT)
    t = math.tan(heading)
    w = 0.45 / math.cos(heading)
    st = Steering(load_config(None).steering, CAL)
    est = st.update(_det(_line_through(offset + w, t), _line_through(offset - w, t)))
    assert est.detected
    assert est.heading_rad == pytest.approx(heading, abs=2e-3)
    assert est.offset_m == pytest.approx(offset, abs=3e-3)
    assert est.width_m == pytest.approx(0.9, abs=0.01)


@pytest.mark.parametrize("heading,offset", [(0.1, 0.1), (-0.12, -0.08)])
def test_signs_end_to_end_on_a_rendered_scene(heading, offset):
    cfg = load_config(None)
    rgb, depth, _ = render(SimpleScene(heading_rad=heading, offset_m=offset))
    det = Detector(cfg.detect, CAL).detect(rgb, depth)
    est = Steering(cfg.steering, CAL).update(det)
    assert est.detected
    assert math.copysign(1, est.heading_rad) == math.copysign(1, heading)
    assert math.copysign(1, est.offset_m) == math.copysign(1, offset)
    assert est.heading_rad == pytest.approx(heading, abs=math.radians(0.5))
    assert est.offset_m == pytest.approx(offset, abs=0.02)


def test_confidence_falls_with_short_disagreeing_or_implausible_edges():
    cfg = load_config(None).steering
    good = Steering(cfg, CAL).update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)))
    short = Steering(cfg, CAL).update(_det(_line_through(0.45, 0, 1.3, 1.55), _line_through(-0.45, 0, 1.3, 1.55)))
    disagree = Steering(cfg, CAL).update(_det(_line_through(0.45, 0.1), _line_through(-0.45, -0.03)))
    narrow = Steering(cfg, CAL).update(_det(_line_through(0.17, 0), _line_through(-0.17, 0)))
    wide = Steering(cfg, CAL).update(_det(_line_through(1.2, 0), _line_through(-1.2, 0)))
    assert good.detected and good.confidence > 0.8
    for e in (short, disagree):
        assert e.confidence < good.confidence
    assert not narrow.detected and not wide.detected
    assert not Steering(cfg, CAL).update(_det(_line_through(-0.45, 0), _line_through(0.45, 0))).detected  # crossed
    blocked = Steering(cfg, CAL).update(_det(_line_through(0.45, 0), _line_through(-0.45, 0), blocked=0.5))
    assert not blocked.detected and blocked.reason == "corridor blocked"


def test_no_edges_is_not_detected_and_nothing_is_invented():
    st = Steering(load_config(None).steering, CAL)
    est = st.update(_det(None, None))
    assert not est.detected and est.heading_rad is None and est.offset_m is None and est.confidence == 0


def test_filter_gates_an_outlier_and_restarts_on_a_real_change():
    cfg = load_config(None).steering
    st = Steering(cfg, CAL)
    for i in range(5):
        st.update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)), timestamp=i / 30)
    jump = st.update(_det(_line_through(0.85, 0), _line_through(-0.05, 0)), timestamp=5 / 30)  # offset +0.4
    assert jump.outlier and jump.confidence < 0.6
    assert st._x[1] == pytest.approx(0.0, abs=0.01)          # the track did not follow the outlier
    for i in range(6, 6 + cfg.outlier_reset_frames):
        e = st.update(_det(_line_through(0.85, 0), _line_through(-0.05, 0)), timestamp=i / 30)
    assert not e.outlier and e.offset_m == pytest.approx(0.4, abs=0.01)


def test_filter_smooths_noise():
    cfg = load_config(None).steering
    rng = np.random.default_rng(0)
    st = Steering(cfg, CAL)
    raw, out = [], []
    for i in range(40):
        o = rng.normal(0, 0.02)
        e = st.update(_det(_line_through(0.45 + o, 0), _line_through(-0.45 + o, 0)), timestamp=i / 30)
        raw.append(o)
        out.append(e.offset_m)
    assert np.std(out[5:]) < np.std(raw[5:])


def test_bounded_hold_from_one_edge():
    cfg = load_config(None).steering
    st = Steering(cfg, CAL)
    for i in range(5):
        st.update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)), timestamp=i / 30)
    held = [st.update(_det(_line_through(0.45, 0), None), timestamp=(5 + k) / 30) for k in range(cfg.hold_frames + 3)]
    assert held[0].detected and held[0].held and held[0].offset_m == pytest.approx(0.0, abs=0.02)
    assert held[0].confidence < 0.6
    assert all(h.detected for h in held[: cfg.hold_frames])
    assert not held[-1].detected                              # bounded
    st.reset()
    assert not st.update(_det(_line_through(0.45, 0), None)).detected   # no track: no hold


def test_floor_line_rejects_lines_above_the_horizon():
    line = ImageLine(0.0, 320.0, 50, 50, 100, 200, 0.5)        # entirely above the horizon (row 239.5)
    assert floor_line(line, CAL, 480, 239.5) is None
    assert floor_line(None, CAL, 480, 239.5) is None


def test_hold_on_the_tracked_edge_when_the_pair_is_implausible():
    cfg = load_config(None).steering
    st = Steering(cfg, CAL)
    for i in range(5):
        st.update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)), timestamp=i / 30)
    # the right "edge" jumps out to a bench's back wall: the pair is 1.9 m wide
    est = st.update(_det(_line_through(0.45, 0), _line_through(-1.45, 0)), timestamp=5 / 30)
    assert est.detected and est.held
    assert est.offset_m == pytest.approx(0.0, abs=0.02)
    assert est.confidence <= 0.5
    # both edges far from the track: nothing to hold on
    st2 = Steering(cfg, CAL)
    for i in range(5):
        st2.update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)), timestamp=i / 30)
    assert not st2.update(_det(_line_through(1.45, 0), _line_through(-1.45, 0)), timestamp=5 / 30).detected
    # no track: an implausible pair is not detected
    st3 = Steering(cfg, CAL)
    assert not st3.update(_det(_line_through(0.45, 0), _line_through(-1.45, 0))).detected


def test_no_hold_over_an_obstacle_ahead():
    """A track, then a frame whose pair is implausible AND with an obstacle filling the corridor:
    the hold (which would keep the robot driving) must not be used."""
    cfg = load_config(None).steering
    st = Steering(cfg, CAL)
    for k in range(5):
        assert st.update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)), timestamp=k / 30).detected
    bad_pair = _det(_line_through(0.45, 0), _line_through(-1.6, 0))   # a wall far right: too wide
    held = Steering(cfg, CAL)
    for k in range(5):
        held.update(_det(_line_through(0.45, 0), _line_through(-0.45, 0)), timestamp=k / 30)
    assert held.update(bad_pair, timestamp=5 / 30).held                 # without an obstacle: held
    bad_pair.obstacle_m = 2.0
    est = st.update(bad_pair, timestamp=5 / 30)
    assert not est.detected and est.reason == "obstacle ahead" and not est.held
    one = _det(_line_through(0.45, 0), _line_through(-0.45, 0))
    one.obstacle_m = 1.8
    est = st.update(one, timestamp=6 / 30)
    assert not est.detected and est.reason == "obstacle ahead"
