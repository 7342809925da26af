"""The detector stages' fast paths give what the direct computations give, value for value."""

import numpy as np
import pytest

from kinect_nav.detect.colorspace import _triples_with_sum, quant_channels, quant_codes
from kinect_nav.detect.octree import color_codes


@pytest.mark.parametrize("weight,depth", [(0.25, 4), (0.25, 5), (0.0, 4), (0.5, 3)])
def test_quant_codes_by_table_are_the_direct_codes(weight, depth):
    rng = np.random.default_rng(7)
    # random colours, every colour of the sums whose brightness bits are closest to a code boundary
    # at the default weight (w S near a multiple of 16), and the extremes
    cols = [np.array([[0, 0, 0], [255, 255, 255], [255, 0, 0], [0, 0, 255]]), _triples_with_sum(192),
            _triples_with_sum(384), _triples_with_sum(576), rng.integers(0, 256, (300_000, 3))]
    img = np.concatenate(cols).astype(np.uint8)
    img = img[: img.shape[0] // 64 * 64].reshape(64, -1, 3)
    fast = quant_codes(img, "chroma", weight, depth)
    direct = color_codes(quant_channels(img, "chroma", weight), depth)
    assert fast.dtype == direct.dtype
    np.testing.assert_array_equal(fast, direct)


def test_quant_codes_other_spaces_take_the_direct_path():
    img = np.random.default_rng(1).integers(0, 256, (20, 30, 3)).astype(np.uint8)
    np.testing.assert_array_equal(quant_codes(img, "rgb", 0.25, 4), color_codes(quant_channels(img, "rgb"), 4))
    np.testing.assert_array_equal(quant_codes(img, "chroma", 0.25, 6),
                                  color_codes(quant_channels(img, "chroma", 0.25), 6))


def test_unique_ints_is_np_unique():
    from kinect_nav.detect.arrays import unique_ints

    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 7, 600):
        x = rng.integers(0, 50, n)
        got = unique_ints(x)
        assert got.dtype == np.unique(x).dtype
        np.testing.assert_array_equal(got, np.unique(x))


def test_select_labels_is_fancy_index():
    from kinect_nav.detect.regions import select_labels

    rng = np.random.default_rng(4)
    for n in (2, 5, 256, 257, 1000):
        labels = rng.integers(0, n, (40, 60)).astype(np.int32)
        keep = rng.random(n) < 0.5
        got = select_labels(labels, keep)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, keep[labels])


def _centre_line_direct(region):
    """The centre line as first written (np.average, per-row float32 products)."""
    r = np.asarray(region, bool)
    n = r.sum(axis=1).astype(np.float64)
    rows = np.flatnonzero(n >= 2)
    if rows.size < 3:
        return None
    cols = np.arange(r.shape[1], dtype=np.float64)
    mean = (r[rows].astype(np.float32) @ cols.astype(np.float32)) / n[rows]
    wts = n[rows]
    rm = np.average(rows, weights=wts)
    cm = np.average(mean, weights=wts)
    var = np.sum(wts * (rows - rm) ** 2)
    if var <= 0:
        return 0.0, float(cm)
    a = float(np.sum(wts * (rows - rm) * (mean - cm)) / var)
    return a, float(cm - a * rm)


def test_region_centre_line_and_fill_holes_as_direct():
    import cv2

    from kinect_nav.detect.edges import region_centre_line
    from kinect_nav.detect.regions import fill_holes

    rng = np.random.default_rng(5)
    for k in range(20):
        m = np.zeros((120, 320), np.uint8)
        pts = np.array([[rng.integers(0, 320), 119], [rng.integers(100, 220), rng.integers(0, 60)],
                        [rng.integers(0, 320), 119]], np.int32)
        cv2.fillPoly(m, [pts], 1)
        m[rng.random(m.shape) < 0.02] ^= 1
        reg = m.view(bool)
        assert region_centre_line(reg) == _centre_line_direct(reg)
        # holes: background not connected to the border (the first version: pad, a zero flood mask)
        pad = np.zeros((122, 322), np.uint8)
        pad[1:-1, 1:-1] = reg
        cv2.floodFill(pad, np.zeros((124, 324), np.uint8), (0, 0), 2, flags=4)
        np.testing.assert_array_equal(fill_holes(reg), pad[1:-1, 1:-1] != 2)
    assert region_centre_line(np.zeros((10, 10), bool)) is None


def test_upsample_mask_is_nearest_resize():
    import cv2

    from kinect_nav.detect.stages.growth import upsample_mask

    rng = np.random.default_rng(6)
    for s in (1, 2, 3):
        m = (rng.random((13, 17)) < 0.4).astype(np.uint8)
        got = upsample_mask(m, s)
        assert got.dtype == np.uint8 and got.flags.c_contiguous
        np.testing.assert_array_equal(got, cv2.resize(m, (17 * s, 13 * s), interpolation=cv2.INTER_NEAREST) * 255)


def test_masked_mean_is_numpy_mean():
    from kinect_nav.detect.stages.bridge import masked_mean

    rng = np.random.default_rng(8)
    img = rng.integers(0, 256, (120, 320, 3)).astype(np.uint8)
    for share in (0.0, 0.001, 0.3, 1.0):
        mask = rng.random((120, 320)) < share
        got = masked_mean(img, mask)
        if not mask.any():
            assert got is None
            continue
        ref = img[mask].mean(axis=0)
        assert got.dtype == ref.dtype and got.tobytes() == ref.tobytes()


def test_colour_features_as_first_written():
    from kinect_nav.detect.refine import BRIGHTNESS_WEIGHT, colour_features

    rng = np.random.default_rng(9)
    x8 = rng.integers(0, 256, (37, 15, 3)).astype(np.uint8)
    x = x8.astype(np.float32)
    s = ((x[..., 0] + x[..., 1]) + x[..., 2])[..., None] + np.float32(30.0)
    ref = np.empty(x.shape, np.float32)
    ref[..., :2] = x[..., :2] / s * np.float32(765.0)
    ref[..., 2] = (s[..., 0] - 30.0) * np.float32(BRIGHTNESS_WEIGHT / 3.0)
    assert colour_features(x8).tobytes() == ref.tobytes()
