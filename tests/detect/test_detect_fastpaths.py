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
