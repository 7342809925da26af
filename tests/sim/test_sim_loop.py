"""The whole loop: kinect-nav run (a child process) drives the simulated robot down a short row.

Small and slow on purpose (160x120 frames at 5 fps, 1 m): the bench itself is
``make drive-test``.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from kinect_nav.config import load_config
from kinect_nav.errors import ConfigError
from kinect_nav.sim.capture import SimSource
from kinect_nav.sim.report import RunEnd
from kinect_nav.sim.runner import run_sim

SHORT = ["capture.sim.width=160", "capture.sim.height=120", "capture.sim.fps=5", "capture.sim.row_length_m=1.0",
         "capture.sim.start_offset_m=0.05", "capture.sim.start_yaw_deg=3"]


def trajectory(path):
    return [json.loads(line) for line in open(path / "trajectory.jsonl", encoding="utf-8")]


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    cfg = load_config(None, SHORT)
    a, b = tmp_path_factory.mktemp("a"), tmp_path_factory.mktemp("b")
    return (run_sim(cfg, a, mcap=False), a), (run_sim(cfg, b, mcap=False), b)


def test_a_short_row_through_the_whole_loop(two_runs):
    (report, out), _ = two_runs
    assert report["end"] == RunEnd.GOAL and report["distance_made_good_m"] >= 1.0
    steps = trajectory(out)
    assert [s["step"] for s in steps] == list(range(len(steps)))
    assert [s["t"] for s in steps] == pytest.approx([k * 0.2 for k in range(len(steps))])
    # the controller received the daemon's DRIVE commands over the pty, and the robot followed them
    recs = [json.loads(line) for line in open(out / "controller.jsonl", encoding="utf-8")]
    drives = [r for r in recs if r["type"] == "DRIVE"]
    assert len(drives) >= 3 and report["controller"]["DRIVE"] == len(drives)
    assert any(s["command"] == "drive" and s["v"] > 0 for s in steps)
    assert recs[-1]["type"] in ("STOP", "STATE") and any(r["type"] == "STOP" and r["reason"] == 3 for r in recs)
    # it steered back toward the centre line from the offset, turned start
    assert abs(steps[-1]["x"]) < 0.05 and report["collisions"] == 0
    assert report["missed_commands"] == 0 and report["failsafe_trips_sim"] == 0
    assert (out / "trajectory.png").stat().st_size > 0


def test_same_seed_same_trajectory(two_runs):
    (_, a), (_, b) = two_runs
    assert trajectory(a) == trajectory(b)


def test_the_sim_backend_outside_kinect_nav_sim_is_a_configuration_mistake(tmp_path):
    with pytest.raises(ConfigError, match="capture.sim.world"):
        SimSource.from_config(load_config(None, ["capture.backend=sim"]))
    cfg = load_config(None, ["capture.backend=sim", f"capture.sim.world={tmp_path / 'w.json'}",
                             f"capture.sim.socket={tmp_path / 'none.sock'}"])
    with pytest.raises(ConfigError, match="no such socket"):
        SimSource.from_config(cfg)


def test_cli_refuses_a_negative_scenario_in_one_line(tmp_path):
    p = subprocess.run([sys.executable, "-m", "kinect_nav", "sim", str(tmp_path / "o"), "--scenario", "neg_cart"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "negative scenario" in p.stderr
