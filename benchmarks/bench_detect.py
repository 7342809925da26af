#!/usr/bin/env python3
"""Per-stage and total detector time per frame, in ms and in Canny units, on one pinned core.

    .venv/bin/python benchmarks/bench_detect.py SUITE_DIR [--repeat N] [--core C] [--set KEY=VALUE ...] [--json OUT]

SUITE_DIR is any directory of recordings (``kinect-nav synth OUTDIR --suite``
or ``--random N`` output, recordings found at any depth) or one recording.
Every 640x480 frame is read into memory first (I/O is not timed).  The process
is pinned to one core (``os.sched_setaffinity``; ``--core``, default the last
core it may run on) with one thread everywhere (OpenCV ``setNumThreads(1)``,
OMP/OpenBLAS/MKL set to 1 before numpy is imported).

**Canny unit.**  For each frame, the reference work -- OpenCV turning the colour
frame grey, median-filtering it 5x5 and running Canny (50, 150) -- and
:meth:`kinect_nav.pipeline.Pipeline.process` (the exact per-frame path of
replay and the daemon: detection + steering) are timed back to back, their
order alternating from frame to frame, ``--repeat`` passes over all frames
(a first pass warms the caches and is not counted).  One Canny unit is the
median reference time of the run; every figure is reported in ms and divided by
it, so a drift of the machine's speed during the run affects both alike.

Memory: the benchmark's own maximum resident set (it holds every frame), the
peak Python/numpy allocation of one frame (tracemalloc, an untimed pass), and
the peak RSS of ``kinect-nav replay`` of the largest recording run as a child
process on the same core (what issue 11's 150 MB target is about).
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
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

cv2.setNumThreads(1)

from kinect_nav.config import load_config  # noqa: E402
from kinect_nav.pipeline import Pipeline  # noqa: E402
from kinect_nav.recordings import open_recording  # noqa: E402

#: issue 11's targets for the detector and steering on one core
TARGET_MEDIAN_CU, TARGET_P99_CU, TARGET_RSS_MB = 3.0, 6.0, 150.0
#: the reference work of one Canny unit
CANNY_MEDIAN, CANNY_LOW, CANNY_HIGH = 5, 50, 150


def is_recording(p: Path) -> bool:
    return (p / "rgb.txt").is_file() or (p / "INDEX.txt").is_file()


def recordings(root: Path) -> list[Path]:
    """``root`` itself when it is a recording, else every recording below it, sorted."""
    if is_recording(root):
        return [root]
    found = {p.parent for name in ("rgb.txt", "INDEX.txt") for p in root.rglob(name)}
    return sorted(p for p in found if is_recording(p))


def canny_reference(color_rgb: np.ndarray) -> np.ndarray:
    """The work of one Canny unit: grey, 5x5 median, Canny (50, 150)."""
    grey = cv2.cvtColor(color_rgb, cv2.COLOR_RGB2GRAY)
    return cv2.Canny(cv2.medianBlur(grey, CANNY_MEDIAN), CANNY_LOW, CANNY_HIGH)


def pin(core: int | None) -> int:
    """Pin this process (and its children) to one core; returns it."""
    allowed = sorted(os.sched_getaffinity(0))
    c = allowed[-1] if core is None else core
    if c not in allowed:
        raise SystemExit(f"--core {c}: not one of the cores this process may use ({allowed})")
    os.sched_setaffinity(0, {c})
    return c


#: run in the child: replay, then print the peak RSS of this process image (VmHWM is per address
#: space, so unlike getrusage it does not include what the parent held before exec)
_REPLAY_CHILD = """
import sys
from kinect_nav.cli import main
rc = main(sys.argv[1:])
with open('/proc/self/status') as f:
    print(next(line.split()[1] for line in f if line.startswith('VmHWM')))
sys.exit(rc)
"""


def replay_peak_rss_mb(rec: Path, overrides: list[str]) -> float:
    """Peak RSS (MB) of ``kinect-nav replay REC`` in a child process (it inherits the pinning)."""
    sets = [a for kv in overrides for a in ("--set", kv)]
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp:
        r = subprocess.run([sys.executable, "-c", _REPLAY_CHILD, "replay", str(rec), "--jsonl",
                            str(Path(tmp) / "o.jsonl"), "--no-progress", *sets], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"replay of {rec} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    return int(r.stdout.split()[-1]) / 1024.0


def _stat(v: list[float], unit: float) -> dict:
    a = np.asarray(v, np.float64)
    med, p99 = float(np.median(a)), float(np.percentile(a, 99))
    return {"median_ms": med, "p99_ms": p99, "median_cu": med / unit, "p99_cu": p99 / unit}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("suite", type=Path, help="a suite directory (named or randomised) or one recording")
    ap.add_argument("--repeat", type=int, default=3, help="passes over all frames (default 3)")
    ap.add_argument("--core", type=int, help="the core to pin to (default: the last one allowed)")
    ap.add_argument("--no-replay-rss", action="store_true", help="skip the replay child's peak RSS")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        print("--repeat must be at least 1", file=sys.stderr)
        return 2
    cfg = load_config(None, args.overrides)
    if not args.suite.exists():
        print(f"{args.suite}: no such directory", file=sys.stderr)
        return 2
    recs = recordings(args.suite)
    if not recs:
        print(f"{args.suite}: no recordings", file=sys.stderr)
        return 2
    core = pin(args.core)
    loaded = []  # (path, calibration, [frames])
    n = 0
    for p in recs:
        rec = open_recording(p)
        frames = [f for f in rec if f.ok and f.depth is not None and f.color.shape == (480, 640, 3)]
        if frames:
            loaded.append((p, rec.calibration, frames))
            n += len(frames)
    if not n:
        print(f"{args.suite}: no 640x480 frame with depth", file=sys.stderr)
        return 2
    print(f"{len(loaded)} recordings, {n} frames of 640x480, {args.repeat} passes, mode {cfg.detect.mode}, "
          f"pinned to core {core}", file=sys.stderr)
    totals: list[float] = []
    canny: list[float] = []
    stages: dict[str, list[float]] = {}
    k = 0
    for rep in range(args.repeat + 1):  # pass 0 warms the caches (per-calibration tables) and is not counted
        for _, calib, frames in loaded:
            pipe = Pipeline(cfg, calib)
            pipe.warm_up()    # the per-calibration tables, as replay and the daemon build them first
            for f in frames:
                k += 1
                ref_first = k % 2 == 0            # alternate the order: neither always runs on a warm cache
                if ref_first:
                    t0 = time.perf_counter()
                    canny_reference(f.color)
                    dc = time.perf_counter() - t0
                t0 = time.perf_counter()
                r = pipe.process(f)
                dt = time.perf_counter() - t0
                if not ref_first:
                    t0 = time.perf_counter()
                    canny_reference(f.color)
                    dc = time.perf_counter() - t0
                if rep == 0:
                    continue
                totals.append(dt * 1e3)
                canny.append(dc * 1e3)
                for name, v in r.stage_ms.items():
                    stages.setdefault(name, []).append(v)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    # peak Python/numpy allocation of one frame (tracemalloc slows things down: not timed)
    path, calib, frames = max(loaded, key=lambda x: len(x[2]))
    pipe = Pipeline(cfg, calib)
    pipe.process(frames[0])
    tracemalloc.start()
    peak = 0
    for f in frames[: min(20, len(frames))]:
        tracemalloc.reset_peak()
        pipe.process(f)
        peak = max(peak, tracemalloc.get_traced_memory()[1])
    tracemalloc.stop()
    replay_rss = None if args.no_replay_rss else replay_peak_rss_mb(path, args.overrides)

    cu = float(np.median(canny))
    total = _stat(totals, cu)
    st = {name: _stat(v, cu) for name, v in stages.items()}
    order = sorted(st, key=lambda s: -st[s]["median_ms"])
    print(f"{'stage':<16}{'median ms':>10}{'p99 ms':>10}{'median CU':>11}{'p99 CU':>9}")
    for name in order:
        s = st[name]
        print(f"{name:<16}{s['median_ms']:>10.3f}{s['p99_ms']:>10.3f}{s['median_cu']:>11.2f}{s['p99_cu']:>9.2f}")
    print(f"{'TOTAL':<16}{total['median_ms']:>10.3f}{total['p99_ms']:>10.3f}{total['median_cu']:>11.2f}"
          f"{total['p99_cu']:>9.2f}   ({len(totals)} frames)")
    print(f"Canny unit: {cu:.3f} ms median (p99 {np.percentile(canny, 99):.3f} ms) over the same frames, "
          f"interleaved, core {core}")
    rss_txt = "-" if replay_rss is None else f"{replay_rss:.0f} MB"
    print(f"peak memory: replay of {path.name} max RSS {rss_txt}; this benchmark (holding all frames) "
          f"max RSS {rss_mb:.0f} MB; peak traced allocation per frame {peak / 1e6:.1f} MB")
    print(f"machine: {describe()}, numpy {np.__version__}, OpenCV {cv2.__version__}; targets median <= "
          f"{TARGET_MEDIAN_CU:g} CU, p99 <= {TARGET_P99_CU:g} CU, replay RSS <= {TARGET_RSS_MB:g} MB")
    if args.json:
        args.json.write_text(json.dumps({
            "frames": len(totals), "median_ms": total["median_ms"], "p99_ms": total["p99_ms"],
            "median_cu": total["median_cu"], "p99_cu": total["p99_cu"],
            "canny_unit_ms": cu, "canny_unit_p99_ms": float(np.percentile(canny, 99)), "core": core,
            "stages": st, "max_rss_mb": rss_mb, "replay_max_rss_mb": replay_rss,
            "peak_traced_mb": peak / 1e6, "mode": cfg.detect.mode, "recordings": len(loaded),
            "machine": describe(),
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
