"""The whole detector on analytic scenes with known edges."""

import dataclasses

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.detect import Detector
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.evaluate import edge_match_counts
from kinect_nav.geometry import Mount
from kinect_nav.recordings import default_calibration


def _run(scene, mount=Mount(), sets=()):
    cfg = load_config(None, list(sets))
    cal = default_calibration("tum").with_mount(mount)
    rgb, depth, truth = render(scene, cal.color, mount)
    det = Detector(cfg.detect, cal).detect(rgb, depth, debug=True)
    tp, n_p, tt, n_t = edge_match_counts(det.edges, truth)
    return det, tp / max(n_p, 1), tt / max(n_t, 1)


@pytest.mark.parametrize("scene,mount", [
    (SimpleScene(), Mount()),
    (SimpleScene(heading_rad=0.12, offset_m=0.1), Mount()),
    (SimpleScene(heading_rad=0.05), Mount(0.7, 12.0, 5.0)),
])
def test_edges_match_truth(scene, mount):
    det, p, r = _run(scene, mount)
    assert det.edges.shape == (480, 640) and det.edges.dtype == np.uint8
    assert set(np.unique(det.edges)) <= {0, 1, 2}
    assert p > 0.75 and r > 0.9
    assert det.left_seen and det.right_seen
    # left pixels are left of right pixels in every row that has both
    for row in range(300, 480, 30):
        lc, rc = np.flatnonzero(det.edges[row] == 1), np.flatnonzero(det.edges[row] == 2)
        if lc.size and rc.size:
            assert lc.max() < rc.min()


def test_debug_maps_present():
    det, _, _ = _run(SimpleScene())
    for k in ("candidates", "candidate_map", "dominant_map", "root_edges", "canny", "edges", "palette_index"):
        assert k in det.debug
    assert set(det.stage_ms) >= {"points", "candidates", "quantise", "canny", "growth"}


def test_gap_bridging_beats_the_paper_growth_on_a_broken_edge():
    scene = SimpleScene(gap_rows=(330, 380))
    # the proposal stage on its own (the verification would take a floor segment over the gap)
    _, _, r_full = _run(scene, sets=["detect.verify=false"])
    _, _, r_nobridge = _run(scene, sets=["detect.bridge_gaps=false", "detect.verify=false"])
    assert r_full > r_nobridge + 0.03


def test_chroma_beats_rgb_under_a_hard_shadow():
    scene = SimpleScene(heading_rad=-0.1, offset_m=-0.12, shadow=True, shadow_factor=0.3)
    det_c, p_c, r_c = _run(scene)
    det_r, p_r, r_r = _run(scene, sets=["detect.color_space=rgb", "detect.dominant_merge_share=0"])
    assert det_c.right_seen and r_c > 0.9
    assert r_c > r_r


def test_no_floor_no_edges():
    cfg = load_config(None)
    cal = default_calibration("tum")
    rgb = np.full((480, 640, 3), 90, np.uint8)
    depth = np.full((480, 640), 0.8, np.float32)      # a wall 0.8 m ahead
    det = Detector(cfg.detect, cal).detect(rgb, depth)
    assert not det.left_seen and not det.right_seen and not det.edges.any()


@pytest.mark.parametrize("mode", ["paper", "depth_only", "color_only"])
def test_other_modes_run(mode):
    det, p, r = _run(SimpleScene(), sets=[f"detect.mode={mode}"])
    assert det.edges.shape == (480, 640)
    if mode == "color_only":
        assert r > 0.8


def test_work_scale_one():
    det, p, r = _run(SimpleScene(), sets=["detect.work_scale=1"])
    assert r > 0.9


def test_foot_fallback_line_from_foot_points_takes_the_canny_pixels_on_it():
    """A side without a Canny line: its foot points (with outliers) give the line, and the
    Canny pixels along that line, wherever they are, become its edge pixels."""
    from kinect_nav.recordings import default_calibration

    cfg = load_config(None)
    det = Detector(cfg.detect, default_calibration("tum"))
    rng = np.random.default_rng(3)
    fr = np.arange(250.0, 470.0, 2.0)
    fc = 0.8 * fr + 60.0 + rng.normal(0, 0.4, fr.size)
    out_r = rng.uniform(250, 470, 20)
    out_c = rng.uniform(0, 640, 20)
    foot = (np.concatenate([fr, out_r]), np.concatenate([fc, out_c]))
    canny = np.zeros((480, 640), np.uint8)
    rows = np.arange(260, 460)
    canny[rows, np.rint(0.8 * rows + 60.0).astype(int)] = 255       # the edge, unseen by the growth
    canny[rows, np.rint(0.3 * rows + 300.0).astype(int)] = 255      # another line, not on it
    got = det._foot_only(foot, None, canny, 2)
    assert got is not None
    r, c, line = got
    assert abs(line.a - 0.8) < 0.01 and abs(line.b - 60.0) < 3.0
    assert np.all(np.abs(c - (0.8 * r + 60.0)) <= cfg.detect.bridge_tolerance_px + 0.5)
    on_canny = canny[r, c] > 0
    assert on_canny.sum() >= rows.size * 0.9          # the Canny edge along the line is collected
    # too few or scattered foot points: no line
    assert det._foot_only((out_r, out_c), None, canny, 2) is None
    assert det._foot_only((fr[:5], fc[:5]), None, canny, 2) is None


def _iline(a, b, lo, hi, n=100):
    from kinect_nav.detect.bridge import ImageLine

    return ImageLine(a, b, n, n, lo, hi, 0.5)


@pytest.mark.parametrize("inner_b,inner_span,taken", [
    (500.0, (150, 300), True),     # meets the right edge at the horizon: the row's own line
    (560.0, (150, 300), False),    # meets it 32 px below the horizon: not parallel on the floor
    (500.0, (150, 160), False),    # too short to overrule the edge
])
def test_inner_row_line_replaces_an_edge_seen_through_a_gap(inner_b, inner_span, taken):
    from kinect_nav.recordings import default_calibration

    det = Detector(load_config(None).detect, default_calibration("tum"))
    horizon = lambda u: 100.0  # noqa: E731
    right = _iline(0.9, 310.0, 120, 470)              # vanishing point (row 100, col 400)
    outer = _iline(-1.3, 398.0, 200, 470)             # meets the right edge at row 40: not the corridor's
    inner = _iline(-1.0, inner_b, *inner_span)
    px = (np.arange(3), np.arange(3))
    sides = [[np.zeros(1, np.intp), np.zeros(1, np.intp), 50, outer], [np.zeros(1), np.zeros(1), 50, right]]
    det._take_inner_lines(sides, [(px[0], px[1], inner), None], horizon)
    assert (sides[0][3] is inner) == taken
    assert sides[1][3] is right
    if taken:
        assert sides[0][0] is px[0]


def test_inner_line_candidate_from_foot_points_inward_of_the_edge():
    from kinect_nav.recordings import default_calibration

    det = Detector(load_config(None).detect, default_calibration("tum"))
    outer = _iline(-1.3, 398.0, 200, 470)
    rows = np.arange(150.0, 300.0)
    foot = (rows, -1.0 * rows + 500.0)                # the near row's faces, inward (right) of the outer line
    canny = np.zeros((480, 640), np.uint8)
    got = det._inner_line(foot, outer, "left", canny)
    assert got is not None and abs(got[2].a + 1.0) < 0.01 and abs(got[2].b - 500.0) < 1.0
    # foot points on or outward of the edge give no candidate
    assert det._inner_line((rows, -1.3 * rows + 398.0), outer, "left", canny) is None
    assert det._inner_line(foot, _iline(-1.0, 500.0, 150, 300), "left", canny) is None
    # seen from the right side these points are not inward: only the all-feet line is a candidate
    off = Detector(load_config(None, ["detect.foot_line_candidate=false"]).detect, default_calibration("tum"))
    assert off._inner_line(foot, outer, "right", canny) is None


def test_extending_edges_along_their_lines_carries_the_edge_past_a_break():
    # without bridging, the growth stops at the break; the extension takes the Canny pixels on
    # the edge's line beyond it
    scene = SimpleScene(gap_rows=(300, 320))
    base = ["detect.bridge_gaps=false"]
    det_on, p_on, r_on = _run(scene, sets=base)
    det_off, p_off, r_off = _run(scene, sets=base + ["detect.extend_edges=false"])
    assert r_on > r_off + 0.2
    assert p_on >= p_off
    assert np.count_nonzero(det_on.edges == 1) > 2 * np.count_nonzero(det_off.edges == 1)


def test_low_clutter_does_not_block_the_corridor():
    """A patch 3 cm above the floor between the edges (weeds, a hose) is off the floor plane
    but lower than detect.block_min_height_m: it does not count towards 'blocked'."""
    from kinect_nav.recordings import default_calibration

    mount = Mount()
    cal = default_calibration("tum").with_mount(mount)
    rgb, depth, _ = render(SimpleScene(), cal.color, mount)
    depth[280:420, 250:390] *= (mount.height_m - 0.03) / mount.height_m   # same rays, 3 cm higher
    low = Detector(load_config(None).detect, cal).detect(rgb, depth)
    strict = Detector(load_config(None, ["detect.block_min_height_m=0.02"]).detect, cal).detect(rgb, depth)
    assert low.left_seen and low.right_seen
    assert low.blocked is not None and strict.blocked is not None
    assert low.blocked < 0.02 and strict.blocked > 0.05


@pytest.mark.parametrize("left_line", ["wrong", "missing"])
def test_vanishing_rescue_refits_the_weak_side_through_the_strong_sides_vanishing_point(left_line):
    from kinect_nav.recordings import default_calibration

    det = Detector(load_config(None).detect, default_calibration("tum"))
    horizon = lambda u: 100.0  # noqa: E731
    right = _iline(0.9, 310.0, 120, 470, n=300)                 # vanishing point (row 100, col 400)
    rows = np.arange(130, 470)
    true_cols = np.rint(-1.1 * (rows - 100) + 400).astype(int)  # the real left edge, through it
    allowed = np.zeros((480, 640), np.uint8)
    keep = true_cols >= 0
    allowed[rows[keep], true_cols[keep]] = 255
    allowed[rows[::3], np.rint(-0.5 * rows[::3] + 380).astype(int)] = 255   # a leaf line, not through it
    wrong = _iline(-0.5, 380.0, 200, 470, n=90) if left_line == "wrong" else None
    gr = rows[::3] if wrong is not None else np.zeros(0, np.intp)
    gc = np.rint(-0.5 * gr + 380).astype(np.intp) if wrong is not None else np.zeros(0, np.intp)
    sides = [[gr, gc, 50, wrong], [np.zeros(1, np.intp), np.zeros(1, np.intp), 50, right]]
    det._vanishing_rescue(sides, [allowed, allowed], None, horizon, (480, 640))
    new = sides[0][3]
    assert new is not None and new is not wrong
    assert new.a == pytest.approx(-1.1, abs=0.01)
    assert new.col(100.0) == pytest.approx(400.0, abs=1.0)
    assert sides[1][3] is right
    assert np.all(np.abs(sides[0][1] - new.col(sides[0][0])) <= det.cfg.bridge_tolerance_px + 0.5)


def test_vanishing_rescue_leaves_a_parallel_pair_alone():
    from kinect_nav.recordings import default_calibration

    det = Detector(load_config(None).detect, default_calibration("tum"))
    right = _iline(0.9, 310.0, 120, 470, n=300)
    left = _iline(-1.1, 510.0, 130, 470, n=300)                 # also through (100, 400)
    sides = [[np.zeros(1, np.intp), np.zeros(1, np.intp), 50, left], [np.zeros(1, np.intp), np.zeros(1, np.intp), 50, right]]
    allowed = np.full((480, 640), 255, np.uint8)
    det._vanishing_rescue(sides, [allowed, allowed], None, lambda u: 100.0, (480, 640))
    assert sides[0][3] is left and sides[1][3] is right


def test_foot_line_candidate_when_no_face_stands_inward():
    """The edge ran on a floor seam inward of the faces: with no foot point inward of it, the
    line of all the foot points (outward) is the candidate; on the edge itself it is not."""
    from kinect_nav.recordings import default_calibration

    det = Detector(load_config(None).detect, default_calibration("tum"))
    seam = _iline(-0.8, 420.0, 150, 300)
    rows = np.arange(150.0, 300.0)
    foot = (rows, -1.0 * rows + 400.0)                  # the faces' feet, outward (left) of the seam
    canny = np.zeros((480, 640), np.uint8)
    got = det._inner_line(foot, seam, "left", canny)
    assert got is not None and abs(got[2].a + 1.0) < 0.01 and abs(got[2].b - 400.0) < 1.0
    on_edge = (rows, -0.8 * rows + 420.0)
    assert det._inner_line(on_edge, seam, "left", canny) is None
    off = Detector(load_config(None, ["detect.foot_line_candidate=false"]).detect, default_calibration("tum"))
    assert off._inner_line(foot, seam, "left", canny) is None
