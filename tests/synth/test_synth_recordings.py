"""Synthetic recordings: both layouts read back (real reader and an independent minimal
reader written here from shared/specs/recordings.md), determinism, truth files, CLI."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from kinect_nav.cli import main
from kinect_nav.geometry import KINECT_COLOR_INTRINSICS, Intrinsics, register_depth
from kinect_nav.recordings import open_recording
from kinect_nav.synth import suite as G
from kinect_nav.synth import scenarios as SC

SCEN = "paper_concrete"


@pytest.fixture(scope="module")
def recs(tmp_path_factory):
    base = tmp_path_factory.mktemp("synth")
    out = {}
    for layout in ("tum", "fakenect"):
        G.generate(base / layout, SCEN, frames=3, seed=11, layout=layout)
        out[layout] = base / layout
    # the same scene and seed in the TUM layout on the fakenect colour camera's pixel grid
    G.generate(base / "tum_k", SCEN, frames=3, seed=11, layout="tum", color_intrinsics=KINECT_COLOR_INTRINSICS)
    out["tum_k"] = base / "tum_k"
    return out


def _files(d: Path) -> dict:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------- independent minimal reader (from the spec)

def _read_list(path: Path) -> list[tuple[float, str]]:
    out = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        t, name = line.split()[:2]
        out.append((float(t), name))
    return out


def _parse_pnm(data: bytes) -> tuple[str, int, int, int, bytes]:
    """P5/P6 header: magic, width, height, maxval separated by whitespace, then one whitespace byte."""
    fields, pos = [], 0
    while len(fields) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        start = pos
        while not data[pos:pos + 1].isspace():
            pos += 1
        fields.append(data[start:pos].decode("ascii"))
    pos += 1
    return fields[0], int(fields[1]), int(fields[2]), int(fields[3]), data[pos:]


def minimal_read_tum(d: Path):
    rgb = _read_list(d / "rgb.txt")
    depth = dict(_read_list(d / "depth.txt"))
    frames = []
    for t, name in rgb:
        c = cv2.cvtColor(cv2.imread(str(d / name), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        # pair by nearest timestamp within 20 ms
        td = min(depth, key=lambda x: abs(x - t))
        assert abs(td - t) <= 0.020
        z = cv2.imread(str(d / depth[td]), cv2.IMREAD_UNCHANGED)
        assert z.dtype == np.uint16
        frames.append((t, c, z.astype(np.float32) / 5000.0))
    return frames


def minimal_read_fakenect(d: Path):
    names = [n.strip() for n in (d / "INDEX.txt").read_text().splitlines() if n.strip() and not n.startswith("a-")]
    depth = {}
    frames = []
    for n in names:
        kind, t = n[0], float(n.split("-")[1])
        data = (d / n).read_bytes()
        if kind == "d":
            magic, w, h, mx, body = _parse_pnm(data)
            assert (magic, w, h, mx) == ("P5", 640, 480, 65535)
            depth[t] = np.frombuffer(body[:w * h * 2], "<u2").reshape(h, w)   # little-endian, per the spec
        elif kind == "r":
            magic, w, h, mx, body = _parse_pnm(data)
            assert (magic, w, h, mx) == ("P6", 640, 480, 255)
            frames.append((t, np.frombuffer(body[:w * h * 3], np.uint8).reshape(h, w, 3), depth.get(t)))
    return frames


def _raw_to_m(raw: np.ndarray) -> np.ndarray:
    """libfreenect's formula as the spec states it, 2047 = no reading."""
    z = 1.0 / (raw.astype(np.float64) * -0.0030711016 + 3.3309495161)
    return np.where((raw < 2047) & (z > 0), z, 0.0).astype(np.float32)


# ---------------------------------------------------------------- tests

def test_both_layouts_read_back(recs):
    for layout in ("tum", "fakenect"):
        rec = open_recording(recs[layout])
        assert rec.layout == layout
        frames = list(rec)
        assert len(frames) == 3 and all(f.ok for f in frames), rec.problems
        for f in frames:
            assert f.color.shape == (480, 640, 3) and f.color.dtype == np.uint8
            assert f.depth is not None and f.depth.shape == (480, 640)
            valid = f.depth > 0
            assert 0.3 < valid.mean() < 0.98
            assert 0.5 < np.median(f.depth[valid]) < 6.0
        assert rec.calibration.mount.height_m == pytest.approx(0.5)
        # the accelerometer agrees with the mount (the project's axis convention)
        from kinect_nav.capture.kinect_motor import accel_to_tilt_roll
        for f in frames:
            assert f.accel is not None
            t, r = accel_to_tilt_roll(f.accel)
            assert abs(t) < 1.0 and abs(r) < 1.0
        truth = [json.loads(line) for line in (recs[layout] / "truth.jsonl").read_text().splitlines()]
        assert [t["frame"] for t in truth] == [0, 1, 2]
        assert [t["timestamp"] for t in truth] == pytest.approx(rec.timestamps(), abs=1e-6)
        for t in truth:
            assert t["scenario"] == SCEN and t["family"] == "paper" and t["corridor_visible"] is True
            assert isinstance(t["heading_rad"], float) and isinstance(t["offset_m"], float)
            lab = cv2.imread(str(recs[layout] / "truth" / f"{t['frame']:06d}.png"), cv2.IMREAD_UNCHANGED)
            assert lab.shape == (480, 640) and lab.dtype == np.uint8
            assert set(np.unique(lab).tolist()) == {0, 1, 2}
        meta = json.loads((recs[layout] / "scenario.json").read_text())
        assert meta["name"] == SCEN and meta["seed"] == 11 and meta["layout"] == layout


def test_fakenect_calibration_and_timestamps(recs):
    rec = open_recording(recs["fakenect"])
    c = rec.calibration
    assert c.color == KINECT_COLOR_INTRINSICS
    assert c.depth is not None and c.depth.fx == pytest.approx(594.214)
    names = (recs["fakenect"] / "INDEX.txt").read_text().split()
    # per frame: accelerometer, depth, then colour, all with the same TIME
    assert len(names) == 3 * len(rec)
    for i in range(0, len(names), 3):
        assert [n[0] for n in names[i:i + 3]] == ["a", "d", "r"]
        assert len({n.split("-")[1] for n in names[i:i + 3]}) == 1
    ts = rec.timestamps()
    assert np.diff(ts) == pytest.approx(1 / 30.0, abs=1e-5)


def test_independent_reader_agrees_tum(recs):
    rec = list(open_recording(recs["tum"]))
    mine = minimal_read_tum(recs["tum"])
    assert len(mine) == len(rec)
    for (t, c, z), f in zip(mine, rec):
        assert t == pytest.approx(f.timestamp, abs=1e-6)
        np.testing.assert_array_equal(c, f.color)
        np.testing.assert_allclose(z, f.depth, rtol=1e-6, atol=0)
        np.testing.assert_array_equal(z > 0, f.depth > 0)


def test_independent_reader_agrees_fakenect(recs):
    rec = open_recording(recs["fakenect"])
    frames = list(rec)
    mine = minimal_read_fakenect(recs["fakenect"])
    assert len(mine) == len(frames)
    c = rec.calibration
    for (t, col, raw), f in zip(mine, frames):
        assert t == pytest.approx(f.timestamp, abs=1e-6)
        np.testing.assert_array_equal(col, f.color)
        assert raw is not None
        assert raw.max() <= 2047 and (raw == 2047).any() and (raw < 1084).mean() > 0.3
        z = register_depth(_raw_to_m(raw), c.depth, c.color, c.depth_to_color)
        # equal up to float rounding (a z-buffer tie may resolve differently in a few pixels)
        close = np.isclose(z, f.depth, rtol=1e-5, atol=1e-5)
        assert (~close).sum() <= 5
        assert ((z > 0) == (f.depth > 0)).mean() > 0.9999


def test_fakenect_registered_depth_matches_tum_depth(recs):
    """The same scene and seed: IR-camera raw depth registered to colour agrees with depth
    rendered directly in the colour camera, within the noise (and the edge effects)."""
    a = list(open_recording(recs["fakenect"]))
    b = list(open_recording(recs["tum_k"]))
    for fa, fb in zip(a, b):
        both = (fa.depth > 0) & (fb.depth > 0)
        assert both.mean() > 0.3
        rel = np.abs(fa.depth[both] - fb.depth[both]) / fb.depth[both]
        assert np.median(rel) < 0.01
        assert (rel < 0.03).mean() > 0.85
        # colour images of the two are of the same scene (same camera; noise differs)
        assert np.abs(fa.color.astype(int) - fb.color.astype(int)).mean() < 12


def test_truth_matches_the_pose_of_the_same_seed(recs):
    ta = [json.loads(x) for x in (recs["tum"] / "truth.jsonl").read_text().splitlines()]
    tb = [json.loads(x) for x in (recs["fakenect"] / "truth.jsonl").read_text().splitlines()]
    assert [t["heading_rad"] for t in ta] == [t["heading_rad"] for t in tb]
    assert [t["offset_m"] for t in ta] == [t["offset_m"] for t in tb]


def test_deterministic_for_a_seed(recs, tmp_path):
    G.generate(tmp_path / "again", SCEN, frames=3, seed=11, layout="fakenect")
    assert _files(tmp_path / "again") == _files(recs["fakenect"])
    G.generate(tmp_path / "again_tum", SCEN, frames=3, seed=11, layout="tum")
    assert _files(tmp_path / "again_tum") == _files(recs["tum"])
    G.generate(tmp_path / "other", SCEN, frames=3, seed=12, layout="fakenect")
    other = _files(tmp_path / "other")
    assert other.keys() != _files(recs["fakenect"]).keys() or other != _files(recs["fakenect"])
    assert other["truth.jsonl"] != _files(recs["fakenect"])["truth.jsonl"]


def test_negative_scenario_has_empty_truth(tmp_path):
    G.generate(tmp_path / "neg", "neg_cart", frames=2, seed=0, layout="tum")
    truth = [json.loads(x) for x in (tmp_path / "neg" / "truth.jsonl").read_text().splitlines()]
    assert len(truth) == 2
    for t in truth:
        assert t["corridor_visible"] is False and t["heading_rad"] is None and t["offset_m"] is None
        assert t["family"] == "negative"
        lab = cv2.imread(str(tmp_path / "neg" / "truth" / f"{t['frame']:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert lab.shape == (480, 640) and not lab.any()


def test_cli_list(capsys):
    assert main(["synth", "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(SC.SCENARIOS)
    families = {line.split()[1] for line in out}
    assert set(SC.FAMILIES) <= families
    for s in SC.SCENARIOS:
        assert any(line.split()[0] == s.name and s.description in line for line in out)


def test_cli_generates_each_layout(tmp_path):
    for layout in ("tum", "fakenect"):
        d = tmp_path / layout
        assert main(["synth", str(d), "--scenario", "sweep_offset", "--frames", "2", "--layout", layout,
                     "--seed", "3"]) == 0
        rec = open_recording(d)
        assert rec.layout == layout and len(rec) == 2
        truth = [json.loads(x) for x in (d / "truth.jsonl").read_text().splitlines()]
        assert truth[0]["offset_m"] == pytest.approx(-0.25) and truth[1]["offset_m"] == pytest.approx(0.25)


def test_cli_errors(tmp_path, capsys):
    assert main(["synth", str(tmp_path / "x"), "--scenario", "paper_concrte"]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario" in err and "paper_concrete" in err and "Traceback" not in err
    assert main(["synth", str(tmp_path / "y"), "--frames", "0"]) == 2
    assert main(["synth"]) == 2
    # an existing recording is not overwritten
    assert main(["synth", str(tmp_path / "z"), "--frames", "1", "--layout", "tum"]) == 0
    assert main(["synth", str(tmp_path / "z"), "--frames", "1", "--layout", "tum"]) == 1
    assert "already" in capsys.readouterr().err


def test_suite_writes_suite_json(tmp_path, monkeypatch):
    small = [SC.get_scenario("paper_concrete"), SC.get_scenario("neg_person")]
    monkeypatch.setattr(SC, "suite", lambda: small)
    entries = G.generate_suite(tmp_path, seed=0, frames=1, workers=1)
    meta = json.loads((tmp_path / "suite.json").read_text())
    assert [e["name"] for e in meta["scenarios"]] == ["paper_concrete", "neg_person"]
    assert meta["scenarios"] == entries
    for e in entries:
        assert set(e) >= {"name", "family", "layout", "frames"}
        rec = open_recording(tmp_path / e["name"])
        assert rec.layout == e["layout"] and len(rec) == 1


def test_default_suite_covers_every_family_and_both_layouts():
    suite = SC.suite()
    assert {s.family for s in suite} == set(SC.FAMILIES)
    assert {s.suite_layout for s in suite} == {"tum", "fakenect"}
    drive = [s for s in suite if s.family == "drive"]
    assert drive and all(s.suite_frames >= 100 for s in drive)
    assert all(1 <= s.suite_frames <= 40 for s in suite if s.family != "drive")
    assert len({s.name for s in suite}) == len(suite)


def test_intrinsics_helper_is_not_a_stub():
    # calibration_for returns the spec's defaults per layout
    assert G.calibration_for("tum", SC.get_scenario(SCEN).mount).color == Intrinsics(640, 480, 525.0, 525.0,
                                                                                       319.5, 239.5)
    assert G.calibration_for("fakenect", SC.get_scenario(SCEN).mount).depth is not None
