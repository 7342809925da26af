"""Stage: the camera's colour cast taken out of the frame before any colour is read.

A camera's white balance is never exact, and a greenhouse tints its light: the
sun through a green shade net or a canopy, the orange of sodium lamps that the
camera only partly balances, a renderer or a sensor whose primaries are not
ours.  Every colour rule downstream reads chromaticity (plant matter is green,
white foil is neutral, a shadow keeps the floor's chromaticity), so a cast the
rules were not made for turns white foil into plant matter and a grey path into
another material.

The cast is read above the region of interest (the image rows above the
horizon), from the brightest near-neutral surfaces there that are not clipped (a
white-patch estimate over grey pixels): in a greenhouse they are the roof's
glazing, gutters and posts, the far end wall and the sky.  Leaves lie outside the
near-neutral window (GREY_WINDOW) and say nothing of the light.  The floor is not
read: its own material's colour (brick, soil, a brown path beside a lighter cover
of the same colour) is what the detector must see, not a cast to take out.  A
camera tilted so far down that no row above the horizon is in view is left as it
is.
Within ``colour_cast_deadband`` of neutral the frame is left exactly as it is (bit
for bit: a camera that balances well is not touched); beyond it the correction
grows over CAST_BLEND from nothing to the whole cast, so that a drive whose light
changes slowly is corrected smoothly.  A cast too strong for the window (sodium
lamps, whose orange the camera only partly balances) leaves few pixels to read,
and those the least cast: it is corrected in part.
"""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.config import DetectConfig
from kinect_nav.detect.state import FrameState
from kinect_nav.detect.verify import SATURATED   # a channel this high is clipped: it says nothing of the light

#: beyond the dead band the correction grows over this much more cast to the whole cast
CAST_BLEND = 0.03

#: the brightest share of the near-neutral unclipped pixels the cast is read from
BRIGHT_SHARE = 0.1

#: a pixel is near-neutral where no channel is more than this off its mean
GREY_WINDOW = 0.2

#: the frame is read on every STEP-th row and column
STEP = 4


def colour_cast(rgb: np.ndarray, rows: int | None = None) -> np.ndarray | None:
    """Each channel's share of the mean over the frame's brightest near-neutral unclipped pixels
    (3 floats, (1, 1, 1) for neutral light), or None where too few pixels qualify.  Near-neutral:
    no channel more than GREY_WINDOW off the pixel's mean (a moderate cast keeps white and grey
    surfaces inside it; leaves, brick and soil lie outside it and say nothing of the light)."""
    # per-channel planes: elementwise work on each (reductions over an (N, 3) array's short rows
    # cost more than the whole estimate)
    sub = rgb[:rows:STEP, ::STEP]
    r, g, b = (sub[..., c].astype(np.float32) for c in range(3))
    m = (r + g + b) / np.float32(3.0) + np.float32(1.0)
    tol = np.float32(GREY_WINDOW) * m
    ok = (np.maximum(np.maximum(r, g), b) < SATURATED) & (m >= 40.0)
    for c in (r, g, b):
        ok &= np.abs(c - m) <= tol
    n = int(np.count_nonzero(ok))
    if n < 40:
        return None
    r, g, b = r[ok], g[ok], b[ok]
    lum = r + g + b
    k = max(int(n * BRIGHT_SHARE), 20)
    top = np.argpartition(lum, n - k)[n - k:]
    s = np.array([r[top].mean(), g[top].mean(), b[top].mean()])
    return s / float(s.mean())


def balance_gains(cast: np.ndarray | None, deadband: float) -> np.ndarray | None:
    """The per-channel gains that take a cast out (None: the frame is left as it is)."""
    if cast is None or deadband <= 0.0:
        return None
    dev = float(np.max(np.abs(cast - 1.0)))
    w = min(max((dev - deadband) / CAST_BLEND, 0.0), 1.0)
    if w <= 0.0:
        return None
    return (cast ** -w).astype(np.float32)


class ColourBalance:
    name = "balance"

    def __init__(self, cfg: DetectConfig):
        self.deadband = cfg.colour_cast_deadband

    def __call__(self, st: FrameState) -> bool:
        if self.deadband > 0.0:
            gains = balance_gains(colour_cast(st.color, st.geom.r0), self.deadband)
            if gains is not None:
                st.color = cv2.transform(np.ascontiguousarray(st.color), np.diag(gains).astype(np.float32))
                st.colour_gains = tuple(float(x) for x in gains)
        st.lap(self.name)
        return True
