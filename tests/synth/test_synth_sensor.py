"""The Kinect sensor model of the synthetic scenes: disparity quantisation and noise,
projector shadow, range limit, dropouts; the colour pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from kinect_nav.geometry import KINECT_DEPTH_INTRINSICS, RAW_NO_READING, metres_to_raw, raw_to_metres
from kinect_nav.synth import scene as S
from kinect_nav.synth import sensor as SN

INTR = KINECT_DEPTH_INTRINSICS
H, W = INTR.height, INTR.width


def _flat(z: float):
    zz = np.full((H, W), z, np.float32)
    cls = np.full((H, W), S.FLOOR_CORRIDOR, np.uint8)
    ir = np.full((H, W), 0.5, np.float32)
    zero = np.zeros((H, W), np.float32)
    return zz, cls, ir, zero


QUIET = SN.DepthModel(sigma_raw=0.0, sigma_raw_lowfreq=0.0, edge_drop=0.0, dark_drop=0.0, specular_drop=0.0,
                      random_drop=0.0)


def test_noise_free_depth_is_metres_to_raw_exactly():
    z = np.linspace(0.6, 3.5, H * W, dtype=np.float32).reshape(H, W)
    _zz, cls, ir, zero = _flat(1.0)
    raw = SN.kinect_raw_depth(z, cls, ir, zero, zero, INTR, QUIET, np.random.default_rng(0))
    np.testing.assert_array_equal(raw, metres_to_raw(z))


def test_disparity_noise_level_and_quantisation():
    z, cls, ir, zero = _flat(2.0)
    m = SN.DepthModel(sigma_raw=0.4, sigma_raw_lowfreq=0.0, edge_drop=0.0, random_drop=0.0)
    raw = SN.kinect_raw_depth(z, cls, ir, zero, zero, INTR, m, np.random.default_rng(1))
    ok = raw != RAW_NO_READING
    assert ok.mean() > 0.99
    r = raw[ok].astype(float)
    exact = (1.0 / 2.0 - 3.3309495161) / -0.0030711016
    assert abs(r.mean() - exact) < 0.05
    # rounding N(exact, 0.4) to integers: the sample sd is ~0.5 (0.4 plus the rounding)
    assert 0.35 < r.std() < 0.65
    d = raw_to_metres(raw)[ok]
    assert len(np.unique(d)) <= 8              # a handful of Kinect depth steps, nothing in between
    step = np.diff(np.unique(d)).min()
    assert 0.008 < step < 0.013                 # one raw unit at 2 m is ~1 cm


def test_range_limit_and_min_range():
    z = np.tile(np.linspace(0.3, 8.0, W, dtype=np.float32), (H, 1))
    _zz, cls, ir, zero = _flat(1.0)
    m = SN.DepthModel(sigma_raw=0.0, sigma_raw_lowfreq=0.0, edge_drop=0.0, random_drop=0.0, max_range_m=5.0)
    raw = SN.kinect_raw_depth(z, cls, ir, zero, zero, INTR, m, np.random.default_rng(2))
    valid = raw != RAW_NO_READING
    col_valid = valid.mean(axis=0)
    zs = z[0]
    assert col_valid[zs < 0.5].max() == 0.0                 # too near
    assert col_valid[(zs > 0.7) & (zs < 3.5)].min() > 0.99  # the working range
    assert col_valid[zs > 5.6].max() < 0.02                  # beyond the range
    # and fading in between: partially valid around the limit
    # (IR reflectivity 0.5: the fade starts at z = 4 m * sqrt(0.5 / 0.6) = 3.65 m)
    mid = col_valid[(zs > 3.8) & (zs < 4.3)]
    assert 0.05 < mid.mean() < 0.95


def test_projector_shadow_is_left_of_a_foreground_edge():
    z, cls, ir, zero = _flat(3.0)
    z[:, 320:420] = 1.0                       # a near object in front of a far wall
    raw = SN.kinect_raw_depth(z, cls, ir, zero, zero, INTR, QUIET, np.random.default_rng(3))
    valid = raw != RAW_NO_READING
    row = valid[240]
    # the projector sits to the right: the wall just LEFT of the object is unlit
    # (width ~ f * b * (1/z_near - 1/z_far) = 594 * 0.075 * (1 - 1/3) ~ 30 px)
    left_gap = np.nonzero(~row[:320])[0]
    assert left_gap.size > 20 and left_gap.min() > 320 - 40 and left_gap.max() == 319
    assert row[420:].all()                    # no shadow on the right side
    assert row[320:420].all()                 # the object itself is seen
    assert SN.projector_shadow(z, INTR, 0.075)[240, 300]


def test_dark_specular_and_sun_dropouts():
    z, cls, ir, zero = _flat(2.0)
    rng = np.random.default_rng(4)
    base = (SN.kinect_raw_depth(z, cls, ir, zero, zero, INTR, SN.DepthModel(), rng) != RAW_NO_READING).mean()
    dark = np.full((H, W), 0.03, np.float32)
    d = (SN.kinect_raw_depth(z, cls, dark, zero, zero, INTR, SN.DepthModel(dark_drop=0.9), rng)
         != RAW_NO_READING).mean()
    gloss = np.ones((H, W), np.float32)
    g = (SN.kinect_raw_depth(z, cls, ir, gloss, zero, INTR, SN.DepthModel(specular_drop=0.9), rng)
         != RAW_NO_READING).mean()
    sun = np.ones((H, W), np.float32)
    s = (SN.kinect_raw_depth(z, cls, np.ones((H, W), np.float32), zero, sun, INTR,
                             SN.DepthModel(sun_washout=1.6), rng) != RAW_NO_READING).mean()
    assert base > 0.98
    assert d < base - 0.2 and g < base - 0.1 and s < base - 0.1
    glass = np.zeros((H, W), np.float32)       # ir 0 = seen through glass
    assert (SN.kinect_raw_depth(z, cls, glass, zero, zero, INTR, QUIET, rng) == RAW_NO_READING).all()


def test_colour_pipeline_exposure_clipping_and_noise():
    rng = np.random.default_rng(5)
    flat = np.full((H, W, 3), 0.18, np.float32)
    m = SN.ColourModel(vignette=0.0, blur_sigma=0.0)
    img = SN.colour_image(flat, m, 1.0, rng)
    assert img.dtype == np.uint8 and img.shape == (H, W, 3)
    # 18 % grey is ~118 in sRGB; the noise is a few levels
    assert abs(float(img.mean()) - 118) < 3
    assert 1.0 < float(img.std()) < 8.0
    assert (SN.colour_image(flat, m, 10.0, rng) == 255).mean() > 0.95       # over-exposed: clipped
    vig = SN.colour_image(flat, SN.ColourModel(vignette=0.35, blur_sigma=0.0, read_noise=0, shot_noise=0), 1.0, rng)
    assert vig[0, 0].mean() < vig[240, 320].mean() - 15                      # darker corners
    wb = SN.colour_image(flat, SN.ColourModel(wb=(1.2, 1.0, 0.8), vignette=0.0, read_noise=0, shot_noise=0), 1.0, rng)
    assert wb[..., 0].mean() > wb[..., 1].mean() > wb[..., 2].mean()
    assert SN.auto_exposure(flat, 0.2) == pytest.approx(0.2 / 0.18, rel=1e-3)
