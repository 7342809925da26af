"""``kinect-nav synth OUTDIR``: synthetic greenhouse RGB-D recordings with ground truth."""

from __future__ import annotations

import argparse
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth",
        help="render synthetic greenhouse RGB-D recordings with exact ground truth",
        description="Render a synthetic greenhouse corridor recording (TUM or fakenect layout) with "
                    "truth.jsonl and truth/*.png beside it, or the whole default suite. See docs/synth.md.",
    )
    p.add_argument("outdir", metavar="OUTDIR", nargs="?", help="output directory (a recording, or the suite root)")
    p.add_argument("--scenario", default="paper_concrete", metavar="NAME",
                   help="scenario to render (default: paper_concrete; --list shows all)")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="number of frames (default: the scenario's own; with --suite: each scenario's suite count)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0); same seed, same files")
    p.add_argument("--layout", choices=("tum", "fakenect"), default=None,
                   help="recording layout (default: the scenario's layout in the suite)")
    p.add_argument("--list", action="store_true", help="list the scenarios with family and description, then exit")
    p.add_argument("--suite", action="store_true", help="render every scenario of the default suite into OUTDIR/<name>/")
    p.add_argument("--random", type=int, default=None, metavar="N",
                   help="render N randomised recordings (every parameter drawn from wide ranges; "
                        "--seed picks the draw) into OUTDIR/<name>/ with suite.json")
    p.add_argument("--no-lamps", dest="lamps", action="store_false",
                   help="with --random: draw no recording at night under the assimilation lamps (the draw of "
                        "the generator before they were added: the random suites of docs/accuracy.md up to "
                        "round 37); every other draw is the same")
    p.add_argument("--no-fog", dest="fog", action="store_false",
                   help="with --random: draw no recording with a fogged lens (the draw before it was added: "
                        "the random suites of docs/accuracy.md up to round 39); every other draw is the same")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes: for --suite and --random one recording each (default: the number of CPUs); "
                        "for one recording, its frames (default 1); the files do not depend on it")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from kinect_nav.errors import UsageError
    from kinect_nav.synth import scenarios as SC

    if args.list:
        width = max(len(s.name) for s in SC.SCENARIOS)
        fw = max(len(s.family) for s in SC.SCENARIOS)
        for s in SC.SCENARIOS:
            print(f"{s.name:<{width}}  {s.family:<{fw}}  {s.description}")
        return 0
    if not args.outdir:
        raise UsageError("synth: OUTDIR is required (or use --list)")
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"synth: --frames must be at least 1, got {args.frames}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"synth: --workers must be at least 1, got {args.workers}")
    if args.random is not None and args.random < 1:
        raise UsageError(f"synth: --random must be at least 1, got {args.random}")
    if not args.lamps and args.random is None:
        raise UsageError("synth: --no-lamps is for --random (the named scenarios draw no lamps)")
    if not args.fog and args.random is None:
        raise UsageError("synth: --no-fog is for --random (the named scenarios draw no fogged lens)")
    if args.random is not None and (args.suite or args.layout):
        raise UsageError("synth: --random draws the layout of each recording; it takes no --suite or --layout")
    from kinect_nav.synth.suite import generate, generate_random, generate_suite

    t0 = time.monotonic()
    if args.random is not None:
        entries = generate_random(args.outdir, args.random, seed=args.seed, frames=args.frames, workers=args.workers,
                                  lamps=args.lamps, fog=args.fog)
        n = sum(e["frames"] for e in entries)
        neg = sum(not e["positive"] for e in entries)
        print(f"{args.outdir}: {len(entries)} random recordings ({neg} negative), {n} frames in "
              f"{time.monotonic() - t0:.1f} s (suite.json)", file=sys.stderr)
        return 0
    if args.suite:
        entries = generate_suite(args.outdir, seed=args.seed, frames=args.frames, layout=args.layout,
                                 workers=args.workers)
        n = sum(e["frames"] for e in entries)
        print(f"{args.outdir}: {len(entries)} scenarios, {n} frames in {time.monotonic() - t0:.1f} s "
              f"(suite.json)", file=sys.stderr)
        return 0
    e = generate(args.outdir, args.scenario, frames=args.frames, seed=args.seed, layout=args.layout,
                 workers=args.workers or 1)
    print(f"{args.outdir}: {e['name']} ({e['family']}), {e['frames']} frames, {e['layout']} layout "
          f"in {time.monotonic() - t0:.1f} s", file=sys.stderr)
    return 0
