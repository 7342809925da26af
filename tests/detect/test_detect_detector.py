"""The whole detector on analytic scenes with known edges."""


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
    # the proposal stage on its own: the palette's colour space under a shadow whose boundary is a
    # straight floor line from under the sensor (the verification reads that line as a material edge)
    scene = SimpleScene(heading_rad=-0.1, offset_m=-0.12, shadow=True, shadow_factor=0.3)
    det_c, p_c, r_c = _run(scene, sets=["detect.verify=false"])
    det_r, p_r, r_r = _run(scene, sets=["detect.color_space=rgb", "detect.dominant_merge_share=0", "detect.verify=false"])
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
    from kinect_nav.detect.stages.bridge import Bridge

    cfg = load_config(None)
    det = Bridge(cfg.detect, full=True)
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
    got = det.edge_from_feet(foot, None, canny)
    assert got is not None
    r, c, line = got
    assert abs(line.a - 0.8) < 0.01 and abs(line.b - 60.0) < 3.0
    assert np.all(np.abs(c - (0.8 * r + 60.0)) <= cfg.detect.bridge_tolerance_px + 0.5)
    on_canny = canny[r, c] > 0
    assert on_canny.sum() >= rows.size * 0.9          # the Canny edge along the line is collected
    # too few or scattered foot points: no line
    assert det.edge_from_feet((out_r, out_c), None, canny) is None
    assert det.edge_from_feet((fr[:5], fc[:5]), None, canny) is None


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
