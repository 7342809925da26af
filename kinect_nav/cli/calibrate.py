"""``kinect-nav calibrate``: the sensor's height, tilt and roll from the floor.

Source: ``--source RECORDING`` (TUM or fakenect layout), else the live capture
backend of the configuration (``capture.backend``).  The first ``--frames N``
frames with depth are used (default 10), pooled.  Prints the mount, the fit's
RMS residual and inlier share, and the accelerometer cross-check.  The
configured mount is only a loose seed (the floor's normal within 60 deg of its
up direction).

``--write FILE``:

* a file named ``calibration.yaml`` (or an existing file whose top level has
  calibration keys: color/mount/depth/depth_to_color) receives the calibration
  (the source's intrinsics, and for a raw source its IR camera and
  depth_to_color) with the fitted mount, in the recordings.md format;
* any other file is a configuration file: its ``sensor.mount`` section is set
  to the fitted values (created if missing, other keys kept; YAML comments are
  not preserved) and the result is validated against the configuration schema.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

from kinect_nav.cli import add_config_options

log = logging.getLogger(__name__)

CALIBRATION_KEYS = {"color", "mount", "depth", "depth_to_color"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="fit the floor plane and derive the sensor's height, tilt and roll",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_options(p)
    p.add_argument("--source", metavar="RECORDING", help="a recording directory (default: the live capture backend)")
    p.add_argument("--frames", type=int, default=10, metavar="N", help="frames to fit over (default 10)")
    p.add_argument("--write", metavar="FILE", help="write calibration.yaml, or the sensor.mount section of a config")
    p.add_argument("--lower-fraction", type=float, default=0.5, metavar="F",
                   help="fit over the bottom F of the image (default 0.5)")
    p.add_argument("--overlay", metavar="PNG", help="save the floor inlier mask over the first frame's colour image")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from kinect_nav.calibrate import fit_floor, inlier_mask, overlay
    from kinect_nav.capture import open_capture
    from kinect_nav.capture.files import FilesSource
    from kinect_nav.cli import load_config_from_args
    from kinect_nav.errors import CaptureTimeout, EndOfStream, UsageError

    if args.frames < 1:
        raise UsageError(f"--frames must be at least 1, got {args.frames}")
    if not 0.05 <= args.lower_fraction <= 1.0:
        raise UsageError(f"--lower-fraction must be in [0.05, 1], got {args.lower_fraction}")
    cfg = load_config_from_args(args)
    if args.source:
        from kinect_nav.capture import config_mount

        cam = FilesSource(args.source, mount=config_mount(cfg), realtime=False, loop=False)
    else:
        if cfg.capture.backend == "files":
            cfg = cfg.replace(capture=dataclasses.replace(cfg.capture, realtime=False, loop=False))
        cam = open_capture(cfg)
    frames = []
    with cam:
        calib = cam.calibration
        misses = 0
        while len(frames) < args.frames:
            try:
                f = cam.read(timeout_s=max(cfg.capture.timeout_s, 2.0))
            except EndOfStream:
                break
            except CaptureTimeout:
                misses += 1
                if misses >= 5:
                    break
                continue
            if f.ok and f.depth is not None:
                frames.append(f)
    from kinect_nav.errors import CalibrationError

    if not frames:
        raise CalibrationError(f"{args.source or cfg.capture.backend}: no frame with depth to calibrate from")
    # the configured (or the source's) mount is only a loose seed: floor-like = within 60 deg of its up
    fit = fit_floor(frames, calib.color, lower_fraction=args.lower_fraction, mount_seed=calib.mount)
    src = args.source or f"{cfg.capture.backend} capture"
    print(f"# floor fit over {fit.frames} frames of {src}")
    print(fit.summary())
    if args.overlay:
        import cv2

        img = overlay(frames[0].color, inlier_mask(frames[0].depth, calib.color, fit), args.lower_fraction)
        if not cv2.imwrite(args.overlay, cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
            raise UsageError(f"{args.overlay}: cannot write the overlay image")
        print(f"# inlier overlay: {args.overlay}")
    if args.write:
        kind = write_result(Path(args.write), calib.with_mount(fit.mount))
        print(f"# wrote the mount to {args.write} ({kind})")
    return 0


def _is_calibration_target(path: Path) -> bool:
    if path.name == "calibration.yaml":
        return True
    if path.is_file():
        from kinect_nav.config import read_yaml

        data = read_yaml(path)
        return isinstance(data, dict) and bool(data) and set(data) <= CALIBRATION_KEYS
    return False


def write_result(path: Path, calib) -> str:
    """Write calibration.yaml or a config's sensor.mount; returns which."""
    import yaml

    from kinect_nav.config import config_from_dict, read_yaml
    from kinect_nav.errors import ConfigError
    from kinect_nav.recordings import save_calibration

    m = calib.mount
    if _is_calibration_target(path):
        save_calibration(path, calib, header="kinect-nav calibration, mount fitted by kinect-nav calibrate")
        return "calibration.yaml format"
    data = read_yaml(path) if path.is_file() else {}
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(str(path), "(top level)", "must be a mapping of sections")
    sensor = data.setdefault("sensor", {}) or {}
    data["sensor"] = sensor
    if not isinstance(sensor, dict):
        raise ConfigError(str(path), "sensor", "must be a mapping")
    mount = sensor.get("mount") or {}
    if not isinstance(mount, dict):
        raise ConfigError(str(path), "sensor.mount", "must be a mapping")
    mount.update(height_m=round(float(m.height_m), 4), tilt_down_deg=round(float(m.tilt_down_deg), 3),
                 roll_deg=round(float(m.roll_deg), 3))
    sensor["mount"] = mount
    config_from_dict(data, f"{path} (fitted mount)")  # the result must be a valid configuration
    text = "# sensor.mount written by kinect-nav calibrate\n" + yaml.safe_dump(data, sort_keys=False)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return "configuration sensor.mount"
