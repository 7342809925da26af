"""Preview pictures of synthetic (or any) frames: colour | colour-mapped depth side by side.

``python -m kinect_nav.synth.preview RECORDING OUT.png [--frame I] [--scale S]`` writes one;
docs/images/synth_*.png were made with it.
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np


def depth_colour(depth_m: np.ndarray, max_m: float = 6.0) -> np.ndarray:
    """BGR picture of a depth map: near = red, far = blue (TURBO reversed), no reading = black."""
    d = np.asarray(depth_m, np.float32)
    g = np.clip(255.0 * (1.0 - d / max_m), 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(g, cv2.COLORMAP_TURBO)
    out[d <= 0] = 0
    return out


def side_by_side(color_rgb: np.ndarray, depth_m: np.ndarray, scale: float = 1.0, labels=None) -> np.ndarray:
    """BGR image: colour (with truth edges drawn when ``labels`` is given) | depth."""
    c = cv2.cvtColor(np.asarray(color_rgb), cv2.COLOR_RGB2BGR)
    if labels is not None:
        c = c.copy()
        k = np.ones((3, 3), np.uint8)
        c[cv2.dilate((labels == 1).astype(np.uint8), k) > 0] = (0, 0, 255)
        c[cv2.dilate((labels == 2).astype(np.uint8), k) > 0] = (255, 0, 0)
    img = np.hstack([c, depth_colour(depth_m)])
    if scale != 1.0:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return img


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording")
    ap.add_argument("out")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--scale", type=float, default=0.6)
    ap.add_argument("--edges", action="store_true", help="draw the truth edges (truth/*.png) on the colour image")
    a = ap.parse_args(argv)
    from pathlib import Path

    from kinect_nav.recordings import open_recording

    rec = open_recording(a.recording)
    for f in rec:
        if f.index == a.frame:
            lab = None
            if a.edges:
                lab = cv2.imread(str(Path(a.recording) / "truth" / f"{f.index:06d}.png"), cv2.IMREAD_UNCHANGED)
            depth = f.depth if f.depth is not None else np.zeros(f.color.shape[:2], np.float32)
            if not cv2.imwrite(a.out, side_by_side(f.color, depth, a.scale, lab)):
                print(f"cannot write {a.out}", file=sys.stderr)
                return 1
            return 0
    print(f"{a.recording}: no frame {a.frame}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
