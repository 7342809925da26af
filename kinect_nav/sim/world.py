"""The simulated row: a synthetic greenhouse scene, the sensor models and the start pose.

A :class:`SimWorld` is the parameter object both sides of the simulation share:
``kinect-nav sim`` builds it (from a named scenario with :func:`world_from_config`,
or from any :class:`~kinect_nav.synth.scene.SceneParams`), writes it as JSON
(:meth:`SimWorld.save`) and the ``sim`` capture backend in the daemon's process
reads it back (:meth:`SimWorld.load`).  Coordinates are the greenhouse frame
of kinect_nav.synth (X left of the centre line, Y along the corridor, metres).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from kinect_nav.errors import ConfigError
from kinect_nav.geometry import Mount
from kinect_nav.synth.scene import SceneParams
from kinect_nav.synth.sensor import ColourModel, DepthModel

#: with continuous rows, the rows go on this far past the goal (the sensor never sees their end)
ROWS_PAST_GOAL_M = 8.0
#: with a row end: the headland between the rows' end and the end wall
ROW_END_HEADLAND_M = 2.5


@dataclass(frozen=True)
class SimWorld:
    """Everything that defines one simulated row (see the module docstring)."""

    name: str                     # the synth scenario it comes from (renderer seeds are keyed by it)
    family: str
    scene: SceneParams
    mount: Mount
    depth: DepthModel
    colour: ColourModel
    seed: int
    start_x: float                # camera position at the start, left of the centre line (m)
    start_y: float
    start_yaw_rad: float          # turned left of the corridor direction
    goal_y: float                 # the run's goal along the corridor
    row_end: bool                 # the rows end before the goal (the robot must stop before the wall)
    exposure_jitter: float = 0.08
    wb_jitter: float = 0.03

    @property
    def half_width(self) -> float:
        return self.scene.corridor_width / 2.0

    @property
    def end_wall_y(self) -> float:
        return self.scene.row_end + self.scene.headland

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict, source: str = "<world>") -> "SimWorld":
        try:
            parts = {"scene": SceneParams, "mount": Mount, "depth": DepthModel, "colour": ColourModel}
            kw = {k: (cls(**_tuples(d[k]))) for k, cls in parts.items()}
            rest = {f.name: d[f.name] for f in dataclasses.fields(SimWorld) if f.name not in parts and f.name in d}
            return SimWorld(**kw, **rest)
        except (KeyError, TypeError) as exc:
            raise ConfigError(source, "capture.sim.world", f"not a simulated world description ({exc})") from exc

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")

    @staticmethod
    def load(path: str | Path) -> "SimWorld":
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise ConfigError(str(p), "capture.sim.world", "no such file (kinect-nav sim writes it)") from exc
        except (OSError, ValueError) as exc:
            raise ConfigError(str(p), "capture.sim.world", f"cannot be read ({exc})") from exc
        return SimWorld.from_dict(data, str(p))


def _tuples(d: dict) -> dict:
    """JSON lists back to the tuples the frozen parameter classes hold."""
    def conv(v):
        return tuple(conv(x) for x in v) if isinstance(v, list) else v
    return {k: conv(v) for k, v in d.items()}


def world_from_scene(name: str, family: str, scene: SceneParams, mount: Mount, depth: DepthModel,
                     colour: ColourModel, seed: int, sim_cfg, exposure_jitter: float = 0.08,
                     wb_jitter: float = 0.03) -> SimWorld:
    """A row of ``scene`` laid out for a run of ``capture.sim`` (``sim_cfg``): start pose, goal,
    and the rows' extent (past the goal, or ending before it with ``row_end``)."""
    start_y = 0.0
    goal = start_y + sim_cfg.row_length_m
    if sim_cfg.row_end:
        # the rows end at the goal, the end wall stands ROW_END_HEADLAND_M past it: a run that does not
        # stop drives into the wall
        scene = dataclasses.replace(scene, row_end=goal, headland=ROW_END_HEADLAND_M)
        goal = scene.row_end + scene.headland
    else:
        scene = dataclasses.replace(scene, row_end=max(scene.row_end, goal + ROWS_PAST_GOAL_M))
    scene = dataclasses.replace(scene, row_start=min(scene.row_start, start_y - 4.0))
    return SimWorld(name=name, family=family, scene=scene, mount=mount, depth=depth, colour=colour, seed=int(seed),
                    start_x=sim_cfg.start_offset_m, start_y=start_y,
                    start_yaw_rad=math.radians(sim_cfg.start_yaw_deg), goal_y=goal, row_end=sim_cfg.row_end,
                    exposure_jitter=exposure_jitter, wb_jitter=wb_jitter)


def world_from_config(sim_cfg) -> SimWorld:
    """The world of ``capture.sim``: its named scenario's scene, mount and sensor models."""
    from kinect_nav.errors import KinectNavError
    from kinect_nav.synth.scenarios import get_scenario

    try:
        sc = get_scenario(sim_cfg.scenario)
    except KinectNavError as exc:
        raise ConfigError("<config>", "capture.sim.scenario", str(exc)) from exc
    if not sc.positive:
        raise ConfigError("<config>", "capture.sim.scenario",
                          f"{sc.name} is a negative scenario (no corridor to drive); use capture.sim.row_end "
                          "for a row that ends")
    return world_from_scene(sc.name, sc.family, sc.scene, sc.mount, sc.depth, sc.colour, sim_cfg.seed, sim_cfg,
                            sc.exposure_jitter, sc.wb_jitter)
