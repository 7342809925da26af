"""Without the ros/foxglove extras the core runs, and a flag that needs one names the extra (exit 2)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# the extras made unimportable in the child (as on an install without them), nothing else changed
BLOCK = "import sys; sys.modules['foxglove'] = None; sys.modules['rosbags'] = None; "


def _main(*args: str) -> subprocess.CompletedProcess:
    code = BLOCK + f"from kinect_nav.cli import main; sys.exit(main({list(args)!r}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def tum(tmp_path_factory):
    from kinect_nav.detect.simple_scene import SimpleScene, render
    from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
    from kinect_nav.recordings import TumWriter, default_calibration

    out = tmp_path_factory.mktemp("noextra") / "tum"
    mount = Mount(0.6, 20.0, 0.0)
    with TumWriter(out, default_calibration("tum", mount)) as w:
        for i in range(2):
            rgb, depth, _ = render(SimpleScene(seed=i), TUM_DEFAULT_INTRINSICS, mount)
            w.write(rgb, depth, 10.0 + i / 30)
    return out


def test_core_replay_runs_and_flags_name_their_extra(tum, tmp_path):
    p = _main("replay", str(tum), "--jsonl", str(tmp_path / "a.jsonl"))
    assert p.returncode == 0, p.stderr
    for flag in (["--mcap", str(tmp_path / "a.mcap")], ["--live", "0"]):
        p = _main("replay", str(tum), "--jsonl", str(tmp_path / "b.jsonl"), *flag)
        assert p.returncode == 2
        assert p.stderr.strip().splitlines()[-1] == \
            f"kinect-nav: error: {flag[0]} needs the 'foxglove' extra: pip install 'kinect-nav[foxglove]'"
    bag = tmp_path / "x.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    p = _main("replay", str(bag), "--jsonl", str(tmp_path / "c.jsonl"))
    assert p.returncode == 2 and "pip install 'kinect-nav[ros]'" in p.stderr and "Traceback" not in p.stderr
