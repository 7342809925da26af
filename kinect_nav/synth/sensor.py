"""The Kinect v1 sensor model: structured-light depth and the colour camera.

Depth (:func:`kinect_raw_depth`) works in the disparity domain, like the device:
the exact z-depth from the renderer becomes continuous raw disparity with
libfreenect's formula (geometry.metres_to_raw's inverse), gets Gaussian noise
(white plus a low-frequency component), and is rounded to integer raw units,
so the quantisation steps are exactly Kinect's (about 2.6 mm at 1 m, 4 cm at
4 m).  Readings are then removed where a Kinect loses them: the projector's
shadow beside foreground edges, a band at depth discontinuities, beyond the
range limit, on dark or specular surfaces, and where direct sunlight washes the
projected pattern out.  2047 = no reading.

Colour (:func:`colour_image`): exposure and white balance, vignetting, lens
blur, shot and read noise, a display gamma and 8-bit clipping.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinect_nav.geometry import DISPARITY_A, DISPARITY_B, RAW_NO_READING, Intrinsics

#: the IR projector sits ~7.5 cm along +x (image right) of the IR camera
PROJECTOR_BASELINE_IR_M = 0.075


@dataclass(frozen=True)
class DepthModel:
    sigma_raw: float = 0.4            # white disparity noise (raw units)
    sigma_raw_lowfreq: float = 0.25   # spatially correlated disparity noise (raw units)
    max_range_m: float = 5.2          # readings fade out over the last metre before this
    min_range_m: float = 0.5
    edge_drop: float = 0.5            # probability of losing a pixel at a depth discontinuity
    dark_drop: float = 0.6            # probability scale of losing dark (low IR) surfaces
    specular_drop: float = 0.6        # probability scale of losing specular surfaces
    sun_washout: float = 0.0          # 0..1: how strongly direct sun washes the pattern out
    random_drop: float = 0.003        # isolated missing pixels
    blob_drop: float = 0.0            # heavy loss: fraction of the image lost in blotches
    washout_cells: tuple = (16, 12)   # cells (across, down) of the sunlight washout's patches: fewer = larger holes


def _blobs(rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int]) -> np.ndarray:
    """Smooth random field in ~[-1, 1] (bicubic upsampled random grid)."""
    g = rng.uniform(-1, 1, (cells[1], cells[0])).astype(np.float32)
    return cv2.resize(g, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def projector_shadow(z: np.ndarray, intr: Intrinsics, baseline_m: float) -> np.ndarray:
    """Pixels the projector (``baseline_m`` along +x of this camera) does not illuminate.

    A point at column u and depth z is at projector column u - f*b/z.  Scanning
    a row, a point is hidden from the projector if some point to its right has
    a projector column at or left of its own (the order flips): a band of no
    reading just left of every foreground edge, as on the device.
    """
    H, W = z.shape
    u = np.arange(W, dtype=np.float32)[None, :]
    zf = np.where(np.isfinite(z) & (z > 0), z, np.float32(1e6))
    up = u - np.float32(intr.fx * baseline_m) / zf
    # minimum of up over columns strictly to the right
    rev = np.minimum.accumulate(up[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([rev[:, 1:], np.full((H, 1), np.inf, np.float32)], axis=1)
    return right_min < up - 0.35


def kinect_raw_depth(z: np.ndarray, cls: np.ndarray, ir: np.ndarray, gloss: np.ndarray, sunlit: np.ndarray,
                     intr: Intrinsics, model: DepthModel, rng: np.random.Generator,
                     projector_baseline_m: float = PROJECTOR_BASELINE_IR_M) -> np.ndarray:
    """Raw 11-bit disparity (uint16, 2047 = none) from exact z-depth (inf = nothing).

    ``ir`` is the IR reflectivity (0 = glass: no reading), ``gloss`` the specularity and
    ``sunlit`` the direct sun per pixel; ``cls`` (the class map) is accepted for custom
    models and not used by this one.
    """
    H, W = z.shape
    valid = np.isfinite(z) & (z > model.min_range_m) & (ir > 0)     # ir 0: glass, seen through
    zf = np.where(valid, z, np.float32(1.0)).astype(np.float32)
    # ---- projector shadow and discontinuity band
    valid &= ~projector_shadow(np.where(valid, z, np.inf), intr, projector_baseline_m)
    zmin = cv2.erode(zf, np.ones((3, 3), np.uint8))
    zmax = cv2.dilate(zf, np.ones((3, 3), np.uint8))
    jump = (zmax - zmin) > 0.06 * zf
    # one uniform field drives the independent per-pixel decisions (decorrelated by scrambling)
    speck = rng.random((H, W), dtype=np.float32)
    u2 = np.modf(speck * np.float32(97.0))[0]
    u3 = np.modf(speck * np.float32(7919.0))[0]
    valid &= ~(jump & (u2 < model.edge_drop) & (zf > zmin + 0.03 * zf))   # the background side of edges mostly
    valid &= ~(jump & (u3 < model.edge_drop * 0.3))
    # ---- range limit: fades over the last metre, earlier for dark surfaces; blotchy
    blob = _blobs(rng, (H, W), (24, 18))
    refl = np.clip(ir, 0.05, 1.0)
    eff = zf / np.sqrt(np.clip(refl / 0.6, 0.25, 1.5))
    fade = np.clip((eff - (model.max_range_m - 1.0)) / 1.0, 0, 1)
    valid &= ~((fade > 0) & (fade > 0.5 * np.clip(blob * 0.5 + 0.5, 0, 1) + 0.5 * speck))
    # ---- dark and specular surfaces
    blob2 = _blobs(rng, (H, W), (64, 48)) * 0.5 + 0.5
    dark = np.clip((0.15 - refl) / 0.15, 0, 1) * model.dark_drop
    spec = np.clip((gloss - 0.4) / 0.6, 0, 1) * model.specular_drop
    valid &= ~((dark * (0.4 + 0.6 * blob2)) > speck * 0.9)
    valid &= ~((spec * blob2) > 0.35 + 0.3 * speck)
    # ---- sunlight washout
    if model.sun_washout > 0:
        blob3 = _blobs(rng, (H, W), tuple(model.washout_cells)) * 0.5 + 0.5
        wash = sunlit * refl * model.sun_washout
        valid &= ~(wash > 0.25 + 0.5 * blob3 * (0.7 + 0.3 * speck))
    # ---- heavy loss in blotches
    if model.blob_drop > 0:
        blob4 = _blobs(rng, (H, W), (12, 9)) * 0.5 + 0.5
        valid &= ~(blob4 < model.blob_drop)
    valid &= ~(np.modf(speck * np.float32(389.0))[0] < model.random_drop)
    # ---- disparity noise and quantisation
    disp = (1.0 / zf.astype(np.float64) - DISPARITY_B) / DISPARITY_A     # float64: rounds like metres_to_raw
    lf = _blobs(rng, (H, W), (40, 30)) * np.float32(model.sigma_raw_lowfreq * 1.7)
    disp = disp + rng.normal(0.0, model.sigma_raw, (H, W)).astype(np.float32) + lf
    raw = np.rint(disp)
    valid &= (raw >= 0) & (raw < RAW_NO_READING) & (1.0 / (raw * DISPARITY_A + DISPARITY_B) > 0)
    out = np.where(valid, raw, RAW_NO_READING).astype(np.uint16)
    return out


@dataclass(frozen=True)
class ColourModel:
    exposure: float = 1.0          # overall gain on top of auto-exposure
    wb: tuple = (1.0, 1.0, 1.0)    # white-balance gains (R, G, B)
    vignette: float = 0.35         # relative fall-off at the image corners
    blur_sigma: float = 0.8        # px
    read_noise: float = 0.006      # linear units
    shot_noise: float = 0.012
    target_grey: float = 0.20      # auto-exposure target (mean linear luminance)
    bayer: bool = True             # simulate the RGGB mosaic and its demosaicing
    veil: float = 0.0              # condensation on the lens: this share of the light spread evenly over the frame


def auto_exposure(rgb: np.ndarray, target: float) -> float:
    """Gain that brings the frame's (sub-sampled, clipped) mean luminance to ``target``."""
    lum = rgb[::8, ::8].mean(axis=2)
    m = float(np.clip(lum, 0, 4.0).mean())
    return target / max(m, 1e-4)


_VIGNETTE: dict = {}
#: linear 0..1 (in 4096 steps) to 8-bit sRGB-like values
_GAMMA_LUT = np.clip(np.rint(255.0 * np.where(np.linspace(0, 1, 4096) <= 0.0031308,
                                               12.92 * np.linspace(0, 1, 4096),
                                               1.055 * np.power(np.linspace(0, 1, 4096), 1 / 2.4) - 0.055)),
                     0, 255).astype(np.uint8)


def _vignette(h: int, w: int, strength: float) -> np.ndarray:
    key = (h, w, strength)
    if key not in _VIGNETTE:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
        _VIGNETTE[key] = np.repeat((1.0 - strength * r2 ** 1.5)[..., None], 3, axis=2).astype(np.float32)
    return _VIGNETTE[key]


def colour_noise_shape(model: ColourModel, h: int, w: int) -> tuple:
    """Shape of the standard-normal field :func:`colour_image` draws: one value per photosite
    (the Bayer mosaic) or per pixel and channel."""
    return (h, w) if model.bayer and h % 2 == 0 and w % 2 == 0 else (h, w, 3)


def colour_image(rgb_lin: np.ndarray, model: ColourModel, gain: float, rng: np.random.Generator,
                 noise: np.ndarray | None = None) -> np.ndarray:
    """Linear radiance (H, W, 3) to an 8-bit RGB image: gain and white balance, vignetting,
    lens blur, the veil of a fogged lens, then (with ``model.bayer``, as the Kinect's sensor) an RGGB Bayer mosaic with
    shot + read noise per photosite, clipping (over-exposure), an sRGB-like transfer curve
    and bilinear demosaicing to RGB (what libfreenect does on the host).  ``noise`` is the
    standard-normal field of shape :func:`colour_noise_shape` (drawn from ``rng`` when None)."""
    H, W = rgb_lin.shape[:2]
    g = (np.float32(gain * model.exposure) * np.asarray(model.wb, np.float32)).astype(np.float32)
    x = cv2.multiply(np.ascontiguousarray(rgb_lin, np.float32), _vignette(H, W, float(model.vignette)))
    x = cv2.transform(x, np.diag(g).astype(np.float32))
    if model.blur_sigma > 0:
        x = cv2.GaussianBlur(x, (0, 0), model.blur_sigma)
    if model.veil > 0:
        # droplets on the lens scatter a share of the light over the whole frame: less contrast
        v = np.float32(model.veil)
        x = x * (np.float32(1.0) - v) + v * np.asarray(cv2.mean(x)[:3], np.float32)
    if len(colour_noise_shape(model, H, W)) == 2:
        m = np.empty((H, W), np.float32)
        m[0::2, 0::2] = x[0::2, 0::2, 0]
        m[0::2, 1::2] = x[0::2, 1::2, 1]
        m[1::2, 0::2] = x[1::2, 0::2, 1]
        m[1::2, 1::2] = x[1::2, 1::2, 2]
        x = m
    sd = cv2.sqrt(cv2.max(x, 0.0) * np.float32(model.shot_noise ** 2) + np.float32(model.read_noise ** 2))
    if noise is None:
        noise = rng.standard_normal(x.shape, dtype=np.float32)
    x = x + noise * sd
    idx = np.clip(x * np.float32(4095.0) + np.float32(0.5), 0, 4095).astype(np.uint16)
    out = _GAMMA_LUT[idx]
    if out.ndim == 2:
        out = cv2.cvtColor(out, cv2.COLOR_BayerBG2RGB)   # OpenCV's name for an RGGB mosaic
    return out
