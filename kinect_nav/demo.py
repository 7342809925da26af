"""``make run``: the bench demo, the whole robot minus its wheels, in about half a minute.

1. generates, once, a short synthetic greenhouse drive into ``demo/drive`` (the renderer of
   ``kinect-nav synth``, scenario ``drive``: 2 s of driving, every other frame of the 30 fps
   drive, i.e. 30 frames at 15 fps, rendered in one process per free CPU, at most 4), which the
   daemon loops; a second ``make run`` uses it at once;
2. starts the mock motor controller on a pseudo-terminal (``kinect-nav
   mock-controller --pty --log demo/controller.jsonl``), while the drive is rendered;
3. runs the navigation daemon against it in real time for about 20 s
   (``kinect-nav run --config config/bench.yaml``, the recording looping),
   showing its status lines as they come;
4. stops it with SIGTERM (the controller must see STOP(shutdown)), then the controller;
5. summarises what the controller received: DRIVE count and rate, heading and
   offset ranges, STOPs by reason, state changes, failsafe trips;
6. writes what the robot saw: ``demo/debug.avi`` (MJPG) and ``demo/demo_frame.png``,
   the colour image with the detected corridor edges and the steering command.

Exits non-zero when any step failed.  ``python -m kinect_nav.demo --help`` for options.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

from firmware_io.protocol import ControllerState, StopReason, state_label, stop_label
from kinect_nav.side import Side

ROOT = Path(__file__).resolve().parents[1]
#: frames of the demo drive, and every how many frames of the 30 fps `drive` scenario one is
#: kept: 2 s of driving at 15 fps, looped by the daemon (``capture.loop``).  Rendering is most of
#: a fresh clone's wait (about 0.5 s of CPU per frame); the daemon's detector takes 33-50 ms a
#: frame on one core here (docs/performance.md), so it keeps up with 15 fps and not with 30.
#: 60 frames at 30 fps (the drive until this change) took 55-64 s on the loaded 2-core machine.
DRIVE_FRAMES = 30
DRIVE_EVERY = 2
#: scenario names to try, in order, for the drive (the first one `kinect-nav synth` offers wins)
PREFERRED_SCENARIOS = ("drive", "straight", "demo", "default")
#: the drive's frames are rendered in one process per free CPU, at most this many
MAX_RENDER_WORKERS = 4


class DemoError(Exception):
    pass


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "kinect_nav", *args]


def _say(text: str) -> None:
    print(f"[demo] {text}", flush=True)


def _is_recording(path: Path) -> bool:
    return (path / "rgb.txt").is_file() or (path / "INDEX.txt").is_file()


def _render_workers() -> int:
    """Processes to render the drive's frames in: one per CPU that is free (by the 1-minute load
    average), at least 1, at most ``MAX_RENDER_WORKERS``.  A worker process costs ~30 % more CPU
    than rendering here (its own imports and scene, the frames sent back), so on a busy machine,
    where the scheduler shares the CPU between sessions, it would only be slower; the files do not
    depend on it (docs/synth.md)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        cpus = os.cpu_count() or 1
    try:
        free = cpus - os.getloadavg()[0]
    except OSError:  # pragma: no cover - no load average
        free = cpus
    return max(1, min(cpus, MAX_RENDER_WORKERS, 1 + int(free)))


def ensure_drive(drive: Path, frames: int, scenario: Optional[str], workers: Optional[int] = None,
                 every: int = DRIVE_EVERY) -> bool:
    """Render the synthetic drive into ``drive`` unless a recording is already there (the cache);
    True when it was rendered now."""
    if _is_recording(drive):
        _say(f"using the cached drive {drive} (delete it to regenerate)")
        return False
    try:
        from kinect_nav.synth import scenarios as SC
        from kinect_nav.synth.suite import generate
    except ImportError as exc:  # pragma: no cover - synth is part of the package
        raise DemoError(f"the synthetic renderer (kinect_nav.synth) is not available: {exc}") from exc
    names = [s.name for s in SC.SCENARIOS]
    if scenario is None:
        scenario = next((s for s in PREFERRED_SCENARIOS if s in names), names[0])
    elif scenario not in names:
        raise DemoError(f"synth has no scenario {scenario!r} (it has: {', '.join(names)})")
    workers = _render_workers() if workers is None else max(1, int(workers))
    tmp = drive.with_name(drive.name + ".partial")
    if tmp.exists():
        import shutil

        shutil.rmtree(tmp)
    fps = 30.0 / every
    _say(f"generating a synthetic greenhouse drive: scenario {scenario!r}, {frames} frames at {fps:g} fps "
         f"({frames / fps:.1f} s), {workers} process{'es' if workers > 1 else ''} (once) ...")
    t0 = time.monotonic()
    step = max(1, frames // 4)

    def progress(done: int, total: int) -> None:
        if done % step == 0 and done < total:
            _say(f"  {done}/{total} frames ({time.monotonic() - t0:.0f} s)")

    try:
        generate(tmp, scenario, frames=frames, workers=workers, progress=progress, every=every)
    except Exception as exc:  # KinectNavError or a renderer bug: one line, the demo fails
        raise DemoError(f"generating the drive failed: {exc}") from exc
    tmp.rename(drive)
    _say(f"  done in {time.monotonic() - t0:.0f} s -> {drive}")
    return True


class _Echo(threading.Thread):
    """Echoes the daemon's stderr lines as they come (and keeps them)."""

    def __init__(self, stream, prefix: str):
        super().__init__(daemon=True)
        self.stream = stream
        self.prefix = prefix
        self.lines: list[str] = []

    def run(self) -> None:
        for line in self.stream:
            line = line.rstrip("\n")
            self.lines.append(line)
            print(f"{self.prefix}{line}", flush=True)


def spawn_controller(log_path: Path) -> subprocess.Popen:
    """Start the mock controller (it opens its pty while the drive is rendered)."""
    return subprocess.Popen(_cli("mock-controller", "--pty", "--log", str(log_path)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def controller_port(proc: subprocess.Popen) -> str:
    """The pty path the controller announces (``PTY /dev/pts/N``)."""
    line = proc.stdout.readline().strip()
    if not line.startswith("PTY "):
        proc.kill()
        raise DemoError(f"the mock controller did not start: {line or proc.stderr.read().strip()}")
    return line.split(" ", 1)[1]


def start_controller(log_path: Path) -> tuple[subprocess.Popen, str]:
    proc = spawn_controller(log_path)
    return proc, controller_port(proc)


class _FirstDrive:
    """Watches the controller's JSON-lines log for its first DRIVE record (polled)."""

    def __init__(self, log_path: Path):
        self.path = log_path
        self.pos = 0
        self.buf = ""
        self.seen = False

    def poll(self) -> bool:
        """True once a DRIVE record has been logged."""
        if self.seen:
            return True
        try:
            with open(self.path, encoding="utf-8", errors="replace") as f:
                f.seek(self.pos)
                chunk = f.read()
                self.pos = f.tell()
        except FileNotFoundError:
            return False
        lines = (self.buf + chunk).split("\n")
        self.buf = lines.pop()      # an unfinished last line
        for ln in lines:
            try:
                if json.loads(ln).get("type") == "DRIVE":
                    self.seen = True
                    break
            except (json.JSONDecodeError, AttributeError):
                pass
        return self.seen


def summarise(log_path: Path) -> tuple[list[str], list[str]]:
    """(summary lines, problems) from the controller's JSON-lines log."""
    recs = []
    for line in log_path.read_text().splitlines():
        try:
            recs.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    counts = collections.Counter(r.get("type") for r in recs)
    drives = [r for r in recs if r.get("type") == "DRIVE"]
    stops = [r for r in recs if r.get("type") == "STOP"]
    cmds = [r for r in recs if r.get("type") in ("DRIVE", "STOP")]
    states = [r for r in recs if r.get("type") == "STATE"]
    out = [f"packets received: DRIVE {counts['DRIVE']}, STOP {counts['STOP']}, PING {counts['PING']}, "
           f"bad {counts['BAD']}"]
    problems = []
    if len(cmds) >= 2:
        span = cmds[-1]["t"] - cmds[0]["t"]
        if span > 0:
            out.append(f"command rate: {(len(cmds) - 1) / span:.1f} per second (one DRIVE or STOP per frame) "
                       f"over {span:.1f} s")
    if drives:
        h = [d["heading_mrad"] for d in drives]
        o = [d["offset_mm"] for d in drives]
        v = [d["speed_limit_mm_s"] for d in drives]
        out.append(f"DRIVE heading {min(h)}..{max(h)} mrad, offset {min(o)}..{max(o)} mm, "
                   f"speed limit {min(v)}..{max(v)} mm/s")
    by_reason = collections.Counter(stop_label(s.get("reason")) for s in stops)
    out.append("STOP by reason: " + (", ".join(f"{k} {n}" for k, n in by_reason.most_common()) or "none"))
    trans = collections.Counter(f"{state_label(s.get('from'))} -> {state_label(s.get('to'))}" for s in states)
    out.append("controller state changes: " + (", ".join(f"{k} x{n}" for k, n in trans.items()) or "none"))
    failsafes = sum(1 for s in states if s.get("to") == ControllerState.FAILSAFE)
    out.append(f"failsafe trips (state {ControllerState.FAILSAFE.value}): {failsafes}")
    if not cmds:
        problems.append("the controller received no DRIVE or STOP")
    if not drives:
        problems.append("the controller received no DRIVE (the corridor was never detected)")
    if not stops or stops[-1].get("reason") != StopReason.SHUTDOWN or (cmds and cmds[-1] is not stops[-1]):
        problems.append("the last command was not STOP(shutdown)")
    if failsafes:
        problems.append(f"the controller's failsafe tripped {failsafes} time(s) while the daemon was running")
    return out, problems


def _live_args() -> list[str]:
    """``--live 127.0.0.1:PORT`` on a free loopback port when the ``foxglove`` extra is installed
    (the daemon prints the ws:// URL to open in Foxglove, docs/telemetry.md); else nothing."""
    import importlib.util
    import socket

    if importlib.util.find_spec("foxglove") is None:
        return []
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return ["--live", f"127.0.0.1:{port}"]


def run_daemon(drive: Path, port: str, seconds: float, config: Path, log_path: Optional[Path] = None,
               t_start: Optional[float] = None) -> tuple[int, list[str]]:
    """Run the daemon for ``seconds``; with ``log_path`` say when the controller logs its first
    DRIVE (``t_start``: the demo's start, time.monotonic())."""
    cmd = _cli("run", "--config", str(config), "--set", f"capture.path={drive}", "--set", f"serial.port={port}",
               "--set", "capture.realtime=true", "--set", "capture.loop=true", *_live_args())
    _say("starting: " + " ".join(["kinect-nav", *cmd[3:]]))
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "JOURNAL_STREAM")}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    echo = _Echo(proc.stderr, "  daemon | ")
    echo.start()
    t_daemon = time.monotonic()
    deadline = t_daemon + seconds
    first = _FirstDrive(log_path) if log_path is not None else None
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
        if first is not None and not first.seen and first.poll():
            now = time.monotonic()
            since = f"{now - t_start:.1f} s after the demo started, " if t_start is not None else ""
            _say(f"first DRIVE at the controller: {since}{now - t_daemon:.1f} s after the daemon started")
    if proc.poll() is not None:
        echo.join(5)
        raise DemoError(f"the daemon exited early with status {proc.returncode}")
    _say("SIGTERM to the daemon")
    proc.send_signal(signal.SIGTERM)
    try:
        rc = proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise DemoError("the daemon did not exit within 20 s of SIGTERM")
    echo.join(5)
    return rc, echo.lines


# --------------------------------------------------------------------------- what the robot saw

def _overlay(color_rgb, result):
    """BGR picture: colour image, left edge red, right edge blue, the command written on it."""
    import cv2
    import numpy as np

    img = cv2.cvtColor(color_rgb, cv2.COLOR_RGB2BGR)
    edges = result.edges
    if edges is not None and edges.shape[:2] == img.shape[:2]:
        kernel = np.ones((3, 3), np.uint8)
        left = cv2.dilate((edges == Side.LEFT.label).astype(np.uint8), kernel) > 0
        right = cv2.dilate((edges == Side.RIGHT.label).astype(np.uint8), kernel) > 0
        img[left] = (40, 40, 255)
        img[right] = (255, 80, 40)
    h, w = img.shape[:2]
    if result.detected and result.heading_rad is not None:
        import math

        # the commanded direction: positive heading = toward the robot's left
        cx, cy, length = w // 2, h - 10, h // 3
        ang = float(result.heading_rad)
        tip = (int(cx - length * math.sin(ang)), int(cy - length * math.cos(ang)))
        cv2.arrowedLine(img, (cx, cy), tip, (0, 255, 255), 3, tipLength=0.15)
        text = (f"DRIVE heading {result.heading_rad * 1000:+.0f} mrad  offset {result.offset_m * 1000:+.0f} mm  "
                f"conf {result.confidence:.2f}")
    else:
        text = f"STOP  (not detected, conf {result.confidence:.2f})"
    cv2.rectangle(img, (0, 0), (w, 26), (0, 0, 0), -1)
    cv2.putText(img, f"frame {result.index}  {text}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _recording_fps(rec) -> float:
    """The recording's frame rate from its timestamps (30 when it cannot tell)."""
    import statistics

    ts = list(rec.timestamps())
    gaps = [b - a for a, b in zip(ts, ts[1:]) if b > a]
    return round(1.0 / statistics.median(gaps), 3) if gaps else 30.0


def write_debug_video(drive: Path, out_dir: Path, config: Path, max_frames: int = 150) -> Optional[Path]:
    """demo/debug.avi (MJPG, every frame up to max_frames) and demo/demo_frame.png (a detected one)."""
    import cv2

    from kinect_nav.config import load_config
    from kinect_nav.pipeline import Pipeline
    from kinect_nav.recordings import open_recording

    cfg = load_config(config, [f"capture.path={drive}"])
    rec = open_recording(drive)
    pipe = Pipeline(cfg, rec.calibration)
    video_path = out_dir / "debug.avi"
    writer = None
    first_detected = later_detected = last = None
    n = 0
    for frame in rec:
        if n >= max_frames:
            break
        n += 1
        result = pipe.process(frame)
        if not frame.ok:
            continue
        img = _overlay(frame.color, result)
        if writer is None:
            fps = _recording_fps(rec)
            writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"MJPG"), fps,
                                     (img.shape[1], img.shape[0]))
            if not writer.isOpened():
                raise DemoError(f"cv2.VideoWriter cannot write {video_path} (MJPG)")
        writer.write(img)
        # the picture for docs: the first detected frame a third of the way in (else any detected one)
        if result.detected and (first_detected is None):
            first_detected = img
        if result.detected and later_detected is None and n >= min(len(rec), max_frames) // 3:
            later_detected = img
        last = img
    if writer is not None:
        writer.release()
    best = next((x for x in (later_detected, first_detected, last) if x is not None), None)
    if best is not None:
        cv2.imwrite(str(out_dir / "demo_frame.png"), best, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return video_path if writer is not None else None


# --------------------------------------------------------------------------- main

def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m kinect_nav.demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="how long the daemon drives (default 20)")
    ap.add_argument("--frames", type=int, default=DRIVE_FRAMES,
                    help=f"frames of the synthetic drive (default {DRIVE_FRAMES}, looped by the daemon)")
    ap.add_argument("--every", type=int, default=DRIVE_EVERY,
                    help=f"keep every N-th frame of the 30 fps drive (default {DRIVE_EVERY}: "
                         f"{30 / DRIVE_EVERY:g} fps, {DRIVE_FRAMES * DRIVE_EVERY / 30:g} s of driving; 1: 30 fps)")
    ap.add_argument("--scenario", default=None, help="synth scenario (default: the first of "
                    + ", ".join(PREFERRED_SCENARIOS) + " that synth offers)")
    ap.add_argument("--out", default=str(ROOT / "demo"), help="output directory (default demo/)")
    ap.add_argument("--config", default=str(ROOT / "config" / "bench.yaml"))
    ap.add_argument("--no-video", action="store_true", help="skip the debug video")
    ap.add_argument("--workers", type=int, default=None,
                    help=f"processes rendering the drive (default: one per free CPU, at most {MAX_RENDER_WORKERS})")
    args = ap.parse_args(argv)
    t_start = time.monotonic()
    if args.frames < 1 or args.every < 1 or (args.workers is not None and args.workers < 1):
        ap.error("--frames, --every and --workers must be at least 1")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    drive = out / "drive"
    log_path = out / "controller.jsonl"
    controller = None
    try:
        # the controller starts (and opens its pty) while the drive is rendered
        controller = spawn_controller(log_path)
        ensure_drive(drive, args.frames, args.scenario, args.workers, args.every)
        port = controller_port(controller)
        _say(f"mock motor controller on {port} (log {log_path})")
        rc, lines = run_daemon(drive, port, args.seconds, Path(args.config), log_path, t_start)
        time.sleep(0.3)  # the last ACK and STATE records
        controller.send_signal(signal.SIGTERM)
        controller.wait(10)
        ctl_err = controller.stderr.read().strip()
        controller = None
        _say("the controller: " + (ctl_err.splitlines()[-1] if ctl_err else "(no summary)"))
        summary, problems = summarise(log_path)
        _say("what the controller received:")
        for s in summary:
            print(f"    {s}", flush=True)
        if rc != 0:
            problems.append(f"the daemon exited with status {rc} (expected 0 after SIGTERM)")
        if not any(" status " in f" {line} " for line in lines):
            problems.append("the daemon printed no status line")
        if not args.no_video:
            _say("rendering what the robot saw ...")
            video = write_debug_video(drive, out, Path(args.config))
            if video is None:
                problems.append("no debug video written")
            else:
                _say(f"  {video} and {out / 'demo_frame.png'}")
        if problems:
            for p in problems:
                _say(f"FAILED: {p}")
            return 1
        _say("OK")
        return 0
    except DemoError as exc:
        _say(f"FAILED: {exc}")
        return 1
    except KeyboardInterrupt:
        _say("interrupted")
        return 130
    finally:
        if controller is not None and controller.poll() is None:
            controller.send_signal(signal.SIGTERM)
            try:
                controller.wait(10)
            except subprocess.TimeoutExpired:
                controller.kill()


if __name__ == "__main__":
    sys.exit(main())
