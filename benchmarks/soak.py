#!/usr/bin/env python3
"""Soak benchmark of the navigation daemon (not a test): ``benchmarks/soak.py [--minutes M] [--fps F]``.

Runs the real daemon (``kinect-nav run``, a subprocess) on a looped recording
against the mock controller on a pseudo-terminal, with ``$NOTIFY_SOCKET`` and
``$WATCHDOG_USEC`` set as systemd would.  Without ``--fps`` the recording is
NOT paced (``capture.realtime false``: every frame as fast as the loop goes:
the endurance run of ``make soak``); with ``--fps F`` it is a camera at F
frames per second (``capture.realtime true``, the recording's timestamps
rescaled to F fps in a temporary copy), the newest frame winning.  Samples
every few seconds:

* the daemon's resident memory (VmRSS from /proc/PID/status);
* its status lines: fps, latency, the frame age at send of DRIVEs (``age_*``,
  from the frame's capture to its DRIVE handed to the link), DRIVEs later than
  1.5 frame periods (``late``), frames never processed (``drops``);
* the WATCHDOG=1 datagrams: a gap longer than the watchdog interval is a
  missed ping (systemd would have killed the service).

Reports RSS after warm-up vs at the end (target: growth <= 10 %), peak RSS
(target < 200 MB), missed watchdog pings (target: none), fps, and the frame
age at send: p50 (median of the status windows), p99 (median and worst
window), max, the share of DRIVEs within 1.5 frame periods and the share of
frames dropped (targets with ``--fps``, issue 11: every DRIVE within 1.5
periods, p99 <= 50 ms, <= 1 % dropped).  Exit status 1 when a target is missed.  The recording: ``--recording
DIR``, else demo/drive when ``make run`` made it, else a small analytic
corridor drive generated into a temporary directory.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from machine import describe  # noqa: E402  benchmarks/machine.py (this script's folder is on sys.path)

WATCHDOG_S = 2.0


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "kinect_nav", *args]


def make_recording(out: Path, frames: int = 60) -> Path:
    from kinect_nav.detect.simple_scene import SimpleScene, render
    from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
    from kinect_nav.recordings import TumWriter, default_calibration

    mount = Mount(0.6, 20.0, 0.0)
    w = TumWriter(out, default_calibration("tum", mount))
    for i in range(frames):
        scene = SimpleScene(heading_rad=0.1 * math.sin(i / 8.0), offset_m=0.1 * math.cos(i / 10.0), seed=i,
                            obstacle_y_m=1.3 if 40 <= i < 44 else None)
        rgb, depth, _ = render(scene, TUM_DEFAULT_INTRINSICS, mount)
        w.write(rgb, depth, 1000.0 + i / 30.0)
    if hasattr(w, "close"):
        w.close()
    return out


def retimed(rec: Path, out: Path, fps: float) -> Path:
    """A copy of the TUM recording ``rec`` whose timestamps step 1/``fps`` s (images linked, not copied)."""
    if not (rec / "rgb.txt").is_file():
        raise SystemExit(f"--fps needs a TUM recording (rgb.txt): {rec}")
    out.mkdir(parents=True)
    for entry in rec.iterdir():
        if entry.name not in ("rgb.txt", "depth.txt"):
            (out / entry.name).symlink_to(entry.resolve())
    stamps = [float(ln.split()[0]) for ln in (rec / "rgb.txt").read_text().splitlines()
              if ln.strip() and not ln.startswith("#")]
    gaps = sorted(b - a for a, b in zip(stamps, stamps[1:]) if b > a)
    scale = (1.0 / fps) / gaps[len(gaps) // 2] if gaps else 1.0
    t0 = stamps[0] if stamps else 0.0
    for name in ("rgb.txt", "depth.txt"):
        lines = []
        for ln in (rec / name).read_text().splitlines():
            if not ln.strip() or ln.startswith("#"):
                lines.append(ln)
                continue
            t, rest = ln.split(None, 1)
            lines.append(f"{t0 + (float(t) - t0) * scale:.6f} {rest}")
        (out / name).write_text("\n".join(lines) + "\n")
    return out


def rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None



def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="duration (default 60)")
    ap.add_argument("--warmup-minutes", type=float, default=None,
                    help="warm-up excluded from the growth figure (default: 10%% of the run, at most 5)")
    ap.add_argument("--recording", help="the looped recording (default: demo/drive, else a generated one)")
    ap.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period (default 5 s)")
    ap.add_argument("--fps", type=float, default=None,
                    help="pace the recording as a camera at this rate (default: not paced, as fast as possible)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a configuration override for the daemon (repeatable), e.g. daemon.min_confidence=0.6")
    args = ap.parse_args(argv)

    duration = args.minutes * 60.0
    warmup = (args.warmup_minutes * 60.0 if args.warmup_minutes is not None
              else min(300.0, 0.1 * duration))
    tmp = tempfile.TemporaryDirectory(prefix="kinect-nav-soak-")
    tmpd = Path(tmp.name)
    if args.recording:
        rec = Path(args.recording)
    elif (ROOT / "demo" / "drive" / "rgb.txt").is_file() or (ROOT / "demo" / "drive" / "INDEX.txt").is_file():
        rec = ROOT / "demo" / "drive"
    else:
        print("generating a 60-frame analytic corridor drive ...", flush=True)
        rec = make_recording(tmpd / "drive")

    if args.fps is not None:
        if not 1.0 <= args.fps <= 120.0:
            raise SystemExit(f"--fps must be in [1, 120], got {args.fps}")
        rec = retimed(rec, tmpd / "paced", args.fps)

    sock_path = tmpd / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(sock_path))
    sock.settimeout(0.2)
    pings: list[float] = []
    notify_other: list[str] = []
    stop_rx = threading.Event()

    def receive():
        while not stop_rx.is_set():
            try:
                data = sock.recv(65536).decode()
            except socket.timeout:
                continue
            except OSError:
                return
            now = time.monotonic()
            if "WATCHDOG=1" in data.split("\n"):
                pings.append(now)
            else:
                notify_other.append(data.strip())

    rx = threading.Thread(target=receive, daemon=True)
    rx.start()

    ctl = subprocess.Popen(_cli("mock-controller", "--pty"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    line = ctl.stdout.readline().strip()
    if not line.startswith("PTY "):
        print(f"the mock controller did not start: {line}", file=sys.stderr)
        return 1
    port = line.split(" ", 1)[1]
    env = dict(os.environ, NOTIFY_SOCKET=str(sock_path), WATCHDOG_USEC=str(int(WATCHDOG_S * 1e6)),
               PYTHONUNBUFFERED="1")
    env.pop("WATCHDOG_PID", None)
    cmd = _cli("run", "--config", str(ROOT / "config" / "bench.yaml"), "--set", f"capture.path={rec}",
               "--set", f"serial.port={port}",
           "--set", f"capture.realtime={'true' if args.fps is not None else 'false'}", "--set", "capture.loop=true",
               "--set", "daemon.status_interval_s=10")
    for kv in args.overrides:
        cmd += ["--set", kv]
    daemon = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    status_lines: list[tuple[float, str]] = []

    def read_stderr():
        for ln in daemon.stderr:
            if " status fps=" in ln:
                status_lines.append((time.monotonic(), ln.strip()))
            elif " ERROR " in ln or " WARNING " in ln:
                print("  daemon: " + ln.strip(), flush=True)

    er = threading.Thread(target=read_stderr, daemon=True)
    er.start()

    t0 = time.monotonic()
    samples: list[tuple[float, float]] = []
    pacing = f"paced at {args.fps:g} fps" if args.fps is not None else "not paced"
    print(f"soak: {args.minutes:g} min on {rec} ({pacing}, looping), warm-up {warmup / 60:.1f} min; "
          f"daemon pid {daemon.pid}", flush=True)
    next_report = t0 + 60.0
    failed_early = None
    try:
        while time.monotonic() - t0 < duration:
            time.sleep(args.sample_s)
            if daemon.poll() is not None:
                failed_early = f"the daemon exited early with status {daemon.returncode}"
                break
            r = rss_mb(daemon.pid)
            if r is not None:
                samples.append((time.monotonic() - t0, r))
            if time.monotonic() >= next_report:
                last = status_lines[-1][1] if status_lines else "(no status line yet)"
                print(f"  {(time.monotonic() - t0) / 60:5.1f} min  rss {r:.1f} MB  | {last.split('status ', 1)[-1]}",
                      flush=True)
                next_report += 60.0
    finally:
        if daemon.poll() is None:
            daemon.send_signal(signal.SIGTERM)
            try:
                rc = daemon.wait(30)
            except subprocess.TimeoutExpired:
                daemon.kill()
                rc = "killed"
        else:
            rc = daemon.returncode
        ctl.send_signal(signal.SIGTERM)
        try:
            ctl.wait(10)
        except subprocess.TimeoutExpired:
            ctl.kill()
        stop_rx.set()
        rx.join(2)
        er.join(2)
        sock.close()

    # ------------------------------------------------------------------ figures
    after = [r for t, r in samples if t >= warmup]
    rss_warm = statistics.median(after[: max(1, len(after) // 20)]) if after else None
    rss_end = statistics.median(after[-max(1, len(after) // 20):]) if after else None
    growth = None if not (rss_warm and rss_end) else 100.0 * (rss_end - rss_warm) / rss_warm
    peak = max((r for _, r in samples), default=None)
    gaps = [b - a for a, b in zip(pings, pings[1:])]
    missed = sum(1 for g in gaps if g > WATCHDOG_S)
    late = [(round((pings[i] - t0) / 60.0, 2), round(g, 3)) for i, g in enumerate(gaps) if g > 0.75 * WATCHDOG_S]
    fps, p50, p99, a50, a99, amax, periods = [], [], [], [], [], [], []
    frames = drive = late_drives = drops = gc_full = 0
    gc_max: list[float] = []
    for _, ln in status_lines:
        kv = dict(re.findall(r"(\w+)=([^\s]+)", ln))
        try:
            fps.append(float(kv["fps"]))
            if kv.get("latency_p50_ms", "na") != "na":
                p50.append(float(kv["latency_p50_ms"]))
                p99.append(float(kv["latency_p99_ms"]))
            if kv.get("age_p50_ms", "na") != "na":
                a50.append(float(kv["age_p50_ms"]))
                a99.append(float(kv["age_p99_ms"]))
                amax.append(float(kv["age_max_ms"]))
            if kv.get("period_ms", "na") != "na":
                periods.append(float(kv["period_ms"]))
            frames = int(kv["frames"])
            drive = int(kv["drive"])
            late_drives = int(kv.get("late", 0))
            drops = int(kv.get("drops", 0))
            if kv.get("gc_max_ms", "na") != "na":
                gc_full += int(kv["gc_full"])
                gc_max.append(float(kv["gc_max_ms"]))
        except (KeyError, ValueError):
            pass
    # the first window holds the start-up (imports done, first frames): reported, not excluded
    drop_pct = 100.0 * drops / (frames + drops) if frames + drops else None
    in_time_pct = 100.0 * (drive - late_drives) / drive if drive else None
    elapsed = samples[-1][0] if samples else 0.0
    res = {
        "minutes": round(elapsed / 60.0, 2), "warmup_minutes": round(warmup / 60.0, 2),
        "recording": str(rec), "machine": describe(),
        "rss_after_warmup_mb": rss_warm, "rss_end_mb": rss_end, "rss_growth_pct": growth, "rss_peak_mb": peak,
        "watchdog_interval_s": WATCHDOG_S, "watchdog_pings": len(pings),
        "watchdog_max_gap_s": max(gaps) if gaps else None, "watchdog_missed": missed,
        "watchdog_late_gaps": late,  # (minute of the run, gap in s) for gaps > 0.75 of the interval
        "frames": frames, "drive": drive, "fps_mean": statistics.fmean(fps) if fps else None,
        "latency_p50_ms_median": statistics.median(p50) if p50 else None,
        "latency_p99_ms_max": max(p99) if p99 else None,
        "latency_p99_ms_median": statistics.median(p99) if p99 else None,
        "fps_paced": args.fps, "frame_period_ms_median": statistics.median(periods) if periods else None,
        "age_p50_ms_median": statistics.median(a50) if a50 else None,
        "age_p99_ms_median": statistics.median(a99) if a99 else None,
        "age_p99_ms_worst_window": max(a99) if a99 else None,
        "age_max_ms": max(amax) if amax else None,
        "drives_late": late_drives, "drives_within_1_5_periods_pct": in_time_pct,
        "frames_dropped": drops, "dropped_pct": drop_pct,
        "gc_full_collections": gc_full, "gc_max_pause_ms": max(gc_max) if gc_max else None,
        "overrides": args.overrides,
        "daemon_exit": rc,
    }

    def f(v, d=1):
        return "n/a" if v is None else f"{v:.{d}f}"

    print(f"\nsoak result ({res['minutes']} min, {res['machine']}):")
    print(f"  RSS after warm-up {f(rss_warm)} MB, at the end {f(rss_end)} MB: growth {f(growth)} % (target <= 10 %)")
    print(f"  RSS peak {f(peak)} MB (target < 200 MB)")
    print(f"  watchdog: {len(pings)} pings, longest gap {f(res['watchdog_max_gap_s'], 2)} s for a "
          f"{WATCHDOG_S:g} s interval, missed {missed} (target 0)")
    if late:
        print("  gaps over 0.75 of the interval (minute, seconds): " + ", ".join(f"{m} min {g} s" for m, g in late))
    print(f"  {frames} frames, {drive} DRIVE, {f(res['fps_mean'])} fps mean; latency p50 {f(res['latency_p50_ms_median'])} ms "
          f"(median of 10 s windows), p99 {f(res['latency_p99_ms_median'])} ms median / "
          f"{f(res['latency_p99_ms_max'])} ms worst window")
    print(f"  frame age at send (DRIVE): p50 {f(res['age_p50_ms_median'])} ms (median of windows), "
          f"p99 {f(res['age_p99_ms_median'])} ms median / {f(res['age_p99_ms_worst_window'])} ms worst window, "
          f"max {f(res['age_max_ms'])} ms; frame period {f(res['frame_period_ms_median'])} ms")
    print(f"  DRIVEs within 1.5 frame periods: {f(in_time_pct, 2)} % ({late_drives} late of {drive}); "
          f"frames dropped: {drops} of {frames + drops} ({f(drop_pct, 2)} %)")
    print(f"  garbage collector: {gc_full} full collections, longest pause {f(res['gc_max_pause_ms'])} ms"
          + (f"; overrides {' '.join(args.overrides)}" if args.overrides else ""))
    print(f"  daemon exit status after SIGTERM: {rc}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    ok = (failed_early is None and rc == 0 and missed == 0 and peak is not None and peak < 200
          and growth is not None and growth <= 10.0)
    if args.fps is not None:  # the real-time targets (issue 11)
        ok = ok and late_drives == 0 and (res["age_p99_ms_worst_window"] or math.inf) <= 50.0 \
            and drop_pct is not None and drop_pct <= 1.0
    if failed_early:
        print(f"FAILED: {failed_early}")
    print("OK" if ok else "TARGET MISSED")
    tmp.cleanup()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
