"""``kinect-nav replay RECORDING --jsonl OUT.jsonl [--edges-dir DIR] [--debug-dir DIR]``."""

from __future__ import annotations

import argparse
import sys

from kinect_nav.cli import add_config_options, load_config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="run the corridor detector over a recording, one JSON line per frame",
                       description="Process every colour frame of RECORDING (TUM or fakenect layout) in order, "
                                   "as fast as possible; write one JSON object per frame "
                                   "(shared/specs/replay-output.md).")
    p.add_argument("recording", metavar="RECORDING",
                   help="recording directory (TUM or fakenect layout) or ROS bag (.bag, .mcap, ROS 2 directory)")
    add_config_options(p)
    add_bag_options(p)
    p.add_argument("--jsonl", required=True, metavar="OUT.jsonl", help="output: one JSON object per colour frame")
    p.add_argument("--edges-dir", metavar="DIR", help="also write {frame:06d}.png edge label maps (0/1/2)")
    p.add_argument("--debug-dir", metavar="DIR", help="also write a montage of the pipeline's stages per frame")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    p.set_defaults(func=_run)


def add_bag_options(p: argparse.ArgumentParser) -> None:
    """--rgb-topic, --depth-topic, --info-topic and --calibration: how a ROS bag is read."""
    g = p.add_argument_group("ROS bags (shared/specs/telemetry.md)")
    g.add_argument("--rgb-topic", metavar="TOPIC", help="the colour topic (default: capture.rgb_topic, else by type)")
    g.add_argument("--depth-topic", metavar="TOPIC", help="the depth topic (default: capture.depth_topic, else by "
                                                          "type, registered depth preferred)")
    g.add_argument("--info-topic", metavar="TOPIC", help="the colour CameraInfo topic (default: capture.info_topic, "
                                                         "else the colour camera's)")
    g.add_argument("--calibration", metavar="FILE", help="calibration.yaml with the mount (default: the one inside "
                                                         "or beside the bag)")


def bag_options_from_args(args: argparse.Namespace, cfg):
    from kinect_nav.recordings import BagOptions

    return BagOptions.from_config(cfg).with_overrides(args.rgb_topic, args.depth_topic, args.info_topic,
                                                      args.calibration)


def _run(args: argparse.Namespace) -> int:
    import cv2

    from kinect_nav.replay import replay

    cv2.setNumThreads(1)
    cfg = load_config_from_args(args)
    progress = False if args.no_progress else None
    summary = replay(args.recording, cfg, args.jsonl, args.edges_dir, args.debug_dir, progress=progress,
                     bag=bag_options_from_args(args, cfg))
    print(summary.line(), file=sys.stderr)
    return 0
