"""``kinect-nav replay`` output, exactly per shared/specs/replay-output.md."""

import json
import math

import cv2
import numpy as np
import pytest

from kinect_nav.cli import main
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.detect.sources import WIDTH_SEARCH_TERM
from kinect_nav.recordings import TumWriter, default_calibration


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    cal = default_calibration("tum")
    with TumWriter(d, cal, accelerometer=False) as w:
        for i, h in enumerate([0.0, 0.05, 0.1, -0.05]):
            rgb, depth, _ = render(SimpleScene(heading_rad=h, seed=i))
            w.write(rgb, depth, 100.0 + i / 30)
    # corrupt the third colour image: the frame is reported, skipped, never fatal
    names = sorted((d / "rgb").iterdir())
    names[2].write_bytes(b"not a png")
    return d


def _run(recording, tmp_path, *extra):
    out = tmp_path / "out.jsonl"
    rc = main(["replay", str(recording), "--jsonl", str(out), *extra])
    return rc, [json.loads(l) for l in out.read_text().splitlines()]


def test_one_line_per_colour_frame_with_spec_keys(recording, tmp_path, capsys):
    rc, rows = _run(recording, tmp_path)
    assert rc == 0
    assert [r["frame"] for r in rows] == [0, 1, 2, 3]
    for r in rows:
        assert type(r["frame"]) is int and type(r["timestamp"]) is float and type(r["detected"]) is bool
        assert r["heading_rad"] is None or type(r["heading_rad"]) is float
        assert r["offset_m"] is None or type(r["offset_m"]) is float
        assert type(r["confidence"]) is float and 0.0 <= r["confidence"] <= 1.0
        assert type(r["ms"]) is float and r["ms"] >= 0
        if not r["detected"]:
            assert r["heading_rad"] is None and r["offset_m"] is None
    assert rows[0]["timestamp"] == pytest.approx(100.0)
    bad = rows[2]
    assert bad["detected"] is False and bad["confidence"] == 0.0 and bad["error"]
    good = [r for i, r in enumerate(rows) if i != 2]
    assert all(r["detected"] for r in good)
    assert rows[3]["heading_rad"] < 0 < rows[2 - 1]["heading_rad"]
    err = capsys.readouterr().err
    summary = [l for l in err.splitlines() if l.startswith("replay:")]
    assert summary and "4 frames" in summary[-1] and "bad frames 1" in summary[-1] and "p99" in summary[-1]


def test_edges_and_debug_dirs(recording, tmp_path):
    edges, dbg = tmp_path / "edges", tmp_path / "dbg"
    rc, rows = _run(recording, tmp_path, "--edges-dir", str(edges), "--debug-dir", str(dbg))
    assert rc == 0
    pngs = sorted(p.name for p in edges.iterdir())
    assert pngs == [f"{i:06d}.png" for i in range(4)]
    for i in range(4):
        img = cv2.imread(str(edges / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert img.shape == (480, 640) and img.dtype == np.uint8
        assert set(np.unique(img)) <= {0, 1, 2}
        if i == 2:
            assert not img.any()
        else:
            assert (img == 1).sum() > 50 and (img == 2).sum() > 50
    assert sorted(p.name for p in dbg.iterdir()) == pngs
    m = cv2.imread(str(dbg / "000000.png"))
    assert m.shape[0] >= 480 and m.shape[1] >= 640


def test_errors_are_one_line(tmp_path, capsys):
    rc = main(["replay", str(tmp_path / "missing"), "--jsonl", str(tmp_path / "o.jsonl")])
    assert rc != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0]
    rc = main(["replay", str(tmp_path), "--jsonl", str(tmp_path / "o.jsonl"), "--set", "detect.mode=nope"])
    assert rc == 2


def test_the_per_calibration_set_up_comes_before_the_first_frame(recording, tmp_path, capsys):
    """replay builds the calibration's tables (Pipeline.warm_up) before its first frame, as the
    daemon does, and says how long that took; the frames' results are those of a cold pipeline."""
    from kinect_nav.config import load_config
    from kinect_nav.pipeline import Pipeline
    from kinect_nav.recordings import open_recording

    rc, rows = _run(recording, tmp_path)
    assert rc == 0
    assert "set-up" in capsys.readouterr().err
    rec = open_recording(recording)
    cold = Pipeline(load_config(None), rec.calibration)
    want = [cold.process(f).to_json() for f in rec]
    for g, w in zip(rows, want):
        g.pop("ms"), w.pop("ms")
        assert g == w


def test_the_montage_names_the_verified_pairs_terms(recording):
    """The debug montage's proposals tile carries the verified pair's terms in one line: a user
    sees which check held the frame back (here the pipeline's own terms of a real frame)."""
    from kinect_nav.config import load_config
    from kinect_nav.pipeline import Pipeline
    from kinect_nav.recordings import open_recording
    from kinect_nav.replay import pair_terms_text

    rec = open_recording(recording)
    res = Pipeline(load_config(None), rec.calibration).process(next(iter(rec)), debug=True)
    terms = res.debug["pair_terms"]
    assert terms is not None and "uniform" in terms
    text = pair_terms_text(terms)
    assert f"one material {terms['uniform']:.2f}" in text and "outside " in text
    assert "rival 0.47" in pair_terms_text(dict(terms, rival=0.47))
    assert "inner 0.3" in pair_terms_text(dict(terms, inner_line=0.3))
    assert "split at strip 6" in pair_terms_text(dict(terms, inner_line=0.3, split=6))
    assert "trust 0.6" in pair_terms_text(dict(terms, trust=0.6))
    assert "remembered width" in pair_terms_text(dict(terms, **{WIDTH_SEARCH_TERM: True}))
    assert "remembered width" not in text
    assert pair_terms_text(None) == ""
    # the longest line (a rival and the width too) fits the tile: shrunk, not cut off at its edge
    import cv2
    from kinect_nav.replay import _TILE_W, caption_scale
    long = pair_terms_text(dict(terms, rival=0.47, inner_line=0.3, width_m=1.234))
    scale = caption_scale(long, 0.34)
    assert cv2.getTextSize(long, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] <= _TILE_W - 8
    assert caption_scale("short", 0.34) == 0.34
