"""The run's measures on hand-made trajectories, and the top-down picture."""

from __future__ import annotations

import math

import cv2
import pytest

from kinect_nav.config import load_config
from kinect_nav.sim.report import Footprint, RunEnd, draw, measure
from kinect_nav.sim.world import SimWorld, world_from_config

DT = 0.1


def world(row_end=False, length=8.0):
    cfg = load_config(None, [f"capture.sim.row_length_m={length}", f"capture.sim.row_end={str(row_end).lower()}"])
    return world_from_config(cfg.capture.sim)


def samples(xs, vs, y0=0.0):
    out, y = [], y0
    for k, (x, v) in enumerate(zip(xs, vs)):
        out.append({"t": k * DT, "x": x, "y": y, "yaw_rad": 0.0, "v": v, "command": "drive" if v else "stop(1)"})
        y += v * DT
    return out


def test_cross_track_overall_and_after_two_metres():
    w = world()
    n = 101                                        # 0 .. 4 m at 0.4 m/s
    xs = [0.10 if k * DT * 0.4 < 2.0 else -0.01 for k in range(n)]
    r = measure(samples(xs, [0.4] * n), w, Footprint(), DT, RunEnd.GOAL)
    assert r["cross_track_steady_cm"] == {"mean": 1.0, "p95": 1.0, "max": 1.0}
    assert r["cross_track_cm"]["max"] == 10.0 and 1.0 < r["cross_track_cm"]["mean"] < 10.0
    assert r["distance_made_good_m"] == pytest.approx(4.0)
    assert r["stops"] == 0 and r["collisions"] == 0 and not r["stuck"]


def test_stops_are_counted_with_their_length_and_a_long_one_is_stuck():
    vs = [0.0] + [0.4] * 10 + [0.0] * 5 + [0.4] * 10 + [0.0] * 25 + [0.4] * 5
    r = measure(samples([0.0] * len(vs), vs), world(), Footprint(), DT, RunEnd.GOAL)
    assert r["stops"] == 2                        # the first sample (before any command) is no stop
    assert r["stop_lengths_s"] == [0.5, 2.5]
    assert r["stuck_s"] == 2.5 and r["stuck"]


def test_the_footprint_touching_a_row_is_a_collision():
    w = world()                                    # corridor 0.9 m, footprint 0.5 m wide: 0.2 m each side
    fp = Footprint(0.7, 0.5, 0.0)
    xs = [0.0] * 5 + [0.21] * 3 + [0.0] * 5 + [-0.25] * 2
    r = measure(samples(xs, [0.4] * len(xs)), w, fp, DT, RunEnd.GOAL)
    assert r["collisions"] == 2 and r["collision_steps"] == 5
    turned = fp.corners(0.0, 1.0, math.radians(40))   # turned in place: the rear corner swings out
    assert abs(turned[..., 0]).max() > w.half_width


def test_row_end_stop_before_the_wall_is_not_stuck():
    w = world(row_end=True)
    assert w.scene.row_end == 8.0 and w.end_wall_y == pytest.approx(10.5)
    vs = [0.0] + [0.4] * 200 + [0.0] * 30           # drives 8 m, then stands still 3 s
    r = measure(samples([0.0] * len(vs), vs), w, Footprint(), DT, RunEnd.STOOD_STILL)
    assert r["stopped_before_wall"] and not r["stuck"] and r["wall_clearance_m"] == pytest.approx(2.5)
    halted = samples([0.0] * len(vs), vs)
    halted[-1]["command"] = "failsafe"              # halted by the failsafe, not a STOP: not a row end done right
    assert not measure(halted, w, Footprint(), DT, RunEnd.STOOD_STILL)["stopped_before_wall"]
    vs = [0.0] + [0.4] * 20 + [0.0] * 30            # stands still 0.8 m into the row: stuck, not a row end
    r = measure(samples([0.0] * len(vs), vs), w, Footprint(), DT, RunEnd.STOOD_STILL)
    assert not r["reached_row_end"] and not r["stopped_before_wall"] and r["stuck"]
    vs = [0.0] + [0.4] * 264                        # never stops: through the wall
    r = measure(samples([0.0] * len(vs), vs), w, Footprint(), DT, RunEnd.WALL)
    assert not r["stopped_before_wall"] and r["wall_hit"] and r["collisions"] == 1


def test_world_round_trips_through_json(tmp_path):
    w = world()
    w.save(tmp_path / "w.json")
    assert SimWorld.load(tmp_path / "w.json") == w


def test_draw_writes_the_top_down_png(tmp_path):
    w = world(row_end=True, length=2.0)
    vs = [0.0] + [0.4] * 40 + [0.0] * 5
    draw(samples([0.05] * len(vs), vs), w, Footprint(), str(tmp_path / "t.png"), "test")
    img = cv2.imread(str(tmp_path / "t.png"))
    assert img is not None and img.shape[1] > img.shape[0] > 100
    assert ((img[..., 2] > 200) & (img[..., 1] < 60) & (img[..., 0] < 60)).any()   # the stop is marked red


def test_a_start_pose_is_kept_clear_of_the_rows():
    from kinect_nav.sim.report import START_CLEARANCE_M, clear_start_pose

    fp = Footprint(0.7, 0.5, 0.0)

    def reach(o, yaw):
        return abs(fp.corners(o, 0.0, math.radians(yaw))[..., 0]).max()

    # a 0.9 m corridor: 8 cm off and turned 5 deg is clear, kept as it is
    assert clear_start_pose(0.08, 5.0, 0.45, fp) == (pytest.approx(0.08), 5.0)
    # a 0.73 m corridor: moved in until the footprint stands 5 cm clear, on the same side, still turned
    got, yaw = clear_start_pose(-0.08, -5.0, 0.365, fp)
    assert -0.08 < got < 0.0 and yaw == -5.0
    assert reach(got, yaw) <= 0.365 - START_CLEARANCE_M + 1e-9
    assert reach(got - 0.002, yaw) > 0.365 - START_CLEARANCE_M
    # a 0.64 m corridor: the centre turned 5 deg comes within 5 cm of a row; the turn is taken back
    assert reach(0.0, -5.0) > 0.32 - START_CLEARANCE_M
    got, yaw = clear_start_pose(0.0, -5.0, 0.32, fp)
    assert got == 0.0 and -5.0 < yaw < -0.5
    assert reach(0.0, yaw) <= 0.32 - START_CLEARANCE_M + 1e-9
    assert reach(0.0, yaw - 0.2) > 0.32 - START_CLEARANCE_M
    # narrower than the footprint itself: the centre, straight
    assert clear_start_pose(0.08, 5.0, 0.26, fp) == (0.0, 0.0)
