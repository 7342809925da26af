"""``kinect-nav eval SUITE_DIR [SUITE_DIR ...] [--config FILE] [--out report.json] [--plot FILE.png]``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from kinect_nav.cli import add_config_options, load_config_from_args

MODES = ("full", "paper", "depth_only", "color_only")


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="score the detector against a synthetic suite's ground truth",
                       description="Replay every recording of SUITE_DIR (kinect-nav synth OUTDIR --suite, or "
                                   "--random N) and score it per scenario family: detection rate, false "
                                   "detections, wrong steers (heading > 5 deg or offset > 10 cm off, of the "
                                   "detected corridor frames), heading and offset errors, edge "
                                   "precision/recall/F1 at 3 px; then the reliability table (per confidence "
                                   "threshold: detection and wrong-steer rates). Several SUITE_DIRs are scored "
                                   "pooled.")
    p.add_argument("suite", metavar="SUITE_DIR", nargs="+")
    add_config_options(p)
    p.add_argument("--out", metavar="report.json", help="write the full report as JSON")
    p.add_argument("--plot", metavar="FILE.png",
                   help="draw the reliability curves (detection and wrong-steer rate against the confidence "
                        "threshold) as a PNG")
    p.add_argument("--replay-dir", metavar="DIR",
                   help="score existing replay output instead of replaying: DIR/<name>.jsonl and "
                        "DIR/<name>/edges/{frame:06d}.png")
    p.add_argument("--baseline", choices=("depth_only", "color_only"),
                   help="score a baseline instead (same as --set detect.mode=...)")
    p.add_argument("--compare", action="store_true",
                   help="score the configured detector AND both baselines, printed side by side")
    p.add_argument("--scenarios", action="store_true", help="print one row per scenario instead of per family")
    p.add_argument("--families", metavar="A,B", type=_names,
                   help="score only these scenario families (comma-separated)")
    p.add_argument("--exclude-families", metavar="A,B", type=_names,
                   help="leave these scenario families out (comma-separated), e.g. for a leave-one-family-out "
                        "table")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import dataclasses

    import cv2

    from kinect_nav.errors import UsageError
    from kinect_nav.evaluate import (evaluate_suite, format_comparison, format_reliability, format_table,
                                     reliability_plot)

    cv2.setNumThreads(1)
    cfg = load_config_from_args(args)
    if args.baseline:
        cfg = cfg.replace(detect=dataclasses.replace(cfg.detect, mode=args.baseline))
    if args.compare and args.replay_dir:
        raise UsageError("--compare replays the suite itself; it cannot be combined with --replay-dir")
    for opt, path in (("--plot", args.plot), ("--out", args.out)):   # refuse before a long evaluation
        if path and not Path(path).resolve().parent.is_dir():
            raise UsageError(f"{opt} {path}: no such directory")
    if args.plot and Path(args.plot).suffix.lower() != ".png":
        raise UsageError(f"--plot {args.plot}: the plot is a PNG (name it .png)")
    cfgs = [cfg]
    if args.compare:
        cfgs += [cfg.replace(detect=dataclasses.replace(cfg.detect, mode=m))
                 for m in ("depth_only", "color_only") if m != cfg.detect.mode]
    reports = []
    for c in cfgs:
        rep = evaluate_suite(args.suite, c, args.replay_dir, progress=sys.stderr.isatty(),
                             families=args.families, exclude_families=args.exclude_families)
        reports.append(rep)
        print(format_table(rep, scenarios=args.scenarios))
        print()
        print(format_reliability(rep))
        print()
    if len(reports) > 1:
        print(format_comparison(reports))
    if args.plot:
        reliability_plot(reports, args.plot, min_confidence=cfg.daemon.min_confidence)
        print(f"# reliability plot: {args.plot}")
    if args.out:
        data = reports[0] if len(reports) == 1 else {"reports": reports}
        try:
            with open(args.out, "w", encoding="utf-8") as fh:
                json.dump(data, fh, indent=2)
                fh.write("\n")
        except OSError as exc:
            raise UsageError(f"{args.out}: cannot write ({exc.strerror})") from exc
    return 0
