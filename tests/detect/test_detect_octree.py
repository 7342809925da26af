"""Stage 3: the vectorised reducible octree against the slow reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kinect_nav.detect.octree import NO_COLOR, ReferenceOctree, code_of, color_codes, octree_quantize


def _reference(colors, depth, k):
    ref = ReferenceOctree(depth)
    for c in colors:
        ref.insert(c)
    ref.reduce(k)
    return ref


def _palette_triples(pal):
    return sorted(zip(pal.levels.tolist(), pal.prefixes.tolist(), pal.counts.tolist()))


def test_codes_interleave_bits_msb_first():
    # colour (0b1..., 0, 0) -> first child index 4; (0, 0b1..., 0) -> 2; (0, 0, 0b1...) -> 1
    assert code_of((128, 0, 0), 1) == 4
    assert code_of((0, 128, 0), 1) == 2
    assert code_of((0, 0, 128), 1) == 1
    assert code_of((255, 255, 255), 3) == 8 ** 3 - 1
    # second level bits follow the first
    assert code_of((64, 0, 0), 2) == 0b000100
    assert code_of((192, 0, 0), 2) == 0b100100


def test_node_subtree_is_a_contiguous_code_range():
    rng = np.random.default_rng(0)
    cols = rng.integers(0, 256, (2000, 3)).astype(np.uint8)
    c5 = color_codes(cols, 5)
    c2 = color_codes(cols, 2)
    # the level-2 ancestor is the top 6 bits of the level-5 code
    assert np.array_equal(c5 >> 9, c2)


@pytest.mark.parametrize("seed,k,depth", [(0, 8, 5), (1, 8, 4), (2, 4, 5), (3, 16, 5), (4, 2, 3)])
def test_matches_reference_random_colours(seed, k, depth):
    rng = np.random.default_rng(seed)
    # clustered colours, like a real image (a few dominant ones plus noise)
    centres = rng.integers(0, 256, (6, 3))
    idx = rng.integers(0, 6, 1500)
    cols = np.clip(centres[idx] + rng.normal(0, 18, (1500, 3)), 0, 255).astype(np.uint8)
    pal = octree_quantize(color_codes(cols, depth), cols, depth, k)
    ref = _reference(cols.tolist(), depth, k)
    assert _palette_triples(pal) == ref.palette()
    assert pal.size <= max(k, 8)
    if k >= 8:
        assert pal.size <= k
    assert pal.counts.sum() == len(cols)
    # every inserted colour maps, through the lookup table, to the leaf the reference finds
    leaf_index = {(lv, code): i for i, (lv, code) in enumerate(zip(pal.levels.tolist(), pal.prefixes.tolist()))}
    mapped = pal.lut[color_codes(cols, depth)]
    for c, m in zip(cols.tolist()[:300], mapped[:300].tolist()):
        assert leaf_index[ref.lookup(c)] == m


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)), min_size=1, max_size=120),
       st.integers(2, 9))
def test_matches_reference_property(colors, k):
    cols = np.array(colors, np.uint8)
    pal = octree_quantize(color_codes(cols, 4), cols, 4, k)
    assert _palette_triples(pal) == _reference(colors, 4, k).palette()


def test_dominant_colour_and_means():
    cols = np.array([(200, 10, 10)] * 70 + [(10, 200, 10)] * 20 + [(10, 10, 200)] * 10, np.uint8)
    pal = octree_quantize(color_codes(cols, 5), cols, 5, 8)
    d = pal.dominant()
    np.testing.assert_allclose(pal.means[d], (200, 10, 10), atol=1e-3)
    assert pal.counts[d] == 70


def test_unseen_colours_map_to_nearest_or_none():
    cols = np.array([(200, 10, 10)] * 50 + [(10, 200, 10)] * 50, np.uint8)
    pal = octree_quantize(color_codes(cols, 5), cols, 5, 8, max_dist=60.0)
    near_red = pal.lut[code_of((190, 30, 20), 5)]
    assert near_red == pal.lut[code_of((200, 10, 10), 5)]
    assert pal.lut[code_of((10, 10, 250), 5)] == NO_COLOR  # far from every palette colour


def test_empty_input():
    pal = octree_quantize(np.zeros(0, np.int64), None, 5, 8)
    assert pal.size == 0 and pal.dominant() == -1
    assert np.all(pal.lut == NO_COLOR)


def _quantize_direct_lut_and_means(codes, depth, palette_colors, max_dist):
    """The palette's means and look-up table as first written (a loop over the leaves, the
    distances on a (cells, colours, 3) array)."""
    from kinect_nav.detect.octree import _cell_centres, reduce_counts

    nleaf = 8 ** depth
    counts_leaf = np.bincount(codes, minlength=nleaf)
    nz = np.flatnonzero(counts_leaf != 0)
    levels, prefixes, counts = reduce_counts(counts_leaf, depth, palette_colors, nz)
    n = prefixes.size
    shift = 3 * (depth - levels)
    starts, ends = prefixes << shift, (prefixes + 1) << shift
    means = np.zeros((n, 3), np.float32)
    sums = _cell_centres(depth, depth)[nz] * counts_leaf[nz, None]
    lo, hi = np.searchsorted(nz, starts), np.searchsorted(nz, ends)
    for i in range(n):
        means[i] = sums[lo[i]:hi[i]].sum(axis=0) / max(int(counts[i]), 1)
    cc = _cell_centres(depth, min(3, depth))
    sq = (cc[:, None, :] - means[None, :, :]) ** 2
    d2 = sq.sum(axis=2)
    near = np.argmin(d2, axis=1)
    ok = d2[np.arange(cc.shape[0]), near] <= max_dist ** 2
    lut = np.repeat(np.where(ok, near, NO_COLOR).astype(np.uint8), 8 ** (depth - min(3, depth)))
    for i in range(n):
        lut[starts[i]:ends[i]] = i
    return means, lut


@pytest.mark.parametrize("depth", [2, 3, 4, 5, 8])
def test_octree_means_and_lut_as_direct(depth):
    rng = np.random.default_rng(depth)
    for k in (1, 3, 8):
        cols = (rng.integers(0, 4, (2000, 3)) * 60 + rng.integers(0, 12, (2000, 3))).astype(np.uint8)
        codes = color_codes(cols, depth).ravel()
        pal = octree_quantize(codes, None, depth, k, 48.0)
        means, lut = _quantize_direct_lut_and_means(codes, depth, k, 48.0)
        assert pal.means.tobytes() == means.tobytes()
        np.testing.assert_array_equal(pal.lut, lut)
