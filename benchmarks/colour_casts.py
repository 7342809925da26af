"""The detector under colour casts of the light or the camera (docs/accuracy.md, round 21).

    .venv/bin/python benchmarks/colour_casts.py SUITE_DIR [SUITE_DIR ...] [--casts green,warm]
        [--work out/casts] [--json OUT]

Each suite is copied once per cast into ``--work`` with every colour frame multiplied by the
cast's per-channel gains (clipped to 8 bits, written losslessly); depth, calibration, truth and
the rest are symbolic links to the originals.  ``kinect-nav eval`` then scores every copy and
the originals, and a table gives detection, wrong steers and false detections per cast.

The casts are what another camera's white balance or a greenhouse's light does to a frame:
a green shade net or canopy light, an evening sun, a cool overcast balance, a magenta cast, a
mild green one.  They are not in ``kinect-nav synth``: the generator's camera balances its white
the same way in every recording, and the independent suite's camera need not.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

#: (R, G, B) gains of each cast
CASTS = {
    "green": (0.94, 1.08, 0.94),
    "warm": (1.12, 1.0, 0.88),
    "cool": (0.88, 1.0, 1.12),
    "magenta": (1.06, 0.90, 1.06),
    "mildgreen": (0.97, 1.05, 0.97),
}


def _tint(bgr: np.ndarray, rgb_gains) -> np.ndarray:
    g = np.array(rgb_gains[::-1], np.float32)          # OpenCV reads B, G, R
    return np.clip(np.rint(bgr.astype(np.float32) / 255.0 * g * 255.0), 0, 255).astype(np.uint8)


def _is_colour_frame(rel: Path) -> bool:
    return (rel.parent.name == "rgb" and rel.suffix == ".png") or (rel.name.startswith("r-") and rel.suffix == ".ppm")


def tinted_copy(src: Path, dst: Path, gains) -> Path:
    """``dst``: ``src`` with every colour frame (TUM ``rgb/*.png``, fakenect ``r-*.ppm``) tinted
    and everything else linked.  Kept where it exists (a second run reuses it)."""
    done = dst / ".complete"
    if done.exists():
        return dst
    for path in sorted(src.rglob("*")):
        rel = path.relative_to(src)
        out = dst / rel
        if path.is_dir():
            out.mkdir(parents=True, exist_ok=True)
            continue
        out.parent.mkdir(parents=True, exist_ok=True)
        if _is_colour_frame(rel):
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is None:
                raise SystemExit(f"colour_casts: cannot read {path}")
            cv2.imwrite(str(out), _tint(img, gains))
        elif not out.exists():
            os.symlink(path.resolve(), out)
    done.write_text("")
    return dst


def _eval(suites, out_json: Path) -> dict:
    cmd = [sys.executable, "-m", "kinect_nav", "eval", *map(str, suites), "--out", str(out_json)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    doc = json.loads(out_json.read_text())
    rep = (doc["reports"][0] if "reports" in doc else doc)["overall"]
    n_det = round(rep["detection_rate"] * rep["frames_visible"])
    n_false = round((rep["false_detection_rate"] or 0.0) * rep["frames_negative"])
    return {"frames": rep["frames_visible"], "negatives": rep["frames_negative"], "detected": n_det,
            "detection_rate": rep["detection_rate"], "wrong_steers": rep["wrong_steers"],
            "wrong_steer_rate": rep["wrong_steer_rate"], "false": n_false}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suites", nargs="+", type=Path)
    ap.add_argument("--casts", default=",".join(CASTS), help="comma-separated: " + ", ".join(CASTS))
    ap.add_argument("--work", type=Path, default=Path("out/casts"))
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    casts = [c for c in a.casts.split(",") if c]
    unknown = [c for c in casts if c not in CASTS]
    if unknown:
        ap.error(f"unknown cast {unknown[0]!r}; known: {', '.join(CASTS)}")
    for s in a.suites:
        if not s.is_dir():
            ap.error(f"not a directory: {s}")
    a.work.mkdir(parents=True, exist_ok=True)
    rows = {"none": _eval(a.suites, a.work / "eval-none.json")}
    for c in casts:
        copies = [tinted_copy(s, a.work / c / s.name, CASTS[c]) for s in a.suites]
        rows[c] = _eval(copies, a.work / f"eval-{c}.json")
    print(f"{'cast':10s} {'gains (R, G, B)':18s} {'detected':>16s} {'wrong steers':>16s} {'false':>6s}")
    for c, r in rows.items():
        g = CASTS.get(c, (1.0, 1.0, 1.0))
        print(f"{c:10s} {str(g):18s} {r['detected']:6d} ({100 * r['detection_rate']:4.1f} %) "
              f"{r['wrong_steers']:6d} ({100 * r['wrong_steer_rate']:3.1f} %) {r['false']:6d}")
    if a.json:
        a.json.write_text(json.dumps({"casts": {c: CASTS.get(c) for c in rows}, "results": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
