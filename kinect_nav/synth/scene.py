"""The greenhouse scene model.

World frame ("greenhouse frame" G): X to the LEFT of the corridor's direction, Y
along the corridor (toward its far end), Z up, the floor at Z = 0.  The
corridor's centre line is X = 0; the corridor floor is the strip |X| < width/2
between the inner faces of the two rows' bases (grow-bags or pots), from
``row_start`` to ``row_end`` along Y.  Beyond ``row_end`` there is a headland
(cross path, same floor) and the end wall.

The scene is made of

* analytic surfaces intersected per pixel (floor, ground cover under the rows,
  grow-bags, the rows' dense inner "body", backdrop of further rows, glass side
  and end walls, roof, heating pipe-rails (cylinders), obstacle boxes);
* many small planar polygons (leaves, stems, twine, fruit, weeds) rasterised
  with a painter's-order ID buffer and per-polygon planar depth (see render.py).

Everything here is generated once per scene (vectorised numpy); the renderer is
called per frame with a camera pose.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from kinect_nav.synth import textures as tx

log = logging.getLogger(__name__)

# pixel classes (the renderer's per-pixel "what is seen")
SKY = 0
FLOOR_CORRIDOR = 1      # the corridor floor: |X| < width/2, row_start <= Y <= row_end
FLOOR_SIDE = 2          # floor beside the corridor where there is no row: in a gap, a side path
FLOOR_END = 3           # floor beyond the rows' end (headland) or before their start
PLANT = 4               # leaves, stems, twine, fruit, the rows' foliage body
BASE = 5                # grow-bags / pots
RAIL = 6                # heating pipe-rails
WALL = 7                # glass walls, roof, structure, far rows backdrop
OBSTACLE = 8            # cart, boxes, person
WEED = 9                # floor-height distractors in the corridor
BENCH_FLOOR = 10        # floor under a bench (corridor-coloured, counts as the row side)
STRUCTURE = 11          # bench legs, posts
ROW_BED = 12            # floor / ground cover under a row where the row's plants stand (the row side)
CLASS_NAMES = {SKY: "sky", FLOOR_CORRIDOR: "floor_corridor", FLOOR_SIDE: "floor_side", FLOOR_END: "floor_end",
               PLANT: "plant", BASE: "base", RAIL: "rail", WALL: "wall", OBSTACLE: "obstacle", WEED: "weed",
               BENCH_FLOOR: "bench_floor", STRUCTURE: "structure", ROW_BED: "row_bed"}
#: classes whose boundary with the corridor floor is a corridor edge (the row side)
ROW_SIDE_CLASSES = (PLANT, BASE, RAIL, BENCH_FLOOR, STRUCTURE, ROW_BED)
BENCH_TOP = 0.78
#: height of the rows' bases (m) by kind
BASE_HEIGHT = {"bags": 0.11, "pots": 0.22, "ridge": 0.12, "slab": 0.075, "none": 0.0}


@dataclass(frozen=True)
class SceneParams:
    """Everything that defines a scene (the scenario sets these; the seed does the rest)."""

    corridor_width: float = 0.9           # m between the rows' base inner faces
    row_start: float = -4.0               # Y where the rows begin
    row_end: float = 22.0                 # Y where the rows end
    headland: float = 2.5                 # m of cross path between row end and end wall
    plant_left: str = "tomato"            # tomato | cucumber | pepper | young
    plant_right: str = "tomato"
    height_left: tuple = (1.2, 1.9)       # plant heights (m), uniform range
    height_right: tuple = (1.2, 1.9)
    overhang: float = 0.06                # mean reach of leaves over the base line into the corridor (m)
    floor: str = "concrete"               # concrete | soil | gravel | paving | brick | asphalt
    cover: str = "white"                  # beside the path, under the rows: white | black (woven ground cover,
    #                                       black mats) | soil | gravel | foil_white | foil_black (smooth plastic
    #                                       foil) | same (the path's own material)
    base: str = "bags"                    # bags | pots | ridge (raised soil bed) | slab | none
    base_colour: str = "white"            # white | black
    rails: bool = False                   # heating pipe-rails along both rows
    gaps: tuple = ()                      # ((side, y0, y1), ...) side +1 left, -1 right: missing plants/bags
    big_leaves: int = 0                   # large leaves overhanging the corridor edges
    weeds: int = 0                        # floor-height distractor plants in the corridor
    debris: int = 0                       # other coloured floor things (hose, crate, dead leaves)
    side_path: Optional[tuple] = None     # (side, y0, y1): a path of corridor floor leaving sideways
    bench_side: int = 0                   # +1/-1: that row is on a bench with floor visible beneath
    light: str = "diffuse"                # diffuse | sun | overcast | lamps (night, under the assimilation lamps)
    lamp_rgb: tuple = (1.0, 0.62, 0.2)    # the lamps' colour (light "lamps"): sodium (HPS) orange, LED magenta
    sun_elev_deg: float = 25.0
    sun_azim_deg: float = 60.0            # azimuth of the sun from +Y toward +X (left)
    warmth: float = 0.15                  # warm tint of the light (late afternoon)
    obstacle: Optional[str] = None        # cart | box | person
    obstacle_y: float = 2.0               # Y of the obstacle's near face
    end_wall_door: bool = True
    house_half_width: float = 7.5
    roof_height: float = 4.2
    wet_patches: int = 0                  # dark specular wet patches on the corridor floor
    row_setback: float = 0.0              # m from the corridor edge (the ground cover's edge) to the rows'
    #                                       bases and plants: the cover lies bare in front of the row
    floor_tint: tuple = (1.0, 1.0, 1.0)   # RGB gain on the path's material (its colour / brightness)
    moss: int = 0                         # flat moss / algae patches on the corridor floor (still floor)
    trays: int = 0                        # trays of seedlings (5 cm high) standing in the corridor


def _floor_textures() -> dict:
    return {"concrete": tx.concrete, "soil": tx.soil, "gravel": tx.gravel, "paving": tx.paving,
            "brick": tx.brick, "asphalt": tx.asphalt}


@dataclass
class Polys:
    """Planar convex polygons (K vertices each) in the world frame."""

    verts: np.ndarray        # (N, K, 3) float32
    albedo: np.ndarray       # (N, 3) float32 linear reflectance
    normal: np.ndarray       # (N, 3) float32 unit
    cls: np.ndarray          # (N,) uint8
    kind: np.ndarray         # (N,) uint8 0 leaf, 1 stem/twine, 2 fruit, 3 weed/debris
    shade: np.ndarray        # (N,) float32 ambient occlusion factor 0..1
    gloss: np.ndarray        # (N,) float32 (specular; also IR dropout tendency)


@dataclass
class Scene:
    params: SceneParams
    seed: int
    floor_tex: tx.Texture
    cover_tex: tx.Texture
    backdrop_tex: tx.Texture
    polys: Polys
    y0: float                      # lookup tables along Y
    dy: float
    bag_present: dict              # side -> bool (n,)
    body_present: dict             # side -> bool (n,)
    body_height: dict              # side -> float (n,)
    body_top: dict                 # side -> float (n,): body_height with a ragged outline
    canopy_height: dict            # side -> float (n,) (for cast shadows)
    base_height: float
    base_depth: float
    body_inset: float
    row_depth: float
    setback: float = 0.0                               # row_setback: bases and plants stand this far back
    body_floor: float = 0.0                            # the foliage body starts this high (bare stems below)
    rails: list = field(default_factory=list)          # [(x, z, r)]
    boxes: list = field(default_factory=list)          # [(lo(3), hi(3), albedo(3), cls)]
    wet: list = field(default_factory=list)            # [(x, y, rx, ry)]
    noise_tex: Optional[np.ndarray] = None             # generic 256x256 tileable noise
    moss: list = field(default_factory=list)           # [(x, y, rx, ry)] moss patches on the corridor floor

    @property
    def half_width(self) -> float:
        return self.params.corridor_width / 2.0

    def lookup(self, table: np.ndarray, y: np.ndarray) -> np.ndarray:
        """table value at world Y (the tables are padded: 0/False outside the rows)."""
        with np.errstate(invalid="ignore"):
            f = (y - np.float32(self.y0)) * np.float32(1.0 / self.dy)
            np.clip(f, 0, table.shape[0] - 1, out=f)
            i = f.astype(np.int32)
        return np.take(table, i, mode="clip")

    @property
    def base_x(self) -> float:
        """|X| of the inner face of the rows' bases (and of their plants' base line)."""
        return self.half_width + self.setback

    def in_side_path(self, side: int, Y: np.ndarray) -> np.ndarray:
        """Where (Y) the side path / cross aisle leaves the corridor on ``side`` (+1 left, -1 right)."""
        sp = self.params.side_path
        if sp is None or sp[0] not in (side, 0):
            return np.zeros(np.shape(Y), bool)
        return (Y > sp[1]) & (Y < sp[2])

    @property
    def end_wall_y(self) -> float:
        return self.params.row_end + self.params.headland


# --------------------------------------------------------------------------- plant models

_KINDS = {
    # leaf half-length range (m), aspect (width/length), leaves per metre of stem,
    # base colour (linear), bare stem bottom fraction
    "tomato": dict(size=(0.042, 0.08), aspect=0.55, density=60, colour=(0.040, 0.095, 0.020), bare=0.28,
                   spread=0.32, fruit=True),
    "cucumber": dict(size=(0.075, 0.13), aspect=0.9, density=25, colour=(0.060, 0.130, 0.025), bare=0.18,
                     spread=0.34, fruit=False),
    "pepper": dict(size=(0.036, 0.065), aspect=0.45, density=80, colour=(0.030, 0.080, 0.018), bare=0.1,
                   spread=0.26, fruit=True),
    "young": dict(size=(0.03, 0.058), aspect=0.6, density=100, colour=(0.060, 0.135, 0.030), bare=0.0,
                  spread=0.2, fruit=False),
}

_K = 10  # vertices per polygon


def _leaf_outline(aspect: np.ndarray, kind_round: float) -> np.ndarray:
    """Unit leaf outlines (N, K, 2): along the midrib (-1 petiole .. +1 tip) and across."""
    n = aspect.shape[0]
    th = np.linspace(0.0, 2 * np.pi, _K, endpoint=False)
    a = np.cos(th)
    b = np.sin(th)
    # a pointed tip (toward +a), rounder base; convex for these exponents
    bw = np.sign(b) * np.abs(b) ** (0.8 + 0.4 * kind_round)
    along = a + 0.0 * b
    across = bw * (1.0 - 0.25 * (1 - kind_round) * np.clip(a, 0, 1) ** 2)
    out = np.empty((n, _K, 2), np.float32)
    out[..., 0] = along[None, :]
    out[..., 1] = across[None, :] * aspect[:, None]
    return out


def _orient(centre, midrib, across_dir, half_len, outline):
    """World vertices (N, K, 3) from centre (N,3), unit axes (N,3) and unit outline (N,K,2)."""
    return (centre[:, None, :] + outline[..., 0:1] * (half_len[:, None, None] * midrib[:, None, :])
            + outline[..., 1:2] * (half_len[:, None, None] * across_dir[:, None, :]))


def _leaves_for_row(rng: np.random.Generator, p: SceneParams, side: int, kind: str, hrange: tuple,
                    gaps: list[tuple[float, float]], y_lo: float, y_hi: float, cam_range: tuple, row_depth: float,
                    z0: float = 0.0):
    """Leaves, stems, twine and fruit of one row (side +1 = left, -1 = right), standing at height z0."""
    k = _KINDS[kind]
    hw = p.corridor_width / 2.0 + p.row_setback      # the rows' base line
    spacing = 0.45 if kind != "young" else 0.3
    ys = np.arange(y_lo + rng.uniform(0, spacing), y_hi, spacing)
    ys = ys + rng.uniform(-0.06, 0.06, ys.size)
    keep = np.ones(ys.size, bool)
    for g0, g1 in gaps:
        keep &= ~((ys > g0 - 0.15) & (ys < g1 + 0.15))
    ys = ys[keep]
    # two plant lines per row: inner (toward the corridor) and outer
    lines = [(hw + 0.16, 1.0), (hw - p.row_setback + row_depth - 0.18, 0.55)]
    leaf_c, leaf_m, leaf_a, leaf_len, leaf_aspect, leaf_col, leaf_shade, leaf_round = [], [], [], [], [], [], [], []
    stems = []
    fruit = []
    reach = _reach_profile(rng, ys.size, p.overhang)
    for line_x, frac in lines:
        n_pl = ys.size
        if n_pl == 0:
            continue
        heights = rng.uniform(hrange[0], hrange[1], n_pl)
        px = side * (line_x + rng.uniform(-0.03, 0.03, n_pl))
        py = ys + (rng.uniform(-0.1, 0.1, n_pl) if frac < 1 else 0)
        # level of detail: fewer, larger leaves far from where the camera will be
        dist = np.clip(py - cam_range[1], 0, None) + np.clip(cam_range[0] - py, 0, None)
        lod = np.clip(dist / 3.0, 1.0, 4.0)
        plant_tone = rng.uniform(0.75, 1.25, n_pl)
        plant_hue = rng.uniform(-0.15, 0.15, n_pl)
        counts = np.maximum(4, (k["density"] * heights * frac / lod ** 2)).astype(np.int64)
        idx = np.repeat(np.arange(n_pl), counts)
        m = idx.size
        H = heights[idx]
        bare = k["bare"] * H
        z = bare + (H - bare) * rng.beta(1.3, 1.0, m)
        az = rng.uniform(0, 2 * np.pi, m)
        r = k["spread"] * (0.25 + 0.75 * rng.random(m) ** 0.7) * np.where(z > H * 0.85, 0.6, 1.0)
        cx = px[idx] + r * np.cos(az)
        cy = py[idx] + r * np.sin(az) * 0.8
        # leaves reaching into the corridor: limited by a smoothly varying reach
        lim = side * (hw - reach[idx % max(1, reach.size)] * (0.6 + 0.8 * (z / np.maximum(H, 1e-3)) * (1 - z / (H + 0.5))))
        inner = (cx - lim) * side < 0
        cx = np.where(inner, lim + (cx - lim) * 0.15, cx)
        cz = z + z0
        if z0 > 0:
            # plants on a bench: part of the foliage hangs over the bench's front edge
            hang = rng.random(m) < 0.3
            cz = np.where(hang, z0 - rng.uniform(0.0, 0.35, m), cz)
            cx = np.where(hang, side * (hw + rng.uniform(-0.05, 0.08, m)), cx)
        size = rng.uniform(k["size"][0], k["size"][1], m) * lod[idx] ** 0.85
        droop = np.radians(rng.uniform(10, 55, m))
        mid = np.stack([np.cos(az) * np.cos(droop), np.sin(az) * np.cos(droop), -np.sin(droop)], axis=1)
        twist = rng.uniform(-0.6, 0.6, m)
        acr = np.stack([-np.sin(az), np.cos(az), np.zeros(m)], axis=1)
        acr = acr * np.cos(twist)[:, None] + np.array([0, 0, 1.0])[None, :] * np.sin(twist)[:, None]
        acr /= np.linalg.norm(acr, axis=1, keepdims=True)
        centre = np.stack([cx + mid[:, 0] * size, cy + mid[:, 1] * size, cz + mid[:, 2] * size], axis=1)
        base_col = np.asarray(k["colour"], np.float32)
        tone = plant_tone[idx] * rng.uniform(0.7, 1.3, m)
        col = base_col[None, :] * tone[:, None]
        # hue: yellower (more red) or bluer, lower/older leaves yellow a bit
        old = np.clip((0.5 - z / np.maximum(H, 1e-3)), 0, 0.5) * rng.random(m)
        col[:, 0] *= 1.0 + plant_hue[idx] + 1.6 * old
        col[:, 2] *= 1.0 - 0.5 * plant_hue[idx]
        yellow = rng.random(m) < 0.015
        col[yellow] = np.array([0.16, 0.14, 0.03]) * rng.uniform(0.7, 1.2, (int(yellow.sum()), 1))
        # ambient occlusion: deeper into the row and lower = darker
        depth_in = np.clip((side * cx - hw) / row_depth, 0, 1)
        shade = (0.35 + 0.65 * (1 - depth_in) ** 1.5) * (0.55 + 0.45 * np.clip(z / 1.2, 0, 1))
        leaf_c.append(centre)
        leaf_m.append(mid)
        leaf_a.append(acr)
        leaf_len.append(size)
        leaf_aspect.append(k["aspect"] * rng.uniform(0.8, 1.2, m))
        leaf_col.append(col)
        leaf_shade.append(shade)
        leaf_round.append(np.full(m, 1.0 if kind == "cucumber" else 0.0))
        # stems (vertical quads) and twine to the wire above
        stems.append((px, py, heights + z0, frac, z0))
        if k["fruit"] and frac == 1.0:
            nf = int(n_pl * 1.5)
            j = rng.integers(0, n_pl, nf)
            fz = rng.uniform(0.35, 0.9, nf) * heights[j]
            fx = px[j] + side * rng.uniform(-0.05, 0.1, nf)
            fy = py[j] + rng.uniform(-0.1, 0.1, nf)
            ripe = rng.random(nf)
            fcol = np.where(ripe[:, None] < 0.4, np.array([[0.35, 0.03, 0.02]]),
                            np.where(ripe[:, None] < 0.6, np.array([[0.3, 0.12, 0.02]]),
                                     np.array([[0.08, 0.15, 0.03]])))
            if kind == "pepper":
                fcol = np.where(ripe[:, None] < 0.5, np.array([[0.3, 0.02, 0.01]]), np.array([[0.35, 0.2, 0.0]]))
            fruit.append((fx, fy, fz + z0, rng.uniform(0.025, 0.04, nf), fcol))
    return (leaf_c, leaf_m, leaf_a, leaf_len, leaf_aspect, leaf_col, leaf_shade, leaf_round), stems, fruit


def _reach_profile(rng: np.random.Generator, n: int, mean: float) -> np.ndarray:
    """Per-plant reach over the base line (m), smoothly varying along the row."""
    if n == 0:
        return np.zeros(1)
    raw = rng.gamma(2.0, mean / 2.0, n)
    k = np.array([0.25, 0.5, 0.25])
    return np.convolve(np.pad(raw, 1, mode="edge"), k, mode="valid")


def _stem_polys(stems, side: int, base_h: float, twine: bool = True):
    """Vertical thin quads for stems and (above the plants) white twine."""
    out_v, out_c, out_k = [], [], []
    for px, py, heights, frac, zb in stems:
        n = px.size
        w = 0.007
        z0 = np.full(n, max(base_h, zb))
        for (za, zb, col, width) in ((z0, heights, (0.05, 0.07, 0.02), w), (heights, np.full(n, 3.2),
                                                                              (0.55, 0.55, 0.5), 0.0015)):
            if width < w and (frac < 1 or not twine):
                continue
            v = np.zeros((n, _K, 3), np.float32)
            # a quad repeated to K vertices: (x-w, z0) (x+w, z0) (x+w, z1) (x-w, z1)
            q = [(-width, za), (width, za), (width, zb), (-width, zb)]
            for i in range(_K):
                dx, zz = q[min(i * 4 // _K, 3)]
                v[:, i, 0] = px + dx
                v[:, i, 1] = py
                v[:, i, 2] = zz
            out_v.append(v)
            out_c.append(np.tile(np.asarray(col, np.float32), (n, 1)) * np.random.default_rng(n).uniform(0.8, 1.2, (n, 1)))
            out_k.append(np.full(n, 1, np.uint8))
    return out_v, out_c, out_k


def _disc_polys(cx, cy, cz, r, normal_hint):
    """Small round polygons facing ``normal_hint`` (N, 3)."""
    n = cx.size
    nrm = normal_hint / np.linalg.norm(normal_hint, axis=1, keepdims=True)
    up = np.array([0, 0, 1.0])
    a = np.cross(nrm, up)
    bad = np.linalg.norm(a, axis=1) < 1e-6
    a[bad] = np.array([1.0, 0, 0])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(nrm, a)
    th = np.linspace(0, 2 * np.pi, _K, endpoint=False)
    c = np.stack([cx, cy, cz], axis=1)
    v = c[:, None, :] + r[:, None, None] * (np.cos(th)[None, :, None] * a[:, None, :]
                                           + np.sin(th)[None, :, None] * b[:, None, :])
    return v.astype(np.float32), nrm.astype(np.float32)


def build_scene(params: SceneParams, seed: int, cam_y: float = 0.0, cam_range: Optional[tuple] = None) -> Scene:
    """Generate the scene's textures, tables and polygons (deterministic for a seed).

    ``cam_y`` is where (along Y) the sensor mostly is (distractors are placed ahead of it),
    ``cam_range`` the (min, max) Y it visits (plants get fewer, larger leaves far from it).
    """
    cam_range = (cam_y, cam_y) if cam_range is None else cam_range
    rng = np.random.default_rng(seed)
    p = params
    hw = p.corridor_width / 2
    floor_tex = _floor_textures()[p.floor](rng)
    if tuple(p.floor_tint) != (1.0, 1.0, 1.0):
        floor_tex = tx.Texture(np.clip(floor_tex.pyramid[0] * np.asarray(p.floor_tint, np.float32), 0, 1),
                               floor_tex.texel_m)
    if p.cover == "soil":
        cover_tex = tx.soil(rng)
    elif p.cover == "same":
        cover_tex = floor_tex
    elif p.cover == "gravel":
        cover_tex = tx.gravel(rng)
    elif p.cover in ("foil_white", "foil_black"):
        cover_tex = tx.foil(rng, white=(p.cover == "foil_white"))
    else:
        cover_tex = tx.ground_cover(rng, white=(p.cover == "white"))
    backdrop = tx.foliage_backdrop(rng)
    noise_tex = tx.tileable_noise(rng, 256, 6, 5)
    row_depth = 0.75 + p.row_setback
    base_h = BASE_HEIGHT[p.base]
    base_d = {"bags": 0.2, "pots": 0.24, "ridge": 0.6, "slab": 0.16, "none": 0.0}[p.base]
    body_inset = 0.12 + p.row_setback
    y_lo = p.row_start
    y_hi = p.row_end
    dy = 0.02
    ygrid = np.arange(y_lo - 10.0, p.row_end + p.headland + 10.0, dy)
    bag_present, body_present, body_height, canopy_height, body_top = {}, {}, {}, {}, {}
    polys_parts = []
    fruit_all = []
    stems_all = []
    for side, kind, hr in ((1, p.plant_left, p.height_left), (-1, p.plant_right, p.height_right)):
        gaps = [(g0, g1) for (s, g0, g1) in p.gaps if s == side]
        if p.side_path is not None and p.side_path[0] in (side, 0):
            gaps.append((p.side_path[1], p.side_path[2]))
        in_row = (ygrid >= y_lo) & (ygrid <= y_hi)
        for g0, g1 in gaps:
            in_row &= ~((ygrid >= g0) & (ygrid <= g1))
        if p.base == "bags":
            period, length = 1.0, 0.92
        elif p.base == "ridge":           # a raised soil bed along the whole row
            period, length = 1.0, 1.01
        elif p.base == "slab":            # substrate slabs end to end on the gutter, thin joints
            period, length = 1.0, 0.985
        else:
            period, length = 0.45, 0.26
        ph = rng.uniform(0, period)
        bag = in_row & (np.mod(ygrid - y_lo + ph, period) < length) if p.base != "none" else np.zeros_like(in_row)
        bag_present[side] = bag
        body_present[side] = in_row
        # foliage body height follows a smooth random profile
        prof = tx.value_noise(rng, (1, ygrid.size), ygrid.size * dy / 2.0, 2)[0]
        h_mean = 0.5 * (hr[0] + hr[1])
        canopy = np.clip(h_mean + 0.5 * (hr[1] - hr[0]) * prof, 0.2, 3.0)
        canopy_height[side] = np.where(in_row, canopy, 0.0).astype(np.float32)
        body_height[side] = np.where(in_row, np.maximum(0.0, canopy * 0.8 - 0.05), 0.0).astype(np.float32)
        ragged = 0.15 * tx.value_noise(rng, (1, ygrid.size), ygrid.size * dy / 0.06, 1)[0]
        body_top[side] = np.where(in_row, np.maximum(0.0, body_height[side] + ragged), 0.0).astype(np.float32)
        z0 = BENCH_TOP if p.bench_side == side else 0.0
        if z0:
            canopy_height[side] = np.where(in_row, canopy + z0, 0.0).astype(np.float32)
        (lc, lm, la, ll, lasp, lcol, lsh, lround), stems, fruit = _leaves_for_row(
            rng, p, side, kind, hr, gaps, y_lo, y_hi, cam_range, row_depth, z0)
        for c, m, a, L, asp, col, sh, rd in zip(lc, lm, la, ll, lasp, lcol, lsh, lround):
            outline = _leaf_outline(asp.astype(np.float32), float(rd[0]) if rd.size else 0.0)
            v = _orient(c, m, a, L, outline)
            nrm = np.cross(m, a)
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            nrm[nrm[:, 2] < 0] *= -1
            polys_parts.append(dict(v=v, col=col, n=nrm, cls=PLANT, kind=0, shade=sh,
                                    gloss=np.full(col.shape[0], 0.15, np.float32)))
        stems_all.append((stems, side, kind))
        fruit_all.extend(fruit)
    # big overhanging leaves at the corridor edges
    # (things placed along the rows ahead of the sensor need rows ahead of it)
    if p.big_leaves and min(y_hi, cam_y + 7.0) > max(y_lo, cam_y + 0.8):
        nb = p.big_leaves
        side = np.where(rng.random(nb) < 0.5, 1, -1)
        by = rng.uniform(max(y_lo, cam_y + 0.8), min(y_hi, cam_y + 7.0), nb)
        bz = rng.uniform(0.15, 0.7, nb)
        L = rng.uniform(0.12, 0.22, nb)
        az = np.where(side > 0, np.pi, 0.0) + rng.uniform(-0.5, 0.5, nb)
        droop = np.radians(rng.uniform(15, 45, nb))
        mid = np.stack([np.cos(az) * np.cos(droop), np.sin(az) * np.cos(droop), -np.sin(droop)], axis=1)
        acr = np.stack([-np.sin(az), np.cos(az), np.zeros(nb)], axis=1)
        cx = side * (hw + p.row_setback + 0.05) + mid[:, 0] * L
        centre = np.stack([cx, by + mid[:, 1] * L, bz + mid[:, 2] * L], axis=1)
        outline = _leaf_outline(np.full(nb, 0.8, np.float32), 1.0)
        v = _orient(centre, mid, acr, L, outline)
        nrm = np.cross(mid, acr)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm[nrm[:, 2] < 0] *= -1
        col = np.array([0.06, 0.13, 0.025])[None, :] * rng.uniform(0.8, 1.3, (nb, 1))
        polys_parts.append(dict(v=v, col=col, n=nrm, cls=PLANT, kind=0, shade=np.full(nb, 0.9),
                                gloss=np.full(nb, 0.15, np.float32)))
    for stems, side, kind in stems_all:
        sv, sc, sk = _stem_polys(stems, side, base_h, twine=kind in ("tomato", "cucumber"))
        for v, c, k in zip(sv, sc, sk):
            nrm = np.tile(np.array([0, -1.0, 0], np.float32), (v.shape[0], 1))
            polys_parts.append(dict(v=v, col=c, n=nrm, cls=PLANT, kind=1, shade=np.full(v.shape[0], 0.7),
                                    gloss=np.zeros(v.shape[0], np.float32)))
    for fx, fy, fz, fr, fcol in fruit_all:
        v, nrm = _disc_polys(fx, fy, fz, fr, np.tile(np.array([0, -1.0, 0.2]), (fx.size, 1)))
        polys_parts.append(dict(v=v, col=fcol, n=nrm, cls=PLANT, kind=2, shade=np.full(fx.size, 0.8),
                                gloss=np.full(fx.size, 0.5, np.float32)))
    # floor-height distractors in the corridor: weeds (rosettes) of other colours
    if p.weeds and min(y_hi, cam_y + 4.5) > max(y_lo, cam_y + 0.9):
        nw = p.weeds
        wy = rng.uniform(max(y_lo, cam_y + 0.9), min(y_hi, cam_y + 4.5), nw)
        wx = rng.uniform(-hw + 0.05, hw - 0.05, nw)
        # yellow-green weeds, reddish amaranth, dry brown, dark clover green, pale grass
        palette = np.array([[0.17, 0.20, 0.03], [0.13, 0.05, 0.05], [0.20, 0.14, 0.07], [0.04, 0.12, 0.03],
                            [0.24, 0.24, 0.09]])
        per = rng.integers(5, 14, nw)
        idx = np.repeat(np.arange(nw), per)
        m = idx.size
        az = rng.uniform(0, 2 * np.pi, m)
        L = rng.uniform(0.02, 0.06, m) * rng.uniform(0.7, 1.8, nw)[idx]
        mid = np.stack([np.cos(az), np.sin(az), np.full(m, 0.25)], axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        acr = np.stack([-np.sin(az), np.cos(az), np.zeros(m)], axis=1)
        centre = np.stack([wx[idx] + mid[:, 0] * L, wy[idx] + mid[:, 1] * L, 0.008 + mid[:, 2] * L], axis=1)
        outline = _leaf_outline(np.full(m, 0.5, np.float32), 0.0)
        v = _orient(centre, mid, acr, L, outline)
        nrm = np.cross(mid, acr)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm[nrm[:, 2] < 0] *= -1
        col = palette[rng.integers(0, len(palette), nw)][idx] * rng.uniform(0.8, 1.2, (m, 1))
        polys_parts.append(dict(v=v, col=col, n=nrm, cls=WEED, kind=3, shade=np.full(m, 1.0),
                                gloss=np.zeros(m, np.float32)))
    if p.debris:
        nd = p.debris
        # dead leaves lying flat
        dyy = rng.uniform(cam_y + 1.0, cam_y + 5.0, nd)
        dxx = rng.uniform(-hw + 0.05, hw - 0.05, nd)
        az = rng.uniform(0, 2 * np.pi, nd)
        L = rng.uniform(0.03, 0.07, nd)
        mid = np.stack([np.cos(az), np.sin(az), np.zeros(nd)], axis=1)
        acr = np.stack([-np.sin(az), np.cos(az), np.zeros(nd)], axis=1)
        centre = np.stack([dxx, dyy, np.full(nd, 0.004)], axis=1)
        v = _orient(centre, mid, acr, L, _leaf_outline(np.full(nd, 0.5, np.float32), 0.0))
        col = np.array([0.2, 0.13, 0.05])[None, :] * rng.uniform(0.6, 1.3, (nd, 1))
        polys_parts.append(dict(v=v, col=col, n=np.tile(np.array([0, 0, 1.0]), (nd, 1)), cls=WEED, kind=3,
                                shade=np.ones(nd), gloss=np.zeros(nd, np.float32)))
        # a garden hose snaking along the corridor (flat quads, 2.5 cm wide)
        t = np.linspace(0, 1, 120)
        hy = cam_y + 0.8 + 5.0 * t
        hx = (hw - 0.15) * np.sin(2 * np.pi * (0.6 * t + rng.uniform(0, 1))) * rng.uniform(0.4, 0.9)
        d = np.stack([np.gradient(hx), np.gradient(hy)], axis=1)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        nx, ny = -d[:, 1] * 0.0125, d[:, 0] * 0.0125
        q = np.zeros((t.size - 1, _K, 3), np.float32)
        corners = [(0, 1), (1, 1), (1, -1), (0, -1)]
        for i in range(_K):
            a, sg = corners[min(i * 4 // _K, 3)]
            q[:, i, 0] = hx[a:a + t.size - 1] + sg * nx[a:a + t.size - 1]
            q[:, i, 1] = hy[a:a + t.size - 1] + sg * ny[a:a + t.size - 1]
            q[:, i, 2] = 0.02
        hose_col = np.array([0.45, 0.12, 0.02]) if rng.random() < 0.5 else np.array([0.05, 0.16, 0.05])
        polys_parts.append(dict(v=q, col=np.tile(hose_col, (q.shape[0], 1)), n=np.tile(np.array([0, 0, 1.0]),
                                (q.shape[0], 1)), cls=WEED, kind=3, shade=np.ones(q.shape[0]),
                                gloss=np.full(q.shape[0], 0.4, np.float32)))
    polys_parts.extend(_row_details(rng, p, base_h, base_d, bag_present, ygrid, cam_range))
    tray_boxes = []
    if p.trays and min(y_hi, cam_y + 5.5) > max(y_lo, cam_y + 0.9):
        tray_boxes, seedlings = _trays(rng, p, cam_y, y_lo, y_hi)
        polys_parts.append(seedlings)
    polys = _concat_polys(polys_parts)
    rails = []
    if p.rails:
        for side in (1, -1):
            # two steel tubes on brackets: one just inside the corridor edge, one under the row
            rails.append((side * (hw - 0.07), 0.1, 0.0255))
            rails.append((side * (hw + 0.18), 0.1, 0.0255))
    boxes = []
    if p.obstacle == "cart":
        y = p.obstacle_y
        steel = np.array([0.42, 0.43, 0.45])
        boxes.append((np.array([-0.34, y, 0.18]), np.array([0.34, y + 1.2, 0.24]), steel, OBSTACLE))   # platform
        for xs in (-0.34, 0.31):
            for ys in (y, y + 1.17):
                boxes.append((np.array([xs, ys, 0.24]), np.array([xs + 0.03, ys + 0.03, 1.0]), steel, OBSTACLE))
            boxes.append((np.array([xs, y, 0.97]), np.array([xs + 0.03, y + 1.2, 1.0]), steel, OBSTACLE))
        boxes.append((np.array([-0.3, y + 0.05, 0.24]), np.array([0.3, y + 0.45, 0.55]), np.array([0.05, 0.2, 0.08]),
                      OBSTACLE))   # green harvest crates
        boxes.append((np.array([-0.3, y + 0.05, 0.55]), np.array([0.3, y + 0.45, 0.86]), np.array([0.05, 0.18, 0.07]),
                      OBSTACLE))
        boxes.append((np.array([-0.3, y + 0.5, 0.24]), np.array([0.3, y + 0.9, 0.5]), np.array([0.03, 0.03, 0.035]),
                      OBSTACLE))   # black crate
        boxes.append((np.array([-0.3, y + 0.1, 0.0]), np.array([0.3, y + 0.25, 0.18]), np.array([0.03, 0.03, 0.03]),
                      OBSTACLE))   # wheels / axle
    elif p.obstacle == "box":
        y = p.obstacle_y
        boxes.append((np.array([-0.4, y, 0.0]), np.array([0.4, y + 0.6, 1.75]), np.array([0.45, 0.33, 0.2]), OBSTACLE))
    elif p.obstacle == "person":
        y = p.obstacle_y
        boxes.append((np.array([-0.22, y, 0.0]), np.array([0.22, y + 0.3, 0.85]), np.array([0.06, 0.07, 0.12]), OBSTACLE))
        boxes.append((np.array([-0.25, y, 0.85]), np.array([0.25, y + 0.3, 1.45]), np.array([0.5, 0.12, 0.08]), OBSTACLE))
        boxes.append((np.array([-0.1, y + 0.05, 1.45]), np.array([0.1, y + 0.25, 1.72]), np.array([0.5, 0.35, 0.28]), OBSTACLE))
    if p.bench_side:
        s = p.bench_side
        x0, x1 = sorted((s * hw, s * (hw + row_depth)))
        metal = np.array([0.2, 0.21, 0.22])
        boxes.append((np.array([x0, y_lo, BENCH_TOP - 0.05]), np.array([x1, y_hi, BENCH_TOP]), metal, STRUCTURE))
        for yl in np.arange(y_lo + 0.5, y_hi, 1.8):
            xl = s * (hw + 0.04)
            boxes.append((np.array([min(xl, xl + s * 0.04), yl, 0.0]),
                          np.array([max(xl, xl + s * 0.04), yl + 0.04, BENCH_TOP - 0.05]), metal * 1.3, STRUCTURE))
    wet = []
    for _ in range(p.wet_patches):
        wet.append((rng.uniform(-hw, hw), rng.uniform(cam_y + 1.0, cam_y + 6.0), rng.uniform(0.1, 0.35),
                    rng.uniform(0.2, 0.8)))
    boxes.extend(tray_boxes)
    moss = []
    for _ in range(p.moss):
        moss.append((rng.uniform(-hw, hw), rng.uniform(cam_y + 0.8, cam_y + 6.0), rng.uniform(0.08, 0.4),
                     rng.uniform(0.15, 1.2)))
    sc = Scene(params=p, seed=seed, floor_tex=floor_tex, cover_tex=cover_tex, backdrop_tex=backdrop, polys=polys,
               y0=float(ygrid[0]), dy=dy, bag_present=bag_present, body_present=body_present,
               body_height=body_height, body_top=body_top, canopy_height=canopy_height, base_height=base_h, base_depth=base_d,
               body_inset=body_inset, row_depth=row_depth, rails=rails, boxes=boxes, wet=wet, noise_tex=noise_tex,
               setback=p.row_setback, moss=moss, body_floor=_body_floor(p))
    if p.bench_side:
        # the bench row: plants sit on the bench, no bags on the floor, floor visible beneath
        s = p.bench_side
        sc.bag_present[s] = np.zeros_like(sc.bag_present[s])
        sc.body_present[s] = np.zeros_like(sc.body_present[s])
        sc.body_top[s] = np.zeros_like(sc.body_top[s])
    log.debug("scene %d: %d polygons", seed, polys.verts.shape[0])
    return sc


def _body_floor(p: SceneParams) -> float:
    """Rows standing back on a ground cover without bases show their bare (de-leafed) stems:
    the foliage body starts at 80 % of the lowest bare stem height (else at the floor)."""
    if p.row_setback <= 0 or p.base != "none":
        return 0.0
    return 0.8 * min(_KINDS[k]["bare"] * h[0] for k, h in ((p.plant_left, p.height_left),
                                                          (p.plant_right, p.height_right)))


def _trays(rng: np.random.Generator, p: SceneParams, cam_y: float, y_lo: float, y_hi: float):
    """Seedling trays standing in the corridor (black plastic, 0.6 x 0.4 m, 5 cm high), most of
    them along a row's edge: the boxes and the seedlings (small leaves, < 3 cm above the tray)."""
    hw = p.corridor_width / 2
    boxes, parts = [], []
    n = p.trays
    ty = rng.uniform(max(y_lo, cam_y + 0.9), min(y_hi, cam_y + 5.5), n)
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    along_edge = rng.random(n) < 0.7
    tw, tl, th = 0.4, 0.6, 0.05
    tx_ = np.where(along_edge, side * (hw - tw / 2 - rng.uniform(-0.05, 0.08, n)),
                   rng.uniform(-hw + tw / 2, hw - tw / 2, n))
    tray_col = np.array([0.035, 0.035, 0.04])
    cx, cy = [], []
    for x, y in zip(tx_, ty):
        boxes.append((np.array([x - tw / 2, y, 0.0]), np.array([x + tw / 2, y + tl, th]), tray_col, WEED))
        gx, gy = np.meshgrid(np.linspace(-tw / 2 + 0.03, tw / 2 - 0.03, 6), np.linspace(0.03, tl - 0.03, 9))
        cx.append(x + gx.ravel())
        cy.append(y + gy.ravel())
    cx, cy = np.concatenate(cx), np.concatenate(cy)
    per = 3                                     # leaves per seedling
    idx = np.repeat(np.arange(cx.size), per)
    m = idx.size
    az = rng.uniform(0, 2 * np.pi, m)
    L = rng.uniform(0.008, 0.018, m)
    mid = np.stack([np.cos(az), np.sin(az), np.full(m, 0.35)], axis=1)
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    acr = np.stack([-np.sin(az), np.cos(az), np.zeros(m)], axis=1)
    centre = np.stack([cx[idx] + mid[:, 0] * L, cy[idx] + mid[:, 1] * L, th + 0.012 + mid[:, 2] * L], axis=1)
    v = _orient(centre, mid, acr, L, _leaf_outline(np.full(m, 0.7, np.float32), 0.5))
    nrm = np.cross(mid, acr)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm[nrm[:, 2] < 0] *= -1
    col = np.array([0.07, 0.16, 0.03])[None, :] * rng.uniform(0.75, 1.25, (m, 1))
    parts = dict(v=v, col=col, n=nrm, cls=WEED, kind=3, shade=np.full(m, 0.9), gloss=np.full(m, 0.1, np.float32))
    return boxes, parts


def _quad_strip(xs: np.ndarray, ys: np.ndarray, zs: np.ndarray, half_w: float, vertical: bool) -> np.ndarray:
    """Quads (N-1, K, 3) along a polyline, ``half_w`` wide (horizontally or vertically)."""
    n = xs.size - 1
    q = np.zeros((n, _K, 3), np.float32)
    d = np.stack([np.diff(xs), np.diff(ys)], axis=1)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    corners = [(0, 1), (1, 1), (1, -1), (0, -1)]
    for i in range(_K):
        a, sg = corners[min(i * 4 // _K, 3)]
        sl = slice(a, a + n)
        if vertical:
            q[:, i, 0], q[:, i, 1], q[:, i, 2] = xs[sl], ys[sl], zs[sl] + sg * half_w
        else:
            q[:, i, 0] = xs[sl] - sg * half_w * d[:, 1]
            q[:, i, 1] = ys[sl] + sg * half_w * d[:, 0]
            q[:, i, 2] = zs[sl]
    return q


def _row_details(rng: np.random.Generator, p: SceneParams, base_h: float, base_d: float, bag_present: dict,
                 ygrid: np.ndarray, cam_range: tuple) -> list[dict]:
    """Black drip lines on the bags/pots and, for high-wire tomatoes, the lowered stems lying
    along the row above the bags (near the sensor's path only: they are thin)."""
    parts = []
    hw = p.corridor_width / 2
    y0 = max(p.row_start, cam_range[0] - 1.0)
    y1 = min(p.row_end, cam_range[1] + 9.0)
    if y1 <= y0:
        return parts
    for side, kind in ((1, p.plant_left), (-1, p.plant_right)):
        if p.bench_side == side:
            continue
        if p.base in ("bags", "pots", "slab"):
            ys = np.arange(y0, y1, 0.25)
            xs = np.full(ys.size, side * (hw + p.row_setback + 0.06)) + 0.01 * np.sin(ys * 3.0 + side)
            zs = np.full(ys.size, base_h + 0.012)
            q = _quad_strip(xs, ys, zs, 0.008, vertical=False)
            on = bag_present[side][np.clip(((ys[:-1] - ygrid[0]) / (ygrid[1] - ygrid[0])).astype(int), 0,
                                           ygrid.size - 1)]
            q = q[on] if p.base in ("bags", "slab") else q
            if q.shape[0]:
                parts.append(dict(v=q, col=np.tile(np.array([0.02, 0.02, 0.022]), (q.shape[0], 1)),
                                  n=np.tile(np.array([0, 0, 1.0]), (q.shape[0], 1)), cls=BASE, kind=1,
                                  shade=np.full(q.shape[0], 0.8), gloss=np.full(q.shape[0], 0.6, np.float32)))
        if kind == "tomato":
            # lowered stems: two or three sagging stems along the row at 0.2-0.45 m
            for k in range(3):
                ys = np.arange(y0, y1, 0.12)
                zs = base_h + 0.12 + 0.1 * k + 0.05 * np.sin(ys * rng.uniform(1.5, 3.0) + rng.uniform(0, 6))
                xs = side * (hw + p.row_setback + 0.12 + 0.05 * k) + 0.02 * np.sin(ys * 2.3 + k)
                q = _quad_strip(xs, ys, zs, 0.007, vertical=True)
                col = np.array([0.07, 0.09, 0.03]) * rng.uniform(0.8, 1.2)
                parts.append(dict(v=q, col=np.tile(col, (q.shape[0], 1)),
                                  n=np.tile(np.array([-side, 0, 0.0]), (q.shape[0], 1)), cls=PLANT, kind=1,
                                  shade=np.full(q.shape[0], 0.6), gloss=np.zeros(q.shape[0], np.float32)))
    return parts


def _concat_polys(parts: list[dict]) -> Polys:
    if not parts:
        z = np.zeros((0, _K, 3), np.float32)
        return Polys(z, np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.uint8),
                     np.zeros(0, np.uint8), np.zeros(0, np.float32), np.zeros(0, np.float32))
    verts = np.concatenate([d["v"] for d in parts]).astype(np.float32)
    albedo = np.concatenate([np.asarray(d["col"], np.float32) for d in parts])
    normal = np.concatenate([np.asarray(d["n"], np.float32) for d in parts])
    cls = np.concatenate([np.full(d["v"].shape[0], d["cls"], np.uint8) for d in parts])
    kind = np.concatenate([np.full(d["v"].shape[0], d["kind"], np.uint8) for d in parts])
    shade = np.concatenate([np.asarray(d["shade"], np.float32) for d in parts])
    gloss = np.concatenate([np.asarray(d["gloss"], np.float32) for d in parts])
    return Polys(verts, np.clip(albedo, 0, 1), normal, cls, kind, shade, gloss)
