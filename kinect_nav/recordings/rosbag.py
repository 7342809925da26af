"""ROS bags as recordings (shared/specs/telemetry.md, section 1), read with ``rosbags``.

Inputs: a ROS 1 ``NAME.bag``, a ROS 2 bag directory (``metadata.yaml``, sqlite3 or
mcap storage) or a single ROS 2 ``NAME.mcap``.  :class:`BagRecording` has the
interface of the TUM and fakenect readers (it is a :class:`Recording`): frame
``i`` is the ``i``-th message of the chosen colour topic, its timestamp the
header stamp in seconds, its depth the nearest depth message within 20 ms (the
readers' shared pairing), in metres, registered to colour.

* Topics are chosen by type (:func:`choose_topics`), preferring registered depth
  and the colour camera's ``camera_info``; :class:`BagOptions` overrides them.
* Unregistered depth (another optical frame) is registered with the depth
  camera's ``camera_info`` and the ``/tf_static`` transform, by
  :func:`kinect_nav.geometry.register_depth` (as fakenect recordings are).
* The mount comes from ``calibration.yaml`` inside the bag directory or beside the
  bag file, or :attr:`BagOptions.calibration`; CameraInfo intrinsics win over its
  ``color`` section; without one, the given mount with a warning.
* A corrupt colour message is yielded as a bad frame (its index kept); a corrupt
  depth or info message is reported and skipped.

Messages are read lazily: opening reads the headers once; each frame's images
are fetched by their log time when the frame is read.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np

from kinect_nav.errors import RecordingError, UsageError
from kinect_nav.geometry import Extrinsics, Intrinsics, Mount, register_depth
from kinect_nav.recordings.calibration import Calibration, default_calibration, load_calibration
from kinect_nav.recordings.reader import Recording

log = logging.getLogger(__name__)

LAYOUT = "rosbag"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
TF_STATIC_TOPIC = "/tf_static"
COLOR_ENCODINGS = ("rgb8", "bgr8", "mono8", "rgba8", "bgra8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
REGISTERED_MARKS = ("depth_registered", "aligned_depth_to_color")
EXTRA_HINT = "ROS bags need the 'ros' extra: pip install 'kinect-nav[ros]'"


def is_bag(path: str | Path) -> bool:
    """True for a ``.bag`` or ``.mcap`` file, or a directory holding ``metadata.yaml``."""
    p = Path(path)
    if p.is_file():
        return p.suffix in (".bag", ".mcap")
    return p.is_dir() and (p / "metadata.yaml").is_file()


@dataclass(frozen=True)
class BagOptions:
    """Topic overrides (empty = automatic) and an explicit calibration file for bags."""

    rgb_topic: str = ""
    depth_topic: str = ""
    info_topic: str = ""
    calibration: str = ""

    @classmethod
    def from_config(cls, config: Any, calibration: str = "") -> "BagOptions":
        """The ``capture.rgb_topic/depth_topic/info_topic`` keys of a Config."""
        c = config.capture
        return cls(c.rgb_topic, c.depth_topic, c.info_topic, calibration)

    def with_overrides(self, rgb_topic: str | None = None, depth_topic: str | None = None,
                       info_topic: str | None = None, calibration: str | None = None) -> "BagOptions":
        """These options with each given (non-empty) value replacing its field (command-line flags)."""
        given = {"rgb_topic": rgb_topic, "depth_topic": depth_topic, "info_topic": info_topic,
                 "calibration": calibration}
        return dataclasses.replace(self, **{k: v for k, v in given.items() if v})


def _anyreader():
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise UsageError(EXTRA_HINT) from exc
    return AnyReader, AnyReaderError, get_typestore(Stores.ROS2_HUMBLE)


# --------------------------------------------------------------------------- message decoding

def stamp_s(msg: Any) -> float:
    """A message's header stamp in seconds."""
    st = msg.header.stamp
    return float(st.sec) + float(st.nanosec) * 1e-9


def _image_array(msg: Any, channels: int, dtype: str) -> np.ndarray:
    """The pixel rows of a sensor_msgs/Image (row padding of ``step`` removed)."""
    h, w = int(msg.height), int(msg.width)
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    data = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    row = w * channels * dt.itemsize
    step = int(msg.step) or row
    if h <= 0 or w <= 0 or step < row or data.size < step * (h - 1) + row:
        raise ValueError(f"image data of {data.size} bytes does not hold {w}x{h} {msg.encoding} "
                         f"(step {msg.step})")
    rows = np.lib.stride_tricks.as_strided(data, (h, row), (step, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(h, w, channels) if channels > 1 else \
        np.ascontiguousarray(rows).view(dt).reshape(h, w)


def decode_color(msg: Any, msgtype: str) -> np.ndarray:
    """An Image (rgb8, bgr8, mono8, rgba8, bgra8) or CompressedImage (jpeg, png) as RGB uint8."""
    if msgtype == COMPRESSED:
        buf = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
        if img is None:
            raise ValueError(f"undecodable compressed image (format {msg.format!r})")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = str(msg.encoding).lower()
    if enc == "mono8":
        return np.repeat(_image_array(msg, 1, "u1")[..., None], 3, axis=2)
    if enc in ("rgb8", "bgr8"):
        img = _image_array(msg, 3, "u1")
        return img if enc == "rgb8" else np.ascontiguousarray(img[..., ::-1])
    if enc in ("rgba8", "bgra8"):
        img = _image_array(msg, 4, "u1")
        return np.ascontiguousarray(img[..., :3] if enc == "rgba8" else img[..., 2::-1])
    raise ValueError(f"colour encoding {msg.encoding!r} is not supported (rgb8, bgr8, mono8; jpeg, png)")


def decode_depth(msg: Any) -> np.ndarray:
    """A depth Image as float32 metres, 0 = no reading (16UC1/mono16 millimetres, 32FC1 metres)."""
    enc = str(msg.encoding)
    if enc in ("16UC1", "mono16"):
        return _image_array(msg, 1, "u2").astype(np.float32) * np.float32(0.001)
    if enc == "32FC1":
        d = _image_array(msg, 1, "f4").astype(np.float32)
        d[~np.isfinite(d) | (d < 0)] = 0.0
        return d
    raise ValueError(f"depth encoding {enc!r} is not supported (16UC1 millimetres, 32FC1 metres)")


def intrinsics_from_info(msg: Any) -> Intrinsics:
    """Pinhole intrinsics from a CameraInfo's K (ROS 1) or k (ROS 2)."""
    k = getattr(msg, "k", None)
    if k is None:
        k = getattr(msg, "K")
    k = np.asarray(k, dtype=np.float64).reshape(-1)
    if k.size != 9 or not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0:
        raise ValueError(f"CameraInfo K is not a camera matrix: {k.tolist()}")
    return Intrinsics(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))


# --------------------------------------------------------------------------- /tf_static

def _transform_matrix(tr: Any) -> np.ndarray:
    """4x4 pose of the child in the parent frame from a geometry_msgs/Transform."""
    x, y, z, w = (float(tr.rotation.x), float(tr.rotation.y), float(tr.rotation.z), float(tr.rotation.w))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise ValueError("transform with a zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [float(tr.translation.x), float(tr.translation.y), float(tr.translation.z)]
    return m


def frame_to_frame(edges: dict[tuple[str, str], np.ndarray], source: str, target: str) -> Optional[Extrinsics]:
    """P_target = R P_source + t through a tree of static transforms, or None when unconnected.

    ``edges[(parent, child)]`` is the child's pose in the parent frame.
    """
    graph: dict[str, list[tuple[str, np.ndarray]]] = {}
    for (parent, child), m in edges.items():
        graph.setdefault(child, []).append((parent, m))          # P_parent = m P_child
        graph.setdefault(parent, []).append((child, np.linalg.inv(m)))
    # pose of every reachable frame in the source frame: P_source = T[f] P_f
    T = {source: np.eye(4)}
    todo = [source]
    while todo:
        f = todo.pop()
        for g, m_gf in graph.get(f, []):  # P_g = m_gf P_f  ->  P_f = inv(m_gf) P_g
            if g not in T:
                T[g] = T[f] @ np.linalg.inv(m_gf)
                todo.append(g)
    if target not in T:
        return None
    m = np.linalg.inv(T[target])  # P_target = inv(T[target]) P_source
    return Extrinsics.from_arrays(m[:3, :3], m[:3, 3])


# --------------------------------------------------------------------------- topic choice

@dataclass(frozen=True)
class TopicChoice:
    rgb: str
    depth: str
    info: str            # "" = no CameraInfo of the colour camera
    registered: bool
    depth_info: str = ""  # unregistered depth: the depth camera's CameraInfo


def _pick(role: str, candidates: list[str], override: str, flag: str, path: Path,
          preferred: list[str] | None = None, required: bool = True) -> str:
    if override:
        if override not in candidates:
            raise UsageError(f"{path}: {flag} {override}: not a {role} topic of this bag "
                             f"(candidates: {', '.join(candidates) or 'none'})")
        return override
    pool = preferred if preferred else candidates
    if len(pool) == 1:
        return pool[0]
    if not pool:
        if required:
            raise RecordingError(f"{path}: no {role} topic in this bag")
        return ""
    raise UsageError(f"{path}: several {role} topics ({', '.join(pool)}); choose one with {flag}")


def _namespace_distance(a: str, b: str) -> int:
    """How many leading name components two topics do NOT share (smaller = closer)."""
    pa, pb = a.strip("/").split("/"), b.strip("/").split("/")
    common = 0
    for x, y in zip(pa, pb):
        if x != y:
            break
        common += 1
    return len(pa) + len(pb) - 2 * common


def _info_for(image_topic: str, image_frame: str, infos: dict[str, str]) -> list[str]:
    """The CameraInfo topics of the camera of ``image_topic`` (same frame_id, else nearest namespace)."""
    same = [t for t, fid in infos.items() if fid and fid == image_frame]
    if len(same) == 1:
        return same
    pool = same or list(infos)
    if not pool:
        return []
    best = min(_namespace_distance(image_topic, t) for t in pool)
    return [t for t in pool if _namespace_distance(image_topic, t) == best]


# --------------------------------------------------------------------------- the reader

class BagRecording(Recording):
    """A ROS bag read as a recording: the interface of the TUM and fakenect readers."""

    layout = LAYOUT

    def __init__(self, path: Path, mount: Mount | None = None, options: BagOptions | None = None):
        self.path = Path(path)
        self.problems = []
        self.options = options or BagOptions()
        AnyReader, self._reader_error, typestore = _anyreader()
        if not self.path.exists():
            raise RecordingError(f"{self.path}: no such bag")
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore)
            self._reader.open()
        except (self._reader_error, OSError, ValueError, KeyError) as exc:
            raise RecordingError(f"{self.path}: not a readable ROS bag ({exc})") from exc
        self._conns = {}  # topic -> [connections]
        for c in self._reader.connections:
            self._conns.setdefault(c.topic, []).append(c)
        self._msgs: dict[str, tuple[Any, int, int]] = {}  # name -> (connection, log time, rank at that time)
        self.topics = self._choose()
        self.calibration, self.has_calibration_file = self._calibrate(mount)
        self._rgb = self._index(self.topics.rgb, colour=True)
        self._depth = self._index(self.topics.depth, colour=False)
        self._depth.sort(key=lambda e: e[0])
        self._pairs = self._pair()

    # ---------------------------------------------------------------- reading
    def _iter(self, topic: str, start: int | None = None, stop: int | None = None):
        """(connection, log time, rank among messages of that log time, raw bytes) of one topic."""
        last, rank = None, 0
        for conn, t, raw in self._reader.messages(connections=self._conns.get(topic, []), start=start, stop=stop):
            rank = rank + 1 if t == last else 0
            last = t
            yield conn, t, rank, raw

    def _deserialize(self, raw: bytes, msgtype: str) -> Any:
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as exc:  # rosbags raises several types on truncated or garbled data
            raise ValueError(f"corrupt {msgtype.split('/')[-1]} message ({type(exc).__name__}: {exc})") from exc

    def _first(self, topic: str, count: int = 5) -> Optional[Any]:
        """The first decodable message of a topic (None when none of the first few is)."""
        for n, (conn, _t, _r, raw) in enumerate(self._iter(topic)):
            if n >= count:
                break
            try:
                return self._deserialize(raw, conn.msgtype)
            except ValueError:
                continue
        return None

    def _msgtype(self, topic: str) -> str:
        return self._conns[topic][0].msgtype

    # ---------------------------------------------------------------- topics
    def _choose(self) -> TopicChoice:
        o = self.options
        colour, depth = [], []
        frames: dict[str, str] = {}
        for topic, conns in sorted(self._conns.items()):
            mt = conns[0].msgtype
            if mt == COMPRESSED:
                first = self._first(topic)
                if first is not None and "depth" in str(first.format).lower():
                    continue  # compressedDepth
                colour.append(topic)
                frames[topic] = first.header.frame_id if first is not None else ""
            elif mt == IMAGE:
                first = self._first(topic)
                enc = str(first.encoding) if first is not None else ""
                if enc in DEPTH_ENCODINGS:
                    depth.append(topic)
                elif enc.lower() in COLOR_ENCODINGS:
                    colour.append(topic)
                else:
                    continue
                frames[topic] = first.header.frame_id
        # an image topic and its own /compressed twin: the raw one is the candidate
        colour = [t for t in colour if not (t.endswith("/compressed") and t[:-len("/compressed")] in colour)]
        infos = {}
        for topic, conns in self._conns.items():
            if conns[0].msgtype == CAMERA_INFO:
                first = self._first(topic)
                infos[topic] = first.header.frame_id if first is not None else ""
        rgb = _pick("colour", colour, o.rgb_topic, "--rgb-topic", self.path)
        preferred = [t for t in depth if any(m in t for m in REGISTERED_MARKS)]
        dep = _pick("depth", depth, o.depth_topic, "--depth-topic", self.path, preferred)
        info = _pick("colour camera_info", list(infos), o.info_topic, "--info-topic", self.path,
                     _info_for(rgb, frames.get(rgb, ""), infos), required=False)
        if o.info_topic == "" and info == "" and infos:
            log.warning("%s: no camera_info of the colour camera among %s", self.path, ", ".join(infos))
        # registered: named so, or in the colour camera's optical frame (or no frame recorded at all)
        registered = any(m in dep for m in REGISTERED_MARKS) or not frames.get(dep) or \
            frames.get(dep) == frames.get(rgb)
        depth_info = ""
        if not registered:
            same = [t for t, fid in infos.items() if fid and fid == frames.get(dep) and t != info]
            if not same:
                raise RecordingError(f"{self.path}: depth {dep} is in frame {frames.get(dep)!r}, not the colour "
                                     f"frame {frames.get(rgb)!r}, and no camera_info of that frame is recorded")
            depth_info = same[0]
        choice = TopicChoice(rgb, dep, info, registered, depth_info)
        self._frames = frames
        log.info("%s: colour %s, depth %s (%s), camera_info %s", self.path, rgb, dep,
                 "registered" if registered else "registered here via /tf_static", info or "none")
        return choice

    # ---------------------------------------------------------------- calibration
    def _calibrate(self, mount: Mount | None) -> tuple[Calibration, bool]:
        defaults = default_calibration(LAYOUT, mount)
        if self.options.calibration:
            calib_file = Path(self.options.calibration)
            if not calib_file.is_file():
                raise UsageError(f"--calibration {calib_file}: no such file")
        else:
            calib_file = (self.path if self.path.is_dir() else self.path.parent) / "calibration.yaml"
        has_file = calib_file.is_file()
        if has_file:
            calib = load_calibration(calib_file, defaults)
        else:
            calib = defaults
            log.warning("%s: no calibration.yaml beside the bag (nor --calibration): the mount is the "
                        "configuration's sensor.mount (height %.2f m, tilt %.1f deg)", self.path,
                        calib.mount.height_m, calib.mount.tilt_down_deg)
        color = calib.color
        if self.topics.info:
            color = self._info_intrinsics(self.topics.info) or color
        depth = d2c = None
        if not self.topics.registered:
            depth = self._info_intrinsics(self.topics.depth_info)
            if depth is None:
                raise RecordingError(f"{self.path}: {self.topics.depth_info}: no readable CameraInfo")
            d2c = self._depth_to_color()
        return Calibration(color, calib.mount, depth, d2c), has_file

    def _info_intrinsics(self, topic: str) -> Optional[Intrinsics]:
        first = self._first(topic)
        if first is None:
            self._problem(topic, "no decodable CameraInfo message")
            return None
        try:
            return intrinsics_from_info(first)
        except ValueError as exc:
            self._problem(topic, str(exc))
            return None

    def _depth_to_color(self) -> Extrinsics:
        src, dst = self._frames.get(self.topics.depth, ""), self._frames.get(self.topics.rgb, "")
        edges: dict[tuple[str, str], np.ndarray] = {}
        for conn, _t, _r, raw in self._iter(TF_STATIC_TOPIC):
            try:
                msg = self._deserialize(raw, conn.msgtype)
                for ts in msg.transforms:
                    edges[(ts.header.frame_id.lstrip("/"), ts.child_frame_id.lstrip("/"))] = \
                        _transform_matrix(ts.transform)
            except (ValueError, AttributeError) as exc:
                self._problem(TF_STATIC_TOPIC, f"skipped: {exc}")
        ext = frame_to_frame(edges, src.lstrip("/"), dst.lstrip("/"))
        if ext is None:
            raise RecordingError(f"{self.path}: depth is in frame {src!r}, colour in {dst!r}, and /tf_static "
                                 f"has no transform between them")
        return ext

    # ---------------------------------------------------------------- index
    def _index(self, topic: str, colour: bool) -> list[tuple[float, str]]:
        out = []
        for i, (conn, t, rank, raw) in enumerate(self._iter(topic)):
            name = f"{topic}[{i}]"
            self._msgs[name] = (conn, t, rank)
            try:
                s = stamp_s(self._deserialize(raw, conn.msgtype))
                if s <= 0 or not math.isfinite(s):
                    s = t * 1e-9  # no header stamp: the log time
            except (ValueError, AttributeError) as exc:
                if not colour:
                    self._problem(name, f"{exc}; skipped")
                    continue
                s = t * 1e-9  # a corrupt colour message keeps its index; reading it reports it
            out.append((s, name))
        return out

    def _message(self, name: str) -> tuple[Any, str]:
        conn, t, rank = self._msgs[name]
        for c, _t, r, raw in self._iter(conn.topic, start=t, stop=t + 1):
            if c is conn and r == rank:
                return self._deserialize(raw, c.msgtype), c.msgtype
        raise ValueError("message not found again in the bag")  # pragma: no cover - the bag changed

    def _load_color(self, name: str) -> np.ndarray:
        msg, mt = self._message(name)
        img = decode_color(msg, mt)
        c = self.calibration.color
        if img.shape[:2] != (c.height, c.width):
            raise ValueError(f"colour image is {img.shape[1]}x{img.shape[0]}, calibration says {c.width}x{c.height}")
        return img

    def _load_depth(self, name: str) -> np.ndarray:
        msg, _mt = self._message(name)
        d = decode_depth(msg)
        c = self.calibration
        if c.depth is not None and c.depth_to_color is not None:
            if d.shape != (c.depth.height, c.depth.width):
                raise ValueError(f"depth image is {d.shape[1]}x{d.shape[0]}, its camera_info says "
                                 f"{c.depth.width}x{c.depth.height}")
            return register_depth(d, c.depth, c.color, c.depth_to_color)
        if d.shape != (c.color.height, c.color.width):
            raise ValueError(f"depth image is {d.shape[1]}x{d.shape[0]}, colour is {c.color.width}x{c.color.height}")
        return d

    def close(self) -> None:
        """Close the bag (also done when the recording is garbage-collected)."""
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None and reader.stack is not None:
            reader.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------- writing (convert --to rosbag2)

#: topics and optical frame of the bags kinect-nav writes (registered depth, the colour camera's info)
WRITE_RGB_TOPIC = "/camera/color/image_raw"
WRITE_DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"
WRITE_INFO_TOPIC = "/camera/color/camera_info"
WRITE_FRAME_ID = "kinect_color_optical"


class Rosbag2Writer:
    """Writes a ROS 2 bag directory (sqlite3 or mcap storage) of registered RGB-D frames.

    Colour ``rgb8`` on :data:`WRITE_RGB_TOPIC`, depth ``16UC1`` millimetres registered to
    colour on :data:`WRITE_DEPTH_TOPIC`, and one CameraInfo per frame; the mount goes to
    ``calibration.yaml`` inside the directory, so the bag replays like its source.
    """

    def __init__(self, outdir: str | Path, calibration: Calibration, storage: str = "sqlite3"):
        try:
            from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
            from rosbags.typesys import Stores, get_typestore
        except ImportError as exc:
            raise UsageError(EXTRA_HINT) from exc
        from kinect_nav.recordings.calibration import save_calibration

        self.path = Path(outdir)
        if self.path.exists():
            raise RecordingError(f"{self.path}: exists already; a ROS 2 bag is written to a new directory")
        self.calibration = calibration
        self._ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise RecordingError(f"{self.path}: cannot write a ROS 2 bag ({exc})") from exc
        self._rgb = self._writer.add_connection(WRITE_RGB_TOPIC, IMAGE, typestore=self._ts)
        self._depth = self._writer.add_connection(WRITE_DEPTH_TOPIC, IMAGE, typestore=self._ts)
        self._info = self._writer.add_connection(WRITE_INFO_TOPIC, CAMERA_INFO, typestore=self._ts)
        save_calibration(self.path / "calibration.yaml", calibration, raw=False,
                         header="kinect-nav calibration: the mount (intrinsics also in camera_info)")
        self.count = 0

    def _header(self, timestamp: float):
        T = self._ts.types
        sec = int(math.floor(timestamp))
        nsec = min(int(round((timestamp - sec) * 1e9)), 999_999_999)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                        frame_id=WRITE_FRAME_ID), sec * 1_000_000_000 + nsec

    def _image(self, header, arr: np.ndarray, encoding: str):
        h, w = arr.shape[:2]
        data = np.ascontiguousarray(arr).view(np.uint8).reshape(-1)
        return self._ts.types[IMAGE](header=header, height=h, width=w, encoding=encoding, is_bigendian=0,
                                     step=data.size // h, data=data)

    def write(self, color_rgb: np.ndarray, depth_m: Optional[np.ndarray], timestamp: float) -> None:
        """One frame: colour (RGB uint8), registered depth in metres (or None), its time in seconds."""
        header, t_ns = self._header(timestamp)
        ser = self._ts.serialize_cdr
        self._writer.write(self._rgb, t_ns, ser(self._image(header, color_rgb, "rgb8"), IMAGE))
        if depth_m is not None:
            d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
            d16 = np.clip(np.rint(d * 1000.0), 0, 65535).astype(np.uint16)
            self._writer.write(self._depth, t_ns, ser(self._image(header, d16, "16UC1"), IMAGE))
        c = self.calibration.color
        k = np.array([c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0])
        p = np.array([c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        T = self._ts.types
        info = T[CAMERA_INFO](header=header, height=c.height, width=c.width, distortion_model="plumb_bob",
                              d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p, binning_x=0, binning_y=0,
                              roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                                        width=0, do_rectify=False))
        self._writer.write(self._info, t_ns, ser(info, CAMERA_INFO))
        self.count += 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> "Rosbag2Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
