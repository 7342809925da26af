"""Check the suite's truth labels: ``python -m kinect_nav.synth.truthcheck [--seeds 1,7,11,13,17]``.

For every positive scenario of the default suite (its suite frames and layout) and
each seed, renders only the colour camera's class map (the truth is computed from
it; no sensor model, no files) and reports frames with ``corridor_visible`` false
and the fewest edge labels per side, plus what the unlabelled ends of floor rows
border on (e.g. ``floor_side`` in a gap, ``floor_end`` at the headland, ``weed``).
A line starts with ``!!`` when a frame is not visible or a side has fewer than
``--min-edge`` labels.  Exit status 1 when any positive frame is not visible.

``--random N`` checks the first N recordings of the random suite of each seed instead
(``randomized.random_draw``): there a positive frame may legitimately show only one
edge (its truth then says not visible), so those are reported, not failed; every frame
(suite or random) is checked for the label invariants (:func:`label_problems`), and any
violation fails.
"""

from __future__ import annotations

import argparse
import collections
import sys

import cv2
import numpy as np


def label_problems(cls: np.ndarray, lab: np.ndarray) -> list[str]:
    """What is wrong with an edge label map for a class map (empty when it follows the truth
    definition of docs/synth.md): labels only on corridor floor, at most one per side and row,
    the left label left of the right one, the row side across each label and no corridor floor
    beyond it."""
    from kinect_nav.synth import scene as S

    out = []
    floor = cls == S.FLOOR_CORRIDOR
    if ((lab > 0) & ~floor).any():
        out.append("label off the corridor floor")
    if ((lab == 1).sum(axis=1) > 1).any() or ((lab == 2).sum(axis=1) > 1).any():
        out.append("more than one label per side in a row")
    W = cls.shape[1]
    for val, dx in ((1, -1), (2, 1)):
        ry, rx = np.nonzero(lab == val)
        nx = rx + dx
        if ((nx < 0) | (nx >= W)).any() or not np.isin(cls[ry, np.clip(nx, 0, W - 1)], S.ROW_SIDE_CLASSES).all():
            out.append(f"side {val}: the pixel across a label is not the row side")
        before = np.cumsum(floor, axis=1)          # corridor-floor pixels up to and including u
        if val == 1 and (before[ry, rx] != 1).any():
            out.append("corridor floor left of a left label")
        if val == 2 and (before[ry, W - 1] != before[ry, rx]).any():
            out.append("corridor floor right of a right label")
    both = (lab == 1).any(axis=1) & (lab == 2).any(axis=1)
    if (np.argmax(lab[both] == 1, axis=1) >= np.argmax(lab[both] == 2, axis=1)).any():
        out.append("a left label not left of the right label")
    return out


def check(name: str, seed: int):
    from kinect_nav.synth import scenarios as SC

    sc = SC.get_scenario(name)
    return check_scenario(sc, seed, sc.suite_layout, sc.suite_frames)


def check_scenario(sc, seed: int, layout: str, frames: int, intrinsics=None):
    """(frames, positive frames not visible, labels per side per frame (n, 2), what unlabelled
    floor rows border per side, label problems) of a scenario object's truth, from the colour
    camera's class maps (``intrinsics`` overrides its resolution)."""
    from kinect_nav.synth import render as R
    from kinect_nav.synth import scene as S
    from kinect_nav.synth import truth as T
    from kinect_nav.synth.suite import FrameRenderer

    fr = FrameRenderer(sc, seed, layout, frames, intrinsics)
    invisible, edges, problems = 0, [], []
    nb = {1: collections.Counter(), 2: collections.Counter()}
    for pose in fr.poses:
        o, M = pose.colour_camera()
        cls = R.render(fr.scene, o, M, fr.calibration.color, fr.light, want_rgb=False).cls
        lab = T.edge_labels(cls)
        problems += label_problems(cls, lab)
        edges.append((int((lab == 1).sum()), int((lab == 2).sum())))
        invisible += sc.positive and not T.corridor_visible(lab, True)
        W = cls.shape[1]
        floor = cls == S.FLOOR_CORRIDOR
        rows = np.nonzero(floor.any(axis=1))[0]
        uL = np.argmax(floor[rows], axis=1)
        uR = W - 1 - np.argmax(floor[rows, ::-1], axis=1)
        for side, u, d in ((1, uL, -1), (2, uR, 1)):
            ok = (u + d >= 0) & (u + d < W) & (lab[rows, u] == 0)
            nb[side].update(S.CLASS_NAMES.get(int(c), str(c)) for c in cls[rows[ok], u[ok] + d])
    return frames, invisible, np.array(edges), nb, sorted(set(problems))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,7,11,13,17")
    ap.add_argument("--scenarios", default="", help="comma-separated (default: every positive scenario)")
    ap.add_argument("--min-edge", type=int, default=40, help="flag a side with fewer labels in some frame")
    ap.add_argument("--random", type=int, default=0, metavar="N",
                    help="check the first N recordings of each seed's random suite instead")
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    from kinect_nav.synth import scenarios as SC
    from kinect_nav.synth.randomized import random_scenario

    names = [n for n in a.scenarios.split(",") if n] or [s.name for s in SC.suite() if s.positive]
    total = bad = 0
    for seed in (int(s) for s in a.seeds.split(",")):
        scens = [random_scenario(seed, i) for i in range(a.random)] if a.random else \
            [SC.get_scenario(n) for n in names]
        for sc in scens:
            n, inv, e, nb, problems = check_scenario(sc, seed, sc.suite_layout, sc.suite_frames)
            total += inv
            bad += bool(problems)
            flag = "!!" if problems or (sc.positive and (inv or e.min() < a.min_edge)) else "  "
            print(f"{flag} seed {seed:3d} {sc.name:18s} frames {n:3d} not visible {inv:3d}  "
                  f"labels L {e[:, 0].min()}-{e[:, 0].max()} R {e[:, 1].min()}-{e[:, 1].max()}  "
                  f"unlabelled rows border L {dict(nb[1].most_common(3))} R {dict(nb[2].most_common(3))}"
                  + (f"  PROBLEMS {problems}" if problems else ""), flush=True)
    print(f"positive frames not visible: {total}; scenarios with label problems: {bad}")
    return 1 if bad or (total and not a.random) else 0


if __name__ == "__main__":
    sys.exit(main())
