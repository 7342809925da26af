"""The scenario registry: families of greenhouse scenes with their camera paths.

A :class:`Scenario` fixes the scene parameters, the mount (one per recording:
it goes into calibration.yaml), the sensor models and how the sensor moves from
frame to frame.  ``kinect-nav synth --list`` prints them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from kinect_nav.geometry import Mount
from kinect_nav.synth.scene import SceneParams
from kinect_nav.synth.sensor import ColourModel, DepthModel
from kinect_nav.synth.truth import Pose

PoseFn = Callable[[int, Mount, np.random.Generator], list]


@dataclass(frozen=True)
class Scenario:
    name: str
    family: str
    description: str
    scene: SceneParams = SceneParams()
    mount: Mount = Mount()
    poses: PoseFn = None  # type: ignore[assignment]
    depth: DepthModel = DepthModel()
    colour: ColourModel = ColourModel()
    positive: bool = True
    frames: int = 20              # default number of frames (CLI without --frames)
    suite_frames: int = 10        # frames in the default suite
    suite_layout: str = "tum"     # layout in the default suite
    exposure_jitter: float = 0.08
    wb_jitter: float = 0.03
    start_y: float = 0.0          # where the sensor starts along the corridor
    timestamp_base: Optional[float] = None   # first timestamp (default: from the index in --list)
    continuous: bool = False      # a continuous drive: auto-exposure adapts with a lag, like the camera

    def parameters(self) -> dict:
        """JSON-able description of everything that defines the scenario (scenario.json)."""
        return {
            "scene": _jsonable(dataclasses.asdict(self.scene)),
            "mount": dataclasses.asdict(self.mount),
            "depth_model": dataclasses.asdict(self.depth),
            "colour_model": _jsonable(dataclasses.asdict(self.colour)),
            "positive": self.positive,
            "exposure_jitter": self.exposure_jitter,
            "wb_jitter": self.wb_jitter,
            "start_y": self.start_y,
        }


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


# --------------------------------------------------------------------------- camera paths


def jitter_path(offset_sd=0.05, heading_sd_deg=3.0, step=0.35, start=0.0) -> PoseFn:
    """Independent frames along the corridor: the sensor a little off the centre line."""
    def fn(n: int, mount: Mount, rng: np.random.Generator) -> list:
        out = []
        for i in range(n):
            off = float(np.clip(rng.normal(0, offset_sd), -0.3, 0.3))
            hd = math.radians(float(np.clip(rng.normal(0, heading_sd_deg), -20, 20)))
            y = start + (i * step) % 12.0 + float(rng.uniform(-0.1, 0.1))   # wraps after 12 m
            out.append(Pose.from_truth(hd, off, y, mount))
        return out
    return fn


def sweep_path(kind: str, start=0.0) -> PoseFn:
    """offset: -0.25..0.25 m at heading 0; heading: -15..15 deg at offset 0; grid: both at random."""
    def fn(n: int, mount: Mount, rng: np.random.Generator) -> list:
        out = []
        t = np.linspace(0.0, 1.0, n) if n > 1 else np.array([0.5])
        for i in range(n):
            y = start + (0.2 * i) % 12.0
            if kind == "offset":
                off, hd = -0.25 + 0.5 * t[i], 0.0
            elif kind == "heading":
                off, hd = 0.0, math.radians(-15 + 30 * t[i])
            else:
                off, hd = float(rng.uniform(-0.25, 0.25)), math.radians(float(rng.uniform(-15, 15)))
            out.append(Pose.from_truth(hd, off, y, mount))
        return out
    return fn


def drive_path(speed=0.4, start=0.0) -> PoseFn:
    """A continuous drive at 30 fps with slow weaving: the yaw oscillates smoothly (two slow
    sinusoids, up to ~9 deg, plus a weak pull back toward the centre line as a steering
    controller would give) and the position follows from it kinematically
    (dx/dt = v sin(yaw), dy/dt = v cos(yaw), X to the left), so heading and offset change
    smoothly and consistently frame to frame."""
    def fn(n: int, mount: Mount, rng: np.random.Generator) -> list:
        ph1, ph2 = rng.uniform(0, 2 * np.pi, 2)
        f1, f2 = rng.uniform(0.10, 0.16), rng.uniform(0.03, 0.05)      # Hz
        a1, a2 = math.radians(7.0), math.radians(2.5)
        x0 = float(rng.uniform(-0.05, 0.05))
        dt = 1.0 / 30.0
        out = []
        x, y = x0, start
        for i in range(n):
            t = i * dt
            yaw = a1 * math.sin(2 * np.pi * f1 * t + ph1) + a2 * math.sin(2 * np.pi * f2 * t + ph2) - 0.8 * x
            out.append(Pose(x, y, yaw, mount))
            # the sensor's forward axis in the greenhouse frame is (sin yaw, cos yaw)
            x += speed * math.sin(yaw) * dt
            y += speed * math.cos(yaw) * dt
        return out
    return fn


def fixed_path(x: float, y: float, yaw_deg: float, jitter=0.03) -> PoseFn:
    def fn(n: int, mount: Mount, rng: np.random.Generator) -> list:
        return [Pose(x + float(rng.uniform(-jitter, jitter)), y + float(rng.uniform(-jitter, jitter)),
                     math.radians(yaw_deg + float(rng.uniform(-3, 3))), mount) for _ in range(n)]
    return fn


# --------------------------------------------------------------------------- the registry

_P = SceneParams()
_PAPER_DEPTH = DepthModel()
_SUN = dataclasses.replace(_P, light="sun", sun_elev_deg=58.0, sun_azim_deg=25.0, warmth=0.05)

SCENARIOS: list[Scenario] = [
    Scenario("paper_concrete", "paper",
             "the paper's conditions: 0.5 m level mount, late-afternoon diffuse light, tomatoes, concrete path",
             _P, poses=jitter_path(), suite_layout="fakenect"),
    Scenario("paper_soil", "paper",
             "the paper's conditions on a soil path between cucumber rows on raised soil beds",
             dataclasses.replace(_P, floor="soil", cover="soil", plant_left="cucumber", plant_right="cucumber",
                                 base="ridge", overhang=0.08, corridor_width=1.0), poses=jitter_path()),
    Scenario("sweep_offset", "sweep", "offset swept -0.25..0.25 m at heading 0 (0.5 m, level)",
             _P, poses=sweep_path("offset"), suite_frames=11),
    Scenario("sweep_heading", "sweep", "heading swept -15..15 deg at offset 0 (0.5 m, level)",
             dataclasses.replace(_P, plant_left="pepper", plant_right="pepper", height_left=(0.8, 1.3),
                                 height_right=(0.8, 1.3)),
             poses=sweep_path("heading"), suite_frames=11, suite_layout="fakenect"),
    Scenario("sweep_grid", "sweep", "random offsets -0.25..0.25 m and headings -15..15 deg",
             dataclasses.replace(_P, floor="gravel"), poses=sweep_path("grid")),
    Scenario("tilt_down_10", "tilt_roll", "sensor tilted down 10 deg at 0.6 m",
             _P, mount=Mount(0.6, 10.0, 0.0), poses=jitter_path()),
    Scenario("tilt_down_20", "tilt_roll", "sensor tilted down 20 deg at 0.8 m, young plants 0.3-0.6 m",
             dataclasses.replace(_P, plant_left="young", plant_right="young", height_left=(0.3, 0.6),
                                 height_right=(0.3, 0.6), base="pots", base_colour="black"),
             mount=Mount(0.8, 20.0, 0.0), poses=jitter_path(), suite_layout="fakenect"),
    Scenario("roll_left", "tilt_roll", "left side raised 8 deg, tilt 5 deg, at 0.4 m",
             _P, mount=Mount(0.4, 5.0, 8.0), poses=jitter_path()),
    Scenario("roll_right", "tilt_roll", "right side raised 8 deg (roll -8), tilt 12 deg, at 0.7 m",
             dataclasses.replace(_P, floor="soil", cover="black"), mount=Mount(0.7, 12.0, -8.0),
             poses=jitter_path()),
    Scenario("distractors_weeds", "distractors",
             "floor-height weeds and low plants of other colours, dead leaves and a garden hose in the corridor",
             dataclasses.replace(_P, weeds=28, debris=8), poses=jitter_path()),
    Scenario("colour_side_path", "corridor_colour_elsewhere",
             "a side path of the same concrete leaves through a gap in the left row; headland floor at the end",
             dataclasses.replace(_P, side_path=(1, 2.2, 3.6), row_end=9.0, headland=3.0),
             poses=jitter_path(step=0.1), suite_layout="fakenect"),
    Scenario("colour_benches", "corridor_colour_elsewhere",
             "the right row stands on a bench: corridor-coloured floor visible beneath it",
             dataclasses.replace(_P, bench_side=-1, height_right=(0.5, 0.8)), poses=jitter_path()),
    Scenario("pipe_rails", "pipe_rails",
             "heating pipe-rails (two steel tubes 0.1 m above the floor) along both rows, 0.5 m level",
             dataclasses.replace(_P, rails=True, corridor_width=1.05), poses=jitter_path(),
             suite_layout="fakenect"),
    Scenario("sunlight_shadows", "sunlight",
             "hard sun: shadows of the rows and the roof structure across the floor, overexposure",
             _SUN, poses=jitter_path(), depth=dataclasses.replace(_PAPER_DEPTH, sun_washout=1.0),
             colour=ColourModel(exposure=1.5, target_grey=0.24)),
    Scenario("sunlight_low", "sunlight",
             "low sun along a young crop: long ragged row shadows, strong washout of the depth in sunlit patches",
             dataclasses.replace(_SUN, sun_elev_deg=24.0, sun_azim_deg=-12.0, warmth=0.2, plant_left="young",
                                 plant_right="young", height_left=(0.5, 0.8), height_right=(0.5, 0.8)),
             poses=jitter_path(), depth=dataclasses.replace(_PAPER_DEPTH, sun_washout=1.6),
             colour=ColourModel(exposure=1.8, target_grey=0.22), suite_layout="fakenect"),
    Scenario("broken_gaps", "broken_edges", "gaps in both rows (missing plants and grow-bags)",
             dataclasses.replace(_P, gaps=((1, 1.2, 2.1), (-1, 2.6, 3.3), (1, 4.5, 5.2), (-1, 6.0, 7.5))),
             poses=jitter_path(step=0.15)),
    Scenario("broken_overhang", "broken_edges", "big leaves overhanging the corridor edges, plants leaning in",
             dataclasses.replace(_P, plant_left="cucumber", overhang=0.16, big_leaves=40),
             poses=jitter_path(), suite_layout="fakenect"),
    Scenario("depth_loss_heavy", "depth_loss", "heavy depth loss: blotches, short range, more noise",
             _P, poses=jitter_path(),
             depth=DepthModel(sigma_raw=0.5, max_range_m=3.9, blob_drop=0.35, random_drop=0.03,
                              edge_drop=0.8)),
    Scenario("depth_loss_black", "depth_loss",
             "black grow-bags and ground cover, wet patches on the floor: dropouts on dark/specular surfaces",
             dataclasses.replace(_P, base_colour="black", cover="black", wet_patches=4),
             poses=jitter_path(), depth=DepthModel(dark_drop=0.9, specular_drop=0.9, max_range_m=4.6),
             suite_layout="fakenect"),
    Scenario("drive", "drive",
             "a continuous 0.4 m/s drive at 30 fps, weaving slowly: heading and offset change smoothly",
             dataclasses.replace(_P, row_end=30.0), poses=drive_path(), frames=150, suite_frames=100,
             exposure_jitter=0.02, wb_jitter=0.005, continuous=True),
    Scenario("neg_end_wall", "negative", "end of the row: the end wall with its door 1.5-2 m ahead",
             dataclasses.replace(_P, row_end=8.0, headland=1.6), poses=fixed_path(0.0, 7.7, 0.0),
             positive=False, suite_frames=6),
    Scenario("neg_cart", "negative", "a harvesting cart standing in the corridor 1.2 m ahead",
             dataclasses.replace(_P, obstacle="cart", obstacle_y=1.2), poses=fixed_path(0.0, 0.0, 0.0),
             positive=False, suite_frames=6, suite_layout="fakenect"),
    Scenario("neg_person", "negative", "a person-sized obstacle standing in the corridor 1.0 m ahead",
             dataclasses.replace(_P, obstacle="person", obstacle_y=1.0), poses=fixed_path(0.0, 0.0, 0.0),
             positive=False, suite_frames=6),
    Scenario("neg_facing_row", "negative", "in the headland, facing the head of a plant row 1.5 m away",
             dataclasses.replace(_P, row_end=8.0, headland=4.0), poses=fixed_path(0.82, 9.6, 180.0),
             positive=False, suite_frames=6),
]

# --------------------------------------------------------------------------- conditions of real greenhouses
# (issue 10): ground foil at path height, strong tilt with roll, hard sun, low green on the path,
# a cross aisle of the corridor's own material, and more path materials.

#: tomatoes standing on white ground foil that lies at path height on both sides of the path;
#: the stems stand back from the foil's edge (the edge is a change of material only)
_FOIL = dataclasses.replace(_P, cover="foil_white", base="none", row_setback=0.32, corridor_width=0.8,
                            overhang=0.04)
_WIDE = dict(offset_sd=0.08, heading_sd_deg=5.0)
_NOON_DEPTH = dataclasses.replace(_PAPER_DEPTH, sun_washout=2.6, washout_cells=(7, 5))

SCENARIOS += [
    Scenario("foil_white_concrete", "foil",
             "concrete path with white ground foil at path height on both sides, tomato stems 0.3 m back on it",
             _FOIL, poses=jitter_path(**_WIDE), suite_layout="fakenect"),
    Scenario("foil_black_paving", "foil",
             "paving path between black ground foil at path height, black pots standing 0.2 m back on it",
             dataclasses.replace(_FOIL, floor="paving", cover="foil_black", base="pots", base_colour="black",
                                 row_setback=0.2, plant_left="pepper", plant_right="pepper",
                                 height_left=(0.8, 1.3), height_right=(0.8, 1.3), corridor_width=0.9),
             poses=jitter_path(**_WIDE)),
    Scenario("foil_white_gravel", "foil",
             "gravel path between white foil, white grow-bags 0.25 m back on the foil, cucumbers",
             dataclasses.replace(_FOIL, floor="gravel", base="bags", row_setback=0.25, plant_left="cucumber",
                                 plant_right="cucumber", corridor_width=1.0, overhang=0.06),
             poses=jitter_path(**_WIDE), suite_layout="fakenect"),
    Scenario("foil_drive", "foil",
             "a continuous 0.4 m/s drive (30 fps) along a concrete path between white foil with tomato stems on it",
             dataclasses.replace(_FOIL, row_end=30.0), poses=drive_path(), frames=60, suite_frames=30,
             exposure_jitter=0.02, wb_jitter=0.005, continuous=True),
    Scenario("tilt14_roll_foil", "tilt_roll",
             "14 deg down and -3 deg roll at 0.75 m over a concrete path between white foil with tomato stems",
             _FOIL, mount=Mount(0.75, 14.0, -3.0), poses=jitter_path(**_WIDE)),
    Scenario("roll4_left", "tilt_roll", "roll +4 deg at a small tilt (3 deg), 0.5 m, paving path",
             dataclasses.replace(_P, floor="paving"), mount=Mount(0.5, 3.0, 4.0), poses=jitter_path(**_WIDE),
             suite_layout="fakenect"),
    Scenario("roll4_right", "tilt_roll", "roll -4 deg at a small tilt (2 deg), 0.45 m, white foil beside concrete",
             _FOIL, mount=Mount(0.45, 2.0, -4.0), poses=jitter_path(**_WIDE)),
    Scenario("sun_saturated_along", "hard_sun",
             "hard sun along the corridor: the path clips to white, the rows' shadows run along its edges",
             dataclasses.replace(_SUN, sun_elev_deg=38.0, sun_azim_deg=8.0), poses=jitter_path(**_WIDE),
             depth=dataclasses.replace(_PAPER_DEPTH, sun_washout=1.2),
             colour=ColourModel(exposure=2.4, target_grey=0.26), suite_layout="fakenect"),
    Scenario("sun_across", "hard_sun",
             "low hard sun from the left: the left row's shadow falls across the corridor, roof bars too",
             dataclasses.replace(_SUN, sun_elev_deg=30.0, sun_azim_deg=75.0, floor="paving"),
             poses=jitter_path(**_WIDE), depth=dataclasses.replace(_PAPER_DEPTH, sun_washout=1.2),
             colour=ColourModel(exposure=1.8, target_grey=0.24)),
    Scenario("sun_noon_depth_loss", "hard_sun",
             "noon sun on a bright path between white foil: saturated colour, large holes in the depth",
             dataclasses.replace(_FOIL, light="sun", sun_elev_deg=72.0, sun_azim_deg=20.0, warmth=0.03),
             poses=jitter_path(**_WIDE), depth=_NOON_DEPTH, colour=ColourModel(exposure=2.2, target_grey=0.26),
             suite_layout="fakenect"),
    Scenario("low_green_trays", "low_green",
             "trays of seedlings (5 cm high) standing in the corridor, most along a row's edge",
             dataclasses.replace(_P, trays=5), poses=jitter_path(**_WIDE)),
    Scenario("low_green_moss", "low_green",
             "moss and algae patches on a paving path, small weeds in the joints",
             dataclasses.replace(_P, floor="paving", moss=7, weeds=12), poses=jitter_path(**_WIDE),
             suite_layout="fakenect"),
    Scenario("low_green_weeds_foil", "low_green",
             "weeds and a seedling tray on a concrete path between white foil",
             dataclasses.replace(_FOIL, weeds=30, trays=1, moss=3), poses=jitter_path(**_WIDE)),
    Scenario("cross_aisle", "side_path",
             "a cross aisle of the corridor's own concrete: the floor continues left and right through a gap "
             "in both rows, 2-3.5 m ahead",
             dataclasses.replace(_P, side_path=(0, 2.6, 3.8)), poses=jitter_path(step=0.05),
             suite_layout="fakenect"),
    Scenario("cross_aisle_paving", "side_path",
             "a paving cross aisle through both rows, 10 deg tilt at 0.6 m, white foil beside the path",
             dataclasses.replace(_FOIL, floor="paving", side_path=(0, 2.4, 3.5)), mount=Mount(0.6, 10.0, 0.0),
             poses=jitter_path(step=0.05)),
    Scenario("path_paving", "materials", "a paving path (joints) with white grow-bags on soil",
             dataclasses.replace(_P, floor="paving", cover="soil"), poses=jitter_path(**_WIDE)),
    Scenario("path_brick", "materials", "a brick path between white grow-bags on black mats",
             dataclasses.replace(_P, floor="brick", cover="black"), poses=jitter_path(**_WIDE),
             suite_layout="fakenect"),
    Scenario("path_asphalt_soil", "materials",
             "an asphalt path with soil beside it at path height, peppers standing 0.2 m back in the soil",
             dataclasses.replace(_P, floor="asphalt", cover="soil", base="none", row_setback=0.2,
                                 plant_left="pepper", plant_right="pepper", height_left=(0.8, 1.3),
                                 height_right=(0.8, 1.3)), poses=jitter_path(**_WIDE)),
    Scenario("path_gravel_mats", "materials", "a gravel path between black mats at path height, tomatoes on the mats",
             dataclasses.replace(_P, floor="gravel", cover="black", base="none", row_setback=0.25),
             poses=jitter_path(**_WIDE), suite_layout="fakenect"),
    Scenario("path_soil_slabs", "materials", "a soil path between substrate slabs on the soil, cucumbers",
             dataclasses.replace(_P, floor="soil", cover="same", base="slab", plant_left="cucumber",
                                 plant_right="cucumber", corridor_width=1.1), poses=jitter_path(**_WIDE)),
]

FAMILIES = ["paper", "sweep", "tilt_roll", "distractors", "corridor_colour_elsewhere", "pipe_rails", "sunlight",
            "broken_edges", "depth_loss", "drive", "negative", "foil", "hard_sun", "low_green", "side_path",
            "materials"]


def scenario_names() -> list[str]:
    return [s.name for s in SCENARIOS]


def get_scenario(name: str) -> Scenario:
    for s in SCENARIOS:
        if s.name == name:
            return s
    import difflib

    from kinect_nav.errors import UsageError

    close = difflib.get_close_matches(name, scenario_names(), n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    raise UsageError(f"unknown scenario '{name}'{hint}; `kinect-nav synth --list` lists them")


def scenario_index(name: str) -> int:
    return scenario_names().index(name)


def suite() -> list[Scenario]:
    """The default suite: every scenario (all families, both layouts)."""
    return list(SCENARIOS)
