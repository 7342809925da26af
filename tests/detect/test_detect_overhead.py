"""The floor line under a bench's front, from depth (proposals.overhead_lines), and the evidence that
an edge runs under it (verify._under_front)."""

import json
import math

import numpy as np
import pytest

from kinect_nav.detect.sources import Source
from kinect_nav.config import load_config
from kinect_nav.detect import proposals as P
from kinect_nav.detect.verify import FloorEdge, _under_front
from kinect_nav.geometry import Mount
from kinect_nav.recordings import default_calibration, open_recording

CAL = default_calibration("tum")
MOUNT = Mount(height_m=0.7, tilt_down_deg=5.0, roll_deg=0.0)
PLANE = (0.0, 0.0, -0.7)


def _bench(x0, slope, sign, level=0.76, n=600, seed=0):
    """Points of a flat bench top (0.6 m deep) whose front is the floor line X = x0 + slope Y: half
    of them on its front face (what a camera near the bench's height sees most), half on the top."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(0.8, 5.0, n)
    out = np.where(rng.random(n) < 0.5, rng.uniform(0.0, 0.02, n), rng.uniform(0.0, 0.6, n))
    x = x0 + slope * y + sign * out
    z = level + rng.uniform(-0.02, 0.02, n)
    return x, y, z


def _merge(*clouds):
    return tuple(np.concatenate([c[k] for c in clouds]) for k in range(3))


def test_a_bench_front_is_found_in_a_turned_corridor():
    pts = _merge(_bench(0.45 - 0.2, -0.25, 1.0), _bench(-0.55 - 0.2, -0.25, -1.0, seed=1))
    fronts = [f for _, f in P.overhead_lines(pts, CAL.color, MOUNT, PLANE)]
    assert len(fronts) == 2
    for x0, slope, sign in fronts:
        want = 0.25 if sign > 0 else -0.75
        assert x0 == pytest.approx(want, abs=0.02) and slope == pytest.approx(-0.25, abs=0.01)


def test_leaves_at_many_heights_and_a_short_front_are_not_a_front():
    rng = np.random.default_rng(2)
    y = rng.uniform(0.8, 5.0, 600)
    leaves = (0.4 + rng.uniform(0.0, 0.4, 600), y, rng.uniform(0.45, 1.25, 600))   # ragged, every height
    assert P.overhead_lines(leaves, CAL.color, MOUNT, PLANE) == []
    short = _bench(0.45, 0.0, 1.0)
    keep = short[1] < 1.5                                                         # 0.7 m of front
    assert P.overhead_lines(tuple(c[keep] for c in short), CAL.color, MOUNT, PLANE) == []


def _canopy(x0, sign, n=6000, seed=3):
    """Leaves leaning over the floor: points at every height of the band and every depth up to
    0.6 m beyond a straight innermost line X = x0 (dense enough to give a front of 20 points at
    its most common height)."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(0.8, 5.0, n)
    return x0 + sign * rng.uniform(0.0, 0.6, n), y, rng.uniform(0.42, 1.28, n)


def test_a_canopy_with_a_straight_inner_line_is_not_a_front_a_bench_beside_it_is():
    leaves = _canopy(0.30, 1.0)
    # the front's share of what stands beyond it decides: without it the canopy is a front
    assert len(P.overhead_lines(leaves, CAL.color, MOUNT, PLANE, min_front_share=0.0)) == 1
    assert P.overhead_lines(leaves, CAL.color, MOUNT, PLANE) == []
    pts = _merge(leaves, _bench(-0.5, 0.0, -1.0, seed=4))
    fronts = [f for _, f in P.overhead_lines(pts, CAL.color, MOUNT, PLANE)]
    assert len(fronts) == 1 and fronts[0][2] == -1.0 and fronts[0][0] == pytest.approx(-0.5, abs=0.02)


def test_no_front_where_the_floor_does_not_run_on_beneath_it():
    pts = _bench(0.45, 0.0, 1.0)
    assert len(P.overhead_lines(pts, CAL.color, MOUNT, PLANE)) == 1
    wall = np.full((CAL.color.height, CAL.color.width), 0.9, np.float32)   # something near everywhere
    assert P.overhead_lines(pts, CAL.color, MOUNT, PLANE, depth=wall) == []


def _floor_depth(occluded):
    """The depth image of the flat floor (PLANE) from MOUNT, with ``occluded(X)`` (the floor's
    lateral X per pixel) seen through something nearer (at 60 % of the floor's depth)."""
    from kinect_nav.detect.candidates import height_factor, world_factors
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.float32(-MOUNT.height_m) / height_factor(CAL.color, MOUNT)
    floor = np.isfinite(depth) & (depth > 0) & (depth < 8.0)
    depth[~floor] = 0.0
    x = world_factors(CAL.color, MOUNT)[0] * depth
    near = floor & occluded(x)
    depth[near] *= np.float32(0.6)
    return depth


def test_leaves_hanging_from_a_bench_front_do_not_hide_the_floor_running_on_beneath_it():
    # a bench whose front is X = 0.45: leaves hang from it down to the floor over its first 20 cm,
    # the floor runs on beneath the rest of the top (seen 24-40 cm beyond the front)
    pts = _bench(0.45, 0.0, 1.0)
    hanging = _floor_depth(lambda x: (x > 0.45) & (x < 0.65))
    fronts = [f for _, f in P.overhead_lines(pts, CAL.color, MOUNT, PLANE, depth=hanging)]
    assert len(fronts) == 1 and fronts[0][0] == pytest.approx(0.45, abs=0.02)
    # leaves leaning over the path from a row whose base (a face) starts 20 cm beyond their front:
    # the floor ends there, so the line is no bench's front
    base = _floor_depth(lambda x: x > 0.65)
    assert P.overhead_lines(pts, CAL.color, MOUNT, PLANE, depth=base) == []


def test_an_edge_under_a_front_is_one_that_runs_within_the_match_of_it():
    def edge(x0, slope):
        return FloorEdge(None, Source.SEGMENT, x0, slope, 1.0, 4.0, (1.0, 1.0), 20, 0.5)
    fronts = [(0.45, -0.1, 1.0)]
    assert _under_front(edge(0.46, -0.1), 1.0, 1.0, 4.0, fronts)
    assert not _under_front(edge(0.46, -0.1), -1.0, 1.0, 4.0, fronts)        # the other side's
    assert not _under_front(edge(0.30, -0.1), 1.0, 1.0, 4.0, fronts)         # 15 cm inward
    assert not _under_front(edge(0.45, -0.05), 1.0, 1.0, 4.0, fronts)        # another direction


@pytest.fixture(scope="module")
def bench_row(random_recording):
    # random seed 8101, index 0: a benches recording of the tuning data (docs/accuracy.md, round 7)
    return random_recording(8101, 0, "benches", frames=2)


def test_a_bench_row_is_steered_by_the_floor_line_under_its_front(bench_row):
    from kinect_nav.pipeline import Pipeline
    from kinect_nav.replay import _mount_from_config

    cfg = load_config(None, ["steering.min_confidence=0"])
    rec = open_recording(bench_row, mount=_mount_from_config(cfg))
    truth = [json.loads(line) for line in (bench_row / "truth.jsonl").read_text().splitlines() if line.strip()]
    pipe = Pipeline(cfg, rec.calibration)
    results = [pipe.process(fr) for fr in rec]
    assert results and all(r.detected for r in results)
    for r in results:
        t = truth[r.index]
        assert abs(r.offset_m - t["offset_m"]) < 0.03 and abs(math.degrees(r.heading_rad - t["heading_rad"])) < 1.5
