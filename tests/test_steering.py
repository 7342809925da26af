"""Steering estimate: signs, confidence, temporal filter."""

import dataclasses
import math

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.detect import Detector
from kinect_nav.detect.bridge import ImageLine
from kinect_nav.detect.sources import WIDTH_SEARCH_TERM
from kinect_nav.detect.detector import Detection, EdgeSide
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.geometry import Mount, world_to_pixel
from kinect_nav.recordings import default_calibration
from kinect_nav.side import Side
from kinect_nav.steering import AlphaBetaFilter, FloorLine, HoldPolicy, OutlierGate, Reason, Steering, floor_line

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
    assert st.track[1] == pytest.approx(0.0, abs=0.01)        # the track did not follow the outlier
    for i in range(6, 6 + cfg.outlier_reset_frames):
        e = st.update(_det(_line_through(0.85, 0), _line_through(-0.05, 0)), timestamp=i / 30)
    assert not e.outlier and e.offset_m == pytest.approx(0.4, abs=0.01)


def test_an_unconfirmed_track_says_nothing_against_the_next_frame():
    """Frames that are each their own view (separate poses): a frame far from a track that no second
    frame confirmed is its own estimate, at its own confidence; once the track is confirmed, the same
    jump is an outlier at half confidence."""
    cfg = load_config(None).steering
    a = (_line_through(0.45, 0), _line_through(-0.45, 0))
    half = 0.45 * math.sqrt(1.0 + 0.2 ** 2)                         # the same 0.9 m corridor, turned
    b = (_line_through(0.4 + half, 0.2), _line_through(0.4 - half, 0.2))   # 0.4 m left and turned 11 deg
    alone = Steering(cfg, CAL).update(_det(*b))
    st = Steering(cfg, CAL)
    st.update(_det(*a), timestamp=0.0)
    e = st.update(_det(*b), timestamp=1 / 30)
    assert e.detected and not e.outlier and e.confidence == pytest.approx(alone.confidence)
    assert e.offset_m == pytest.approx(alone.offset_m) and e.heading_rad == pytest.approx(alone.heading_rad)
    st = Steering(cfg, CAL)
    for i in range(cfg.track_support_frames + 1):
        st.update(_det(*a), timestamp=i / 30)
    e = st.update(_det(*b), timestamp=(cfg.track_support_frames + 1) / 30)
    assert e.outlier and e.confidence == pytest.approx(0.5 * alone.confidence)


def test_the_gates_widen_with_the_time_since_the_last_frame():
    cfg = load_config(None, ["steering.gate_offset_m=0.25", "steering.gate_offset_rate_m_s=0.3"]).steering
    a = (_line_through(0.45, 0), _line_through(-0.45, 0))
    b = (_line_through(0.75, 0), _line_through(-0.15, 0))           # 0.3 m left: beyond 0.25 m
    for gap, outlier in ((1 / 30, True), (0.5, False)):             # 0.26 m after 1/30 s, 0.40 m after 0.5 s
        st = Steering(cfg, CAL)
        for i in range(cfg.track_support_frames + 1):
            st.update(_det(*a), timestamp=i / 30)
        e = st.update(_det(*b), timestamp=cfg.track_support_frames / 30 + gap)
        assert e.outlier is outlier, gap


def test_a_change_beyond_what_the_view_moves_is_followed_not_smoothed():
    """Within the outlier gates but beyond the continuity limits (what the same view moves between
    two frames): the frame's own measurement, marked down by its jump, and a new track from it. With
    the limits as wide as the gates, the same frame is smoothed into the old track (it lags)."""
    a = (_line_through(0.45, 0), _line_through(-0.45, 0))
    b = (_line_through(0.60, 0), _line_through(-0.30, 0))           # 0.15 m left: beyond 0.10 m
    alone = Steering(load_config(None).steering, CAL).update(_det(*b))
    out = {}
    for limit in (0.10, 0.25):
        cfg = load_config(None, [f"steering.continuity_offset_m={limit}"]).steering
        st = Steering(cfg, CAL)
        for i in range(5):
            st.update(_det(*a), timestamp=i / 30)
        e = st.update(_det(*b), timestamp=5 / 30)
        assert e.detected and not e.outlier and e.confidence < alone.confidence
        out[limit] = (e, st.track[1])
    followed, smoothed = out[0.10][0], out[0.25][0]
    assert followed.offset_m == pytest.approx(alone.offset_m) and out[0.10][1] == pytest.approx(alone.offset_m)
    assert smoothed.offset_m < alone.offset_m - 0.03                # 70 % of the way (filter_alpha 0.7)
    # the next frame of the new view agrees with the new track
    cfg = load_config(None).steering
    st = Steering(cfg, CAL)
    for i in range(5):
        st.update(_det(*a), timestamp=i / 30)
    st.update(_det(*b), timestamp=5 / 30)
    e = st.update(_det(*b), timestamp=6 / 30)
    assert e.confidence == pytest.approx(alone.confidence) and e.offset_m == pytest.approx(alone.offset_m, abs=1e-6)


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
    # the hold itself, below the default threshold (a held estimate is at reduced confidence)
    cfg = load_config(None, ["steering.min_confidence=0.15"]).steering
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


def test_the_verification_score_scales_the_confidence():
    cfg = load_config(None).steering
    pair = (_line_through(0.45, 0), _line_through(-0.45, 0))
    full = Steering(cfg, CAL).measure(_det(*pair))
    half = _det(*pair)
    half.score = 0.5
    est = Steering(cfg, CAL).measure(half)
    assert est.detected and est.confidence == pytest.approx(0.5 * full.confidence)
    low = _det(*pair)
    low.score = 0.1                                           # below steering.min_confidence (0.15)
    e = Steering(cfg, CAL).update(low)
    assert not e.detected and e.reason == Reason.LOW_CONFIDENCE and e.extras()["reason"] == "low confidence"


def test_reasons_keep_their_replay_strings():
    st = Steering(load_config(None).steering, CAL)
    assert st.update(_det(None, None)).extras()["reason"] == "no edges"
    assert st.update(_det(_line_through(0.45, 0), None)).reason is Reason.NO_RIGHT_EDGE
    assert st.update(_det(None, _line_through(-0.45, 0))).extras()["reason"] == "no left edge"
    assert Reason.OBSTACLE_AHEAD.ends_corridor and Reason.CORRIDOR_BLOCKED.ends_corridor
    assert Reason.IMPLAUSIBLE_WIDTH.pair_failure and not Reason.NO_EDGES.pair_failure
    assert Reason.missing(Side.LEFT) == "no left edge" and str(Reason.EDGES_CROSS) == "edges cross"


def test_calibration_scaled_to_the_frame_size():
    assert CAL.scaled_to(640, 480) is CAL
    half = CAL.scaled_to(320, 240)
    assert (half.color.width, half.color.height) == (320, 240)
    assert half.color.fx == pytest.approx(CAL.color.fx / 2) and half.mount == CAL.mount
    raw = default_calibration("fakenect").scaled_to(320, 240)
    assert raw.depth == default_calibration("fakenect").depth              # the IR camera is not rescaled
    # steering on a half-size edge map gives the same corridor as on the full-size one
    e = np.zeros((240, 320), np.uint8)
    empty = np.zeros(0, np.intp)
    full_l, full_r = _line_through(0.45, 0.05), _line_through(-0.45, 0.05)

    def halve(line):
        return ImageLine(line.a, line.b / 2, line.n, line.n_inliers, line.row_min // 2, line.row_max // 2, 0.5)

    small = Detection(e, EdgeSide(empty, empty, halve(full_l), 50), EdgeSide(empty, empty, halve(full_r), 50),
                      119.75, 5000, blocked=0.0)
    big = Steering(load_config(None).steering, CAL).measure(_det(full_l, full_r))
    est = Steering(load_config(None).steering, CAL).measure(small)
    assert est.detected and est.heading_rad == pytest.approx(big.heading_rad, abs=0.01)
    assert est.offset_m == pytest.approx(big.offset_m, abs=0.01)


def test_alpha_beta_filter_gate_and_hold_policy():
    f = AlphaBetaFilter(0.5, 0.1)
    assert not f.started and f.dt(1.0) == pytest.approx(1 / 30)
    f.start(np.array([0.0, 0.0]), 1.0)
    assert f.dt(1.1) == pytest.approx(0.1) and f.dt(5.0) == 1.0            # clipped to 1 s
    xp = f.predict(0.1)
    f.correct(xp, np.array([0.1, 0.2]) - xp, 0.1, 1.1)
    assert f.x == pytest.approx([0.05, 0.1]) and f.v == pytest.approx([0.1, 0.2])
    f.correct(f.predict(0.1), np.array([100.0, 100.0]), 0.1, 1.2)
    assert f.v == pytest.approx([1.0, 0.5])                                  # bounded rates
    g = OutlierGate(10.0, 0.25, reset_frames=2, support_frames=2, rates=(math.radians(10.0), 0.5))
    assert g.jump(np.array([math.radians(5.0), 0.5])) == pytest.approx(2.0)
    assert g.jump(np.array([math.radians(5.0), 0.5]), 0.5) == pytest.approx(1.0)   # 15 deg, 0.5 m after 0.5 s
    assert g.supported == 0.0
    g.agreed()
    assert g.supported == 0.5 and not g.outlier()
    g.agreed()
    assert g.supported == 1.0 and g.outliers == 0
    g.clear()
    assert g.supported == 0.0
    assert g.within(np.array([0.1, 0.2])) and not g.within(np.array([0.0, 0.3]))
    assert not g.outlier() and g.outlier()                                   # the second restarts
    g.clear()
    assert not g.outlier()
    h = HoldPolicy(hold_frames=2, min_edge_length_m=1.0)
    assert h.expired                                                         # no good frame yet
    h.good()
    h.note_width(1.0)
    h.note_width(0.0)                                                        # ignored
    h.note_width(2.0)
    assert h.width == pytest.approx(1.3)
    line = FloorLine(0.65, 0.0, 1.0, 3.0, 0.5)                               # a left edge 0.65 m left
    assert h.centre_from(Side.LEFT, line) == pytest.approx([0.0, 0.0])
    assert h.centre_from(Side.RIGHT, line) == pytest.approx([0.0, 1.3])
    h.miss()
    assert h.confidence(line) == pytest.approx(0.5) and not h.expired
    h.miss()
    assert h.confidence(line) == pytest.approx(0.375)
    h.miss()
    assert h.expired


def test_a_frame_of_another_corridor_width_has_an_edge_on_another_line():
    """The corridor keeps its width between frames, whatever the pose: a frame whose right edge is
    on a line 0.25 m inside it (a seam, a hose) steers 12 cm off, and after frames of 0.9 m it is
    not steered by; the same frame alone, or a frame of the same width from another pose, is."""
    cfg = load_config(None).steering
    a = (_line_through(0.45, 0), _line_through(-0.45, 0))
    seam = (_line_through(0.45, 0), _line_through(-0.20, 0))          # width 0.65 m
    half = 0.45 * math.sqrt(1.0 + 0.1 ** 2)
    turned = (_line_through(0.2 + half, 0.1), _line_through(0.2 - half, 0.1))
    seam_det = dataclasses.replace(_det(*seam), score=0.9)              # verified, not perfectly
    alone = Steering(cfg, CAL).update(seam_det)
    assert alone.detected and alone.confidence == pytest.approx(0.9)
    st = Steering(cfg, CAL)
    st.update(_det(*a), timestamp=0.0)
    e = st.update(seam_det, timestamp=1 / 30)
    assert not e.detected and e.reason is Reason.LOW_CONFIDENCE
    assert e.confidence == pytest.approx(0.5 * alone.confidence)
    st = Steering(cfg, CAL)
    st.update(_det(*a), timestamp=0.0)
    e = st.update(_det(*turned), timestamp=1 / 30)
    assert e.detected and e.confidence == pytest.approx(Steering(cfg, CAL).update(_det(*turned)).confidence)
    # off: the seam frame is steered by
    off = load_config(None, ["steering.width_jump_m=0"]).steering
    st = Steering(off, CAL)
    st.update(_det(*a), timestamp=0.0)
    assert st.update(seam_det, timestamp=1 / 30).detected


def test_a_much_stronger_frame_is_not_judged_by_a_weaker_frames_width():
    """The width memory is one measurement and the frame another: where they disagree, the stronger
    decides.  After a frame steered by at 0.67 measuring 0.65 m (one edge on a line inside the
    corridor), a frame at 0.97 of 0.9 m is steered by at its own confidence; one at 0.8 is still
    halved, and the memory moves toward the strong frame's width."""
    cfg = load_config(None).steering
    seam = (_line_through(0.45, 0), _line_through(-0.20, 0))          # width 0.65 m
    true = (_line_through(0.45, 0), _line_through(-0.45, 0))          # width 0.9 m
    for score, halved in ((0.97, False), (0.8, True)):
        st = Steering(cfg, CAL)
        first = st.update(dataclasses.replace(_det(*seam), score=0.67), timestamp=0.0)
        assert first.detected and st.widths.width == pytest.approx(0.65, abs=0.01)
        alone = Steering(cfg, CAL).update(dataclasses.replace(_det(*true), score=score)).confidence
        e = st.update(dataclasses.replace(_det(*true), score=score), timestamp=1 / 30)
        if halved:
            assert e.confidence == pytest.approx(0.5 * alone) and not e.detected
        else:
            assert e.detected and e.confidence == pytest.approx(alone)
            assert st.widths.width > 0.65 + 0.05


def test_a_corridor_that_really_changes_width_is_followed():
    """Frames held back only by their width, agreeing with each other, replace the remembered width
    after outlier_reset_frames of them (a wider bay): the robot is not held stopped for ever."""
    cfg = load_config(None).steering
    a = (_line_through(0.45, 0), _line_through(-0.45, 0))
    wide = (_line_through(0.65, 0), _line_through(-0.65, 0))          # 1.3 m, same centre line
    st = Steering(cfg, CAL)
    for i in range(3):
        assert st.update(_det(*a), timestamp=i / 30).detected
    wide_det = dataclasses.replace(_det(*wide), score=0.9)
    got = [st.update(wide_det, timestamp=(3 + i) / 30).detected for i in range(cfg.outlier_reset_frames + 2)]
    assert got == [False] * cfg.outlier_reset_frames + [True, True]
    assert st.widths.width == pytest.approx(1.3, abs=0.02)


def test_width_track_memory():
    from kinect_nav.steering import WidthTrack

    w = WidthTrack(0.2, reset_frames=3)
    assert w.factor(0.9) == 1.0                                       # nothing remembered
    w.steered(0.9)
    assert w.factor(0.9) == 1.0 and w.factor(0.94) == 1.0             # within the measurement's noise
    assert w.factor(1.0) == pytest.approx(1.0 - 0.5 / 9) and w.factor(0.8) == pytest.approx(1.0 - 0.5 / 9)
    assert w.factor(1.2) == 0.5 and w.factor(0.6) == 0.5
    w.steered(1.0)
    assert w.width == pytest.approx(0.93)                             # 0.7 old, 0.3 new
    w.held_back(1.4)
    w.held_back(1.8)                                                  # disagree with each other
    w.held_back(1.45)
    assert w.width == pytest.approx(0.93)
    w.held_back(1.5)
    w.held_back(1.55)
    assert w.width == pytest.approx(1.5)                              # 1.45, 1.5, 1.55 agree
    w.steered(1.5)
    w.reset()
    assert w.width is None and w.factor(3.0) == 1.0
    assert WidthTrack(0.0).factor(5.0) == 1.0                         # off


def test_a_weak_frame_that_agrees_with_a_confirmed_track_is_held_up_by_it():
    """A frame below the threshold whose estimate agrees with a confirmed track keeps
    track_carry of the previous frame's confidence: a run of weak frames of the same view is
    bridged for a few frames (the carry decays), not for ever; a weak frame that disagrees (an
    outlier), a weak frame with no track, and a weak frame with the carry off are not held up."""
    cfg = load_config(None, ["steering.width_jump_m=0"]).steering    # the carry alone (no width check)
    a = (_line_through(0.45, 0), _line_through(-0.45, 0))
    strong, weak = _det(*a), dataclasses.replace(_det(*a), score=0.3)
    alone = Steering(cfg, CAL).update(weak)
    assert not alone.detected and alone.confidence == pytest.approx(0.3)     # no track: its own
    st = Steering(cfg, CAL)
    for i in range(3):
        assert st.update(strong, timestamp=i / 30).confidence == pytest.approx(1.0)
    got = [st.update(weak, timestamp=(3 + i) / 30) for i in range(5)]
    confs = [e.confidence for e in got]
    assert confs == pytest.approx([0.8, 0.64, 0.512, 0.41, 0.328], abs=1e-3)  # 0.8 of the last each
    assert [e.detected for e in got] == [True, True, True, False, False]     # bounded: 0.41 < 0.5
    assert all(e.offset_m is None for e in got[3:])
    # the frame that disagrees with the track is not held up (an outlier at half its confidence)
    st = Steering(cfg, CAL)
    for i in range(3):
        st.update(strong, timestamp=i / 30)
    off = dataclasses.replace(_det(_line_through(0.85, 0), _line_through(-0.05, 0)), score=0.3)
    e = st.update(off, timestamp=3 / 30)
    assert e.outlier and not e.detected and e.confidence == pytest.approx(0.15)
    # the carry off
    st = Steering(load_config(None, ["steering.track_carry=0", "steering.width_jump_m=0"]).steering, CAL)
    for i in range(3):
        st.update(strong, timestamp=i / 30)
    assert st.update(weak, timestamp=3 / 30).confidence == pytest.approx(0.3)


def test_a_weak_frame_of_the_remembered_width_is_held_up_on_separate_poses_too():
    """Separate poses of one row restart the track every frame (no carry), but share its width: a
    weak frame whose width is the remembered one within the noise keeps track_carry of the last
    steered frame's confidence; one of another width, or with the check off, keeps its own."""
    cfg = load_config(None).steering
    half = lambda slope: 0.45 * math.sqrt(1.0 + slope ** 2)        # noqa: E731  (a 0.9 m corridor)
    poses = [(0.0, 0.0), (0.25, 0.15), (-0.2, -0.12)]               # offset, slope: each its own view
    frames = [(_line_through(o + half(k), k), _line_through(o - half(k), k)) for o, k in poses]
    weak_same = dataclasses.replace(_det(*frames[2]), score=0.3)
    narrow = (_line_through(-0.2 + 0.3, -0.12), _line_through(-0.2 - 0.3, -0.12))   # 0.6 m
    weak_other = dataclasses.replace(_det(*narrow), score=0.3)
    for weak, expected in ((weak_same, 0.8 * 0.9), (weak_other, None)):
        st = Steering(cfg, CAL)
        for i, f in enumerate(frames[:2]):
            st.update(dataclasses.replace(_det(*f), score=0.9), timestamp=i / 30)
        e = st.update(weak, timestamp=2 / 30)
        own = Steering(cfg, CAL).update(weak).confidence
        if expected is None:
            assert e.confidence <= own + 1e-9 and not e.detected
        else:
            assert e.detected and e.confidence == pytest.approx(expected, abs=0.02) and own < 0.5
    st = Steering(load_config(None, ["steering.width_jump_m=0"]).steering, CAL)
    for i, f in enumerate(frames[:2]):
        st.update(dataclasses.replace(_det(*f), score=0.9), timestamp=i / 30)
    assert not st.update(weak_same, timestamp=2 / 30).detected


def test_the_detector_searches_at_a_width_only_two_frames_in_a_row_measured():
    """The remembered width goes to the detector's search for a missing edge only once two frames
    steered by in a row measured it (within the noise) from edges found in the image. A frame
    whose edge the search found confirms nothing: its width is the memory's own. One wrong frame
    (an edge on a shadow's line) would otherwise have the search find its wrong edge again."""
    from kinect_nav.steering import WidthTrack

    w = WidthTrack(0.2)
    w.steered(0.85, 0.9)
    assert w.width == pytest.approx(0.85) and not w.confirmed
    w.steered(0.86, 0.9, measured=False)                  # found at the width: no second measurement
    w.steered(0.86, 0.9, measured=False)
    assert not w.confirmed
    w.steered(1.02, 0.9)                                  # another width measured: one measurement again
    assert not w.confirmed
    w.steered(w.width + 0.03, 0.9)
    assert w.confirmed
    w.reset()
    assert not w.confirmed and w.width is None

    cfg = load_config(None).steering
    pair = (_line_through(0.45, 0), _line_through(-0.45, 0))
    st = Steering(cfg, CAL)
    assert st.update(_det(*pair), timestamp=0.0).detected
    assert st.widths.width == pytest.approx(0.9, abs=0.01) and st.remembered_width is None
    found = dataclasses.replace(_det(*pair), pair_terms={"uniform": 1.0, WIDTH_SEARCH_TERM: True})
    assert st.update(found, timestamp=1 / 30).detected and st.remembered_width is None
    assert st.update(_det(*pair), timestamp=2 / 30).detected
    assert st.remembered_width == pytest.approx(0.9, abs=0.01)


def test_a_weak_frame_is_held_up_only_by_a_width_two_frames_measured():
    """A weak frame of the remembered width keeps track_carry of the last steered frame's confidence
    only once two frames steered by in a row measured that width: after one frame, which may have
    been wrong, a weak frame that agrees with it is judged on its own confidence."""
    cfg = load_config(None).steering
    half = lambda slope: 0.45 * math.sqrt(1.0 + slope ** 2)        # noqa: E731  (a 0.9 m corridor)
    poses = [(0.0, 0.0), (0.25, 0.15), (-0.2, -0.12)]               # separate poses of one row
    frames = [(_line_through(o + half(k), k), _line_through(o - half(k), k)) for o, k in poses]
    weak = dataclasses.replace(_det(*frames[2]), score=0.3)
    own = Steering(cfg, CAL).update(weak).confidence
    for steered, held_up in ((1, False), (2, True)):
        st = Steering(cfg, CAL)
        for i, f in enumerate(frames[:steered]):
            assert st.update(dataclasses.replace(_det(*f), score=0.9), timestamp=i / 30).detected
        e = st.update(weak, timestamp=2 / 30)
        assert st.widths.confirmed is held_up
        if held_up:
            assert e.detected and e.confidence > own + 0.1
        else:
            assert not e.detected and e.confidence == pytest.approx(own, abs=1e-9)
