"""The foot of the rows' faces from depth (kinect_nav/detect/footpoints.py)."""

import dataclasses

import numpy as np

from kinect_nav.config import Config
from kinect_nav.detect.candidates import world_factors
from kinect_nav.detect.detector import Detector
from kinect_nav.detect.edges import side_boundaries
from kinect_nav.detect.footpoints import face_foot_points
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
from kinect_nav.recordings.calibration import Calibration


def _truth_col(truth, lab):
    col = np.full(truth.shape[0], -1.0)
    r, c = np.nonzero(truth == lab)
    col[r] = c
    return col


def test_foot_points_lie_on_the_true_edge_where_the_height_boundary_does_not():
    intr, mount = TUM_DEFAULT_INTRINSICS, Mount()
    rgb, depth, truth = render(SimpleScene(width_m=0.8, heading_rad=0.05, noise=0.0), intr, mount)
    F = world_factors(intr, mount)
    height = (F[2] * depth + np.float32(mount.height_m)).astype(np.float32)
    floor = (depth > 0) & (np.abs(height) <= 0.02)
    bl, br = side_boundaries(floor)
    centre = intr.width // 2
    bl[:, centre:] = False
    br[:, :centre] = False
    for bmap, side, lab in ((bl, "left", 1), (br, "right", 2)):
        tc = _truth_col(truth, lab)
        # the floor-height boundary lies outward of the true edge (on the face)
        ri, ci = np.nonzero(bmap)
        ok = tc[ri] >= 0
        outward = (tc[ri[ok]] - ci[ok]) if side == "left" else (ci[ok] - tc[ri[ok]])
        assert np.mean(outward) > 2.0
        v, u = face_foot_points(depth, height, bmap, side, intr, mount, (0.0, 0.0, -mount.height_m),
                                0.02, 0.12)
        assert v.size > 50
        rows = np.rint(v).astype(int)
        ok = (rows >= 0) & (rows < truth.shape[0])
        ok &= tc[np.clip(rows, 0, truth.shape[0] - 1)] >= 0
        err = np.abs(u[ok] - tc[rows[ok]])
        assert ok.sum() > 50
        assert np.median(err) <= 1.0
        assert np.percentile(err, 90) <= 2.0


def test_foot_points_ignore_high_points():
    intr, mount = TUM_DEFAULT_INTRINSICS, Mount()
    _, depth, _ = render(SimpleScene(noise=0.0), intr, mount)
    F = world_factors(intr, mount)
    height = (F[2] * depth + np.float32(mount.height_m)).astype(np.float32)
    floor = (depth > 0) & (np.abs(height) <= 0.02)
    bl, _ = side_boundaries(floor)
    bl[:, intr.width // 2:] = False
    v, _ = face_foot_points(depth, height, bl, "left", intr, mount, (0.0, 0.0, -mount.height_m),
                            0.02, 0.12)
    assert v.size > 0
    # nothing below 0.5 m is "face" when the face is only allowed to start above it
    v2, _ = face_foot_points(depth, height, bl, "left", intr, mount, (0.0, 0.0, -mount.height_m),
                             0.5, 0.6)
    assert v2.size == 0


def test_detector_finds_the_edge_where_floor_and_face_have_the_same_colour():
    """Concrete against a bag face of nearly its colour: only depth marks the edge's foot."""
    intr, mount = TUM_DEFAULT_INTRINSICS, Mount()
    scene = SimpleScene(width_m=0.9, floor_rgb=(150, 135, 115), plant_rgb=(150, 138, 120), noise=2.0,
                        row_height_m=0.25)
    rgb, depth, truth = render(scene, intr, mount)
    calib = Calibration(intr, mount)

    def precision(cfg):
        det = Detector(cfg, calib).detect(rgb, depth)
        good = total = 0
        for lab in (1, 2):
            tc = _truth_col(truth, lab)
            r, c = np.nonzero(det.edges == lab)
            ok = tc[r] >= 0
            good += int(np.sum(np.abs(c[ok] - tc[r[ok]]) <= 3))
            total += int(r.size)
        return good / max(total, 1), det

    base = Config().detect
    p_on, det = precision(base)
    p_off, _ = precision(dataclasses.replace(base, foot_points=False))
    assert det.left_seen
    assert p_on >= 0.8
    assert p_on > p_off + 0.1


def test_depth_holes_that_split_the_floor_do_not_lose_an_edge():
    """A band without depth along the corridor cuts the floor-height region in two: the
    piece along the other edge still belongs to the corridor (candidates_in_region)."""
    intr, mount = TUM_DEFAULT_INTRINSICS, Mount()
    rgb, depth, truth = render(SimpleScene(width_m=0.9, noise=2.0), intr, mount)
    depth = depth.copy()
    tc = _truth_col(truth, 1)
    tr = _truth_col(truth, 2)
    rows = np.flatnonzero((tc >= 0) & (tr >= 0))
    for r in rows:   # a 20 px stripe without depth along the middle of the corridor, over every row
        c = int(0.5 * (tc[r] + tr[r])) - 10
        depth[r, c: c + 20] = 0.0
    depth[: rows.min(), :] = 0.0
    calib = Calibration(intr, mount)
    base = dataclasses.replace(Config().detect, verify=False)   # the proposal stage on its own
    on = Detector(base, calib).detect(rgb, depth)
    off = Detector(dataclasses.replace(base, candidates_in_region=False), calib).detect(rgb, depth)
    assert on.left_seen and on.right_seen
    assert not (off.left_seen and off.right_seen)


