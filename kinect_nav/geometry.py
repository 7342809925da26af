"""Camera geometry: intrinsics, Kinect raw disparity, registration, the paper's frame.

Frames and conventions (see shared/specs/recordings.md):

* Camera (optical) frame: x right, y down, z forward along the optical axis,
  metres; pixel (u, v) with u the column, v the row.
* The paper's frame ("world"): origin at the colour camera's optical centre,
  X to the left, Y forward, Z up, the floor at Z = -height_m once the mount's
  tilt and roll are removed.  Y is the optical axis's projection on the floor.
* Mount: start level and facing forward, tilt down about the left axis
  (positive = looking down), then roll about the tilted optical axis
  (positive = left side raised).

Depth maps are float32 metres along the optical axis, 0 = no reading.
Everything here is vectorised numpy; nothing loops over pixels in Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

# --------------------------------------------------------------------------- intrinsics


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (lens distortion ignored, as the spec says)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same camera at another resolution (e.g. OpenNI's 320x240)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy,
                          (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def pixel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) float32 arrays of shape (height, width)."""
        return _pixel_grid(self.width, self.height)

    def rays(self) -> np.ndarray:
        """Per-pixel camera-frame ray (x/z, y/z, 1), shape (H, W, 3), cached."""
        return _rays(self)


_GRID_CACHE: dict = {}
_RAY_CACHE: dict = {}


def _pixel_grid(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    key = (width, height)
    if key not in _GRID_CACHE:
        u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
        u.setflags(write=False)
        v.setflags(write=False)
        _GRID_CACHE[key] = (u, v)
    return _GRID_CACHE[key]


def _rays(intr: Intrinsics) -> np.ndarray:
    if intr not in _RAY_CACHE:
        u, v = intr.pixel_grid()
        r = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
        r = r.astype(np.float32)
        r.setflags(write=False)
        if len(_RAY_CACHE) > 16:
            _RAY_CACHE.clear()
        _RAY_CACHE[intr] = r
    return _RAY_CACHE[intr]


# --------------------------------------------------------------------------- Kinect v1 defaults

#: Default Kinect v1 IR (depth) camera intrinsics (recordings.md).
KINECT_DEPTH_INTRINSICS = Intrinsics(640, 480, 594.214, 591.041, 339.308, 242.739)
#: Default Kinect v1 colour camera intrinsics (recordings.md).
KINECT_COLOR_INTRINSICS = Intrinsics(640, 480, 529.215, 525.564, 328.943, 267.481)
#: The usual default for registered Kinect data (TUM layout without calibration).
TUM_DEFAULT_INTRINSICS = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)

#: Depth-to-colour extrinsics, P_rgb = R @ P_ir + t.  These are Nicolas Burrus'
#: published (R_b, T_b) inverted: his values map colour to IR (P_ir = R_b P_rgb + T_b),
#: so R = R_b^T and t = -R_b^T T_b.  The colour camera sits ~2 cm along the IR
#: camera's +x axis (image right), so a point's x in the colour frame is smaller.
BURRUS_R_B = np.array([[0.999846, 0.00126354, -0.0174872],
                       [-0.00147791, 0.999924, -0.0122514],
                       [0.0174704, 0.0122753, 0.999772]])
BURRUS_T_B = np.array([0.019985, -0.00074424, -0.010917])
KINECT_DEPTH_TO_COLOR_R = np.array([[0.999846, -0.001478, 0.017470],
                                    [0.001264, 0.999924, 0.012275],
                                    [-0.017487, -0.012251, 0.999772]])
KINECT_DEPTH_TO_COLOR_T = np.array([-0.019792, 0.000853, 0.011255])

#: libfreenect's raw disparity to metres: z = 1 / (raw * A + B).
DISPARITY_A = -0.0030711016
DISPARITY_B = 3.3309495161
RAW_NO_READING = 2047
MAX_DEPTH_M = 10.0


@dataclass(frozen=True)
class Extrinsics:
    """A rigid transform P_to = rotation @ P_from + translation (metres)."""

    rotation: tuple = field(default_factory=lambda: tuple(map(tuple, KINECT_DEPTH_TO_COLOR_R)))
    translation: tuple = field(default_factory=lambda: tuple(KINECT_DEPTH_TO_COLOR_T))

    @property
    def R(self) -> np.ndarray:
        return np.asarray(self.rotation, dtype=np.float64)

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self.translation, dtype=np.float64)

    @staticmethod
    def from_arrays(R: np.ndarray, t: np.ndarray) -> "Extrinsics":
        R = np.asarray(R, dtype=np.float64).reshape(3, 3)
        t = np.asarray(t, dtype=np.float64).reshape(3)
        return Extrinsics(tuple(map(tuple, R.tolist())), tuple(t.tolist()))

    def inverse(self) -> "Extrinsics":
        R = self.R
        return Extrinsics.from_arrays(R.T, -R.T @ self.t)


KINECT_DEPTH_TO_COLOR = Extrinsics()


def raw_to_metres(raw: np.ndarray) -> np.ndarray:
    """Kinect v1 11-bit raw disparity to z-depth in metres (float32, 0 = no reading).

    Uses libfreenect's z = 1 / (raw * -0.0030711016 + 3.3309495161).  2047 and any
    value whose formula gives no positive depth (raw >= ~1084) count as no reading.
    """
    raw = np.asarray(raw)
    denom = raw.astype(np.float32) * np.float32(DISPARITY_A) + np.float32(DISPARITY_B)
    valid = (raw < RAW_NO_READING) & (denom > 1e-6)
    out = np.zeros(raw.shape, dtype=np.float32)
    np.divide(np.float32(1.0), denom, out=out, where=valid)
    return out


def metres_to_raw(z: np.ndarray) -> np.ndarray:
    """Inverse of :func:`raw_to_metres`, rounded to the nearest raw step (uint16).

    No reading (z <= 0 or not finite) and depths the sensor cannot encode become 2047.
    """
    z = np.asarray(z, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    raw = np.full(z.shape, RAW_NO_READING, dtype=np.float64)
    raw[ok] = np.rint((1.0 / z[ok] - DISPARITY_B) / DISPARITY_A)
    raw[(raw < 0) | (raw >= RAW_NO_READING) | (z > MAX_DEPTH_M)] = RAW_NO_READING
    return raw.astype(np.uint16)


# --------------------------------------------------------------------------- registration


def register_depth(depth_ir_m: np.ndarray, depth_intr: Intrinsics, color_intr: Intrinsics,
                   depth_to_color: Extrinsics = KINECT_DEPTH_TO_COLOR, fill_holes: bool = True) -> np.ndarray:
    """Re-project a depth map from the IR camera onto the colour camera's pixel grid.

    Every valid IR pixel is back-projected, moved into the colour frame with
    ``P_rgb = R @ P_ir + t`` and projected with the colour intrinsics; where
    several land on one colour pixel the nearest wins (z-buffer).  With
    ``fill_holes``, one-pixel holes left by the resampling (the colour camera's
    focal length is shorter, so the cloud is slightly sparse) are filled with the
    nearest of their 3x3 neighbours' depths; larger gaps stay empty.
    Returns float32 z-depth in the colour frame, 0 = no reading.
    """
    depth_ir_m = np.asarray(depth_ir_m, dtype=np.float32)
    if depth_ir_m.shape != (depth_intr.height, depth_intr.width):
        raise ValueError(f"depth shape {depth_ir_m.shape} does not match intrinsics "
                         f"{depth_intr.width}x{depth_intr.height}")
    vs, us = np.nonzero(depth_ir_m > 0)
    z = depth_ir_m[vs, us]
    x = (us.astype(np.float32) - depth_intr.cx) / depth_intr.fx * z
    y = (vs.astype(np.float32) - depth_intr.cy) / depth_intr.fy * z
    P = np.stack([x, y, z]).astype(np.float64)
    Q = depth_to_color.R @ P + depth_to_color.t[:, None]
    zc = Q[2]
    front = zc > 1e-3
    uc = np.rint(Q[0, front] / zc[front] * color_intr.fx + color_intr.cx).astype(np.int64)
    vc = np.rint(Q[1, front] / zc[front] * color_intr.fy + color_intr.cy).astype(np.int64)
    zc = zc[front].astype(np.float32)
    inside = (uc >= 0) & (uc < color_intr.width) & (vc >= 0) & (vc < color_intr.height)
    idx = vc[inside] * color_intr.width + uc[inside]
    zc = zc[inside]
    out = np.full(color_intr.width * color_intr.height, np.inf, dtype=np.float32)
    np.minimum.at(out, idx, zc)  # z-buffer: the nearest point wins (fast ufunc.at since numpy 1.25)
    out[np.isinf(out)] = 0.0
    out = out.reshape(color_intr.height, color_intr.width)
    if fill_holes:
        out = _fill_small_holes(out)
    return out


def _fill_small_holes(depth: np.ndarray) -> np.ndarray:
    import cv2

    hole = depth == 0
    if not hole.any():
        return depth
    big = np.where(hole, np.float32(np.inf), depth)
    nearest = cv2.erode(big, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                        borderValue=float("inf"))
    valid_n = cv2.filter2D((~hole).astype(np.uint8), cv2.CV_16S, np.ones((3, 3), np.float32),
                           borderType=cv2.BORDER_CONSTANT)
    # fill only where most neighbours are valid: a resampling hole, not an edge or a real gap
    fill = hole & (valid_n >= 5) & np.isfinite(nearest)
    out = depth.copy()
    out[fill] = nearest[fill]
    return out


# --------------------------------------------------------------------------- mount and world frame


@dataclass(frozen=True)
class Mount:
    """How the sensor is mounted: the spec's height, tilt and roll."""

    height_m: float = 0.50
    tilt_down_deg: float = 0.0
    roll_deg: float = 0.0

    def camera_to_world(self) -> np.ndarray:
        """3x3 rotation taking camera-frame vectors (x right, y down, z forward)
        to the paper's frame (X left, Y forward, Z up)."""
        return _camera_to_world(self.tilt_down_deg, self.roll_deg)

    def world_to_camera(self) -> np.ndarray:
        return self.camera_to_world().T


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


#: camera (x right, y down, z fwd) -> sensor-level right-handed (right, fwd, up)
_CAM_TO_RFU = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: right-handed (right, fwd, up) -> paper (left, fwd, up)
_RFU_TO_PAPER = np.diag([-1.0, 1.0, 1.0])


_C2W: dict = {}


def _camera_to_world(tilt_down_deg: float, roll_deg: float) -> np.ndarray:
    """The rotation of :meth:`Mount.camera_to_world`, made once per pair of angles (read-only):
    the detector asks for it several times a frame.  (Keyed with the angles' signs: -0.0 and 0.0
    are equal keys but give matrices with differently signed zeros.)"""
    key = (tilt_down_deg, roll_deg, math.copysign(1.0, tilt_down_deg), math.copysign(1.0, roll_deg))
    got = _C2W.get(key)
    if got is None:
        if len(_C2W) > 256:
            _C2W.clear()
        got = _C2W[key] = _camera_to_world_made(tilt_down_deg, roll_deg)
    return got


def _camera_to_world_made(tilt_down_deg: float, roll_deg: float) -> np.ndarray:
    # In the right-handed (right, forward, up) frame: tilting down by t is a
    # rotation of -t about the right axis; rolling the left side up by r is a
    # rotation of +r about the (tilted) forward axis, composed intrinsically.
    R = _rot_x(-math.radians(tilt_down_deg)) @ _rot_y(math.radians(roll_deg))
    out = _RFU_TO_PAPER @ R @ _CAM_TO_RFU
    out.setflags(write=False)
    return out


def backproject(depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points (H, W, 3) float32 from z-depth; no-reading pixels give z = 0."""
    depth_m = np.asarray(depth_m, dtype=np.float32)
    return intr.rays() * depth_m[..., None]


def depth_to_world(depth_m: np.ndarray, intr: Intrinsics, mount: Mount) -> np.ndarray:
    """Points in the paper's frame (H, W, 3) float32; the floor is Z = -height_m.

    Pixels with no reading give (0, 0, 0); mask them with ``depth_m > 0``.
    """
    R = mount.camera_to_world().astype(np.float32)
    # (rays * z) @ R.T, computed as (rays @ R.T) * z to keep one (H, W, 3) temporary
    world = intr.rays() @ R.T
    world *= np.asarray(depth_m, dtype=np.float32)[..., None]
    return world


def world_heights(depth_m: np.ndarray, intr: Intrinsics, mount: Mount) -> np.ndarray:
    """Only the Z (up) coordinate of :func:`depth_to_world`, (H, W) float32: cheaper."""
    row = mount.camera_to_world()[2].astype(np.float32)
    rays = intr.rays()
    return (rays[..., 0] * row[0] + rays[..., 1] * row[1] + row[2]) * np.asarray(depth_m, dtype=np.float32)


def world_to_camera_points(points: np.ndarray, mount: Mount) -> np.ndarray:
    """Paper-frame points (..., 3) to camera-frame points (..., 3)."""
    return np.asarray(points, dtype=np.float64) @ mount.camera_to_world()


def project(points_cam: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera-frame points (..., 3) to pixel coordinates (u, v) and depth z."""
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = p[..., 0] / z * intr.fx + intr.cx
        v = p[..., 1] / z * intr.fy + intr.cy
    return u, v, z


def world_to_pixel(points_world: np.ndarray, intr: Intrinsics, mount: Mount):
    """Paper-frame points to (u, v, z_camera)."""
    return project(world_to_camera_points(points_world, mount), intr)


def pixels_to_floor(u: np.ndarray, v: np.ndarray, intr: Intrinsics, mount: Mount,
                    floor_z: Optional[float] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intersect the rays of pixels (u, v) with the floor plane Z = floor_z (default -height_m).

    Returns (X, Y, ok): the floor point in the paper's frame and whether the ray
    reaches the floor in front of the sensor (rays at or above the horizon do not).
    """
    fz = -mount.height_m if floor_z is None else floor_z
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    d = rays @ mount.camera_to_world().T
    dz = d[..., 2]
    ok = dz < -1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(ok, fz / dz, np.nan)
    X = d[..., 0] * s
    Y = d[..., 1] * s
    ok &= s > 0
    return X, Y, ok


def horizon_row(intr: Intrinsics, mount: Mount, u: float | None = None) -> float:
    """Image row (v) of the horizon at column u (default the centre): rows below it see the floor."""
    u = intr.cx if u is None else u
    # the ray (a, b, 1) is horizontal when its world Z is 0: R[2] . (a, b, 1) = 0
    r = mount.camera_to_world()[2]
    a = (u - intr.cx) / intr.fx
    if abs(r[1]) < 1e-12:
        return float("-inf") if r[0] * a + r[2] < 0 else float("inf")
    b = -(r[0] * a + r[2]) / r[1]
    return float(b * intr.fy + intr.cy)


# --------------------------------------------------------------------------- floor plane helpers


def mount_from_floor_plane(normal_cam: np.ndarray, d: float) -> Mount:
    """Mount (height, tilt, roll) from a floor plane n . p + d = 0 in camera coordinates.

    ``normal_cam`` need not be unit length; its sign is fixed so that it points up
    (toward the camera's -y).  The inverse of the composition in :class:`Mount`.
    """
    n = np.asarray(normal_cam, dtype=np.float64)
    norm = np.linalg.norm(n)
    n, d = n / norm, d / norm
    if n[1] > 0:  # up is -y in the camera frame
        n, d = -n, -d
    height = abs(d)
    # world up in camera coords = (camera_to_world)^T row for Z = R[2]:
    #   up_cam = (-cos(t) sin(r), -cos(t) cos(r), -sin(t))   [row Z of _camera_to_world]
    tilt = math.degrees(math.asin(max(-1.0, min(1.0, -n[2]))))
    roll = math.degrees(math.atan2(-n[0], -n[1]))
    return Mount(height_m=float(height), tilt_down_deg=float(tilt), roll_deg=float(roll))


def gravity_to_tilt_roll(gravity_cam: np.ndarray) -> tuple[float, float]:
    """Tilt and roll (degrees) from the direction of gravity in camera coordinates.

    ``gravity_cam`` is the downward direction (what an accelerometer at rest
    reports with its sign flipped: a resting accelerometer measures +1 g upward).
    """
    g = -np.asarray(gravity_cam, dtype=np.float64)  # up
    m = mount_from_floor_plane(g, -1.0)
    return m.tilt_down_deg, m.roll_deg
