"""Helpers of the daemon's end-to-end tests: the real daemon, the real mock controller, real recordings.

Everything polls for a condition with a generous deadline (time.monotonic) rather
than sleeping a fixed time, so a loaded 2-core machine is slow, not flaky.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Optional

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
ENV_BASE = {k: v for k, v in os.environ.items()
            if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "JOURNAL_STREAM")}
ENV_BASE["PYTHONUNBUFFERED"] = "1"
ENV_BASE["PYTHONPATH"] = str(ROOT) + os.pathsep + ENV_BASE.get("PYTHONPATH", "")


def kinect_nav(*args: str) -> list[str]:
    return [PY, "-m", "kinect_nav", *args]


def wait_for(cond: Callable[[], object], timeout: float, what: str, step: float = 0.05):
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(step)


# --------------------------------------------------------------------------- recordings

SYNTH_SCENARIOS = ("straight", "drive", "demo", "default")


def is_shutdown_stop(r: dict) -> bool:
    """A STOP(3 = shutdown) packet record of the mock controller."""
    return r.get("type") == "STOP" and r.get("reason") == 3


def wait_for_shutdown_stop(ctl, timeout: float = 10.0) -> None:
    """Wait until the mock controller ``ctl`` has received STOP(shutdown)."""
    wait_for(lambda: any(is_shutdown_stop(r) for r in ctl.records()), timeout, "STOP(shutdown)")


def synth_scenarios() -> list[str]:
    """Scenario names `kinect-nav synth --list` offers, empty if it is not available."""
    proc = subprocess.run(kinect_nav("synth", "--list"), capture_output=True, text=True, env=ENV_BASE,
                          timeout=120)
    if proc.returncode != 0:
        return []
    return [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]


def make_recording(out: Path, frames: int, scenario: Optional[str] = None, extra: tuple = ()) -> Path:
    """A synthetic greenhouse drive from `kinect-nav synth` (the detector's own test scenes)."""
    names = synth_scenarios()
    if not names:
        import pytest

        pytest.skip("kinect-nav synth is not available yet (needed for a greenhouse recording)")
    if scenario is None:
        scenario = next((s for s in SYNTH_SCENARIOS if s in names), names[0])
    cmd = kinect_nav("synth", str(out), "--scenario", scenario, "--frames", str(frames), *extra)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV_BASE, timeout=600)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stderr}"
    return out


def replay(recording: Path, out: Path, config: Optional[Path] = None, overrides: tuple = ()) -> list[dict]:
    cmd = kinect_nav("replay", str(recording), "--jsonl", str(out))
    if config:
        cmd += ["--config", str(config)]
    for o in overrides:
        cmd += ["--set", o]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV_BASE, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return [json.loads(line) for line in out.read_text().splitlines() if line.strip()]


# --------------------------------------------------------------------------- processes

class MockController:
    """`kinect-nav mock-controller --pty` as a subprocess; its JSON-lines log is parsed on demand."""

    def __init__(self, log: Path, link: Optional[Path] = None, *extra: str):
        self.log_path = log
        cmd = kinect_nav("mock-controller", "--pty", "--log", str(log))
        if link is not None:
            cmd += ["--link", str(link)]
        cmd += list(extra)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=ENV_BASE)
        line = self.proc.stdout.readline().strip()
        assert line.startswith("PTY "), f"mock-controller said {line!r}: {self.proc.stderr.read()}"
        self.path = line.split(" ", 1)[1]
        if link is not None:
            assert self.proc.stdout.readline().startswith("LINK ")
            wait_for(lambda: os.path.islink(link), 10, "the controller's symlink")

    def records(self) -> list[dict]:
        try:
            text = self.log_path.read_text()
        except FileNotFoundError:
            return []
        out = []
        for line in text.splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:  # a line being written
                pass
        return out

    def commands(self) -> list[dict]:
        """DRIVE and STOP records, in arrival order (PINGs and others left out)."""
        return [r for r in self.records() if r.get("type") in ("DRIVE", "STOP") and not r.get("dropped")]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        for f in (self.proc.stdout, self.proc.stderr):
            if f:
                f.close()


class Daemon:
    """`kinect-nav run` as a subprocess, stderr to a file."""

    def __init__(self, workdir: Path, sets: list[str], config: Optional[Path] = None,
                 env_extra: Optional[dict] = None, name: str = "daemon"):
        self.stderr_path = workdir / f"{name}.stderr"
        cmd = kinect_nav("run")
        if config is not None:
            cmd += ["--config", str(config)]
        for s in sets:
            cmd += ["--set", s]
        env = dict(ENV_BASE)
        env.update(env_extra or {})
        self._err = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=self._err, env=env, cwd=workdir)

    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def terminate(self, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        finally:
            self._err.close()

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        finally:
            self._err.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self._err.close()


def bench_sets(recording: Path, port: str, realtime: bool, loop: bool, *more: str) -> list[str]:
    return [f"capture.path={recording}", f"serial.port={port}", f"capture.realtime={str(realtime).lower()}",
            f"capture.loop={str(loop).lower()}", "daemon.status_interval_s=0.5", *more]


BENCH = ROOT / "config" / "bench.yaml"


def have_synth() -> bool:
    return shutil.which(PY) is not None and bool(synth_scenarios())


# --------------------------------------------------------------------------- a small corridor drive

def simple_drive(out: Path, frames: int = 40, fps: float = 15.0, corrupt: tuple = (),
                 lost: tuple = (), gap_after: Optional[int] = None, gap_s: float = 0.0) -> Path:
    """A TUM recording of the detector's analytic corridor scene, the robot weaving gently.

    ``corrupt``: frame indices whose colour PNG is overwritten with garbage (bad frames);
    ``lost``: frame indices where an obstacle fills the corridor;
    ``gap_after``/``gap_s``: the frames after that index are recorded ``gap_s`` later (a stalled camera).
    Deterministic, about 0.1 s per frame to render.
    """
    import math

    from kinect_nav.detect.simple_scene import SimpleScene, render
    from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
    from kinect_nav.recordings import TumWriter, default_calibration

    mount = Mount(0.6, 20.0, 0.0)
    writer = TumWriter(out, default_calibration("tum", mount))
    for i in range(frames):
        scene = SimpleScene(heading_rad=0.1 * math.sin(i / 8.0), offset_m=0.1 * math.cos(i / 10.0), seed=i,
                            obstacle_y_m=1.3 if i in lost else None)
        rgb, depth, _ = render(scene, TUM_DEFAULT_INTRINSICS, mount)
        stamp = 1000.0 + i / fps + (gap_s if gap_after is not None and i > gap_after else 0.0)
        writer.write(rgb, depth, stamp)
    if hasattr(writer, "close"):
        writer.close()
    if corrupt:
        lines = [ln for ln in (out / "rgb.txt").read_text().splitlines() if ln and not ln.startswith("#")]
        for i in corrupt:
            name = lines[i].split()[1]
            (out / name).write_bytes(b"\x89PNG\r\n\x1a\n this is not a picture")
    return out


def expected_commands(replay_lines: list[dict], overrides: tuple = ()) -> list[tuple]:
    """What the daemon must send for each replay line: the policy applied to replay's output."""
    from types import SimpleNamespace

    from firmware_io import protocol as P
    from kinect_nav.config import load_config
    from kinect_nav.daemon.policy import DriveCommand, SafetyPolicy

    policy = SafetyPolicy(load_config(BENCH, list(overrides)).daemon)
    out = []
    for line in replay_lines:
        cmd = policy.decide(SimpleNamespace(**line))
        if isinstance(cmd, DriveCommand):
            d = P.Drive.from_floats(cmd.heading_rad, cmd.offset_m, cmd.speed_limit_mm_s, cmd.confidence,
                                    cmd.left_seen, cmd.right_seen)
            out.append(("DRIVE", d.heading_mrad, d.offset_mm, d.speed_limit_mm_s, d.confidence,
                        d.left_seen, d.right_seen))
        else:
            out.append(("STOP", cmd.reason))
    return out


def received_commands(records: list[dict]) -> list[tuple]:
    out = []
    for r in records:
        if r.get("type") == "DRIVE":
            out.append(("DRIVE", r["heading_mrad"], r["offset_mm"], r["speed_limit_mm_s"], r["confidence"],
                        r["left_seen"], r["right_seen"]))
        elif r.get("type") == "STOP":
            out.append(("STOP", r["reason"]))
    return out
