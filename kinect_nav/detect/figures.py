"""The before/after figures of docs/algorithm.md (``python -m kinect_nav.detect.figures SUITE_DIR OUTDIR``).

SUITE_DIR is ``kinect-nav synth OUTDIR --suite`` output.  Writes
``detect_montage.png`` (the replay debug montage of a paper-conditions frame),
``detect_broken_before_after.png`` (a broken-edge frame: the paper's growth,
which stops at the break, next to the bridged edges) and
``detect_lighting_before_after.png`` (a hard-sunlight frame: the dominant-colour
map of the paper's RGB octree next to the chromaticity octree) and
``detect_verify.png`` (the proposals and the verified pair on a path between
strips of ground foil at the same height, stems standing on the foil).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from kinect_nav.config import load_config
from kinect_nav.detect.sources import Source
from kinect_nav.pipeline import Pipeline
from kinect_nav.recordings import open_recording


def _frame(rec_dir: Path, index: int):
    rec = open_recording(rec_dir)
    for f in rec:
        if f.index == index:
            return rec, f
    raise SystemExit(f"{rec_dir}: no frame {index}")


def _label(img: np.ndarray, text: str) -> np.ndarray:
    img = np.ascontiguousarray(img)
    cv2.rectangle(img, (0, 0), (img.shape[1], 22), (0, 0, 0), -1)
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _edges_over(color: np.ndarray, edges: np.ndarray, truth: np.ndarray | None) -> np.ndarray:
    out = (color.astype(np.float32) * 0.5).astype(np.uint8)
    if truth is not None:
        out[truth > 0] = (255, 255, 255)
    k = np.ones((3, 3), np.uint8)
    out[cv2.dilate((edges == 1).astype(np.uint8), k) > 0] = (255, 60, 60)
    out[cv2.dilate((edges == 2).astype(np.uint8), k) > 0] = (60, 140, 255)
    return out


def _process(rec, frame, sets=(), debug=True):
    cfg = load_config(None, list(sets))
    return Pipeline(cfg, rec.calibration).process(frame, debug=debug)


#: proposal sources and their colours (RGB) in :func:`proposals_over`
SOURCE_COLOURS = {Source.PAPER: (255, 220, 0), Source.SEGMENT: (255, 0, 255), Source.HEIGHT_STEP: (0, 230, 0),
                  Source.FOOT: (0, 220, 255), Source.MATERIAL: (255, 140, 0), Source.OVERHEAD: (0, 255, 160),
                  Source.PARALLEL: (255, 255, 255), Source.CHROMA: (120, 120, 255)}


def proposals_over(color: np.ndarray, det) -> np.ndarray:
    """The verification stage's proposals (thin, coloured by source) and the verified pair
    (thick: left red, right blue) over the darkened colour image; needs ``debug=True``."""
    return draw_proposals(color, (det.debug or {}).get("proposals", []), det.left.line, det.right.line)


def draw_proposals(color: np.ndarray, proposals, left, right, thick: int = 3) -> np.ndarray:
    """:func:`proposals_over` from its parts: (source, line, on-floor) proposals and the pair's lines."""
    out = (color.astype(np.float32) * 0.45).astype(np.uint8)
    for src, line, _on in proposals:
        p0 = (int(round(line.col(line.row_min))), int(line.row_min))
        p1 = (int(round(line.col(line.row_max))), int(line.row_max))
        cv2.line(out, p0, p1, SOURCE_COLOURS.get(src, (200, 200, 200)), 1, cv2.LINE_AA)
    for line, rgb in ((left, (255, 60, 60)), (right, (60, 140, 255))):
        if line is not None:
            lo, hi = line.row_min, line.row_max
            cv2.line(out, (int(round(line.col(lo))), lo), (int(round(line.col(hi))), hi), rgb, thick,
                     cv2.LINE_AA)
    y = 40
    for src, rgb in SOURCE_COLOURS.items():
        cv2.putText(out, src, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, rgb, 1, cv2.LINE_AA)
        y += 16
    return out


def verify_figure() -> np.ndarray:
    """The proposals and the pair the verification keeps, on the analytic foil scene, beside the
    paper's steps alone on the same frame."""
    from kinect_nav.detect import Detector
    from kinect_nav.detect.simple_scene import SimpleScene, render
    from kinect_nav.geometry import Mount
    from kinect_nav.recordings import default_calibration

    cal = default_calibration("tum")
    scene = SimpleScene(foil_m=0.35, stem_spacing_m=0.4, floor_rgb=(150, 150, 150), heading_rad=0.12,
                        offset_m=0.06)
    rgb, depth, truth = render(scene, cal.color, Mount())
    tiles = []
    for sets, name in ((["detect.verify=false"], "the paper's steps alone"),
                       ([], "proposals; the verified pair (thick)")):
        det = Detector(load_config(None, sets).detect, cal).detect(rgb, depth, debug=True)
        img = proposals_over(rgb, det) if not sets else _edges_over(rgb, det.edges, truth)
        tiles.append(_label(img, name + (f", score {det.score:.2f}" if not sets else "")))
    return np.hstack(tiles)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    suite, out = Path(argv[0]), Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    from kinect_nav.replay import montage

    cv2.imwrite(str(out / "detect_verify.png"), cv2.cvtColor(verify_figure(), cv2.COLOR_RGB2BGR))

    rec, f = _frame(suite / "paper_concrete", 3)
    pipe = Pipeline(load_config(None), rec.calibration)
    r = pipe.process(f, debug=True)
    cv2.imwrite(str(out / "detect_montage.png"), cv2.cvtColor(montage(f.color, r, pipe), cv2.COLOR_RGB2BGR))

    rec, f = _frame(suite / "broken_gaps", 4)
    truth = cv2.imread(str(suite / "broken_gaps" / "truth" / f"{f.index:06d}.png"), cv2.IMREAD_UNCHANGED)
    before = _process(rec, f, ["detect.bridge_gaps=false", "detect.boundary_fill=false"])
    after = _process(rec, f)
    row = np.hstack([_label(_edges_over(f.color, before.edges, truth), "growth only (stops at breaks)"),
                     _label(_edges_over(f.color, after.edges, truth), "bridged along the robust edge line")])
    cv2.imwrite(str(out / "detect_broken_before_after.png"), cv2.cvtColor(row[200:], cv2.COLOR_RGB2BGR))

    rec, f = _frame(suite / "sunlight_shadows", 2)
    tiles = []
    for sets, name in ((["detect.color_space=rgb", "detect.dominant_merge_share=0", "detect.depth_veto=false"],
                        "RGB octree (paper): dominant-colour map"),
                       ([], "chromaticity octree + floor merge + depth veto")):
        r = _process(rec, f, sets)
        d = r.debug
        r0, s = int(d["roi_row"][0]), int(d["scale"][0])
        m = np.zeros(f.color.shape[:2], bool)
        big = np.repeat(np.repeat(d["dominant_map"], s, 0), s, 1)
        m[r0:r0 + big.shape[0], : big.shape[1]] = big[: m.shape[0] - r0]
        img = (f.color.astype(np.float32) * 0.6).astype(np.uint8)
        img[m] = (0.4 * img[m] + 0.6 * np.array([255, 0, 255])).astype(np.uint8)
        tiles.append(_label(_edges_over(img, r.edges, None), name))
    cv2.imwrite(str(out / "detect_lighting_before_after.png"),
                cv2.cvtColor(np.hstack(tiles)[200:], cv2.COLOR_RGB2BGR))
    print(f"figures written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
