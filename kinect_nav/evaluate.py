"""``kinect-nav eval``: score replay output against synthetic ground truth, per scenario family.

A suite directory (``kinect-nav synth OUTDIR --suite``) holds ``suite.json``
(``{"seed", "scenarios": [{"name", "family", ...}]}``) and one recording per
scenario in ``OUTDIR/<name>/`` with ``truth.jsonl`` (per colour frame:
``frame``, ``timestamp``, ``heading_rad``, ``offset_m``, ``corridor_visible``),
``truth/{frame:06d}.png`` (0/1/2 edge labels) and ``scenario.json``
(``family``).  Without suite.json, every subdirectory holding a truth.jsonl is
a recording.

Metrics, per family (and per scenario, and over all):

* ``detection_rate``: detected / frames whose truth says ``corridor_visible``;
* ``false_detection_rate``: detected / frames with ``corridor_visible`` false;
* ``heading_mae_deg`` / ``heading_p95_deg``: |heading - truth| over detected
  visible frames; ``offset_mae_cm`` / ``offset_p95_cm`` likewise;
* ``edge_precision`` / ``edge_recall`` / ``edge_f1`` at 3 px: a predicted edge
  pixel is correct when a truth pixel of the SAME side (1 left, 2 right) lies
  within 3 px (Euclidean); a truth pixel is found when a predicted pixel of its
  side lies within 3 px.  Pixel counts are pooled over the visible frames of
  the group (frames that were not detected count with whatever edges were
  output, usually none).

Targets (issue 3): detection >= 98 %, false detections <= 2 %, heading MAE <=
1.0 deg, offset MAE <= 2 cm, edge F1 >= 0.85 in the paper's conditions.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Optional

import cv2
import numpy as np

from kinect_nav.config import Config
from kinect_nav.errors import RecordingError, UsageError

log = logging.getLogger(__name__)

EDGE_TOLERANCE_PX = 3.0
TARGETS = {"detection_rate": 0.98, "false_detection_rate": 0.02, "heading_mae_deg": 1.0, "offset_mae_cm": 2.0,
           "edge_f1": 0.85}


@dataclass
class Tally:
    """Accumulated per-frame outcomes of a group of frames."""

    visible: int = 0
    detected_visible: int = 0
    negative: int = 0
    detected_negative: int = 0
    heading_err_deg: list = field(default_factory=list)
    offset_err_cm: list = field(default_factory=list)
    tp_pred: int = 0
    n_pred: int = 0
    tp_truth: int = 0
    n_truth: int = 0
    ms: list = field(default_factory=list)
    bad: int = 0

    def add(self, other: "Tally") -> None:
        for k in ("visible", "detected_visible", "negative", "detected_negative", "tp_pred", "n_pred",
                  "tp_truth", "n_truth", "bad"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        self.heading_err_deg += other.heading_err_deg
        self.offset_err_cm += other.offset_err_cm
        self.ms += other.ms

    def metrics(self) -> dict:
        def rate(a, b):
            return None if b == 0 else a / b

        def stat(x, f):
            return None if not x else float(f(np.asarray(x)))

        p = rate(self.tp_pred, self.n_pred)
        r = rate(self.tp_truth, self.n_truth)
        f1 = None
        if p is not None and r is not None:
            f1 = 0.0 if p + r == 0 else 2 * p * r / (p + r)
        elif r is not None:
            f1 = 0.0
        return {
            "frames_visible": self.visible,
            "frames_negative": self.negative,
            "bad_frames": self.bad,
            "detection_rate": rate(self.detected_visible, self.visible),
            "false_detection_rate": rate(self.detected_negative, self.negative),
            "heading_mae_deg": stat(self.heading_err_deg, np.mean),
            "heading_p95_deg": stat(self.heading_err_deg, lambda a: np.percentile(a, 95)),
            "offset_mae_cm": stat(self.offset_err_cm, np.mean),
            "offset_p95_cm": stat(self.offset_err_cm, lambda a: np.percentile(a, 95)),
            "edge_precision": p,
            "edge_recall": r,
            "edge_f1": f1,
            "median_ms": stat(self.ms, np.median),
        }


def edge_match_counts(pred: np.ndarray, truth: np.ndarray, tol: float = EDGE_TOLERANCE_PX
                      ) -> tuple[int, int, int, int]:
    """(tp_pred, n_pred, tp_truth, n_truth) for label maps 0/1/2, side by side."""
    tp_p = n_p = tp_t = n_t = 0
    for lab in (1, 2):
        pm = pred == lab
        tm = truth == lab
        npred, ntruth = int(pm.sum()), int(tm.sum())
        n_p += npred
        n_t += ntruth
        if npred == 0 or ntruth == 0:
            continue
        dt_truth = cv2.distanceTransform((~tm).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        tp_p += int((dt_truth[pm] <= tol).sum())
        dt_pred = cv2.distanceTransform((~pm).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        tp_t += int((dt_pred[tm] <= tol).sum())
    return tp_p, n_p, tp_t, n_t


def _angle_diff(a: float, b: float) -> float:
    d = (a - b + math.pi) % (2 * math.pi) - math.pi
    return abs(d)


def score_frame(tally: Tally, out: dict, truth: dict, pred_edges: Optional[np.ndarray],
                truth_edges: Optional[np.ndarray]) -> None:
    visible = bool(truth.get("corridor_visible", False))
    detected = bool(out.get("detected", False))
    if out.get("error") is not None:
        tally.bad += 1
    elif out.get("ms") is not None:
        tally.ms.append(float(out["ms"]))
    if visible:
        tally.visible += 1
        if detected:
            tally.detected_visible += 1
            th, to = truth.get("heading_rad"), truth.get("offset_m")
            if th is not None and out.get("heading_rad") is not None:
                tally.heading_err_deg.append(math.degrees(_angle_diff(float(out["heading_rad"]), float(th))))
            if to is not None and out.get("offset_m") is not None:
                tally.offset_err_cm.append(100.0 * abs(float(out["offset_m"]) - float(to)))
        if truth_edges is not None:
            pe = pred_edges if pred_edges is not None else np.zeros_like(truth_edges)
            a, b, c, d = edge_match_counts(pe, truth_edges)
            tally.tp_pred += a
            tally.n_pred += b
            tally.tp_truth += c
            tally.n_truth += d
    else:
        tally.negative += 1
        tally.detected_negative += int(detected)


# --------------------------------------------------------------------------- suite


@dataclass
class Entry:
    name: str
    family: str
    path: Path


def suite_entries(suite_dir: Path) -> list[Entry]:
    suite_dir = Path(suite_dir)
    if not suite_dir.is_dir():
        raise UsageError(f"{suite_dir}: no such suite directory")
    entries: list[Entry] = []
    sj = suite_dir / "suite.json"
    if sj.is_file():
        try:
            data = json.loads(sj.read_text(encoding="utf-8"))
            items = data["scenarios"] if isinstance(data, dict) else data
        except (ValueError, KeyError, TypeError) as exc:
            raise RecordingError(f"{sj}: not a suite listing ({exc})") from exc
        for it in items:
            name = it["name"] if isinstance(it, dict) else str(it)
            fam = it.get("family") if isinstance(it, dict) else None
            p = suite_dir / name
            fam = fam or _family_of(p)
            entries.append(Entry(name, fam, p))
    else:
        for p in sorted(suite_dir.iterdir()):
            if (p / "truth.jsonl").is_file():
                entries.append(Entry(p.name, _family_of(p), p))
    if not entries:
        raise UsageError(f"{suite_dir}: no recordings with truth.jsonl (expected a `kinect-nav synth --suite` dir)")
    return entries


def _family_of(p: Path) -> str:
    try:
        return str(json.loads((p / "scenario.json").read_text(encoding="utf-8")).get("family", p.name))
    except (OSError, ValueError):
        return p.name


def _read_jsonl(path: Path) -> list[dict]:
    rows = []
    try:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                line = line.strip()
                if line:
                    rows.append(json.loads(line))
    except (OSError, ValueError) as exc:
        raise RecordingError(f"{path}: cannot read ({exc})") from exc
    return rows


def _read_label_png(path: Path) -> Optional[np.ndarray]:
    if not path.is_file():
        return None
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return img if img is not None and img.ndim == 2 else None


def evaluate_recording(entry: Entry, config: Config, replay_dir: Optional[Path] = None) -> Tally:
    """Replay one recording (or read its replay output from replay_dir/<name>.jsonl) and score it."""
    truth_rows = {int(t["frame"]): t for t in _read_jsonl(entry.path / "truth.jsonl")}
    tally = Tally()
    if replay_dir is not None:
        jl = Path(replay_dir) / f"{entry.name}.jsonl"
        if not jl.is_file():
            jl = Path(replay_dir) / entry.name / "replay.jsonl"
        outs = _read_jsonl(jl)
        edir = Path(replay_dir) / entry.name / "edges"
        if not edir.is_dir():
            edir = Path(replay_dir) / f"{entry.name}_edges"
        for out in outs:
            fr = int(out["frame"])
            t = truth_rows.get(fr)
            if t is None:
                continue
            te = _read_label_png(entry.path / "truth" / f"{fr:06d}.png") if t.get("corridor_visible") else None
            pe = _read_label_png(edir / f"{fr:06d}.png") if te is not None else None
            score_frame(tally, out, t, pe, te)
        return tally
    from kinect_nav.replay import replay

    def on_result(res) -> None:
        t = truth_rows.get(int(res.index))
        if t is None:
            return
        te = _read_label_png(entry.path / "truth" / f"{res.index:06d}.png") if t.get("corridor_visible") else None
        score_frame(tally, res.to_json(), t, res.edges, te)

    with tempfile.TemporaryDirectory(prefix="kinect-nav-eval-") as tmp:
        replay(entry.path, config, Path(tmp) / "out.jsonl", progress=False, on_result=on_result)
    return tally


def evaluate_suite(suite_dir: str | Path, config: Config, replay_dir: str | Path | None = None,
                   progress: bool = False) -> dict:
    entries = suite_entries(Path(suite_dir))
    per_scen: dict[str, Tally] = {}
    per_fam: dict[str, Tally] = {}
    total = Tally()
    fam_order: list[str] = []
    for i, e in enumerate(entries):
        if progress:
            sys.stderr.write(f"\r[{i + 1}/{len(entries)}] {e.name:<30}")
            sys.stderr.flush()
        t = evaluate_recording(e, config, Path(replay_dir) if replay_dir else None)
        per_scen[e.name] = t
        if e.family not in per_fam:
            per_fam[e.family] = Tally()
            fam_order.append(e.family)
        per_fam[e.family].add(t)
        total.add(t)
    if progress:
        sys.stderr.write("\n")
    return {
        "suite": str(suite_dir),
        "mode": config.detect.mode,
        "families": {f: per_fam[f].metrics() for f in fam_order},
        "scenarios": {e.name: dict(family=e.family, **per_scen[e.name].metrics()) for e in entries},
        "overall": total.metrics(),
        "targets": TARGETS,
    }


# --------------------------------------------------------------------------- table

_COLS = [("detection_rate", "det%", 100, "{:.1f}"), ("false_detection_rate", "false%", 100, "{:.1f}"),
         ("heading_mae_deg", "hdgMAE", 1, "{:.2f}"), ("heading_p95_deg", "hdgP95", 1, "{:.2f}"),
         ("offset_mae_cm", "offMAE", 1, "{:.2f}"), ("offset_p95_cm", "offP95", 1, "{:.2f}"),
         ("edge_precision", "edgeP", 1, "{:.3f}"), ("edge_recall", "edgeR", 1, "{:.3f}"),
         ("edge_f1", "edgeF1", 1, "{:.3f}")]


def _fmt(v, scale, f) -> str:
    return "-" if v is None else f.format(v * scale)


def format_table(report: dict, scenarios: bool = False) -> str:
    head = f"{'family':<28}{'vis':>5}{'neg':>5}" + "".join(f"{c[1]:>8}" for c in _COLS)
    lines = [f"mode: {report['mode']}", head, "-" * len(head)]
    groups = list(report["families"].items())
    if scenarios:
        groups = [(f"{k} ({v['family']})", v) for k, v in report["scenarios"].items()]
    for name, m in groups + [("ALL", report["overall"])]:
        lines.append(f"{name[:27]:<28}{m['frames_visible']:>5}{m['frames_negative']:>5}"
                     + "".join(f"{_fmt(m[c[0]], c[2], c[3]):>8}" for c in _COLS))
    return "\n".join(lines)


def format_comparison(reports: list[dict]) -> str:
    """Families as rows, one block of key metrics per mode side by side."""
    keys = [("detection_rate", "det%", 100, "{:.1f}"), ("false_detection_rate", "fal%", 100, "{:.1f}"),
            ("heading_mae_deg", "hdg", 1, "{:.2f}"), ("offset_mae_cm", "off", 1, "{:.2f}"),
            ("edge_f1", "F1", 1, "{:.2f}")]
    head1 = f"{'':<26}" + "".join(f"{r['mode']:^{7 * len(keys)}}" for r in reports)
    head2 = f"{'family':<26}" + "".join("".join(f"{k[1]:>7}" for k in keys) for _ in reports)
    lines = [head1, head2, "-" * len(head2)]
    fams = list(reports[0]["families"]) + ["ALL"]
    for f in fams:
        row = f"{f[:25]:<26}"
        for r in reports:
            m = r["overall"] if f == "ALL" else r["families"].get(f, {})
            row += "".join(f"{_fmt(m.get(k[0]), k[2], k[3]):>7}" for k in keys)
        lines.append(row)
    return "\n".join(lines)
