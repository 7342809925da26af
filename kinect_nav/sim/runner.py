"""``kinect-nav sim``: one closed-loop run of the real daemon against the simulated robot.

:func:`run_sim` starts, in this process, the mock controller on a pty with a
:class:`~.motion.Unicycle` motion model and the lock-step clock
(:class:`~.clock.LockStepClock`) on a Unix socket; writes the world
(``world.json``) and the daemon's configuration (``daemon.yaml``: the caller's
configuration with ``capture.backend: sim`` and ``serial.port`` the pty); runs
``python -m kinect_nav run --config daemon.yaml`` as a child process (the
unchanged daemon; with ``--mcap run.mcap`` when that option exists); and when
the daemon has exited at the end of the run, writes into OUTDIR:

* ``report.json``: the measures (:func:`~.report.measure`) and the run's set-up;
* ``trajectory.jsonl``: one line per frame step (simulated time, pose, speed,
  the command in effect);
* ``trajectory.png``: the top-down picture (:func:`~.report.draw`);
* ``controller.jsonl``: every packet the controller received (firmware_io.mock's log);
* ``daemon.log``: the daemon's stderr; ``run.mcap`` where telemetry exists.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

from firmware_io.mock import MockController
from kinect_nav.config import Config, dump_yaml
from kinect_nav.errors import SimError
from kinect_nav.sim.clock import LockStepClock
from kinect_nav.sim.motion import RobotPose, SteeringLaw, Unicycle
from kinect_nav.sim.report import Footprint, draw, measure
from kinect_nav.sim.world import SimWorld, world_from_config

log = logging.getLogger(__name__)

#: how long the daemon may take to exit once the run is over
EXIT_GRACE_S = 30.0


def daemon_supports(option: str) -> bool:
    """Whether ``kinect-nav run`` has ``option`` (e.g. --mcap, added by the telemetry work)."""
    try:
        out = subprocess.run([sys.executable, "-m", "kinect_nav", "run", "--help"], capture_output=True,
                             text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return False
    return option in out


def run_sim(config: Config, outdir: str | Path, world: Optional[SimWorld] = None, mcap: bool = True,
            title: str = "") -> dict:
    """Run the daemon down one simulated row (see the module docstring); returns the report."""
    sim = config.capture.sim
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimError(f"{out}: cannot create ({exc})") from exc
    world = world or world_from_config(sim)
    world.save(out / "world.json")
    law = SteeringLaw.from_config(sim)
    footprint = Footprint.from_config(sim)
    model = Unicycle(law, RobotPose(world.start_x, world.start_y, world.start_yaw_rad), lockstep=True,
                     pivot_behind_m=sim.pivot_behind_camera_m)
    length = max(0.1, world.goal_y - world.start_y)
    time_limit = max(10.0, 2.0 * length / max(law.speed_m_s, 0.05) + 10.0)
    sockdir = tempfile.mkdtemp(prefix="kinect-nav-sim-")   # a short path: Unix socket names are limited
    mock = MockController(log_path=str(out / "controller.jsonl"), motion=model, keep_records=False)

    def host_seen() -> bool:
        snap = mock.snapshot()
        return snap["PING"] + snap["DRIVE"] + snap["STOP"] > 0

    clock = LockStepClock(str(Path(sockdir) / "clock.sock"), model, world, sim.fps, footprint,
                          sim.step_timeout_s, sim.end_after_stop_s, time_limit, host_seen)
    proc = None
    t0 = time.monotonic()
    try:
        mock.start()
        clock.start()
        dcfg = config.replace(
            capture=dataclasses.replace(config.capture, backend="sim", sim=dataclasses.replace(
                sim, world=str((out / "world.json").resolve()), socket=clock.path)),
            serial=dataclasses.replace(config.serial, port=mock.path, exclusive=False))
        (out / "daemon.yaml").write_text(dump_yaml(dcfg), encoding="utf-8")
        cmd = [sys.executable, "-m", "kinect_nav", "run", "--config", str(out / "daemon.yaml")]
        mcap_path = None
        if mcap and daemon_supports("--mcap"):
            mcap_path = out / "run.mcap"
            cmd += ["--mcap", str(mcap_path)]
        with open(out / "daemon.log", "w", encoding="utf-8") as logf:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=logf, stderr=subprocess.STDOUT)
            rc = _wait(proc, clock)
        proc = None
    except OSError as exc:
        raise SimError(f"cannot run the daemon: {exc}") from exc
    finally:
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
        clock.close()
        mock.stop()
        shutil.rmtree(sockdir, ignore_errors=True)
    wall = time.monotonic() - t0
    if rc != 0 or clock.end is None:
        tail = _tail(out / "daemon.log")
        raise SimError(f"the daemon exited with status {rc} before the run was over ({tail}); see {out}/daemon.log")
    samples = clock.samples
    dt = 1.0 / sim.fps
    report = measure(samples, world, footprint, dt, clock.end)
    report.update({
        "scenario": world.name, "seed": world.seed, "row_end": world.row_end,
        "start": {"offset_m": world.start_x, "yaw_deg": round(math.degrees(world.start_yaw_rad), 3)},
        "fps": sim.fps, "image": [sim.width, sim.height], "steering_law": dataclasses.asdict(law),
        "footprint": dataclasses.asdict(footprint), "missed_commands": clock.missed_commands,
        "failsafe_trips_sim": model.failsafe_trips, "failsafe_trips_wall": model.wall_failsafes,
        "controller": {k: v for k, v in mock.snapshot().items() if isinstance(v, int)},
        "wall_time_s": round(wall, 1), "mcap": str(mcap_path) if mcap_path and mcap_path.exists() else None,
    })
    with open(out / "trajectory.jsonl", "w", encoding="utf-8") as f:
        for s in samples:
            f.write(json.dumps({k: (round(v, 6) if isinstance(v, float) else v) for k, v in s.items()}) + "\n")
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    draw(samples, world, footprint, str(out / "trajectory.png"), title or f"{world.name} seed {world.seed}")
    return report


def _wait(proc: subprocess.Popen, clock: LockStepClock) -> int:
    """The daemon's exit status; it ends by itself at the end of the run (EndOfStream)."""
    over_at = None
    while True:
        try:
            return proc.wait(0.2)
        except subprocess.TimeoutExpired:
            pass
        if clock.finished.is_set():
            over_at = over_at or time.monotonic()
            if time.monotonic() - over_at > EXIT_GRACE_S:
                log.warning("the daemon did not exit after the run: terminating it")
                proc.terminate()
                return proc.wait(10)


def _tail(path: Path) -> str:
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8", errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "no log"
    return lines[-1][:200] if lines else "no output"


def summary_line(r: dict) -> str:
    """One line for a terminal: the headline measures of a report."""
    def f(d, k):
        v = d.get(k)
        return "-" if v is None else f"{v:.1f}"
    s = r.get("cross_track_steady_cm", {})
    line = (f"{r.get('scenario')} seed {r.get('seed')}: {r['distance_made_good_m']:.2f} m made good in "
            f"{r['sim_time_s']:.1f} s ({r['end']}); cross-track after 2 m mean {f(s, 'mean')} p95 {f(s, 'p95')} "
            f"max {f(s, 'max')} cm; stops {r['stops']} (longest {r['longest_stop_s']:.1f} s); "
            f"collisions {r['collisions']}")
    if r.get("row_end"):
        line += f"; stopped before the wall: {'yes' if r.get('stopped_before_wall') else 'NO'} " \
                f"({r.get('wall_clearance_m', 0):.2f} m)"
    return line
