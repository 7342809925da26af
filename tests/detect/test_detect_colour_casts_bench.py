"""The colour-cast benchmark's copies (benchmarks/colour_casts.py): colour frames tinted, everything else linked."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np

_SPEC = importlib.util.spec_from_file_location(
    "colour_casts", Path(__file__).resolve().parents[2] / "benchmarks" / "colour_casts.py")
colour_casts = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(colour_casts)


def test_a_tinted_copy_changes_the_colour_frames_only(tmp_path):
    src = tmp_path / "suite" / "rec"
    (src / "rgb").mkdir(parents=True)
    (src / "depth").mkdir()
    bgr = np.full((4, 6, 3), (100, 150, 200), np.uint8)           # B, G, R as OpenCV writes
    cv2.imwrite(str(src / "rgb" / "000001.png"), bgr)
    cv2.imwrite(str(src / "r-1.0-0.ppm"), bgr)
    depth = np.full((4, 6), 1234, np.uint16)
    cv2.imwrite(str(src / "depth" / "000001.png"), depth)
    (src / "truth.jsonl").write_text("{}\n")
    dst = colour_casts.tinted_copy(src, tmp_path / "green" / "rec", colour_casts.CASTS["green"])
    for f in ("rgb/000001.png", "r-1.0-0.ppm"):
        out = cv2.imread(str(dst / f), cv2.IMREAD_COLOR)
        # R, G, B x 0.94, 1.08, 0.94
        assert out[0, 0].tolist() == [round(100 * 0.94), round(150 * 1.08), round(200 * 0.94)]
    assert (dst / "depth" / "000001.png").is_symlink()
    assert np.array_equal(cv2.imread(str(dst / "depth" / "000001.png"), cv2.IMREAD_UNCHANGED), depth)
    assert (dst / "truth.jsonl").resolve() == (src / "truth.jsonl").resolve()
    assert not (dst / "rgb" / "000001.png").is_symlink()
