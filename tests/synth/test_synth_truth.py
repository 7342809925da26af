"""Steering truth signs and edge labels of the synthetic scenes, checked independently
with kinect_nav.geometry (the paper's frame of recordings.md)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount, world_to_pixel
from kinect_nav.synth import render as R
from kinect_nav.synth import scene as S
from kinect_nav.synth import truth as T
from kinect_nav.synth.scenarios import get_scenario

INTR = TUM_DEFAULT_INTRINSICS


def _paper_point(heading: float, offset: float, d: float) -> np.ndarray:
    """The corridor centre line at distance d ahead, in the paper's frame (X left, Y fwd, Z up),
    straight from the spec's definitions: X = offset + Y tan(heading)."""
    return np.array([offset + d * math.tan(heading), d, 0.0])


@pytest.mark.parametrize("heading,offset", [(0.2, 0.0), (-0.2, 0.0), (0.0, 0.15), (0.0, -0.15), (0.1, -0.1)])
def test_pose_truth_round_trip(heading, offset):
    p = T.Pose.from_truth(heading, offset, 1.0, Mount())
    h2, o2 = p.truth()
    assert h2 == pytest.approx(heading, abs=1e-12)
    assert o2 == pytest.approx(offset, abs=1e-12)


@pytest.mark.parametrize("mount", [Mount(), Mount(0.7, 12.0, -6.0), Mount(0.4, 5.0, 8.0)])
@pytest.mark.parametrize("heading,offset", [(0.15, 0.1), (-0.2, -0.12), (0.05, -0.2)])
def test_centre_line_projects_where_the_spec_says(mount, heading, offset):
    """World centre-line points, projected through the synth camera, land where the
    paper-frame definition of heading/offset puts them (projected with geometry)."""
    pose = T.Pose.from_truth(heading, offset, 2.0, mount)
    o, M = pose.colour_camera()
    for d in (1.5, 3.0, 6.0):
        # where the centre line is at paper-frame distance d: find the world point by walking the line
        ys = np.linspace(pose.y - 2, pose.y + 12, 20001)
        pw = np.stack([np.zeros_like(ys), ys, np.zeros_like(ys)], axis=1)
        pc = (pw - o[None, :]) @ M
        u_s, v_s = pc[:, 0] / pc[:, 2] * INTR.fx + INTR.cx, pc[:, 1] / pc[:, 2] * INTR.fy + INTR.cy
        # paper-frame coordinates of the same points (rotate camera coords by the mount)
        pp = pc @ mount.camera_to_world().T
        k = int(np.argmin(np.abs(pp[:, 1] - d)))
        u_ref, v_ref, _ = world_to_pixel(_paper_point(heading, offset, pp[k, 1])[None, :]
                                         + np.array([[0, 0, -mount.height_m]]), INTR, mount)
        assert u_s[k] == pytest.approx(u_ref[0], abs=0.05)
        assert v_s[k] == pytest.approx(v_ref[0], abs=0.05)


def test_signs_seen_in_the_image():
    """Corridor shifted left (offset > 0) shows its centre left of the image centre; far end
    to the left (heading > 0) shows the vanishing point left of centre."""
    m = Mount()
    left_shift = T.Pose.from_truth(0.0, 0.2, 0.0, m)
    h, off = left_shift.truth()
    assert off > 0
    o, M = left_shift.colour_camera()
    pc = (np.array([[0.0, 2.0, 0.0]]) - o) @ M
    assert pc[0, 0] / pc[0, 2] * INTR.fx + INTR.cx < INTR.cx - 10
    turned = T.Pose.from_truth(math.radians(10), 0.0, 0.0, m)
    h, off = turned.truth()
    assert h > 0
    o, M = turned.colour_camera()
    pc = (np.array([[0.0, 500.0, 0.0]]) - o) @ M     # far along the corridor: the vanishing point
    assert pc[0, 0] / pc[0, 2] * INTR.fx + INTR.cx < INTR.cx - 50


def _render(pose, **scene_kw):
    p = dataclasses.replace(get_scenario("paper_concrete").scene, **scene_kw)
    sc = S.build_scene(p, seed=5, cam_y=pose.y)
    o, M = pose.colour_camera()
    return sc, R.render(sc, o, M, INTR, R.lighting_for(p), want_rgb=False)


@pytest.fixture(scope="module")
def shifted_render():
    pose = T.Pose.from_truth(math.radians(6), 0.12, 0.0, Mount(0.5, 4.0, 3.0))
    sc, r = _render(pose)
    return pose, sc, r


def test_rendered_corridor_sides_match_projected_base_lines(shifted_render):
    """The labelled edges lie inside the projected base lines (X = +-width/2 on the floor):
    overhanging leaves can only hide floor, never add it; and they are close to them."""
    pose, sc, r = shifted_render
    lab = T.edge_labels(r.cls)
    lines = T.project_corridor_lines(pose, sc.half_width, INTR, np.linspace(pose.y + 0.5, pose.y + 15, 400))
    checked = 0
    for name, val in (("left", 1), ("right", 2)):
        u, v, z = lines[name]
        good = z > 0
        order = np.argsort(v[good])
        vs, us = v[good][order], u[good][order]
        rows, cols = np.nonzero(lab == val)
        inside = (rows >= vs.min()) & (rows <= vs.max())
        rows, cols = rows[inside], cols[inside]
        u_line = np.interp(rows.astype(float), vs, us)
        if val == 1:
            assert np.all(cols >= u_line - 1.5)
        else:
            assert np.all(cols <= u_line + 1.5)
        # most labelled pixels are within a few pixels of the base line (leaves overhang a little)
        assert np.median(np.abs(cols - u_line)) < 12
        checked += rows.size
    assert checked > 100


def test_edge_labels_are_the_floor_boundary(shifted_render):
    _pose, _sc, r = shifted_render
    lab = T.edge_labels(r.cls)
    floor = r.cls == S.FLOOR_CORRIDOR
    ys, xs = np.nonzero(lab)
    assert ys.size > 100
    assert np.all(floor[ys, xs]), "labels must be corridor-floor pixels"
    for val, dx in ((1, -1), (2, 1)):
        ry, rx = np.nonzero(lab == val)
        nb = r.cls[ry, rx + dx]
        assert np.all(np.isin(nb, S.ROW_SIDE_CLASSES)), "the neighbour across a label is the row side"
        # no corridor floor beyond the label on that side of the row
        for y, x in zip(ry[::7], rx[::7]):
            beyond = floor[y, :x] if val == 1 else floor[y, x + 1:]
            assert not beyond.any()
    # left labels are left of right labels in every row that has both
    rows = np.intersect1d(np.nonzero((lab == 1).any(axis=1))[0], np.nonzero((lab == 2).any(axis=1))[0])
    assert rows.size > 50
    uL = np.argmax(lab[rows] == 1, axis=1)
    uR = np.argmax(lab[rows] == 2, axis=1)
    assert np.all(uL < uR)
    assert ((lab == 1).sum(axis=1) <= 1).all() and ((lab == 2).sum(axis=1) <= 1).all()


def test_edge_labels_skip_border_and_far_end():
    cls = np.full((4, 10), S.PLANT, np.uint8)
    cls[0, 0:5] = S.FLOOR_CORRIDOR            # touches the left border: no left label
    cls[1, 2:6] = S.FLOOR_CORRIDOR
    cls[1, 6] = S.FLOOR_END                   # right side against the headland: no right label
    cls[2, 3:8] = S.FLOOR_CORRIDOR
    cls[2, 2] = S.FLOOR_SIDE                  # a gap in the row: no left label
    cls[3, 4] = S.FLOOR_CORRIDOR              # a single pixel: nothing
    lab = T.edge_labels(cls)
    # the row's bed (floor under the row, seen between bags) is the row side
    bed = cls.copy()
    bed[2, 2] = S.ROW_BED                     # instead of the gap's floor
    bed[1, 6] = S.ROW_BED                     # instead of the headland
    lb = T.edge_labels(bed)
    assert lb[1].tolist() == [0, 0, 1, 0, 0, 2, 0, 0, 0, 0]
    assert lb[2].tolist() == [0, 0, 0, 1, 0, 0, 0, 2, 0, 0]
    assert lab[0].tolist() == [0, 0, 0, 0, 2, 0, 0, 0, 0, 0]
    assert lab[1].tolist() == [0, 0, 1, 0, 0, 0, 0, 0, 0, 0]
    assert lab[2].tolist() == [0, 0, 0, 0, 0, 0, 0, 2, 0, 0]
    assert not lab[3].any()


def test_corridor_visible_rule():
    lab = np.zeros((100, 50), np.uint8)
    lab[:T.MIN_EDGE_ROWS, 5] = 1
    lab[:T.MIN_EDGE_ROWS, 40] = 2
    assert T.corridor_visible(lab, True)
    assert not T.corridor_visible(lab, False)
    lab[0, 40] = 0
    assert not T.corridor_visible(lab, True)


def test_offset_moves_the_rendered_corridor():
    """Render the corridor with the sensor moved right (offset > 0): the floor region's
    centre moves left in the image, by the amount geometry predicts."""
    m = Mount()
    centres = {}
    for off in (-0.15, 0.15):
        pose = T.Pose.from_truth(0.0, off, 0.0, m)
        _sc, r = _render(pose, overhang=0.0)
        floor = r.cls == S.FLOOR_CORRIDOR
        row = 400
        cols = np.nonzero(floor[row])[0]
        centres[off] = 0.5 * (cols.min() + cols.max())
        # geometry: the centre line point seen in this row
        from kinect_nav.geometry import pixels_to_floor
        X, Y, ok = pixels_to_floor(np.array([INTR.cx]), np.array([float(row)]), INTR, m)
        u_ref, _v, _z = world_to_pixel(np.array([[off, Y[0], -m.height_m]]), INTR, m)
        assert centres[off] == pytest.approx(u_ref[0], abs=6.0)
    assert centres[0.15] < INTR.cx < centres[-0.15]


def test_drive_is_smooth_and_weaves():
    sc = get_scenario("drive")
    poses = sc.poses(150, sc.mount, np.random.default_rng(0))
    h = np.array([p.truth()[0] for p in poses])
    o = np.array([p.truth()[1] for p in poses])
    y = np.array([p.y for p in poses])
    assert np.all(np.diff(y) > 0.01)                        # always moving forward (0.4 m/s at 30 fps)
    assert np.abs(np.diff(h)).max() < np.radians(0.5)       # smooth frame to frame
    assert np.abs(np.diff(o)).max() < 0.01
    assert np.ptp(h) > np.radians(3) and np.ptp(o) > 0.02  # but it does weave
    assert np.abs(h).max() < np.radians(15) and np.abs(o).max() < 0.2


def test_ir_camera_sits_left_of_the_colour_camera():
    """P_rgb = R P_ir + t: the IR camera's centre is t (about 2 cm along the colour camera's -x)."""
    from kinect_nav.geometry import KINECT_DEPTH_TO_COLOR

    pose = T.Pose.from_truth(0.1, 0.05, 1.0, Mount(0.6, 10.0, 4.0))
    o, M = pose.colour_camera()
    oi, Mi = pose.ir_camera(KINECT_DEPTH_TO_COLOR)
    in_colour = (oi - o) @ M
    np.testing.assert_allclose(in_colour, KINECT_DEPTH_TO_COLOR.t, atol=1e-12)
    assert -0.025 < in_colour[0] < -0.015
    # and a point seen by both maps between the two frames with P_rgb = R P_ir + t
    pw = np.array([0.3, 4.0, 0.2])
    p_rgb = (pw - o) @ M
    p_ir = (pw - oi) @ Mi
    # (the published R is orthonormal to ~1e-6 only)
    np.testing.assert_allclose(KINECT_DEPTH_TO_COLOR.R @ p_ir + KINECT_DEPTH_TO_COLOR.t, p_rgb, atol=2e-5)


def _suite_truth(name: str, seed: int, frames=None, **scene_kw):
    """The colour camera's edge labels of a scenario's suite frames (no sensor model: fast)."""
    from kinect_nav.synth.suite import FrameRenderer

    sc = get_scenario(name)
    if scene_kw:
        sc = dataclasses.replace(sc, scene=dataclasses.replace(sc.scene, **scene_kw))
    fr = FrameRenderer(sc, seed, "tum", frames or sc.suite_frames)
    out = []
    for pose in fr.poses:
        o, M = pose.colour_camera()
        r = R.render(fr.scene, o, M, fr.calibration.color, fr.light, want_rgb=False)
        out.append((r.cls, T.edge_labels(r.cls)))
    return out


@pytest.mark.parametrize("seed", [1, 7])
def test_paper_soil_has_both_edges_in_every_frame(seed):
    """Regression: on the soil path the row's soil (its raised bed, the soil under the row)
    is the row side, so every paper_soil frame shows a corridor with both edges labelled
    along most of the visible floor (seeds 1, 7, 11 once had corridor_visible false)."""
    for cls, lab in _suite_truth("paper_soil", seed):
        assert T.corridor_visible(lab, True)
        floor_rows = int((cls == S.FLOOR_CORRIDOR).any(axis=1).sum())
        for side in (1, 2):
            assert (lab == side).sum() > 0.8 * floor_rows


def test_soil_under_the_rows_without_a_bed_is_the_row_side():
    """A soil path with the same soil under the rows and no raised bed: the edge is still the
    boundary of the corridor strip against the row (the row's bed, where its plants stand)."""
    n_bed = 0
    for cls, lab in _suite_truth("paper_soil", 1, frames=3, base="none"):
        assert T.corridor_visible(lab, True)
        floor_rows = int((cls == S.FLOOR_CORRIDOR).any(axis=1).sum())
        for side, dx in ((1, -1), (2, 1)):
            ry, rx = np.nonzero(lab == side)
            assert ry.size > 0.8 * floor_rows
            n_bed += int((cls[ry, rx + dx] == S.ROW_BED).sum())
    assert n_bed > 100          # most of it against the bare soil of the row's bed
