"""What telemetry costs the frame loop: per frame at 30 fps with one live client, and MCAP bytes per minute.

    python benchmarks/bench_telemetry.py RECORDING [--seconds 20] [--depth]

The recording's frames are loaded once; then the pipeline runs on them paced at
30 fps for ``--seconds``, first without telemetry, then with the MCAP file and the
live server, one plain Foxglove WebSocket client subscribed to every channel and
reading all the time.  Reported: the detection time per frame (median, p99) in
both runs, the process CPU time per frame in both (the difference is telemetry's
whole cost: the caller's enqueue, the encoder thread, the server, the client's
socket), the caller's enqueue time, the encoder's time per frame, frames dropped,
and the MCAP size per minute of driving.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "telemetry"))

from benchmarks.machine import describe  # noqa: E402
from kinect_nav.config import load_config  # noqa: E402
from kinect_nav.pipeline import Pipeline  # noqa: E402
from kinect_nav.recordings import open_recording  # noqa: E402

FPS = 30.0


def _reader(port: int, stop: threading.Event, counts: dict) -> None:
    from ws_client import FoxgloveClient

    c = FoxgloveClient("127.0.0.1", port)
    topics = c.wait_for_topics(["/camera/color/compressed", "/corridor/overlay", "/corridor/estimate"])
    c.subscribe(list(topics.values()))
    c.sock.settimeout(0.5)
    while not stop.is_set():
        try:
            op = c.recv()
        except (TimeoutError, OSError):
            continue
        if op[0] == "message":
            counts["messages"] += 1
            counts["bytes"] += len(op[3])
    c.close()


def run(frames, calib, cfg, seconds: float, tele=None) -> dict:
    pipe = Pipeline(cfg, calib)
    n = int(seconds * FPS)
    det_ms, put_us = [], []
    cpu0, t0 = time.process_time(), time.monotonic()
    for i in range(n):
        due = t0 + i / FPS
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        frame = frames[i % len(frames)]
        res = pipe.process(frame)
        det_ms.append(res.ms)
        if tele is not None:
            a = time.perf_counter()
            tele.frame(frame, res, calib, log_time_ns=int((1e9 * i) / FPS))
            put_us.append((time.perf_counter() - a) * 1e6)
    cpu = time.process_time() - cpu0
    late = max(0.0, time.monotonic() - (t0 + n / FPS))
    return {"n": n, "det_p50": float(np.median(det_ms)), "det_p99": float(np.percentile(det_ms, 99)),
            "cpu_ms_per_frame": 1e3 * cpu / n, "put_us_p50": float(np.median(put_us)) if put_us else None,
            "put_us_p99": float(np.percentile(put_us, 99)) if put_us else None, "late_s": late}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--depth", action="store_true", help="also publish /camera/depth")
    args = ap.parse_args()
    import cv2

    cv2.setNumThreads(1)
    from kinect_nav.telemetry.publisher import Telemetry

    cfg = load_config()
    rec = open_recording(args.recording)
    frames = [f for f in rec if f.ok]
    calib = rec.calibration
    print(f"machine: {describe()}")
    print(f"recording: {args.recording} ({len(frames)} frames {calib.color.width}x{calib.color.height}), "
          f"{args.seconds:.0f} s at {FPS:.0f} fps per run, depth channel {'on' if args.depth else 'off'}")
    base = run(frames, calib, cfg, args.seconds)
    with tempfile.TemporaryDirectory() as tmp:
        mcap = Path(tmp) / "bench.mcap"
        tcfg = dataclasses.replace(cfg.telemetry, mcap=str(mcap), live="127.0.0.1:0", depth=args.depth)
        tele = Telemetry(tcfg, daemon=True, calibration=calib, url_stream=sys.stdout)
        stop, counts = threading.Event(), {"messages": 0, "bytes": 0}
        client = threading.Thread(target=_reader, args=(tele.server.port, stop, counts), daemon=True)
        client.start()
        time.sleep(1.0)  # the client has subscribed
        with_t = run(frames, calib, cfg, args.seconds, tele)
        tele.close()
        stop.set()
        client.join(5)
        size = mcap.stat().st_size
        stats = tele.stats()
    for name, r in (("without telemetry", base), ("with MCAP + 1 live client", with_t)):
        extra = ""
        if r["put_us_p50"] is not None:
            extra = f", enqueue p50 {r['put_us_p50']:.0f} us p99 {r['put_us_p99']:.0f} us"
        print(f"{name}: detection p50 {r['det_p50']:.2f} ms p99 {r['det_p99']:.2f} ms, process CPU "
              f"{r['cpu_ms_per_frame']:.2f} ms/frame, behind schedule at the end {r['late_s']:.2f} s{extra}")
    print(f"added CPU per frame: {with_t['cpu_ms_per_frame'] - base['cpu_ms_per_frame']:.2f} ms; encoder "
          f"p50 {stats['encode_p50_ms']:.2f} ms/frame on its own thread; dropped {stats['dropped']} of "
          f"{stats['frames']}")
    print(f"client received {counts['messages']} messages, {counts['bytes'] / 1e6:.1f} MB")
    print(f"MCAP: {size / 1e6:.2f} MB for {with_t['n']} frames = {size / with_t['n'] * FPS * 60 / 1e6:.0f} MB "
          f"per minute at {FPS:.0f} fps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
