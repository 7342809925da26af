"""Stages 1, 2, 11 of the detector: valid points, corridor candidates, floor plane, colour space."""


import numpy as np
import pytest

from kinect_nav.detect.candidates import (corridor_candidates, fit_floor_plane, floor_residual, height_factor,
                                          world_factors)
from kinect_nav.detect.colorspace import GREY_CODE, quant_channels
from kinect_nav.detect.points import valid_points
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount, world_heights


def test_valid_points_range_inclusive_and_no_reading():
    d = np.array([[0.0, 1.19, 1.2, 2.0], [3.8, 3.81, np.nan, np.inf]], np.float32)
    v = valid_points(d, 1.2, 3.8)
    assert v.tolist() == [[False, False, True, True], [True, False, False, False]]


@pytest.mark.parametrize("mount", [Mount(), Mount(0.7, 12.0, 0.0), Mount(0.4, 5.0, 8.0)])
def test_candidates_are_the_floor_pixels_in_range(mount):
    intr = TUM_DEFAULT_INTRINSICS
    rgb, depth, truth = render(SimpleScene(noise=0.0), intr, mount)
    valid = valid_points(depth, 1.2, 3.8)
    cand = corridor_candidates(depth, valid, intr, mount, 0.1)
    z = world_heights(depth, intr, mount)
    # every candidate is within the tolerance of the floor, every in-range floor pixel is a candidate
    assert np.all(np.abs(z[cand] + mount.height_m) <= 0.1 + 1e-4)
    floor = valid & (np.abs(z + mount.height_m) < 1e-3)
    assert floor.sum() > 5000
    assert np.all(cand[floor])
    # and a wall pixel well above the floor is not
    assert not np.any(cand & (z > -mount.height_m + 0.2))


def test_height_factor_matches_world_heights():
    intr = TUM_DEFAULT_INTRINSICS.scaled(320, 240)
    m = Mount(0.6, 10.0, -3.0)
    d = np.random.default_rng(0).uniform(0.5, 4, (240, 320)).astype(np.float32)
    np.testing.assert_allclose(height_factor(intr, m) * d, world_heights(d, intr, m), rtol=1e-5, atol=1e-5)
    w = world_factors(intr, m)
    assert w.shape == (3, 240, 320)
    np.testing.assert_allclose(w[2] * d, world_heights(d, intr, m), rtol=1e-5, atol=1e-5)


def test_floor_plane_fit_recovers_a_mount_error():
    # the sensor really is 0.55 m high and tilted 3 deg more than calibrated
    intr = TUM_DEFAULT_INTRINSICS
    true_m = Mount(0.55, 3.0, 0.0)
    rgb, depth, truth = render(SimpleScene(noise=0.0), intr, true_m)
    calib_m = Mount(0.5, 0.0, 0.0)
    valid = valid_points(depth, 1.2, 3.8)
    cand = corridor_candidates(depth, valid, intr, calib_m, 0.15)
    plane = fit_floor_plane(depth, cand, intr, calib_m)
    assert plane != (0.0, 0.0, -0.5)
    r = floor_residual(depth, intr, calib_m, plane)
    floor = valid & (truth == 0) & cand
    assert np.median(np.abs(r[floor])) < 0.01


def test_a_row_of_trays_on_one_side_does_not_tilt_the_floor():
    """Seedling trays (5 cm high) along the right half of the path, 1.2-3.5 m ahead: their tops
    lie within the candidates' 10 cm of the floor.  The plane is the floor's, not one rolled
    toward the trays (a tenth of the candidates): the floor under the sensor within 5 mm, its
    slopes within 0.2 %."""
    intr = TUM_DEFAULT_INTRINSICS
    m = Mount(0.5, 8.0, 0.0)
    rgb, depth, truth = render(SimpleScene(width_m=1.2, noise=0.0), intr, m)
    u, v = intr.pixel_grid()
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1) @ m.camera_to_world().T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (0.05 - m.height_m) / rays[..., 2]          # camera depth where the ray meets the trays' top
    X, Y = t * rays[..., 0], t * rays[..., 1]
    top = (t > 0) & (X > -0.6) & (X < -0.1) & (Y > 1.2) & (Y < 3.5) & (t < depth)
    depth = np.where(top, t, depth).astype(np.float32)
    valid = valid_points(depth, 0.5, 5.0)
    cand = corridor_candidates(depth, valid, intr, m, 0.1)
    assert np.count_nonzero(cand & top) > 0.1 * np.count_nonzero(cand)
    a, b, c = fit_floor_plane(depth, cand, intr, m)
    assert abs(a) < 0.002 and abs(b) < 0.002
    assert abs(c + m.height_m) < 0.005


def test_floor_plane_fit_falls_back_without_support():
    intr = TUM_DEFAULT_INTRINSICS.scaled(64, 48)
    d = np.zeros((48, 64), np.float32)
    assert fit_floor_plane(d, d > 0, intr, Mount()) == (0.0, 0.0, -0.5)


def test_chroma_is_invariant_to_illumination_scaling():
    rng = np.random.default_rng(3)
    rgb = rng.integers(100, 250, (20, 30, 3)).astype(np.float32)
    bright = quant_channels(rgb.astype(np.uint8), "chroma", 0.0)
    dark = quant_channels((rgb * 0.5).astype(np.uint8), "chroma", 0.0)
    # a shadow halving the light moves chromaticity by a few units (dark offset, rounding)
    diff = np.abs(bright[..., :2].astype(int) - dark[..., :2])
    assert diff.mean() < 4 and diff.max() <= 12
    # whereas the paper's RGB values differ by ~70 %
    assert np.abs(quant_channels(rgb.astype(np.uint8), "rgb").astype(int) - (rgb * 0.3).astype(np.uint8)).max() > 100


def test_chroma_grey_point_and_channels():
    grey = np.full((1, 1, 3), 128, np.uint8)
    q = quant_channels(grey, "chroma", 0.25)
    assert abs(int(q[0, 0, 0]) - GREY_CODE) <= 1 and abs(int(q[0, 0, 1]) - GREY_CODE) <= 1
    assert q[0, 0, 2] == 32  # 128 * 0.25
    green = quant_channels(np.array([[[40, 160, 40]]], np.uint8), "chroma")
    assert green[0, 0, 1] > green[0, 0, 0]
    with pytest.raises(ValueError):
        quant_channels(grey, "hsv")


def test_the_blocked_test_reads_the_floor_within_depth_range_only():
    """Two edge lines that converge and cross near the vanishing point (a fraction of a degree
    off) are not a blocked corridor: only the floor within BLOCKED_RANGE_M counts."""
    from kinect_nav.detect.bridge import ImageLine
    from kinect_nav.detect.stages.finish import corridor_blocked
    off = np.zeros((200, 320), bool)
    # the lines meet at row 120 (col 300) and are crossed above it
    left = ImageLine(-0.9, 300.0 + 0.9 * 120, 100, 100, 60, 479, 0.5)
    right = ImageLine(0.9, 300.0 - 0.9 * 120, 100, 100, 60, 479, 0.5)
    assert corridor_blocked(off, left, right, 40, 2) > 0.0
    assert corridor_blocked(off, left, right, 40, 2, far_row=140.0) == 0.0
