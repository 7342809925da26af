"""The openni2 backend against OpenNI2's DummyDevice (no hardware), in a subprocess
(a crash inside the C library must not take the test run with it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from kinect_nav.capture.openni2 import intrinsics_from_fov, library_dirs


def _have_openni2() -> str | None:
    try:
        import openni  # noqa: F401
    except ImportError:
        return "the 'openni' Python package is not installed"
    if not any(os.path.isfile(os.path.join(d, "libOpenNI2.so")) for d in library_dirs()):
        return "libOpenNI2 (Debian libopenni2-0) is not installed"
    return None


REASON = _have_openni2()
needs_openni2 = pytest.mark.skipif(REASON is not None, reason=REASON or "")

SCRIPT = r"""
import json, sys
import numpy as np
from kinect_nav.capture import open_capture
from kinect_nav.config import load_config
from kinect_nav.errors import BackendUnavailable
uri = sys.argv[1]
cam = open_capture(load_config(None, ["capture.backend=openni2", f"capture.device={uri}"]))
try:
    cam.open()
except BackendUnavailable as e:
    print(json.dumps({"unavailable": str(e)})); sys.exit(0)
frames = [cam.read(3.0) for _ in range(8)]
cam.close()
out = {"frames": [], "stats": cam.stats().as_dict(), "color_width": cam.calibration.color.width}
for f in frames:
    d = f.depth
    pos = d[d > 0] if d is not None else np.zeros(0)
    out["frames"].append({
        "index": f.index, "ok": f.ok, "color_shape": list(f.color.shape), "color_dtype": str(f.color.dtype),
        "depth_shape": None if d is None else list(d.shape), "depth_dtype": None if d is None else str(d.dtype),
        "depth_min": float(pos.min()) if pos.size else None, "depth_max": float(pos.max()) if pos.size else None,
        "valid": float((d > 0).mean()) if d is not None else 0.0, "arrival": f.arrival})
print(json.dumps(out))
"""


def run(uri: str) -> dict:
    r = subprocess.run([sys.executable, "-c", SCRIPT, uri], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@needs_openni2
def test_openni2_dummy_device_frames_have_the_right_shape_and_units():
    out = run("Dummy")
    frames = out["frames"]
    assert len(frames) == 8 and all(f["ok"] for f in frames)
    assert out["color_width"] == 320
    with_depth = [f for f in frames if f["depth_shape"] is not None]
    assert len(with_depth) >= 6  # paired by device timestamp
    for f in frames:
        assert f["color_shape"] == [240, 320, 3] and f["color_dtype"] == "uint8"
    for f in with_depth:
        assert f["depth_shape"] == [240, 320] and f["depth_dtype"] == "float32"
        # the dummy's depth runs ~970..2000 in 1 mm units: metres, registered (z shifts ~1 cm)
        assert 0.9 < f["depth_min"] < f["depth_max"] < 2.1
        assert f["valid"] > 0
    idx = [f["index"] for f in frames]
    assert idx == sorted(idx)
    arr = [f["arrival"] for f in frames]
    assert arr == sorted(arr)


@needs_openni2
def test_openni2_missing_device_is_backend_unavailable():
    out = run("no-such-device-uri")
    assert "unavailable" in out and "cannot open device" in out["unavailable"]


def test_intrinsics_from_fov():
    import math

    intr = intrinsics_from_fov(640, 480, math.radians(58.0), math.radians(45.0))
    assert intr.fx == pytest.approx(320 / math.tan(math.radians(29.0)))
    assert intr.cx == pytest.approx(319.5) and intr.cy == pytest.approx(239.5)
