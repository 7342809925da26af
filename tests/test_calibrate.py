"""Floor-plane calibration: synthetic recordings with known mounts (TUM and raw
fakenect layouts), the accelerometer cross-check, --write, and the real frames."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from kinect_nav.calibrate import fit_floor, inlier_mask
from kinect_nav.capture.kinect_motor import tilt_roll_to_accel
from kinect_nav.cli import main
from kinect_nav.config import load_config
from kinect_nav.errors import CalibrationError
from kinect_nav.geometry import (
    KINECT_COLOR_INTRINSICS,
    KINECT_DEPTH_INTRINSICS,
    KINECT_DEPTH_TO_COLOR,
    TUM_DEFAULT_INTRINSICS,
    Intrinsics,
    Mount,
    metres_to_raw,
    world_heights,
)
from kinect_nav.recordings import Calibration, FakenectWriter, TumWriter, default_calibration, open_recording
from kinect_nav.recordings.frame import Frame


def render_scene(intr: Intrinsics, normal: np.ndarray, d: float, mount: Mount, rng: np.random.Generator,
                 noise: bool = True) -> np.ndarray:
    """z-depth of a floor (plane n.p + d = 0 in this camera's frame), two plant-row walls
    0.6 m to either side and a 0.35 m high bench ahead, with Kinect-like noise and dropouts."""
    rays = intr.rays().astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -d / (rays @ normal)
    s[~np.isfinite(s) | (s <= 0) | (s > 7.0)] = 0.0
    R = mount.camera_to_world()
    world = rays @ R.T                               # direction per pixel in the paper's frame (colour camera)
    for side in (0.6, -0.6):                         # walls X = +-0.6 from Z = floor to 1 m above it
        with np.errstate(divide="ignore", invalid="ignore"):
            t = side / world[..., 0]
        z_at = world[..., 2] * t
        hit = (t > 0) & np.isfinite(t) & ((s == 0) | (t < s)) & (z_at > -mount.height_m) & (z_at < 1.0)
        s = np.where(hit, t, s)
    with np.errstate(divide="ignore", invalid="ignore"):  # bench top Z = -h + 0.35, 1.5 < Y < 2.0, |X| < 0.3
        t = (-mount.height_m + 0.35) / world[..., 2]
    X, Y = world[..., 0] * t, world[..., 1] * t
    hit = (t > 0) & np.isfinite(t) & ((s == 0) | (t < s)) & (np.abs(X) < 0.3) & (Y > 1.5) & (Y < 2.0)
    s = np.where(hit, t, s)
    z = s
    if noise:
        z = z + rng.normal(0.0, 1.0, z.shape) * (0.002 + 0.0012 * z * z) * (z > 0)
        z[rng.random(z.shape) < 0.05] = 0.0
    return z.astype(np.float32)


def plane_of(mount: Mount) -> tuple[np.ndarray, float]:
    up_cam = mount.world_to_camera() @ np.array([0.0, 0.0, 1.0])
    return up_cam, mount.height_m  # n.p + h = 0 for floor points (up . p = -h)


def make_tum(path: Path, mount: Mount, n: int = 4, accel=None, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    intr = TUM_DEFAULT_INTRINSICS
    n_c, d = plane_of(mount)
    with TumWriter(path, Calibration(intr, Mount())) as w:
        for i in range(n):
            depth = render_scene(intr, n_c, d, mount, rng)
            color = np.full((480, 640, 3), 90, np.uint8)
            w.write(color, depth, 10.0 + i / 30, accel=accel)


MOUNTS = [Mount(0.50, 0.0, 0.0), Mount(0.80, 15.0, 3.0), Mount(1.10, 25.0, -6.0), Mount(0.35, 8.0, 10.0),
          Mount(0.60, 35.0, 0.0)]


@pytest.mark.parametrize("mount", MOUNTS, ids=lambda m: f"h{m.height_m}-t{m.tilt_down_deg}-r{m.roll_deg}")
def test_known_mount_from_a_tum_recording(tmp_path, mount):
    make_tum(tmp_path / "rec", mount)
    rec = open_recording(tmp_path / "rec")
    fit = fit_floor(list(rec), rec.calibration.color)
    assert fit.mount.height_m == pytest.approx(mount.height_m, abs=0.01)
    assert fit.mount.tilt_down_deg == pytest.approx(mount.tilt_down_deg, abs=0.5)
    assert fit.mount.roll_deg == pytest.approx(mount.roll_deg, abs=0.5)
    assert fit.frames == 4 and 0.3 < fit.inlier_share <= 1.0
    assert fit.rms_mm < 15.0


def test_known_mount_from_a_raw_fakenect_recording(tmp_path):
    """Depth rendered in the IR camera, quantised to 11-bit disparity, registered by the reader."""
    mount = Mount(0.70, 18.0, -4.0)
    n_c, d_c = plane_of(mount)
    R, t = KINECT_DEPTH_TO_COLOR.R, KINECT_DEPTH_TO_COLOR.t
    n_ir, d_ir = R.T @ n_c, d_c + n_c @ t       # the floor in the IR camera's frame
    rng = np.random.default_rng(5)
    # the walls/bench need the IR camera's mount; the floor is what matters here
    with FakenectWriter(tmp_path / "rec") as w:
        for i in range(3):
            z = render_scene(KINECT_DEPTH_INTRINSICS, n_ir, d_ir, mount, rng, noise=False)
            z[rng.random(z.shape) < 0.05] = 0
            w.write(np.zeros((480, 640, 3), np.uint8), metres_to_raw(z), 50.0 + i / 30)
    rec = open_recording(tmp_path / "rec")
    fit = fit_floor(list(rec), rec.calibration.color)
    assert fit.mount.height_m == pytest.approx(0.70, abs=0.01)
    assert fit.mount.tilt_down_deg == pytest.approx(18.0, abs=0.5)
    assert fit.mount.roll_deg == pytest.approx(-4.0, abs=0.5)


def test_bench_and_walls_do_not_win_over_the_floor():
    # a raised bench and plant-row walls share the lower image with the floor
    mount = Mount(0.5, 10.0, 0.0)
    rng = np.random.default_rng(1)
    intr = TUM_DEFAULT_INTRINSICS
    n_c, d = plane_of(mount)
    depth = render_scene(intr, n_c, d, mount, rng)
    fit = fit_floor([Frame(0, 0.0, depth=depth)], intr, seed=3)
    assert fit.mount.height_m == pytest.approx(0.5, abs=0.01)
    mask = inlier_mask(depth, intr, fit)
    heights = world_heights(depth, intr, mount)
    off_floor = np.abs(heights + 0.5) > 0.06
    bench_top = np.abs(heights - (-0.5 + 0.35)) < 0.01
    assert bench_top.sum() > 1000 and not (mask & bench_top).any()   # the bench is not floor
    assert (mask & off_floor).sum() < 0.005 * mask.sum()            # only wall feet within the depth step


def test_accelerometer_cross_check(tmp_path):
    mount = Mount(0.8, 12.0, 2.0)
    make_tum(tmp_path / "agree", mount, n=2, accel=tilt_roll_to_accel(12.3, 1.8))
    make_tum(tmp_path / "disagree", mount, n=2, accel=tilt_roll_to_accel(17.0, 2.0))
    rec = open_recording(tmp_path / "agree")
    fit = fit_floor(list(rec), rec.calibration.color)
    assert fit.accel_tilt_roll == (pytest.approx(12.3, abs=0.01), pytest.approx(1.8, abs=0.01))
    assert fit.accel_disagreement_deg < 1.0 and not fit.warnings
    rec = open_recording(tmp_path / "disagree")
    fit = fit_floor(list(rec), rec.calibration.color)
    assert fit.accel_disagreement_deg > 4.0
    assert any("accelerometer" in w for w in fit.warnings)


def test_no_floor_is_a_calibration_error():
    intr = TUM_DEFAULT_INTRINSICS
    with pytest.raises(CalibrationError):
        fit_floor([Frame(0, 0.0, depth=np.zeros((480, 640), np.float32))], intr)
    wall = np.full((480, 640), 2.0, np.float32)  # a wall facing the camera: no floor-like plane
    with pytest.raises(CalibrationError, match="floor-like"):
        fit_floor([Frame(0, 0.0, depth=wall)], intr)


def test_cli_prints_and_writes_calibration_and_config(tmp_path, capsys):
    mount = Mount(0.9, 20.0, -3.0)
    make_tum(tmp_path / "rec", mount, n=3)
    calib_out = tmp_path / "calibration.yaml"
    assert main(["calibrate", "--source", str(tmp_path / "rec"), "--frames", "2", "--write", str(calib_out)]) == 0
    out = capsys.readouterr().out
    assert "height_m" in out and "mm RMS" in out and "inlier share" in out and "over 2 frames" in out
    data = yaml.safe_load(calib_out.read_text())
    assert data["mount"]["height_m"] == pytest.approx(0.9, abs=0.01)
    assert data["color"]["fx"] == 525.0
    # a configuration file: only sensor.mount changes, the rest is kept and stays valid
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("detect:\n  canny_low: 35.0\nsensor:\n  mount:\n    height_m: 0.5\n")
    assert main(["calibrate", "--source", str(tmp_path / "rec"), "--write", str(cfg)]) == 0
    c = load_config(cfg)
    assert c.detect.canny_low == 35.0
    assert c.sensor.mount.height_m == pytest.approx(0.9, abs=0.01)
    assert c.sensor.mount.tilt_down_deg == pytest.approx(20.0, abs=0.5)
    assert c.sensor.mount.roll_deg == pytest.approx(-3.0, abs=0.5)


def test_cli_calibrates_the_live_backend_from_config(tmp_path, capsys):
    make_tum(tmp_path / "rec", Mount(0.6, 5.0, 0.0), n=2)
    assert main(["calibrate", "--set", "capture.backend=files", "--set", f"capture.path={tmp_path / 'rec'}"]) == 0
    assert "files capture" in capsys.readouterr().out


def test_cli_raw_source_writes_the_ir_calibration(tmp_path, capsys):
    mount = Mount(0.7, 18.0, 0.0)
    n_c, d_c = plane_of(mount)
    R, t = KINECT_DEPTH_TO_COLOR.R, KINECT_DEPTH_TO_COLOR.t
    z = render_scene(KINECT_DEPTH_INTRINSICS, R.T @ n_c, d_c + n_c @ t, mount, np.random.default_rng(0), noise=False)
    with FakenectWriter(tmp_path / "rec", default_calibration("fakenect")) as w:
        w.write(np.zeros((480, 640, 3), np.uint8), metres_to_raw(z), 1.0)
    out = tmp_path / "calibration.yaml"
    assert main(["calibrate", "--source", str(tmp_path / "rec"), "--write", str(out)]) == 0
    data = yaml.safe_load(out.read_text())
    assert set(data) == {"color", "mount", "depth", "depth_to_color"}
    assert data["color"]["fx"] == KINECT_COLOR_INTRINSICS.fx


# --------------------------------------------------------------------------- the real frames


def _real_recordings(real: Path, tmp: Path) -> tuple[Path, Path]:
    nyu = tmp / "nyu"
    nyu.mkdir()
    shutil.copy(real / "NYU_color.ppm", nyu / "r-1.000000-0.ppm")
    shutil.copy(real / "NYU_depth.pgm", nyu / "d-1.000000-0.pgm")
    shutil.copy(real / "NYU_calibration.yaml", nyu / "calibration.yaml")
    (nyu / "INDEX.txt").write_text("d-1.000000-0.pgm\nr-1.000000-0.ppm\n")
    tum = tmp / "tum"
    (tum / "rgb").mkdir(parents=True)
    (tum / "depth").mkdir()
    shutil.copy(real / "TUM_color.png", tum / "rgb" / "1.png")
    shutil.copy(real / "TUM_depth.png", tum / "depth" / "1.png")
    (tum / "rgb.txt").write_text("1.0 rgb/1.png\n")
    (tum / "depth.txt").write_text("1.0 depth/1.png\n")
    return nyu, tum


@pytest.mark.realdata
def test_real_nyu_frame_floor(real_data, tmp_path):
    nyu, _ = _real_recordings(real_data, tmp_path)
    rec = open_recording(nyu)
    frames = list(rec)
    fit = fit_floor(frames, rec.calibration.color)
    assert 0.4 <= fit.mount.height_m <= 1.5
    assert fit.inlier_share > 0.35
    assert abs(fit.mount.roll_deg) < 10
    # the floor inliers are in the bottom of the image (the visible floor), not on the furniture
    mask = inlier_mask(frames[0].depth, rec.calibration.color, fit)
    rows = np.nonzero(mask)[0]
    assert np.median(rows) > 300


@pytest.mark.realdata
def test_real_tum_frame_floor(real_data, tmp_path):
    """The TUM frame is hand-held at head height (about 1.77 m): above the 0.4-1.5 m of a
    robot mount, so the plausibility check here is the desk: its top must come out at
    desk height (0.65-0.80 m) above the fitted floor."""
    _, tum = _real_recordings(real_data, tmp_path)
    rec = open_recording(tum)
    frames = list(rec)
    fit = fit_floor(frames, rec.calibration.color)
    assert 0.4 <= fit.mount.height_m <= 2.0
    assert fit.inlier_share > 0.35
    z = world_heights(frames[0].depth, rec.calibration.color, fit.mount)
    desk = frames[0].depth[205:235, 40:620] > 0
    desk_top = np.median(z[205:235, 40:620][desk]) + fit.mount.height_m
    assert 0.65 <= desk_top <= 0.80


# --------------------------------------------------------------------------- kinect-nav synth's tilt/roll scenarios


def _synth(outdir: Path, scenario: str, layout: str, frames: int = 3) -> Path:
    import importlib.util

    if importlib.util.find_spec("kinect_nav.cli.synth") is None:
        pytest.skip("kinect-nav synth is not available")
    assert main(["synth", str(outdir), "--scenario", scenario, "--frames", str(frames), "--layout", layout]) == 0
    return outdir


@pytest.mark.parametrize("scenario,layout", [("tilt_down_10", "tum"), ("tilt_down_20", "fakenect"),
                                             ("roll_left", "fakenect"), ("roll_right", "tum"),
                                             # floor-height clutter; a cart hiding most of the floor
                                             ("distractors_weeds", "fakenect"), ("neg_cart", "fakenect")])
def test_known_mount_from_synth_scenarios(tmp_path, scenario, layout, capsys):
    import json

    rec_dir = _synth(tmp_path / scenario, scenario, layout)
    truth = json.loads((rec_dir / "truth.jsonl").read_text().splitlines()[0])["mount"]
    rec = open_recording(rec_dir)
    fit = fit_floor(list(rec), rec.calibration.color)
    assert fit.mount.height_m == pytest.approx(truth["height_m"], abs=0.01)
    assert fit.mount.tilt_down_deg == pytest.approx(truth["tilt_down_deg"], abs=0.5)
    assert fit.mount.roll_deg == pytest.approx(truth["roll_deg"], abs=0.5)
    assert fit.inlier_share > (0.03 if scenario == "neg_cart" else 0.2)


# --------------------------------------------------------------------------- the floor, not a raised plane; the seed


def _platform_depth(intr: Intrinsics, mount: Mount, platform_h: float, half_width: float) -> np.ndarray:
    """z-depth of a floor with a wide raised platform (|X| < half_width, from 0.3 m ahead) that
    hides most of the floor in the lower image; the floor shows on either side."""
    rays = intr.rays().astype(np.float64)
    world = rays @ mount.camera_to_world().T
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = -mount.height_m / world[..., 2]
        t_top = (-mount.height_m + platform_h) / world[..., 2]
    X, Y = world[..., 0] * t_top, world[..., 1] * t_top
    on_top = (t_top > 0) & (np.abs(X) < half_width) & (Y > 0.3)
    t = np.where(on_top, t_top, np.where(t_floor > 0, t_floor, 0.0))
    t[~np.isfinite(t) | (t > 7.0)] = 0.0
    z = t * rays[..., 2]
    z += np.random.default_rng(2).normal(0.0, 1.0, z.shape) * 0.002 * (z > 0)
    return z.astype(np.float32)


def test_the_floor_wins_over_a_larger_raised_platform():
    intr = TUM_DEFAULT_INTRINSICS
    mount = Mount(0.9, 25.0, 3.0)
    depth = _platform_depth(intr, mount, platform_h=0.3, half_width=0.45)
    heights = world_heights(depth, intr, mount)
    lower = depth[240:] > 0
    top_share = (np.abs(heights[240:] + 0.6) < 0.02)[lower].mean()   # of the bottom half (fitted)
    assert top_share > 0.7                                    # the platform is the larger plane
    fit = fit_floor([Frame(0, 0.0, depth=depth)], intr)
    assert fit.mount.height_m == pytest.approx(0.9, abs=0.007)
    assert fit.mount.tilt_down_deg == pytest.approx(25.0, abs=0.4)
    assert fit.mount.roll_deg == pytest.approx(3.0, abs=0.4)


def test_a_steep_mount_needs_its_seed():
    """Floor-like means within 60 deg of the seed mount's up: a sensor looking 70 deg down
    is found from a seed near it, and refused from the level default."""
    intr = TUM_DEFAULT_INTRINSICS
    mount = Mount(0.6, 70.0, 0.0)
    n_c, d = plane_of(mount)
    depth = render_scene(intr, n_c, d, mount, np.random.default_rng(4))
    with pytest.raises(CalibrationError, match="floor-like"):
        fit_floor([Frame(0, 0.0, depth=depth)], intr)
    fit = fit_floor([Frame(0, 0.0, depth=depth)], intr, mount_seed=Mount(0.5, 55.0, 0.0))
    assert fit.mount.height_m == pytest.approx(0.6, abs=0.007)
    assert fit.mount.tilt_down_deg == pytest.approx(70.0, abs=0.4)
