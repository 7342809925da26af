"""Write synthetic recordings (TUM or fakenect layout) with their ground truth.

Output of one scenario (a recording directory):

* the recording itself (TumWriter / FakenectWriter) with ``calibration.yaml``;
* ``scenario.json``: name, family, seed, layout, frames, parameters;
* ``truth.jsonl``: one JSON object per colour frame, in frame order;
* ``truth/{frame:06d}.png``: 8-bit edge labels (0, 1 = left edge, 2 = right edge).

Everything is a pure function of (scenario, frames, seed, layout): the same
arguments give byte-identical files.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import logging
import multiprocessing
import os
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable, Optional

import cv2
import numpy as np

from kinect_nav.capture.kinect_motor import tilt_roll_to_accel
from kinect_nav.errors import RecordingError, UsageError
from kinect_nav.geometry import KINECT_COLOR_INTRINSICS, KINECT_DEPTH_INTRINSICS, KINECT_DEPTH_TO_COLOR, \
    TUM_DEFAULT_INTRINSICS, raw_to_metres
from kinect_nav.recordings import FakenectWriter, TumWriter
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.synth import render as R
from kinect_nav.synth import scenarios as SC
from kinect_nav.synth import sensor as SN
from kinect_nav.synth import truth as T
from kinect_nav.synth.scene import build_scene

log = logging.getLogger(__name__)

EPOCH = 1_700_000_000.0
FPS = 30.0
LAYOUTS = ("tum", "fakenect")


def scenario_seed(name: str, seed: int) -> list[int]:
    return [int(seed) & 0xFFFFFFFF, zlib.crc32(name.encode("utf-8"))]


def calibration_for(layout: str, mount, color_intrinsics=None) -> Calibration:
    """Kinect v1 defaults for fakenect, 525/319.5/239.5 for TUM (or the given colour intrinsics)."""
    if layout == "fakenect":
        return Calibration(color_intrinsics or KINECT_COLOR_INTRINSICS, mount, KINECT_DEPTH_INTRINSICS,
                           KINECT_DEPTH_TO_COLOR)
    return Calibration(color_intrinsics or TUM_DEFAULT_INTRINSICS, mount)


class FrameRenderer:
    """Renders the frames of one scenario (scene built once; a pose per frame).

    ``frame(i)`` renders the scenario's own i-th pose; :meth:`render_pose` renders the scene
    from any sensor pose (``truth.Pose``: x offset, y along the corridor, yaw, mount), e.g. for a
    closed-loop simulation.  ``y_range`` (min, max) is the stretch of corridor the sensor will
    visit (default: that of the scenario's poses): plants far from it get fewer, larger leaves
    and the distractors lie ahead of its middle.

    ``every`` > 1 keeps every ``every``-th frame of a recording ``every`` times as long (a lower
    frame rate, 30 / ``every`` fps, over the same stretch of the same scene): frame i is the
    scenario's pose ``every * i``, with that frame's timestamp and sensor noise; only the lag of a
    continuous drive's auto-exposure, which runs per written frame, keeps its time constant.
    """

    def __init__(self, scenario: SC.Scenario, seed: int, layout: str, frames: int, color_intrinsics=None,
                 y_range: Optional[tuple] = None, every: int = 1):
        if layout not in LAYOUTS:
            raise UsageError(f"unknown layout '{layout}' (tum or fakenect)")
        if int(every) < 1:
            raise UsageError(f"every must be at least 1, got {every}")
        self.scenario = scenario
        self.layout = layout
        self.seed = int(seed)
        self.every = int(every)
        ss = scenario_seed(scenario.name, seed)
        pose_rng = np.random.default_rng(ss + [1])
        path = scenario.poses(frames * self.every, scenario.mount, pose_rng)
        self.poses = path[::self.every]
        ys = [p.y for p in path] if y_range is None else [float(y_range[0]), float(y_range[1])]
        cam_y = float(np.mean(ys)) if y_range is None else 0.5 * (ys[0] + ys[1])
        params = scenario.scene
        far = max(ys)
        if scenario.positive and far > params.row_end - 6.0:
            # a long drive: the rows go on (a long greenhouse) so the sensor never reaches the end wall
            params = dataclasses.replace(params, row_end=float(np.ceil(far + 8.0)))
        self.params = params
        self._scene_args = (params, int(np.random.default_rng(ss + [0]).integers(2 ** 31)), cam_y, (min(ys), max(ys)))
        self._scene = None
        self.light = R.lighting_for(params)
        self.calibration = calibration_for(layout, scenario.mount, color_intrinsics)
        self._rng = np.random.default_rng(ss + [2])
        # per-recording colour offsets (white balance, exposure bias) and slowly varying per frame
        self._wb0 = np.exp(self._rng.normal(0, scenario.wb_jitter, 3))
        self._gain = None

    @property
    def scene(self):
        """The scene (built on first use: a parent whose frames are rendered in worker processes
        only runs :meth:`finish` and never builds it)."""
        if self._scene is None:
            params, seed, cam_y, cam_range = self._scene_args
            self._scene = build_scene(params, seed=seed, cam_y=cam_y, cam_range=cam_range)
        return self._scene

    def frame(self, i: int) -> dict:
        """Render frame i: colour (uint8 RGB), depth (TUM: metres registered; fakenect: raw IR uint16),
        labels (uint8) and the truth record."""
        return self.render_pose(self.poses[i], i)

    def render_pose(self, pose: T.Pose, i: int = 0) -> dict:
        """Render the scene from ``pose`` (``Pose(x, y, yaw_rad, mount)`` or
        ``Pose.from_truth(heading_rad, offset_m, y, mount)``) as frame ``i`` (``i`` seeds the
        sensor noise and gives the timestamp): the same dict as :meth:`frame`.  The mount is the
        pose's own (calibration.yaml holds the scenario's)."""
        return self.finish(self.render_part(pose, i))

    def render_part(self, pose: T.Pose, i: int) -> dict:
        """Everything of a frame that does not depend on the frames before it (the renders, the
        depth model, labels, truth): what worker processes compute; :meth:`finish` (in frame
        order: auto-exposure adapts with a lag in a drive) turns it into the frame."""
        sc = self.scenario
        rng = np.random.default_rng(scenario_seed(sc.name, self.seed) + [3, i * self.every])
        intr = self.calibration.color
        o, M = pose.colour_camera()
        rc = R.render(self.scene, o, M, intr, self.light, want_rgb=True)
        target = SN.auto_exposure(rc.rgb, sc.colour.target_grey)
        # the colour camera's draws come first in the frame's stream (finish() uses them)
        exp_jitter = float(np.exp(rng.normal(0, sc.exposure_jitter)))
        wb_jitter = np.exp(rng.normal(0, sc.wb_jitter, 3))
        noise = rng.standard_normal(SN.colour_noise_shape(sc.colour, intr.height, intr.width), dtype=np.float32)
        labels = T.edge_labels(rc.cls)
        if not sc.positive:
            labels[:] = 0          # negative scenarios: no corridor to follow, empty truth map
        if self.layout == "tum":
            raw = SN.kinect_raw_depth(rc.z, rc.cls, rc.ir, rc.gloss, rc.sunlit, intr, sc.depth, rng,
                                      projector_baseline_m=SN.PROJECTOR_BASELINE_IR_M - 0.025)
            depth = raw_to_metres(raw)
        else:
            d = self.calibration
            oi, Mi = pose.ir_camera(d.depth_to_color)
            ri = R.render(self.scene, oi, Mi, d.depth, self.light, want_rgb=False,
                          want_sun=sc.depth.sun_washout > 0)
            depth = SN.kinect_raw_depth(ri.z, ri.cls, ri.ir, ri.gloss, ri.sunlit, d.depth, sc.depth, rng)
        visible = T.corridor_visible(labels, sc.positive)
        heading, offset = pose.truth()
        rec = {
            "frame": i,
            "timestamp": round(self.timestamp(i), 6),
            "heading_rad": round(heading, 6) if visible else None,
            "offset_m": round(offset, 6) if visible else None,
            "corridor_visible": bool(visible),
            "scenario": sc.name,
            "family": sc.family,
            "geometric_heading_rad": round(heading, 6),
            "geometric_offset_m": round(offset, 6),
            "corridor_width_m": sc.scene.corridor_width,
            # the frame's own mount (the nominal one of calibration.yaml, or jittered per frame)
            "mount": {"height_m": round(pose.mount.height_m, 5), "tilt_down_deg": round(pose.mount.tilt_down_deg, 5),
                      "roll_deg": round(pose.mount.roll_deg, 5)},
            "sensor_xy_m": [round(pose.x, 6), round(pose.y, 6)],
            "distance_to_row_end_m": round(self.params.row_end - pose.y, 3),
            "edge_pixels": [int((labels == 1).sum()), int((labels == 2).sum())],
            "floor_rows": int((rc.cls == 1).any(axis=1).sum()),
            "floor_pixels": int((rc.cls == 1).sum()),
        }
        # the accelerometer at rest (the project's axis convention, kinect_motor.py), slightly noisy
        a = np.asarray(tilt_roll_to_accel(pose.mount.tilt_down_deg, pose.mount.roll_deg)) + rng.normal(0, 0.02, 3)
        accel = tuple(float(round(v, 4)) for v in a)
        return {"rgb_lin": rc.rgb, "target": target, "exp_jitter": exp_jitter, "wb_jitter": wb_jitter,
                "noise": noise, "depth": depth, "labels": labels, "truth": rec, "accel": accel}

    def finish(self, part: dict) -> dict:
        """The colour camera on a :meth:`render_part`: auto-exposure (with a lag in a continuous
        drive, else per frame), exposure and white-balance jitter, the colour pipeline."""
        sc = self.scenario
        target = part["target"]
        if self._gain is None or not sc.continuous:
            self._gain = target
        elif self.every == 1:
            self._gain = 0.8 * self._gain + 0.2 * target
        else:   # the same time constant at the lower frame rate
            keep = 0.8 ** self.every
            self._gain = keep * self._gain + (1.0 - keep) * target
        gain = self._gain * part["exp_jitter"]
        wb = self._wb0 * part["wb_jitter"]
        cm = SN.ColourModel(**{**sc.colour.__dict__, "wb": tuple(float(w) for w in wb * np.asarray(sc.colour.wb))})
        colour = SN.colour_image(part["rgb_lin"], cm, gain, None, noise=part["noise"])
        return {"color": colour, "depth": part["depth"], "labels": part["labels"], "truth": part["truth"],
                "accel": part["accel"]}

    def timestamp(self, i: int) -> float:
        base = self.scenario.timestamp_base
        if base is None:
            base = EPOCH + 1000.0 * SC.scenario_index(self.scenario.name)
        return base + i * self.every / FPS


def generate(outdir: str | Path, name: str, frames: Optional[int] = None, seed: int = 0,
             layout: Optional[str] = None, color_intrinsics=None, workers: int = 1,
             progress: Optional[Callable[[int, int], None]] = None, every: int = 1) -> dict:
    """Write one scenario's recording and truth into ``outdir``; returns its suite entry.

    ``color_intrinsics`` overrides the layout's default colour camera (tests use it to
    render the same scene in both layouts on the same pixel grid).  ``workers`` > 1 renders
    the frames in that many processes (the files are the same).  ``progress(done, frames)``
    is called after each frame is written.  ``every`` > 1: every ``every``-th frame of a
    recording that many times as long, at 30 / ``every`` fps (:class:`FrameRenderer`)."""
    return generate_scenario(outdir, SC.get_scenario(name), frames, seed, layout, color_intrinsics,
                             workers=workers, spec=("suite", name), progress=progress, every=every)


def _scenario_of(spec: tuple) -> SC.Scenario:
    """A scenario from a picklable spec: ("suite", name) or ("random", seed, index[, lamps[, fog]])."""
    if spec[0] == "random":
        from kinect_nav.synth.randomized import random_scenario

        return random_scenario(*spec[1:])
    return SC.get_scenario(spec[1])


_WORKER: dict = {}


def _frame_worker_init(spec: tuple, seed: int, layout: str, frames: int, color_intrinsics, every: int = 1) -> None:
    _single_threaded()
    _WORKER["fr"] = FrameRenderer(_scenario_of(spec), seed, layout, frames, color_intrinsics, every=every)


def _frame_worker(i: int) -> dict:
    fr = _WORKER["fr"]
    return fr.render_part(fr.poses[i], i)


#: a recording needs at least this many frames per worker process to be rendered in several
MIN_FRAMES_PER_WORKER = 12


def _parts(fr: "FrameRenderer", frames: int, workers: int, spec: Optional[tuple], seed: int, layout: str,
           color_intrinsics):
    """The frames' :meth:`FrameRenderer.render_part` in frame order: here, or in ``workers``
    processes (each builds the same scene from the spec) with a bounded look-ahead."""
    workers = min(int(workers), frames // MIN_FRAMES_PER_WORKER)
    if spec is None or workers < 2:
        for i in range(frames):
            yield fr.render_part(fr.poses[i], i)
        return
    # spawned, not forked: the parent has built its scene, so OpenCV's thread pool is running
    # (a forked child would inherit its locks and can hang in its first cv2 call)
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_frame_worker_init,
                             initargs=(spec, seed, layout, frames, color_intrinsics, fr.every)) as ex:
        pending = collections.deque()
        nxt = 0
        for _ in range(frames):
            while nxt < frames and len(pending) < 2 * workers:
                pending.append(ex.submit(_frame_worker, nxt))
                nxt += 1
            yield pending.popleft().result()


def generate_scenario(outdir: str | Path, sc: SC.Scenario, frames: Optional[int] = None, seed: int = 0,
                      layout: Optional[str] = None, color_intrinsics=None, extra: Optional[dict] = None,
                      workers: int = 1, spec: Optional[tuple] = None,
                      progress: Optional[Callable[[int, int], None]] = None, every: int = 1) -> dict:
    """Write the recording of a :class:`Scenario` object (a registered one or a drawn one, see
    :mod:`.randomized`) into ``outdir``; returns its suite entry.  ``extra`` is merged into
    scenario.json (the random mode saves what it drew there).  With ``spec`` (how a worker
    process gets the same scenario: ("suite", name) or ("random", seed, index)) and
    ``workers`` > 1 the frames are rendered in worker processes (at least
    ``MIN_FRAMES_PER_WORKER`` frames each); the files are the same."""
    frames = sc.frames if frames is None else int(frames)
    if frames < 1:
        raise UsageError(f"--frames must be at least 1, got {frames}")
    layout = layout or sc.suite_layout
    out = Path(outdir)
    t0 = time.monotonic()
    fr = FrameRenderer(sc, seed, layout, frames, color_intrinsics, every=every)
    try:
        out.mkdir(parents=True, exist_ok=True)
        if (out / "truth.jsonl").exists():
            raise RecordingError(f"{out}: already holds a synthetic recording (truth.jsonl); choose an empty directory")
        writer = TumWriter(out, fr.calibration, accelerometer=True) if layout == "tum" \
            else FakenectWriter(out, fr.calibration)
        (out / "truth").mkdir(exist_ok=True)
        _write_json(out / "scenario.json", {
            "name": sc.name, "family": sc.family, "description": sc.description, "seed": int(seed),
            "layout": layout, "frames": frames, "fps": FPS / fr.every, "positive": sc.positive,
            **({"every": fr.every} if fr.every > 1 else {}),
            "parameters": {**sc.parameters(), "scene": SC._jsonable(dataclasses.asdict(fr.params))},
            **(extra or {}),
        })
        with writer, open(out / "truth.jsonl", "w", encoding="utf-8") as tf:
            for i, part in enumerate(_parts(fr, frames, workers, spec, seed, layout, color_intrinsics)):
                f = fr.finish(part)
                ts = fr.timestamp(i)
                if layout == "tum":
                    writer.write(f["color"], f["depth"], ts, accel=f["accel"])
                else:
                    writer.write(f["color"], f["depth"], ts, sensor_stamp=i * fr.every * 2_000_000, accel=f["accel"])
                if not cv2.imwrite(str(out / "truth" / f"{i:06d}.png"), f["labels"]):
                    raise RecordingError(f"{out}/truth/{i:06d}.png: could not write")
                tf.write(json.dumps(f["truth"], sort_keys=False) + "\n")
                if progress is not None:
                    progress(i + 1, frames)
    except OSError as exc:
        raise RecordingError(f"{out}: cannot write the recording ({exc})") from exc
    log.info("%s: %d frames (%s) in %.1f s", sc.name, frames, layout, time.monotonic() - t0)
    return {"name": sc.name, "family": sc.family, "layout": layout, "frames": frames, "positive": sc.positive}


def _write_json(path: Path, obj) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n", encoding="utf-8")


def _single_threaded() -> None:
    """One OpenCV thread per process: the suite runs one process per core."""
    cv2.setNumThreads(1)


def _suite_job(args):
    outdir, name, frames, seed, layout = args
    return generate(Path(outdir) / name, name, frames, seed, layout)


def generate_suite(outdir: str | Path, seed: int = 0, frames: Optional[int] = None,
                   layout: Optional[str] = None, workers: Optional[int] = None) -> list[dict]:
    """Every scenario of the default suite into OUTDIR/<scenario>/, plus OUTDIR/suite.json."""
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{out}: cannot create ({exc})") from exc
    scen = SC.suite()
    jobs = [(str(out), s.name, frames if frames is not None else s.suite_frames, seed, layout or s.suite_layout)
            for s in scen]
    entries = _run_jobs(_suite_job, jobs, [j[2] for j in jobs], workers)
    _write_json(out / "suite.json", {"seed": int(seed), "scenarios": entries})
    return entries


def _run_jobs(fn, jobs: list, sizes: list, workers: Optional[int]) -> list:
    """``fn(job)`` for every job, in worker processes (one per CPU by default), largest first
    for a better schedule; the results are returned in the jobs' order (they do not depend on
    the schedule)."""
    order = sorted(range(len(jobs)), key=lambda k: -sizes[k])
    workers = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    results: dict[int, dict] = {}
    if workers == 1:
        for k in order:
            results[k] = fn(jobs[k])
    else:
        with ProcessPoolExecutor(max_workers=workers, initializer=_single_threaded) as ex:
            futs = {k: ex.submit(fn, jobs[k]) for k in order}
            for k, f in futs.items():
                results[k] = f.result()
    return [results[k] for k in range(len(jobs))]


def _random_job(args):
    outdir, seed, index, frames, lamps, fog = args
    from kinect_nav.synth.randomized import random_draw

    sc, drawn = random_draw(seed, index, lamps, fog)
    return generate_scenario(Path(outdir) / sc.name, sc, frames, seed, sc.suite_layout, extra={"drawn": drawn},
                             spec=("random", seed, index, lamps, fog))


def generate_random(outdir: str | Path, count: int, seed: int = 0, frames: Optional[int] = None,
                    workers: Optional[int] = None, lamps: bool = True, fog: bool = True) -> list[dict]:
    """``count`` random recordings (``randomized.random_draw(seed, index, lamps, fog)`` for index
    0..count-1) into OUTDIR/<name>/, plus OUTDIR/suite.json in the format of :func:`generate_suite`
    (``lamps`` False: the draw before the lamps were added, as the rounds up to 37 were made;
    ``fog`` False: before the fogged lens, rounds up to 39)."""
    if count < 1:
        raise UsageError(f"--random must be at least 1, got {count}")
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{out}: cannot create ({exc})") from exc
    jobs = [(str(out), int(seed), i, frames, bool(lamps), bool(fog)) for i in range(int(count))]
    entries = _run_jobs(_random_job, jobs, [1] * len(jobs), workers)
    _write_json(out / "suite.json", {"seed": int(seed), **({} if lamps else {"lamps": False}),
                                     **({} if fog else {"fog": False}), "scenarios": entries})
    return entries
