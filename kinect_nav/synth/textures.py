"""Procedural textures, generated once per scene from the scene's random generator.

Every texture is a float32 image with values in linear reflectance (0..1) and is
sampled by world coordinates through :class:`Texture` (tiled, with a small
mip-map pyramid so that distant floor does not alias into salt-and-pepper).
"""

from __future__ import annotations

import cv2
import numpy as np


def value_noise(rng: np.random.Generator, shape: tuple[int, int], cells: float, octaves: int = 4,
                persistence: float = 0.5) -> np.ndarray:
    """Smooth fractal noise in [-1, 1] roughly, of ``shape`` (h, w), tiling-free but smooth.

    ``cells`` is the number of noise cells along the larger side at the coarsest octave.
    """
    h, w = shape
    out = np.zeros(shape, np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = max(2, int(round(cells * (2 ** o))))
        gh = max(2, int(round(n * h / max(h, w))) + 1)
        gw = max(2, int(round(n * w / max(h, w))) + 1)
        grid = rng.uniform(-1.0, 1.0, (gh, gw)).astype(np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= persistence
    return out / total


def tileable_noise(rng: np.random.Generator, size: int, cells: int, octaves: int = 4,
                   persistence: float = 0.5) -> np.ndarray:
    """Square noise that tiles seamlessly (periodic grid upsampled with wrap-around)."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = max(2, cells * (2 ** o))
        if n >= size:
            break
        grid = rng.uniform(-1.0, 1.0, (n, n)).astype(np.float32)
        rep = np.tile(grid, (3, 3))
        big = cv2.resize(rep, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
        out += amp * big[size:2 * size, size:2 * size]
        total += amp
        amp *= persistence
    return out / total


class Texture:
    """A tiled RGB texture over a plane, ``texel_m`` metres per texel, with mip levels.

    The levels are packed into one atlas (each padded by a wrapped border texel) so that
    a single bilinear ``cv2.remap`` samples every point at its own level."""

    def __init__(self, image: np.ndarray, texel_m: float, levels: int = 5):
        img = np.ascontiguousarray(image, dtype=np.float32)
        self.texel_m = float(texel_m)
        self.pyramid = [img]
        for _ in range(levels - 1):
            if min(self.pyramid[-1].shape[:2]) < 16:
                break
            self.pyramid.append(cv2.pyrDown(self.pyramid[-1]))
        self.mean = img.reshape(-1, img.shape[2]).mean(axis=0)
        width = img.shape[1] + 2
        rows, oy, ws, hs = [], [], [], []
        y = 0
        for lvl in self.pyramid:
            h, w = lvl.shape[:2]
            padded = cv2.copyMakeBorder(lvl, 1, 1, 1, 1, cv2.BORDER_WRAP)
            block = np.zeros((h + 2, width, img.shape[2]), np.float32)
            block[:, :w + 2] = padded
            rows.append(block)
            oy.append(y + 1)
            ws.append(w)
            hs.append(h)
            y += h + 2
        self.atlas = np.ascontiguousarray(np.concatenate(rows, axis=0))
        self._oy = np.array(oy, np.float32)
        self._w = np.array(ws, np.float32)
        self._h = np.array(hs, np.float32)
        self._inv_scale = np.array([1.0 / (self.texel_m * 2 ** k) for k in range(len(self.pyramid))], np.float32)

    def sample(self, a: np.ndarray, b: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
        """Colours (N, 3) at plane coordinates (a along the texture's columns, b along rows, metres)
        for points whose pixel covers ``footprint_m`` metres (selects the mip level)."""
        n = a.shape[0]
        if n == 0:
            return np.empty((0, 3), np.float32)
        lev = np.log2(np.maximum(footprint_m, 1e-6) * np.float32(1.0 / self.texel_m))
        lev = np.clip(lev + 0.5, 0, len(self.pyramid) - 1).astype(np.int32)
        inv = self._inv_scale[lev]
        w = self._w[lev]
        h = self._h[lev]
        rows = -(-n // 1024)               # the maps as (rows, 1024): remap's sides must stay < 32767
        mx = np.empty(rows * 1024, np.float32)
        my = np.empty(rows * 1024, np.float32)
        mx[n:] = 0
        my[n:] = 0
        x, y = mx[:n], my[:n]
        np.mod(a.astype(np.float32) * inv, w, out=x)
        x += 1.0
        np.mod(b.astype(np.float32) * inv, h, out=y)
        y += self._oy[lev]
        out = cv2.remap(self.atlas, mx.reshape(rows, 1024), my.reshape(rows, 1024), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(-1, 3)[:n]


def _rgb(base, var: np.ndarray) -> np.ndarray:
    base = np.asarray(base, np.float32)
    return np.clip(base[None, None, :] * var[..., None], 0.0, 1.0)


def concrete(rng: np.random.Generator, size: int = 512, texel_m: float = 0.01) -> Texture:
    """Grey concrete: mottled, with fine grain, stains, a few cracks and saw-cut joints."""
    tint = rng.uniform(-0.03, 0.03, 3)
    base = np.array([0.42, 0.41, 0.39]) + tint + rng.uniform(-0.08, 0.08)
    mott = tileable_noise(rng, size, 4, 5, 0.55)
    grain = rng.normal(0.0, 1.0, (size, size)).astype(np.float32)
    grain = cv2.GaussianBlur(grain, (0, 0), 0.7)
    var = 1.0 + 0.22 * mott + 0.09 * grain
    # stains: darker blotches
    st = tileable_noise(rng, size, 3, 3, 0.5)
    var *= np.where(st > 0.35, 0.82, 1.0) * (1.0 - 0.15 * np.clip(st - 0.2, 0, 1))
    # saw-cut joints across the path every tile (dark thin line) and a crack or two
    img = _rgb(base, var)
    j = int(rng.integers(0, size))
    cv2.line(img, (0, j), (size - 1, j), (0.18, 0.18, 0.17), 2)
    for _ in range(int(rng.integers(1, 4))):
        pts = [(int(rng.integers(0, size)), int(rng.integers(0, size)))]
        for _k in range(int(rng.integers(4, 10))):
            x, y = pts[-1]
            pts.append((int(x + rng.integers(-25, 26)), int(y + rng.integers(-25, 26))))
        cv2.polylines(img, [np.array(pts, np.int32)], False, tuple(float(v) for v in base * 0.55), 1)
    # scattered soil and leaf debris
    for _ in range(int(rng.integers(20, 60))):
        c = (int(rng.integers(0, size)), int(rng.integers(0, size)))
        col = (0.25, 0.2, 0.14) if rng.random() < 0.7 else (0.2, 0.3, 0.12)
        cv2.circle(img, c, int(rng.integers(1, 4)), col, -1)
    return Texture(img, texel_m)


def soil(rng: np.random.Generator, size: int = 512, texel_m: float = 0.01) -> Texture:
    """Trodden brown soil with clumps, footprints' darker patches and small stones."""
    base = np.array([0.33, 0.24, 0.16]) * rng.uniform(0.8, 1.15) + rng.uniform(-0.02, 0.02, 3)
    mott = tileable_noise(rng, size, 6, 5, 0.6)
    clumps = tileable_noise(rng, size, 40, 2, 0.5)
    grain = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 0.8)
    var = 1.0 + 0.22 * mott + 0.12 * clumps + 0.08 * grain
    img = _rgb(base, var)
    for _ in range(int(rng.integers(150, 300))):
        c = (int(rng.integers(0, size)), int(rng.integers(0, size)))
        g = float(rng.uniform(0.35, 0.6))
        cv2.ellipse(img, c, (int(rng.integers(1, 4)), int(rng.integers(1, 3))), float(rng.uniform(0, 180)),
                    0, 360, (g, g * 0.95, g * 0.88), -1)
    return Texture(img, texel_m)


def gravel(rng: np.random.Generator, size: int = 512, texel_m: float = 0.005) -> Texture:
    """Grey-beige gravel: many small stones of varied tone, darker gaps between them."""
    base = np.array([0.40, 0.37, 0.33]) * rng.uniform(0.85, 1.1)
    img = _rgb(base * 0.45, np.ones((size, size), np.float32))
    n = int(size * size / 40)
    cs = rng.integers(0, size, (n, 2))
    ax = rng.integers(2, 6, (n, 2))
    ang = rng.uniform(0, 180, n)
    tone = rng.uniform(0.65, 1.35, n)
    mix = rng.random(n)
    grey, beige = np.array([0.40, 0.40, 0.39]), np.array([0.44, 0.39, 0.32])
    for i in range(n):
        col = np.clip((grey * (1 - mix[i]) + beige * mix[i]) * tone[i] * (base.mean() / 0.4), 0, 1)
        cv2.ellipse(img, (int(cs[i, 0]), int(cs[i, 1])), (int(ax[i, 0]), int(ax[i, 1])), float(ang[i]), 0, 360,
                    tuple(float(v) for v in col), -1)
    img *= (1.0 + 0.1 * tileable_noise(rng, size, 4, 3))[..., None]
    return Texture(np.clip(img, 0, 1), texel_m)


def paving(rng: np.random.Generator, size: int = 512, texel_m: float = 0.01) -> Texture:
    """Concrete paving slabs (30 or 60 cm, in a grid or with staggered rows) with dark sanded
    joints, a tone per slab, grain, a few stains and soil in the joints."""
    slab = int(rng.choice([32, 64]))          # texels: 0.32 m or 0.64 m slabs
    base = np.array([0.44, 0.42, 0.39]) + rng.uniform(-0.02, 0.02, 3) + rng.uniform(-0.1, 0.06)
    yy, xx = np.mgrid[0:size, 0:size]
    row = yy // slab
    stagger = rng.random() < 0.5
    xs = xx + (row % 2) * (slab // 2) * stagger
    tone = rng.uniform(0.88, 1.12, (size // slab + 2, size // slab + 2)).astype(np.float32)
    per_slab = tone[row % tone.shape[0], (xs // slab) % tone.shape[1]]
    grain = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 0.7)
    var = per_slab * (1.0 + 0.12 * tileable_noise(rng, size, 6, 4) + 0.07 * grain)
    joint = ((yy % slab) < 2) | ((xs % slab) < 2)
    var = np.where(joint, 0.45, var).astype(np.float32)
    return Texture(_rgb(base, var), texel_m)


def brick(rng: np.random.Generator, size: int = 512, texel_m: float = 0.0125) -> Texture:
    """Clay brick paving (20 x 10 cm, stretcher bond along or across the path), red-brown to
    ochre, a tone per brick, sand in the joints."""
    bw, bh = 16, 8                            # texels: 0.2 x 0.1 m
    base = np.array([0.36, 0.16, 0.09]) * rng.uniform(0.8, 1.2)
    if rng.random() < 0.3:
        base = np.array([0.34, 0.26, 0.15]) * rng.uniform(0.85, 1.15)       # ochre / yellow brick
    yy, xx = np.mgrid[0:size, 0:size]
    if rng.random() < 0.5:
        yy, xx = xx, yy
    row = yy // bh
    xs = xx + (row % 2) * (bw // 2)
    tone = rng.uniform(0.75, 1.25, (size // bh + 1, size // bw + 2)).astype(np.float32)
    var = tone[row % tone.shape[0], (xs // bw) % tone.shape[1]]
    grain = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 0.8)
    var = var * (1.0 + 0.08 * grain + 0.1 * tileable_noise(rng, size, 5, 3))
    img = _rgb(base, var)
    joint = ((yy % bh) < 1) | ((xs % bw) < 1)
    img[joint] = np.array([0.30, 0.27, 0.22], np.float32) * float(rng.uniform(0.7, 1.1))
    return Texture(img, texel_m)


def asphalt(rng: np.random.Generator, size: int = 512, texel_m: float = 0.005) -> Texture:
    """Dark asphalt: black binder with fine light aggregate, worn patches, a repair seam."""
    base = np.array([0.10, 0.10, 0.105]) * rng.uniform(0.8, 1.4)
    speck = rng.random((size, size)).astype(np.float32)
    agg = np.where(speck > 0.93, rng.uniform(1.8, 2.6), 1.0).astype(np.float32)
    grain = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 0.6)
    var = agg * (1.0 + 0.12 * grain) * (1.0 + 0.2 * tileable_noise(rng, size, 4, 4))
    img = _rgb(base, var)
    j = int(rng.integers(0, size))
    img[j:j + 3] *= 0.7
    return Texture(img, texel_m)


def foil(rng: np.random.Generator, white: bool, size: int = 256, texel_m: float = 0.01) -> Texture:
    """Smooth plastic ground foil (white or black), with long wrinkles, overlaps and dirt."""
    base = np.array([0.86, 0.86, 0.83]) if white else np.array([0.035, 0.035, 0.04])
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    # wrinkles run mostly along the row (texture rows = world Y)
    wr = tileable_noise(rng, size, 3, 3)
    streak = np.sin(xx * (2 * np.pi / size) * rng.integers(3, 9) + 3.0 * wr)
    dirt = np.clip(tileable_noise(rng, size, 5, 4), 0, 1)
    var = 1.0 + 0.06 * streak + 0.05 * wr - (0.3 if white else 0.05) * dirt ** 2
    img = _rgb(base, var)
    if not white:
        img += (0.05 * dirt ** 2)[..., None] * np.array([0.8, 0.7, 0.5], np.float32)   # dust shows on black
    return Texture(np.clip(img, 0, 1), texel_m)


def ground_cover(rng: np.random.Generator, white: bool, size: int = 256, texel_m: float = 0.01) -> Texture:
    """Woven plastic ground cover under the rows (white or black), with dirt."""
    base = np.array([0.78, 0.78, 0.74]) if white else np.array([0.07, 0.07, 0.075])
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    weave = 0.04 * np.sin(xx * np.pi) * np.sin(yy * np.pi)
    dirt = tileable_noise(rng, size, 4, 4)
    var = 1.0 + weave - (0.25 if white else 0.1) * np.clip(dirt, 0, 1)
    img = _rgb(base, var)
    if white:
        img *= np.array([1.0, 0.98, 0.93], np.float32)
    return Texture(img, texel_m)


def foliage_backdrop(rng: np.random.Generator, w: int = 512, h: int = 128, texel_m: float = 0.02) -> Texture:
    """Distant rows of plants (beyond the two rows of the corridor): a dense leafy texture."""
    img = np.zeros((h, w, 3), np.float32)
    img[:] = (0.03, 0.07, 0.02)
    n = w * h // 25
    cs = np.stack([rng.integers(0, w, n), rng.integers(0, h, n)], axis=1)
    for i in range(n):
        g = rng.uniform(0.5, 1.4)
        col = (0.05 * g, 0.14 * g + rng.uniform(-0.02, 0.02), 0.035 * g)
        cv2.ellipse(img, (int(cs[i, 0]), int(cs[i, 1])), (int(rng.integers(2, 6)), int(rng.integers(1, 4))),
                    float(rng.uniform(0, 180)), 0, 360, col, -1)
    return Texture(img, texel_m)


def sky_colour(elev: np.ndarray, azim: np.ndarray, cloud: float, rng_noise: np.ndarray | None = None) -> np.ndarray:
    """Sky radiance (N, 3) by elevation (radians): hazy, bright near the horizon."""
    e = np.clip(elev, 0.0, np.pi / 2)[:, None]
    zenith = np.array([0.45, 0.6, 0.9], np.float32)
    horizon = np.array([0.95, 0.95, 0.95], np.float32)
    overcast = np.array([0.85, 0.86, 0.88], np.float32)
    clear = horizon + (zenith - horizon) * np.sqrt(np.sin(e))
    col = (1 - cloud) * clear + cloud * overcast
    if rng_noise is not None:
        col = col * (1.0 + 0.12 * rng_noise[:, None])
    return col.astype(np.float32) * 1.6
