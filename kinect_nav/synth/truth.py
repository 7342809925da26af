"""Sensor pose in the greenhouse, the exact steering truth, and the edge label maps.

Greenhouse frame G (scene.py): X left, Y along the corridor, Z up, floor Z = 0,
corridor centre line X = 0 pointing to +Y.

A :class:`Pose` places the colour camera's optical centre at (x, y, height) and
turns the sensor's forward axis (the optical axis projected on the floor) by
``yaw`` to the left of +Y.  In the paper's frame of recordings.md (origin at
the colour camera, X left, Y forward, Z up, tilt and roll removed):

* the centre line's direction is (-sin yaw, cos yaw), so
  ``heading_rad = -yaw`` (positive when the far end lies to the left);
* the centre line crosses Y = 0 at X = -x / cos(yaw), so
  ``offset_m = -x / cos(yaw)`` (positive when the centre line is to the left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinect_nav.geometry import Extrinsics, Mount
from kinect_nav.synth import scene as S


@dataclass(frozen=True)
class Pose:
    x: float            # lateral position of the colour camera, metres (G: + = left of the centre line)
    y: float            # position along the corridor, metres
    yaw_rad: float      # sensor forward turned left from the corridor direction
    mount: Mount

    @staticmethod
    def from_truth(heading_rad: float, offset_m: float, y: float, mount: Mount) -> "Pose":
        """The pose that has the given steering truth (inverse of :meth:`truth`)."""
        yaw = -heading_rad
        return Pose(x=-offset_m * math.cos(yaw), y=y, yaw_rad=yaw, mount=mount)

    def truth(self) -> tuple[float, float]:
        """(heading_rad, offset_m) of recordings.md."""
        return -self.yaw_rad, -self.x / math.cos(self.yaw_rad)

    def level_to_world(self) -> np.ndarray:
        """3x3: paper-frame vectors (left, forward, up) to the greenhouse frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        left = (c, -s, 0.0)
        fwd = (s, c, 0.0)
        return np.array([[left[0], fwd[0], 0.0], [left[1], fwd[1], 0.0], [0.0, 0.0, 1.0]])

    def colour_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """(origin (3,), camera-to-world rotation 3x3) of the colour camera."""
        M = self.level_to_world() @ self.mount.camera_to_world()
        return np.array([self.x, self.y, self.mount.height_m]), M

    def ir_camera(self, depth_to_color: Extrinsics) -> tuple[np.ndarray, np.ndarray]:
        """The IR (depth) camera: P_rgb = R P_ir + t, so its centre is t in colour coordinates."""
        o, M = self.colour_camera()
        return o + M @ depth_to_color.t, M @ depth_to_color.R


def edge_labels(cls: np.ndarray) -> np.ndarray:
    """Truth edge map (uint8): 1 = left corridor edge, 2 = right corridor edge, 0 elsewhere.

    Per image row, the leftmost pixel that sees the corridor floor is labelled 1
    if the pixel just left of it sees the row side (plants, their bags, pots or
    raised soil beds, the row's bed (the floor or soil under the row where its
    plants stand), pipe-rails, bench structure or the floor under a bench,
    i.e. ``scene.ROW_SIDE_CLASSES``); likewise the
    rightmost one is labelled 2 if its right neighbour sees the row side.  Rows
    where the floor reaches the image border, the far end (headland floor, end
    wall, sky), an obstacle or the floor seen through a gap in a row get no
    label on that side.  Rows with a single floor pixel get none.
    """
    H, W = cls.shape
    out = np.zeros((H, W), np.uint8)
    floor = cls == S.FLOOR_CORRIDOR
    anyf = floor.any(axis=1)
    rows = np.nonzero(anyf)[0]
    if rows.size == 0:
        return out
    uL = np.argmax(floor[rows], axis=1)
    uR = W - 1 - np.argmax(floor[rows, ::-1], axis=1)
    wide = uR > uL
    rowside = np.isin(cls, S.ROW_SIDE_CLASSES)
    okL = wide & (uL > 0) & rowside[rows, np.maximum(uL - 1, 0)]
    okR = wide & (uR < W - 1) & rowside[rows, np.minimum(uR + 1, W - 1)]
    out[rows[okL], uL[okL]] = 1
    out[rows[okR], uR[okR]] = 2
    return out


#: a frame shows a corridor to follow when both edges have at least this many labelled rows
MIN_EDGE_ROWS = 20


def corridor_visible(labels: np.ndarray, positive: bool) -> bool:
    if not positive:
        return False
    return int((labels == 1).sum()) >= MIN_EDGE_ROWS and int((labels == 2).sum()) >= MIN_EDGE_ROWS


def project_corridor_lines(pose: Pose, half_width: float, intr, ys: np.ndarray):
    """Image points (u, v) of the corridor's two base lines (X = +-half_width on the floor)
    at world Y values ``ys``: an independent check of the truth (used by the tests)."""
    o, M = pose.colour_camera()
    out = {}
    for side, name in ((1, "left"), (-1, "right")):
        Pw = np.stack([np.full(ys.shape, side * half_width), ys, np.zeros(ys.shape)], axis=1)
        pc = (Pw - o[None, :]) @ M
        z = pc[:, 2]
        u = pc[:, 0] / z * intr.fx + intr.cx
        v = pc[:, 1] / z * intr.fy + intr.cy
        out[name] = (u, v, z)
    return out
