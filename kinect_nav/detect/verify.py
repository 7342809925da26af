"""Verification in the floor plane: the paper's steps propose edge lines, geometry decides.

Every proposal is an image line (``col = a * row + b``).  This stage measures,
for each, what the floor says about it (:class:`FloorEdge`), then scores every
left/right pair as a corridor (:func:`score_pair`) and keeps the best
(:func:`choose_pair`).  A pair is a corridor when

* **both lines lie on the floor**: where depth is valid, the points under the
  line stand within ``verify_line_height_m`` of this frame's floor plane along
  most of the line (a line through stems, posts or the sides of pots does not);
* **they are near-parallel on the floor** (``verify_max_angle_deg``) and
  **the corridor width is in range** (``steering.corridor_width_*``);
* **inside the pair the floor is one material**: the samples between the lines
  stand on the floor and share one appearance, brightness kept (a cast shadow,
  a darker sample of the same chromaticity, is the same material); and no
  other long floor line runs parallel inside it (a material boundary: the
  path's edge on foil of the same height);
* **outside, the floor differs on each side**: by height (what stands there),
  by appearance (brightness included: grey concrete and white foil differ), or
  by what stands over it (the floor under a bench is the corridor's own
  material with the bench above it).  A brightness drop that keeps
  chromaticity (a shadow) is weak evidence only.

The score is the product of these terms in [0, 1]; it becomes the detection's
``score``, which the steering confidence is multiplied by, so a pair that is
not verified is never steered by.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import cv2
import numpy as np

from kinect_nav.detect.arrays import gather, linspace
from kinect_nav.detect.bridge import ImageLine
from kinect_nav.detect.relations import Relation
from kinect_nav.detect.sources import Source
from kinect_nav.geometry import Intrinsics, Mount, pixels_to_floor, world_to_pixel

#: the farthest floor distance a line is measured to (beyond it the Kinect's depth is gone)
MAX_Y_M = 6.0


@dataclass(frozen=True)
class FloorMaps:
    """The per-frame maps the verification reads (reduced ROI grid, ``s`` full px per cell)."""

    height: np.ndarray        # float32 signed height above this frame's floor (valid where ``valid``)
    valid: np.ndarray         # bool: a depth reading in range
    colour: np.ndarray        # uint8 RGB (reduced, lightly blurred)
    canny: np.ndarray         # uint8 full-resolution Canny of the ROI rows (0/255)
    r0: int                   # first full-image row of the ROI
    s: int                    # reduction factor
    intr: Intrinsics          # full-image colour intrinsics
    mount: Mount              # the mount the floor is measured with (calibrated or this frame's)
    texture: Optional[np.ndarray] = None   # float32 local contrast (std / mean of the grey level)
    depth: Optional[np.ndarray] = None     # full-image float32 z-depth (m; 0 = none): what stands over it
    fronts: Optional[list] = None          # (x0, slope, side sign) of structure fronts over this floor (a bench)
    #: what this frame's maps already said (floor edges by proposal, pair terms by pair): the stage
    #: decides twice, the second time with the floor segments added, and reads each line and pair once
    cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def cell(self, u: np.ndarray, v: np.ndarray):
        """Reduced-grid (row, col) of full-image pixels and whether they lie inside the ROI."""
        ri = np.floor((np.asarray(v, np.float64) - self.r0) / self.s).astype(np.intp)
        ci = np.floor(np.asarray(u, np.float64) / self.s).astype(np.intp)
        hh, ww = self.valid.shape
        ok = (ri >= 0) & (ri < hh) & (ci >= 0) & (ci < ww)
        return np.minimum(np.maximum(ri, 0), hh - 1), np.minimum(np.maximum(ci, 0), ww - 1), ok


@dataclass(frozen=True)
class FloorEdge:
    """One proposed edge line and what the floor says about it."""

    line: ImageLine           # full-image coordinates
    source: Source            # which proposal stage made it
    x0: float                 # floor line X = x0 + slope * Y (paper frame, metres)
    slope: float
    y_lo: float               # floor support range along Y (metres)
    y_hi: float
    on_floor: tuple           # share of depth-valid samples where the floor reaches the line, as a
                              # (left, right) edge: at the line or just inward of it
    n_depth: int              # depth-valid samples
    canny: float              # share of samples with a Canny pixel on the line
    pixels: Optional[tuple] = None   # (rows, cols) of the edge pixels the proposal carried
    blind: bool = False       # no depth along it (the sun took it): on the floor taken as BLIND_ON

    @property
    def angle(self) -> float:
        return math.atan(self.slope)

    def x_at(self, y) -> np.ndarray:
        return self.x0 + self.slope * np.asarray(y, np.float64)

    def x(self, y: float) -> float:
        """:meth:`x_at` of one Y, in Python floats (the same IEEE arithmetic, without numpy's per-call cost)."""
        return self.x0 + self.slope * y

    @property
    def length_m(self) -> float:
        return (self.y_hi - self.y_lo) * math.sqrt(1.0 + self.slope * self.slope)


@dataclass(frozen=True)
class PairScore:
    score: float
    terms: dict


def floor_edge(line: ImageLine, source: Source, maps: FloorMaps, horizon_at, line_height_m: float,
               samples: int = 32, pixels=None) -> Optional[FloorEdge]:
    """Measure one image line against the floor; None where it does not reach the floor."""
    return floor_edges([(line, source, pixels)], maps, horizon_at, line_height_m, samples)[0]


def floor_edges(proposals, maps: FloorMaps, horizon_at, line_height_m: float, samples: int = 32) -> list:
    """:func:`floor_edge` of every (line, source, pixels) proposal, all lines in one pass of array
    operations (the per-call cost of numpy, not the arithmetic, is what a line costs).

    A proposal already measured on these maps (the stage's second decision repeats the cheap
    proposals) is taken from ``maps.cache``, the same :class:`FloorEdge` object: every line's
    arithmetic is its own row of the arrays, so measuring fewer lines at once changes no value."""
    if not proposals:
        return []
    lo = [max(float(p[0].row_min), horizon_at(p[0].col((p[0].row_min + p[0].row_max) * 0.5)) + 4.0,
              float(maps.r0)) for p in proposals]
    cache = maps.cache.setdefault("floor_edges", {})
    # the pixels' identity is in the key (the edge carries them); the cache holds them, so no id is reused
    keys = [(p[0], p[1], id(p[2]), lk, line_height_m, samples) for p, lk in zip(proposals, lo)]
    todo = {}
    for k, key in enumerate(keys):
        if key not in cache and key not in todo:
            todo[key] = k
    if todo:
        idx = list(todo.values())
        got = _measure_lines([proposals[k] for k in idx], np.array([lo[k] for k in idx]), maps, line_height_m,
                             samples)
        for key, k, fe in zip(todo, idx, got):
            cache[key] = (proposals[k][2], fe)
    return [cache[key][1] for key in keys]


def _measure_lines(proposals, lo: np.ndarray, maps: FloorMaps, line_height_m: float, samples: int) -> list:
    """The measurement of :func:`floor_edges` (``lo``: each line's first floor row)."""
    n = len(proposals)
    a = np.array([p[0].a for p in proposals])
    b = np.array([p[0].b for p in proposals])
    hi = np.array([float(p[0].row_max) for p in proposals])
    t = linspace(0.0, 1.0, samples)
    v = lo[:, None] + (hi - lo)[:, None] * t[None, :]
    u = a[:, None] * v + b[:, None]
    X, Y, ok = pixels_to_floor(u, v, maps.intr, maps.mount)
    ok &= (Y > 0.05) & (Y < MAX_Y_M) & (u >= 0) & (u < maps.intr.width) & ((hi - lo) >= 6)[:, None]
    cnt = ok.sum(axis=1)
    w = ok.astype(np.float64)
    Xz, Yz = np.where(ok, X, 0.0), np.where(ok, Y, 0.0)
    den = np.maximum(cnt, 1)
    ym, xm = Yz.sum(axis=1) / den, Xz.sum(axis=1) / den
    dy = (Yz - ym[:, None]) * w
    slope = (dy * (Xz - xm[:, None])).sum(axis=1) / np.maximum((dy * dy).sum(axis=1), 1e-12)
    x0 = xm - slope * ym
    ri, ci, inside = maps.cell(np.where(ok, u, -1.0), np.where(ok, v, -1.0))
    inside &= ok
    # the floor reaches the line: at the line's own cell or the next two inward of it (an edge
    # on the foot of a face, a rail or a bag has the face's depth on the line itself); inward is
    # +column for a left edge, -column for a right one.  One gather for the five columns.
    ww = maps.valid.shape[1]
    cc = np.minimum(np.maximum(ci[..., None] + _OFFSETS, 0), ww - 1)
    rr = ri[..., None]
    flat = rr * ww + cc
    dv = gather(maps.valid, flat) & inside[..., None]
    hit = dv & (np.abs(gather(maps.height, flat)) <= np.float32(line_height_m))
    on, n_depth = [], np.zeros(n, np.int64)
    for c1, c2 in ((1, 2), (3, 4)):     # at or inward: columns 0, 1, 2 (left) or 0, 3, 4 (right)
        seen = (dv[..., 0] | dv[..., c1] | dv[..., c2]).sum(axis=1)
        got = (hit[..., 0] | hit[..., c1] | hit[..., c2]).sum(axis=1)
        n_depth = np.maximum(n_depth, seen)
        on.append(np.where(seen > 0, got / np.maximum(seen, 1), 0.0))
    canny = canny_shares(maps, u, v - maps.r0, ok)
    Ymin = np.where(ok, Y, np.inf).min(axis=1)
    Ymax = np.where(ok, Y, -np.inf).max(axis=1)
    blind = (n_depth < MIN_LINE_DEPTH) & (canny >= BLIND_CANNY) & ((Ymax - Ymin) >= BLIND_SPAN_M)
    out = []
    for k, (line, source, pixels) in enumerate(proposals):
        if cnt[k] < MIN_LINE_SAMPLES:
            out.append(None)
            continue
        onk = (BLIND_ON, BLIND_ON) if blind[k] else (float(on[0][k]), float(on[1][k]))
        out.append(FloorEdge(line, source, float(x0[k]), float(slope[k]), float(Ymin[k]), float(Ymax[k]),
                             onk, int(n_depth[k]), float(canny[k]), pixels, bool(blind[k])))
    return out


#: a line's on-floor share is its measure where at least this many of its samples (at it or
#: inward) have a depth reading
MIN_LINE_DEPTH = 4

#: a proposal is measured on the floor where at least this many of its samples project there, in
#: view (ahead of the sensor, within MAX_Y_M); fewer: it is no floor line (None)
MIN_LINE_SAMPLES = 4

#: a line with fewer depth readings is a *blind* edge where a Canny pixel lies on this share of it,
#: over at least BLIND_SPAN_M of the floor: noon sun on a bright floor (white foil, a pale path) is
#: beyond the Kinect's infrared, and the floor plane still holds there, so the image's long
#: straight edge is taken as on the floor
BLIND_CANNY = 0.8
BLIND_SPAN_M = 1.5

#: the on-floor share a blind edge is taken at: short of the 0.6 a measured line needs, so its
#: pair's geometric bound is 0.625 of a measured pair's (a raised line along the corridor without
#: depth, a sunlit bag's top edge, lies farther out on the floor than it is).  Tuning sets (15989
#: random corridor frames, 3403 negative; before: 8545 detected, 157 wrong, 0 false): 0.6 gave
#: 8649 / 154 (of the frames it added, 48 at 0.5-0.6 with 5 wrong), 0.5 gave 8613 / 150, 0 false
BLIND_ON = 0.5


def _canny_near(maps: FloorMaps, tol: int = 2) -> np.ndarray:
    """Whether a Canny pixel lies within ``tol`` columns of each ROI pixel, for the columns
    -tol .. width-1+tol (bool, (rows, width + 2 tol)), made once per frame: a line's samples then read
    one pixel each instead of 2 tol + 1."""
    key = ("canny_near", tol)
    near = maps.cache.get(key)
    if near is None:
        hh, ww = maps.canny.shape
        q = np.zeros((hh, ww + 4 * tol), bool)
        q[:, 2 * tol: 2 * tol + ww] = maps.canny > 0
        near = q[:, : ww + 2 * tol].copy()
        for d in range(1, 2 * tol + 1):
            near |= q[:, d: d + ww + 2 * tol]
        maps.cache[key] = near
    return near


def canny_shares(maps: FloorMaps, u: np.ndarray, v_roi: np.ndarray, ok: np.ndarray, tol: int = 2) -> np.ndarray:
    """Per line (row of ``u``/``v_roi``): the share of its samples with a Canny pixel within ``tol``
    columns (a column beyond the image reads the columns of the image nearest it)."""
    hh, ww = maps.canny.shape
    r = np.rint(v_roi).astype(np.intp)
    c = np.rint(u).astype(np.intp)
    good = ok & (r >= 0) & (r < hh)
    r = np.minimum(np.maximum(r, 0), hh - 1)
    c = np.minimum(np.maximum(c, -tol), ww - 1 + tol) + tol
    near = _canny_near(maps, tol)
    hitc = gather(near, r * near.shape[1] + c) & good
    return np.where(good.sum(axis=1) > 0, hitc.sum(axis=1) / np.maximum(good.sum(axis=1), 1), 0.0)


#: the columns read around a line's cell, and which of them are "at or inward" for each side
_OFFSETS = np.array([0, 1, 2, -1, -2])
_INWARD_LEFT = [0, 1, 2]
_INWARD_RIGHT = [0, 3, 4]


# --------------------------------------------------------------------------- appearance

def _appearance(rgb: np.ndarray):
    """(brightness, chromaticity) of samples (N, 3 or 4): brightness kept, not thrown away."""
    x = rgb[:, :3].astype(np.float32) + 1.0
    L = x.sum(axis=1)
    return L, x / L[:, None]


#: the side (reduced cells) of the window the local texture is read over
TEXTURE_WINDOW = 5


def local_texture(rgb: np.ndarray, k: int = TEXTURE_WINDOW, grey: Optional[np.ndarray] = None) -> np.ndarray:
    """Local contrast of the grey level (std / mean over k x k), float32: a cast shadow scales the
    brightness and keeps it; gravel beside paving, or smooth foil beside concrete, changes it.
    ``grey``: the grey image of ``rgb`` where the caller already has it."""
    if grey is None:
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    g = grey.astype(np.float32)
    mu = cv2.blur(g, (k, k))
    mu2 = cv2.blur(g * g, (k, k))
    sd = np.sqrt(np.maximum(mu2 - mu * mu, 0.0))
    return sd / (mu + 8.0)


def _stats(samples: np.ndarray) -> np.ndarray:
    """The (upper) medians of a sample set (N, 3 or 4), float32, by one partial sort of all its
    columns: [brightness, chromaticity (3), colour (3), texture (the 4th column, where there is one)].
    The same order statistics as a median of each alone, so the same values."""
    L, c = _appearance(samples)
    cols = np.concatenate([L[:, None], c, samples.astype(np.float32)], axis=1)
    k = cols.shape[0] // 2
    return np.partition(cols, k, axis=0)[k]


#: the chromaticity difference (L1 of two :func:`_stats`' medians) within which two floors are one
#: material in a cast shadow's light
SHADOW_DC = 0.05
#: the brightness ratio (the second floor over the first) up to which 'same' holds
SAME_Q_MAX = 1.25


def _brightness_ratio(a: np.ndarray, b: np.ndarray) -> float:
    """How many times as bright the second of two :func:`_stats` is."""
    return float(b[0]) / max(float(a[0]), 1e-6)


def _chroma_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The L1 distance of two :func:`_stats`' median chromaticities."""
    return float(np.abs(a[1:4] - b[1:4]).sum())


def _texture_ratio(a: np.ndarray, b: np.ndarray) -> float:
    """How many times more textured one of two :func:`_stats` (with the texture column) is than the
    other."""
    ta, tb = float(a[7]) + 0.01, float(b[7]) + 0.01
    return max(ta, tb) / min(ta, tb)


def _relation(a: np.ndarray, b: np.ndarray, texture: bool) -> Relation:
    """:func:`appearance_relation` from the two sets' :func:`_stats` (``texture``: both have it)."""
    dc = _chroma_distance(a, b)
    q = _brightness_ratio(a, b)
    clip_a, clip_b = _saturated(a[4:7]), _saturated(b[4:7])
    # where the sun clipped one side and not the other, its chromaticity and texture are lost and its
    # brightness is only a lower bound: the same floor in sun beside its own shade, or another
    # material, cannot be told apart
    if clip_a != clip_b:
        return Relation.UNCLEAR
    # how many times more textured one set is than the other (not where the sun clipped either:
    # no texture left to compare); another surface: a shadow keeps the texture's contrast
    if texture and not (clip_a or clip_b) and _texture_ratio(a, b) > TEXTURE_RATIO:
        return Relation.DIFFERENT
    if dc < 0.035 and 0.8 <= q <= SAME_Q_MAX:
        return Relation.SAME
    if dc < SHADOW_DC and 0.25 <= q < 0.8:
        return Relation.SHADOW
    if 0.25 <= q < 0.8 and _sky_shift(a[1:4], float(b[1]), float(b[2]), float(b[3]), dc):
        return Relation.SKY_SHADOW
    return Relation.DIFFERENT


def _sky_shift(c_lit, c0, c1, c2, dc):
    """Whether chromaticity (``c0``, ``c1``, ``c2``) of a darker floor is the coloured floor of
    chromaticity ``c_lit`` in a cast shadow under the sun: lit by the sky alone, it is bluer and
    less red than in the sun and sky together, by at most SKY_SHADOW_DC in all (``dc``, the L1
    distance), and it keeps at least half of the floor's colour (its distance from grey). Only a
    coloured floor (more than SKY_COLOURED from grey: red or ochre brick) is read so: beside a grey
    path, a darker, slightly bluer strip is as often a black mat or foil.

    The one model for a median (:func:`_relation`: Python floats, a bool) and for samples
    (:func:`same_material`: arrays, a mask); the caller checks the brightness drop."""
    dev_lit = _grey_distance(c_lit)
    if dev_lit <= SKY_COLOURED:
        return False
    third = 1.0 / 3.0
    dev = abs(c0 - third) + abs(c1 - third) + abs(c2 - third)
    return (dc < SKY_SHADOW_DC) & (c2 >= float(c_lit[2])) & (c0 <= float(c_lit[0])) & (dev >= 0.5 * dev_lit)


def _grey_distance(c) -> float:
    """The L1 distance of chromaticity ``c`` (3) from grey (1/3 each)."""
    return sum(abs(float(x) - 1.0 / 3.0) for x in c)


#: the chromaticity shift (L1) a sky-lit shadow may have on a coloured floor: the shadow of a low
#: crop's row on a red brick path under a low sun shifts it by 0.076 (round 41, rand9173_003), a
#: black mat beside that path differs by 0.157
SKY_SHADOW_DC = 0.12
#: a floor this far from grey (L1 of its chromaticity from 1/3 each) is coloured: red brick 0.21,
#: ochre brick about 0.14, soil about 0.1, concrete and asphalt under 0.05
SKY_COLOURED = 0.12


#: the floor beyond a line along the corridor brighter than this times the corridor's floor (one
#: chromaticity) is another, lighter material, not the same floor
BRIGHTER_BEYOND = 1.12


#: the floor beyond a line at most this many times brighter than the corridor's side of it, of one
#: chromaticity and texture, may be the same floor in the sun beside its own shade (the shadow
#: model read the other way round: :func:`_sunlit_beyond`)
SUNLIT_BEYOND_MAX = 4.0


def _sunlit_beyond(a: np.ndarray, b: np.ndarray, texture: bool) -> bool:
    """Whether the floor beyond a line (``b``, :func:`_stats`) may be the corridor's floor (``a``)
    in the sun while the corridor's side of the line is in a shadow: SAME_Q_MAX to
    SUNLIT_BEYOND_MAX times as bright, of one chromaticity (the shadow model's SHADOW_DC), neither
    side clipped (a clipped side is 'unclear' already), and its texture within
    SAMPLE_TEXTURE_RATIO of it: the sun raises a rough floor's contrast (its grain's own small
    shadows), so the samples' tolerance of :func:`same_material`, not the medians' TEXTURE_RATIO."""
    if not SAME_Q_MAX < _brightness_ratio(a, b) <= SUNLIT_BEYOND_MAX or _saturated(a[4:7]) or _saturated(b[4:7]):
        return False
    if _chroma_distance(a, b) >= SHADOW_DC:
        return False
    return not texture or _texture_ratio(a, b) <= SAMPLE_TEXTURE_RATIO


def _edge_relation(a: np.ndarray, b: np.ndarray, texture: bool) -> Relation:
    """:func:`_relation` of the corridor's floor (``a``) and the floor beyond a line along it
    (``b``), where the line may be the corridor's edge.

    * A floor brighter beyond it by more than BRIGHTER_BEYOND, and otherwise 'same', is
      'different'. Light changes smoothly across a path, not at a straight line along it. The 20 %
      of 'same' allow for that change, which a light cover beside a darker path (a white mat beside
      grey concrete in diffuse light, 12-25 % brighter) must not pass as.
    * A floor SAME_Q_MAX to SUNLIT_BEYOND_MAX times brighter beyond it, of one chromaticity and texture
      (:func:`_sunlit_beyond`), is 'shadow': the shadow model read the other way round. A row's
      shadow across the path leaves the path's own floor sunlit beyond the shadow's edge, and a
      pair that takes the shaded part for the corridor has that edge for one of its own. Read as
      'different', the sunlit floor was the strongest evidence a pair could have (round 45's
      ``rand9216_016_hard_sun``: a gravel path at noon, steered by the shadow's edge 20-30 cm off
      on 6 of its 8 frames).

    Then, as for a darker floor beyond, the straight-step rule (:func:`_straight_step`) reads a
    step with an unbroken image edge along it as a boundary of materials."""
    rel = _relation(a, b, texture)
    if rel == Relation.SAME and float(b[0]) > BRIGHTER_BEYOND * float(a[0]):
        return Relation.DIFFERENT
    if rel == Relation.DIFFERENT and _sunlit_beyond(a, b, texture):
        return Relation.SHADOW
    return rel


def appearance_relation(inner: np.ndarray, outer: np.ndarray, edge: bool = False) -> Relation:
    """How the floor beyond a line (``outer`` samples, N x 3, or 4 with the texture) compares with
    the floor before it (``edge``: the line may be the corridor's edge, :func:`_edge_relation`).

    'same': one chromaticity and brightness within 20 %; 'shadow': the shadow model,
    the outer side *darker* by a cast shadow's drop (25-80 % of the brightness, the
    chromaticity kept: a row's shadow falls on the corridor beside it); 'sky_shadow': the same
    drop on a coloured floor with the sky-lit shadow's bluer chromaticity (:func:`_sky_shift`),
    which the straight-step rule does not read as a cover; 'different'
    otherwise: another chromaticity, an outer side brighter by more than 20 %
    (white foil beside grey concrete), darker than any shadow (black foil), or a texture
    contrast TEXTURE_RATIO times the other's; 'unclear' where the sun clipped one side's median
    and not the other's (its chromaticity and texture are gone: the floor's own sunlit half beside
    its shade, or another material), worth UNCLEAR_EVIDENCE as an edge (none, near enough).
    Read on medians, so a few saturated or textured samples do not decide."""
    relation = _edge_relation if edge else _relation
    return relation(_stats(inner), _stats(outer), inner.shape[1] >= 4 and outer.shape[1] >= 4)


def same_material(samples: np.ndarray, ref: np.ndarray, with_colour: bool = False):
    """Samples (N, 3 or 4) of the reference material: its chromaticity, its brightness or darker by
    a shadow (25-125 % of it; on a coloured floor a sky-lit shadow's bluer chromaticity too,
    :func:`_sky_shift`), and (4th column) a texture contrast within TEXTURE_RATIO of it.

    ``with_colour``: (that mask, the mask of the colour tests alone), the second being what the
    samples' first 3 columns against ``ref[:3]`` give.  The 3-long axes are written out column by
    column (a reduction over a 3-long axis is ~9x slower on this numpy), in the order ``sum(axis=1)``
    adds them, so the same values."""
    Lr, cr = _appearance(ref[None, :])
    x0 = samples[:, 0].astype(np.float32) + 1.0
    x1 = samples[:, 1].astype(np.float32) + 1.0
    x2 = samples[:, 2].astype(np.float32) + 1.0
    L = x0 + x1
    L += x2
    dc = np.abs(x0 / L - cr[0, 0])
    dc += np.abs(x1 / L - cr[0, 1])
    dc += np.abs(x2 / L - cr[0, 2])
    q = L / Lr[0]
    same = (dc < 0.06) & (q > 0.25) & (q < 1.25)
    if _grey_distance(cr[0]) > SKY_COLOURED:     # a coloured floor in a sky-lit cast shadow
        same |= (q > 0.25) & (q < 0.8) & _sky_shift(cr[0], x0 / L, x1 / L, x2 / L, dc)
    colour = same.copy() if with_colour else None
    if samples.shape[1] >= 4 and not _saturated(ref[:3]):
        t = (samples[:, 3] + 0.01) / (float(ref[3]) + 0.01)
        sat = np.maximum(np.maximum(samples[:, 0], samples[:, 1]), samples[:, 2]) >= SATURATED
        same &= ((t < SAMPLE_TEXTURE_RATIO) & (t > 1.0 / SAMPLE_TEXTURE_RATIO)) | sat
    return (same, colour) if with_colour else same


#: what a shadow-like step (darker, same chromaticity and texture) beyond an edge is worth as evidence
#: that the floor ends there: a cast shadow along the corridor is not an edge, a darker material may be
SHADOW_EVIDENCE = 0.1

#: a shadow-like step across an edge line with an image edge along this share of it (a straight,
#: unbroken boundary) is a boundary of materials: a plant row's shadow has a ragged border
STRAIGHT_STEP_CANNY = 0.8


def _is_straight_step(rel: Relation, canny: float) -> bool:
    """A shadow-like step ('shadow') across a line with an image edge along STRAIGHT_STEP_CANNY of
    it: a straight, unbroken boundary (a plant row's shadow has a ragged border)."""
    return rel == Relation.SHADOW and canny >= STRAIGHT_STEP_CANNY


def _straight_step(rel: Relation, canny: float) -> Relation:
    """The straight-step rule at a pair's edge: a straight step (:func:`_is_straight_step`) is a
    boundary of materials, 'different' (a dark cover beside the path).  Inside a pair the same
    step is weighed by INNER_STRAIGHT_STEP (:func:`_inner_relation`)."""
    return Relation.DIFFERENT if _is_straight_step(rel, canny) else rel


#: what a step beyond an edge is worth where the sun clipped one side and not the other (see
#: :func:`_relation`): no evidence that the floor ends there, as little as a cast shadow's.  Worth
#: half an edge (as a side out of view is) until the tuning sets showed that 15 of the 37 detected
#: frames with a side worth 0.5 (read so, or out of view) steered wrongly, all in hard sun, 21-76 cm
#: narrow, the wrong edge's far side read 'unclear' (one looked at: the sunlit path beyond a shadow's
#: edge on it).  Only height or something standing beyond makes such a line an edge
UNCLEAR_EVIDENCE = 0.05

#: the evidence that the floor ends at an edge, by how the floor beyond it relates to the corridor's
_EVIDENCE = {Relation.DIFFERENT: 1.0, Relation.UNCLEAR: UNCLEAR_EVIDENCE, Relation.SHADOW: SHADOW_EVIDENCE,
             Relation.SKY_SHADOW: SHADOW_EVIDENCE, Relation.SAME: 0.0}

#: a colour channel at or above this (of 255) is clipped: its texture and chromaticity are lost
SATURATED = 245


def _saturated(rgb) -> bool:
    return float(np.max(rgb)) >= SATURATED


#: a texture contrast this many times another's is another surface (not a shadow of it)
TEXTURE_RATIO = 1.8
#: the same for single samples against a reference (:func:`same_material`): their texture is noisier
#: than a median's
SAMPLE_TEXTURE_RATIO = TEXTURE_RATIO * 1.5


# --------------------------------------------------------------------------- pairs

def _floor_grid(left: FloorEdge, right: FloorEdge, y_lo: float, y_hi: float, fractions: np.ndarray,
                outward_m: Optional[tuple] = None, n_y: int = 8):
    """Floor points between the two lines (fractions across) or beyond one of them.

    ``outward_m`` = (side index, near, far): a strip beyond that side's line."""
    ys = linspace(y_lo, y_hi, n_y)
    xl, xr = left.x_at(ys), right.x_at(ys)
    if outward_m is None:
        X = xr[:, None] + (xl - xr)[:, None] * fractions[None, :]
    else:
        k, near, far = outward_m
        d = linspace(near, far, fractions.size)
        X = (xl[:, None] + d[None, :]) if k == 0 else (xr[:, None] - d[None, :])
    Y = np.repeat(ys[:, None], X.shape[1], axis=1)
    return X.ravel(), Y.ravel()


def _strip(edge: FloorEdge, sign: float, y_lo: float, y_hi: float, near: float = 0.04, far: float = 0.15,
           n_y: int = 6, n_across: int = 3):
    """Floor points of a strip beside ``edge``, on the side of +X (sign 1) or -X (sign -1): ``n_y``
    rows along it, ``n_across`` points from ``near`` to ``far`` metres out in each (row-major)."""
    ys = linspace(y_lo, y_hi, n_y)
    d = linspace(near, far, n_across)
    X = edge.x_at(ys)[:, None] + sign * d[None, :]
    return X.ravel(), np.repeat(ys[:, None], d.size, axis=1).ravel()


#: the strip (near, far, m) just beyond an edge read for what lies there, OUTSIDE_ACROSS points
#: across in each of its rows along the edge
OUTSIDE_M = (0.03, 0.15)
OUTSIDE_ACROSS = 4

#: a floor sample more than this above the floor (m) has something standing there (a face, foliage,
#: an object's top); below it are the floor's own relief and the depth's noise, and what lies flat
#: on the floor (moss, a hose)
STANDS_M = 0.03

#: the strip (near, far, m) beyond an edge read for the corridor's own floor coming back
BEYOND_M = (0.2, 0.4)

#: the floor points read on each edge line itself (for :func:`_thin_on_floor`)
ON_LINE_SAMPLES = 16

#: what the evidence beyond an edge keeps where the line is a thin thing lying on the path (the
#: path's own floor again BEYOND_M out, or a line of another colour than the floor on both sides)
THIN_EVIDENCE = 0.2


#: a strip along the corridor covered over this share of its overhead points is covered (a bench)
OVERHEAD_STRIP = 0.5


#: heights above the floor (m) at which a corridor must be free: a bench top, a trolley's deck
OVERHEAD_M = (0.45, 0.8)

#: across the pair: the fractions of the inside grid's columns
_FRAC = np.linspace(0.08, 0.92, 9)


def depth_agrees(depth: np.ndarray, u: np.ndarray, v: np.ndarray, zc: np.ndarray, tol_m: float):
    """Whether the full-resolution ``depth`` image sees points at their own depth: for points at
    pixels (u, v) with camera depth ``zc`` (from :func:`~kinect_nav.geometry.world_to_pixel`),
    (in view: in the image and in front of the camera; seen: in view with a reading there; agrees:
    seen, the reading within ``tol_m`` + 3 % of the point's depth)."""
    in_view, d = depth_at(depth, u, v, zc)
    seen = in_view & (d > 0)
    return in_view, seen, seen & (np.abs(d - zc) <= tol_m + 0.03 * zc)


#: a surface is at a point probed above the floor where the depth reading there is within this
#: (m, plus 3 % of the point's depth) of the point's own depth (the overhead points, the row probe)
PROBE_TOL_M = 0.06


def depth_at(depth: np.ndarray, u: np.ndarray, v: np.ndarray, zc: np.ndarray):
    """(in view, reading) of the full-resolution ``depth`` at pixels (u, v) of points with camera
    depth ``zc``: in view where the pixel is in the image and the point in front of the camera (the
    reading is that of the nearest pixel, clamped to the image elsewhere)."""
    hh, ww = depth.shape
    fin = np.isfinite(u) & np.isfinite(v)
    r = np.rint(np.where(fin, v, -1.0)).astype(np.intp)
    c = np.rint(np.where(fin, u, -1.0)).astype(np.intp)
    in_view = fin & (r >= 0) & (r < hh) & (c >= 0) & (c < ww) & (zc > 0)
    return in_view, gather(depth, np.minimum(np.maximum(r, 0), hh - 1) * ww + np.minimum(np.maximum(c, 0), ww - 1))


def _above(x: np.ndarray, y: np.ndarray, heights, floor_z: float) -> tuple:
    """(X, Y, Z) of the points ``heights`` above the floor points (x, y): every point at the first
    height, then every point at the next."""
    n = len(heights)
    return np.tile(x, n), np.tile(y, n), np.repeat(np.array(heights) + floor_z, x.size)


def _read(maps: FloorMaps, floor_sets, over_sets, floor_z: float):
    """Everything a pair reads from the maps, in one projection of all its points.

    For each (X, Y) of ``floor_sets``: (inside-ROI mask, depth-valid mask, height, appearance) of
    the reduced maps at those floor points (appearance: colour, plus the texture as a 4th column
    where the maps have it).  For each (X, Y) of ``over_sets``: (seen, occupied) of the points
    OVERHEAD_M above them, every point at the first height and then every point at the second:
    occupied where the depth at their pixel is that point's own depth (a surface is there), seen
    where there is a reading.  Each point's arithmetic is its own, so one projection of all the
    sets gives what one projection per set gives (the per-call cost of numpy is what is saved)."""
    n_over = len(OVERHEAD_M)
    over = [_above(x, y, OVERHEAD_M, floor_z) for x, y in over_sets]
    xs = [x for x, _ in floor_sets] + [o[0] for o in over]
    ys = [y for _, y in floor_sets] + [o[1] for o in over]
    zs = [np.full_like(x, floor_z) for x, _ in floor_sets] + [o[2] for o in over]
    n_floor = sum(x.size for x, _ in floor_sets)
    u, v, zc = world_to_pixel(np.stack([np.concatenate(xs), np.concatenate(ys), np.concatenate(zs)], axis=1),
                              maps.intr, maps.mount)
    u, v = np.nan_to_num(u, nan=-1.0), np.nan_to_num(v, nan=-1.0)
    # the floor points: the reduced maps
    ri, ci, inside = maps.cell(u[:n_floor], v[:n_floor])
    inside &= zc[:n_floor] > 0
    flat = ri * maps.valid.shape[1] + ci
    col = gather(maps.colour, flat)
    if maps.texture is not None:   # appearance = colour plus texture (4th column)
        col = np.concatenate([col.astype(np.float32), gather(maps.texture, flat)[:, None]], axis=1)
    dv, h = gather(maps.valid, flat) & inside, gather(maps.height, flat)
    floor_out, k = [], 0
    for x, _ in floor_sets:
        sl = slice(k, k + x.size)
        floor_out.append((inside[sl], dv[sl], h[sl], col[sl]))
        k += x.size
    # the overhead points: the full-resolution depth
    zo = zc[n_floor:]
    if maps.depth is None:
        seen = occ = np.zeros(zo.size, bool)
    else:
        _, seen, occ = depth_agrees(maps.depth, u[n_floor:], v[n_floor:], zo, PROBE_TOL_M)
    over_out, k = [], 0
    for x, _ in over_sets:
        sl = slice(k, k + x.size * n_over)
        over_out.append((seen[sl], occ[sl]))
        k += x.size * n_over
    return floor_out, over_out


#: the floor point under the sensor may lie this far beyond a pair's edges (m)
SENSOR_MARGIN_M = 0.05


def sensor_outside(offset_m, width_m, cos_angle):
    """Whether the floor point under the sensor lies outside a pair of floor lines: their centre's X
    at Y = 0 (``offset_m``) farther from 0, square to the lines (``cos_angle``: the cosine of their
    angle), than half their ``width_m`` plus SENSOR_MARGIN_M.  The robot drives in the corridor, so
    such a pair is not it.  Arrays give arrays (one rule for a pair and for many candidate widths)."""
    return abs(offset_m) * cos_angle > 0.5 * width_m + SENSOR_MARGIN_M


@dataclass(frozen=True)
class PairGeometry:
    """The image-free part of a pair's score: what the lines alone say (see :func:`pair_geometry`)."""

    y_lo: float
    y_hi: float
    width: float
    dangle: float
    bound: float          # the product of the geometric terms: an upper bound of the pair's score


def _on_floor_as(e: FloorEdge, side: int, min_on_floor: float) -> bool:
    """Whether the floor reaches ``e`` as a pair's left (``side`` 0) or right (1) edge: along
    ``min_on_floor`` of its depth readings, of which it has MIN_LINE_DEPTH or more, or a blind edge
    (taken as on the floor, its ``on_floor`` BLIND_ON being what the pair's bound counts)."""
    return e.blind or (e.n_depth >= MIN_LINE_DEPTH and e.on_floor[side] >= min_on_floor)


def pair_geometry(left: FloorEdge, right: FloorEdge, *, width_range: tuple, max_angle_deg: float,
                  min_on_floor: float = 0.6) -> Optional[PairGeometry]:
    """The geometric tests of a left/right pair (no image read), or None where it is impossible:
    both edges on the floor as that side's edge (a blind edge, BLIND_ON, only beside a measured
    one), at least 0.6 m of span, near-parallel, the width in range, and the floor point under
    the sensor between the edges."""
    if (left.blind and right.blind) or not (_on_floor_as(left, 0, min_on_floor) and _on_floor_as(right, 1, min_on_floor)):
        return None
    # the corridor is verified over the union of the two lines' spans: on a plane their
    # extrapolation is exact, and the near part, where the robot drives next, must hold too (a
    # far row's edge seen through a side path has the near row standing inside the pair)
    y_lo, y_hi = min(left.y_lo, right.y_lo), max(left.y_hi, right.y_hi)
    if y_hi - y_lo < 0.6:
        return None
    dangle = abs(math.degrees(left.angle - right.angle))
    if dangle > max_angle_deg:
        return None
    ym = 0.5 * (y_lo + y_hi)
    cosm = math.cos(0.5 * (left.angle + right.angle))
    width = (left.x(ym) - right.x(ym)) * cosm
    wmin, wmax = width_range
    if not (wmin <= width <= wmax):
        return None
    # the robot drives in the corridor: the floor point under the sensor lies between the edges
    offset = 0.5 * (left.x(0.0) + right.x(0.0))
    if sensor_outside(offset, width, cosm):
        return None
    on_term = min(1.0, left.on_floor[0] / 0.8) * min(1.0, right.on_floor[1] / 0.8)
    par_term = 1.0 - 0.5 * dangle / max_angle_deg
    len_term = min(1.0, (y_hi - y_lo) / 1.5)
    canny_term = 0.5 + 0.5 * min(1.0, 0.5 * (left.canny + right.canny) / 0.6)
    return PairGeometry(y_lo, y_hi, width, dangle, on_term * par_term * len_term * canny_term)


def _inner_lines(left: FloorEdge, right: FloorEdge, geo: PairGeometry, others: Sequence[FloorEdge],
                 max_angle_deg: float) -> list:
    """The other long floor lines running parallel inside the pair, as (line, y_lo, y_hi, side):
    the candidates for a material boundary inside it (``side``: the nearer edge, 0 left, 1 right)."""
    y_lo, y_hi, width = geo.y_lo, geo.y_hi, geo.width
    out = []
    for o in others:
        if o is left or o is right or max(o.on_floor) < 0.6:
            continue
        if abs(math.degrees(o.angle - left.angle)) > max_angle_deg or o.canny < 0.6:
            continue
        yo_lo, yo_hi = max(o.y_lo, y_lo), min(o.y_hi, y_hi)
        if yo_hi - yo_lo < 0.6 * (y_hi - y_lo):
            continue
        yy = linspace(yo_lo, yo_hi, 5)
        xo, xl, xr = o.x_at(yy), left.x_at(yy), right.x_at(yy)
        margin = 0.1 * width
        if not np.all((xo < xl - margin) & (xo > xr + margin)):
            continue
        out.append((o, yo_lo, yo_hi, 0 if float(np.mean(xl - xo)) < float(np.mean(xo - xr)) else 1))
    return out


def _inner_strips(line: FloorEdge, yo_lo: float, yo_hi: float, k: int) -> tuple:
    """The floor either side of an inner line: (far side, near side), the side toward the nearer edge
    (``k``) as the outer one."""
    sgn = 1.0 if k == 0 else -1.0
    return _strip(line, -sgn, yo_lo, yo_hi), _strip(line, sgn, yo_lo, yo_hi)


#: what a pair keeps of its score with a parallel floor line inside it across which the material
#: changes (the inner-line rule: the path *and* the foil beside it)
INNER_MATERIAL = 0.3

#: ... and with one across which the floor steps as a shadow does, along a straight, unbroken line
#: (STRAIGHT_STEP_CANNY): a darker cover inside the pair (a strip of black foil reaching the bags
#: beyond it), or the shadow of straight structure on the corridor's own floor (a raised bed's side
#: or a bench's edge, under the lamps overhead or a low sun), which the image does not tell apart.
#: Between the two, so that the pair without the step keeps only part of its margin over this one:
#: where both are corridors, the frame is ambiguous and not steered by.  At INNER_MATERIAL, two
#: recordings under LED lamps (soil path between raised beds and pots, the beds' shadow along one
#: side) were steered by the shadow's edge, 11 frames 20-24 cm off; at 0.6 their frames are not
#: steered by (1 wrong of 2), the tuning sets lose 5 frames steered right (docs/accuracy.md)
INNER_STRAIGHT_STEP = 0.6

#: the inner line's relation -> what the pair keeps of its score ('same', a mark, is weighed by
#: the one-material term instead)
_INNER_KEEPS = {Relation.DIFFERENT: INNER_MATERIAL, Relation.STRAIGHT_STEP: INNER_STRAIGHT_STEP}


def _inner_relation(far, near, canny: float) -> Optional[Relation]:
    """How the floor compares across an inner line (:func:`appearance_relation` of its two strips,
    read as at an edge), or None where either strip has fewer than 4 samples in view.  'different':
    a material boundary (the inner-line rule); 'straight_step': a shadow-like step across a line
    with an image edge along STRAIGHT_STEP_CANNY of it (``canny``: the line's share), a darker cover
    or a straight structure's shadow (INNER_STRAIGHT_STEP); 'same': a mark on one floor (a paving
    joint, a seam, a painted line), whose own contrast is in the texture of the samples beside it
    (:func:`_one_material`)."""
    a_in, c_in = far[0], far[3]
    a_out, c_out = near[0], near[3]
    if a_in.sum() < 4 or a_out.sum() < 4:
        return None
    rel = appearance_relation(c_in[a_in], c_out[a_out], edge=True)
    return Relation.STRAIGHT_STEP if _is_straight_step(rel, canny) else rel


#: the pair's own floor is read this far (m) past an inner line, on its far side, for
#: :func:`_inner_part_relation`
INNER_PART_M = 0.04


def _inner_part_relation(line: FloorEdge, k: int, material: "MaterialReads", grid, near) -> Optional[Relation]:
    """An inner line read as the edge of the narrower pair it makes with the far edge (the edge
    other than ``k``): the pair's own floor past the line on that side (``material``'s samples
    more than INNER_PART_M from it; ``grid``: their floor X, Y) against the ``near`` strip beyond
    the line, as that narrower pair's outside is read (:func:`_edge_relation`, the straight-step
    rule giving 'straight_step').  None with fewer than 12 samples past the line or 4 in the strip.

    Asked of a line with an unbroken image edge along it (STRAIGHT_STEP_CANNY): across such a line
    the two strips of :func:`_inner_relation`, 4-15 cm either side, straddle its blur on the reduced
    grid, far off, and read a step weaker than the floor it bounds: concrete beside a strip of
    grey gravel read 0.82 times as bright and 1.3 times as textured across the line, 'same' (a
    mark), inside the wider pair that takes the gravel in, and 0.75 times as bright and 2.1 times
    as textured, 'different', at the narrower pair's edge."""
    seen, col_near = near[0], near[3]
    X, Y = grid
    xo = line.x_at(Y)
    part = material.inside & ((X > xo + INNER_PART_M) if k == 1 else (X < xo - INNER_PART_M))
    if int(part.sum()) < 12 or int(seen.sum()) < 4:
        return None
    # every set of a pair is read in one _read: all have the texture column or none has
    rel = _edge_relation(_stats(material.col[part]), _stats(col_near[seen]), material.col.shape[1] >= 4)
    return Relation.STRAIGHT_STEP if _is_straight_step(rel, line.canny) else rel


def _inner_line_relation(line: FloorEdge, k: int, far, near, terms, grid) -> Optional[Relation]:
    """How the floor compares across an inner line (``k``: its nearer edge; ``far``, ``near``: the
    strips either side of it; ``terms``, ``grid``: the pair's :func:`_pair_terms` and its inside
    grid's floor X, Y): the strips' reading (:func:`_inner_relation`) and, for a line with an
    unbroken image edge along it (STRAIGHT_STEP_CANNY), its reading as the edge of the narrower pair
    it makes (:func:`_inner_part_relation`); the one that leaves the pair less (_INNER_KEEPS) holds."""
    rel = _inner_relation(far, near, line.canny)
    if terms is None or line.canny < STRAIGHT_STEP_CANNY:
        return rel
    part = _inner_part_relation(line, k, terms[4], grid, near)
    return part if _INNER_KEEPS.get(part, 1.0) < _INNER_KEEPS.get(rel, 1.0) else rel


#: an edge within this of a front of flat structure over the floor (a bench's top, from depth:
#: proposals.overhead_lines) at both ends of a pair's span lies under that front (m)
FRONT_MATCH_M = 0.06


def _under_front(edge: FloorEdge, sign: float, y_lo: float, y_hi: float, fronts) -> bool:
    """Whether ``edge`` (side ``sign``: +1 left, -1 right) runs under one of that side's ``fronts``
    ((x0, slope, sign) floor lines)."""
    for x0, slope, s in fronts:
        if s == sign and all(abs(edge.x(y) - (x0 + slope * y)) <= FRONT_MATCH_M for y in (y_lo, y_hi)):
            return True
    return False


#: the heights (m above the floor) of a low object's top beyond an edge: a tray of seedlings (5 cm,
#: its seedlings 3 cm more), a row's low base (a slab 7.5 cm, a bag 11 cm, a raised bed 12 cm)
LOW_TOP_M = (STANDS_M, 0.15)

#: a low object's top is flat: its height climbs by at most this per metre away from the line
LOW_TOP_SLOPE = 0.25

#: beyond an edge on a low object, a row stands this high (m above the floor, the heights probed)
#: within ROW_REACH_M (m beyond the edge): the crop on its base; a tray on the path has none
ROW_PROBE_M = (0.2, 0.35)
ROW_REACH_M = (0.05, 0.25)

#: the share of the probed points in view with a surface at or in front of them that is a row
ROW_STANDS = 0.25


def _low_top(ins: np.ndarray, dv: np.ndarray, h: np.ndarray) -> bool:
    """Whether what stands just beyond an edge (the OUTSIDE_M strip's samples ``ins``, depth-valid
    ``dv``, height ``h``, OUTSIDE_ACROSS across per row along the edge) is the top of a low object: a third of
    its valid samples (4 at least) stand above the floor, nearly all of those on a flat top LOW_TOP_M
    high."""
    seen = dv & ins
    n = int(seen.sum())
    if n < 4:
        return False
    up = seen & (h > np.float32(LOW_TOP_M[0]))
    top = h[up]
    if top.size < max(4, n / 3) or int(np.sum(top > np.float32(LOW_TOP_M[1]))) > 0.1 * top.size:
        return False
    # a top is flat: heights that climb away from the line are a face seen aslant, or depth noise
    d = np.tile(linspace(OUTSIDE_M[0], OUTSIDE_M[1], OUTSIDE_ACROSS), h.size // OUTSIDE_ACROSS)[up]
    dd = d - d.mean()
    den = float(np.dot(dd, dd))
    return den <= 0.0 or float(np.dot(dd, top - top.mean())) / den <= LOW_TOP_SLOPE


def row_beyond(maps: "FloorMaps", edge: FloorEdge, sign: float, y_lo: float, y_hi: float, floor_z: float):
    """The share of points ROW_PROBE_M above the floor ROW_REACH_M beyond ``edge`` (side ``sign``)
    with a surface at or in front of them, among those in view with a reading; None where fewer
    than 8 are.  "At" is within PROBE_TOL_M + 3 % of the point's depth beyond it (the tolerance
    the overhead points are read with, :func:`depth_agrees`)."""
    if maps.depth is None:
        return None
    X, Y = _strip(edge, sign, y_lo, y_hi, ROW_REACH_M[0], ROW_REACH_M[1], n_y=8, n_across=4)
    u, v, zc = world_to_pixel(np.stack(_above(X, Y, ROW_PROBE_M, floor_z), axis=1), maps.intr, maps.mount)
    in_view, got = depth_at(maps.depth, u, v, zc)
    seen = in_view & (got > 0)
    n = int(seen.sum())
    if n < 8:
        return None
    return float(np.sum(seen & (got <= zc + PROBE_TOL_M + 0.03 * zc))) / n


def _pair_terms(left: FloorEdge, right: FloorEdge, geo: PairGeometry, floor_z: float, block_height_m: float,
                reads, fronts=None, row_probe=None) -> Optional[tuple]:
    """(in_floor, overhead, uniform, outside, material) of a pair from its reads (see
    :func:`score_pair`; ``material``: the :class:`MaterialReads` its uniform came from, read again
    where marks on the floor lie inside the pair), or None where too little of the inside is in view.
    ``row_probe(edge, sign)``: :func:`row_beyond` over the pair's span, asked only where a low top
    lies beyond an edge (None: never asked)."""
    (inside, dv, h, col), (ins_l, dv_l, h_l, col_l), (ins_r, dv_r, h_r, col_r), far_l, far_r, on_l, on_r = reads[0]
    (seen_o, occ_o), over_l, over_r = reads[1]
    if inside.sum() < 12:
        return None
    # inside: on the floor and one material
    n_dv = int(dv.sum())
    high = np.abs(h[dv]) > np.float32(block_height_m)
    in_floor = 1.0 - (float(high.mean()) if n_dv else 0.0)
    # nothing stands over the corridor (the floor under a bench is the corridor's own material,
    # with the bench above it): a bench top is continuous along the corridor, a strip (a column of
    # the grid) mostly covered; leaves leaning in over the edges are patchy and cover no strip
    overhead = 0.0
    if seen_o.sum() >= 6:
        n_seen = seen_o.reshape(-1, _FRAC.size).sum(axis=0)
        n_occ = occ_o.reshape(-1, _FRAC.size).sum(axis=0)
        col_share = n_occ / np.maximum(n_seen, 1)
        overhead = float(np.mean((col_share >= OVERHEAD_STRIP) & (n_seen >= 3)))
    in_floor *= max(0.0, 1.0 - 2.5 * overhead)
    # the floor's material is read on the floor: a sample with something standing on it (STANDS_M:
    # a tray, a box, a crop's leaves leaning in) shows that thing's top, which the inside-floor term above
    # weighs (what stands over block_height_m); counted here too, one object inside the pair would
    # empty its strip as a cover of another material does, and shift the inside's median.  Where
    # nearly everything inside stands (an obstacle filling the pair), every sample is read
    floor_in = inside & ~(dv & (np.abs(h) > np.float32(STANDS_M)))
    if floor_in.sum() < 12:
        floor_in = inside
    cin = col[floor_in]
    st_in = _stats(cin)
    ref = st_in[4:]    # the inside's median colour (and texture)
    material = MaterialReads(col, floor_in, ref, same_material(col, ref) & floor_in)
    uniform = _one_material(material)
    # outside, each side: height, appearance or overhead structure differ from the corridor (every
    # set is read in one _read, so all have the texture column or none has)
    texture = cin.shape[1] >= 4
    # the light's trend across the path, read only where a side's floor reads 'same'
    trend = functools.cache(lambda: _brightness_trend(col, floor_in))
    outside = []
    for edge, sign, ins, dvo, ho, colo, (so, oo), far, on in ((left, 1.0, ins_l, dv_l, h_l, col_l, over_l, far_l, on_l),
                                                              (right, -1.0, ins_r, dv_r, h_r, col_r, over_r, far_r,
                                                               on_r)):
        if ins.sum() < 6:
            outside.append(0.5)       # out of view: no evidence either way
            continue
        # what stands there: depth above the floor (a face, foliage hiding the floor), or a surface
        # over the floor there (a bench top over the floor beneath it)
        stands = float(np.mean((dvo & (ho > np.float32(STANDS_M)))[ins]))
        anything_stands = stands > 0.0
        if so.sum() >= 4:
            stands = max(stands, float(oo.sum()) / float(so.sum()))
        if fronts and _under_front(edge, sign, geo.y_lo, geo.y_hi, fronts):
            stands = 1.0      # a bench's top stands over the floor beyond it
        flat_plants = stands < 0.1 and _flat_plants_share(colo, dvo & ins, ho) >= FLAT_PLANTS_SHARE
        # the top of a low object beyond the line with no crop standing on it or near (a tray of
        # seedlings on the path along a row): a thing lying on the corridor, not where it ends; what
        # the strip showed is the object's top, and the floor beside its foot (blurred with it), not
        # the floor beyond: no evidence either way
        if row_probe is not None and anything_stands and _low_top(ins, dvo, ho):
            row = row_probe(edge, sign)
            if row is not None and row < ROW_STANDS:
                outside.append(UNCLEAR_EVIDENCE)
                continue
        colo = colo[ins]
        st_out = _stats(colo)
        ev = _EVIDENCE[_beyond_relation(st_in, st_out, texture, trend, sign, canny=edge.canny)]
        if stands < 0.1:      # what the floor's appearance says, where nothing stands beyond the line
            ev = _floor_evidence(ev, edge, sign, st_in, st_out, texture, trend, col, floor_in, far, on, flat_plants)
        outside.append(max(ev, min(1.0, stands / 0.4)))
    return in_floor, overhead, uniform, outside, material


def _floor_evidence(ev: float, edge: FloorEdge, sign: float, st_in, st_out, texture: bool, trend, col, floor_in,
                    far, on, flat_plants: bool) -> float:
    """The evidence ``ev`` that the floor ends at an edge (side ``sign``), read from the floor's
    appearance alone, where nothing stands beyond it: the rules that find the floor beyond the line
    to be the corridor's own (``st_in``, ``st_out``: the inside's and the strip's :func:`_stats`;
    ``col``, ``floor_in``: the inside grid's samples on the floor; ``far``, ``on``: the reads
    BEYOND_M out and on the line itself; ``flat_plants``: the strip is plant matter lying flat)."""
    # a line with no unbroken image edge along it, the floor just inside it the same as the floor
    # beyond it: the floor beyond differs from the inside's median by the light's change across
    # the path (the rows' shade, a lamp's colour falling off), not at the line (its evidence is a
    # shadow's); a line with one is a boundary whose step the reduced grid blurs (_inner_part_relation)
    if ev >= 1.0 and edge.canny < STRAIGHT_STEP_CANNY and _same_across(col, floor_in, sign, st_out, texture):
        ev = SHADOW_EVIDENCE
    # a thin thing lying on the path along the line (a hose, a cable): the floor just beyond it is
    # the corridor's own in colour and brightness, and the line itself another colour than both
    if ev > 0.0 and _thin_on_floor(st_in, st_out, on):
        ev *= THIN_EVIDENCE
    # plant matter lying on the floor beyond the line (moss along the path's side): clutter on the
    # corridor's floor, not where it ends
    if flat_plants:
        ev = min(ev, SHADOW_EVIDENCE)
    # farther out (BEYOND_M): the corridor's own floor again there, with nothing standing, makes
    # the line a thin thing lying on the path (a hose, a painted line, a wire's shadow); read as
    # at the edge (_edge_relation): a floor brighter there is another material, not the path's
    # own come back (white foil 12-25 % lighter than concrete in diffuse light).  Only 'same'
    # counts here, so the straight-step rule (a shadow's step read 'different') is not asked
    insb, dvb, hb, colb = far
    if ev > 0.0 and insb.sum() >= 6 and not np.any((dvb & (hb > np.float32(STANDS_M)))[insb]):
        if _beyond_relation(st_in, _stats(colb[insb]), texture, trend, sign) == Relation.SAME:
            ev *= THIN_EVIDENCE
    return ev


def _same_across(col: np.ndarray, floor_in: np.ndarray, sign: float, st_out: np.ndarray, texture: bool) -> bool:
    """Whether the floor just inside an edge (side ``sign``: +1 left, -1 right) and the floor beyond
    it (``st_out``, :func:`_stats`) read the same floor, as at an edge (:func:`_edge_relation`): the
    strip of the inside grid next to that edge (its samples ``col`` on the floor, ``floor_in``; at
    least 4), against the strip beyond."""
    n = _FRAC.size
    j = n - 1 if sign > 0 else 0
    near = floor_in.reshape(-1, n)[:, j]
    if int(near.sum()) < 4:
        return False
    st_near = _stats(col.reshape(-1, n, col.shape[1])[:, j][near])
    return _edge_relation(st_near, st_out, texture) == Relation.SAME


#: the trend is used where it fits every strip's median brightness within this share of the median
TREND_FIT = 0.04

#: the trend read at an edge is held within this share of the inside's median brightness
TREND_RANGE = 0.15


def _sorted_by_strip(values: np.ndarray, ins: np.ndarray) -> np.ndarray:
    """``values`` of the inside grid ((rows, strips) or (rows, strips, k)) sorted along each strip,
    the samples not in view (``ins`` False) sorted past those in view (as +inf): a strip's
    order statistics over its ``ins.sum(axis=0)`` samples in view are its first rows."""
    mask = ins if values.ndim == 2 else ins[..., None]
    return np.sort(np.where(mask, values, np.float32(np.inf)), axis=0)


def _brightness_trend(col: np.ndarray, inside: np.ndarray):
    """The floor's brightness across a pair: a parabola over the inside grid's strips' median
    brightness, against the fraction across (0 at the right edge, 1 at the left).  Light falls off
    smoothly toward the rows (their shade on the path's sides, the lens's vignetting), most often
    symmetrically, so a parabola is the simplest model that holds it.

    None where the model does not hold: fewer than 5 strips with 3 samples in view, a strip off the
    parabola by more than TREND_FIT of the median (a shadow's edge, a patch of another floor along
    the pair), or a clipped sample (its brightness is only a bound).  Else (coefficients, median)."""
    ins = inside.reshape(-1, _FRAC.size)
    n_in = ins.sum(axis=0)
    keep = n_in >= 3
    if keep.sum() < 5 or float(np.max(col[:, :3][inside], initial=0)) >= SATURATED:
        return None
    L = (col[:, :3].astype(np.float32).sum(axis=1) + 3.0).reshape(ins.shape)
    # each strip's median over its samples in view
    srt = _sorted_by_strip(L, ins)[:, keep]
    n, j = n_in[keep], np.arange(int(keep.sum()))
    med = 0.5 * (srt[(n - 1) // 2, j] + srt[n // 2, j]).astype(np.float64)
    f = _FRAC[keep]
    A = np.stack([np.ones_like(f), f, f * f], axis=1)
    coef = np.linalg.solve(A.T @ A, A.T @ med)
    m = float(np.median(med))
    if float(np.max(np.abs(A @ coef - med))) > TREND_FIT * m:
        return None
    return coef, m


def _beyond_relation(st_in: np.ndarray, st_out: np.ndarray, texture: bool, trend, sign: float,
                     canny: float = 0.0) -> Relation:
    """:func:`_edge_relation` of the corridor's floor and a strip beyond an edge (side ``sign``: +1
    left, -1 right), with the light's trend across the path read at the edge (``trend()``:
    :func:`_brightness_trend`, read only where needed).

    ``canny``: the share of the edge line with an image edge along it, for the straight-step rule
    (:func:`_straight_step`; 0: not asked).  A floor that reads 'same'
    but is brighter than the path's own floor at the edge by BRIGHTER_BEYOND is another material: the trend, not the
    whole path's median, is what the path is there (white foil 3-13 % lighter than the concrete's
    median, beside concrete that its rows' shade darkens 11-13 % toward them).

    The trend is known between the edges only (its strips lie 8-92 % across): read at the strip
    beyond, 15 cm out of a 0.6 m pair, a parabola through strips that darken a little toward both
    ends fell 14 % below the median there, and the path itself beyond a line on it read as another
    material (a bench row's brick path: a wrong steer 10 cm off).  The edge itself is the least it is
    carried; the 12 % rule covers the rest."""
    rel = _straight_step(_edge_relation(st_in, st_out, texture), canny)
    if rel != Relation.SAME or _saturated(st_out[4:7]):
        return rel
    fit = trend()
    if fit is None:
        return rel
    (c0, c1, c2), m = fit
    f = 1.0 if sign > 0 else 0.0
    at = min(max(c0 + c1 * f + c2 * f * f, (1.0 - TREND_RANGE) * m), (1.0 + TREND_RANGE) * m)
    return Relation.DIFFERENT if float(st_out[0]) > BRIGHTER_BEYOND * at else rel


@dataclass(frozen=True)
class MaterialReads:
    """The inside grid's appearance as the one-material test reads it: samples (N, 3 or 4, texture
    4th), which are in view on the floor (nothing standing on them, :func:`_pair_terms`), the
    inside's median (``ref``), and which are of that material."""

    col: np.ndarray
    inside: np.ndarray
    ref: np.ndarray
    same: np.ndarray

    @functools.cached_property
    def strips_alike(self) -> float:
        """:func:`_strips_alike` of this grid, read once (marks on the floor change which samples are
        'same', not the strips' appearance)."""
        return _strips_alike(self)

    @functools.cached_property
    def split(self) -> Optional[int]:
        """:func:`_material_split` of this grid, read once."""
        return _material_split(self)

    @functools.cached_property
    def appearance(self) -> tuple:
        """:func:`_appearance` of the samples (brightness, chromaticity), read once."""
        return _appearance(self.col)

    @functools.cached_property
    def plants(self) -> np.ndarray:
        """:func:`_plant_green` of the samples, read once."""
        return _plant_green(self.col)


def _one_material(m: MaterialReads, beside_marks: Optional[np.ndarray] = None) -> float:
    """The one-material term: every strip along the corridor (a column of the grid) mostly of the
    corridor's material; scattered weeds or debris lower every strip a little, a strip of another
    material (foil inside the pair) empties one.  It is the share of the emptiest strip.

    ``beside_marks``: the samples whose texture window (TEXTURE_WINDOW cells) reaches a mark on the
    floor inside the pair (a line with the same floor on both sides, :func:`_inner_relation`: a
    paving's joint along the corridor has 4-6 times the paving's contrast in the windows on it).
    Their texture is the mark's, not the floor's: they are judged on colour and brightness alone,
    as the floor-material region is next to its boundary.

    Plant matter scattered on the path (weeds, moss: green samples of another appearance making
    no run longer than SCATTERED_RUN along a strip) is left out of that strip's share: it is
    clutter on the corridor's floor, not a strip of another material.

    A floor of no one appearance (moss and soil in patches, sun in bands across it) leaves no strip
    mostly the median's: where the emptiest strip's share is under UNIFORM_FULL, the strips are
    compared with each other instead (:func:`_strips_alike`), and one mix in all of them is worth MIXED_FLOOR_CAP."""
    same = m.same
    if beside_marks is not None and beside_marks.any():
        same = np.where(beside_marks, same_material(m.col[:, :3], m.ref[:3]) & m.inside, same)
    ins = m.inside.reshape(-1, _FRAC.size)
    same = same.reshape(ins.shape)
    n_in = ins.sum(axis=0)
    # plant matter scattered on the path (weeds, moss, a seedling) is not another material: where
    # the green samples of another appearance along a strip make no run longer than SCATTERED_RUN
    # (of the strip's samples in view, in order along the corridor), they are left out of its share;
    # a strip of plants lying along the corridor (a verge) still empties it (leaves standing over the
    # path are not on the floor's grid: the inside-floor term weighs them)
    plants = ins & ~same & m.plants.reshape(ins.shape)
    if plants.any():
        run = np.zeros(_FRAC.size, np.int64)
        longest = np.zeros(_FRAC.size, np.int64)
        for row_in, row_plants in zip(ins, plants):
            run = np.where(row_plants, run + 1, np.where(row_in, 0, run))
            np.maximum(longest, run, out=longest)
        n_in = np.where(longest <= SCATTERED_RUN, n_in - plants.sum(axis=0), n_in)
    per_col = same.sum(axis=0) / np.maximum(n_in, 1)
    seen = n_in >= 2
    share = float(per_col[seen].min()) if seen.any() else 0.0
    if share >= UNIFORM_FULL:
        return share
    # a floor of no one appearance (moss and soil in patches, weeds over paving, sun in bands across
    # the path): no strip is mostly the median's, yet every strip may hold the same mix
    return max(share, min(MIXED_FLOOR_CAP, m.strips_alike))


#: a split of the inside into two materials has at least this many strips (grid columns in view,
#: SPLIT_STRIP_SAMPLES samples each) on each side
SPLIT_MIN_STRIPS = 2
SPLIT_STRIP_SAMPLES = 3


def _material_split(m: MaterialReads) -> Optional[int]:
    """Where the inside is two materials side by side along the corridor: the strip (grid column of
    the inside, counted from the right edge) that begins the second, or None.

    The one-material term compares each sample with the inside's median, within the tolerances a
    shadow and the floor's own variation need; where two materials of nearly one colour fill the
    pair (a soil path and the gravel strip beside it, to the stems), their median lies between them
    and both pass.  Their strips still differ: far more between than within (the strips are not
    alike, :func:`_strips_alike` under 1), and across the split as materials do at an edge.  Each
    split into a left and a right part of at least SPLIT_MIN_STRIPS strips in view is read by
    :func:`_relation` on colour and brightness (a strip's texture window beside a pair's edge, or a
    mark on the floor, carries that line's contrast), each part the mean of its strips' medians,
    the brighter part first (a shadow along one side of the path is a shadow, not a material); of
    the splits read 'different', the one of the largest chromaticity difference is returned.
    Strips of one mix (moss and soil in patches) are alike, and their medians are not read; plant
    matter on the floor is left out of the strips (GREEN_EXCESS), as the one-material term weighs it."""
    n = _FRAC.size
    if m.strips_alike >= 1.0:
        return None
    # plant matter on the floor (leaves, weeds, moss) is weighed by the one-material term (scattered,
    # it is clutter; a strip of it along the corridor empties that strip): the split reads the rest
    ins = (m.inside & ~m.plants).reshape(-1, n)
    n_j = ins.sum(axis=0)
    keep = n_j >= SPLIT_STRIP_SAMPLES
    if int(keep.sum()) < 2 * SPLIT_MIN_STRIPS:
        return None
    L, c = m.appearance
    feats = np.concatenate([L[:, None], c, m.col.astype(np.float32)], axis=1).reshape(ins.shape[0], n, -1)
    srt = _sorted_by_strip(feats, ins)
    # each strip's upper median (as _stats takes it), the strips in view only
    med = np.take_along_axis(srt, (n_j // 2)[None, :, None], axis=0)[0][keep].astype(np.float64)
    k = med.shape[0]
    csum = np.cumsum(med, axis=0)
    best, best_dc = None, -1.0
    for s in range(SPLIT_MIN_STRIPS, k - SPLIT_MIN_STRIPS + 1):
        a = csum[s - 1] / s
        b = (csum[-1] - csum[s - 1]) / (k - s)
        if a[0] < b[0]:
            a, b = b, a
        if _relation(a, b, False) == Relation.DIFFERENT:
            dc = float(np.abs(a[1:4] - b[1:4]).sum())
            if dc > best_dc:
                best, best_dc = int(np.flatnonzero(keep)[s]), dc
    return best


def _thin_on_floor(st_in: np.ndarray, st_out: np.ndarray, on) -> bool:
    """Whether an edge line runs along a thin thing lying on the corridor's floor (a hose, a cable,
    a strip of tape) rather than between two floors: the floor just beyond it (``st_out``) is the
    inside's (``st_in``) in colour and brightness, and the samples on the line itself (``on``: in
    view, depth valid, height, appearance; their median) are of another colour than both.  Texture
    is not compared: the texture windows beside a thin line straddle it, and carry its contrast on
    both sides.  A boundary between two floors has the one or the other on its line."""
    seen, _, _, col = on
    if int(seen.sum()) < 6:
        return False
    st_on = _stats(col[seen])
    return (_relation(st_in, st_out, False) == Relation.SAME and _relation(st_in, st_on, False) == Relation.DIFFERENT
            and _relation(st_out, st_on, False) == Relation.DIFFERENT)


#: the one-material term at and above which it is full evidence (the score is not lowered by it)
UNIFORM_FULL = 0.6


#: what a floor of one mix in every strip (and no one material) is worth as the one-material term:
#: short of UNIFORM_FULL, as less is known of it.  Tuning sets (10087 random
#: corridor frames, 2105 negative; before: 5080 detected, 83 of them wrong, 3 false): 0.45
#: gave +33 right and -1 wrong steer, 0.5 +169 and +0, 0.55 +279 and +9, 1.0 +458 and +42 (a
#: tray's or a bench's inner side taken for the edge, the clutter left outside the narrower pair);
#: each of 0.45-0.55 ended the 3 false detections
MIXED_FLOOR_CAP = 0.5

#: the strips of a pair differ (between their means) this many times more than their samples do
#: (within a strip) at most for a full "alike" and at least for none: an F statistic.  Chance alone
#: (a Monte Carlo of 5000 grids of normal samples, the largest F of four independent features): 9
#: strips of 8 samples: 2.5 % of grids exceed 3 and none 8; of 3 samples, 9.6 % and 0.06 %
STRIPS_ALIKE_F = (3.0, 8.0)


def _strips_alike(m: MaterialReads) -> float:
    """Whether the strips along the corridor (the inside grid's columns) hold one mix of the same
    appearances: for each of log brightness, red and blue chromaticity and log texture, the
    one-way analysis of variance of the samples by strip.  A strip of another material along the
    pair (a cover, a verge, a row's leaves) differs from the rest far more than its own samples do
    from each other; scattered patches, clutter or sun bands across the path vary within every
    strip alike.  1 where the largest F is at most STRIPS_ALIKE_F[0], 0 from STRIPS_ALIKE_F[1], linear
    between; 0 with fewer than 4 strips of 3 samples in view."""
    n = _FRAC.size
    ins = m.inside.reshape(-1, n)
    n_j = ins.sum(axis=0)
    keep = n_j >= 3
    k = int(keep.sum())
    if k < 4:
        return 0.0
    L, c = m.appearance
    feats = [np.log(L.astype(np.float64)), c[:, 0].astype(np.float64), c[:, 2].astype(np.float64)]
    if m.col.shape[1] >= 4:
        feats.append(np.log(m.col[:, 3].astype(np.float64) + 0.01))
    f = np.stack(feats).reshape(len(feats), -1, n)[:, :, keep]
    w = ins[:, keep]
    nk = n_j[keep].astype(np.float64)
    N = float(nk.sum())
    mean_j = np.where(w, f, 0.0).sum(axis=1) / nk
    grand = (mean_j * nk).sum(axis=1, keepdims=True) / N
    between = (nk * (mean_j - grand) ** 2).sum(axis=1) / (k - 1)
    within = np.where(w, (f - mean_j[:, None, :]) ** 2, 0.0).sum(axis=(1, 2)) / max(N - k, 1.0)
    F = float(np.max(between / np.maximum(within, 1e-12)))
    lo, hi = STRIPS_ALIKE_F
    return float(min(1.0, max(0.0, (hi - F) / (hi - lo))))


#: a sample whose green exceeds its red and blue by this share of its brightness (2 G - R - B over
#: R + G + B) is plant matter, for the one-material term's scattered plants
GREEN_EXCESS = 0.06

#: plant samples along a strip in a run no longer than this (of its 8) are scattered on the path
SCATTERED_RUN = 2

#: plant matter within this of the floor's height (m) lies on the floor (moss); a row's leaves
#: leaning in, seedlings in their trays and low crops stand higher
FLAT_PLANTS_M = STANDS_M

#: the floor beyond an edge is plant matter lying on it where this share of its samples is
FLAT_PLANTS_SHARE = 0.6


def _flat_plants_share(col: np.ndarray, seen: np.ndarray, h: np.ndarray) -> float:
    """The share of plant matter lying on the floor (green by GREEN_EXCESS, within FLAT_PLANTS_M of
    its height) among the samples ``seen`` (in view, their depth read; colour ``col``, height ``h``
    above the floor), or 0 with fewer than 4 of them."""
    if int(seen.sum()) < 4:
        return 0.0
    return float(np.mean(_plant_green(col[seen]) & (np.abs(h[seen]) <= np.float32(FLAT_PLANTS_M))))


def _plant_green(col: np.ndarray) -> np.ndarray:
    """The samples (N, 3 or more) of plant matter: green by more than GREEN_EXCESS of the brightness."""
    c = col[:, :3].astype(np.float32)
    return (2.0 * c[:, 1] - c[:, 0] - c[:, 2]) > GREEN_EXCESS * (c.sum(axis=1) + 1.0)


def _beside_marks(marks: Sequence[FloorEdge], grid, maps: FloorMaps, floor_z: float, inside: np.ndarray):
    """Which inside-grid samples (``grid``: their floor X, Y) lie within the texture window's reach
    of one of the floor lines ``marks``: (TEXTURE_WINDOW // 2 + 1) reduced cells, in image columns
    at the sample's own row of the floor."""
    X, Y = grid
    n = X.size
    pts = np.empty(((len(marks) + 1) * n, 3))
    pts[:n, 0], pts[:, 1], pts[:, 2] = X, np.tile(Y, len(marks) + 1), floor_z
    for k, o in enumerate(marks):
        pts[(k + 1) * n:(k + 2) * n, 0] = o.x0 + o.slope * Y
    u, _, _ = world_to_pixel(pts, maps.intr, maps.mount)
    reach = (TEXTURE_WINDOW // 2 + 1) * maps.s
    near = np.zeros(n, bool)
    for k in range(len(marks)):
        near |= np.abs(u[:n] - u[(k + 1) * n:(k + 2) * n]) <= reach
    return near & inside


#: what a pair with an edge from the floor-height region's boundary keeps of its score.  That
#: boundary is where the floor the depth sees ends: at a step, but as often where the sun took the
#: depth (a shaded half of the path beside its sunlit half) or where leaves hide the floor.  The
#: reduced grid places it only to a cell.  On the tuning sets (round 18), the frames steered by
#: such a pair were wrong in 10 of 55 (18 %), those steered by the others in 48 of 3853 (1.2 %);
#: at 0.6 that gave 19 frames steered right fewer and 8 wrong steers fewer (0.8: 20 and 6; 0,
#: never verified: 6 and 6)
HEIGHT_STEP_TRUST = 0.6


def score_pair(left: FloorEdge, right: FloorEdge, maps: FloorMaps, others: Sequence[FloorEdge], *,
               width_range: tuple, max_angle_deg: float, block_height_m: float,
               min_on_floor: float = 0.6, geometry: Optional[PairGeometry] = None) -> Optional[PairScore]:
    """The corridor score of a left/right pair, or None where the pair is impossible.

    What the image says about a pair (its terms, and each inner line's) is kept in ``maps.cache``:
    the stage's second decision scores the same pairs again with the floor segments added, and
    only the new inner lines are read then.  Everything new is read in one projection."""
    geo = geometry or pair_geometry(left, right, width_range=width_range, max_angle_deg=max_angle_deg,
                                    min_on_floor=min_on_floor)
    if geo is None:
        return None
    y_lo, y_hi, width, dangle = geo.y_lo, geo.y_hi, geo.width, geo.dangle
    floor_z = -maps.mount.height_m
    # the cache holds the edges themselves, so no id in its keys is reused while it lives
    pairs = maps.cache.setdefault("pairs", {})
    key = (id(left), id(right), block_height_m)
    hit = pairs.get(key)
    if hit is not None and hit[2] is None:
        return None
    inners = _inner_lines(left, right, geo, others, max_angle_deg)
    bounds = maps.cache.setdefault("inner", {})
    new = [c for c in inners if (id(left), id(right), id(c[0])) not in bounds]
    floor_sets, over_sets = [], []
    grid = None
    if hit is None:
        # the floor points read: the grid inside the pair and a strip beyond each edge
        frac = _FRAC
        grid = _floor_grid(left, right, y_lo, y_hi, frac)
        out_l = _floor_grid(left, right, y_lo, y_hi, np.zeros(OUTSIDE_ACROSS), outward_m=(0,) + OUTSIDE_M)
        out_r = _floor_grid(left, right, y_lo, y_hi, np.zeros(OUTSIDE_ACROSS), outward_m=(1,) + OUTSIDE_M)
        far_l = _floor_grid(left, right, y_lo, y_hi, np.zeros(3), outward_m=(0,) + BEYOND_M)
        far_r = _floor_grid(left, right, y_lo, y_hi, np.zeros(3), outward_m=(1,) + BEYOND_M)
        on_l = _floor_grid(left, right, y_lo, y_hi, np.zeros(1), outward_m=(0, 0.0, 0.0), n_y=ON_LINE_SAMPLES)
        on_r = _floor_grid(left, right, y_lo, y_hi, np.zeros(1), outward_m=(1, 0.0, 0.0), n_y=ON_LINE_SAMPLES)
        floor_sets += [grid, out_l, out_r, far_l, far_r, on_l, on_r]
        over_sets += [grid, out_l, out_r]
    n_pair = len(floor_sets)      # the pair's own sets (what _pair_terms reads); the inner lines' follow
    for o, yo_lo, yo_hi, k in new:
        floor_sets += list(_inner_strips(o, yo_lo, yo_hi, k))
    if floor_sets:
        got_floor, got_over = _read(maps, floor_sets, over_sets, floor_z)
        if hit is None:
            probe = lambda e, sign: row_beyond(maps, e, sign, y_lo, y_hi, floor_z)  # noqa: E731
            hit = (left, right, _pair_terms(left, right, geo, floor_z, block_height_m,
                                            (got_floor[:n_pair], got_over), fronts=maps.fronts, row_probe=probe),
                   grid)
            pairs[key] = hit
            got_floor = got_floor[n_pair:]
        for n, (o, _, _, k) in enumerate(new):
            bounds[(id(left), id(right), id(o))] = (o, _inner_line_relation(o, k, got_floor[2 * n], got_floor[2 * n + 1],
                                                                             hit[2], hit[3]))
    terms = hit[2]
    if terms is None:
        return None
    in_floor, overhead, uniform, outside, material = terms
    out_term = math.sqrt(max(outside[0], 0.05) * max(outside[1], 0.05))
    # another long floor line running parallel inside the pair: a material boundary inside, or a
    # mark on the corridor's own floor (the same floor both sides), read out of the texture beside it
    inner = 1.0
    marks = []
    for o, _, _, _ in inners:
        rel = bounds[(id(left), id(right), id(o))][1]
        if rel in _INNER_KEEPS:
            inner = min(inner, _INNER_KEEPS[rel])
        elif rel == Relation.SAME:
            marks.append(o)
    if marks and material.col.shape[1] >= 4:
        marked = maps.cache.setdefault("marks", {})
        mkey = key + tuple(id(o) for o in marks)
        if mkey not in marked:
            marked[mkey] = _one_material(material, _beside_marks(marks, hit[3], maps, floor_z, material.inside))
        uniform = marked[mkey]
    # two materials side by side inside the pair that no proposed line separates
    split = material.split
    if split is not None:
        inner = min(inner, INNER_MATERIAL)
    trust = HEIGHT_STEP_TRUST if Source.HEIGHT_STEP in (left.source, right.source) else 1.0
    score = geo.bound * in_floor * min(1.0, uniform / UNIFORM_FULL) * out_term * inner * trust
    terms = {"geometry": round(geo.bound, 3), "inside_floor": round(in_floor, 3), "overhead": round(overhead, 3), "uniform": round(uniform, 3),
             "outside": [round(x, 3) for x in outside], "inner_line": inner, "width_m": round(width, 3),
             "angle_deg": round(dangle, 2)}
    if trust < 1.0:
        terms["trust"] = trust
    if split is not None:
        terms["split"] = split
    return PairScore(float(score), terms)


def choose_pair(edges: Sequence[FloorEdge], maps: FloorMaps, *, width_range: tuple, max_angle_deg: float,
                block_height_m: float, min_on_floor: float):
    """The best-scoring (left, right, PairScore) among all pairs of ``edges`` on the floor as either
    side's edge (:func:`_on_floor_as`), or None."""
    usable = [e for e in edges if _on_floor_as(e, 0, min_on_floor) or _on_floor_as(e, 1, min_on_floor)]
    geos = []
    for i, a in enumerate(usable):
        for b in usable[i + 1:]:
            ym = 0.5 * (max(a.y_lo, b.y_lo) + min(a.y_hi, b.y_hi))
            xa, xb = a.x(ym), b.x(ym)
            if abs(xa - xb) < 0.05:
                continue
            left, right = (a, b) if xa > xb else (b, a)
            geo = pair_geometry(left, right, width_range=width_range, max_angle_deg=max_angle_deg,
                                min_on_floor=min_on_floor)
            if geo is not None:
                geos.append((geo.bound, left, right, geo))
    # the image is read for the most promising pairs first; a pair whose geometric bound is below
    # 30 % of the best score so far can be neither the best nor a rival that matters
    geos.sort(key=lambda g: -g[0])
    pairs = []
    best_score = 0.0
    for n_read, (bound, left, right, geo) in enumerate(geos):
        if bound < 0.3 * best_score or n_read >= MAX_PAIRS_READ:
            break
        ps = score_pair(left, right, maps, usable, width_range=width_range, max_angle_deg=max_angle_deg,
                        block_height_m=block_height_m, min_on_floor=min_on_floor, geometry=geo)
        if ps is not None:
            pairs.append((left, right, ps))
            best_score = max(best_score, ps.score)
    if not pairs:
        return None
    pairs.sort(key=lambda p: -p[2].score)
    best = pairs[0]
    # an ambiguous frame: another verified corridor that steers differently (an adjacent strip of
    # foil, a side path) takes the margin away; "not detected" beats a wrong steer
    # a rival nested in the best pair (sharing an edge: the other edge on a seam, a leaf's line, a
    # shadow) was weighed by the inner-line rule; it takes the margin only as it comes close
    # a rival whose edges each lie within AMBIGUOUS_EDGE_M of the best's (a row's foot and the
    # shadow or leaf line beside it, two proposals of one edge) is the same corridor with its
    # edges uncertain, not another corridor: the innermost edges of that group are steered by,
    # which keeps clear of every line, and the steer is off by at most half their spread
    # a pair whose edges are the best's own edge lines fitted over other pieces of them (crossing
    # them, or within SAME_LINE_M, where both are seen) is no rival either: its steer differs only by
    # the fit's extrapolation to the sensor
    s1 = best[2].score
    margin = s1
    rival = None
    group = [best]
    for p in pairs[1:]:
        s2 = p[2].score
        if s1 <= 0.0:
            break
        if _same_corridor(best, p):
            if s2 >= 0.5 * s1:
                group.append(p)
            continue
        if not _steers_differently(best, p) or _refits_of_its_edges(best, p):
            continue
        m = rival_margin(s1, s2, _nested(best, p))
        if m < margin:
            margin, rival = m, p
    terms = dict(best[2].terms)
    if rival is not None:
        terms["rival"] = round(rival[2].score, 3)
    if len(group) > 1:
        terms["ambiguous"] = len(group) - 1
    left = min((p[0] for p in group), key=lambda e: e.x(1.0))
    right = max((p[1] for p in group), key=lambda e: e.x(1.0))
    if left is not best[0] or right is not best[1]:
        ym = 0.5 * (min(left.y_lo, right.y_lo) + max(left.y_hi, right.y_hi))
        terms["narrowed_m"] = round(best[2].terms["width_m"] - (left.x(ym) - right.x(ym)) *
                                    math.cos(0.5 * (left.angle + right.angle)), 3)
    if rival is not None or len(group) > 1:
        best = (left, right, PairScore(margin, terms))
    return best


#: a nested rival (sharing an edge with the best pair) at a share q of its score leaves the best
#: pair 1 - q ** NESTED_RIVAL_POWER of it: a corridor whose other edge is on one of two parallel
#: floor lines of similar evidence has an uncertain width (at q = 0.6, 64 % is left)
NESTED_RIVAL_POWER = 2


def rival_margin(s1: float, s2: float, nested: bool) -> float:
    """What is left of the best pair's score ``s1`` beside a rival scoring ``s2`` that steers
    differently: the difference for another corridor, ``s1 (1 - (s2/s1) ** NESTED_RIVAL_POWER)``
    for a rival nested in it (whose own other edge the inner-line rule has already weighed)."""
    if nested:
        return s1 * (1.0 - (s2 / s1) ** NESTED_RIVAL_POWER)
    return s1 - s2


#: pairs whose edges are each this close on the floor describe one corridor (m)
AMBIGUOUS_EDGE_M = 0.10


def _same_corridor(a, b, dangle_deg: float = 2.0) -> bool:
    """Pairs ``a`` and ``b`` whose left edges and right edges each run within AMBIGUOUS_EDGE_M of
    each other (at the sensor and 2 m ahead) and within ``dangle_deg`` in direction."""
    for ea, eb in ((a[0], b[0]), (a[1], b[1])):
        for y in (0.0, 2.0):
            if not abs(ea.x(y) - eb.x(y)) <= AMBIGUOUS_EDGE_M:
                return False
        if abs(math.degrees(ea.angle - eb.angle)) > dangle_deg:
            return False
    return True


def _refits_of_its_edges(a, b) -> bool:
    """Pair ``b``'s left and right edges are fits of pair ``a``'s own edge lines over other pieces
    of them. Over the span where both lines of a side are seen (at least REFIT_OVERLAP_M), they
    run within AMBIGUOUS_EDGE_M of each other and within REFIT_DANGLE_DEG in direction, and either
    cross there or stay within SAME_LINE_M. Two boundaries along the corridor (a bag's foot and its
    top, a path's edge and a foil strip's far side) run side by side without crossing; one
    boundary fitted twice, by a short foot-point line and a long region line, crosses itself at a
    small angle, and extrapolated to the sensor the two fits can part by more than a steer's tolerance."""
    for ea, eb in ((a[0], b[0]), (a[1], b[1])):
        lo, hi = max(ea.y_lo, eb.y_lo), min(ea.y_hi, eb.y_hi)
        if hi - lo < REFIT_OVERLAP_M:
            return False
        d_lo, d_hi = ea.x(lo) - eb.x(lo), ea.x(hi) - eb.x(hi)
        if not (abs(d_lo) <= AMBIGUOUS_EDGE_M and abs(d_hi) <= AMBIGUOUS_EDGE_M):
            return False
        if d_lo * d_hi > 0.0 and max(abs(d_lo), abs(d_hi)) > SAME_LINE_M:
            return False
        if abs(math.degrees(ea.angle - eb.angle)) > REFIT_DANGLE_DEG:
            return False
    return True


#: two fits of one edge line compare over at least this much of the floor where both are seen (m)
REFIT_OVERLAP_M = 0.5
#: and differ in direction by at most this (degrees; the pair's heading then by half of it)
REFIT_DANGLE_DEG = 5.0
#: two lines within this of each other all over their common span are one line fitted twice (m)
SAME_LINE_M = 0.04


#: at most this many pairs, the most promising by their geometric bound, are read from the image
MAX_PAIRS_READ = 12


def same_floor_line(a: FloorEdge, b: FloorEdge, dx_m: float = 0.04, dangle_deg: Optional[float] = None) -> bool:
    """Two edges on the same floor line: within ``dx_m`` at 1 and 3 m ahead and, when given, within
    ``dangle_deg`` of each other's direction."""
    for y in (1.0, 3.0):
        if not abs(a.x(y) - b.x(y)) <= dx_m:
            return False
    return dangle_deg is None or abs(math.degrees(a.angle - b.angle)) <= dangle_deg


def _nested(a, b) -> bool:
    """The two pairs share an edge: the other edges differ by a shadow, a seam or a material
    boundary, which the inner-line rule of :func:`score_pair` has already weighed."""
    return same_floor_line(a[0], b[0]) or same_floor_line(a[1], b[1])


def _centre(pair, y: float):
    left, right = pair[0], pair[1]
    return 0.5 * (left.x(y) + right.x(y)), 0.5 * (left.angle + right.angle)


def _steers_differently(a, b, offset_m: float = 0.06, heading_deg: float = 3.0) -> bool:
    """The two pairs' centre lines differ by more than ``offset_m`` at the sensor (Y = 0, the
    spec's offset) or 2 m ahead, or by more than ``heading_deg``."""
    for y in (0.0, 2.0):
        (xa, ta), (xb, tb) = _centre(a, y), _centre(b, y)
        if abs(xa - xb) > offset_m or abs(math.degrees(ta - tb)) > heading_deg:
            return True
    return False


def effective_mount(plane, mount: Mount) -> Mount:
    """The mount this frame's floor plane ``Z = a X + b Y + c`` (paper frame of ``mount``) implies."""
    a, b, c = plane
    n_world = np.array([-a, -b, 1.0])
    n_cam = mount.camera_to_world().T @ n_world
    from kinect_nav.geometry import mount_from_floor_plane

    return mount_from_floor_plane(n_cam, -c)


def mount_drift(plane, mount: Mount) -> tuple[float, float, float]:
    """(tilt, roll, height) of this frame's floor minus the calibrated mount (degrees, degrees, metres)."""
    m = effective_mount(plane, mount)
    return (m.tilt_down_deg - mount.tilt_down_deg, m.roll_deg - mount.roll_deg, m.height_m - mount.height_m)
