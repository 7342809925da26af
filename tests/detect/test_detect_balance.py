"""The colour-balance stage: a cast of the light or the camera taken out before any colour is read."""

import dataclasses
import math

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.detect import Detector
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.detect.stages.balance import CAST_BLEND, balance_gains, colour_cast
from kinect_nav.geometry import Mount
from kinect_nav.recordings import default_calibration
from kinect_nav.steering import Steering

CAL = default_calibration("tum").with_mount(Mount())
FOIL = SimpleScene(foil_m=0.35, stem_spacing_m=0.4, floor_rgb=(150, 150, 150))
GREEN_NET = (0.94, 1.08, 0.94)     # light through a green shade net, or a camera's green-heavy balance
WARM = (1.12, 1.0, 0.88)           # an evening sun or a warm white balance
STRONG_GREEN = (0.9, 1.1, 0.9)


def _cast(rgb, gains):
    return np.clip(np.rint(rgb.astype(np.float32) * np.array(gains, np.float32)), 0, 255).astype(np.uint8)


def _detect(rgb, depth, deadband):
    cfg = load_config(None, [f"detect.colour_cast_deadband={deadband}"])
    det = Detector(cfg.detect, CAL, (0.4, 1.6)).detect(rgb, depth)
    return det, Steering(cfg.steering, CAL).measure(det)


@pytest.mark.parametrize("cast", [GREEN_NET, WARM, STRONG_GREEN])
def test_white_foil_under_a_cast_is_still_foil(cast):
    """White ground foil beside a grey path, the frame under a colour cast: unbalanced, the foil
    reads as plant matter (green by more than GREEN_EXCESS) and the path's edge loses its
    evidence; balanced, the corridor is found as without the cast."""
    rgb, depth, _ = render(FOIL, CAL.color, Mount())
    tinted = _cast(rgb, cast)
    det, est = _detect(tinted, depth, 0.06)
    assert det.colour_gains is not None
    assert est.detected, est.reason
    assert abs(est.offset_m - FOIL.offset_m) < 0.03
    assert abs(math.degrees(est.heading_rad - FOIL.heading_rad)) < 1.0
    # the stage is what finds it: with the balance off the same frame is not steered by
    _, off = _detect(tinted, depth, 0.0)
    assert not off.detected


def test_a_balanced_frame_is_left_exactly_as_it_is():
    """A frame whose bright neutral surfaces are neutral (within the dead band) is not touched:
    the detection is bit for bit the one with the stage off."""
    scene = dataclasses.replace(FOIL, foil_rgb=(25, 25, 28), heading_rad=-0.1)
    rgb, depth, _ = render(scene, CAL.color, Mount())
    on, _ = _detect(rgb, depth, 0.06)
    off, _ = _detect(rgb, depth, 0.0)
    assert on.colour_gains is None
    assert np.array_equal(on.edges, off.edges) and on.score == off.score


def test_the_cast_is_read_from_the_bright_near_neutral_surfaces():
    rng = np.random.default_rng(3)
    img = np.empty((120, 160, 3), np.uint8)
    img[:] = (50, 110, 40)                                  # leaves: far from neutral, say nothing
    img[:60, :80] = (255, 255, 255)                         # clipped sky: says nothing
    img[60:, :40] = np.clip(rng.normal((180, 200, 170), 3, (60, 40, 3)), 0, 255)   # foil under a green cast
    img[60:, 40:80] = (90, 100, 85)                         # a grey path in the same light, darker
    cast = colour_cast(img)
    assert cast is not None
    want = np.array([180, 200, 170]) / np.mean([180, 200, 170])
    np.testing.assert_allclose(cast, want, atol=0.01)
    # only the rows asked for are read (the stage reads above the horizon: sky and leaves here)
    assert colour_cast(img, rows=60) is None
    assert colour_cast(img, rows=0) is None                # no row above the horizon in view
    # leaves and clipped sky alone: nothing to read the light from
    img[60:, :80] = (50, 110, 40)
    assert colour_cast(img) is None


def test_the_correction_grows_from_the_dead_band_to_the_whole_cast():
    dead = 0.06
    at = np.array([1.0 + dead - 1e-9, 1.0 - dead / 2, 1.0 - dead / 2])
    assert balance_gains(at, dead) is None                 # within the band: untouched
    assert balance_gains(np.ones(3), dead) is None
    assert balance_gains(at * 1.5, 0.0) is None            # 0 turns it off
    half = 1.0 + dead + CAST_BLEND / 2
    g = balance_gains(np.array([half, 1.0, 1.0]), dead)
    np.testing.assert_allclose(g[0], half ** -0.5, rtol=1e-6)
    full = np.array([1.0 + dead + CAST_BLEND + 0.01, 0.97, 0.95])
    np.testing.assert_allclose(balance_gains(full, dead) * full, 1.0, rtol=1e-6)
