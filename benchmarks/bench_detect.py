#!/usr/bin/env python3
"""Per-stage and total detector time per 640x480 frame, one thread, over a synthetic suite.

    .venv/bin/python benchmarks/bench_detect.py SUITE_DIR [--repeat N] [--set KEY=VALUE ...] [--json OUT]

SUITE_DIR is ``kinect-nav synth OUTDIR --suite`` output (or any directory of
recordings, or one recording).  Every frame is read into memory first (I/O is
not timed), then run through :class:`kinect_nav.pipeline.Pipeline` (the exact
per-frame path of replay and the daemon: detection + steering) ``--repeat``
times.  Reports median and p99 per stage and in total, plus peak memory: the
process's maximum resident set (getrusage) and, in a separate untimed pass,
the peak of Python/numpy allocations during one frame (tracemalloc).
"""

from __future__ import annotations

import os

# one thread everywhere, before numpy / OpenCV are imported
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
from machine import describe  # noqa: E402  benchmarks/machine.py (this script's folder is on sys.path)
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

cv2.setNumThreads(1)

from kinect_nav.config import load_config  # noqa: E402
from kinect_nav.pipeline import Pipeline  # noqa: E402
from kinect_nav.recordings import open_recording  # noqa: E402


def recordings(root: Path) -> list[Path]:
    if (root / "rgb.txt").is_file() or (root / "INDEX.txt").is_file():
        return [root]
    return sorted(p for p in root.iterdir() if (p / "rgb.txt").is_file() or (p / "INDEX.txt").is_file())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("suite", type=Path)
    ap.add_argument("--repeat", type=int, default=3, help="passes over all frames (default 3)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    cfg = load_config(None, args.overrides)
    recs = recordings(args.suite)
    if not recs:
        print(f"{args.suite}: no recordings", file=sys.stderr)
        return 2
    loaded = []  # (calibration, [frames])
    n = 0
    for p in recs:
        rec = open_recording(p)
        frames = [f for f in rec if f.ok and f.depth is not None]
        frames = [f for f in frames if f.color.shape == (480, 640, 3)]
        loaded.append((rec.calibration, frames))
        n += len(frames)
    print(f"{len(recs)} recordings, {n} frames of 640x480, {args.repeat} passes, mode {cfg.detect.mode}",
          file=sys.stderr)
    totals: list[float] = []
    stages: dict[str, list[float]] = {}
    for rep in range(args.repeat + 1):  # pass 0 warms the caches (per-calibration tables) and is not counted
        for calib, frames in loaded:
            pipe = Pipeline(cfg, calib)
            for f in frames:
                t0 = time.perf_counter()
                r = pipe.process(f)
                dt = (time.perf_counter() - t0) * 1e3
                if rep == 0:
                    continue
                totals.append(dt)
                for k, v in r.stage_ms.items():
                    stages.setdefault(k, []).append(v)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    # peak Python/numpy allocation of one frame (tracemalloc slows things down: not timed)
    calib, frames = max(loaded, key=lambda x: len(x[1]))
    pipe = Pipeline(cfg, calib)
    pipe.process(frames[0])
    tracemalloc.start()
    peak = 0
    for f in frames[: min(20, len(frames))]:
        tracemalloc.reset_peak()
        pipe.process(f)
        peak = max(peak, tracemalloc.get_traced_memory()[1])
    tracemalloc.stop()
    med = float(np.median(totals))
    p99 = float(np.percentile(totals, 99))
    order = sorted(stages, key=lambda k: -np.median(stages[k]))
    print(f"{'stage':<16}{'median ms':>10}{'p99 ms':>10}")
    for k in order:
        print(f"{k:<16}{np.median(stages[k]):>10.3f}{np.percentile(stages[k], 99):>10.3f}")
    print(f"{'TOTAL':<16}{med:>10.3f}{p99:>10.3f}   ({len(totals)} frames)")
    print(f"peak memory: max RSS {rss_mb:.0f} MB; peak traced allocation per frame {peak / 1e6:.1f} MB")
    print(f"machine: {describe()}, numpy {np.__version__}, OpenCV {cv2.__version__}; "
          f"targets median <= 8 ms, p99 <= 15 ms")
    if args.json:
        args.json.write_text(json.dumps({
            "frames": len(totals), "median_ms": med, "p99_ms": p99,
            "stages": {k: {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99))}
                       for k, v in stages.items()},
            "max_rss_mb": rss_mb, "peak_traced_mb": peak / 1e6, "mode": cfg.detect.mode,
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
