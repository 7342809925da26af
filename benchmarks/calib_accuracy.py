"""Accuracy of ``kinect-nav calibrate``'s floor fit on synthetic recordings with known mounts.

Each case renders a few frames of a synthetic greenhouse scenario (plants, and
for some a bench or floor clutter, covering part of the floor) with the mount
replaced by a known one, in the TUM layout (depth rendered in the colour
camera) or the fakenect layout (raw disparity rendered in the IR camera and
registered to colour exactly as the fakenect reader does), fits the floor with
:func:`kinect_nav.calibrate.fit_floor`, and prints the height, tilt and roll
errors per mount, then the worst of each against the targets (issue 10: height
within 0.7 cm, tilt and roll within 0.4 deg).

    .venv/bin/python benchmarks/calib_accuracy.py                 # the default grid
    .venv/bin/python benchmarks/calib_accuracy.py --frames 5 --json out/calib_accuracy.json
    .venv/bin/python benchmarks/calib_accuracy.py --extra-noise 2     # twice the Kinect's depth step on top

Exit status 1 when a case misses a target (so ``make`` can gate on it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from kinect_nav.calibrate import DEPTH_STEP_K, fit_floor  # noqa: E402
from kinect_nav.geometry import Mount, raw_to_metres, register_depth  # noqa: E402
from kinect_nav.recordings.frame import Frame  # noqa: E402

TARGET_HEIGHT_M = 0.007
TARGET_ANGLE_DEG = 0.4

#: (scenario, layout, height m, tilt down deg, roll deg): 0.3-1.2 m, tilt 0-25 deg, roll +-6 deg
GRID = [
    ("paper_concrete", "tum", 0.50, 0.0, 0.0),
    ("paper_concrete", "fakenect", 0.30, 5.0, 6.0),
    ("paper_soil", "tum", 0.40, 14.0, -3.0),
    ("tilt_down_20", "fakenect", 0.80, 14.0, 4.0),
    ("tilt_down_20", "tum", 1.20, 25.0, -6.0),
    ("colour_benches", "fakenect", 0.60, 18.0, -4.0),
    ("colour_benches", "tum", 0.90, 10.0, 6.0),
    ("distractors_weeds", "tum", 0.70, 22.0, 2.0),
    ("broken_overhang", "fakenect", 1.00, 25.0, 6.0),
    ("pipe_rails", "tum", 0.35, 8.0, -6.0),
    ("sunlight_low", "fakenect", 0.55, 12.0, -2.0),
    ("drive", "tum", 1.10, 20.0, 4.0),
    ("depth_loss_heavy", "fakenect", 0.45, 4.0, -4.0),
    ("depth_loss_black", "tum", 0.75, 14.0, -3.0),
    ("colour_side_path", "fakenect", 0.50, 2.0, 4.0),
    ("neg_cart", "tum", 0.60, 14.0, -3.0),
]


def render_frames(scenario: str, layout: str, mount: Mount, frames: int, seed: int):
    """(frames, colour intrinsics) of the scenario with the given mount, depth registered to colour."""
    from kinect_nav.synth import scenarios as SC
    from kinect_nav.synth.suite import FrameRenderer

    sc = dataclasses.replace(SC.get_scenario(scenario), mount=mount)
    fr = FrameRenderer(sc, seed, layout, frames)
    c = fr.calibration
    out = []
    for i in range(frames):
        f = fr.frame(i)
        depth = f["depth"] if layout == "tum" else register_depth(raw_to_metres(f["depth"]), c.depth, c.color,
                                                                   c.depth_to_color)
        out.append(Frame(i, fr.timestamp(i), color=f["color"], depth=depth, accel=f["accel"]))
    return out, c.color


def add_noise(frames, k: float, seed: int):
    """Extra depth noise along the ray, Gaussian with sigma = k * 0.0031 z^2 (k disparity steps)."""
    rng = np.random.default_rng(seed)
    out = []
    for f in frames:
        z = f.depth.copy()
        ok = z > 0
        z[ok] += rng.normal(0.0, 1.0, int(ok.sum())) * k * DEPTH_STEP_K * z[ok] ** 2
        out.append(dataclasses.replace(f, depth=z.astype(np.float32)))
    return out


def run_case(scenario, layout, mount, frames, seed, extra_noise=0.0):
    fs, intr = render_frames(scenario, layout, mount, frames, seed)
    if extra_noise > 0:
        fs = add_noise(fs, extra_noise, seed)
    t0 = time.perf_counter()
    fit = fit_floor(fs, intr)
    fit_s = time.perf_counter() - t0
    m = fit.mount
    return {"scenario": scenario, "layout": layout, "frames": frames,
            "mount": dataclasses.asdict(mount), "fitted": dataclasses.asdict(m),
            "height_err_cm": 100.0 * (m.height_m - mount.height_m),
            "tilt_err_deg": m.tilt_down_deg - mount.tilt_down_deg,
            "roll_err_deg": m.roll_deg - mount.roll_deg,
            "rms_mm": fit.rms_mm, "inlier_share": fit.inlier_share, "fit_s": fit_s}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=4, help="frames per fit (default 4)")
    ap.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    ap.add_argument("--extra-noise", type=float, default=0.0, metavar="K",
                    help="add Gaussian depth noise of K disparity steps (sigma K * 0.0031 z^2) on top of the "
                         "sensor model (default 0)")
    ap.add_argument("--only", metavar="A,B", help="only the cases of these scenarios (comma-separated)")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    rows = []
    print(f"{'scenario':18s} {'layout':8s} {'h m':>5s} {'tilt':>5s} {'roll':>5s} | {'dh cm':>6s} {'dtilt':>6s} "
          f"{'droll':>6s} {'rms mm':>6s} {'inl %':>5s} {'fit s':>5s}")
    for scenario, layout, h, t, r in GRID:
        if args.only and scenario not in args.only.split(","):
            continue
        row = run_case(scenario, layout, Mount(h, t, r), args.frames, args.seed, args.extra_noise)
        rows.append(row)
        print(f"{scenario:18s} {layout:8s} {h:5.2f} {t:5.1f} {r:5.1f} | {row['height_err_cm']:+6.2f} "
              f"{row['tilt_err_deg']:+6.2f} {row['roll_err_deg']:+6.2f} {row['rms_mm']:6.1f} "
              f"{100 * row['inlier_share']:5.1f} {row['fit_s']:5.2f}", flush=True)
    if not rows:
        print("no case selected", file=sys.stderr)
        return 2
    wh = max(abs(r["height_err_cm"]) for r in rows)
    wt = max(abs(r["tilt_err_deg"]) for r in rows)
    wr = max(abs(r["roll_err_deg"]) for r in rows)
    ok = wh <= 100 * TARGET_HEIGHT_M and wt <= TARGET_ANGLE_DEG and wr <= TARGET_ANGLE_DEG
    print(f"worst: height {wh:.2f} cm (target {100 * TARGET_HEIGHT_M:.1f}), tilt {wt:.2f} deg, roll {wr:.2f} deg "
          f"(target {TARGET_ANGLE_DEG}) -> {'PASS' if ok else 'FAIL'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"rows": rows, "pass": ok}, indent=2) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
