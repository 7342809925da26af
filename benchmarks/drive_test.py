"""Benchmark: closed-loop drives of the real daemon down simulated rows (``make drive-test``).

Each row is one ``kinect-nav sim`` run (kinect_nav.sim.runner.run_sim): the
daemon (``kinect-nav run``, unchanged) steers the simulated robot from a start
pose off the centre line and turned, at V = 0.4 m/s and 10 frames/s of
simulated time, for 8 m; one row ends (then the end wall) and must end in STOP
before the wall.  Prints one line per row and a table, and checks the targets:

    steady cross-track (after 2 m) mean <= 2 cm and p95 <= 4 cm, no collision,
    no stop longer than 2 s (stuck) before the goal, every row end stopped before the wall.

Rows: the named scenarios of ROWS below; with ``--random N``, N randomised rows
from the synthetic scene generator (``kinect_nav.synth.randomized.random_scenario(seed,
index)``, once it exists).  Results are deterministic for a seed (lock-step clock,
docs/sim.md); the wall time is not a result.

    .venv/bin/python benchmarks/drive_test.py                        # the default rows, out/drive-test/
    .venv/bin/python benchmarks/drive_test.py --rows paper_concrete --length 3 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from machine import describe  # benchmarks/machine.py (this script's folder is on sys.path)

from kinect_nav.config import load_config
from kinect_nav.errors import KinectNavError
from kinect_nav.sim.report import Footprint, RunEnd, clear_start_pose

#: (scenario, start offset m, start yaw deg, row end): off-centre and turned, both ways
ROWS = [
    ("paper_concrete", 0.08, 5.0, False),
    ("paper_soil", -0.08, -5.0, False),
    ("pipe_rails", 0.08, -5.0, False),
    ("broken_gaps", -0.08, 5.0, False),
    ("depth_loss_black", 0.08, 5.0, False),
    ("distractors_weeds", -0.08, -5.0, False),
    ("paper_concrete", -0.08, 5.0, True),
]

TARGETS = {"mean_cm": 2.0, "p95_cm": 4.0, "stuck_s": 2.0}


def _job(args) -> dict:
    """One row's closed-loop run (``scenario``: None for a named row, or the (seed, index) of a
    randomised one)."""
    outdir, name, offset, yaw, row_end, seed, overrides, scenario = args
    from kinect_nav.sim.runner import run_sim
    from kinect_nav.sim.world import world_from_config, world_from_scene

    sets = [f"capture.sim.scenario={name}", f"capture.sim.seed={seed}", f"capture.sim.start_offset_m={offset}",
            f"capture.sim.start_yaw_deg={yaw}", f"capture.sim.row_end={'true' if row_end else 'false'}",
            *overrides]
    try:
        if scenario is None:
            cfg = load_config(None, sets)
            world = world_from_config(cfg.capture.sim)
        else:
            from kinect_nav.synth.randomized import random_scenario
            scenario = random_scenario(*scenario)
            cfg = load_config(None, sets[1:])
            world = world_from_scene(scenario.name, scenario.family, scenario.scene, scenario.mount, scenario.depth,
                                     scenario.colour, seed, cfg.capture.sim, scenario.exposure_jitter,
                                     scenario.wb_jitter)
        return run_sim(cfg, outdir, world, title=f"{name} seed {seed}")
    except KinectNavError as exc:
        return {"scenario": name, "seed": seed, "row_end": row_end, "error": str(exc),
                "start": {"offset_m": offset, "yaw_deg": yaw}}


def _random_rows(n: int, seed: int, footprint=None) -> list:
    """N positive scenarios of the random suite of ``seed`` (negative draws are skipped); with
    ``footprint``, each start pose is kept clear of the rows (``sim.report.clear_start_pose``)."""
    try:
        from kinect_nav.synth.randomized import random_scenario
    except ImportError:
        sys.exit("drive_test: --random needs kinect_nav.synth.randomized.random_scenario(seed, index), "
                 "which this tree does not have yet; use the named rows")
    rows, index = [], 0
    while len(rows) < n:
        sc = random_scenario(seed, index)
        index += 1
        if not sc.positive:
            continue
        i = len(rows)
        sign = 1 if i % 2 == 0 else -1
        yaw = sign * (-1) ** (i // 2) * 5.0
        offset = sign * 0.08
        if footprint is not None:
            offset, yaw = clear_start_pose(offset, yaw, sc.scene.corridor_width / 2.0, footprint)
        # the scenario travels to a worker process as (seed, index): it holds local functions,
        # which do not pickle, and is drawn again there
        rows.append((sc.name, offset, yaw, i == n - 1, (seed, index - 1)))
    return rows


def _fmt(v, nd=1) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def table(results: list[dict]) -> str:
    head = (f"{'row':<22} {'start':>12} {'made good':>9} {'xte mean':>8} {'p95':>5} {'max':>5} {'hdg mean':>8} "
            f"{'stops':>5} {'longest':>7} {'coll':>4}  end")
    lines = [head, "-" * len(head)]
    for r in results:
        st = r["start"]
        start = f"{st['offset_m'] * 100:+.0f}cm {st['yaw_deg']:+.0f}deg"
        name = r["scenario"] + (" (end)" if r.get("row_end") else "")
        if "error" in r:
            lines.append(f"{name:<22} {start:>12}  error: {r['error']}")
            continue
        s, h = r["cross_track_steady_cm"], r["heading_steady_deg"]
        end = r["end"]
        if r.get("row_end"):
            end += f"; before the wall: {'yes' if r['stopped_before_wall'] else 'NO'} ({r['wall_clearance_m']:.2f} m)"
        lines.append(f"{name:<22} {start:>12} {r['distance_made_good_m']:>8.2f}m {_fmt(s['mean']):>8} "
                     f"{_fmt(s['p95']):>5} {_fmt(s['max']):>5} {_fmt(h['mean']):>8} {r['stops']:>5} "
                     f"{r['longest_stop_s']:>6.1f}s {r['collisions']:>4}  {end}")
    return "\n".join(lines)


def verdict(results: list[dict]) -> list[str]:
    """The targets each row misses (empty: all met)."""
    out = []
    for r in results:
        name = r["scenario"] + (" (end)" if r.get("row_end") else "")
        if "error" in r:
            out.append(f"{name}: did not run ({r['error']})")
            continue
        s = r["cross_track_steady_cm"]
        if not r.get("row_end"):
            if s["mean"] is None or s["mean"] > TARGETS["mean_cm"]:
                out.append(f"{name}: steady cross-track mean {_fmt(s['mean'])} cm > {TARGETS['mean_cm']:g} cm")
            if s["p95"] is None or s["p95"] > TARGETS["p95_cm"]:
                out.append(f"{name}: steady cross-track p95 {_fmt(s['p95'])} cm > {TARGETS['p95_cm']:g} cm")
        if r["collisions"]:
            out.append(f"{name}: {r['collisions']} collision(s)")
        if r["stuck"]:
            out.append(f"{name}: stuck {r['stuck_s']:.1f} s")
        if r.get("row_end") and not r["stopped_before_wall"]:
            out.append(f"{name}: did not stop before the wall")
        if not r.get("row_end") and r.get("end") == RunEnd.TIME_LIMIT.value:
            # every stop short of 2 s, yet the row not driven: as much a miss as one long stop
            out.append(f"{name}: did not reach the goal in the time limit "
                       f"({r['distance_made_good_m']:.2f} m made good)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/drive-test", help="one run directory per row below this")
    ap.add_argument("--rows", nargs="*", metavar="SCENARIO", help="only these scenarios of the default rows")
    ap.add_argument("--random", type=int, default=0, metavar="N", help="N randomised rows instead")
    ap.add_argument("--seed", type=int, default=101, help="scene seed of every row (default 101)")
    ap.add_argument("--length", type=float, default=8.0, help="metres per row (default 8)")
    ap.add_argument("--size", default="640x480", help="rendered image size (default 640x480)")
    ap.add_argument("--workers", type=int, default=1, help="rows run in parallel (default 1)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="any configuration override, for every row")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    w, _, h = args.size.partition("x")
    overrides = [f"capture.sim.row_length_m={args.length}", f"capture.sim.width={int(w)}",
                 f"capture.sim.height={int(h)}", *args.overrides]
    if args.random:
        rows = _random_rows(args.random, args.seed, Footprint.from_config(load_config(None, overrides).capture.sim))
    else:
        rows = [(n, o, y, e, None) for n, o, y, e in ROWS if not args.rows or n in args.rows]
    jobs = [(str(Path(args.out) / f"{i:02d}_{r[0]}{'_end' if r[3] else ''}"), r[0], r[1], r[2], r[3], args.seed,
             overrides, r[4]) for i, r in enumerate(rows)]
    print(f"drive-test: {len(jobs)} rows, {args.length:g} m, seed {args.seed}, {args.size}; {describe()}",
          file=sys.stderr)
    t0 = time.monotonic()
    if args.workers > 1:
        with ProcessPoolExecutor(max_workers=args.workers) as ex:
            results = list(ex.map(_job, jobs))
    else:
        results = []
        for j in jobs:
            results.append(_job(j))
            r = results[-1]
            print(f"  {r['scenario']}: {r.get('error') or r['end']}", file=sys.stderr)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "summary.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(results, indent=1))
    print(table(results))
    misses = verdict(results)
    print(f"\ntargets: {'all met' if not misses else str(len(misses)) + ' missed'} "
          f"({time.monotonic() - t0:.0f} s wall)")
    for m in misses:
        print(f"  - {m}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
