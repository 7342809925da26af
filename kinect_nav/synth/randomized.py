"""Randomised greenhouse scenarios (``kinect-nav synth OUT --random N --seed S``).

:func:`random_scenario` draws one :class:`~kinect_nav.synth.scenarios.Scenario` from
(seed, index): the path's material and colour, what lies beside it, the rows, the
corridor width, the mount, the poses, the light, the clutter and, for a share of
recordings, a negative (no corridor to follow).  Each recording gets a ``family``
label, the condition its draw is built around (``FAMILY_WEIGHTS``): only that
family's condition is drawn strong, the others are drawn from their mild ranges,
so that a leave-one-family-out score leaves out exactly that condition.  The
distributions are written down in docs/synth.md ("Randomised mode"); the draw is a
pure function of (seed, index).
"""

from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np

from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
from kinect_nav.synth.scenarios import Scenario, fixed_path
from kinect_nav.synth.scene import SceneParams
from kinect_nav.synth.sensor import ColourModel, DepthModel
from kinect_nav.synth.truth import Pose, project_corridor_lines

#: families of the random mode and their share of recordings (negatives ~17 %)
FAMILY_WEIGHTS = {
    "plain": 0.13, "foil": 0.15, "benches": 0.07, "hard_sun": 0.12, "tilt_roll": 0.12, "low_green": 0.12,
    "side_path": 0.12, "negative": 0.17,
}
FLOORS = ("concrete", "paving", "brick", "asphalt", "gravel", "soil")
#: beside the path (what lies under the rows, at path height): the path's own material, foil, soil, gravel,
#: woven ground cover / mats
BESIDE = ("same", "foil_white", "foil_black", "soil", "gravel", "white", "black")
ROWS = ("tall_stems", "low_crop", "raised_bed", "bench", "pots", "slabs", "bags")
LIGHTS = ("overcast", "evening", "diffuse", "low_sun", "noon", "lamps")
#: night under the assimilation lamps: its share of the recordings of every family but hard sun,
#: the kinds of lamp and their colours (linear RGB): sodium (HPS) orange, red-blue LED magenta
LAMPS_SHARE = 0.12
LAMPS = ("hps", "led")
LAMP_RGB = {"hps": np.array([1.0, 0.62, 0.2]), "led": np.array([1.0, 0.3, 0.85])}
#: condensation on the lens and the sensor's windows (a humid house, a cold camera): its share of
#: the recordings of every family but hard sun
FOG_SHARE = 0.1
NEGATIVES = ("row_end", "obstacle", "open_floor", "facing_row")
#: frames per random recording
FRAMES = 8
#: ms between the timestamps of consecutive random recordings' first frames
_TS_EPOCH = 1_800_000_000.0


def _stream(seed: int, index: int, name: bytes = b"") -> np.random.Generator:
    """The random stream of recording ``index`` of seed ``seed`` (``name``: a condition drawn from
    a stream of its own, so that adding it changes no other draw)."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(index), zlib.crc32(b"random-greenhouse" + name)])


def random_scenario(seed: int, index: int, lamps: bool = True, fog: bool = True) -> Scenario:
    """The ``index``-th scenario of the random suite of ``seed`` (see :func:`random_draw`)."""
    return random_draw(seed, index, lamps, fog)[0]


def random_draw(seed: int, index: int, lamps: bool = True, fog: bool = True) -> tuple[Scenario, dict]:
    """(scenario, what was drawn): the scenario of recording ``index`` of random suite ``seed``.

    The scenario's ``suite_layout`` is the drawn layout and ``frames`` = ``suite_frames`` =
    :data:`FRAMES`; the dict holds the high-level draws (family, materials, rows, light,
    clutter, negative kind, pose mode) that scenario.json saves under ``"drawn"``.

    ``lamps`` False: no recording is drawn at night under the lamps (:data:`LAMPS_SHARE`), which
    is the draw of the generator before the lamps were added (commit ``9208950`` and earlier);
    every other draw is the same either way (the lamps have a random stream of their own).
    ``fog`` False: no recording is drawn with a fogged lens (:data:`FOG_SHARE`), the draw before
    the fog was added (rounds up to 39); likewise every other draw is the same.
    """
    rng = _stream(seed, index)
    fams = list(FAMILY_WEIGHTS)
    w = np.array([FAMILY_WEIGHTS[f] for f in fams])
    family = fams[int(rng.choice(len(fams), p=w / w.sum()))]
    d: dict = {"family": family}
    u = rng.uniform

    # ---- the path and what lies beside it
    floor = FLOORS[int(rng.integers(len(FLOORS)))]
    bright = u(0.7, 1.3)
    tint = tuple(round(float(bright * math.exp(rng.normal(0, 0.06))), 4) for _ in range(3))
    if family == "foil":
        beside = "foil_white" if rng.random() < 0.6 else "foil_black"
        floor = ("concrete", "paving", "gravel")[int(rng.integers(3))]
    else:
        beside = ("same", "soil", "gravel", "white", "black")[int(rng.integers(5))]
    same = beside == "same" or beside == floor          # no change of material at the path's edge
    # ---- the rows
    if family == "benches":
        rows = "bench"
    else:
        choices = ["tall_stems", "low_crop", "raised_bed", "pots", "slabs", "bags"]
        rows = choices[int(rng.integers(len(choices)))]
        if family == "foil" and rows == "raised_bed":
            rows = "tall_stems"           # the foil lies flat: no soil bed on it
    kind = {"tall_stems": ("tomato", "cucumber"), "low_crop": ("young", "pepper"), "raised_bed": ("cucumber", "pepper"),
            "bench": ("young", "pepper"), "pots": ("pepper", "young", "tomato"),
            "slabs": ("tomato", "cucumber"), "bags": ("tomato", "cucumber", "pepper")}[rows]
    plant = kind[int(rng.integers(len(kind)))]
    hr = {"tomato": (1.2, 2.0), "cucumber": (1.2, 2.0), "pepper": (0.7, 1.4), "young": (0.25, 0.7)}[plant]
    h0 = float(u(hr[0], (hr[0] + hr[1]) / 2))
    heights = (round(h0, 3), round(float(u(h0 + 0.1, hr[1] + 0.1)), 3))
    base = {"tall_stems": "bags" if rng.random() < 0.5 else "none", "low_crop": "none", "raised_bed": "ridge",
            "bench": "none", "pots": "pots", "slabs": "slab", "bags": "bags"}[rows]
    if base == "none" and same:
        base = "bags"             # a row on the path's own material needs something at its foot
    if rows == "raised_bed":
        floor, beside, same = "soil", "soil", True
    setback = 0.0
    if not same and (base == "none" or rng.random() < 0.5):
        setback = round(float(u(0.15, 0.45) if base == "none" else u(0.0, 0.3)), 3)
    width = round(float(u(0.6, 1.4)), 3)
    hw = width / 2
    gaps = []
    for _ in range(int(rng.integers(0, 4))):
        g0 = float(u(-1.0, 9.0))
        gaps.append((int(rng.choice([1, -1])), round(g0, 2), round(g0 + float(u(0.5, 1.5)), 2)))
    overhang = round(float(u(0.02, 0.14)), 3)
    big_leaves = int(rng.integers(0, 31)) if rng.random() < 0.4 else 0
    # ---- clutter (low green only strong in its family)
    clutter: list = []
    weeds = int(rng.integers(0, 8)) if rng.random() < 0.3 else 0
    trays = moss = 0
    if family == "low_green":
        kinds = [k for k in ("weeds", "trays", "moss") if rng.random() < 0.6] or ["trays"]
        weeds = int(rng.integers(15, 40)) if "weeds" in kinds else weeds
        trays = int(rng.integers(2, 7)) if "trays" in kinds else 0
        moss = int(rng.integers(3, 9)) if "moss" in kinds else 0
        clutter += kinds
    debris = int(rng.integers(2, 9)) if rng.random() < 0.3 else 0      # dead leaves and a hose
    wet = int(rng.integers(1, 4)) if rng.random() < 0.25 else 0         # puddles
    rails = rows in ("tall_stems", "bags", "slabs") and rng.random() < 0.25 and setback == 0.0
    clutter += [k for k, on in (("weeds", weeds > 0 and "weeds" not in clutter), ("debris_hose", debris > 0),
                                ("puddles", wet > 0), ("pipe_rails", rails)) if on]
    # ---- light
    if family == "hard_sun":
        light = "low_sun" if rng.random() < 0.5 else "noon"
    else:
        light = ("overcast", "evening", "diffuse")[int(rng.integers(3))]
    warm = {"overcast": 0.0, "evening": float(u(0.15, 0.3)), "diffuse": float(u(0.05, 0.2)),
            "low_sun": float(u(0.1, 0.3)), "noon": float(u(0.0, 0.06))}[light]
    elev = {"low_sun": float(u(8, 25)), "noon": float(u(60, 80))}.get(light, float(u(15, 40)))
    azim = float(u(-180, 180))
    depth = DepthModel()
    colour = ColourModel(target_grey=round(float(u(0.17, 0.24)), 3))
    if light == "low_sun":
        depth = dataclasses.replace(depth, sun_washout=round(float(u(0.6, 1.6)), 3))
        colour = ColourModel(exposure=round(float(u(1.3, 2.0)), 3), target_grey=0.22)
    elif light == "noon":
        depth = dataclasses.replace(depth, sun_washout=round(float(u(1.8, 3.0)), 3),
                                    washout_cells=(int(rng.integers(5, 12)), int(rng.integers(4, 9))))
        colour = ColourModel(exposure=round(float(u(1.8, 2.6)), 3), target_grey=0.26)
    # ---- night under the assimilation lamps (drawn from a stream of its own: the other draws of a
    # (seed, index) are the same with or without it)
    lrng = _stream(seed, index, b"-lamps")
    lamp = LAMPS[int(lrng.integers(len(LAMPS)))] if lrng.random() < LAMPS_SHARE and lamps and \
        family != "hard_sun" else None
    if lamp:
        light, warm = "lamps", 0.0
        elev, azim = float(lrng.uniform(78, 88)), float(lrng.uniform(-180, 180))
        lamp_rgb = LAMP_RGB[lamp] * np.exp(lrng.normal(0, 0.05, 3))
        # the camera's automatic white balance takes part of the cast out; sodium lamps' near
        # infrared washes some of the pattern out where they shine straight down
        awb = (lamp_rgb / lamp_rgb[1]) ** -float(lrng.uniform(0.1, 0.45))
        colour = ColourModel(wb=tuple(round(float(x), 3) for x in awb), target_grey=round(float(lrng.uniform(0.15, 0.22)), 3),
                             read_noise=0.012, shot_noise=0.016)
        if lamp == "hps":
            depth = dataclasses.replace(depth, sun_washout=round(float(lrng.uniform(0.1, 0.5)), 3))
    # ---- condensation on the lens (a stream of its own, as the lamps): the image blurred and veiled,
    # the projector's pattern scattered (depth lost in blotches and specks)
    frng = _stream(seed, index, b"-fog")
    fogged = frng.random() < FOG_SHARE and fog and family != "hard_sun"
    if fogged:
        colour = dataclasses.replace(colour, blur_sigma=round(float(frng.uniform(1.8, 4.0)), 2),
                                     veil=round(float(frng.uniform(0.15, 0.4)), 3))
        depth = dataclasses.replace(depth, blob_drop=round(float(frng.uniform(0.05, 0.25)), 3),
                                    random_drop=round(float(frng.uniform(0.01, 0.05)), 3))
    # ---- the mount
    height = round(float(u(0.3, 1.2)), 3)
    if family == "tilt_roll":
        tilt = float(u(12, 25)) if rng.random() < 0.6 else float(u(0, 12))
        roll = float(rng.choice([1, -1]) * u(3, 6)) if (tilt < 12 or rng.random() < 0.7) else float(u(-3, 3))
    else:
        tilt, roll = float(u(0, 12)), float(u(-2.5, 2.5))
    mount = Mount(height, round(tilt, 3), round(roll, 3))
    # ---- the negatives
    negative = NEGATIVES[int(rng.integers(len(NEGATIVES)))] if family == "negative" else None
    row_end, headland, obstacle, obstacle_y = 22.0, 2.5, None, 2.0
    side_path = None
    if family == "side_path":
        y0 = float(u(1.8, 3.5))
        side_path = (int(rng.choice([0, 0, 1, -1])), round(y0, 2), round(y0 + float(u(0.9, 1.6)), 2))
        gaps = [g for g in gaps if not (g[1] < side_path[2] + 0.5 and g[2] > side_path[1] - 0.5)]
    frame_mode = "drive" if rng.random() < 0.5 else "independent"
    poses = _pose_fn(rng, frame_mode, hw, mount)
    if negative == "row_end":
        row_end, headland = 8.0, float(u(1.3, 2.2))
        poses = _fixed(0.0, row_end - 0.3, 0.0, mount)
    elif negative == "obstacle":
        obstacle = ("cart", "person", "box")[int(rng.integers(3))]
        obstacle_y = round(float(u(1.0, 1.6)), 3)
        poses = _fixed(0.0, 0.0, 0.0, mount)
    elif negative == "open_floor":
        # the rows end behind the sensor: open floor (the headland) up to the end wall far ahead
        row_end, headland = 2.0, float(u(7.0, 10.0))
        poses = _fixed(float(u(-0.3, 0.3)), row_end + 0.4, float(u(-20, 20)), mount)
    elif negative == "facing_row":
        if rng.random() < 0.5:      # in the headland, facing the head of a row
            row_end, headland = 8.0, 4.0
            poses = _fixed(hw + 0.37, 9.6, 180.0, mount)
        else:                       # turned to face the row beside it
            poses = _fixed(0.0, 2.0, float(rng.choice([90.0, -90.0])), mount)
    scene = SceneParams(
        corridor_width=width, row_end=row_end, headland=round(headland, 3), plant_left=plant,
        plant_right=plant if rng.random() < 0.8 else kind[int(rng.integers(len(kind)))],
        height_left=heights, height_right=heights, overhang=overhang, floor=floor, cover=beside,
        base=base, base_colour="white" if rng.random() < 0.6 else "black", rails=bool(rails), gaps=tuple(gaps),
        big_leaves=big_leaves, weeds=weeds, debris=debris, side_path=side_path,
        bench_side=int(rng.choice([1, -1])) if rows == "bench" else 0,
        light="sun" if light in ("low_sun", "noon") else (light if light in ("overcast", "lamps") else "diffuse"),
        lamp_rgb=tuple(round(float(x), 4) for x in lamp_rgb) if lamp else SceneParams.lamp_rgb,
        sun_elev_deg=round(elev, 2), sun_azim_deg=round(azim, 2), warmth=round(warm, 3), obstacle=obstacle,
        obstacle_y=obstacle_y, wet_patches=wet, row_setback=setback, floor_tint=tint, moss=moss, trays=trays)
    if scene.bench_side:
        s = scene.bench_side
        hr_b = (round(heights[0] * 0.6, 3), round(heights[1] * 0.6, 3))
        scene = dataclasses.replace(scene, **({"height_left": hr_b} if s == 1 else {"height_right": hr_b}))
    layout = "tum" if rng.random() < 0.5 else "fakenect"
    name = f"rand{int(seed)}_{int(index):03d}_{family}"
    d.update(floor=floor, floor_tint=list(tint), beside=beside, rows=rows, plant=plant, base=base,
             row_setback=setback, corridor_width=width, gaps=len(gaps), overhang=overhang, light=light,
             clutter=clutter, mount=dataclasses.asdict(mount), negative=negative, frames=frame_mode,
             layout=layout)
    if lamp:
        d["lamps"] = lamp
    if fogged:
        d["fog"] = True
    desc = (f"random #{index} of seed {seed}: {family}; {floor} path, {beside} beside, {rows} ({plant}), "
            f"{width:.2f} m, {light if not lamp else lamp + ' lamps'}, mount {height:.2f} m / {tilt:.1f} deg / {roll:.1f} deg"
            + (", fogged lens" if fogged else "") + (f", negative: {negative}" if negative else ""))
    sc = Scenario(name, family, desc, scene, mount=mount, poses=poses, depth=depth, colour=colour,
                  positive=negative is None, frames=FRAMES, suite_frames=FRAMES, suite_layout=layout,
                  exposure_jitter=0.02 if frame_mode == "drive" else 0.08,
                  timestamp_base=_TS_EPOCH + 1000.0 * int(index), continuous=frame_mode == "drive")
    return sc, d


def _jittered(mount: Mount, rng: np.random.Generator) -> Mount:
    """Per-frame mount jitter (vibration, a bumped sensor): height N(0, 4 mm), tilt and roll N(0, 0.25 deg)."""
    return Mount(mount.height_m + float(rng.normal(0, 0.004)), mount.tilt_down_deg + float(rng.normal(0, 0.25)),
                 mount.roll_deg + float(rng.normal(0, 0.25)))


def _both_edges_in_view(pose: Pose, hw: float, min_px: float = 80.0) -> bool:
    """Both corridor base lines cross at least ``min_px`` image rows of the (TUM) colour camera
    between 0.6 and 6 m ahead: a pose from which the corridor can be followed."""
    intr = TUM_DEFAULT_INTRINSICS
    ys = pose.y + np.linspace(0.3, 6.0, 60)
    for u, v, z in project_corridor_lines(pose, hw, intr, ys).values():
        ok = (z > 0.6) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
        if ok.sum() < 2 or float(v[ok].max() - v[ok].min()) < min_px:
            return False
    return True


def _pose_fn(rng: np.random.Generator, mode: str, hw: float, mount: Mount):
    """Poses: heading U(-25, 25) deg, offset U(-35, 35) cm (kept 10 cm inside the corridor); a draw
    from which either edge is out of view is drawn again (up to 30 times, then shrunk)."""
    seed = int(rng.integers(2 ** 31))
    lim = max(0.0, min(0.35, hw - 0.1))

    def draw(r: np.random.Generator, y: float, m: Mount, shrink: float) -> Pose:
        return Pose.from_truth(math.radians(float(r.uniform(-25, 25))) * shrink,
                               float(r.uniform(-lim, lim)) * shrink, y, m)

    def fn(n: int, _mount: Mount, _rng: np.random.Generator) -> list:
        r = np.random.default_rng(seed)
        out = []
        if mode == "drive":
            # a short continuous drive at 0.4 m/s, 30 fps, the yaw turning slowly
            p0 = _visible(lambda s: draw(r, 0.5, mount, s), hw)
            rate = math.radians(float(r.uniform(-8, 8)))          # rad/s
            x, y, yaw = p0.x, p0.y, p0.yaw_rad
            for _ in range(n):
                out.append(Pose(x, y, yaw, _jittered(mount, r)))
                x += 0.4 * math.sin(yaw) / 30.0
                y += 0.4 * math.cos(yaw) / 30.0
                yaw += rate / 30.0
            return out
        for i in range(n):
            y = 0.3 * i + float(r.uniform(-0.1, 0.1))
            m = _jittered(mount, r)
            out.append(_visible(lambda s: draw(r, y, m, s), hw))
        return out
    return fn


def _visible(draw, hw: float) -> Pose:
    shrink = 1.0
    for k in range(40):
        p = draw(shrink)
        if _both_edges_in_view(p, hw):
            return p
        if k >= 30:
            shrink *= 0.8
    return p


def _fixed(x: float, y: float, yaw_deg: float, mount: Mount):
    """``scenarios.fixed_path`` (a few cm and degrees of jitter around one pose) with the mount
    jittered per frame."""
    base = fixed_path(x, y, yaw_deg)

    def fn(n: int, _mount: Mount, rng: np.random.Generator) -> list:
        return [dataclasses.replace(p, mount=_jittered(mount, rng)) for p in base(n, mount, rng)]
    return fn
