"""Scoring replay output against synthetic truth (kinect-nav eval)."""

import json

import cv2
import numpy as np
import pytest

from kinect_nav.cli import main
from kinect_nav.config import load_config
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.evaluate import Tally, edge_match_counts, evaluate_suite, format_comparison, format_table, \
    score_frame
from kinect_nav.recordings import TumWriter, default_calibration


def test_edge_match_counts_at_3px():
    truth = np.zeros((20, 20), np.uint8)
    truth[:, 5] = 1
    truth[:, 15] = 2
    pred = np.zeros_like(truth)
    pred[:10, 7] = 1          # 2 px off: correct
    pred[:, 9] = 1            # 4 px off: wrong
    pred[:, 14] = 1           # right next to the RIGHT edge but labelled left: wrong
    tp_p, n_p, tp_t, n_t = edge_match_counts(pred, truth)
    assert (n_p, n_t) == (50, 40)
    assert tp_p == 10
    assert tp_t == 12          # the left truth rows within 3 px (Euclidean) of the 2-px-off pixels


def test_tally_metrics():
    t = Tally()
    score_frame(t, {"detected": True, "heading_rad": 0.02, "offset_m": 0.05, "ms": 3.0},
                {"corridor_visible": True, "heading_rad": 0.0, "offset_m": 0.04}, None, None)
    score_frame(t, {"detected": False, "heading_rad": None, "offset_m": None, "ms": 2.0},
                {"corridor_visible": True, "heading_rad": 0.0, "offset_m": 0.0}, None, None)
    score_frame(t, {"detected": True, "heading_rad": 0.0, "offset_m": 0.0, "ms": 2.0},
                {"corridor_visible": False, "heading_rad": None, "offset_m": None}, None, None)
    m = t.metrics()
    assert m["detection_rate"] == 0.5 and m["false_detection_rate"] == 1.0
    assert m["heading_mae_deg"] == pytest.approx(np.degrees(0.02))
    assert m["offset_mae_cm"] == pytest.approx(1.0)
    assert m["edge_f1"] is None


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    root = tmp_path_factory.mktemp("suite")
    cal = default_calibration("tum")
    entries = []
    for name, family, scenes in [
        ("straight", "paper", [SimpleScene(heading_rad=0.0), SimpleScene(heading_rad=0.05, offset_m=0.05)]),
        ("blocked", "negative", [SimpleScene(obstacle_y_m=1.15), SimpleScene(obstacle_y_m=1.1)]),
    ]:
        d = root / name
        (d / "truth").mkdir(parents=True)
        with TumWriter(d, cal, accelerometer=False) as w, open(d / "truth.jsonl", "w") as tf:
            for i, sc in enumerate(scenes):
                rgb, depth, truth = render(sc)
                w.write(rgb, depth, 10.0 + i / 30)
                visible = family != "negative"
                if not visible:
                    truth[:] = 0
                cv2.imwrite(str(d / "truth" / f"{i:06d}.png"), truth)
                tf.write(json.dumps({"frame": i, "timestamp": 10.0 + i / 30, "heading_rad": sc.heading_rad,
                                     "offset_m": sc.offset_m, "corridor_visible": visible}) + "\n")
        (d / "scenario.json").write_text(json.dumps({"name": name, "family": family}))
        entries.append({"name": name, "family": family})
    (root / "suite.json").write_text(json.dumps({"seed": 5, "scenarios": entries}))
    return root


def test_evaluate_suite(suite):
    rep = evaluate_suite(suite, load_config(None))
    fam = rep["families"]
    assert set(fam) == {"paper", "negative"}
    assert fam["paper"]["detection_rate"] == 1.0
    assert fam["paper"]["heading_mae_deg"] < 0.5 and fam["paper"]["offset_mae_cm"] < 2.0
    assert fam["paper"]["edge_f1"] > 0.8
    assert fam["negative"]["false_detection_rate"] == 0.0
    assert rep["overall"]["frames_visible"] == 2 and rep["overall"]["frames_negative"] == 2
    assert "paper" in format_table(rep) and "ALL" in format_table(rep)
    assert "depth_only" in format_comparison([rep, dict(rep, mode="depth_only")])


def test_eval_cli_and_replay_dir(suite, tmp_path, capsys):
    out = tmp_path / "rep.json"
    assert main(["eval", str(suite), "--out", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["families"]["paper"]["detection_rate"] == 1.0
    assert "det%" in capsys.readouterr().out
    # scoring existing replay output gives the same figures
    rdir = tmp_path / "replays"
    for name in ("straight", "blocked"):
        (rdir / name).mkdir(parents=True)
        assert main(["replay", str(suite / name), "--jsonl", str(rdir / f"{name}.jsonl"),
                     "--edges-dir", str(rdir / name / "edges")]) == 0
    out2 = tmp_path / "rep2.json"
    assert main(["eval", str(suite), "--replay-dir", str(rdir), "--out", str(out2)]) == 0
    rep2 = json.loads(out2.read_text())
    for k in ("detection_rate", "edge_f1", "heading_mae_deg"):
        assert rep2["families"]["paper"][k] == pytest.approx(rep["families"]["paper"][k])


def test_eval_baseline_and_errors(suite, tmp_path, capsys):
    assert main(["eval", str(suite), "--baseline", "depth_only"]) == 0
    assert "mode: depth_only" in capsys.readouterr().out
    assert main(["eval", str(tmp_path / "nope")]) == 2
