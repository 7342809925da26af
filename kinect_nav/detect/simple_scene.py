"""A small analytic corridor scene, for the detector's unit tests and quick checks.

Not the project's synthetic greenhouse (``kinect-nav synth``): a flat floor, two
plant rows as vertical walls of foliage colour, a far wall, all ray-cast
exactly with :mod:`kinect_nav.geometry`, so that the true heading, offset and
edge pixels are known in closed form.  Optional: a gap in the Canny edge
(a floor-coloured stripe across the left row's base), a hard shadow across the
floor, an obstacle or an end wall, mild texture noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Intrinsics, Mount


@dataclass(frozen=True)
class SimpleScene:
    width_m: float = 0.9
    heading_rad: float = 0.0        # corridor direction relative to the sensor (recordings.md sign)
    offset_m: float = 0.0           # corridor centre X at Y = 0 (recordings.md sign)
    row_height_m: float = 1.2
    end_y_m: float = 30.0           # far wall distance along the corridor
    floor_rgb: tuple = (150, 130, 110)
    plant_rgb: tuple = (50, 120, 40)
    sky_rgb: tuple = (200, 210, 220)
    noise: float = 4.0
    shadow: bool = False            # a hard shadow over the right half of the image's floor
    shadow_factor: float = 0.35
    gap_rows: tuple | None = None   # image rows (lo, hi) where the left edge contrast vanishes
    obstacle_y_m: float | None = None  # a box filling the corridor at this distance
    foil_m: float = 0.0             # a strip of ground foil this wide at floor height between path and each row
    foil_rgb: tuple = (235, 235, 232)
    stem_spacing_m: float = 0.0     # with foil: plant stems (3 cm) standing on the foil's middle at this spacing
    seed: int = 0


def render(scene: SimpleScene, intr: Intrinsics = TUM_DEFAULT_INTRINSICS, mount: Mount = Mount()):
    """(rgb uint8 HxWx3, depth float32 metres, truth label map uint8 0/1/2)."""
    u, v = intr.pixel_grid()
    rays_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1).astype(np.float64)
    R = mount.camera_to_world()
    d = rays_cam @ R.T                      # world direction per pixel (camera z = 1 scaling)
    # corridor frame: rotate world by -heading so the corridor runs along +Y'
    ch, sh = math.cos(scene.heading_rad), math.sin(scene.heading_rad)
    # corridor direction in world: (sin h, cos h) in (X, Y): positive heading = far end to the left (+X)
    # lateral coordinate of a world point (X, Y): distance to the left of the centre line
    def lateral(X, Y):
        return (X - scene.offset_m) * ch - Y * sh

    def along(X, Y):
        return (X - scene.offset_m) * sh + Y * ch

    h = mount.height_m
    dz = d[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(dz < -1e-9, -h / dz, np.inf)
    dl = d[..., 0] * ch - d[..., 1] * sh           # lateral rate along the ray
    lat0 = lateral(0.0, 0.0)
    half = scene.width_m / 2 + scene.foil_m      # the rows stand beyond the foil
    with np.errstate(divide="ignore", invalid="ignore"):
        t_left = np.where(dl > 1e-12, (half - lat0) / dl, np.inf)
        t_right = np.where(dl < -1e-12, (-half - lat0) / dl, np.inf)
    t_wall = np.minimum(t_left, t_right)
    z_wall = dz * t_wall
    wall_ok = np.isfinite(t_wall) & (z_wall <= -h + scene.row_height_m)
    t_wall = np.where(wall_ok, t_wall, np.inf)
    da = d[..., 0] * sh + d[..., 1] * ch
    with np.errstate(divide="ignore", invalid="ignore"):
        t_end = np.where(da > 1e-12, (scene.end_y_m - along(0.0, 0.0)) / da, np.inf)
    t_end = np.where(dz * t_end >= -h, t_end, np.inf)
    t_obs = np.full(u.shape, np.inf)
    if scene.obstacle_y_m is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t_obs = np.where(da > 1e-12, (scene.obstacle_y_m - along(0.0, 0.0)) / da, np.inf)
        t_obs = np.where(dz * t_obs <= -h + 1.0, t_obs, np.inf)
    t_stem = np.full(u.shape, np.inf)
    if scene.foil_m > 0 and scene.stem_spacing_m > 0:
        for side in (1.0, -1.0):
            at = side * (scene.width_m / 2 + 0.5 * scene.foil_m)
            with np.errstate(divide="ignore", invalid="ignore"):
                ts = np.where(np.abs(dl) > 1e-12, (at - lat0) / dl, np.inf)
            ts = np.where(ts > 0, ts, np.inf)
            with np.errstate(invalid="ignore"):   # rays parallel to the stems' plane: inf * 0
                a_ = along(d[..., 0] * ts, d[..., 1] * ts)
                ok = (np.mod(a_, scene.stem_spacing_m) < 0.03) & (dz * ts <= -h + scene.row_height_m) & \
                    (dz * ts >= -h)
            t_stem = np.minimum(t_stem, np.where(ok, ts, np.inf))
    t_all = np.stack([t_floor, t_wall, t_end, t_obs, t_stem])
    what = np.argmin(t_all, axis=0)
    t = np.min(t_all, axis=0)
    rng = np.random.default_rng(scene.seed)
    rgb = np.empty(u.shape + (3,), np.float32)
    rgb[:] = scene.sky_rgb
    floor = (what == 0) & np.isfinite(t)
    rgb[floor] = scene.floor_rgb
    plant = what == 1
    tex = rng.normal(0, 1, u.shape)
    rgb[plant] = np.array(scene.plant_rgb, np.float32)
    rgb[plant] *= (1 + 0.25 * np.sign(np.sin(u[plant] * 0.7 + v[plant] * 0.3)))[:, None]
    rgb[(what == 2) & np.isfinite(t)] = (120, 120, 125)
    rgb[(what == 3) & np.isfinite(t)] = (40, 60, 160)
    rgb[(what == 4) & np.isfinite(t)] = (60, 90, 40)
    X = d[..., 0] * t
    Y = d[..., 1] * t
    path = floor & (np.abs(lateral(X, Y)) < scene.width_m / 2)
    if scene.foil_m > 0:
        rgb[floor & ~path] = scene.foil_rgb
    if scene.gap_rows is not None:
        lo, hi = scene.gap_rows
        band = (v >= lo) & (v <= hi) & plant & (lateral(X, Y) > 0)
        rgb[band] = scene.floor_rgb
    if scene.shadow:
        sh_mask = floor & (u > intr.width * 0.55)
        rgb[sh_mask] *= scene.shadow_factor
    rgb += tex[..., None] * scene.noise
    rgb = np.clip(rgb, 0, 255).astype(np.uint8)
    depth = (t * 1.0).astype(np.float32)  # rays have camera z = 1, so t is the z-depth
    depth[~np.isfinite(depth) | (depth > 8.0)] = 0.0
    # truth: floor pixels whose right (left) neighbour is the left (right) row wall
    truth = np.zeros(u.shape, np.uint8)
    lat = lateral(X, Y)
    if scene.foil_m > 0:   # the edges are the path's: path pixels next to foil
        is_left_wall = ~path & (lat > 0)
        is_right_wall = ~path & (lat < 0)
        floor = path
    else:
        is_left_wall = plant & (lat > 0)
        is_right_wall = plant & (lat < 0)
    truth[:, 1:][floor[:, 1:] & is_left_wall[:, :-1]] = 1
    truth[:, :-1][floor[:, :-1] & is_right_wall[:, 1:]] = 2
    return rgb, depth, truth
