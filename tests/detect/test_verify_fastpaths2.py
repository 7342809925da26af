"""The speed-ups of the verification give what the direct numpy computations give, bit for bit."""

import numpy as np

from kinect_nav.detect.arrays import gather, linspace
from kinect_nav.detect.verify import SATURATED, TEXTURE_RATIO, _appearance, _saturated, same_material


def _same_direct(samples, ref):
    L, c = _appearance(samples)
    Lr, cr = _appearance(ref[None, :])
    dc = np.abs(c - cr).sum(axis=1)
    q = L / Lr[0]
    same = (dc < 0.06) & (q > 0.25) & (q < 1.25)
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
