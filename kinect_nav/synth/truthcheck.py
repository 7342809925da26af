"""Check the suite's truth labels: ``python -m kinect_nav.synth.truthcheck [--seeds 1,7,11,13,17]``.

For every positive scenario of the default suite (its suite frames and layout) and
each seed, renders only the colour camera's class map (the truth is computed from
it; no sensor model, no files) and reports frames with ``corridor_visible`` false
and the fewest edge labels per side, plus what the unlabelled ends of floor rows
border on (e.g. ``floor_side`` in a gap, ``floor_end`` at the headland, ``weed``).
A line starts with ``!!`` when a frame is not visible or a side has fewer than
``--min-edge`` labels.  Exit status 1 when any positive frame is not visible.
"""

from __future__ import annotations

import argparse
import collections
import sys

import cv2
import numpy as np


def check(name: str, seed: int):
    from kinect_nav.synth import render as R
    from kinect_nav.synth import scenarios as SC
    from kinect_nav.synth import scene as S
    from kinect_nav.synth import truth as T
    from kinect_nav.synth.suite import FrameRenderer

    sc = SC.get_scenario(name)
    fr = FrameRenderer(sc, seed, sc.suite_layout, sc.suite_frames)
    invisible, edges = 0, []
    nb = {1: collections.Counter(), 2: collections.Counter()}
    for pose in fr.poses:
        o, M = pose.colour_camera()
        cls = R.render(fr.scene, o, M, fr.calibration.color, fr.light, want_rgb=False).cls
        lab = T.edge_labels(cls)
        edges.append((int((lab == 1).sum()), int((lab == 2).sum())))
        invisible += not T.corridor_visible(lab, True)
        W = cls.shape[1]
        floor = cls == S.FLOOR_CORRIDOR
        rows = np.nonzero(floor.any(axis=1))[0]
        uL = np.argmax(floor[rows], axis=1)
        uR = W - 1 - np.argmax(floor[rows, ::-1], axis=1)
        for side, u, d in ((1, uL, -1), (2, uR, 1)):
            ok = (u + d >= 0) & (u + d < W) & (lab[rows, u] == 0)
            nb[side].update(S.CLASS_NAMES.get(int(c), str(c)) for c in cls[rows[ok], u[ok] + d])
    return sc.suite_frames, invisible, np.array(edges), nb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,7,11,13,17")
    ap.add_argument("--scenarios", default="", help="comma-separated (default: every positive scenario)")
    ap.add_argument("--min-edge", type=int, default=40, help="flag a side with fewer labels in some frame")
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    from kinect_nav.synth import scenarios as SC

    names = [n for n in a.scenarios.split(",") if n] or [s.name for s in SC.suite() if s.positive]
    total = 0
    for seed in (int(s) for s in a.seeds.split(",")):
        for name in names:
            n, inv, e, nb = check(name, seed)
            total += inv
            flag = "!!" if inv or e.min() < a.min_edge else "  "
            print(f"{flag} seed {seed:3d} {name:18s} frames {n:3d} not visible {inv:3d}  "
                  f"labels L {e[:, 0].min()}-{e[:, 0].max()} R {e[:, 1].min()}-{e[:, 1].max()}  "
                  f"unlabelled rows border L {dict(nb[1].most_common(3))} R {dict(nb[2].most_common(3))}",
                  flush=True)
    print(f"positive frames not visible: {total}")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
