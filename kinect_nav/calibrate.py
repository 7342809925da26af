"""Mount calibration from the floor: height, tilt and roll of the sensor.

The paper calibrates the height by hand-picking floor points.  Here the floor
plane is fitted automatically and robustly:

1. points: from each frame, the valid depth pixels of the lower part of the
   image (``lower_fraction``, default the bottom half), 0.4-5 m away, back-
   projected with the colour intrinsics (depth is registered to colour), on a
   regular sub-grid so each frame contributes at most ``points_per_frame``;
   points of all frames are pooled (the sensor is rigidly mounted, so the floor
   is the same plane in camera coordinates in every frame);
2. RANSAC, vectorised: ``iterations`` random point triples at once, each plane
   scored against a fixed random subset of the points.  Only planes that can
   be a floor are kept: normal within 60 deg of the camera's up (-y) and the
   camera above the plane.  The inlier threshold grows with depth as the
   Kinect's depth step does (z^2 x 0.0031 m per disparity step):
   ``threshold_m + 1.5 * 0.0031 * z^2``;
3. refinement: three rounds of weighted least squares (weighted covariance
   eigenvector; weight 1/sigma(z)^2) over the inliers of the current plane;
4. the mount: :func:`kinect_nav.geometry.mount_from_floor_plane`; the residual
   is the RMS point-to-plane distance of the inliers (mm), the inlier share
   is inliers / candidate points;
5. with accelerometer samples in the frames, the tilt and roll from gravity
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
#: depth range of the points used (farther, the Kinect's depth step exceeds 8 cm)
Z_MIN, Z_MAX = 0.4, 5.0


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


def _ransac(P: np.ndarray, threshold_m: float, iterations: int, rng: np.random.Generator,
            eval_points: int = 4000) -> tuple[np.ndarray, float, int]:
    m = len(P)
    Q = P[rng.choice(m, size=min(m, eval_points), replace=False)]
    thr_q = sigma_z(Q[:, 2], threshold_m)
    tri = rng.integers(0, m, size=(iterations, 3))
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    n[good] /= norm[good, None]
    n[n[:, 1] > 0] *= -1.0                      # point up (camera -y)
    d = -np.einsum("ij,ij->i", n, a)
    good &= (-n[:, 1] > 0.5) & (d > 0.05)       # within 60 deg of up, camera above the plane
    if not good.any():
        raise CalibrationError("no floor-like plane among the candidate points "
                               "(is the floor visible in the lower part of the image?)")
    n, d = n[good], d[good]
    score = (np.abs(Q @ n.T + d) < thr_q[:, None]).sum(axis=0)
    k = int(np.argmax(score))
    return n[k], float(d[k]), int(score[k])


def _refine(P: np.ndarray, n: np.ndarray, d: float, threshold_m: float, rounds: int = 3):
    thr = sigma_z(P[:, 2], threshold_m)
    w_all = 1.0 / (thr * thr)
    inl = None
    for _ in range(rounds):
        inl = np.abs(P @ n + d) < thr
        if inl.sum() < 3:
            break
        X, w = P[inl], w_all[inl]
        c = (X * w[:, None]).sum(0) / w.sum()
        Y = X - c
        C = (Y * w[:, None]).T @ Y
        evals, evecs = np.linalg.eigh(C)
        n = evecs[:, 0]
        if n[1] > 0:
            n = -n
        d = float(-n @ c)
    inl = np.abs(P @ n + d) < thr
    return n, d, inl


def fit_floor(frames: Iterable[Frame], intr: Intrinsics, *, lower_fraction: float = 0.5,
              threshold_m: float = 0.015, iterations: int = 400, points_per_frame: int = 30000,
              seed: int = 0) -> FloorFit:
    """Fit the floor plane over the frames (those with depth) and derive the mount."""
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
    n, d, _ = _ransac(P, threshold_m, iterations, rng)
    n, d, inl = _refine(P, n, d, threshold_m)
    if inl.sum() < 50:
        raise CalibrationError(f"the floor plane has only {int(inl.sum())} inlier points")
    res = P[inl] @ n + d
    mount = mount_from_floor_plane(n, d)
    fit = FloorFit(normal=n, d=d, mount=mount, rms_mm=float(np.sqrt(np.mean(res * res)) * 1000.0),
                   inlier_share=float(inl.mean()), points=len(P), inliers=int(inl.sum()), frames=used,
                   threshold_m=threshold_m)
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
    P = intr.rays() * np.asarray(depth, np.float32)[..., None]
    z = P[..., 2]
    dist = np.abs(P @ fit.normal.astype(np.float32) + np.float32(fit.d))
    return (z > fit.z_range[0]) & (z < fit.z_range[1]) & (dist < sigma_z(z, fit.threshold_m))


def overlay(color_rgb: np.ndarray, mask: np.ndarray, lower_fraction: float = 0.5) -> np.ndarray:
    """The colour image with the floor inliers tinted green and the fitted region's top edge marked."""
    out = color_rgb.astype(np.float32).copy()
    green = np.array([0, 255, 0], np.float32)
    out[mask] = 0.45 * out[mask] + 0.55 * green
    v0 = int(round(color_rgb.shape[0] * (1.0 - lower_fraction)))
    out[max(0, v0 - 1):v0 + 1, :] = (255, 255, 0)
    return np.clip(out, 0, 255).astype(np.uint8)
