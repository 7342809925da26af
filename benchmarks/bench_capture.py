"""Benchmark: decode cost per frame of the files capture backend (TUM and fakenect layouts).

For each recording:

* ``decode``: one frame of ``Recording.frames()`` — what the files backend's
  producer thread does per frame: the colour image, the depth image and, for
  the fakenect layout, raw disparity to metres and registration to colour;
* for the fakenect layout, the parts of that: ``read_ppm``, ``read_pgm16_le``,
  ``raw_to_metres``, ``register_depth``;
* ``read()``: the consumer's side with ``capture.realtime: true``: the CPU
  time of the consumer's thread inside ``read()`` (``time.thread_time``, so
  waiting for the producer does not count): it only takes a decoded frame.

Decode figures are given as wall time and as the decoding thread's CPU time
(``time.thread_time``), which a loaded machine inflates less.

    .venv/bin/python benchmarks/bench_capture.py            # renders out/bench_capture/{tum,fakenect} once
    .venv/bin/python benchmarks/bench_capture.py REC ...    # given recordings (either layout)
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from machine import describe  # benchmarks/machine.py (this script's folder is on sys.path)

from kinect_nav.capture.files import FilesSource
from kinect_nav.errors import EndOfStream
from kinect_nav.geometry import raw_to_metres, register_depth
from kinect_nav.recordings import open_recording
from kinect_nav.recordings.pnm import read_pgm16_le, read_ppm

OUT = Path("out/bench_capture")


def ms(samples: list[float]) -> dict:
    s = sorted(samples)
    return {"median_ms": round(1000 * statistics.median(s), 2),
            "p90_ms": round(1000 * s[min(len(s) - 1, int(0.9 * len(s)))], 2),
            "n": len(s)}


def cpu_timed(fn, *args):
    t = time.thread_time()
    out = fn(*args)
    return out, time.thread_time() - t


def decode_cost(path: Path, repeat: int) -> dict:
    rec = open_recording(path)
    wall, cpu = [], []
    for _ in range(repeat):
        it = rec.frames()
        while True:
            t, c = time.perf_counter(), time.thread_time()
            f = next(it, None)
            if f is None:
                break
            wall.append(time.perf_counter() - t)
            cpu.append(time.thread_time() - c)
    out = {"layout": rec.layout, "frames": len(rec), "decode": ms(wall), "decode_cpu": ms(cpu)}
    if rec.layout == "fakenect":
        parts: dict[str, list[float]] = {"read_ppm": [], "read_pgm16_le": [], "raw_to_metres": [],
                                         "register_depth": []}
        c = rec.calibration
        names = [s.strip() for s in (path / "INDEX.txt").read_text().splitlines() if s.strip()]
        for _ in range(repeat):
            for name in names:
                if name.startswith("r-"):
                    parts["read_ppm"].append(cpu_timed(read_ppm, path / name, 640, 480)[1])
                elif name.startswith("d-"):
                    raw, dt = cpu_timed(read_pgm16_le, path / name, 640, 480)
                    m, dm = cpu_timed(raw_to_metres, raw)
                    _, dr = cpu_timed(register_depth, m, c.depth, c.color, c.depth_to_color)
                    parts["read_pgm16_le"].append(dt)
                    parts["raw_to_metres"].append(dm)
                    parts["register_depth"].append(dr)
        out["parts"] = {k: ms(v) for k, v in parts.items()}
    return out


def consumer_read_cost(path: Path) -> dict:
    rec = open_recording(path)
    ts = rec.timestamps()
    period = statistics.median([b - a for a, b in zip(ts, ts[1:])]) if len(ts) > 1 else 1 / 30
    reads = []
    with FilesSource(path, realtime=True) as cam:
        while True:
            time.sleep(period)  # a decoded frame is waiting (or was overtaken by a newer one)
            try:
                _, dt = cpu_timed(cam.read, 5.0)
            except EndOfStream:
                break
            reads.append(dt)
        st = cam.stats()
    return {"read": ms(reads), "delivered": st.delivered, "dropped": st.dropped}


def ensure_recordings(frames: int) -> list[Path]:
    out = []
    for layout in ("tum", "fakenect"):
        p = OUT / layout
        if not (p / ("rgb.txt" if layout == "tum" else "INDEX.txt")).is_file():
            subprocess.run([sys.executable, "-m", "kinect_nav", "synth", str(p), "--frames", str(frames),
                            "--layout", layout, "--seed", "1"], check=True)
        out.append(p)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="*", type=Path)
    ap.add_argument("--frames", type=int, default=30, help="frames to render when no recording is given")
    ap.add_argument("--repeat", type=int, default=3, help="passes over each recording for the decode figures")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    recs = args.recordings or ensure_recordings(args.frames)
    results = {"machine": describe(), "recordings": {}}
    for p in recs:
        r = decode_cost(p, args.repeat)
        r.update(consumer_read_cost(p))
        results["recordings"][str(p)] = r
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(results["machine"])
    for p, r in results["recordings"].items():
        d, dc, rd = r["decode"], r["decode_cpu"], r["read"]
        print(f"{p} ({r['layout']}, {r['frames']} frames)")
        print(f"    decode per frame  {d['median_ms']:7.2f} ms median  {d['p90_ms']:7.2f} ms p90 (wall)")
        print(f"    decode per frame  {dc['median_ms']:7.2f} ms median  {dc['p90_ms']:7.2f} ms p90 (CPU)")
        for k, v in r.get("parts", {}).items():
            print(f"      {k:15s} {v['median_ms']:7.2f} ms median  {v['p90_ms']:7.2f} ms p90 (CPU)")
        print(f"    consumer read()   {rd['median_ms']:7.2f} ms median  {rd['p90_ms']:7.2f} ms p90 (CPU; realtime, "
              f"{r['delivered']} delivered, {r['dropped']} dropped)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
