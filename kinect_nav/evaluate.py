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
* ``wrong_steer_rate``: wrong steers / detected visible frames, a wrong steer
  being a detected corridor frame whose heading is off by more than 5 deg or
  whose offset is off by more than 10 cm (``wrong_steers``: their count);
* ``edge_precision`` / ``edge_recall`` / ``edge_f1`` at 3 px: a predicted edge
  pixel is correct when a truth pixel of the SAME side (1 left, 2 right) lies
  within 3 px (Euclidean); a truth pixel is found when a predicted pixel of its
  side lies within 3 px.  Pixel counts are pooled over the visible frames of
  the group (frames that were not detected count with whatever edges were
  output, usually none).

The report's ``reliability`` (over all frames, and per family) lists, for each
confidence threshold 0.0, 0.05 .. 0.95, the frames that a consumer requiring
that confidence would steer by: ``detection_rate`` (detected with confidence >=
threshold / visible frames), ``wrong_steer_rate`` among them, and
``false_detection_rate`` on the negative frames -- what ``daemon.min_confidence``
is chosen from (:func:`reliability_plot` draws it).  The replay behind the figures
runs with ``steering.min_confidence`` at 0 (only the label depends on it, not the
filter); a frame counts as detected at or above the configured
``steering.min_confidence``, as replay's ``detected`` does, and the frames below
it feed the table only.

Targets (issue 3): detection >= 98 %, false detections <= 2 %, heading MAE <=
1.0 deg, offset MAE <= 2 cm, edge F1 >= 0.85 in the paper's conditions.
"""

from __future__ import annotations

import dataclasses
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
#: a detected corridor frame off by more than this steers the robot wrong (issue 10)
WRONG_HEADING_DEG = 5.0
WRONG_OFFSET_CM = 10.0
#: the confidence thresholds of the reliability table
THRESHOLDS = tuple(round(0.05 * i, 2) for i in range(20))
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
    #: per visible frame with both edges found (at any confidence): its confidence and whether it
    #: was a wrong steer -- the reliability table's frames
    conf_detected: list = field(default_factory=list)
    wrong: list = field(default_factory=list)
    #: per negative frame with both edges found (at any confidence): its confidence
    conf_false: list = field(default_factory=list)
    #: the confidence from which a frame counts as detected (``steering.min_confidence``): the
    #: headline figures are those of replay's ``detected``; the table goes below it
    min_confidence: float = 0.0

    def add(self, other: "Tally") -> None:
        for k in ("visible", "detected_visible", "negative", "detected_negative", "tp_pred", "n_pred",
                  "tp_truth", "n_truth", "bad"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        for k in ("heading_err_deg", "offset_err_cm", "ms", "conf_detected", "wrong", "conf_false"):
            getattr(self, k).extend(getattr(other, k))
        self.min_confidence = max(self.min_confidence, other.min_confidence)   # one run, one threshold

    def _wrong_detected(self) -> int:
        """The wrong steers among the detected frames (confidence >= ``min_confidence``)."""
        conf = np.asarray(self.conf_detected, np.float64)
        return int(np.asarray(self.wrong, bool)[conf >= self.min_confidence - 1e-9].sum())

    def reliability(self, thresholds: Iterable[float] = THRESHOLDS) -> list[dict]:
        """One row per confidence threshold: the frames detected with confidence >= it."""
        conf = np.asarray(self.conf_detected, np.float64)
        wrong = np.asarray(self.wrong, bool)
        conf_f = np.asarray(self.conf_false, np.float64)
        rows = []
        for th in thresholds:
            keep = conf >= th - 1e-9
            n = int(keep.sum())
            w = int(wrong[keep].sum())
            rows.append({"threshold": float(th), "detected": n, "wrong_steers": w,
                         "detection_rate": n / self.visible if self.visible else None,
                         "wrong_steer_rate": w / n if n else None,
                         "false_detection_rate": (int((conf_f >= th - 1e-9).sum()) / self.negative
                                                  if self.negative else None)})
        return rows

    def metrics(self) -> dict:
        def rate(a, b):
            return None if b == 0 else a / b

        def stat(x, f):
            return None if not x else float(f(np.asarray(x)))

        p = rate(self.tp_pred, self.n_pred)
        r = rate(self.tp_truth, self.n_truth)
        wrong = self._wrong_detected()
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
            "wrong_steers": wrong,
            "wrong_steer_rate": rate(wrong, self.detected_visible),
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
    found = bool(out.get("detected", False))        # both edges, at any confidence
    conf = float(out.get("confidence") or 0.0)
    detected = found and conf >= tally.min_confidence - 1e-9
    if out.get("error") is not None:
        tally.bad += 1
    elif out.get("ms") is not None:
        tally.ms.append(float(out["ms"]))
    if visible:
        tally.visible += 1
        if found:
            th, to = truth.get("heading_rad"), truth.get("offset_m")
            wrong = False
            if th is not None and out.get("heading_rad") is not None:
                he = math.degrees(_angle_diff(float(out["heading_rad"]), float(th)))
                wrong |= he > WRONG_HEADING_DEG
                if detected:
                    tally.heading_err_deg.append(he)
            if to is not None and out.get("offset_m") is not None:
                oe = 100.0 * abs(float(out["offset_m"]) - float(to))
                wrong |= oe > WRONG_OFFSET_CM
                if detected:
                    tally.offset_err_cm.append(oe)
            tally.conf_detected.append(conf)
            tally.wrong.append(wrong)
            tally.detected_visible += int(detected)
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
        if found:
            tally.conf_false.append(conf)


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
    # replay's detected is the estimate at or above steering.min_confidence; the frames below it
    # are replayed too (the same filter, only the label differs) for the reliability table
    tally = Tally(min_confidence=config.steering.min_confidence)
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

    every = dataclasses.replace(config, steering=dataclasses.replace(config.steering, min_confidence=0.0))
    with tempfile.TemporaryDirectory(prefix="kinect-nav-eval-") as tmp:
        replay(entry.path, every, Path(tmp) / "out.jsonl", progress=False, on_result=on_result)
    return tally


def select_families(entries: list[Entry], families: Optional[Iterable[str]] = None,
                    exclude: Optional[Iterable[str]] = None) -> list[Entry]:
    """The entries of the given families (all when None), less the excluded ones; an unknown
    family name is a usage error naming the suite's families."""
    families, exclude = list(families or []), list(exclude or [])
    known = list(dict.fromkeys(e.family for e in entries))
    unknown = [f for f in families + exclude if f not in known]
    if unknown:
        raise UsageError(f"unknown famil{'y' if len(unknown) == 1 else 'ies'} {', '.join(unknown)} "
                         f"(the suite has: {', '.join(known)})")
    out = [e for e in entries if (not families or e.family in families) and e.family not in exclude]
    if not out:
        raise UsageError("no recording left after the family selection")
    return out


def evaluate_suite(suite_dir: str | Path | Iterable[str | Path], config: Config,
                   replay_dir: str | Path | None = None, progress: bool = False,
                   families: Optional[Iterable[str]] = None,
                   exclude_families: Optional[Iterable[str]] = None) -> dict:
    """Score every recording of one suite directory, or of several pooled (their scenarios
    are then named ``<suite>/<name>``), restricted to ``families`` and less
    ``exclude_families`` when given."""
    dirs = [Path(suite_dir)] if isinstance(suite_dir, (str, Path)) else [Path(d) for d in suite_dir]
    if not dirs:
        raise UsageError("no suite directory given")
    if len(dirs) > 1 and replay_dir is not None:
        raise UsageError("--replay-dir scores one suite's replay output; give one suite directory with it")
    if len({d.resolve() for d in dirs}) < len(dirs):
        raise UsageError("the same suite directory is given twice")
    short = len({d.name for d in dirs}) == len(dirs)   # name scenarios by the suite's name, else its path
    entries: list[tuple[str, Entry]] = []
    for d in dirs:
        for e in suite_entries(d):
            entries.append((e.name if len(dirs) == 1 else f"{d.name if short else d}/{e.name}", e))
    chosen = {id(e) for e in select_families([e for _, e in entries], families, exclude_families)}
    entries = [(k, e) for k, e in entries if id(e) in chosen]
    per_scen: dict[str, Tally] = {}
    per_fam: dict[str, Tally] = {}
    total = Tally()
    for i, (key, e) in enumerate(entries):
        if progress:
            sys.stderr.write(f"\r[{i + 1}/{len(entries)}] {key:<30}")
            sys.stderr.flush()
        t = evaluate_recording(e, config, Path(replay_dir) if replay_dir else None)
        per_scen[key] = t
        per_fam.setdefault(e.family, Tally()).add(t)
        total.add(t)
    if progress:
        sys.stderr.write("\n")
    return {
        "suite": ", ".join(str(d) for d in dirs),
        "suites": [str(d) for d in dirs],
        "mode": config.detect.mode,
        "selected_families": list(per_fam),
        "families": {f: t.metrics() for f, t in per_fam.items()},
        "scenarios": {k: dict(family=e.family, **per_scen[k].metrics()) for k, e in entries},
        "overall": total.metrics(),
        "targets": TARGETS,
        "wrong_steer_definition": {"heading_deg": WRONG_HEADING_DEG, "offset_cm": WRONG_OFFSET_CM},
        "reliability": total.reliability(),
        "family_reliability": {f: t.reliability() for f, t in per_fam.items()},
    }


# --------------------------------------------------------------------------- table

_COLS = [("detection_rate", "det%", 100, "{:.1f}"), ("false_detection_rate", "false%", 100, "{:.1f}"),
         ("wrong_steer_rate", "wrong%", 100, "{:.1f}"),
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
            ("wrong_steer_rate", "wrg%", 100, "{:.1f}"), ("heading_mae_deg", "hdg", 1, "{:.2f}"), ("offset_mae_cm", "off", 1, "{:.2f}"),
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


def format_reliability(report: dict) -> str:
    """The overall reliability table: per confidence threshold, detection and wrong steers."""
    lines = [f"reliability ({report['mode']}): frames detected with confidence >= threshold; a wrong steer is "
             f"> {WRONG_HEADING_DEG:g} deg or > {WRONG_OFFSET_CM:g} cm off",
             f"{'conf>=':>7}{'det%':>8}{'wrong%':>8}{'wrong':>7}{'of':>6}{'false%':>8}"]
    for r in report["reliability"]:
        lines.append(f"{r['threshold']:>7.2f}{_fmt(r['detection_rate'], 100, '{:.1f}'):>8}"
                     f"{_fmt(r['wrong_steer_rate'], 100, '{:.2f}'):>8}{r['wrong_steers']:>7}{r['detected']:>6}"
                     f"{_fmt(r['false_detection_rate'], 100, '{:.1f}'):>8}")
    return "\n".join(lines)


def reliability_plot(reports: list[dict], path: str | Path, min_confidence: Optional[float] = None,
                     size: tuple[int, int] = (800, 500)) -> None:
    """Draw the reliability curves of one or more reports (one colour per mode) as a PNG:
    detection rate (solid, left axis 0-100 %) and wrong-steer rate (dashed, right axis,
    0 to the next 5 % above the largest) against the confidence threshold, with the
    configured threshold as a vertical line when given."""
    w, h = size
    left, right, top, bottom = 70, 80, 40, 60
    img = np.full((h, w, 3), 255, np.uint8)
    pw, ph = w - left - right, h - top - bottom
    worst = max([r["wrong_steer_rate"] or 0.0 for rep in reports for r in rep["reliability"]] + [0.0])
    wmax = max(0.05, math.ceil(worst / 0.05 - 1e-9) * 0.05)

    def xy(th: float, frac: float) -> tuple[int, int]:
        return int(round(left + th * pw)), int(round(top + (1.0 - frac) * ph))

    font, grey, black = cv2.FONT_HERSHEY_SIMPLEX, (200, 200, 200), (0, 0, 0)
    for i in range(11):
        x0, y0 = xy(0.0, i / 10)
        cv2.line(img, (x0, y0), (left + pw, y0), grey, 1)
        cv2.putText(img, f"{10 * i}", (left - 35, y0 + 5), font, 0.4, black, 1, cv2.LINE_AA)
        cv2.putText(img, f"{100 * wmax * i / 10:.1f}", (left + pw + 8, y0 + 5), font, 0.4, black, 1, cv2.LINE_AA)
        xt, _ = xy(i / 10, 0.0)
        cv2.line(img, (xt, top), (xt, top + ph), grey, 1)
        cv2.putText(img, f"{i / 10:.1f}", (xt - 10, top + ph + 18), font, 0.4, black, 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (left + pw, top + ph), black, 1)
    cv2.putText(img, "confidence threshold", (left + pw // 2 - 80, h - 15), font, 0.5, black, 1, cv2.LINE_AA)
    cv2.putText(img, "detected %", (8, top - 15), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.putText(img, "wrong steers % (dashed)", (w - right - 150, top - 15), font, 0.45, black, 1, cv2.LINE_AA)
    if min_confidence is not None:
        x, _ = xy(min_confidence, 0.0)
        cv2.line(img, (x, top), (x, top + ph), (0, 140, 255), 1)
        cv2.putText(img, f"daemon.min_confidence {min_confidence:g}", (x + 4, top + 14), font, 0.4, (0, 140, 255), 1,
                    cv2.LINE_AA)
    colours = [(200, 80, 0), (0, 150, 0), (0, 0, 220), (150, 0, 150)]
    for k, rep in enumerate(reports):
        col = colours[k % len(colours)]
        rows = rep["reliability"]
        det = [xy(r["threshold"], r["detection_rate"] or 0.0) for r in rows]
        cv2.polylines(img, [np.array(det, np.int32)], False, col, 2, cv2.LINE_AA)
        pts = [xy(r["threshold"], (r["wrong_steer_rate"] or 0.0) / wmax) for r in rows
               if r["wrong_steer_rate"] is not None]
        for a, b in zip(pts[:-1], pts[1:]):          # dashed: every other half segment
            mid = ((a[0] + b[0]) // 2, (a[1] + b[1]) // 2)
            cv2.line(img, a, mid, col, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 3, col, -1, cv2.LINE_AA)
        cv2.putText(img, rep["mode"], (left + 10 + 130 * k, top + ph - 10), font, 0.5, col, 1, cv2.LINE_AA)
    if not cv2.imwrite(str(path), img):
        raise UsageError(f"{path}: cannot write the plot (a .png path in an existing directory?)")
