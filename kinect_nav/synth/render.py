"""Per-frame renderer: ray-casts the analytic surfaces and rasterises the polygons.

For a camera (origin and camera-to-world rotation in the greenhouse frame, and
pinhole intrinsics) :func:`render` returns per pixel the camera z-depth of the
first surface hit (``inf`` where the ray escapes, i.e. the sky), what it is
(``scene`` class codes), linear RGB radiance (if asked) and the quantities the
sensor model needs (IR reflectivity, specularity, direct sunlight).

Analytic surfaces are intersected for every pixel at once (each is a plane,
box or cylinder: one vectorised expression).  Leaves and other small parts are
convex polygons drawn far-to-near with ``cv2.fillConvexPoly`` into an ID buffer
(painter's order); each polygon's depth is exact per pixel because 1/z is affine
in the image for a planar polygon.  The nearer of the two wins per pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import cv2
import numpy as np

from kinect_nav.geometry import Intrinsics
from kinect_nav.synth import scene as S
from kinect_nav.synth.textures import sky_colour

INF = np.float32(np.inf)


@dataclass
class Lighting:
    ambient: np.ndarray      # (3,) irradiance from the sky (diffuse)
    sun: np.ndarray          # (3,) direct sun irradiance (0 for diffuse light)
    sun_dir: np.ndarray      # (3,) unit vector toward the sun (world)
    cloud: float
    sky: float = 1.0         # what the sky and the landscape outside the glass give (night: little)
    glare: np.ndarray = field(default_factory=lambda: np.full(3, 0.25, np.float32))  # the roof glass's own light
    haze: Optional[np.ndarray] = None  # (3,) the colour of the distance haze (None: grey, at the ambient's mean)


#: light "lamps": what of the lamps' light reaches the scene as soft light (many lamps, the roof
#: and the leaves throwing it back) and as light straight from above (the nearest lamps: the
#: rows' canopies shade their feet), and what the night sky outside the glass gives
LAMP_AMBIENT = 0.8
LAMP_DIRECT = 1.1
NIGHT_SKY = 0.04


def lighting_for(p: S.SceneParams) -> Lighting:
    e, a = math.radians(p.sun_elev_deg), math.radians(p.sun_azim_deg)
    sd = np.array([math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), math.sin(e)], np.float32)
    warm = np.array([1.0 + p.warmth, 1.0, 1.0 - p.warmth], np.float32)
    if p.light == "sun":
        return Lighting(np.array([0.55, 0.6, 0.7], np.float32), 2.6 * warm, sd, 0.1)
    if p.light == "overcast":
        return Lighting(np.array([1.0, 1.0, 1.02], np.float32), 0.0 * warm, sd, 0.9)
    if p.light == "lamps":
        lamp = np.asarray(p.lamp_rgb, np.float32)
        return Lighting(LAMP_AMBIENT * lamp, LAMP_DIRECT * lamp, sd, 1.0, sky=NIGHT_SKY, glare=0.12 * lamp,
                        haze=0.25 * LAMP_AMBIENT * lamp)
    # late-afternoon diffuse light: mostly sky, a weak low sun, warm
    return Lighting(0.8 * warm * np.array([1.0, 0.98, 0.95], np.float32), 0.25 * warm, sd, 0.6)


@dataclass
class Render:
    z: np.ndarray          # (H, W) float32 camera z-depth, inf = nothing (sky / out of range)
    cls: np.ndarray        # (H, W) uint8 class codes (scene.*)
    rgb: np.ndarray | None  # (H, W, 3) float32 linear radiance
    ir: np.ndarray         # (H, W) float32 IR reflectivity 0..1 (0 = glass: no depth reading)
    gloss: np.ndarray      # (H, W) float32 specularity 0..1
    sunlit: np.ndarray     # (H, W) float32 direct sun on the surface 0..1
    world: tuple           # (X, Y, Z) (H, W) float32 world point of the hit (undefined where z = inf)


def _noise(scene: S.Scene, a: np.ndarray, b: np.ndarray, scale: float) -> np.ndarray:
    """Tileable scalar noise sampled at world coordinates (nearest texel)."""
    t = scene.noise_tex
    n = t.shape[0]
    i = np.mod((a / scale).astype(np.int64), n)
    j = np.mod((b / scale).astype(np.int64), n)
    return t[j, i]


def sun_visibility(scene: S.Scene, P: np.ndarray, light: Lighting) -> np.ndarray:
    """Fraction of direct sun reaching world points P (N, 3): shadows of the rows and roof."""
    n = P.shape[0]
    vis = np.ones(n, np.float32)
    if float(light.sun.max()) <= 0 or n == 0:
        return vis
    s = light.sun_dir
    X, Y, Z = P[:, 0], P[:, 1], P[:, 2]
    for side in (1, -1):
        sx = s[0] * side
        if sx <= 1e-3:
            continue
        face = side * (scene.base_x + 0.05)
        t = (face - X) / s[0]
        ok = t > 0
        yh = Y + t * s[1]
        zh = Z + t * s[2]
        canopy = scene.lookup(scene.canopy_height[side], yh)
        # ragged canopy outline and sun flecks through it
        nz = _noise(scene, yh, zh, 0.03)
        canopy = canopy + 0.12 * nz
        shadow = ok & (zh < canopy) & (nz < 0.55)
        vis = np.where(shadow, vis * np.float32(0.08), vis)
        # inside the row itself
        inside = (X * side) > (scene.base_x + 0.1)
        vis = np.where(inside & (Z < scene.lookup(scene.canopy_height[side], Y)), vis * 0.3, vis)
    # roof structure: trusses across, gutters along, glazing bars
    if s[2] > 0.05:
        zr = scene.params.roof_height
        k = (zr - Z) / s[2]
        xr = X + k * s[0]
        yr = Y + k * s[1]
        truss = np.mod(yr, 4.0) < 0.18
        gutter = np.mod(xr + 1.0, 3.2) < 0.22
        bars = np.mod(xr, 0.8) < 0.04
        vis = vis * np.where(truss | gutter, 0.15, 1.0) * np.where(bars, 0.6, 1.0)
    return vis.astype(np.float32)


def _offer_house(best: "_Best", o: np.ndarray, D: tuple, xw: float, y_end: float, y_back: float,
                 z_roof: float) -> None:
    """Offer the side walls (X = +-xw), end and back walls and the roof: per axis only the plane
    the ray heads for can be hit, so one division per axis (the same hits, ties resolved in the
    order left, right, end, back, roof, as offering the five planes one by one)."""
    lam = code = None
    for axis, (hi, c_hi), (lo, c_lo) in ((0, (xw, _WALL_L), (-xw, _WALL_R)),
                                         (1, (y_end, _WALL_END), (y_back, _WALL_BACK)),
                                         (2, (z_roof, _ROOF), (None, 0))):
        d = D[axis]
        up = d > 0
        if lo is None:
            val = np.float32(hi)
            c = np.int16(c_hi)
        else:
            val = np.where(up, np.float32(hi), np.float32(lo))
            c = np.where(up, np.int16(c_hi), np.int16(c_lo))
        with np.errstate(divide="ignore", invalid="ignore"):
            la = (val - np.float32(o[axis])) / d
        la[~(la > 1e-3)] = INF
        if lam is None:
            lam, code = la, np.broadcast_to(c, la.shape).astype(np.int16)
        else:
            better = la < lam
            np.copyto(lam, la, where=better)
            np.copyto(code, c, where=better)
    better = lam < best.lam
    np.copyto(best.lam, lam, where=better)
    np.copyto(best.surf, code, where=better)


class _Best:
    def __init__(self, n: int):
        self.lam = np.full(n, INF, np.float32)
        self.surf = np.zeros(n, np.int16)   # surface code

    def offer(self, lam: np.ndarray, code: int, ok: np.ndarray | None = None) -> None:
        better = lam < self.lam
        if ok is not None:
            better &= ok
        np.copyto(self.lam, lam, where=better)
        np.copyto(self.surf, np.int16(code), where=better)

    def offer_idx(self, idx: np.ndarray, lam: np.ndarray, code: int) -> None:
        """Offer hits at pixel indices ``idx`` (already known to be nearer)."""
        self.lam[idx] = lam
        self.surf[idx] = code


# surface codes
_FLOOR, _WALL_L, _WALL_R, _WALL_END, _WALL_BACK, _ROOF = 1, 2, 3, 4, 5, 6
_BODY_L, _BODY_R, _BACK_L, _BACK_R = 7, 8, 9, 10
_BAGF_L, _BAGF_R, _BAGT_L, _BAGT_R = 11, 12, 13, 14
_HEAD_L, _HEAD_R = 15, 16
_RAIL0 = 20   # + rail index
_BOX0 = 40    # + box index * 3 + axis
_POLY = 100

_IR_BY_CLASS = np.array([0.0, 0.5, 0.6, 0.5, 0.7, 0.6, 0.4, 0.3, 0.4, 0.6, 0.5, 0.4, 0.6], np.float32)


def _poly_sun(scene: S.Scene, light: Lighting) -> np.ndarray:
    """Direct-sun visibility of every polygon (computed once per scene and lighting)."""
    key = ("poly_sun", tuple(np.round(light.sun_dir, 6)))
    cache = scene.__dict__.setdefault("_cache", {})
    if key not in cache:
        pol = scene.polys
        if pol.verts.shape[0] == 0:
            cache[key] = np.zeros(0, np.float32)
        else:
            cen = pol.verts.mean(axis=1)
            vis = sun_visibility(scene, cen.astype(np.float32), light)
            hw = scene.half_width
            depth_in = np.clip((np.abs(cen[:, 0]) - hw) / scene.row_depth, 0, 1)
            rng = np.random.default_rng(scene.seed + 7)
            fleck = rng.random(cen.shape[0]) < np.clip(0.9 - 1.6 * depth_in, 0.05, 0.9)
            vis = vis * np.where(fleck, 1.0, 0.12)
            ndl = np.abs(pol.normal @ light.sun_dir)
            cache[key] = (vis * np.maximum(ndl, 0.3)).astype(np.float32)
    return cache[key]


#: the rows' foliage body and head faces stop this far inside the row ends (the last plants cover them)
ROW_END_INSET = 0.45


def _inside_row_ends(scene: S.Scene, Y: np.ndarray, Z: np.ndarray, salt: float) -> np.ndarray:
    """Y within the row (with ragged ends, by height): noise is only evaluated near the ends."""
    p = scene.params
    y0, y1 = p.row_start + ROW_END_INSET, p.row_end - ROW_END_INSET
    ok = (Y > y0 - 0.1) & (Y < y1 + 0.1)
    near = np.nonzero(ok & ((Y < y0 + 0.1) | (Y > y1 - 0.1)))[0]
    if near.size:
        e = np.float32(0.1) * _noise(scene, Z[near] * 3.0 + salt, np.zeros(near.size, np.float32), 0.02)
        ok[near] = (Y[near] > y0 - e) & (Y[near] < y1 + e)
    return ok


def render(scene: S.Scene, origin: np.ndarray, cam_to_world: np.ndarray, intr: Intrinsics,
           light: Lighting, want_rgb: bool = True, want_sun: bool = True) -> Render:
    """Render one view; ``want_rgb`` False skips all shading (a depth-only pass) and
    ``want_sun`` False skips the direct-sun map (``sunlit`` is then 0)."""
    p = scene.params
    H, W = intr.height, intr.width
    rays = intr.rays()
    rx = rays[..., 0].reshape(-1)
    ry = rays[..., 1].reshape(-1)
    M = np.asarray(cam_to_world, np.float32)
    D = tuple((rx * M[k, 0] + ry * M[k, 1] + M[k, 2]).astype(np.float32) for k in range(3))
    Dx, Dy, Dz = D
    o = np.asarray(origin, np.float32)
    n = Dx.shape[0]
    best = _Best(n)
    hw = np.float32(scene.half_width)

    # ---- floor
    with np.errstate(divide="ignore"):
        lam_floor = -o[2] / Dz
    lam_floor[~(Dz < -1e-6)] = INF
    best.offer(lam_floor, _FLOOR)
    # ---- walls and roof
    _offer_house(best, o, D, p.house_half_width, scene.end_wall_y, p.row_start - 6.0, p.roof_height)
    # ---- row bodies (dense foliage inside the rows), backdrop of further rows, bags, row heads
    # (each plane is only evaluated where it could beat what is already nearest)
    # a ray direction component is linear in the pixel, so its extremes over the image are at the
    # corners: a plane on the side of the camera no ray heads for is not seen at all
    corner = np.array([0, W - 1, n - W, n - 1])
    d_lo = [float(d[corner].min()) for d in D]
    d_hi = [float(d[corner].max()) for d in D]
    no_hit = (np.zeros(0, np.int64), np.zeros(0, np.float32), (np.zeros(0, np.float32),) * 3)

    lam2d = best.lam.reshape(H, W)
    D2d = tuple(d.reshape(H, W) for d in D)

    def plane_cands(axis: int, value: float, lo: tuple, hi: tuple):
        """Pixels whose ray meets the plane ``coord[axis] = value`` inside the world box
        [lo, hi] nearer than what is nearest yet: only the image rectangle the box projects
        into is tested (the box bounds the hits that the caller's conditions keep)."""
        ahead = float(np.float32(value) - o[axis])
        if (ahead > 0 and d_hi[axis] <= 0) or (ahead < 0 and d_lo[axis] >= 0):
            return no_hit
        rect = _rect_pixels(lo, hi, axis, value, o, M, intr)
        if rect is None:
            return no_hit
        v0, v1, u0, u1 = rect
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (np.float32(value) - o[axis]) / D2d[axis][v0:v1, u0:u1]
        r, c = np.nonzero((lam > 1e-3) & (lam < lam2d[v0:v1, u0:u1]))
        lam = lam[r, c]
        idx = (r + v0) * W + (c + u0)
        return idx, lam, tuple(o[k] + lam * D[k][idx] if k != axis else None for k in range(3))

    # Y extents of the rows' surfaces (their conditions below keep no hit outside them)
    ry0, ry1 = p.row_start + ROW_END_INSET - 0.11, p.row_end - ROW_END_INSET + 0.11
    by0, by1 = p.row_start - 2 * scene.dy, p.row_end + 2 * scene.dy
    for side, c_body, c_back, c_bf, c_bt, c_head in ((1, _BODY_L, _BACK_L, _BAGF_L, _BAGT_L, _HEAD_L),
                                                     (-1, _BODY_R, _BACK_R, _BAGF_R, _BAGT_R, _HEAD_R)):
        top = _table_max(scene, "body_top", side)
        can = max(_table_max(scene, "canopy_height", side) * 1.05, 0.3) + 0.01
        x = side * (scene.half_width + scene.body_inset)
        idx, lam, (X, Y, Z) = plane_cands(0, x, (x, ry0, scene.body_floor), (x, ry1, top + 0.01))
        ok = (Z >= scene.body_floor) & (Z < scene.lookup(scene.body_top[side], Y))     # body_top: ragged top
        ok &= _inside_row_ends(scene, Y, Z, 5.0)
        best.offer_idx(idx[ok], lam[ok], c_body)
        x = side * (scene.half_width + scene.row_depth)
        idx, lam, (X, Y, Z) = plane_cands(0, x, (x, ry0, 0.0), (x, ry1, can))
        ok = (Z >= 0) & (Z < np.maximum(scene.lookup(scene.canopy_height[side], Y) * 1.05, 0.3))
        ok &= _inside_row_ends(scene, Y, Z, 9.0)
        ok &= ~scene.in_side_path(side, Y)     # the side path goes on through
        best.offer_idx(idx[ok], lam[ok], c_back)
        # the further rows of the house (seen over low crops): the same backdrop, repeated
        pitch = p.corridor_width + 2 * scene.row_depth
        for k in (1, 2):
            x = side * (scene.half_width + scene.row_depth + k * pitch)
            idx, lam, (X, Y, Z) = plane_cands(0, x, (x, ry0, 0.0), (x, ry1, can))
            ok = (Z >= 0) & (Z < np.maximum(scene.lookup(scene.canopy_height[side], Y + 3.7 * k) * 1.05, 0.3))
            ok &= _inside_row_ends(scene, Y, Z, 9.0 + k)
            if p.side_path is not None and p.side_path[0] == 0:
                ok &= ~scene.in_side_path(side, Y)     # a cross aisle runs through the whole house
            best.offer_idx(idx[ok], lam[ok], c_back)
        for yh in (p.row_start + ROW_END_INSET, p.row_end - ROW_END_INSET):
            hb = float(scene.lookup(scene.body_height[side], np.array([yh], np.float32))[0])
            xa, xb = sorted((side * (scene.half_width + scene.body_inset), side * (scene.half_width + scene.row_depth)))
            idx, lam, (X, Y, Z) = plane_cands(1, yh, (xa, yh, 0.0), (xb, yh, hb + 0.21))
            X = X * side
            ok = (X > scene.half_width + scene.body_inset) & (X < scene.half_width + scene.row_depth) & (Z >= 0)
            ok &= Z < hb + 0.2
            k = np.nonzero(ok)[0]
            if k.size:
                # ragged sides and top of the row's head
                rz = np.float32(0.08) * _noise(scene, Z[k] * 3.0 + 5.0, np.full(k.size, yh, np.float32), 0.02)
                rt = np.float32(0.2) * _noise(scene, X[k] * 3.0 + 17.0, np.zeros(k.size, np.float32), 0.02)
                good = (X[k] > scene.half_width + scene.body_inset + 0.05 + rz) & \
                       (X[k] < scene.half_width + scene.row_depth - rz) & (Z[k] < hb + rt)
                k = k[good]
            best.offer_idx(idx[k], lam[k], c_head)
        if scene.base_height > 0:
            x = side * scene.base_x
            idx, lam, (X, Y, Z) = plane_cands(0, x, (x, by0, 0.0), (x, by1, scene.base_height))
            ok = (Z >= 0) & (Z < scene.base_height) & scene.lookup(scene.bag_present[side], Y)
            best.offer_idx(idx[ok], lam[ok], c_bf)
            xa, xb = sorted((side * scene.base_x, side * (scene.base_x + scene.base_depth)))
            zb = scene.base_height
            idx, lam, (X, Y, Z) = plane_cands(2, zb, (xa, by0, zb), (xb, by1, zb))
            X = X * side
            ok = (X >= scene.base_x) & (X < scene.base_x + scene.base_depth)
            ok &= scene.lookup(scene.bag_present[side], Y)
            best.offer_idx(idx[ok], lam[ok], c_bt)
    # ---- pipe-rails (cylinders along Y)
    for i, (xc, zc, r) in enumerate(scene.rails):
        ox, oz = np.float32(o[0] - xc), np.float32(o[2] - zc)
        a = Dx * Dx + Dz * Dz
        b = 2 * (ox * Dx + oz * Dz)
        c = np.float32(ox * ox + oz * oz - r * r)
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            lam = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
        Y = o[1] + lam * Dy
        ok = (disc > 0) & (lam > 1e-3) & (Y > p.row_start) & (Y < p.row_end)
        best.offer(lam, _RAIL0 + i, ok)
    # ---- boxes (slab method), each only over the pixels its projection covers
    for bi, (lo, hi, _alb, _cls) in enumerate(scene.boxes):
        pix = _box_pixels(lo, hi, o, M, intr)
        if pix is not None and pix.size == 0:
            continue
        Dsub = D if pix is None else tuple(d[pix] for d in D)
        k = Dsub[0].shape[0]
        tn = np.full(k, -np.inf, np.float32)
        tf = np.full(k, np.inf, np.float32)
        axis = np.zeros(k, np.int8)
        for ax in range(3):
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (np.float32(lo[ax]) - o[ax]) / Dsub[ax]
                t2 = (np.float32(hi[ax]) - o[ax]) / Dsub[ax]
            t_near = np.fmin(t1, t2)
            t_far = np.fmax(t1, t2)
            par = Dsub[ax] == 0
            inside = (o[ax] >= lo[ax]) & (o[ax] <= hi[ax])
            t_near[par] = -np.inf if inside else np.inf
            t_far[par] = np.inf if inside else -np.inf
            upd = t_near > tn
            np.copyto(tn, t_near, where=upd)
            np.copyto(axis, np.int8(ax), where=upd)
            np.minimum(tf, t_far, out=tf)
        sel = pix if pix is not None else np.arange(n)
        ok = (tn <= tf) & (tn > 1e-3) & (tn < best.lam[sel])
        for ax in range(3):
            w = ok & (axis == ax)
            best.offer_idx(sel[w], tn[w], _BOX0 + bi * 3 + ax)

    # ---- polygons
    poly_id, poly_lam, poly_uv = _raster_polys(scene, o, M, intr, local=want_rgb, zbuf=best.lam)
    best.offer(poly_lam, _POLY)
    surf = best.surf
    lam = best.lam
    hit = np.isfinite(lam)
    lam0 = np.where(hit, lam, np.float32(0))
    PX = o[0] + lam0 * Dx
    PY = o[1] + lam0 * Dy
    PZ = o[2] + lam0 * Dz
    cls = np.full(n, S.SKY, np.uint8)
    gloss = np.zeros(n, np.float32)
    glass = np.zeros(n, bool)          # seen through glass: the Kinect gets no reading there
    ir = None
    if want_rgb:
        alb = np.zeros((n, 3), np.float32)
        normal = np.zeros((n, 3), np.float32)
        normal[:, 2] = 1
        emit = np.zeros((n, 3), np.float32)      # sky / seen through glass (not lit)
        ao = np.ones(n, np.float32)
    footprint = lam0 / np.float32(intr.fx)
    # pixel indices per surface code (ascending within each): one stable (radix) sort of the codes
    order_s = np.argsort(surf, kind="stable")
    counts = np.bincount(surf, minlength=1)
    codes = np.nonzero(counts)[0]
    ends = np.cumsum(counts)
    idx_of = {int(c): order_s[ends[c] - counts[c]:ends[c]] for c in codes}
    empty = np.zeros(0, np.int64)

    def sel(code):
        return idx_of.get(code, empty)

    # floor
    m = sel(_FLOOR)
    if m.size:
        X, Y = PX[m], PY[m]
        in_rows = (Y >= p.row_start) & (Y <= p.row_end)
        corridor = in_rows & (np.abs(X) < hw)
        side_floor = in_rows & ~corridor
        c = np.where(corridor, S.FLOOR_CORRIDOR, np.where(side_floor, S.FLOOR_SIDE, S.FLOOR_END)).astype(np.uint8)
        # under a row where its plants stand (not in a gap or a side path): the row's bed
        bed = side_floor & (np.abs(X) < hw + scene.row_depth) & np.where(X > 0, scene.lookup(scene.body_present[1], Y),
                                    scene.lookup(scene.body_present[-1], Y))
        c[bed] = S.ROW_BED
        use_cover = side_floor.copy()
        if p.side_path is not None:
            path = side_floor & np.where(X > 0, scene.in_side_path(1, Y), scene.in_side_path(-1, Y))
            use_cover &= ~path
        if p.bench_side:
            bench = side_floor & (X * p.bench_side > 0) & (np.abs(X) < hw + scene.row_depth)
            c = np.where(bench, S.BENCH_FLOOR, c).astype(np.uint8)
            use_cover &= ~bench
        cls[m] = c
        g = np.full(m.size, 0.05, np.float32)
        wet_any = np.zeros(m.size, bool)
        for wx, wy, rx_, ry_ in scene.wet:
            wet = ((X - wx) / rx_) ** 2 + ((Y - wy) / ry_) ** 2 < 1
            wet &= _noise(scene, X * 3, Y * 3, 0.05) > -0.3
            wet_any |= wet
        g[wet_any] = 0.9
        if p.cover in ("foil_white", "foil_black"):
            g[use_cover] = 0.3 if p.cover == "foil_white" else 0.7       # smooth plastic: specular
        gloss[m] = g
        if want_rgb:
            col = scene.floor_tex.sample(X, Y, footprint[m])
            if use_cover.any():
                k = np.nonzero(use_cover)[0]
                col[k] = scene.cover_tex.sample(X[k], Y[k], footprint[m][k])
            col[wet_any] *= 0.55
            for mx, my, rx_, ry_ in scene.moss:
                # flat moss / algae: green, patchy; still the corridor's floor
                k = np.nonzero(corridor & (np.abs(X - mx) < rx_) & (np.abs(Y - my) < ry_))[0]
                if k.size:
                    r = ((X[k] - mx) / rx_) ** 2 + ((Y[k] - my) / ry_) ** 2
                    dens = np.clip((1.0 - r) * 1.5 + 0.8 * _noise(scene, X[k] * 4 + mx, Y[k] * 4, 0.03), 0, 1)
                    moss_c = np.array([0.05, 0.10, 0.025], np.float32) * (
                        1.0 + 0.3 * _noise(scene, X[k] * 9, Y[k] * 9 + my, 0.01))[:, None]
                    col[k] = col[k] * (1 - dens[:, None]) + moss_c * dens[:, None]
            # large-scale variation (wear, dirt, damp) so the tiled texture does not repeat visibly
            col *= (1.0 + 0.09 * _noise(scene, X + 31.0, Y * 0.5, 0.06))[:, None]
            if p.floor != "soil":
                # wheel tracks of the harvesting trolleys, a little darker, worn unevenly
                tr = np.minimum(np.abs(np.abs(X) - 0.22), 0.2)
                wear = 0.5 + 0.5 * _noise(scene, X * 0.1 + 3.0, Y * 0.3, 0.05)
                col *= (1.0 - 0.07 * np.exp(-(tr / 0.035) ** 2) * wear * corridor)[:, None]
            # ambient occlusion near the rows (the rows hide part of the sky)
            dist_edge = np.maximum(hw - np.abs(X), 0)
            ao[m] = np.where(corridor, 1.0 - 0.45 * np.exp(-dist_edge / 0.18), 0.5)
            alb[m] = col
    # walls / roof / background
    for code in (_WALL_L, _WALL_R, _WALL_END, _WALL_BACK, _ROOF):
        m = sel(code)
        if not m.size:
            continue
        cls[m] = S.WALL
        gloss[m] = 0.0 if code == _ROOF else 0.6
        X, Y, Z = PX[m], PY[m], PZ[m]
        if code == _ROOF:
            glass_m = m
        else:
            a_ = Y if code in (_WALL_L, _WALL_R) else X
            solid = (Z < 0.55) | (np.mod(a_, 1.0) < 0.05) | (np.abs(Z - 2.5) < 0.04)
            if code == _WALL_END and p.end_wall_door:
                solid |= (np.abs(X) < 0.6) & (Z < 2.1)
            glass_m = m[~solid]
        glass[glass_m] = True
        if not want_rgb:
            continue
        d = np.stack([Dx[m], Dy[m], Dz[m]], axis=1)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        elev = np.arcsin(np.clip(d[:, 2], -1, 1))
        outside = sky_colour(np.maximum(elev, 0.0), np.zeros_like(elev), light.cloud) * np.float32(light.sky)
        below = elev < 0.02
        amb = float(light.ambient.mean())
        if code == _ROOF:
            # whitewashed glass with glazing bars along X every 0.8 m, trusses every 4 m, gutters
            bars = (np.mod(X, 0.8) < 0.05) | (np.mod(Y, 4.0) < 0.15) | (np.mod(X + 1.0, 3.2) < 0.25)
            col = outside * 0.9 + light.glare
            col = np.where(bars[:, None], np.array([0.25, 0.26, 0.27], np.float32) * (amb + 0.3), col)
            emit[m] = col
        else:
            a = Y if code in (_WALL_L, _WALL_R) else X
            mull = (np.mod(a, 1.0) < 0.05) | (np.abs(Z - 2.5) < 0.04) | (np.abs(Z - 0.55) < 0.03)
            kick = Z < 0.55
            # outside through the glass: hazy landscape below the horizon, sky above
            land = np.array([0.35, 0.38, 0.3], np.float32) * np.float32(light.sky) * \
                (1 + 0.2 * _noise(scene, a, Z, 0.15))[:, None]
            col = np.where(below[:, None], land, outside) * 0.85
            col = np.where(mull[:, None], np.array([0.45, 0.46, 0.47], np.float32) * (amb + 0.2), col)
            kick_col = np.array([0.38, 0.37, 0.35], np.float32) * (0.9 + 0.1 * _noise(scene, a, Z, 0.02))[:, None]
            if code == _WALL_END and p.end_wall_door:
                door = (np.abs(X) < 0.6) & (Z < 2.1)
                frame_ = door & ((np.abs(np.abs(X) - 0.58) < 0.03) | (np.abs(X) < 0.015) | (Z > 2.05))
                col = np.where(door[:, None], np.array([0.5, 0.55, 0.52], np.float32) * np.float32(light.sky), col)
                col = np.where(frame_[:, None], np.array([0.2, 0.2, 0.21], np.float32), col)
                kick = kick & ~door
            col = np.where(kick[:, None], kick_col * (amb + 0.2), col)
            emit[m] = col
    # sky (nothing hit)
    if want_rgb:
        m = np.nonzero(~hit)[0]
        if m.size:
            dz = Dz[m] / np.sqrt(Dx[m] ** 2 + Dy[m] ** 2 + Dz[m] ** 2)
            emit[m] = sky_colour(np.arcsin(np.clip(dz, 0, 1)), np.zeros(m.size), light.cloud) * np.float32(light.sky)
    # row bodies, row heads and backdrop: dense foliage textures
    for code, dark in ((_BODY_L, 0.45), (_BODY_R, 0.45), (_BACK_L, 0.6), (_BACK_R, 0.6), (_HEAD_L, 1.3),
                       (_HEAD_R, 1.3)):
        m = sel(code)
        if not m.size:
            continue
        cls[m] = S.PLANT
        if want_rgb:
            Y, Z = PY[m], PZ[m]
            a = PX[m] if code in (_HEAD_L, _HEAD_R) else Y
            alb[m] = scene.backdrop_tex.sample(a, Z, footprint[m]) * dark
            ao[m] = 0.5 + 0.3 * np.clip(Z / 1.5, 0, 1)
    # bags / pots
    white = p.base_colour == "white"
    for code, side, face in ((_BAGF_L, 1, True), (_BAGF_R, -1, True), (_BAGT_L, 1, False), (_BAGT_R, -1, False)):
        m = sel(code)
        if not m.size:
            continue
        cls[m] = S.BASE
        gloss[m] = 0.05 if p.base == "ridge" else (0.25 if white else 0.5)
        if want_rgb:
            base = np.array([0.72, 0.72, 0.68] if white else [0.045, 0.045, 0.05], np.float32)
            v = 1.0 + 0.06 * _noise(scene, PY[m], PZ[m] + PX[m], 0.01)
            # soil stains toward the bottom of the bag, rounded top edge
            zf = np.clip(PZ[m] / max(scene.base_height, 1e-3), 0, 1)
            v = v * (0.7 + 0.3 * zf) if face else v * (0.85 + 0.15 * np.clip(
                (np.abs(PX[m]) - scene.half_width) / max(scene.base_depth, 1e-3) * 3, 0, 1))
            if p.base == "ridge":       # raised bed of the floor's soil, a little darker (moister)
                a2 = PY[m] if face else PX[m]
                b2 = PZ[m] * 3.0 if face else PY[m]
                alb[m] = scene.floor_tex.sample(a2, b2, footprint[m]) * (0.75 * v)[:, None]
            else:
                alb[m] = base[None, :] * v[:, None]
            normal[m] = np.array([-side, 0, 0.0], np.float32) if face else np.array([0, 0, 1.0], np.float32)
            ao[m] = 0.8
    # rails
    for i, (xc, zc, r) in enumerate(scene.rails):
        m = sel(_RAIL0 + i)
        if not m.size:
            continue
        cls[m] = S.RAIL
        gloss[m] = 0.9
        if want_rgb:
            nrm = np.stack([PX[m] - xc, np.zeros(m.size, np.float32), PZ[m] - zc], axis=1) / r
            normal[m] = nrm
            alb[m] = np.array([0.5, 0.5, 0.52], np.float32)
            # specular highlight of the steel where the normal faces up toward the bright roof
            emit[m] = (np.clip(nrm[:, 2], 0, 1) ** 8)[:, None] * np.array([0.9, 0.9, 0.95], np.float32)
    # boxes
    for bi, (lo, hi, balb, bcls) in enumerate(scene.boxes):
        for ax in range(3):
            m = sel(_BOX0 + bi * 3 + ax)
            if not m.size:
                continue
            cls[m] = bcls
            gloss[m] = 0.3
            if want_rgb:
                nrm = np.zeros(3, np.float32)
                nrm[ax] = -np.sign(D[ax][m[0]]) if D[ax][m[0]] != 0 else 1
                normal[m] = nrm
                ao[m] = 0.35 if nrm[2] < 0 else (0.8 if ax != 2 else 1.0)   # undersides get little light
                Pm = (PX[m], PY[m], PZ[m])
                v = 1.0 + 0.05 * _noise(scene, Pm[(ax + 1) % 3], Pm[(ax + 2) % 3], 0.01)
                alb[m] = np.asarray(balb, np.float32)[None, :] * v[:, None]
    # polygons
    m = sel(_POLY)
    pol = scene.polys
    if m.size:
        pid = poly_id[m]
        cls[m] = pol.cls[pid]
        gloss[m] = pol.gloss[pid]
        if want_rgb:
            col = pol.albedo[pid]
            al, ac = poly_uv[0][m], poly_uv[1][m]
            leaf = pol.kind[pid] == 0
            # leaf-local shading: darker rim, light midrib, faint side veins
            r2 = al * al + ac * ac
            vein = np.where(np.abs(ac) < 0.06, 1.3, 1.0) * (1.0 + 0.06 * np.sin((al - np.abs(ac) * 0.9) * 14.0))
            # blistered leaf surface: a little per-leaf texture (phase from the polygon index)
            ph = (pid % 97).astype(np.float32) * np.float32(0.37)
            blister = 1.0 + 0.07 * np.sin(al * 11.0 + ph) * np.sin(ac * 9.0 + 2.0 * ph)
            f = np.where(leaf, (1.05 - 0.3 * r2) * vein * blister, 1.0)
            alb[m] = col * f[:, None]
            nrm_p = pol.normal[pid]
            normal[m] = nrm_p
            ao[m] = pol.shade[pid]
            # waxy sheen: leaves facing up mirror the bright roof a little
            lf = np.nonzero(leaf)[0]
            pl = pid[lf]
            sheen = np.clip(nrm_p[lf, 2], 0, 1) ** 6 * pol.gloss[pl] * pol.shade[pl]
            emit[m[lf]] += (sheen * np.float32(0.25 * light.ambient.mean()))[:, None] * np.array([0.9, 0.95, 1.0],
                                                                                                   np.float32)
    ir = _IR_BY_CLASS[cls].copy()
    ir[glass] = 0.0
    if m.size:
        ir[m] = np.where(pol.kind[poly_id[m]] == 0, 0.7, 0.5)   # leaves are bright in near-IR
    if not white:
        for code in (_BAGF_L, _BAGF_R, _BAGT_L, _BAGT_R):
            ir[sel(code)] = 0.06
    if p.cover in ("black", "foil_black"):
        ir[(cls == S.FLOOR_SIDE) | (cls == S.ROW_BED)] = 0.06

    sunlit = np.zeros(n, np.float32)
    if float(light.sun.max()) > 0 and (want_sun or want_rgb):
        # direct sun on the floor, bags, rails and boxes (the foliage textures get their own)
        li = np.nonzero((surf == _FLOOR) | ((surf >= _BAGF_L) & (surf <= _BAGT_R))
                        | ((surf >= _RAIL0) & (surf < _POLY)))[0]
        Pli = np.stack([PX[li], PY[li], PZ[li]], axis=1)
        vis = sun_visibility(scene, Pli, light)
        if want_rgb:
            ndl = np.clip(normal[li] @ light.sun_dir, 0, 1)
        else:
            ndl = np.float32(light.sun_dir[2])
        sunlit[li] = vis * ndl
        if m.size:
            sunlit[m] = _poly_sun(scene, light)[poly_id[m]]
    rgb = None
    if want_rgb:
        # per channel on contiguous planes (faster than (N, 3) broadcasting)
        k_amb = ao * (0.55 + 0.45 * np.clip(normal[:, 2], 0, 1))
        dist = np.where(hit, lam, np.float32(80.0))
        keep = np.exp(dist * np.float32(-1.0 / 70.0)).astype(np.float32)   # distance haze
        haze_c = np.array([0.7, 0.72, 0.72], np.float32) * np.float32(light.ambient.mean()) if light.haze is None \
            else np.asarray(light.haze, np.float32)
        a_ch = cv2.split(alb.reshape(H, W, 3))
        e_ch = cv2.split(emit.reshape(H, W, 3))
        k_amb = k_amb.reshape(H, W)
        sl = sunlit.reshape(H, W)
        kp = keep.reshape(H, W)
        planes = []
        for c in range(3):
            irr = k_amb * np.float32(light.ambient[c]) + sl * np.float32(light.sun[c])
            planes.append((a_ch[c] * irr + e_ch[c] - haze_c[c]) * kp + haze_c[c])
        rgb = cv2.merge(planes)
    z = lam.reshape(H, W)
    return Render(z=z, cls=cls.reshape(H, W), rgb=rgb, ir=ir.reshape(H, W), gloss=gloss.reshape(H, W),
                  sunlit=sunlit.reshape(H, W), world=(PX.reshape(H, W), PY.reshape(H, W), PZ.reshape(H, W)))


def _table_max(scene: S.Scene, name: str, side: int) -> float:
    """Maximum of one of the scene's per-Y tables (cached per scene)."""
    cache = scene.__dict__.setdefault("_cache", {})
    key = ("max", name, side)
    if key not in cache:
        cache[key] = float(np.max(getattr(scene, name)[side]))
    return cache[key]


#: margin (pixels) around a projected rectangle
_RECT_MARGIN = 2


def _rect_pixels(lo: tuple, hi: tuple, axis: int, value: float, o: np.ndarray, M: np.ndarray, intr: Intrinsics):
    """(v0, v1, u0, u1): the image rectangle (with a margin) that the world rectangle
    ``coord[axis] = value``, spanning [lo, hi] in the other two axes, projects into, after
    clipping it to the part in front of the camera; None when it is not in view."""
    a, b = [k for k in range(3) if k != axis]
    quad = np.zeros((4, 3))
    quad[:, axis] = value
    quad[:, a] = (lo[a], hi[a], hi[a], lo[a])
    quad[:, b] = (lo[b], lo[b], hi[b], hi[b])
    pc = (quad - np.asarray(o, np.float64)[None, :]) @ np.asarray(M, np.float64)
    zn = 1e-3                       # hits have lambda (= camera z) > 1e-3
    pts = []
    for i in range(4):              # clip the quad to z >= zn (Sutherland-Hodgman, one plane)
        p0, p1 = pc[i], pc[(i + 1) % 4]
        if p0[2] >= zn:
            pts.append(p0)
        if (p0[2] >= zn) != (p1[2] >= zn):
            t = (zn - p0[2]) / (p1[2] - p0[2])
            pts.append(p0 + t * (p1 - p0))
    if not pts:
        return None
    q = np.array(pts)
    u = q[:, 0] / q[:, 2] * intr.fx + intr.cx
    v = q[:, 1] / q[:, 2] * intr.fy + intr.cy
    m = _RECT_MARGIN
    u0, u1 = max(0, int(np.floor(u.min())) - m), min(intr.width, int(np.ceil(u.max())) + m + 1)
    v0, v1 = max(0, int(np.floor(v.min())) - m), min(intr.height, int(np.ceil(v.max())) + m + 1)
    if u0 >= u1 or v0 >= v1:
        return None
    return v0, v1, u0, u1


def _box_pixels(lo, hi, o: np.ndarray, M: np.ndarray, intr: Intrinsics):
    """Flat pixel indices inside the image bounding box of a box's projection; None when
    the box reaches behind the camera (then every pixel is tested), empty when out of view."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])],
                       np.float64)
    pc = (corners - o[None, :].astype(np.float64)) @ M.astype(np.float64)
    if (pc[:, 2] <= 0.05).any():
        return None if (pc[:, 2] > 0.05).any() else np.zeros(0, np.int64)
    u = pc[:, 0] / pc[:, 2] * intr.fx + intr.cx
    v = pc[:, 1] / pc[:, 2] * intr.fy + intr.cy
    u0, u1 = max(0, int(np.floor(u.min())) - 1), min(intr.width, int(np.ceil(u.max())) + 2)
    v0, v1 = max(0, int(np.floor(v.min())) - 1), min(intr.height, int(np.ceil(v.max())) + 2)
    if u0 >= u1 or v0 >= v1:
        return np.zeros(0, np.int64)
    rows = np.arange(v0, v1, dtype=np.int64)[:, None] * intr.width
    return (rows + np.arange(u0, u1, dtype=np.int64)[None, :]).reshape(-1)


#: side of the tiles of the occlusion-cull depth pyramid (pixels) and its deepest level
_CULL_TILE = 8
_CULL_LEVELS = 5


def _tile_max_pyramid(zbuf: np.ndarray, H: int, W: int) -> list[np.ndarray]:
    """Level k: the maximum of ``zbuf`` (H*W, inf = nothing) over the square of 2^k x 2^k
    tiles anchored at each tile (clipped at the border), tiles of ``_CULL_TILE`` pixels."""
    T = _CULL_TILE
    ht, wt = -(-H // T), -(-W // T)
    if H % T or W % T:
        z = np.full((ht * T, wt * T), INF, np.float32)
        z[:H, :W] = zbuf.reshape(H, W)
    else:
        z = zbuf
    lev = [z.reshape(ht * T * wt, T).max(axis=1).reshape(ht, T, wt).max(axis=1)]
    for k in range(1, _CULL_LEVELS):
        s = 1 << (k - 1)
        a = lev[-1].copy()
        np.maximum(a[:-s], lev[-1][s:], out=a[:-s])
        np.maximum(a[:, :-s], a[:, s:].copy(), out=a[:, :-s])
        lev.append(a)
    return lev


def _occluded(zbuf: np.ndarray, H: int, W: int, box: tuple, zmin: np.ndarray) -> np.ndarray:
    """Polygons (projected bounding boxes ``box`` = (umin, umax, vmin, vmax), nearest vertex depth zmin) that lie entirely
    behind what ``zbuf`` (the analytic surfaces' depth per pixel) already shows over their
    whole bounding box: drawing them could never win a pixel, so they are skipped (exact)."""
    T = _CULL_TILE
    lev = _tile_max_pyramid(zbuf, H, W)
    ht, wt = lev[0].shape
    umin, umax, vmin, vmax = box
    tx0 = np.clip((umin - 1) * (1.0 / T), 0, wt - 1).astype(np.int64)
    tx1 = np.clip((umax + 1) * (1.0 / T), 0, wt - 1).astype(np.int64)
    ty0 = np.clip((vmin - 1) * (1.0 / T), 0, ht - 1).astype(np.int64)
    ty1 = np.clip((vmax + 1) * (1.0 / T), 0, ht - 1).astype(np.int64)
    span = np.maximum(tx1 - tx0, ty1 - ty0) + 1
    # the smallest level whose square (2^k tiles) covers the span
    k = np.searchsorted(1 << np.arange(_CULL_LEVELS), span)
    hidden = np.zeros(zmin.shape[0], bool)
    for lv in range(_CULL_LEVELS):
        w = np.nonzero(k == lv)[0]
        if w.size:
            hidden[w] = zmin[w] > lev[lv][ty0[w], tx0[w]]
    return hidden


def _raster_polys(scene: S.Scene, o: np.ndarray, M: np.ndarray, intr: Intrinsics, local: bool = True,
                  zbuf: np.ndarray | None = None):
    """Painter's-order ID buffer of the scene's polygons, with exact per-pixel depth.

    ``zbuf`` (H*W), the depth of what the analytic surfaces show, lets polygons that are
    entirely behind it be skipped, and the leaf-local coordinates are then only computed
    where a polygon is nearer than it (the only pixels where a polygon can show).
    Returns (poly index per pixel (N,), lambda per pixel (N,) inf where none,
    (along, across) leaf-local coordinates per pixel).
    """
    H, W = intr.height, intr.width
    n = H * W
    pol = scene.polys

    def none():
        return np.zeros(n, np.int64), np.full(n, INF, np.float32), (np.zeros(n, np.float32), np.zeros(n, np.float32))

    if pol.verts.shape[0] == 0:
        return none()
    V = pol.verts
    # quick frustum cull on the centroids (with a margin for the polygon's size)
    cen = pol.__dict__.get("_centre")
    if cen is None:
        cen = V.mean(axis=1)
        pol.__dict__["_centre"] = cen
        pol.__dict__["_radius"] = np.sqrt(((V - cen[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
    rad = pol.__dict__["_radius"]
    cc = (cen - o[None, :]) @ M
    zc = cc[:, 2]
    mx = np.float32(max(intr.cx, W - intr.cx) / intr.fx)
    my = np.float32(max(intr.cy, H - intr.cy) / intr.fy)
    keep = np.nonzero((zc > 0.05) & (zc < 40.0) & (np.abs(cc[:, 0]) < mx * zc + rad * 1.5)
                      & (np.abs(cc[:, 1]) < my * zc + rad * 1.5))[0]
    if keep.size == 0:
        return none()
    K = V.shape[1]
    Pc = ((V[keep].reshape(-1, 3) - o[None, :]) @ M).reshape(keep.size, K, 3)   # camera coordinates
    zz = Pc[..., 2]
    ok = zz.min(axis=1) > 0.05
    with np.errstate(divide="ignore", invalid="ignore"):
        iz = 1.0 / zz
        u = Pc[..., 0] * iz * np.float32(intr.fx) + np.float32(intr.cx)
        v = Pc[..., 1] * iz * np.float32(intr.fy) + np.float32(intr.cy)
    umax, umin, vmax, vmin = u.max(axis=1), u.min(axis=1), v.max(axis=1), v.min(axis=1)
    ok &= (umax >= 0) & (umin < W) & (vmax >= 0) & (vmin < H) & (umax - umin < W) & (vmax - vmin < H)
    sel = np.nonzero(ok)[0]
    if sel.size == 0:
        return none()
    keep = keep[sel]
    u, v, zz, Pc = u[sel], v[sel], zz[sel], Pc[sel]
    if zbuf is not None:
        vis = np.nonzero(~_occluded(zbuf, H, W, (umin[sel], umax[sel], vmin[sel], vmax[sel]),
                                    zz.min(axis=1)))[0]
        if vis.size == 0:
            return none()
        keep, u, v, zz, Pc = keep[vis], u[vis], v[vis], zz[vis], Pc[vis]
    order = np.argsort(-zz.mean(axis=1), kind="stable")
    pts = np.stack([u, v], axis=-1)
    pts = np.rint(pts * 4.0).astype(np.int32)
    ids = np.zeros((H, W), np.int32)
    fill = cv2.fillConvexPoly
    for j, pt in zip((order + 1).tolist(), pts[order]):
        fill(ids, pt, j, 8, 2)
    idf = ids.reshape(-1)
    pix = np.nonzero(idf)[0]
    lam = np.full(n, INF, np.float32)
    local_a = np.zeros(n, np.float32)
    local_c = np.zeros(n, np.float32)
    out_id = np.zeros(n, np.int64)
    if pix.size == 0:
        return out_id, lam, (local_a, local_c)
    j = idf[pix] - 1
    # plane of each polygon in camera coordinates: n . p = d
    nrm_c = pol.normal[keep] @ M                    # (k, 3)
    dpl = (nrm_c * Pc[:, 0, :]).sum(axis=1)
    rays = intr.rays()
    rxp = rays[..., 0].reshape(-1)[pix]
    ryp = rays[..., 1].reshape(-1)[pix]
    nx, ny, nz = (np.ascontiguousarray(nrm_c[:, k]) for k in range(3))
    denom = rxp * nx.take(j) + ryp * ny.take(j) + nz.take(j)
    with np.errstate(divide="ignore", invalid="ignore"):
        lz = dpl[j] / denom
    zmin, zmax = zz.min(axis=1), zz.max(axis=1)
    lz = np.where(np.isfinite(lz) & (lz > 0), lz, zz.mean(axis=1).take(j))
    lz = np.clip(lz, zmin.take(j), zmax.take(j))
    lam[pix] = lz
    out_id[pix] = keep.take(j)
    if not local:
        return out_id, lam, (local_a, local_c)
    if zbuf is not None:
        win = lz < zbuf[pix]          # where the polygon shows (render's z-test: strictly nearer)
        pix, j = pix[win], j[win]
    # leaf-local coordinates from the projected outline (vertex 0 = tip, K/4 = side)
    cu, cv = u.mean(axis=1), v.mean(axis=1)
    e1 = np.stack([u[:, 0] - cu, v[:, 0] - cv], axis=1)
    e2 = np.stack([u[:, K // 4] - cu, v[:, K // 4] - cv], axis=1)
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) < 1e-6, 1e-6, det)
    pu = (pix % W).astype(np.float32) - cu.take(j)
    pv = (pix // W).astype(np.float32) - cv.take(j)
    dj = det.take(j)
    a_ = (pu * e2[:, 1].take(j) - pv * e2[:, 0].take(j)) / dj
    c_ = (e1[:, 0].take(j) * pv - e1[:, 1].take(j) * pu) / dj
    local_a[pix] = np.clip(a_, -1.5, 1.5)
    local_c[pix] = np.clip(c_, -1.5, 1.5)
    return out_id, lam, (local_a, local_c)
