"""Telemetry without foxglove-sdk: the --live address, the overlay's geometry, the shipped layout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kinect_nav.errors import ConfigError
from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
from kinect_nav.recordings import Calibration
from kinect_nav.telemetry import parse_live
from kinect_nav.telemetry.overlay import corridor_lines

ROOT = Path(__file__).resolve().parents[2]


def test_parse_live():
    assert parse_live("8765") == ("127.0.0.1", 8765)
    assert parse_live("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_live("[::1]:9000") == ("::1", 9000)
    for bad in ("x", "1:70000", "host:"):
        with pytest.raises(ConfigError):
            parse_live(bad)


def test_corridor_lines_follow_the_edges_and_the_estimate():
    calib = Calibration(TUM_DEFAULT_INTRINSICS, Mount(0.5, 10.0, 0.0))
    edges = np.zeros((480, 640), np.uint8)
    v = np.arange(300, 480)
    edges[v, (150 - 0.5 * (v - 300)).astype(int)] = 1
    edges[v, (500 + 0.5 * (v - 300)).astype(int)] = 2
    lines = corridor_lines(edges, 0.0, 0.0, calib)
    assert lines.left_px[:, 0].max() < 160 and lines.right_px[:, 0].min() > 490
    assert lines.left_px[:, 1].tolist() == [300.0, 479.0]
    # floor frame: x forward, y left: the left edge lies at y > 0, the right at y < 0
    assert (lines.left_floor[:, 1] > 0).all() and (lines.right_floor[:, 1] < 0).all()
    assert np.allclose(lines.centre_floor[:, 1], 0.0)
    # heading 0, offset 0: the centre line runs through the image's centre column
    assert np.allclose(lines.centre_px[:, 0], calib.color.cx, atol=1.0)
    none = corridor_lines(None, None, None, calib)
    assert none.left_px is None and none.centre_px is None


def test_shipped_layout_is_the_generated_one():
    from kinect_nav.telemetry.layout import _panel_ids, build_layout

    shipped = (ROOT / "docs" / "foxglove-layout.json").read_text()
    assert shipped == build_layout(), "regenerate: python -m kinect_nav.telemetry.layout > docs/foxglove-layout.json"
    data = json.loads(shipped)
    assert sorted(_panel_ids(data["layout"])) == sorted(data["configById"])
    text = json.dumps(data)
    for topic in ("/camera/color/compressed", "/corridor/overlay", "/corridor/estimate.heading_rad",
                  "/corridor/estimate.offset_m", "/corridor/estimate.confidence", "/motor/command",
                  "/daemon/status"):
        assert topic in text


def test_a_malformed_live_address_in_the_configuration_names_file_and_key(tmp_path):
    from kinect_nav.config import load_config

    cfg = tmp_path / "robot.yaml"
    cfg.write_text("telemetry:\n  live: 'robot:http'\n")
    with pytest.raises(ConfigError, match=r"robot.yaml: telemetry.live: 'robot:http' is not \[HOST:\]PORT"):
        load_config(cfg)
