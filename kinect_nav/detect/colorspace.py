"""The colour space the octree quantises (beyond the paper: lighting robustness).

``rgb`` is the paper's choice: the raw 8-bit RGB values.  Under a hard shadow or
an exposure change the floor's RGB values scale by a factor of 2-4, so the floor
splits into several palette colours and the dominant-colour map loses its
shadowed half.

``chroma`` (the default) quantises the normalised chromaticity
r = R / (R + G + B), g = G / (R + G + B), which is invariant to a scaling of
the illumination (exposure, shadow depth), stretched around the grey point
1/3 (which lands on 85 = 0b01010101, far from every level's cell boundaries) so that the octree's levels are spent on the colours that occur.  A third
channel carries the brightness at a quarter of the weight (values 0-63, so the
octree's first two levels ignore it and only fine levels split on it): grey
concrete and white pipe rails still differ a little, sun and shadow do not
dominate.  A small offset in the sums keeps very dark pixels (noise) near grey.
"""

from __future__ import annotations

import cv2
import numpy as np

#: chromaticity stretch around 1/3: r in [1/3 - 0.5/STRETCH, 1/3 + 0.5/STRETCH] maps onto 0..255
CHROMA_STRETCH = 2.0
#: where grey (r = g = 1/3) lands: 0b01010101, the value farthest from the octree's cell
#: boundaries at every level, so that a near-grey floor's noise does not straddle a coarse split
GREY_CODE = 85.0
#: added to every channel before normalising, in 8-bit units
DARK_OFFSET = 12.0


def quant_channels(rgb: np.ndarray, space: str = "chroma", brightness_weight: float = 0.25) -> np.ndarray:
    """(H, W, 3) uint8 channels to quantise: the colour in the chosen space."""
    rgb = np.asarray(rgb)
    if space == "rgb":
        return np.ascontiguousarray(rgb, dtype=np.uint8)
    if space != "chroma":
        raise ValueError(f"unknown colour space {space!r} (rgb or chroma)")
    e = DARK_OFFSET
    k = 255.0 * CHROMA_STRETCH
    f = np.ascontiguousarray(rgb).astype(np.float32)
    # (cv2 on full 3-channel arrays: numpy broadcasting over the channel axis is ~10x slower)
    s = cv2.transform(f, np.array([[1.0, 1.0, 1.0, 3 * e]], np.float32))
    bw = brightness_weight / 3.0
    num = cv2.transform(f, np.array([[k, 0, 0, k * e], [0, k, 0, k * e], [bw, bw, bw, 0.0]], np.float32))
    den = cv2.merge([s, s, np.ones_like(s)])
    g = cv2.divide(num, den)
    g = cv2.add(g, (GREY_CODE - k / 3.0, GREY_CODE - k / 3.0, 0.0, 0.0))
    np.clip(g, 0, 255, out=g)
    return g.astype(np.uint8)


# --------------------------------------------------------------------------- the codes by table

#: the chroma code tables by (brightness weight, octree depth); None: not separable, use the direct path
_CODE_TABLES: dict = {}
#: at most this many colours are checked by hand when the tables are built (the risky sums)
_MAX_CHECKED = 2_000_000


def _triples_with_sum(s: int) -> np.ndarray:
    """Every 8-bit (R, G, B) with R + G + B == s, (N, 3) uint8."""
    r = np.arange(max(0, s - 510), min(255, s) + 1)
    rr = np.repeat(r, 256)
    gg = np.tile(np.arange(256), r.size)
    bb = s - rr - gg
    ok = (bb >= 0) & (bb <= 255)
    return np.stack([rr[ok], gg[ok], bb[ok]], axis=1).astype(np.uint8)


def _build_code_tables(brightness_weight: float, depth: int):
    """(ta, tb): uint16 (766, 256) tables with ``color_codes(quant_channels(rgb), depth)`` of a
    colour = ``ta[S, R] + tb[S, G]`` (S = R + G + B), or None when that does not hold.

    Each chroma channel is a function of one colour value and the sum S alone (its numerator
    and denominator are exact small integers in float32, then one division, one addition):
    the tables are read off :func:`quant_channels` itself, on one colour per (value, sum).  The
    brightness channel is ``w R + w G + w B`` in float32, which rounds by association; its code
    bits are a function of S except where w S lies within rounding of a code-bit boundary.
    Those few sums are checked on every colour with that sum; if any disagrees, no tables."""
    from kinect_nav.detect.octree import _spread_table   # (octree imports nothing from here)

    sp = _spread_table(depth).astype(np.uint16)
    shift = 8 - depth
    # one colour per (value v, sum S), v <= S <= v + 510: v in the channel, S - v spread on the others
    v = np.repeat(np.arange(256), 766)
    s = np.tile(np.arange(766), 256)
    ok = (s >= v) & (s - v <= 510)
    v, s = v[ok], s[ok]
    rest = s - v
    other = np.minimum(rest, 255)
    px_r = np.stack([v, other, rest - other], axis=1)       # the value in R
    px_g = np.stack([other, v, rest - other], axis=1)       # the value in G
    q = quant_channels(np.concatenate([px_r, px_g]).astype(np.uint8)[None], "chroma", brightness_weight)[0]
    n = v.size
    ta = np.zeros((766, 256), np.uint16)
    tb = np.zeros((766, 256), np.uint16)
    ta[s, v] = sp[q[:n, 0]] << 2
    c2 = np.zeros(766, np.uint16)
    c2[s] = sp[q[n:, 2]]                     # (every colour of a sum: the same, checked below)
    tb[s, v] = (sp[q[n:, 1]] << 1) | c2[s]
    # the brightness channel's risky sums: w S (exact in float64) within rounding of a code boundary
    w = float(np.float32(brightness_weight / 3.0))
    val = w * np.arange(766, dtype=np.float64) / (1 << shift)
    risky = np.flatnonzero((np.abs(val - np.rint(val)) < 1e-3) & (np.rint(val) >= 1))
    checked = 0
    for si in risky.tolist():
        px = _triples_with_sum(si)
        checked += px.shape[0]
        if checked > _MAX_CHECKED:
            return None
        b = quant_channels(px[None], "chroma", brightness_weight)[0, :, 2] >> shift
        if (b != b[0]).any():
            return None
        c2[si] = sp[b[0] << shift]
    # the brightness bits of the risky sums as checked (the same as read off above when they agree)
    tb[s, v] = (sp[q[n:, 1]] << 1) | c2[s]
    return ta, tb


def quant_codes(rgb: np.ndarray, space: str = "chroma", brightness_weight: float = 0.25,
                depth: int = 4) -> np.ndarray:
    """``octree.color_codes(quant_channels(rgb, space, brightness_weight), depth)``, the same codes.

    For ``chroma`` (depth <= 5, an (H, W, 3) uint8 image) by two table look-ups per pixel
    (:func:`_build_code_tables`, built once per weight and depth): no float image, no division
    (~3x cheaper).  Otherwise the direct path."""
    from kinect_nav.detect.octree import color_codes

    c = np.asarray(rgb)
    if space == "chroma" and depth <= 5 and c.dtype == np.uint8 and c.ndim == 3 and c.shape[2] == 3:
        key = (float(brightness_weight), int(depth))
        if key not in _CODE_TABLES:
            _CODE_TABLES[key] = _build_code_tables(*key)
        tables = _CODE_TABLES[key]
        if tables is not None:
            ta, tb = tables
            r, g, b = cv2.split(np.ascontiguousarray(c).astype(np.int16))
            s = cv2.add(cv2.add(r, g), b)
            # (nearest-neighbour remap with integer (x, y) maps: a 2-D table look-up)
            return cv2.add(cv2.remap(ta, cv2.merge([r, s]), None, cv2.INTER_NEAREST),
                           cv2.remap(tb, cv2.merge([g, s]), None, cv2.INTER_NEAREST))
    return color_codes(quant_channels(c, space, brightness_weight), depth)
