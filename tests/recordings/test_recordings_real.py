"""The readers on the two real Kinect v1 frames of shared/data/kinect-v1-real."""

import shutil

import cv2
import numpy as np
import pytest

from kinect_nav.geometry import KINECT_COLOR_INTRINSICS, raw_to_metres, register_depth
from kinect_nav.recordings import open_recording
from kinect_nav.recordings.pnm import read_pgm16_le, read_ppm


def make_fakenect_dir(real_data, tmp_path, calibration=True):
    d = tmp_path / "nyu"
    d.mkdir()
    shutil.copy(real_data / "NYU_depth.pgm", d / "d-1294438429.285017-2318167767.pgm")
    shutil.copy(real_data / "NYU_color.ppm", d / "r-1294438429.290001-2318169455.ppm")
    if calibration:
        shutil.copy(real_data / "NYU_calibration.yaml", d / "calibration.yaml")
    (d / "INDEX.txt").write_text("d-1294438429.285017-2318167767.pgm\nr-1294438429.290001-2318169455.ppm\n")
    return d


def make_tum_dir(real_data, tmp_path):
    d = tmp_path / "tum"
    (d / "rgb").mkdir(parents=True)
    (d / "depth").mkdir()
    shutil.copy(real_data / "TUM_color.png", d / "rgb" / "1305031102.175304.png")
    shutil.copy(real_data / "TUM_depth.png", d / "depth" / "1305031102.160407.png")
    (d / "rgb.txt").write_text("# color images\n1305031102.175304 rgb/1305031102.175304.png\n")
    (d / "depth.txt").write_text("# depth maps\n1305031102.160407 depth/1305031102.160407.png\n")
    return d


def test_nyu_pgm_is_little_endian_raw_disparity(real_data):
    raw = read_pgm16_le(real_data / "NYU_depth.pgm", 640, 480)
    valid = raw[raw != 2047]
    assert 0.5 < valid.size / raw.size
    # the README: values about 800-1100; cv2.imread would byte-swap them to nonsense
    assert 780 <= np.percentile(valid, 1) and np.percentile(valid, 99) <= 1100
    swapped = cv2.imread(str(real_data / "NYU_depth.pgm"), cv2.IMREAD_UNCHANGED)
    assert swapped is not None and np.array_equal(swapped, raw.byteswap())


def test_fakenect_reader_decodes_real_nyu_frame(real_data, tmp_path):
    rec = open_recording(make_fakenect_dir(real_data, tmp_path))
    assert rec.layout == "fakenect" and len(rec) == 1
    assert rec.calibration.color.fx == pytest.approx(518.858)
    assert rec.calibration.depth_to_color.t[0] == pytest.approx(-0.025032)
    (f,) = list(rec)
    assert f.ok and f.index == 0 and f.timestamp == pytest.approx(1294438429.290001)
    assert f.color.shape == (480, 640, 3) and f.color.dtype == np.uint8
    assert np.array_equal(f.color, read_ppm(real_data / "NYU_color.ppm"))
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
    z = f.depth[f.depth > 0]
    assert 0.6 < (f.depth > 0).mean() < 0.95
    assert 1.0 < np.median(z) < 6.0 and z.max() < 10.0
    assert rec.problems == []


def test_fakenect_without_calibration_uses_kinect_defaults(real_data, tmp_path):
    rec = open_recording(make_fakenect_dir(real_data, tmp_path, calibration=False))
    assert rec.calibration.color == KINECT_COLOR_INTRINSICS
    assert rec.calibration.mount.height_m == 0.5


def test_tum_reader_decodes_real_frame(real_data, tmp_path):
    rec = open_recording(make_tum_dir(real_data, tmp_path))
    assert rec.layout == "tum" and len(rec) == 1
    (f,) = list(rec)
    assert f.ok and f.depth is not None  # 15 ms apart: a pair
    bgr = cv2.imread(str(real_data / "TUM_color.png"))
    assert np.array_equal(f.color, bgr[..., ::-1])
    d16 = cv2.imread(str(real_data / "TUM_depth.png"), cv2.IMREAD_UNCHANGED)
    assert np.allclose(f.depth, d16 / 5000.0, atol=1e-6)
    assert 0.5 < np.median(f.depth[f.depth > 0]) < 6.0
    assert rec.calibration.color.fx == 525.0 and rec.calibration.color.cx == 319.5


def _edge_distance(depth, color):
    """Mean distance (px, capped at 10) from depth discontinuities to colour Canny edges."""
    g = cv2.GaussianBlur(cv2.cvtColor(color, cv2.COLOR_RGB2GRAY), (5, 5), 0)
    dist = cv2.distanceTransform((cv2.Canny(g, 50, 150) == 0).astype(np.uint8), cv2.DIST_L2, 5)
    e = np.zeros(depth.shape, bool)
    for axis in (0, 1):
        a = np.moveaxis(depth, axis, 0)
        jump = np.abs(a[1:] - a[:-1]) > 0.05 * np.maximum(np.minimum(a[1:], a[:-1]), 0.1)
        both = (a[1:] > 0) & (a[:-1] > 0)
        np.moveaxis(e, axis, 0)[1:] |= jump & both
    return float(np.minimum(dist[e], 10).mean())


def test_registration_aligns_real_depth_edges_with_colour_edges(real_data, tmp_path):
    rec = open_recording(make_fakenect_dir(real_data, tmp_path))
    cal = rec.calibration
    (f,) = list(rec)
    raw = read_pgm16_le(real_data / "NYU_depth.pgm")
    unregistered = raw_to_metres(raw)
    reversed_ = register_depth(unregistered, cal.depth, cal.color, cal.depth_to_color.inverse())
    d_un = _edge_distance(unregistered, f.color)
    d_reg = _edge_distance(f.depth, f.color)
    d_rev = _edge_distance(reversed_, f.color)
    # measured here: 4.8 px unregistered, 2.8 px registered, 3.8 px with the baseline reversed
    assert d_reg < d_un - 1.0
    assert d_reg < d_rev - 0.5
