"""Bags for the reader's tests, written with rosbags' own writers (independently of kinect_nav's writer).

:func:`write_bag` turns a synthetic recording into a ROS 1 bag, a ROS 2 bag
(sqlite3 or mcap storage) or a single ROS 2 ``.mcap`` file, with registered depth
(from a TUM recording) or unregistered depth in the IR camera's frame plus
``/tf_static`` (from the raw disparity of a fakenect recording).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from kinect_nav.geometry import raw_to_metres
from kinect_nav.recordings import open_recording
from kinect_nav.recordings.pnm import read_pgm16_le

COLOR_FRAME = "camera_color_optical_frame"
DEPTH_FRAME = "camera_depth_optical_frame"


def synth(out: Path, layout: str, frames: int = 4) -> Path:
    """A synthetic recording from `kinect-nav synth` (paper_concrete)."""
    cmd = [sys.executable, "-m", "kinect_nav", "synth", str(out), "--frames", str(frames), "--layout", layout]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (R[j, i] + R[i, j]) / s
    q[k] = (R[k, i] + R[i, k]) / s
    q[3] = (R[k, j] - R[j, k]) / s
    return tuple(q)


class _Msgs:
    """Message constructors for one typestore (ROS 1 Noetic or ROS 2 Humble field names)."""

    def __init__(self, ros1: bool):
        self.ros1 = ros1
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if ros1:  # Noetic's store lacks tf2_msgs
            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                "tf2_msgs/msg/TFMessage"))
        self.T = self.ts.types

    def serialize(self, msg, msgtype: str) -> bytes:
        return self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)

    def header(self, t: float, frame_id: str):
        sec = int(math.floor(t))
        stamp = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        H = self.T["std_msgs/msg/Header"]
        return H(seq=0, stamp=stamp, frame_id=frame_id) if self.ros1 else H(stamp=stamp, frame_id=frame_id)

    def image(self, t: float, frame_id: str, arr: np.ndarray, encoding: str):
        data = np.ascontiguousarray(arr).view(np.uint8).reshape(-1)
        h, w = arr.shape[:2]
        return self.T["sensor_msgs/msg/Image"](header=self.header(t, frame_id), height=h, width=w,
                                               encoding=encoding, is_bigendian=0, step=data.size // h, data=data)

    def compressed(self, t: float, frame_id: str, rgb: np.ndarray, fmt: str):
        ok, buf = cv2.imencode("." + fmt, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        return self.T["sensor_msgs/msg/CompressedImage"](header=self.header(t, frame_id), format=fmt,
                                                         data=buf.reshape(-1))

    def info(self, t: float, frame_id: str, intr):
        k = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64)
        p = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                         do_rectify=False)
        keys = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        mats = dict(zip(keys, (np.zeros(5), k, np.eye(3).reshape(-1), p)))
        return self.T["sensor_msgs/msg/CameraInfo"](header=self.header(t, frame_id), height=intr.height,
                                                    width=intr.width, distortion_model="plumb_bob",
                                                    binning_x=0, binning_y=0, roi=roi, **mats)

    def tf_static(self, t: float, parent: str, child: str, R: np.ndarray, tvec: np.ndarray):
        T = self.T
        x, y, z, w = quaternion(R)
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(tvec[0]), y=float(tvec[1]), z=float(tvec[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))
        ts = T["geometry_msgs/msg/TransformStamped"](header=self.header(t, parent), child_frame_id=child,
                                                     transform=tr)
        return T["tf2_msgs/msg/TFMessage"](transforms=[ts])


def write_bag(src: Path, out: Path, kind: str = "sqlite3", *, depth_encoding: str = "16UC1",
              color: str = "rgb8", registered: bool = True, depth: bool = True, info: bool = True,
              second_color: bool = False, corrupt: dict | None = None, calibration: bool = True) -> Path:
    """Write the frames of recording ``src`` as a bag; returns the path to open.

    ``kind``: ros1 (``out`` + ``.bag``), sqlite3 or mcap (a ROS 2 directory ``out``), or
    mcap-file (the single ``.mcap`` of such a directory, without metadata.yaml).
    ``registered`` False: ``src`` must be a fakenect recording; its raw disparity goes in
    the depth camera's frame with that camera's CameraInfo and ``/tf_static``.
    ``corrupt``: {"color": {i, ...}, "depth": {...}} messages replaced by garbage bytes.
    ``calibration``: copy the source's calibration.yaml (its mount) beside the bag.
    """
    rec = open_recording(src)
    calib = rec.calibration
    corrupt = corrupt or {}
    ros1 = kind == "ros1"
    m = _Msgs(ros1)
    bag_path = out.with_suffix(".bag") if ros1 else out
    if ros1:
        writer = Writer1(bag_path)
    else:
        plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
        writer = Writer2(bag_path, version=9, storage_plugin=plugin)
    IMG, CMP, INFO, TF = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage",
                          "sensor_msgs/msg/CameraInfo", "tf2_msgs/msg/TFMessage")
    depth_frame = COLOR_FRAME if registered else DEPTH_FRAME
    with writer:
        color_type = IMG if color in ("rgb8", "bgr8", "mono8") else CMP
        color_topic = "/camera/color/image_raw" if color_type == IMG else "/camera/color/image_raw/compressed"
        c_rgb = writer.add_connection(color_topic, color_type, typestore=m.ts)
        c_rgb2 = writer.add_connection("/camera/ir/image", IMG, typestore=m.ts) if second_color else None
        depth_topic = "/camera/aligned_depth_to_color/image_raw" if registered else "/camera/depth/image_rect_raw"
        c_depth = writer.add_connection(depth_topic, IMG, typestore=m.ts) if depth else None
        c_info = writer.add_connection("/camera/color/camera_info", INFO, typestore=m.ts) if info else None
        c_dinfo = None if registered else writer.add_connection("/camera/depth/camera_info", INFO, typestore=m.ts)
        if not registered:
            c_tf = writer.add_connection("/tf_static", TF, typestore=m.ts)
            # P_rgb = R P_ir + t: the depth frame's pose in the colour frame
            e = calib.depth_to_color
            t0 = rec.timestamps()[0]
            writer.write(c_tf, int(t0 * 1e9), m.serialize(m.tf_static(t0, COLOR_FRAME, DEPTH_FRAME, e.R, e.t), TF))
        for i, frame in enumerate(rec):
            t = frame.timestamp
            ns = int(round(t * 1e9))
            if color_type == IMG:
                arr = {"rgb8": frame.color, "bgr8": frame.color[..., ::-1],
                       "mono8": cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)}[color]
                msg = m.image(t, COLOR_FRAME, arr, color)
            else:
                msg = m.compressed(t, COLOR_FRAME, frame.color, color)
            raw = m.serialize(msg, color_type)
            writer.write(c_rgb, ns, b"\x00\x01garbage" if i in corrupt.get("color", ()) else raw)
            if c_rgb2 is not None:
                grey = cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)
                writer.write(c_rgb2, ns, m.serialize(m.image(t, "camera_ir_optical_frame", grey, "mono8"), IMG))
            if c_depth is not None:
                if registered:
                    d = frame.depth
                else:  # the raw disparity in the IR camera's grid, as metres
                    d = raw_to_metres(read_pgm16_le(src / rec._depth[rec._pairs[i]][1], 640, 480))
                if depth_encoding == "16UC1":
                    arr = np.clip(np.rint(d * 1000.0), 0, 65535).astype(np.uint16)
                else:
                    arr = np.where(d > 0, d, np.nan).astype(np.float32)
                raw = m.serialize(m.image(t, depth_frame, arr, depth_encoding), IMG)
                writer.write(c_depth, ns, raw[:40] if i in corrupt.get("depth", ()) else raw)
            if c_info is not None:
                writer.write(c_info, ns, m.serialize(m.info(t, COLOR_FRAME, calib.color), INFO))
            if c_dinfo is not None:
                writer.write(c_dinfo, ns, m.serialize(m.info(t, DEPTH_FRAME, calib.depth), INFO))
    if kind == "mcap-file":
        single = out.parent / f"{out.name}.mcap"
        shutil.copy(next(out.glob("*.mcap")), single)
        shutil.rmtree(out)
        bag_path = single
    if calibration and (src / "calibration.yaml").is_file():
        dest = bag_path / "calibration.yaml" if bag_path.is_dir() else bag_path.parent / "calibration.yaml"
        shutil.copy(src / "calibration.yaml", dest)
    return bag_path
