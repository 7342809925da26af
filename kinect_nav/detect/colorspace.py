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
