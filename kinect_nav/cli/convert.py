"""``kinect-nav convert SRC DST --to tum|fakenect|rosbag2``: a recording in another layout.

SRC is any recording ``open_recording`` reads (TUM, fakenect, a ROS bag).  Every good
frame is written with its timestamp; bad frames are reported and left out.

* ``tum``: colour PNG, depth registered to colour (1/5000 m), calibration.yaml;
* ``fakenect``: 640x480 only; the registered depth is written as raw disparity with an
  identity depth_to_color and the colour intrinsics as the IR camera's (the Kinect's
  11-bit disparity quantisation applies: a few mm at 1 m, ~2 cm at 3 m);
* ``rosbag2``: a ROS 2 bag directory (``--storage sqlite3`` or ``mcap``) with rgb8
  colour, 16UC1 registered depth (mm) and CameraInfo, mount in calibration.yaml.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from kinect_nav.cli import add_config_options, load_config_from_args
from kinect_nav.cli.replay import add_bag_options, bag_options_from_args

log = logging.getLogger(__name__)

TARGETS = ("tum", "fakenect", "rosbag2")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("convert", help="write a recording (TUM, fakenect, ROS bag) in another layout",
                       description="Read SRC (TUM or fakenect recording, ROS 1 bag, ROS 2 bag or .mcap) and "
                                   "write its frames to the new DST in the layout --to names.")
    p.add_argument("src", metavar="SRC", help="the recording to read")
    p.add_argument("dst", metavar="DST", help="the new recording (a directory that does not exist or is empty)")
    p.add_argument("--to", required=True, choices=TARGETS, help="layout of DST")
    p.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3",
                   help="rosbag2: storage plugin (default sqlite3)")
    add_config_options(p)
    add_bag_options(p)
    p.set_defaults(func=_run)


def _writer(to: str, dst: Path, calib, storage: str):
    from kinect_nav.geometry import Extrinsics
    from kinect_nav.recordings import Calibration, FakenectWriter, TumWriter

    if to == "tum":
        return TumWriter(dst, Calibration(calib.color, calib.mount))
    if to == "fakenect":
        c = calib.color
        if (c.width, c.height) != (640, 480):
            from kinect_nav.errors import UsageError

            raise UsageError(f"--to fakenect needs 640x480 frames, the source's are {c.width}x{c.height}")
        identity = Extrinsics.from_arrays([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0])
        return FakenectWriter(dst, Calibration(c, calib.mount, c, identity))
    from kinect_nav.recordings.rosbag import Rosbag2Writer

    return Rosbag2Writer(dst, calib, storage=storage)


def convert(src: str | Path, dst: str | Path, to: str, config, bag=None, storage: str = "sqlite3") -> tuple[int, int]:
    """Write every good frame of ``src`` to ``dst`` in layout ``to``; returns (written, skipped)."""
    from kinect_nav.geometry import metres_to_raw
    from kinect_nav.recordings import open_recording
    from kinect_nav.replay import _mount_from_config

    rec = open_recording(src, mount=_mount_from_config(config), bag=bag)
    written = skipped = 0
    with _writer(to, Path(dst), rec.calibration, storage) as w:
        for frame in rec:
            if not frame.ok:
                skipped += 1
                continue
            if to == "fakenect":
                raw = None if frame.depth is None else metres_to_raw(frame.depth)
                w.write(frame.color, raw, frame.timestamp, accel=frame.accel)
            elif to == "tum":
                w.write(frame.color, frame.depth, frame.timestamp, accel=frame.accel)
            else:
                w.write(frame.color, frame.depth, frame.timestamp)
            written += 1
    return written, skipped


def _run(args: argparse.Namespace) -> int:
    cfg = load_config_from_args(args)
    written, skipped = convert(args.src, args.dst, args.to, cfg, bag_options_from_args(args, cfg), args.storage)
    print(f"convert: {written} frames written to {args.dst} ({args.to}), {skipped} bad frames left out",
          file=sys.stderr)
    return 0
