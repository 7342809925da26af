"""Mount calibration from the floor: height, tilt and roll of the sensor.

The paper calibrates the height by hand-picking floor points.  Here the floor
plane is fitted automatically and robustly (docs/capture.md has the details):

1. points: from each frame, the valid depth pixels of the lower part of the
   image (``lower_fraction``, default the bottom half), 0.4-5 m away, back-
   projected with the colour intrinsics (depth is registered to colour), on a
   regular sub-grid so each frame contributes at most ``points_per_frame``;
   the points of all frames are pooled (the sensor is rigidly mounted, so the
   floor is the same plane in camera coordinates in every frame);
2. residuals along the viewing ray, in depth units, against the Kinect's depth
   noise model ``threshold_m + 1.5 * 0.0031 * z^2`` (0.0031 z^2 = one disparity
   step); this also excludes planes through the camera centre;
3. RANSAC, vectorised: ``iterations`` random point triples (half of them local:
   neighbours in the image), scored on a random subset in blocks; only
   floor-like planes (normal within 60 deg of the seed mount's up -- the
   configured mount, a loose prior only; the camera's -y without one -- camera
   above it), and points well below a candidate count against it (the floor is
   the lowest large plane);
4. refinement by SVD (weighted least squares) on the inliers, iterated to
   convergence with a shrinking band: the band narrows to three times the noise
   scale seen below the plane (clutter lies above the floor, noise on both
   sides);
5. the floor, not a raised plane: when a large share of the points lies
   clearly below the fitted plane (a bench, a cart top), a plane is fitted to
   those; if it is floor-like and large, it is the floor;
6. the mount: :func:`kinect_nav.geometry.mount_from_floor_plane`; the residual
   is the RMS point-to-plane distance of the inliers (mm), the inlier share
   is inliers / candidate points;
7. with accelerometer samples in the frames, the tilt and roll from gravity
   (:func:`kinect_nav.capture.kinect_motor.accel_to_tilt_roll`) are compared;
   a disagreement above 2 deg is a warning (a bad fit, or a sensor not at rest).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Iterable, Optional

import numpy as np

from kinect_nav.errors import CalibrationError
from kinect_nav.geometry import Intrinsics, Mount, mount_from_floor_plane
from kinect_nav.recordings.frame import Frame

log = logging.getLogger(__name__)

#: Kinect v1 depth step per disparity unit is about DEPTH_STEP_K * z^2 metres
DEPTH_STEP_K = 0.0031
ACCEL_WARN_DEG = 2.0
#: RANSAC: each point well below a candidate plane counts this many inliers against it
BELOW_PENALTY = 2
#: depth range of the points used (farther, the Kinect's depth step exceeds 8 cm)
Z_MIN, Z_MAX = 0.4, 5.0
#: a plane below the fitted one is the floor when it holds at least this share of the points
FLOOR_MIN_SHARE = 0.1
#: RANSAC planes are floor-like when their normal is within this of the seed mount's up
SEED_CONE_DEG = 60.0


@dataclass
class FloorFit:
    normal: np.ndarray            # unit normal in camera coordinates, pointing up (n_y < 0)
    d: float                      # plane n . p + d = 0; d = height of the camera above it
    mount: Mount
    rms_mm: float
    inlier_share: float
    points: int
    inliers: int
    frames: int
    threshold_m: float
    z_range: tuple[float, float] = (Z_MIN, Z_MAX)
    band_scale: float = 1.0       # the refined inlier band, as a fraction of sigma_z
    accel_tilt_roll: Optional[tuple[float, float]] = None
    accel_disagreement_deg: Optional[float] = None
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        m = self.mount
        lines = [f"height_m      {m.height_m:.4f}",
                 f"tilt_down_deg {m.tilt_down_deg:.3f}",
                 f"roll_deg      {m.roll_deg:.3f}",
                 f"residual      {self.rms_mm:.2f} mm RMS over {self.inliers} inliers",
                 f"inlier share  {100 * self.inlier_share:.1f} % of {self.points} floor-candidate points "
                 f"from {self.frames} frames"]
        if self.accel_tilt_roll is not None:
            t, r = self.accel_tilt_roll
            lines.append(f"accelerometer tilt {t:.2f} deg, roll {r:.2f} deg "
                         f"(differs by {self.accel_disagreement_deg:.2f} deg)")
        else:
            lines.append("accelerometer: no samples in the frames")
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)


def sigma_z(z: np.ndarray, threshold_m: float) -> np.ndarray:
    return threshold_m + 1.5 * DEPTH_STEP_K * z * z


def floor_candidates(depth: np.ndarray, intr: Intrinsics, lower_fraction: float = 0.5,
                     points_per_frame: int = 30000, z_min: float = Z_MIN, z_max: float = Z_MAX) -> np.ndarray:
    """Camera-frame points (N, 3) float64 of the lower part of one depth image."""
    h, w = depth.shape
    v0 = int(round(h * (1.0 - lower_fraction)))
    sub = depth[v0:]
    n_valid_max = sub.size
    step = max(1, int(math.ceil(math.sqrt(n_valid_max / max(1, points_per_frame)))))
    zs = sub[::step, ::step]
    rays = intr.rays()[v0:][::step, ::step]
    ok = (zs > z_min) & (zs < z_max) & np.isfinite(zs)
    return (rays[ok] * zs[ok][:, None]).astype(np.float64)


def seed_up(mount_seed: Optional[Mount]) -> np.ndarray:
    """The loose prior: world up in camera coordinates for the seed mount (camera -y when none)."""
    if mount_seed is None:
        return np.array([0.0, -1.0, 0.0])
    return mount_seed.world_to_camera() @ np.array([0.0, 0.0, 1.0])


def _ransac(P: np.ndarray, threshold_m: float, iterations: int, rng: np.random.Generator,
            eval_points: int = 4000, up: Optional[np.ndarray] = None) -> tuple[np.ndarray, float, int]:
    """The RANSAC plane: floor-like (normal within SEED_CONE_DEG of ``up``, camera above it),
    scored by its inliers less BELOW_PENALTY per point clearly below it."""
    up = seed_up(None) if up is None else up
    m = len(P)
    Q = P[rng.choice(m, size=min(m, eval_points), replace=False)]
    thr_q = sigma_z(Q[:, 2], threshold_m)
    # half the triples anywhere, half local (a point, one a few columns and one a few rows
    # away in the same row-major sub-grid): local triples all lie on the floor with the
    # probability of one point doing so, which matters when obstacles cover most of the image
    tri = rng.integers(0, m, size=(iterations, 3))
    half = iterations // 2
    k = iterations - half
    sign = rng.choice([-1, 1], size=(2, k))
    tri[half:, 1] = np.clip(tri[half:, 0] + sign[0] * rng.integers(3, 30, k), 0, m - 1)
    tri[half:, 2] = np.clip(tri[half:, 0] + sign[1] * rng.integers(150, 1500, k), 0, m - 1)
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    n[good] /= norm[good, None]
    n[n[:, 1] > 0] *= -1.0                      # point up (camera -y)
    d = -np.einsum("ij,ij->i", n, a)
    good &= (n @ up > math.cos(math.radians(SEED_CONE_DEG))) & (d > 0.05)  # floor-like, camera above it
    if not good.any():
        raise CalibrationError("no floor-like plane among the candidate points "
                               "(is the floor visible in the lower part of the image?)")
    n, d = n[good], d[good]
    # the floor is the LOWEST large plane: points well below a candidate (beyond the
    # band) speak against it -- a cart's top or a bench has the floor beneath it
    Q32, thr32 = Q.astype(np.float32), thr_q.astype(np.float32)[:, None]
    score = np.empty(len(n), dtype=np.int64)
    for s0 in range(0, len(n), 256):  # blocks of hypotheses: bounded memory
        nb, db = n[s0:s0 + 256].astype(np.float32), d[s0:s0 + 256].astype(np.float32)
        r, rz = _residuals(Q32, nb.T, db)
        inl = np.abs(rz) < thr32
        score[s0:s0 + 256] = inl.sum(axis=0) - BELOW_PENALTY * ((r < 0) & ~inl).sum(axis=0)
    k = int(np.argmax(score))
    return n[k], float(d[k]), int(score[k])


def _residuals(P: np.ndarray, n, d):
    """Point-to-plane residual r = n.p + d and the residual ALONG THE RAY in depth units,
    r_z = z - z_hit = r / (n . p/z): the Kinect's error is along the ray, so this is what
    the depth-noise model bounds.  It also rules out the degenerate planes through the
    camera centre (which contain whole image rows whatever their depths): for them
    n . ray ~ 0 and r_z is huge."""
    r = P @ n + d
    dots = (P / P[:, 2:3]) @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        rz = r / dots
    rz = np.where(np.isfinite(rz), rz, np.inf)
    return r, rz


def plane_svd(X: np.ndarray, w: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
    """Least-squares plane (n, d) with n . p + d = 0 through points X (N, 3): the singular
    vector of the smallest singular value of the (weighted) centred points; n points up
    (camera -y)."""
    w = np.ones(len(X)) if w is None else w
    c = (X * w[:, None]).sum(0) / w.sum()
    _, _, vt = np.linalg.svd((X - c) * np.sqrt(w)[:, None], full_matrices=False)
    n = vt[-1]
    if n[1] > 0:
        n = -n
    return n, float(-n @ c)


def _refine(P: np.ndarray, n: np.ndarray, d: float, threshold_m: float, max_rounds: int = 12):
    """SVD refinement on the inliers with a shrinking band, to convergence.

    Residuals along the ray normalised by the depth-noise model, ``u = r_z / sigma_z(z)``;
    the band is ``|u| < k`` with k = 1 (the RANSAC band) at first.  Each round fits the plane
    to the inliers by weighted SVD (weight 1 / (the depth noise projected on the normal)^2:
    near points are the precise ones), then re-estimates the noise scale from the inliers
    *below* the plane only (clutter -- weeds, trays, plant feet, rails -- lies above the
    floor, noise on both sides): ``s = 1.4826 * median |u|`` of those, and the band shrinks
    to ``k = 3 s`` (never widening, never below 0.15).  It stops when the plane moves by less
    than 1e-6 (normal) and 0.01 mm (offset) with the band unchanged."""
    thr0 = sigma_z(P[:, 2], threshold_m)
    rays = P / P[:, 2:3]
    k = 1.0
    for _ in range(max_rounds):
        r, rz = _residuals(P, n, d)
        u = rz / thr0
        inl = np.abs(u) < k
        if inl.sum() < 3:
            break
        proj = np.maximum(np.abs(rays[inl] @ n), 0.02)
        n_new, d_new = plane_svd(P[inl], 1.0 / (thr0[inl] * proj) ** 2)
        moved = float(np.linalg.norm(n_new - n)) > 1e-6 or abs(d_new - d) > 1e-5
        n, d = n_new, d_new
        r, rz = _residuals(P, n, d)
        u = rz / thr0
        below = u[(r < 0) & (np.abs(u) < k)]
        k_new = k
        if below.size >= 50:
            k_new = min(k, max(3.0 * 1.4826 * float(np.median(np.abs(below))), 0.15))
        shrunk = k_new < 0.98 * k
        k = k_new
        if not moved and not shrunk:
            break
    inl = np.abs(_residuals(P, n, d)[1]) < thr0 * k
    return n, d, inl, k


def _floor_below(P: np.ndarray, n: np.ndarray, d: float, inl: np.ndarray, threshold_m: float,
                 iterations: int, rng: np.random.Generator, up: np.ndarray):
    """The floor is the lowest large plane roughly below the camera: when many points lie
    clearly below the fitted plane (a bench top, a cart's top or a raised bed won), fit a
    plane to those alone; it replaces the first when it is floor-like, at least 3 cm lower
    and large (at least FLOOR_MIN_SHARE of the candidate points).  Returns the replacement
    (n, d) or None."""
    r, rz = _residuals(P, n, d)
    below = (r < 0) & (np.abs(rz) > 3.0 * sigma_z(P[:, 2], threshold_m))
    if below.sum() < max(100, 0.15 * inl.sum()):
        return None
    try:
        n2, d2, _ = _ransac(P[below], threshold_m, iterations, rng, up=up)
    except CalibrationError:
        return None
    support = np.abs(_residuals(P, n2, d2)[1]) < sigma_z(P[:, 2], threshold_m)
    if d2 > d + 0.03 and support.sum() >= max(100, FLOOR_MIN_SHARE * len(P)):
        return n2, d2
    return None


def fit_floor(frames: Iterable[Frame], intr: Intrinsics, *, lower_fraction: float = 0.5,
              threshold_m: float = 0.015, iterations: int = 2000, points_per_frame: int = 30000,
              seed: int = 0, mount_seed: Optional[Mount] = None) -> FloorFit:
    """Fit the floor plane over the frames (those with depth) and derive the mount.

    The points of every frame are pooled in the camera frame (a rigid mount sees the floor
    as one plane there), a RANSAC plane seeds the fit, :func:`_refine` refines it by SVD
    with a shrinking band, :func:`_floor_below` makes sure no raised plane won over the
    floor, and :func:`kinect_nav.geometry.mount_from_floor_plane` turns the plane into
    height, tilt and roll (recordings.md's composition: tilt about the left axis, then roll
    about the tilted optical axis)."""
    clouds, accels, used = [], [], 0
    for f in frames:
        if not f.ok or f.depth is None:
            continue
        if f.depth.shape != (intr.height, intr.width):
            raise CalibrationError(f"frame {f.index}: depth {f.depth.shape[1]}x{f.depth.shape[0]} does not match "
                                   f"the intrinsics {intr.width}x{intr.height}")
        P = floor_candidates(f.depth, intr, lower_fraction, points_per_frame)
        if len(P):
            clouds.append(P)
            used += 1
        if f.accel is not None and any(f.accel):
            accels.append(f.accel)
    if not clouds:
        raise CalibrationError("no frame with depth readings in the lower part of the image")
    P = np.concatenate(clouds)
    if len(P) < 100:
        raise CalibrationError(f"only {len(P)} depth points in the lower part of the image; need at least 100")
    rng = np.random.default_rng(seed)
    up = seed_up(mount_seed)
    n, d, _ = _ransac(P, threshold_m, iterations, rng, up=up)
    n, d, inl, band_scale = _refine(P, n, d, threshold_m)
    lower = _floor_below(P, n, d, inl, threshold_m, iterations, rng, up)
    if lower is not None:
        log.info("calibrate: a raised plane %.2f m above a larger floor below it: using the floor",
                 lower[1] - d)
        n, d, inl, band_scale = _refine(P, *lower, threshold_m)
    if inl.sum() < 50:
        raise CalibrationError(f"the floor plane has only {int(inl.sum())} inlier points")
    off_seed = math.degrees(math.acos(max(-1.0, min(1.0, float(n @ up)))))
    if off_seed > SEED_CONE_DEG:
        raise CalibrationError(f"the fitted plane is {off_seed:.0f} deg from the seed mount's up "
                               f"(> {SEED_CONE_DEG:g}): not floor-like; set sensor.mount near the real mount")
    res = P[inl] @ n + d
    mount = mount_from_floor_plane(n, d)
    fit = FloorFit(normal=n, d=d, mount=mount, rms_mm=float(np.sqrt(np.mean(res * res)) * 1000.0),
                   inlier_share=float(inl.mean()), points=len(P), inliers=int(inl.sum()), frames=used,
                   threshold_m=threshold_m, band_scale=band_scale)
    if fit.inlier_share < 0.2:
        fit.warnings.append(f"only {100 * fit.inlier_share:.0f} % of the lower image lies on the fitted floor: "
                            f"check that the floor is visible and uncluttered")
    if accels:
        from kinect_nav.capture.kinect_motor import accel_to_tilt_roll

        a = np.mean(np.asarray(accels, dtype=np.float64), axis=0)
        t, r = accel_to_tilt_roll(a)
        fit.accel_tilt_roll = (t, r)
        fit.accel_disagreement_deg = max(abs(t - mount.tilt_down_deg), abs(r - mount.roll_deg))
        if fit.accel_disagreement_deg > ACCEL_WARN_DEG:
            fit.warnings.append(f"the accelerometer says tilt {t:.1f} deg, roll {r:.1f} deg: "
                                f"{fit.accel_disagreement_deg:.1f} deg from the floor fit (> {ACCEL_WARN_DEG:g})")
    for w in fit.warnings:
        log.warning("calibrate: %s", w)
    return fit


def inlier_mask(depth: np.ndarray, intr: Intrinsics, fit: FloorFit) -> np.ndarray:
    """(H, W) bool: pixels (whole image, within the fit's depth range) on the fitted floor."""
    rays = intr.rays()
    z = np.asarray(depth, np.float32)
    n = fit.normal.astype(np.float32)
    dots = rays @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        rz = np.abs(z + np.float32(fit.d) / dots)  # z - z_hit, z_hit = -d / (n . ray)
    ok = (z > fit.z_range[0]) & (z < fit.z_range[1]) & np.isfinite(rz)
    return ok & (rz < sigma_z(z, fit.threshold_m) * fit.band_scale)


def overlay(color_rgb: np.ndarray, mask: np.ndarray, lower_fraction: float = 0.5) -> np.ndarray:
    """The colour image with the floor inliers tinted green and the fitted region's top edge marked."""
    out = color_rgb.astype(np.float32).copy()
    green = np.array([0, 255, 0], np.float32)
    out[mask] = 0.45 * out[mask] + 0.55 * green
    v0 = int(round(color_rgb.shape[0] * (1.0 - lower_fraction)))
    out[max(0, v0 - 1):v0 + 1, :] = (255, 255, 0)
    return np.clip(out, 0, 255).astype(np.uint8)
