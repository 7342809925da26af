"""The verification's fast paths (and the array helpers they use) give what the direct
computations give, value for value, bit for bit."""

import numpy as np
import pytest

from kinect_nav.detect.sources import Source
from kinect_nav.detect.arrays import gather, linspace
from kinect_nav.detect.bridge import ImageLine
from kinect_nav.detect.edges import canny_on_line
from kinect_nav.detect.proposals import _FloorPixels, _fit_pixels
from kinect_nav.detect.verify import (SATURATED, SKY_COLOURED, SKY_SHADOW_DC, TEXTURE_RATIO, FloorEdge, FloorMaps, _appearance, canny_shares,
                                      _relation, _saturated, _stats, appearance_relation, floor_edges,
                                      same_floor_line, same_material)
from kinect_nav.geometry import Mount
from kinect_nav.recordings import default_calibration

CAL = default_calibration("tum")


def _canny_shares_direct(canny, u, v_roi, ok, tol=2):
    """The shares read column by column (the definition)."""
    hh, ww = canny.shape
    r = np.rint(v_roi).astype(np.intp)
    c = np.rint(u).astype(np.intp)
    good = ok & (r >= 0) & (r < hh)
    r = np.clip(r, 0, hh - 1)
    cols = np.clip(c[..., None] + np.arange(-tol, tol + 1), 0, ww - 1)
    hitc = (canny[r[..., None], cols].max(axis=-1) > 0) & good
    return np.where(good.sum(axis=1) > 0, hitc.sum(axis=1) / np.maximum(good.sum(axis=1), 1), 0.0)


def _maps(rng, canny_share=0.05):
    h, w = 240, 640
    canny = np.where(rng.random((h, w)) < canny_share, 255, 0).astype(np.uint8)
    hs, ws = h // 2, w // 2
    return FloorMaps(np.zeros((hs, ws), np.float32), np.ones((hs, ws), bool), np.zeros((hs, ws, 3), np.uint8),
                     canny, 240, 2, CAL.color, Mount())


@pytest.mark.parametrize("seed", range(5))
def test_canny_shares_read_once_per_sample_match_the_window_read(seed):
    rng = np.random.default_rng(seed)
    maps = _maps(rng)
    # samples across the whole image and beyond it on every side (the clipped columns)
    u = rng.uniform(-8, 648, (7, 32))
    v = rng.uniform(-8, 248, (7, 32))
    ok = rng.random((7, 32)) < 0.9
    np.testing.assert_array_equal(canny_shares(maps, u, v, ok), _canny_shares_direct(maps.canny, u, v, ok))


def test_floor_pixels_are_canny_on_line_without_the_cells_above_the_floor():
    rng = np.random.default_rng(3)
    canny = np.where(rng.random((240, 640)) < 0.08, 255, 0).astype(np.uint8)
    above = rng.random((120, 320)) < 0.2
    pix = _FloorPixels(canny, above, 2, 2.0)
    lines = [ImageLine(a, b, 0, 0, 0, 239, 0.0) for a, b in ((0.5, 100.3), (-1.2, 600.0), (0.0, 2.5), (3.0, -300.0))]
    mask, cols = pix.masks(np.array([l.a for l in lines]), np.array([l.b for l in lines]))
    for k, line in enumerate(lines):
        rr, cc = canny_on_line(canny, line, 0, 239, 2.0)
        keep = ~above[np.minimum(rr // 2, 119), np.minimum(cc // 2, 319)]
        r2, c2 = pix.of(mask[k], cols[k])
        np.testing.assert_array_equal(r2, rr[keep])
        np.testing.assert_array_equal(c2, cc[keep])


def test_the_pixel_fit_is_the_least_squares_line():
    rng = np.random.default_rng(0)
    r = np.sort(rng.integers(0, 240, 200))
    c = np.rint(0.7 * r + 40 + rng.normal(0, 1.5, r.size)).astype(np.intp)
    line = _fit_pixels(r, c)
    rf, cf = r.astype(np.float64), c.astype(np.float64)
    dr = rf - rf.mean()
    a = float(np.dot(dr, cf - cf.mean())) / float(np.dot(dr, dr))
    assert line.a == a and line.b == cf.mean() - a * rf.mean()
    assert line.rms == float(np.sqrt(np.mean((cf - (a * rf + cf.mean() - a * rf.mean())) ** 2)))
    assert (line.row_min, line.row_max, line.n) == (int(r.min()), int(r.max()), r.size)
    assert _fit_pixels(r[:7], c[:7]) is None


def test_the_stats_are_the_medians_of_each_column():
    rng = np.random.default_rng(1)
    for n in (5, 12, 33):
        s = np.concatenate([rng.integers(0, 256, (n, 3)).astype(np.float32), rng.random((n, 1), np.float32)], axis=1)
        st = _stats(s)
        x = s[:, :3] + 1.0
        L = x.sum(axis=1)
        c = x / L[:, None]
        up = lambda a: np.sort(a, axis=0)[a.shape[0] // 2]   # noqa: E731  (the upper median)
        np.testing.assert_array_equal(st, np.concatenate([[up(L)], up(c), up(s)]))
    grey = np.full((20, 3), 120, np.uint8)
    assert _relation(_stats(grey), _stats(grey + 5), False) == appearance_relation(grey, grey + 5) == "same"


def test_floor_edges_are_measured_once_per_frame():
    rng = np.random.default_rng(2)
    maps = _maps(rng)
    horizon = lambda u: 240.0   # noqa: E731
    line = ImageLine(0.3, 200.0, 0, 0, 260, 470, 0.0)
    other = ImageLine(-0.3, 420.0, 0, 0, 260, 470, 0.0)
    alone = floor_edges([(line, "a", None)], maps, horizon, 0.06)
    both = floor_edges([(line, "a", None), (other, "b", None)], maps, horizon, 0.06)
    assert both[0] is alone[0]
    fresh = floor_edges([(other, "b", None)], _maps(np.random.default_rng(2)), horizon, 0.06)
    assert fresh[0] == both[1]


def test_same_floor_line():
    a = FloorEdge(ImageLine(0, 0, 0, 0, 0, 0, 0.0), Source.SEGMENT, 0.4, 0.01, 0.5, 4.0, (1.0, 1.0), 10, 1.0)
    b = FloorEdge(ImageLine(0, 0, 0, 0, 0, 0, 0.0), Source.SEGMENT, 0.42, 0.01, 0.5, 4.0, (1.0, 1.0), 10, 1.0)
    c = FloorEdge(ImageLine(0, 0, 0, 0, 0, 0, 0.0), Source.SEGMENT, 0.4, 0.05, 0.5, 4.0, (1.0, 1.0), 10, 1.0)
    assert same_floor_line(a, b) and not same_floor_line(a, c)
    assert not same_floor_line(a, b, dx_m=0.01)


def _same_direct(samples, ref):
    L, c = _appearance(samples)
    Lr, cr = _appearance(ref[None, :])
    dc = np.abs(c - cr).sum(axis=1)
    q = L / Lr[0]
    same = (dc < 0.06) & (q > 0.25) & (q < 1.25)
    # a coloured floor's sky-lit shadow (verify._sky_shift)
    dev_ref = float(np.abs(cr[0] - 1.0 / 3.0).sum())
    if dev_ref > SKY_COLOURED:
        sky = (dc < SKY_SHADOW_DC) & (q > 0.25) & (q < 0.8) & (c[:, 2] >= cr[0, 2]) & (c[:, 0] <= cr[0, 0])
        same |= sky & (np.abs(c - 1.0 / 3.0).sum(axis=1) >= 0.5 * dev_ref)
    if samples.shape[1] >= 4 and not _saturated(ref[:3]):
        t = (samples[:, 3] + 0.01) / (float(ref[3]) + 0.01)
        same &= ((t < TEXTURE_RATIO * 1.5) & (t > 1.0 / (TEXTURE_RATIO * 1.5))) | \
            (samples[:, :3].max(axis=1) >= SATURATED)
    return same


def test_same_material_matches_the_direct_computation():
    rng = np.random.default_rng(3)
    for trial in range(20):
        base = rng.integers(0, 256, 3)
        rgb = np.clip(base + rng.normal(0, 12, (5000, 3)), 0, 255).astype(np.uint8)
        rgb[::7] = rng.integers(0, 256, (rgb[::7].shape[0], 3))
        tex = rng.gamma(2.0, 0.05, 5000).astype(np.float32)
        app = np.concatenate([rgb.astype(np.float32), tex[:, None]], axis=1)
        ref = np.median(app[:50], axis=0).astype(np.float32)
        if trial % 5 == 0:
            ref[:3] = 250.0           # a saturated reference: no texture test
        for samples in (app, rgb, app[:, :3]):
            r = ref if samples.shape[1] == 4 else ref[:3]
            want = _same_direct(samples, r)
            assert np.array_equal(same_material(samples, r), want)
        full, colour = same_material(app, ref, with_colour=True)
        assert np.array_equal(full, _same_direct(app, ref))
        assert np.array_equal(colour, _same_direct(app[:, :3], ref[:3]))


def test_linspace_matches_numpy():
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 4, 5, 6, 8, 9, 32):
        for lo, hi in [(0.0, 1.0), (0.2, 0.4), (1.5, 1.5), (-0.3, 7.1)] + \
                [tuple(rng.normal(0, 3, 2)) for _ in range(50)]:
            got, want = linspace(lo, hi, n), np.linspace(lo, hi, n)
            assert got.dtype == want.dtype and np.array_equal(got, want), (lo, hi, n)


def test_floor_pixels_of_matches_boolean_indexing():
    from kinect_nav.detect.proposals import _FloorPixels
    rng = np.random.default_rng(9)
    canny = np.where(rng.random((120, 160)) < 0.1, 255, 0).astype(np.uint8)
    above = rng.random((60, 80)) < 0.2
    pix = _FloorPixels(canny, above, 2, 2.0)
    a, b = rng.normal(0, 0.8, 6), rng.uniform(-20, 180, 6)
    mask, cols = pix.masks(a, b)
    for k in range(a.size):
        r, c = pix.of(mask[k], cols[k])
        want_r = np.broadcast_to(pix.rows[:, None], mask[k].shape)[mask[k]]
        assert r.dtype == want_r.dtype and np.array_equal(r, want_r)
        assert c.dtype == cols[k].dtype and np.array_equal(c, cols[k][mask[k]])


def test_at_matches_fancy_indexing():
    rng = np.random.default_rng(11)
    for a in (rng.random((30, 40)).astype(np.float32), rng.random((30, 40)) < 0.5,
              rng.integers(0, 256, (30, 40, 3)).astype(np.uint8), rng.random((40, 30)).T):
        r, c = rng.integers(0, 30, (7, 5)), rng.integers(0, 40, (7, 5))
        got, want = gather(a, r * 40 + c), a[r, c]
        assert got.dtype == want.dtype and np.array_equal(got, want)
