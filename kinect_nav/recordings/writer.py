"""Writers for both layouts.  Every image is written atomically (temporary file,
then rename) and its index line is appended (and flushed) only after the image
is in place, so a recording interrupted at any moment reads back intact."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from kinect_nav.errors import RecordingError
from kinect_nav.recordings.calibration import Calibration, save_calibration
from kinect_nav.recordings.pnm import write_pgm16_le, write_ppm
from kinect_nav.recordings.reader import pack_tilt_state


def _prepare(outdir: Path, markers: tuple[str, ...]) -> None:
    outdir.mkdir(parents=True, exist_ok=True)
    for m in markers:
        if (outdir / m).exists():
            raise RecordingError(f"{outdir}: already holds a recording ({m}); choose an empty directory")


def _atomic_png(path: Path, img: np.ndarray) -> None:
    tmp = path.with_name(f".{path.stem}.tmp.png")
    if not cv2.imwrite(str(tmp), img):
        raise RecordingError(f"{path}: could not write image")
    os.replace(tmp, path)


class _IndexFile:
    def __init__(self, path: Path, header: str = ""):
        self._f = open(path, "a", encoding="utf-8")
        if header:
            self._f.write(header)
            self._f.flush()

    def add(self, line: str) -> None:
        self._f.write(line + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class TumWriter:
    """Writes the TUM RGB-D layout with calibration.yaml (and accelerometer.txt)."""

    def __init__(self, outdir: str | Path, calibration: Calibration, accelerometer: bool = True):
        self.path = Path(outdir)
        _prepare(self.path, ("rgb.txt", "INDEX.txt"))
        (self.path / "rgb").mkdir(exist_ok=True)
        (self.path / "depth").mkdir(exist_ok=True)
        self.calibration = calibration
        save_calibration(self.path / "calibration.yaml", calibration, raw=False,
                         header="kinect-nav calibration: colour intrinsics (depth registered to colour) and mount")
        hdr = "# {kind} images\n# file: '{name}'\n# timestamp filename\n"
        self._rgb = _IndexFile(self.path / "rgb.txt", hdr.format(kind="color", name="rgb.txt"))
        self._depth = _IndexFile(self.path / "depth.txt", hdr.format(kind="depth", name="depth.txt"))
        self._accel = None
        if accelerometer:
            self._accel = _IndexFile(self.path / "accelerometer.txt",
                                     "# accelerometer data\n# file: 'accelerometer.txt'\n# timestamp ax ay az\n")
        self.count = 0

    def write(self, color_rgb: np.ndarray, depth_m: Optional[np.ndarray], timestamp: float,
              accel: Optional[tuple[float, float, float]] = None) -> None:
        c = self.calibration.color
        if color_rgb.shape != (c.height, c.width, 3):
            raise RecordingError(f"colour frame {color_rgb.shape} does not match the calibration "
                                 f"{c.width}x{c.height}")
        name = f"{timestamp:.6f}.png"
        _atomic_png(self.path / "rgb" / name, cv2.cvtColor(np.ascontiguousarray(color_rgb), cv2.COLOR_RGB2BGR))
        self._rgb.add(f"{timestamp:.6f} rgb/{name}")
        if depth_m is not None:
            d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
            d16 = np.clip(np.rint(d * 5000.0), 0, 65535).astype(np.uint16)
            _atomic_png(self.path / "depth" / name, d16)
            self._depth.add(f"{timestamp:.6f} depth/{name}")
        if accel is not None and self._accel is not None:
            self._accel.add(f"{timestamp:.6f} {accel[0]:.6f} {accel[1]:.6f} {accel[2]:.6f}")
        self.count += 1

    def close(self) -> None:
        for f in (self._rgb, self._depth, self._accel):
            if f is not None:
                f.close()

    def __enter__(self) -> "TumWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FakenectWriter:
    """Writes the fakenect layout: raw colour, raw IR-frame disparity, tilt-state dumps.

    ``write`` takes the depth as libfreenect delivers it (11-bit raw disparity in
    the IR camera's pixel grid).  Depth is written before colour, with the same
    TIME, so that fakenect playback delivers the pair depth first.
    """

    def __init__(self, outdir: str | Path, calibration: Optional[Calibration] = None):
        self.path = Path(outdir)
        _prepare(self.path, ("INDEX.txt", "rgb.txt"))
        if calibration is not None:
            save_calibration(self.path / "calibration.yaml", calibration, raw=True,
                             header="kinect-nav calibration: colour and IR intrinsics, depth_to_color, mount")
        self._index = _IndexFile(self.path / "INDEX.txt")
        self.count = 0

    def write(self, color_rgb: np.ndarray, raw_depth: Optional[np.ndarray], timestamp: float,
              sensor_stamp: int = 0, accel: Optional[tuple[float, float, float]] = None,
              tilt_angle_raw: int = 0, depth_timestamp: Optional[float] = None) -> None:
        stamp = int(sensor_stamp) & 0xFFFFFFFF
        if accel is not None:
            name = f"a-{timestamp:f}-{stamp}.dump"
            tmp = self.path / f".{name}.tmp"
            tmp.write_bytes(pack_tilt_state(accel, tilt_angle_raw))
            os.replace(tmp, self.path / name)
            self._index.add(name)
        if raw_depth is not None:
            dt = timestamp if depth_timestamp is None else depth_timestamp
            name = f"d-{dt:f}-{stamp}.pgm"
            write_pgm16_le(self.path / name, np.asarray(raw_depth, dtype=np.uint16))
            self._index.add(name)
        name = f"r-{timestamp:f}-{stamp}.ppm"
        write_ppm(self.path / name, color_rgb)
        self._index.add(name)
        self.count += 1

    def close(self) -> None:
        self._index.close()

    def __enter__(self) -> "FakenectWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
