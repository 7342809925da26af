"""``kinect-nav replay``: run the pipeline over a recording (shared/specs/replay-output.md).

Every colour frame is processed in order, as fast as possible; one JSON object
per colour frame (bad frames included: ``detected`` false, ``confidence`` 0 and
``error``) goes to the JSONL file.  Optionally one edge label PNG per frame
(``{frame:06d}.png``, 0/1/2, the colour image's size) and one debug montage per
frame (the paper's figures 6 and 7: the intermediate maps, labelled).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, TextIO

import cv2
import numpy as np

from kinect_nav.config import Config
from kinect_nav.detect.sources import WIDTH_SEARCH_TERM
from kinect_nav.errors import RecordingError, UsageError
from kinect_nav.geometry import Mount
from kinect_nav.pipeline import Pipeline, Result
from kinect_nav.recordings import BagOptions, open_recording
from kinect_nav.telemetry.overlay import centre_line_pixels

log = logging.getLogger(__name__)


@dataclass
class ReplaySummary:
    frames: int = 0
    detected: int = 0
    bad: int = 0
    ms: list = field(default_factory=list)
    wall_s: float = 0.0
    setup_ms: float = 0.0       # the per-calibration tables, built before the first frame

    @property
    def median_ms(self) -> float:
        return float(np.median(self.ms)) if self.ms else 0.0

    @property
    def p99_ms(self) -> float:
        return float(np.percentile(self.ms, 99)) if self.ms else 0.0

    def line(self) -> str:
        pct = 100.0 * self.detected / self.frames if self.frames else 0.0
        return (f"replay: {self.frames} frames, detected {pct:.1f}% ({self.detected}), bad frames {self.bad}, "
                f"median {self.median_ms:.2f} ms, p99 {self.p99_ms:.2f} ms per frame "
                f"(set-up {self.setup_ms:.0f} ms before the first)")


def _mount_from_config(config: Config) -> Mount:
    m = config.sensor.mount
    return Mount(m.height_m, m.tilt_down_deg, m.roll_deg)


class _Progress:
    def __init__(self, total: int, stream: TextIO):
        self.total, self.stream = total, stream
        self.last = 0.0

    def update(self, done: int, detected: int) -> None:
        now = time.monotonic()
        if now - self.last < 0.1 and done < self.total:
            return
        self.last = now
        n = 30
        frac = done / self.total if self.total else 1.0
        bar = "#" * int(frac * n) + "-" * (n - int(frac * n))
        self.stream.write(f"\r[{bar}] {done}/{self.total} frames, {detected} detected")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def replay(recording: str | Path, config: Config, jsonl: str | Path | None, edges_dir: str | Path | None = None,
           debug_dir: str | Path | None = None, progress: bool | None = None,
           on_result: Optional[Callable[[Result], None]] = None,
           bag: Optional[BagOptions] = None, telemetry=None, realtime: bool = False, loop: bool = False,
           stop: Optional[threading.Event] = None) -> ReplaySummary:
    """Replay one recording; returns the summary (the JSONL and images are written as it goes).

    ``bag``: topic overrides and calibration file of a ROS bag (default: the configuration's
    ``capture.*_topic`` keys).  ``telemetry`` (kinect_nav.telemetry): every frame is also
    published, with its timestamp as log time.  ``realtime``: frames paced by their
    timestamps; ``loop``: start again at the end (a new drive: the filter is reset; log
    times keep increasing by one recording's span per pass); ``stop`` (an Event, set by a
    signal handler): end after the current frame.  ``jsonl`` None: no JSONL file.
    """
    rec = open_recording(recording, mount=_mount_from_config(config),
                         bag=bag if bag is not None else BagOptions.from_config(config))
    calib = rec.calibration
    pipe = Pipeline(config, calib)
    out_path = Path(jsonl) if jsonl is not None else None
    if out_path is not None and out_path.is_dir():
        raise UsageError(f"{out_path}: is a directory (--jsonl names the output file)")
    for d in (edges_dir, debug_dir):
        if d is not None:
            try:
                Path(d).mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise UsageError(f"{d}: cannot create directory ({exc.strerror})") from exc
    if progress is None:
        progress = sys.stderr.isatty() and not loop
    bar = _Progress(len(rec), sys.stderr) if progress else None
    summary = ReplaySummary()
    # the per-calibration tables and first calls, before the first frame (as the daemon does when
    # its camera comes up): each frame's ``ms`` is then its own work, the first frame's included
    summary.setup_ms = 1e3 * pipe.warm_up()
    log.debug("per-calibration set-up: %.1f ms", summary.setup_ms)
    stop = stop or threading.Event()
    times = rec.timestamps()
    span = (times[-1] - times[0] + _frame_interval(times)) if times else 0.0
    t0 = time.monotonic()
    try:
        fh = open(out_path, "w", encoding="utf-8") if out_path is not None else contextlib.nullcontext()
    except OSError as exc:
        raise UsageError(f"{out_path}: cannot write ({exc.strerror})") from exc
    passes = 0
    with fh:
        while not stop.is_set():
            if passes:
                pipe.reset()
            for frame in rec:
                if realtime and times:
                    due = t0 + passes * span + (frame.timestamp - times[0])
                    if stop.wait(max(0.0, due - time.monotonic())):
                        break
                res = pipe.process(frame, debug=debug_dir is not None)
                summary.frames += 1
                summary.detected += int(res.detected)
                if res.error is not None:
                    summary.bad += 1
                    log.warning("frame %d: %s", res.index, res.error)
                else:
                    summary.ms.append(res.ms)
                if out_path is not None:
                    fh.write(json.dumps(res.to_json(), allow_nan=False) + "\n")
                if telemetry is not None:
                    telemetry.frame(frame, res, calib, log_time_ns=int(round((res.timestamp + passes * span) * 1e9)))
                if edges_dir is not None:
                    edges = res.edges
                    if edges is None:
                        shape = (frame.color.shape[:2] if frame.color is not None
                                 else (calib.color.height, calib.color.width))
                        edges = np.zeros(shape, np.uint8)
                    _imwrite(Path(edges_dir) / f"{res.index:06d}.png", edges)
                if debug_dir is not None:
                    _imwrite(Path(debug_dir) / f"{res.index:06d}.png",
                             cv2.cvtColor(montage(frame.color, res, pipe), cv2.COLOR_RGB2BGR))
                if on_result is not None:
                    on_result(res)
                if bar:
                    bar.update(summary.frames, summary.detected)
                if stop.is_set():
                    break
            passes += 1
            if not loop or len(rec) == 0:
                break
    if bar:
        bar.close()
    summary.wall_s = time.monotonic() - t0
    if summary.frames == 0 and not stop.is_set():
        raise RecordingError(f"{recording}: the recording has no colour frames")
    return summary


def _frame_interval(times: list[float]) -> float:
    """The median gap between frames (1/30 s for a single frame): the pause before a loop restarts."""
    gaps = np.diff(times)
    gaps = gaps[gaps > 0]
    return float(np.median(gaps)) if gaps.size else 1.0 / 30.0


def _imwrite(path: Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img):
        raise UsageError(f"{path}: cannot write image")


# --------------------------------------------------------------------------- debug montage

_TILE_W, _TILE_H = 320, 240


def _to_full(m: np.ndarray, r0: int, s: int, h: int, w: int) -> np.ndarray:
    """A reduced ROI map back on the full image grid (nearest)."""
    m = np.asarray(m)
    big = np.repeat(np.repeat(m, s, axis=0), s, axis=1) if s > 1 else m
    out = np.zeros((h, w) + m.shape[2:], m.dtype)
    hh, ww = min(big.shape[0], h - r0), min(big.shape[1], w)
    out[r0:r0 + hh, :ww] = big[:hh, :ww]
    return out


def _tile(img: np.ndarray, label: str) -> np.ndarray:
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    t = cv2.resize(np.ascontiguousarray(img, np.uint8), (_TILE_W, _TILE_H), interpolation=cv2.INTER_AREA)
    cv2.rectangle(t, (0, 0), (_TILE_W, 18), (0, 0, 0), -1)
    cv2.putText(t, label, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return t


def _overlay(color: np.ndarray, mask: np.ndarray, rgb: tuple, alpha: float = 0.55) -> np.ndarray:
    out = color.astype(np.float32).copy()
    m = mask.astype(bool)
    out[m] = out[m] * (1 - alpha) + np.array(rgb, np.float32) * alpha
    return out.astype(np.uint8)


def _floor_line_pixels(line, calib, y0: float, y1: float):
    return centre_line_pixels(line.x0, line.slope, calib, y0, y1)


def montage(color: Optional[np.ndarray], res: Result, pipe: Pipeline) -> np.ndarray:
    """A 3x3 picture of the pipeline's stages for one frame (RGB uint8)."""
    calib = pipe.calibration
    h, w = (color.shape[:2] if color is not None else (calib.color.height, calib.color.width))
    blank = np.zeros((h, w, 3), np.uint8)
    if color is None or res.debug is None:
        tiles = [_tile(blank, f"frame {res.index}: {res.error or 'no data'}")] + [_tile(blank, "")] * 8
        return _grid(tiles)
    d = res.debug
    r0 = int(d.get("roi_row", [0])[0])
    s = int(d.get("scale", [1])[0])
    grey = cv2.cvtColor(cv2.cvtColor(color, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB) // 2

    def full(key):
        return _to_full(d[key], r0, s, h, w) if key in d else np.zeros((h, w), bool)

    tiles = [_tile(color, f"colour #{res.index}")]
    tiles.append(_tile(_overlay(grey, full("candidates"), (255, 200, 0)), "candidate set (floor height)"))
    tiles.append(_tile(_overlay(grey, full("candidate_map"), (0, 200, 255)), "corridor-candidate-binary map"))
    tiles.append(_tile(_overlay(grey, full("dominant_map"), (255, 0, 255)), "dominant-colour-binary map"))
    if "palette_index" in d:
        means = d["palette_means"]
        pal = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                        [145, 30, 180], [70, 240, 240], [240, 50, 230]] * 8, np.uint8)
        pidx = np.full((h, w), 255, np.intp)
        pi = _to_full(d["palette_index"], r0, s, h, w).astype(np.intp)
        pidx[r0:] = pi[r0:]
        qimg = np.where((pidx < len(pal))[..., None], pal[np.minimum(pidx, len(pal) - 1)], 0).astype(np.uint8)
        dom = ",".join(str(int(x)) for x in d["dominant"])
        tiles.append(_tile(qimg, f"octree palette ({len(means)}), dominant #{dom}"))
    else:
        tiles.append(_tile(blank, "octree palette: not used (depth only)"))
    root = cv2.dilate(full("root_edges").astype(np.uint8), np.ones((3, 3), np.uint8))
    tiles.append(_tile(_overlay(grey, root, (255, 255, 0), 0.9), "root edges (common)"))
    cz = np.zeros((h, w), np.uint8)
    if "canny" in d:
        cz[r0:r0 + d["canny"].shape[0]] = d["canny"]
    tiles.append(_tile(cz, "Canny (median-filtered grey)"))
    e = res.edges if res.edges is not None else np.zeros((h, w), np.uint8)
    ek = np.ones((3, 3), np.uint8)
    fe = _overlay(grey, cv2.dilate((e == 1).astype(np.uint8), ek), (255, 60, 60), 0.95)
    fe = _overlay(fe, cv2.dilate((e == 2).astype(np.uint8), ek), (60, 120, 255), 0.95)
    tiles.append(_tile(fe, "final edges (left red, right blue)"))
    # fitted lines and centre line
    img = color.copy()
    est = d.get("estimate")
    sc = 1
    if est is not None and est.left is not None and est.right is not None:
        L, R = est.left, est.right
        y0 = max(0.3, min(L.y_near, R.y_near))
        y1 = max(L.y_far, R.y_far)
        for ln, col in ((L, (255, 60, 60)), (R, (60, 120, 255))):
            p = _floor_line_pixels(ln, calib, ln.y_near, ln.y_far)
            if len(p) > 1:
                cv2.polylines(img, [np.round(p).astype(np.int32)], False, col, 2, cv2.LINE_AA)
        from kinect_nav.steering import FloorLine

        cl = FloorLine(0.5 * (L.x0 + R.x0), math.tan(0.5 * (L.heading + R.heading)), y0, y1, 1.0)
        p = _floor_line_pixels(cl, calib, y0, y1)
        if len(p) > 1:
            cv2.polylines(img, [np.round(p).astype(np.int32)], False, (255, 255, 0), 3, cv2.LINE_AA)
    if res.detected:
        txt = f"heading {math.degrees(res.heading_rad):+.1f} deg  offset {100 * res.offset_m:+.1f} cm  conf {res.confidence:.2f}"
    else:
        why = (res.extras or {}).get("reason", res.error or "")
        txt = f"not detected ({why})"
    if "proposals" in d:   # the verification stage (full mode)
        from kinect_nav.detect.figures import draw_proposals

        left, right, score = d.get("pair", (None, None, 0.0))
        tiles.append(_tile(draw_proposals(color, d["proposals"], left, right, thick=4),
                           f"proposals (by source) + verified pair, score {score:.2f}"))
        terms = pair_terms_text(d.get("pair_terms"))
        if terms:
            _caption(tiles[-1], terms, (255, 255, 255), 0.34)
    tiles.append(_tile(img, "fitted edges + centre line"))
    _caption(tiles[-1], txt, (255, 255, 0), 0.38)
    return _grid(tiles)


def caption_scale(text: str, scale: float, width: int = _TILE_W - 8) -> float:
    """``scale``, or the smaller one at which ``text`` fits in ``width`` pixels (a long line of
    terms is shrunk to fit the tile rather than cut off at its edge)."""
    for _ in range(8):     # (the text's width is not quite proportional to the scale)
        w = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]
        if w <= width:
            break
        scale *= 0.97 * width / w
    return scale


def _caption(tile: np.ndarray, text: str, colour: tuple, scale: float) -> None:
    """One line of text on a black band along the foot of a montage tile (in place), shrunk to
    fit the tile's width."""
    cv2.rectangle(tile, (0, _TILE_H - 18), (_TILE_W, _TILE_H), (0, 0, 0), -1)
    cv2.putText(tile, text, (4, _TILE_H - 5), cv2.FONT_HERSHEY_SIMPLEX, caption_scale(text, scale), colour, 1,
                cv2.LINE_AA)


def pair_terms_text(terms: Optional[dict]) -> str:
    """One line of the verified pair's terms for the montage (docs/algorithm.md, "The decision"):
    what the floor says (on the floor, one material, each side's difference), the inner-line
    rule (and where the inside splits into two materials), what the pair's proposal sources keep
    of its score (a height step's trust), and what took the margin (a rival's score, a group of
    one corridor's edges)."""
    if not terms:
        return ""
    out = [f"geo {terms.get('geometry', 0):.2f}", f"floor {terms.get('inside_floor', 0):.2f}",
           f"one material {terms.get('uniform', 0):.2f}"]
    side = terms.get("outside")
    if side:
        out.append("outside " + "/".join(f"{x:.2f}" for x in side))
    if terms.get("inner_line", 1.0) < 1.0:
        out.append(f"inner {terms['inner_line']:.1f}")
    if "split" in terms:
        out.append(f"split at strip {terms['split']}")
    if "trust" in terms:
        out.append(f"trust {terms['trust']:.1f}")
    if "rival" in terms:
        out.append(f"rival {terms['rival']:.2f}")
    if terms.get(WIDTH_SEARCH_TERM):
        out.append("edge found at the remembered width")
    if "width_m" in terms:
        out.append(f"w {terms['width_m']:.2f} m")
    return "  ".join(out)


def _grid(tiles: list[np.ndarray]) -> np.ndarray:
    """Tiles in rows of three (the last row padded with black)."""
    tiles = list(tiles) + [np.zeros_like(tiles[0])] * (-len(tiles) % 3)
    rows = [np.hstack(tiles[i:i + 3]) for i in range(0, len(tiles), 3)]
    return np.vstack(rows)
