"""``kinect-nav replay RECORDING --jsonl OUT.jsonl [--edges-dir DIR] [--debug-dir DIR]``.

Telemetry (shared/specs/telemetry.md): ``--mcap FILE`` and ``--live [HOST:]PORT`` publish
every frame for Foxglove; ``--realtime`` paces frames by their timestamps and ``--loop``
starts again at the end; SIGINT/SIGTERM then end the replay with exit 0.
"""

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
    p.add_argument("--jsonl", metavar="OUT.jsonl",
                   help="output: one JSON object per colour frame (required unless --mcap or --live)")
    p.add_argument("--edges-dir", metavar="DIR", help="also write {frame:06d}.png edge label maps (0/1/2)")
    p.add_argument("--debug-dir", metavar="DIR", help="also write a montage of the pipeline's stages per frame")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    add_telemetry_options(p)
    p.add_argument("--realtime", action="store_true", help="pace frames by their timestamps (to watch it live)")
    p.add_argument("--loop", action="store_true", help="start again at the end (until SIGINT/SIGTERM)")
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


def add_telemetry_options(p: argparse.ArgumentParser) -> None:
    """--mcap FILE and --live [HOST:]PORT (overriding telemetry.mcap and telemetry.live)."""
    g = p.add_argument_group("telemetry for Foxglove (docs/telemetry.md; needs the 'foxglove' extra)")
    g.add_argument("--mcap", metavar="FILE", help="write the run's channels to this MCAP file (telemetry.mcap)")
    g.add_argument("--live", metavar="[HOST:]PORT", help="serve them live over the Foxglove WebSocket protocol "
                                                        "(telemetry.live; host default 127.0.0.1)")


def telemetry_config_from_args(args: argparse.Namespace, cfg):
    """The configuration with --mcap/--live applied to its telemetry section (validated like the file)."""
    import dataclasses

    from kinect_nav.telemetry import parse_live

    t = cfg.telemetry
    if args.live:
        parse_live(args.live)  # one line, exit 2, for a malformed [HOST:]PORT
    t = dataclasses.replace(t, mcap=args.mcap or t.mcap, live=args.live or t.live)
    return cfg.replace(telemetry=t)


def bag_options_from_args(args: argparse.Namespace, cfg):
    from kinect_nav.recordings import BagOptions

    return BagOptions.from_config(cfg).with_overrides(args.rgb_topic, args.depth_topic, args.info_topic,
                                                      args.calibration)


def _run(args: argparse.Namespace) -> int:
    import cv2

    from kinect_nav.replay import replay

    import signal
    import threading

    from kinect_nav.errors import UsageError
    from kinect_nav.telemetry import open_telemetry

    cv2.setNumThreads(1)
    cfg = telemetry_config_from_args(args, load_config_from_args(args))
    if not args.jsonl and not (cfg.telemetry.mcap or cfg.telemetry.live):
        raise UsageError("replay: --jsonl OUT.jsonl is required (or --mcap / --live to publish only)")
    progress = False if args.no_progress else None
    stop = threading.Event()
    if args.realtime or args.loop or cfg.telemetry.live:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    # an offline replay into a file loses no frame; a paced or live one drops what the encoder cannot take
    tele = open_telemetry(cfg.telemetry, daemon=False, lossless=not (args.realtime or cfg.telemetry.live))
    try:
        summary = replay(args.recording, cfg, args.jsonl, args.edges_dir, args.debug_dir, progress=progress,
                         bag=bag_options_from_args(args, cfg), telemetry=tele, realtime=args.realtime,
                         loop=args.loop, stop=stop)
    finally:
        tele.close()
    print(summary.line(), file=sys.stderr)
    return 0
