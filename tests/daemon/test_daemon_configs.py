"""config/bench.yaml and config/robot.yaml: valid, and what the bench and the robot need."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

from kinect_nav.config import describe, load_config

ROOT = Path(__file__).resolve().parents[2]


def _leaves(d, prefix=""):
    for k, v in d.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            yield from _leaves(v, path)
        else:
            yield path, v


def test_daemon_configs_pass_config_check():
    for name in ("bench.yaml", "robot.yaml"):
        proc = subprocess.run([sys.executable, "-m", "kinect_nav", "config", "check", str(ROOT / "config" / name)],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stdout + proc.stderr


def test_daemon_robot_config_only_differs_from_the_defaults():
    defaults = {k: v for k, v, _ in describe()}
    raw = dict(_leaves(yaml.safe_load((ROOT / "config" / "robot.yaml").read_text())))
    assert raw == {"capture.backend": "freenect", "capture.calibration": "/etc/kinect-nav/calibration.yaml",
                   "serial.port": "/dev/motor-controller"}
    assert all(defaults[k] != v for k, v in raw.items())


def test_daemon_bench_config_is_a_looping_real_time_replay():
    cfg = load_config(ROOT / "config" / "bench.yaml")
    assert cfg.capture.backend == "files" and cfg.capture.realtime and cfg.capture.loop
    assert cfg.capture.path == "demo/drive"
