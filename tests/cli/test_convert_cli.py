"""`kinect-nav convert`: TUM -> ROS 2 bag -> TUM round trip, and the fakenect target."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from kinect_nav.cli import main
from kinect_nav.recordings import open_recording

pytest.importorskip("rosbags")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "daemon"))

from daemon_e2e_helpers import simple_drive  # noqa: E402


@pytest.fixture
def cli(capsys):
    def run(*args: str):
        rc = main(list(args))
        out = capsys.readouterr()
        return SimpleNamespace(returncode=rc, stdout=out.out, stderr=out.err)
    return run


@pytest.fixture(scope="module")
def tum(tmp_path_factory) -> Path:
    return simple_drive(tmp_path_factory.mktemp("conv") / "tum", frames=3)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_tum_to_rosbag2_and_back(cli, tum, tmp_path, storage):
    bag, back = tmp_path / "bag", tmp_path / "back"
    proc = cli("convert", str(tum), str(bag), "--to", "rosbag2", "--storage", storage)
    assert proc.returncode == 0, proc.stderr
    assert "3 frames written" in proc.stderr
    assert (bag / "metadata.yaml").is_file() and (bag / "calibration.yaml").is_file()
    proc = cli("convert", str(bag), str(back), "--to", "tum")
    assert proc.returncode == 0, proc.stderr
    a, b = open_recording(tum), open_recording(back)
    assert b.layout == "tum" and len(b) == len(a) == 3
    assert b.calibration == a.calibration
    for fa, fb in zip(a, b):
        assert fb.ok and fb.timestamp == pytest.approx(fa.timestamp, abs=1e-6)
        assert np.array_equal(fa.color, fb.color)
        assert np.abs(fa.depth - fb.depth).max() <= 0.0007  # via millimetres


def test_to_fakenect(cli, tum, tmp_path):
    out = tmp_path / "fk"
    proc = cli("convert", str(tum), str(out), "--to", "fakenect")
    assert proc.returncode == 0, proc.stderr
    a, b = open_recording(tum), open_recording(out)
    assert b.layout == "fakenect" and len(b) == 3
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.color, fb.color)
        both = (fa.depth > 0) & (fb.depth > 0)
        assert both.mean() > 0.9 * (fa.depth > 0).mean()
        # the Kinect's disparity steps: relative error below 1 % in the working range
        rel = np.abs(fa.depth[both] - fb.depth[both]) / fa.depth[both]
        assert np.median(rel) < 0.01


def test_existing_bag_directory_is_refused(cli, tum, tmp_path):
    (tmp_path / "bag").mkdir()
    proc = cli("convert", str(tum), str(tmp_path / "bag"), "--to", "rosbag2")
    assert proc.returncode == 1 and "exists already" in proc.stderr and "Traceback" not in proc.stderr
