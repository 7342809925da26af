"""The measures of one simulated run, and its top-down picture.

From the clock's samples (one per frame step: simulated time, the camera's
position and the robot's heading, the forward speed of the command in effect)
:func:`measure` computes

* cross-track error |x| (the camera, on the robot's centre line, to the corridor's
  centre line): mean, p95 and max over the row, and after the first
  ``STEADY_AFTER_M`` (2 m) of the row;
* heading error |yaw| to the corridor direction: mean, p95, max (same two spans);
* distance made good along the corridor;
* stops: the intervals with the robot halted (after the first command), their
  number, lengths and the longest; ``stuck_s``: the longest stop that is not the
  expected one at a row end;
* collisions: steps where the robot's footprint (:class:`Footprint`) touches a row
  (a corner at or beyond the rows' inner face, |X| >= corridor width / 2, within
  the rows' extent) or the end wall;
* at a row end: whether the run ended standing still under a STOP (not the
  failsafe) before the wall, and the clearance from the footprint's front to the wall.

:func:`draw` makes the top-down PNG (OpenCV): the corridor, the rows, the
trajectory coloured by speed, the footprint every metre, stops and contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Optional

import cv2
import numpy as np

from kinect_nav.sim.world import SimWorld


class RunEnd(str, Enum):
    """Why a run is over (the report's ``end``; set by the lock-step clock)."""

    GOAL = "goal reached"
    STOOD_STILL = "stood still"
    WALL = "end wall hit"
    TIME_LIMIT = "time limit"

STEADY_AFTER_M = 2.0
STUCK_LIMIT_S = 2.0
#: a row end's final stop is the expected one only with the footprint's front this close to the rows'
#: end or past it (the wall is then within the detector's obstacle look-ahead, 2.5 m by default); a
#: robot that stands still farther back is stuck, not stopped for the wall
ROW_END_WINDOW_M = 2.5


@dataclass(frozen=True)
class Footprint:
    """The robot's outline on the floor: a rectangle, the camera ``camera_ahead_m`` ahead of its front edge."""

    length_m: float = 0.7
    width_m: float = 0.5
    camera_ahead_m: float = 0.0

    @staticmethod
    def from_config(sim_cfg) -> "Footprint":
        return Footprint(sim_cfg.footprint_length_m, sim_cfg.footprint_width_m, sim_cfg.camera_ahead_m)

    def corners(self, x, y, yaw) -> np.ndarray:
        """(..., 4, 2) world corners (front-left, front-right, rear-right, rear-left) for camera poses."""
        x, y, yaw = (np.asarray(a, np.float64) for a in (x, y, yaw))
        f = np.stack([np.sin(yaw), np.cos(yaw)], -1)          # forward
        lft = np.stack([np.cos(yaw), -np.sin(yaw)], -1)       # left
        cam = np.stack([x, y], -1)
        front = cam - self.camera_ahead_m * f
        rear = front - self.length_m * f
        h = self.width_m / 2.0
        return np.stack([front + h * lft, front - h * lft, rear - h * lft, rear + h * lft], -2)

    def front_y(self, x: float, y: float, yaw: float) -> float:
        return float(self.corners(x, y, yaw)[..., :2, 1].max())


#: a start pose leaves at least this between the footprint and either row (m)
START_CLEARANCE_M = 0.05


def clear_start_pose(offset: float, yaw_deg: float, half_width: float, footprint: Footprint,
                     clearance: float = START_CLEARANCE_M) -> tuple[float, float]:
    """(offset, yaw_deg) of a start pose whose footprint stands ``clearance`` clear of both rows.

    The offset is moved towards the centre first (1 mm at a time); where even the centre is not
    clear at ``yaw_deg``, the turn is taken back towards straight (0.1 deg at a time); (0, 0) where
    not even that is clear.  A robot is not started touching a row: a 0.73 m corridor with a
    0.5 m footprint leaves 11.5 cm a side, and 8 cm off-centre turned 5 deg the footprint's corner
    stands 1 cm from the row; in a 0.6 m corridor a 0.7 m footprint turned 5 deg touches a row
    from the centre."""
    def clear(o: float, yaw: float) -> bool:
        c = footprint.corners(o, 0.0, math.radians(yaw))
        return float(np.abs(c[..., 0]).max()) <= half_width - clearance

    sign = 1.0 if offset >= 0 else -1.0
    o = abs(offset)
    while o > 0.0 and not clear(sign * o, yaw_deg):
        o = max(0.0, round(o - 0.001, 3))
    if o > 0.0 or clear(0.0, yaw_deg):
        return sign * o, yaw_deg
    ysign = 1.0 if yaw_deg >= 0 else -1.0
    y = abs(yaw_deg)
    while y > 0.0 and not clear(0.0, ysign * y):
        y = max(0.0, round(y - 0.1, 1))
    return 0.0, ysign * y


def _stats(v: np.ndarray, scale: float) -> dict:
    if v.size == 0:
        return {"mean": None, "p95": None, "max": None}
    return {"mean": round(float(v.mean()) * scale, 3), "p95": round(float(np.percentile(v, 95)) * scale, 3),
            "max": round(float(v.max()) * scale, 3)}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of the True runs of ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist()))


def contacts(world: SimWorld, footprint: Footprint, x, y, yaw) -> tuple[np.ndarray, np.ndarray]:
    """Per pose: (touches a row, touches the end wall)."""
    c = footprint.corners(x, y, yaw)
    cx, cy = c[..., 0], c[..., 1]
    in_rows = (cy >= world.scene.row_start) & (cy <= world.scene.row_end)
    row = ((np.abs(cx) >= world.half_width) & in_rows).any(-1)
    wall = (cy >= world.end_wall_y).any(-1)
    return row, wall


def measure(samples: list[dict], world: SimWorld, footprint: Footprint, dt: float, end: Optional[str]) -> dict:
    """The report of one run (see the module docstring); lengths in cm, angles in degrees."""
    if not samples:
        return {"end": None if end is None else RunEnd(end).value, "frames": 0}
    x = np.array([s["x"] for s in samples])
    y = np.array([s["y"] for s in samples])
    yaw = np.array([s["yaw_rad"] for s in samples])
    v = np.array([s["v"] for s in samples])
    in_row = y <= world.scene.row_end
    steady = in_row & (y - world.start_y >= STEADY_AFTER_M)
    xte, hd = np.abs(x), np.abs(yaw)
    halted = v <= 0.0
    halted[0] = False                    # before the first command
    stops = [(a, b) for a, b in _runs(halted)]
    lengths = [round((b - a) * dt, 3) for a, b in stops]
    final_stop = stops[-1] if stops and stops[-1][1] == len(samples) else None
    front = footprint.front_y(x[-1], y[-1], yaw[-1])
    final_command = samples[-1].get("command", "")
    ended_still = final_stop is not None and end == RunEnd.STOOD_STILL
    reached_end = bool(world.row_end and front >= world.scene.row_end - ROW_END_WINDOW_M)
    expected = [final_stop] if (reached_end and ended_still) else []
    unexpected = [(b - a) * dt for a, b in stops if (a, b) not in expected]
    row_hit, wall_hit = contacts(world, footprint, x, y, yaw)
    out = {
        "end": None if end is None else RunEnd(end).value,
        "frames": len(samples),
        "sim_time_s": round(float(samples[-1]["t"]), 3),
        "distance_made_good_m": round(float(y[-1] - world.start_y), 3),
        "cross_track_cm": _stats(xte[in_row], 100.0),
        "cross_track_steady_cm": _stats(xte[steady], 100.0),
        "heading_deg": _stats(hd[in_row], 180.0 / math.pi),
        "heading_steady_deg": _stats(hd[steady], 180.0 / math.pi),
        "stops": len(stops),
        "stop_lengths_s": lengths,
        "longest_stop_s": max(lengths) if lengths else 0.0,
        "stuck_s": round(max(unexpected), 3) if unexpected else 0.0,
        "stuck": bool(unexpected and max(unexpected) > STUCK_LIMIT_S),
        "collision_steps": int(row_hit.sum() + wall_hit.sum()),
        "collisions": len(_runs(row_hit)) + len(_runs(wall_hit)),
        "wall_hit": bool(wall_hit.any()),
    }
    if world.row_end:
        out["final_command"] = final_command
        out["reached_row_end"] = reached_end
        out["stopped_before_wall"] = bool(reached_end and ended_still and final_command.startswith("stop")
                                          and not wall_hit.any())
        out["wall_clearance_m"] = round(world.end_wall_y - front, 3)
    return out


def draw(samples: list[dict], world: SimWorld, footprint: Footprint, path: str, title: str = "",
         px_along: float = 120.0, px_across: float = 360.0) -> None:
    """Top-down PNG: along the corridor left to right (``px_along`` px/m), across it bottom (right
    row) to top (left row) at ``px_across`` px/m (the lateral scale is exaggerated)."""
    x = np.array([s["x"] for s in samples])
    y = np.array([s["y"] for s in samples])
    yaw = np.array([s["yaw_rad"] for s in samples])
    v = np.array([s["v"] for s in samples])
    hw = world.half_width
    y_lo = world.start_y - footprint.length_m - 0.3
    y_hi = max(float(y.max()) + 0.5, world.end_wall_y + 0.3 if world.row_end else float(y.max()) + 0.5)
    margin_x = 0.35
    W = int((y_hi - y_lo) * px_along) + 1
    H = int((2 * (hw + margin_x)) * px_across) + 60
    img = np.full((H, W, 3), 245, np.uint8)

    def to_px(wx, wy):
        u = (np.asarray(wy) - y_lo) * px_along
        r = 40 + (hw + margin_x - np.asarray(wx)) * px_across
        return np.stack([u, r], -1)

    def pts(a):
        return np.round(a).astype(np.int32)

    row_end = world.scene.row_end
    for side in (1, -1):   # the rows (green), beyond the inner faces
        a = to_px(side * hw, max(world.scene.row_start, y_lo))
        b = to_px(side * (hw + margin_x), min(row_end, y_hi))
        cv2.rectangle(img, tuple(pts(a)), tuple(pts(b)), (60, 140, 60), -1)
    cv2.line(img, tuple(pts(to_px(0.0, y_lo))), tuple(pts(to_px(0.0, y_hi))), (170, 170, 170), 1)
    if world.row_end:
        wx = pts(to_px(hw + margin_x, world.end_wall_y))[0]
        cv2.rectangle(img, (wx, 40), (min(W - 1, wx + 8), H - 20), (90, 90, 90), -1)
    for m in range(int(math.floor(y_lo)) + 1, int(y_hi) + 1):   # metre ticks
        u = pts(to_px(0.0, m))[0]
        cv2.line(img, (u, H - 20), (u, H - 14), (0, 0, 0), 1)
        cv2.putText(img, f"{m}", (u - 4, H - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    row_hit, wall_hit = contacts(world, footprint, x, y, yaw)
    next_m = math.ceil(world.start_y)
    for i in range(len(samples)):   # footprints every metre, at the end, and where they touch
        if y[i] >= next_m or row_hit[i] or wall_hit[i] or i == len(samples) - 1:
            c = footprint.corners(x[i], y[i], yaw[i])
            col = (0, 0, 220) if (row_hit[i] or wall_hit[i]) else (150, 110, 60)
            cv2.polylines(img, [pts(to_px(c[:, 0], c[:, 1]))], True, col, 1, cv2.LINE_AA)
            if y[i] >= next_m:
                next_m = math.floor(y[i]) + 1
    p = pts(to_px(x, y))
    vmax = max(1e-6, float(v.max()))
    for i in range(1, len(p)):   # the trajectory: blue (slow) to orange (full speed); stops red
        f = float(v[i]) / vmax
        col = (0, 0, 255) if v[i] <= 0 else (int(200 * (1 - f)), int(120 + 40 * f), int(255 * f))
        cv2.line(img, tuple(p[i - 1]), tuple(p[i]), col, 2, cv2.LINE_AA)
        if v[i] <= 0 < v[i - 1]:
            cv2.circle(img, tuple(p[i]), 4, (0, 0, 255), -1)
    label = f"{title}  (along {px_along:g} px/m, across {px_across:g} px/m)"
    cv2.putText(img, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(path, img)
