"""Readers for the two recorded layouts (shared/specs/recordings.md)."""

from __future__ import annotations

import bisect
import logging
import re
import struct
from pathlib import Path
from typing import Iterator, Optional

import cv2
import numpy as np

from kinect_nav.capture.pairing import PAIR_TOLERANCE_S, nearest, pair_times
from kinect_nav.errors import RecordingError
from kinect_nav.geometry import Mount, raw_to_metres, register_depth
from kinect_nav.recordings.calibration import Calibration, default_calibration, load_calibration
from kinect_nav.recordings.frame import Frame
from kinect_nav.recordings.pnm import read_pgm16_le, read_ppm

log = logging.getLogger(__name__)

#: accelerometer samples further than this from a frame are not used
ACCEL_TOLERANCE_S = 0.5
#: libfreenect's accelerometer scale
COUNTS_PER_G = 819.0
GRAVITY = 9.80665
#: struct freenect_raw_tilt_state: int16 x, y, z; int8 tilt_angle; (pad); int32 tilt_status
TILT_STATE = struct.Struct("<3hbxi")


class Recording:
    """Base: a sequence of colour frames with depth; iterate to read them."""

    layout = ""

    def __init__(self, path: Path, mount: Mount | None = None):
        self.path = Path(path)
        self.problems: list[tuple[str, str]] = []  # (what, reason)
        defaults = default_calibration(self.layout, mount)
        calib_file = self.path / "calibration.yaml"
        self.calibration: Calibration = load_calibration(calib_file, defaults) if calib_file.is_file() else defaults
        self.has_calibration_file = calib_file.is_file()

    # subclasses fill these: sorted (TIME, name) lists, and the two image loaders
    _rgb: list[tuple[float, str]]
    _depth: list[tuple[float, str]]
    _pairs: list[Optional[int]]

    def _load_color(self, name: str) -> np.ndarray:
        """The colour image as RGB; ValueError (or OSError) saying what is wrong."""
        raise NotImplementedError

    def _load_depth(self, name: str) -> np.ndarray:
        """The depth in metres registered to colour; ValueError (or OSError) saying what is wrong."""
        raise NotImplementedError

    def accel_at(self, t: float) -> Optional[tuple[float, float, float]]:
        return None

    def __len__(self) -> int:  # number of colour frames
        return len(self._rgb)

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def timestamps(self) -> list[float]:
        return [t for t, _ in self._rgb]

    def _pair(self) -> list[Optional[int]]:
        """For each colour frame, the index of its depth partner (:mod:`kinect_nav.capture.pairing`'s
        rule: nearest within 20 ms, ties to the earlier) or None; unused depth images are reported."""
        pairs = pair_times([t for t, _ in self._rgb], [t for t, _ in self._depth])
        used = set(pairs)
        for j, (t, name) in enumerate(self._depth):
            if j not in used:
                self._problem(f"depth {name}", f"no colour image within {PAIR_TOLERANCE_S * 1000:.0f} ms "
                                               f"(t={t:.6f}); not used")
        return pairs

    def frames(self, start: int = 0) -> Iterator[Frame]:
        """Every colour frame from ``start``, in order; a bad one is yielded flagged and counted."""
        for i in range(start, len(self._rgb)):
            t, name = self._rgb[i]
            current = name
            try:
                color = self._load_color(name)
                depth = dt = None
                j = self._pairs[i]
                if j is not None:
                    dt, current = self._depth[j]
                    depth = self._load_depth(current)
            except FileNotFoundError:
                reason = "missing depth image" if current != name else "missing colour image"
                self._problem(f"frame {i} ({current})", reason)
                yield Frame.bad(i, t, f"{current}: {reason}", source=name)
                continue
            except (OSError, ValueError) as exc:
                self._problem(f"frame {i} ({current})", str(exc))
                yield Frame.bad(i, t, f"{current}: {exc}", source=name)
                continue
            yield Frame(index=i, timestamp=t, color=color, depth=depth, accel=self.accel_at(t),
                        depth_timestamp=dt, source=name)

    @property
    def bad_count(self) -> int:
        return len(self.problems)

    def _problem(self, what: str, reason: str) -> None:
        self.problems.append((what, reason))
        log.warning("%s: %s: %s", self.path, what, reason)


def _read_list(path: Path, rec: Recording) -> list[tuple[float, str]]:
    """A TUM list file: ``TIMESTAMP PATH`` lines, ``#`` comments."""
    out = []
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot be read ({exc})") from exc
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        try:
            t = float(parts[0])
            if len(parts) < 2 or t != t:
                raise ValueError
        except ValueError:
            rec._problem(f"{path.name} line {n}", f"unreadable line {s[:60]!r}")
            continue
        out.append((t, parts[1]))
    out.sort(key=lambda e: e[0])
    return out


class TumRecording(Recording):
    """TUM RGB-D layout: rgb.txt, depth.txt, rgb/*.png, depth/*.png (value/5000 m, registered)."""

    layout = "tum"
    DEPTH_SCALE = 5000.0

    def __init__(self, path: Path, mount: Mount | None = None):
        super().__init__(path, mount)
        self._rgb = _read_list(self.path / "rgb.txt", self)
        depth_file = self.path / "depth.txt"
        self._depth = _read_list(depth_file, self) if depth_file.is_file() else []
        if not depth_file.is_file():
            self._problem("depth.txt", "missing: colour frames have no depth")
        self._pairs = self._pair()
        self._accel = self._read_accel()

    def _read_accel(self) -> list[tuple[float, tuple[float, float, float]]]:
        p = self.path / "accelerometer.txt"
        if not p.is_file():
            return []
        out = []
        for n, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            try:
                t, ax, ay, az = (float(x) for x in s.split()[:4])
            except ValueError:
                self._problem(f"accelerometer.txt line {n}", f"unreadable line {s[:60]!r}")
                continue
            out.append((t, (ax, ay, az)))
        out.sort(key=lambda e: e[0])
        return out

    def accel_at(self, t: float) -> Optional[tuple[float, float, float]]:
        if not self._accel:
            return None
        times = [a for a, _ in self._accel]
        j = nearest(times, t)
        return self._accel[j][1] if abs(times[j] - t) <= ACCEL_TOLERANCE_S else None

    def _load_color(self, name: str) -> np.ndarray:
        c = self.calibration.color
        return self._read_color(self.path / name, c.width, c.height)

    def _load_depth(self, name: str) -> np.ndarray:
        c = self.calibration.color
        return self._read_depth(self.path / name, c.width, c.height)

    @staticmethod
    def _read_color(path: Path, w: int, h: int) -> np.ndarray:
        if not path.is_file():
            raise FileNotFoundError(path)
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError("unreadable or truncated colour image")
        if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
            raise ValueError(f"colour image is {img.dtype} with shape {img.shape}, expected 8-bit 3-channel")
        if img.shape[:2] != (h, w):
            raise ValueError(f"colour image is {img.shape[1]}x{img.shape[0]}, calibration says {w}x{h}")
        code = cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
        return cv2.cvtColor(img, code)

    @classmethod
    def _read_depth(cls, path: Path, w: int, h: int) -> np.ndarray:
        if not path.is_file():
            raise FileNotFoundError(path)
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError("unreadable or truncated depth image")
        if img.ndim != 2 or img.dtype != np.uint16:
            raise ValueError(f"depth image is {img.dtype} with shape {img.shape}, expected 16-bit 1-channel")
        if img.shape != (h, w):
            raise ValueError(f"depth image is {img.shape[1]}x{img.shape[0]}, calibration says {w}x{h}")
        return img.astype(np.float32) * np.float32(1.0 / cls.DEPTH_SCALE)


#: a fakenect file name: kind (r, d, a), TIME, STAMP, extension
FAKENECT_NAME = re.compile(r"^([rda])-(\d+(?:\.\d*)?)-(\d+)\.(ppm|pgm|dump)$")


def parse_tilt_state(data: bytes) -> tuple[tuple[float, float, float], int, int]:
    """A raw freenect_raw_tilt_state dump: ((ax, ay, az) m/s^2, tilt_angle raw, status)."""
    if len(data) != TILT_STATE.size:
        raise ValueError(f"accelerometer dump is {len(data)} bytes, expected {TILT_STATE.size}")
    x, y, z, angle, status = TILT_STATE.unpack(data)
    k = GRAVITY / COUNTS_PER_G
    return (x * k, y * k, z * k), angle, status


def pack_tilt_state(accel_mps2: tuple[float, float, float], tilt_angle_raw: int = 0, status: int = 0) -> bytes:
    counts = [int(round(a / GRAVITY * COUNTS_PER_G)) for a in accel_mps2]
    return TILT_STATE.pack(*counts, int(tilt_angle_raw), int(status))


class FakenectRecording(Recording):
    """fakenect layout: INDEX.txt, r-*.ppm, d-*.pgm (raw little-endian disparity), a-*.dump."""

    layout = "fakenect"
    WIDTH, HEIGHT = 640, 480

    def __init__(self, path: Path, mount: Mount | None = None):
        super().__init__(path, mount)
        self._rgb: list[tuple[float, str]] = []
        self._depth: list[tuple[float, str]] = []
        self._accel: list[tuple[float, str]] = []
        try:
            lines = (self.path / "INDEX.txt").read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError as exc:
            raise RecordingError(f"{self.path / 'INDEX.txt'}: cannot be read ({exc})") from exc
        for n, line in enumerate(lines, 1):
            s = line.strip()
            if not s:
                continue
            m = FAKENECT_NAME.match(s)
            if not m:
                self._problem(f"INDEX.txt line {n}", f"unreadable index line {s[:60]!r}")
                continue
            kind, t = m.group(1), float(m.group(2))
            {"r": self._rgb, "d": self._depth, "a": self._accel}[kind].append((t, s))
        for lst in (self._rgb, self._depth, self._accel):
            lst.sort(key=lambda e: e[0])
        self._pairs = self._pair()
        c = self.calibration
        if c.depth is None or c.depth_to_color is None:  # calibration.yaml gave colour only
            d = default_calibration("fakenect")
            self.calibration = Calibration(c.color, c.mount, c.depth or d.depth,
                                           c.depth_to_color or d.depth_to_color)

    def accel_at(self, t: float) -> Optional[tuple[float, float, float]]:
        """The latest accelerometer dump at or before t (as fakenect playback has it)."""
        if not self._accel:
            return None
        times = [a for a, _ in self._accel]
        j = bisect.bisect_right(times, t + 1e-6) - 1
        if j < 0:
            j = 0
        if abs(times[j] - t) > ACCEL_TOLERANCE_S:
            return None
        try:
            return parse_tilt_state((self.path / self._accel[j][1]).read_bytes())[0]
        except (OSError, ValueError) as exc:
            self._problem(self._accel[j][1], str(exc))
            return None

    def convert_depth(self, raw: np.ndarray) -> np.ndarray:
        """Raw IR-frame disparity to metres registered to the colour image."""
        c = self.calibration
        return register_depth(raw_to_metres(raw), c.depth, c.color, c.depth_to_color)

    def _load_color(self, name: str) -> np.ndarray:
        return read_ppm(self.path / name, self.WIDTH, self.HEIGHT)  # PnmError is a ValueError

    def _load_depth(self, name: str) -> np.ndarray:
        return self.convert_depth(read_pgm16_le(self.path / name, self.WIDTH, self.HEIGHT))
