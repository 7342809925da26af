"""Scoring replay output against synthetic truth (kinect-nav eval)."""

import json
import shutil

import cv2
import numpy as np
import pytest

from kinect_nav.cli import main
from kinect_nav.config import load_config
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.evaluate import Tally, edge_match_counts, evaluate_suite, format_comparison, format_reliability, \
    format_table, reliability_plot, score_frame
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
    assert m["wrong_steers"] == 0 and m["wrong_steer_rate"] == 0.0


def _frame(t, conf, heading_err_deg=0.0, offset_err_m=0.0, visible=True, detected=True):
    score_frame(t, {"detected": detected, "heading_rad": np.radians(heading_err_deg) if detected else None,
                    "offset_m": offset_err_m if detected else None, "confidence": conf, "ms": 1.0},
                {"corridor_visible": visible, "heading_rad": 0.0 if visible else None,
                 "offset_m": 0.0 if visible else None}, None, None)


def test_wrong_steers_and_reliability():
    t = Tally()
    _frame(t, 0.9)                                   # right
    _frame(t, 0.8, heading_err_deg=4.9)              # right: 5 deg is the limit
    _frame(t, 0.7, offset_err_m=0.099)               # right: 10 cm is the limit
    _frame(t, 0.5, heading_err_deg=6.0)              # wrong: heading
    _frame(t, 0.3, offset_err_m=-0.15)               # wrong: offset
    _frame(t, 0.0, detected=False)                   # not detected: never a wrong steer
    _frame(t, 0.6, visible=False)                    # a false detection
    m = t.metrics()
    assert m["wrong_steers"] == 2 and m["wrong_steer_rate"] == pytest.approx(2 / 5)
    assert m["detection_rate"] == pytest.approx(5 / 6)
    rel = {round(r["threshold"], 2): r for r in t.reliability()}
    assert sorted(rel) == [round(0.05 * i, 2) for i in range(20)]
    assert rel[0.0]["wrong_steer_rate"] == pytest.approx(2 / 5) and rel[0.0]["detection_rate"] == pytest.approx(5 / 6)
    assert rel[0.4]["wrong_steers"] == 1 and rel[0.4]["detected"] == 4
    assert rel[0.55]["wrong_steer_rate"] == 0.0 and rel[0.55]["detection_rate"] == pytest.approx(3 / 6)
    assert rel[0.55]["false_detection_rate"] == 1.0 and rel[0.65]["false_detection_rate"] == 0.0
    assert rel[0.95]["detected"] == 0 and rel[0.95]["wrong_steer_rate"] is None
    # a tally of tallies keeps every frame
    total = Tally()
    total.add(t)
    total.add(t)
    assert total.metrics()["wrong_steers"] == 4 and total.reliability()[8]["detected"] == 8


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


def test_family_selection_several_suites_and_plot(suite, tmp_path, capsys):
    only = evaluate_suite(suite, load_config(None), families=["paper"])
    assert list(only["families"]) == ["paper"] and only["overall"]["frames_negative"] == 0
    assert only["reliability"][0]["detection_rate"] == 1.0
    assert list(only["family_reliability"]) == ["paper"]
    assert "conf>=" in format_reliability(only)
    left_out = evaluate_suite(suite, load_config(None), exclude_families=["paper"])
    assert list(left_out["families"]) == ["negative"] and left_out["overall"]["frames_visible"] == 0
    from kinect_nav.errors import UsageError

    with pytest.raises(UsageError, match="the suite has: paper, negative"):
        evaluate_suite(suite, load_config(None), families=["nope"])
    # two suite directories pooled: the scenarios are named per suite, the families merge
    other = tmp_path / "other"
    shutil.copytree(suite, other)
    both = evaluate_suite([suite, other], load_config(None), families=["paper"])
    assert set(both["scenarios"]) == {f"{suite.name}/straight", "other/straight"}
    assert both["families"]["paper"]["frames_visible"] == 4 and len(both["suites"]) == 2
    with pytest.raises(UsageError, match="twice"):
        evaluate_suite([suite, suite], load_config(None))
    png = tmp_path / "rel.png"
    reliability_plot([only, dict(only, mode="depth_only")], png, min_confidence=0.4)
    img = cv2.imread(str(png))
    assert img is not None and img.shape == (500, 800, 3) and (img != 255).any()
    # the CLI: --families / --exclude-families, several suites, --plot, and the new JSON keys
    out = tmp_path / "rep.json"
    assert main(["eval", str(suite), "--exclude-families", "negative", "--plot", str(tmp_path / "cli.png"),
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "wrong%" in text and "conf>=" in text and (tmp_path / "cli.png").is_file()
    rep = json.loads(out.read_text())
    assert rep["overall"]["wrong_steer_rate"] == 0.0 and len(rep["reliability"]) == 20
    assert main(["eval", str(suite), "--families", "nope"]) == 2
    assert main(["eval", str(suite), "--plot", str(tmp_path / "no" / "dir.png")]) == 2
    assert main(["eval", str(suite), "--plot", str(tmp_path / "plot.jpg")]) == 2
    assert main(["eval", str(suite), str(suite), "--replay-dir", str(tmp_path)]) == 2
