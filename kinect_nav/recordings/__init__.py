"""Recorded RGB-D frames: the TUM and fakenect layouts of shared/specs/recordings.md, and ROS bags
(shared/specs/telemetry.md, :mod:`.rosbag`).

>>> rec = open_recording("path/to/recording")        # layout detected from the files
>>> for frame in rec:                                 # Frame objects, bad ones flagged
...     if not frame.ok: continue

``rec.calibration`` holds the colour intrinsics and the mount (``calibration.yaml``
when present, else the spec's defaults and the given mount); ``rec.problems``
lists every bad frame or index line with its reason.
"""

from __future__ import annotations

from pathlib import Path

from kinect_nav.errors import RecordingError
from kinect_nav.geometry import Mount
from kinect_nav.recordings.calibration import (
    Calibration,
    default_calibration,
    load_calibration,
    save_calibration,
)
from kinect_nav.recordings.frame import Frame
from kinect_nav.recordings.reader import FakenectRecording, Recording, TumRecording
from kinect_nav.recordings.rosbag import BagOptions, BagRecording, is_bag
from kinect_nav.recordings.writer import FakenectWriter, TumWriter

__all__ = [
    "BagOptions", "BagRecording", "Calibration", "Frame", "Recording", "TumRecording", "FakenectRecording", "TumWriter", "FakenectWriter",
    "open_recording", "detect_layout", "default_calibration", "load_calibration", "save_calibration",
]


def detect_layout(path: str | Path) -> str:
    """``"tum"``, ``"fakenect"`` or ``"rosbag"``, from the files present (never the directory name)."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such recording directory")
    if is_bag(p):  # a ROS bag (.bag, .mcap, or a ROS 2 directory with metadata.yaml): rosbag.py
        return "rosbag"
    if not p.is_dir():
        raise RecordingError(f"{p}: is not a directory (a recording is a directory)")
    has_tum = (p / "rgb.txt").is_file()
    has_fakenect = (p / "INDEX.txt").is_file()
    if has_tum and has_fakenect:
        raise RecordingError(f"{p}: has both rgb.txt (TUM) and INDEX.txt (fakenect); cannot tell the layout")
    if has_tum:
        return "tum"
    if has_fakenect:
        return "fakenect"
    raise RecordingError(f"{p}: not a recording: neither rgb.txt (TUM layout) nor INDEX.txt (fakenect layout)")


def open_recording(path: str | Path, mount: Mount | None = None, bag: BagOptions | None = None) -> Recording:
    """Open a recording; ``mount`` is the fallback when calibration.yaml gives none.

    ``bag``: topic overrides and calibration file for a ROS bag (ignored for the other layouts).
    """
    layout = detect_layout(path)
    if layout == "rosbag":
        return BagRecording(Path(path), mount=mount, options=bag)
    cls = TumRecording if layout == "tum" else FakenectRecording
    return cls(Path(path), mount=mount)
