"""Per-frame timing of the synthetic renderer: ``python -m kinect_nav.synth.bench``.

Renders N frames of a scenario in each layout (no files written) and prints, per
frame, the wall-clock and CPU (process) time of the whole frame (colour render,
IR render for fakenect, sensor models, truth labels).  The numbers in
docs/synth.md come from this.
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_concrete")
    ap.add_argument("--frames", type=int, default=20)
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    from kinect_nav.synth import scenarios as SC
    from kinect_nav.synth.suite import FrameRenderer

    sc = SC.get_scenario(a.scenario)
    for layout in ("tum", "fakenect"):
        t0, c0 = time.perf_counter(), time.process_time()
        fr = FrameRenderer(sc, 0, layout, a.frames + 1)
        build_wall, build_cpu = time.perf_counter() - t0, time.process_time() - c0
        fr.frame(0)  # warm caches
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(1, a.frames + 1):
            fr.frame(i)
        wall = (time.perf_counter() - t0) / a.frames
        cpu = (time.process_time() - c0) / a.frames
        print(f"{a.scenario} {layout:8s}: scene build {build_wall * 1e3:.0f} ms wall / {build_cpu * 1e3:.0f} ms CPU; "
              f"per frame {wall * 1e3:.0f} ms wall / {cpu * 1e3:.0f} ms CPU "
              f"({fr.scene.polys.verts.shape[0]} polygons)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
