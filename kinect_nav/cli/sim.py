"""``kinect-nav sim OUTDIR``: the real daemon drives a simulated robot down a synthetic row (docs/sim.md)."""

from __future__ import annotations

import argparse
import json
import sys

from kinect_nav.cli import add_config_options, load_config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="closed loop: kinect-nav run drives a simulated robot down a synthetic row; report the run",
        description="Run the navigation daemon (kinect-nav run, unchanged) against a simulated robot: the "
                    "sim capture backend renders each frame from the robot's pose in a synthetic greenhouse, "
                    "the mock controller integrates each DRIVE into that pose, both on one lock-step clock. "
                    "Writes report.json, trajectory.jsonl, trajectory.png, controller.jsonl and daemon.log "
                    "into OUTDIR. The row, start pose, robot and clock are the capture.sim.* keys "
                    "(kinect-nav config keys); the options below set the common ones.",
    )
    p.add_argument("outdir", metavar="OUTDIR", help="where the run's report and logs go")
    add_config_options(p)
    p.add_argument("--scenario", metavar="NAME", help="synthetic scenario (capture.sim.scenario)")
    p.add_argument("--seed", type=int, metavar="S", help="scene seed (capture.sim.seed)")
    p.add_argument("--length", type=float, metavar="M", help="metres to drive (capture.sim.row_length_m)")
    p.add_argument("--row-end", action="store_true", help="the rows end there and a wall follows: the robot "
                                                          "must stop before it (capture.sim.row_end)")
    p.add_argument("--no-mcap", action="store_true", help="do not ask the daemon for an MCAP of the run")
    p.add_argument("--json", action="store_true", help="print the whole report as JSON on stdout")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    shortcuts = {"scenario": args.scenario, "seed": args.seed, "row_length_m": args.length,
                 "row_end": True if args.row_end else None}
    args.overrides = list(args.overrides) + [f"capture.sim.{k}={v}" for k, v in shortcuts.items() if v is not None]
    cfg = load_config_from_args(args)   # ConfigError -> one line, exit 2

    from kinect_nav.sim.runner import run_sim, summary_line
    from kinect_nav.sim.world import world_from_config

    report = run_sim(cfg, args.outdir, world_from_config(cfg.capture.sim), mcap=not args.no_mcap)
    if args.json:
        print(json.dumps(report, indent=1))
    print(summary_line(report), file=sys.stderr)
    return 0
