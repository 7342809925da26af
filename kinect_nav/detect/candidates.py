"""Stage 2: the corridor candidate set (points at floor height).

A point belongs to the candidate set when its height in the paper's frame (Z up,
tilt and roll of the mount removed) lies within ``floor_tolerance_m`` of the
calibrated floor, Z = -mount.height_m (the paper's [-0.6, -0.4] m for a 0.5 m
mount and 0.1 m tolerance).
"""

from __future__ import annotations

import functools

import numpy as np

from kinect_nav.geometry import Intrinsics, Mount, depth_to_world, world_heights

_FACTOR_CACHE: dict = {}
_WORLD_CACHE: dict = {}


def _cached(cache: dict, key, build) -> np.ndarray:
    """A read-only per-calibration array, built once (a handful of calibrations at most)."""
    f = cache.get(key)
    if f is None:
        f = build()
        f.setflags(write=False)
        if len(cache) > 16:
            cache.clear()
        cache[key] = f
    return f


def height_factor(intr: Intrinsics, mount: Mount) -> np.ndarray:
    """Per-pixel factor F with height Z = F * depth (float32, cached per calibration).

    Z is linear in the z-depth along each pixel's ray, so
    ``geometry.world_heights`` of a unit depth map is the whole per-calibration
    work; each frame then costs one multiply.
    """
    return _cached(_FACTOR_CACHE, (intr, mount), lambda: world_heights(
        np.ones((intr.height, intr.width), np.float32), intr, mount).astype(np.float32))


def corridor_candidates(depth_m: np.ndarray, valid: np.ndarray, intr: Intrinsics, mount: Mount,
                        floor_tolerance_m: float) -> np.ndarray:
    """Boolean mask: valid points whose height is within the tolerance of -mount.height_m.

    ``intr`` must describe ``depth_m``'s pixel grid (use ``Intrinsics.scaled`` for
    a reduced image).
    """
    z = height_factor(intr, mount) * np.asarray(depth_m, dtype=np.float32)
    z += np.float32(mount.height_m)
    np.abs(z, out=z)
    return (z <= np.float32(floor_tolerance_m)) & valid


# --------------------------------------------------------------------------- beyond the paper: the local floor

def world_factors(intr: Intrinsics, mount: Mount) -> np.ndarray:
    """Per-pixel (3, H, W) float32 factors: the paper-frame point is depth * factors (cached)."""
    return _cached(_WORLD_CACHE, (intr, mount), lambda: np.ascontiguousarray(np.moveaxis(
        depth_to_world(np.ones((intr.height, intr.width), np.float32), intr, mount), -1, 0), dtype=np.float32))


def sparse_world_factors(intr: Intrinsics, mount: Mount, stride: int) -> np.ndarray:
    """:func:`world_factors` of every ``stride``-th pixel of every ``stride``-th row, flat (3, N),
    contiguous (cached)."""
    return _cached(_WORLD_CACHE, (intr, mount, stride), lambda: np.ascontiguousarray(
        world_factors(intr, mount)[:, ::stride, ::stride]).reshape(3, -1))


#: floor-plane hypotheses tried (planes through 3 candidate points drawn with a fixed seed), the
#: residual (m) within which a point supports one, and how many points (every k-th) score them
PLANE_HYPOTHESES = 48
PLANE_SUPPORT_M = 0.015
PLANE_SCORE_POINTS = 300


@functools.lru_cache(maxsize=4096)
def _hypothesis_points(n: int) -> np.ndarray:
    """The candidates (indices into n, read-only) the floor-plane hypotheses pass through: a fixed
    seed's draw, made once per count and kept (counts run up to ``max_points``)."""
    idx = np.random.default_rng(0).integers(0, n, (PLANE_HYPOTHESES, 3))
    idx.setflags(write=False)
    return idx


def fit_floor_plane(depth_m: np.ndarray, candidates: np.ndarray, intr: Intrinsics, mount: Mount,
                    max_points: int = 1500, max_tilt: float = 0.15, max_shift_m: float = 0.15):
    """Robust floor Z = a X + b Y + c through the candidate points.

    The calibrated floor (Z = -height) is only as good as the mount calibration; a real floor
    also slopes and undulates.  Fitting the plane to this frame's candidates and measuring heights
    from it allows a much tighter floor tolerance (:func:`floor_residual`).

    The candidates lie within 10 cm of the calibrated floor, so they hold what lies flat on it too:
    seedling trays (5 cm), mats, the tops of low slabs.  A least-squares plane through all of them
    tilts toward such a surface on one side (a tray row along the right edge: the floor read 3° rolled
    and 4 cm low, an offset 11 cm off), and trimming around that plane keeps the surface.  So the
    plane is found first as the one the most points support (PLANE_HYPOTHESES planes through
    three candidates, drawn with a fixed seed, each scored by the PLANE_SCORE_POINTS points within
    PLANE_SUPPORT_M of it), then refitted by least squares to its points within 2 cm and within
    1.5 cm.  Hypotheses steeper than ``max_tilt`` or farther than ``max_shift_m`` from the
    calibrated floor are dropped.  Returns (a, b, c), or the calibrated floor (0, 0, -height)
    when the candidates do not support a plausible plane (too few, too steep, too far from the
    calibration).
    """
    flat = np.flatnonzero(candidates.ravel())
    calib = (0.0, 0.0, -float(mount.height_m))

    def plausible(a, b, c):     # not too steep, not too far from the calibrated floor (arrays too)
        return (np.abs(a) <= max_tilt) & (np.abs(b) <= max_tilt) & (np.abs(c - calib[2]) <= max_shift_m)

    if flat.size < 50:
        return calib
    if flat.size > max_points:
        flat = flat[:: int(np.ceil(flat.size / max_points))]
    F = world_factors(intr, mount).reshape(3, -1)
    # (flat takes: the same values as the fancy indices, several times cheaper)
    d = np.asarray(depth_m, np.float32).ravel().take(flat)
    X, Y, Z = (F[0].take(flat) * d).astype(np.float64), (F[1].take(flat) * d).astype(np.float64), \
        (F[2].take(flat) * d).astype(np.float64)
    n = flat.size
    A = np.stack([X, Y, np.ones(n)], axis=1)
    # the hypotheses: planes through three candidates each (a fixed seed: the same frame, the same plane)
    idx = _hypothesis_points(n)
    M, zs = A[idx], Z[idx]
    try:
        hyp = np.linalg.solve(M, zs[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:     # a point drawn twice: those hypotheses are not planes
        ok = np.abs(np.linalg.det(M)) > 1e-9
        if not ok.any():
            return calib
        hyp = np.linalg.solve(M[ok], zs[ok][:, :, None])[:, :, 0]
    hyp = hyp[plausible(*hyp.T)]
    if hyp.shape[0] == 0:
        return calib
    step = max(1, n // PLANE_SCORE_POINTS)
    support = (np.abs(Z[None, ::step] - hyp @ A[::step].T) <= PLANE_SUPPORT_M).sum(axis=1)
    sol = hyp[int(np.argmax(support))]
    for thr in (0.02, 0.015):
        keep = np.abs(Z - A @ sol) <= thr
        if np.count_nonzero(keep) < 30:
            break
        Ak, Zk = A.compress(keep, axis=0), Z.compress(keep)
        try:  # normal equations of the 3-parameter fit: a 3x3 solve
            sol = np.linalg.solve(Ak.T @ Ak, Ak.T @ Zk)
        except np.linalg.LinAlgError:
            return calib
    if not plausible(*sol):
        return calib
    return float(sol[0]), float(sol[1]), float(sol[2])


def floor_residual(depth_m: np.ndarray, intr: Intrinsics, mount: Mount, plane) -> np.ndarray:
    """Height above the plane Z = a X + b Y + c of every pixel (float32; meaningless where depth is 0)."""
    a, b, c = plane
    F = world_factors(intr, mount)
    g = F[2] - np.float32(a) * F[0] - np.float32(b) * F[1]
    r = g * np.asarray(depth_m, np.float32)
    r -= np.float32(c)
    return r
