"""Stages 4-10: regions, root edges, Canny, corresponding edges, directional growth, bridging."""

import numpy as np
import pytest

from kinect_nav.detect.bridge import bridge_gaps, fit_line, innermost_line
from kinect_nav.detect.edges import (canny_edges, corresponding_edges, corresponding_pixels_inward,
                                     region_centre_line, root_edges, root_edges_inward, side_boundaries,
                                     split_by_centre)
from kinect_nav.detect.growth import NEIGHBOURHOODS, directional_growth, grow
from kinect_nav.detect.regions import (candidate_binary_map, component_overlapping, dominant_binary_map,
                                       dominant_set, fill_holes, largest_component)


def test_largest_component_and_overlap():
    m = np.zeros((10, 20), bool)
    m[1:3, 1:3] = True          # small
    m[5:9, 10:19] = True        # large
    assert largest_component(m).sum() == 36
    ref = np.zeros_like(m)
    ref[1, 1] = True
    assert component_overlapping(m, ref).sum() == 4           # the one overlapping the candidates
    assert component_overlapping(m, np.zeros_like(m)).sum() == 36  # nothing overlaps: the largest
    assert not largest_component(np.zeros((4, 4), bool)).any()


def test_candidate_and_dominant_maps():
    pidx = np.zeros((10, 20), np.uint8)
    pidx[:, 10:] = 1
    pidx[0, 0] = 1                       # an isolated dominant pixel
    cand = np.zeros((10, 20), bool)
    cand[5:, 12:18] = True
    cand[0, 0] = True
    a = candidate_binary_map(pidx, cand, 1)
    assert a.sum() == 30 and not a[0, 0]
    b = dominant_binary_map(pidx, 1, a)
    assert b.sum() == 100                # the whole right half, not the isolated pixel
    veto = np.zeros_like(cand)
    veto[:, 10] = True
    assert dominant_binary_map(pidx, 1, a, exclude=veto).sum() == 90
    assert dominant_binary_map(pidx, [0, 1], a).sum() == 200


def test_dominant_set_merges_same_chroma_floor_only():
    means = np.array([[100, 84, 36], [102, 85, 12], [100, 84, 44], [60, 140, 20]], np.float32)
    counts = np.array([1000, 600, 20, 900])
    # 1: shadowed floor (same chroma, many candidates) joins; 2: few candidates; 3: other chroma
    assert dominant_set(means, counts, 0, 0.15, 20.0) == [0, 1]


def test_fill_holes_keeps_border_notches():
    m = np.ones((10, 10), bool)
    m[4:6, 4:6] = False        # a hole
    m[0:3, 0] = False          # a notch touching the border
    f = fill_holes(m)
    assert f[4:6, 4:6].all() and not f[0:3, 0].any()


def test_side_boundaries_and_root_edges():
    a = np.zeros((8, 12), bool)
    a[2:8, 3:9] = True
    left, right = side_boundaries(a)
    assert np.flatnonzero(left[4]).tolist() == [3] and np.flatnonzero(right[4]).tolist() == [8]
    assert not left[2, 4:].any()          # the top boundary is not a side boundary
    b = np.zeros_like(a)
    b[0:8, 3:9] = True                    # same sides, extends further up
    rl, rr = root_edges(a, b, slack=0)
    assert rl[2:, 3].all() and rr[2:, 8].all() and rl.sum() == 6 and rr.sum() == 6
    b2 = np.zeros_like(a)
    b2[:, 1:11] = True                    # wider: no common side edges
    rl, rr = root_edges(a, b2, slack=1)
    assert not rl.any() and not rr.any()


def test_root_edges_inward_takes_the_colour_boundary():
    a = np.zeros((6, 20), bool)
    a[:, 4:16] = True                     # floor height runs up the faces: wider
    b = np.zeros_like(a)
    b[:, 7:13] = True                     # colour boundary 3 px inward
    rl, rr = root_edges_inward(a, b, slack=1, inward=4)
    assert rl[:, 7].all() and rr[:, 12].all() and rl.sum() == 6 and rr.sum() == 6
    rl, rr = root_edges_inward(a, b, slack=1, inward=2)   # too far apart
    assert not rl.any() and not rr.any()


def test_corresponding_edges_per_pseudocode():
    canny = np.zeros((5, 20), np.uint8)
    canny[2, [5, 9, 10, 14]] = 255
    rows, cols = np.array([2]), np.array([10])
    m = corresponding_edges(rows, cols, canny, 3)
    assert np.flatnonzero(m[2]).tolist() == [9, 10]   # 5 and 14 are outside [7, 13]
    assert corresponding_edges(rows, cols, canny, 5)[2].sum() == 4
    assert not corresponding_edges(np.array([1]), cols, canny, 3).any()  # only row i is searched
    assert not corresponding_edges(np.zeros(0, int), np.zeros(0, int), canny, 3).any()


def test_corresponding_inward_takes_the_outermost():
    canny = np.zeros((3, 40), np.uint8)
    canny[1, [12, 18, 25]] = 255
    r, c = corresponding_pixels_inward(np.array([1]), np.array([10]), canny, 3, 10, "left")
    assert c.tolist() == [12]
    r, c = corresponding_pixels_inward(np.array([1]), np.array([27]), canny, 3, 10, "right")
    assert c.tolist() == [25]


def test_centre_split():
    a = np.zeros((10, 30), bool)
    a[:, 10:20] = True
    line = region_centre_line(a)
    assert line == pytest.approx((0.0, 14.5))
    left, right = side_boundaries(a)
    left[5, 25] = True                    # a stray "left" boundary right of the centre
    l2, r2 = split_by_centre(left, right, line)
    assert not l2[5, 25] and l2[:, 10].all() and r2[:, 19].all()


def test_canny_finds_a_step():
    img = np.zeros((40, 40, 3), np.uint8)
    img[:, 20:] = 200
    e = canny_edges(img, 5, 40, 110)
    assert e.dtype == np.uint8 and set(np.unique(e)) <= {0, 255}
    assert np.all(np.abs(np.flatnonzero(e[20]) - 19.5) <= 1.5)


def test_neighbourhood_orders():
    assert NEIGHBOURHOODS["left-up"] == ((-1, -1), (-1, 0), (-1, 1), (0, 1))   # the paper's order
    # mirrors: left-right for the right edge, 180 degrees for growing down
    for (a, b) in zip(NEIGHBOURHOODS["left-up"], NEIGHBOURHOODS["right-up"]):
        assert b == (a[0], -a[1])
    for (a, b) in zip(NEIGHBOURHOODS["left-up"], NEIGHBOURHOODS["left-down"]):
        assert b == (-a[0], -a[1])
    for (a, b) in zip(NEIGHBOURHOODS["right-up"], NEIGHBOURHOODS["right-down"]):
        assert b == (-a[0], -a[1])


def _diag(h=60, w=60):
    m = np.zeros((h, w), np.uint8)
    rows = np.arange(10, 50)
    m[rows, 60 - rows] = 1      # a left edge: going up (smaller row) moves right
    return m


def test_growth_follows_a_left_edge_and_stops_at_its_end():
    m = _diag()
    r, c = directional_growth(m, np.array([30]), np.array([30]), "left")
    assert set(zip(r.tolist(), c.tolist())) == {(i, 60 - i) for i in range(10, 50)}
    # a break stops the growth (the paper's stated failure)
    m[20, 40] = 0
    r, c = directional_growth(m, np.array([30]), np.array([30]), "left")
    assert r.min() == 21 and r.max() == 49


def test_growth_prefers_the_paper_order():
    m = np.zeros((5, 5), np.uint8)
    m[1, 1] = m[1, 2] = m[1, 3] = m[2, 3] = 1
    r, c = grow(m, np.array([2]), np.array([2]), "left-up")
    assert (r[0], c[0]) == (1, 1)       # (i-1, j-1) is searched first
    m[1, 1] = 0
    r, c = grow(m, np.array([2]), np.array([2]), "left-up")
    assert (r[0], c[0]) == (1, 2)


def test_growth_terminates_on_a_ring():
    m = np.zeros((20, 20), np.uint8)
    m[5, 5:15] = m[14, 5:15] = m[5:15, 5] = m[5:15, 14] = 1
    for d in NEIGHBOURHOODS:
        r, c = grow(m, np.array([14]), np.array([5]), d)
        assert r.size < 400
        assert len(set(zip(r.tolist(), c.tolist()))) == r.size   # no pixel twice


def test_fit_line_is_robust():
    rng = np.random.default_rng(0)
    rows = np.arange(100, 300).astype(float)
    cols = 0.4 * rows + 20 + rng.normal(0, 0.5, rows.size)
    cols[::5] += rng.uniform(20, 60, cols[::5].size)   # 20 % outliers
    line = fit_line(rows, cols, threshold=2.0)
    assert line.a == pytest.approx(0.4, abs=0.01) and line.b == pytest.approx(20, abs=2)
    assert 150 <= line.n_inliers <= 165
    assert fit_line(rows[:5], cols[:5]) is None


def test_innermost_line_prefers_the_inner_parallel_edge():
    rows = np.arange(100, 300)
    inner = 0.5 * rows + 100            # left edge: inner = larger columns
    outer = 0.5 * rows + 60
    r = np.concatenate([rows[:90], rows])
    c = np.concatenate([inner[:90], outer])   # the outer line is longer
    line = innermost_line(r, c, "left", min_pixels=30)
    assert line.b == pytest.approx(100, abs=1)
    # a short stub (a bag end) or a line of another direction is not taken
    stub_r = np.concatenate([rows[:30], rows])
    stub_c = np.concatenate([inner[:30], outer])
    assert innermost_line(stub_r, stub_c, "left", min_pixels=20).b == pytest.approx(60, abs=1)
    across = np.concatenate([np.full(90, 250.0), outer])     # a vertical line inward
    assert innermost_line(r, across, "left", min_pixels=30).b == pytest.approx(60, abs=1)


def test_slope_hint_rejects_other_directions():
    rows = np.arange(100, 300).astype(float)
    edge = 0.5 * rows + 20
    vertical_r = np.repeat(np.arange(200, 240), 8).astype(float)   # a dense bag-end stub
    vertical_c = np.full(vertical_r.size, 250.0)
    r = np.concatenate([rows, vertical_r])
    c = np.concatenate([edge, vertical_c])
    line = fit_line(r, c, threshold=2.0, slope_hint=0.45)
    assert line.a == pytest.approx(0.5, abs=0.02)


def test_bridge_gaps_continues_past_a_break():
    m = _diag(80, 80)
    m[:] = 0
    rows = np.arange(10, 75)
    m[rows, 80 - rows] = 1
    m[40:44, :] = 0                                    # a break in the edge
    seeds_r, seeds_c = np.array([60]), np.array([20])
    r, c = directional_growth(m, seeds_r, seeds_c, "left")
    assert r.min() >= 44                              # the paper's growth stops at the break
    r2, c2, line = bridge_gaps(m, r, c, "left", 0, 79, 2.0)
    assert r2.min() == 10                             # bridged: the far part is found
    assert line.a == pytest.approx(-1.0, abs=0.02)
