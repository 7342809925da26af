import math

import numpy as np
import pytest

from kinect_nav.geometry import (
    BURRUS_R_B,
    BURRUS_T_B,
    KINECT_COLOR_INTRINSICS,
    KINECT_DEPTH_INTRINSICS,
    KINECT_DEPTH_TO_COLOR,
    KINECT_DEPTH_TO_COLOR_R,
    KINECT_DEPTH_TO_COLOR_T,
    TUM_DEFAULT_INTRINSICS,
    Extrinsics,
    Intrinsics,
    Mount,
    backproject,
    depth_to_world,
    gravity_to_tilt_roll,
    horizon_row,
    metres_to_raw,
    mount_from_floor_plane,
    pixels_to_floor,
    project,
    raw_to_metres,
    register_depth,
    world_heights,
    world_to_pixel,
)


def test_default_extrinsics_are_burrus_inverted():
    R = BURRUS_R_B.T
    t = -BURRUS_R_B.T @ BURRUS_T_B
    assert np.allclose(R, KINECT_DEPTH_TO_COLOR_R, atol=2e-6)
    assert np.allclose(t, KINECT_DEPTH_TO_COLOR_T, atol=2e-6)
    # the colour camera sits ~2 cm along the IR camera's +x: the IR origin is at x = -2 cm in colour coords
    assert -0.021 < KINECT_DEPTH_TO_COLOR.t[0] < -0.019


def test_raw_disparity_formula_and_no_reading():
    raw = np.array([0, 600, 800, 1000, 2047], dtype=np.uint16)
    z = raw_to_metres(raw)
    expected = 1.0 / (raw[:4] * -0.0030711016 + 3.3309495161)
    assert np.allclose(z[:4], expected, rtol=1e-6)
    assert z[4] == 0.0
    assert raw_to_metres(np.array([1100]))[0] == 0.0  # formula gives no positive depth


def test_metres_to_raw_round_trip():
    raw = np.arange(300, 1040, dtype=np.uint16)
    assert np.array_equal(metres_to_raw(raw_to_metres(raw)), raw)
    assert metres_to_raw(np.array([0.0, np.nan, 50.0])).tolist() == [2047, 2047, 2047]


@pytest.mark.parametrize("tilt, roll", [(0, 0), (15, 0), (0, 8), (22, -6), (-5, 3)])
def test_mount_rotation_conventions(tilt, roll):
    m = Mount(0.5, tilt, roll)
    C = m.camera_to_world()
    assert np.allclose(C @ C.T, np.eye(3), atol=1e-12)
    fwd = C @ [0, 0, 1]
    # the optical axis points forward (+Y), down by the tilt, with no X component
    assert abs(fwd[0]) < 1e-12 and math.isclose(math.degrees(math.asin(-fwd[2])), tilt, abs_tol=1e-9)
    left = C @ [-1, 0, 0]
    # positive roll raises the left side
    assert math.copysign(1, left[2]) == math.copysign(1, roll) or roll == 0
    # inverse: the floor plane gives the mount back
    got = mount_from_floor_plane(C[2], 0.5)
    assert (got.height_m, got.tilt_down_deg, got.roll_deg) == pytest.approx((0.5, tilt, roll), abs=1e-9)


def test_level_axes():
    C = Mount().camera_to_world()
    assert np.allclose(C @ [1, 0, 0], [-1, 0, 0])  # image right = -X (X is left)
    assert np.allclose(C @ [0, 1, 0], [0, 0, -1])  # image down = -Z
    assert np.allclose(C @ [0, 0, 1], [0, 1, 0])   # optical axis = +Y


def render_floor(intr, mount):
    """Analytic z-depth of the floor plane (0 where the ray misses it)."""
    u, v = intr.pixel_grid()
    X, Y, ok = pixels_to_floor(u, v, intr, mount)
    pts = np.stack([X, Y, np.full_like(X, -mount.height_m)], -1)
    cam = pts @ mount.camera_to_world()
    z = np.where(ok, cam[..., 2], 0.0)
    z[z > 8.0] = 0.0  # beyond the sensor's range
    return z.astype(np.float32)


@pytest.mark.parametrize("mount", [Mount(0.5, 0, 0), Mount(0.62, 18, 0), Mount(0.45, 9, -7)])
def test_synthetic_floor_recovered_exactly(mount):
    intr = KINECT_COLOR_INTRINSICS
    z = render_floor(intr, mount)
    valid = z > 0
    assert valid.mean() > 0.3
    Z = world_heights(z, intr, mount)
    assert np.allclose(Z[valid], -mount.height_m, atol=2e-4)
    W = depth_to_world(z, intr, mount)
    assert np.allclose(W[..., 2][valid], -mount.height_m, atol=2e-4)
    # fit the plane in camera coordinates and recover the mount
    P = backproject(z, intr)[valid].astype(np.float64)
    c = P.mean(0)
    n = np.linalg.eigh(np.cov((P - c).T))[1][:, 0]  # smallest-variance direction
    got = mount_from_floor_plane(n, -n @ c)
    assert got.height_m == pytest.approx(mount.height_m, abs=1e-4)
    assert got.tilt_down_deg == pytest.approx(mount.tilt_down_deg, abs=1e-3)
    assert got.roll_deg == pytest.approx(mount.roll_deg, abs=1e-3)


def test_project_backproject_round_trip():
    intr = TUM_DEFAULT_INTRINSICS
    rng = np.random.default_rng(1)
    z = rng.uniform(0.5, 5, (intr.height, intr.width)).astype(np.float32)
    P = backproject(z, intr)
    u, v, zz = project(P, intr)
    uu, vv = intr.pixel_grid()
    assert np.allclose(u, uu, atol=1e-3) and np.allclose(v, vv, atol=1e-3) and np.allclose(zz, z)


def test_floor_projection_round_trip_and_horizon():
    intr, mount = KINECT_COLOR_INTRINSICS, Mount(0.5, 12, 4)
    u = np.array([10.0, 320, 600, 320])
    v = np.array([470.0, 400, 300, 0])
    X, Y, ok = pixels_to_floor(u, v, intr, mount)
    assert ok[:3].all() and not ok[3]
    uu, vv, zz = world_to_pixel(np.stack([X[:3], Y[:3], np.full(3, -0.5)], -1), intr, mount)
    assert np.allclose(uu, u[:3]) and np.allclose(vv, v[:3]) and (zz > 0).all()
    # a level sensor's horizon is the row of the principal point
    assert horizon_row(intr, Mount()) == pytest.approx(intr.cy)
    assert horizon_row(intr, Mount(0.5, 10, 0)) < intr.cy  # looking down moves the horizon up


def test_floor_left_is_positive_x():
    intr, mount = KINECT_COLOR_INTRINSICS, Mount()
    X, Y, ok = pixels_to_floor(np.array([50.0, 600.0]), np.array([450.0, 450.0]), intr, mount)
    assert ok.all() and X[0] > 0 > X[1]  # image left is +X


def test_registration_of_a_plane():
    """A fronto-parallel wall seen by the IR camera lands, in the colour image, at the
    depth the extrinsics predict and shifted the way the baseline says."""
    di, ci = KINECT_DEPTH_INTRINSICS, KINECT_COLOR_INTRINSICS
    z = np.zeros((480, 640), np.float32)
    z[100:380, 200:440] = 2.0
    reg = register_depth(z, di, ci, KINECT_DEPTH_TO_COLOR)
    assert reg.shape == (480, 640)
    ys, xs = np.nonzero(reg > 0)
    # expected colour-image position of the patch's centre
    uc, vc = 319.5, 239.5
    P = np.array([(uc - di.cx) / di.fx * 2, (vc - di.cy) / di.fy * 2, 2.0])
    Q = KINECT_DEPTH_TO_COLOR.R @ P + KINECT_DEPTH_TO_COLOR.t
    eu = Q[0] / Q[2] * ci.fx + ci.cx
    assert abs(xs.mean() - eu) < 1.5
    assert np.median(reg[reg > 0]) == pytest.approx(Q[2], abs=0.01)
    # hole-free interior (resampling holes filled)
    inner = reg[ys.min() + 3: ys.max() - 3, xs.min() + 3: xs.max() - 3]
    assert (inner > 0).all()
    # identity extrinsics and equal intrinsics leave the map unchanged
    same = register_depth(z, di, di, Extrinsics.from_arrays(np.eye(3), np.zeros(3)))
    assert np.array_equal(same, z)


def test_gravity_gives_tilt_and_roll():
    m = Mount(0.5, 14, -5)
    down = -m.camera_to_world()[2]
    t, r = gravity_to_tilt_roll(down)
    assert t == pytest.approx(14) and r == pytest.approx(-5)


def test_intrinsics_scaled():
    s = KINECT_COLOR_INTRINSICS.scaled(320, 240)
    assert s.fx == pytest.approx(KINECT_COLOR_INTRINSICS.fx / 2)
    assert (s.width, s.height) == (320, 240)
