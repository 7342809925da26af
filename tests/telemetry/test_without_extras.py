"""Without the ros/foxglove extras the core runs, and a flag that needs one names the extra (exit 2)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# the extras made unimportable in the child (as on an install without them), nothing else changed
BLOCK = "import sys; sys.modules['foxglove'] = None; sys.modules['rosbags'] = None; "


def _main_calls(*calls: list[str]) -> list[tuple[int, str]]:
    """Run ``main(args)`` for each call in one child without the extras: (exit status, stderr) each."""
    code = BLOCK + (
        "import io, json, contextlib\n"
        "from kinect_nav.cli import main\n"
        "out = []\n"
        f"for args in {[list(c) for c in calls]!r}:\n"
        "    err = io.StringIO()\n"
        "    with contextlib.redirect_stderr(err):\n"
        "        rc = main(args)\n"
        "    out.append((rc, err.getvalue()))\n"
        "print(json.dumps(out))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return [tuple(x) for x in __import__("json").loads(proc.stdout.strip().splitlines()[-1])]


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
    bag = tmp_path / "x.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    plain, mcap, live, rosbag = _main_calls(
        ["replay", str(tum), "--jsonl", str(tmp_path / "a.jsonl")],
        ["replay", str(tum), "--jsonl", str(tmp_path / "b.jsonl"), "--mcap", str(tmp_path / "a.mcap")],
        ["replay", str(tum), "--jsonl", str(tmp_path / "b.jsonl"), "--live", "0"],
        ["replay", str(bag), "--jsonl", str(tmp_path / "c.jsonl")])
    assert plain[0] == 0, plain[1]
    for (rc, err), flag in ((mcap, "--mcap"), (live, "--live")):
        assert rc == 2
        assert err.strip().splitlines()[-1] == \
            f"kinect-nav: error: {flag} needs the 'foxglove' extra: pip install 'kinect-nav[foxglove]'"
    assert rosbag[0] == 2 and "pip install 'kinect-nav[ros]'" in rosbag[1] and "Traceback" not in rosbag[1]
