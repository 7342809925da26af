"""``calibration.yaml``: colour intrinsics, mount, and (raw recordings) the IR camera.

Format: shared/specs/recordings.md.  Keys not present fall back to the given
defaults (the configuration's mount; the layout's default intrinsics).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import yaml

from kinect_nav.config import read_yaml
from kinect_nav.errors import ConfigError
from kinect_nav.geometry import (
    KINECT_COLOR_INTRINSICS,
    KINECT_DEPTH_INTRINSICS,
    KINECT_DEPTH_TO_COLOR,
    TUM_DEFAULT_INTRINSICS,
    Extrinsics,
    Intrinsics,
    Mount,
)


@dataclass(frozen=True)
class Calibration:
    """Everything needed to turn a recorded frame into 3D points in the paper's frame."""

    color: Intrinsics = TUM_DEFAULT_INTRINSICS
    mount: Mount = Mount()
    depth: Optional[Intrinsics] = None            # raw (fakenect) recordings: IR camera
    depth_to_color: Optional[Extrinsics] = None   # raw recordings: P_rgb = R P_ir + t

    def with_mount(self, mount: Mount) -> "Calibration":
        return dataclasses.replace(self, mount=mount)

    def scaled_to(self, width: int, height: int) -> "Calibration":
        """This calibration for a colour image of width x height (the colour intrinsics scaled;
        the IR camera and the extrinsics are unchanged); itself when the size already matches."""
        if (self.color.width, self.color.height) == (width, height):
            return self
        return dataclasses.replace(self, color=self.color.scaled(width, height))

    def to_dict(self, raw: bool | None = None) -> dict:
        c = self.color
        out: dict[str, Any] = {
            "color": {"width": c.width, "height": c.height, "fx": float(c.fx), "fy": float(c.fy),
                      "cx": float(c.cx), "cy": float(c.cy)},
            "mount": {"height_m": float(self.mount.height_m), "tilt_down_deg": float(self.mount.tilt_down_deg),
                      "roll_deg": float(self.mount.roll_deg)},
        }
        raw = (self.depth is not None) if raw is None else raw
        if raw and self.depth is not None:
            d = self.depth
            out["depth"] = {"fx": float(d.fx), "fy": float(d.fy), "cx": float(d.cx), "cy": float(d.cy)}
        if raw and self.depth_to_color is not None:
            out["depth_to_color"] = {
                "rotation": [[float(x) for x in row] for row in self.depth_to_color.rotation],
                "translation_m": [float(x) for x in self.depth_to_color.translation],
            }
        return out


def default_calibration(layout: str, mount: Mount | None = None) -> Calibration:
    """The spec's fallbacks: Kinect v1 defaults for fakenect, 525/319.5/239.5 for TUM."""
    mount = mount or Mount()
    if layout == "fakenect":
        return Calibration(KINECT_COLOR_INTRINSICS, mount, KINECT_DEPTH_INTRINSICS, KINECT_DEPTH_TO_COLOR)
    return Calibration(TUM_DEFAULT_INTRINSICS, mount)


def _num(src: str, key: str, value: Any, positive: bool = False, lo: float | None = None,
         hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(src, key, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(src, key, f"must be positive, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(src, key, f"{value} is out of range [{lo}, {hi}]")
    return float(value)


def _section(src: str, data: dict, name: str) -> dict | None:
    sec = data.get(name)
    if sec is None:
        return None
    if not isinstance(sec, dict):
        raise ConfigError(src, name, f"must be a mapping, got {sec!r}")
    return sec


def _check_keys(src: str, prefix: str, sec: dict, allowed: set[str]) -> None:
    import difflib

    for k in sec:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), sorted(allowed), n=1)
            hint = f" (did you mean '{prefix}.{close[0]}'?)" if close else ""
            raise ConfigError(src, f"{prefix}.{k}", f"unknown key{hint}")


def calibration_from_dict(data: Any, defaults: Calibration, src: str = "<calibration>") -> Calibration:
    if data is None:
        return defaults
    if not isinstance(data, dict):
        raise ConfigError(src, "(top level)", "must be a mapping")
    _check_keys(src, "calibration", data, {"color", "mount", "depth", "depth_to_color"})
    color = defaults.color
    if (sec := _section(src, data, "color")) is not None:
        _check_keys(src, "color", sec, {"width", "height", "fx", "fy", "cx", "cy"})
        vals = {}
        for k in ("width", "height"):
            v = sec.get(k, getattr(color, k))
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise ConfigError(src, f"color.{k}", f"must be a positive integer, got {v!r}")
            vals[k] = v
        for k in ("fx", "fy", "cx", "cy"):
            vals[k] = _num(src, f"color.{k}", sec.get(k, getattr(color, k)), positive=k in ("fx", "fy"))
        color = Intrinsics(**vals)
    mount = defaults.mount
    if (sec := _section(src, data, "mount")) is not None:
        _check_keys(src, "mount", sec, {"height_m", "tilt_down_deg", "roll_deg"})
        mount = Mount(
            height_m=_num(src, "mount.height_m", sec.get("height_m", mount.height_m), positive=True, hi=10.0),
            tilt_down_deg=_num(src, "mount.tilt_down_deg", sec.get("tilt_down_deg", mount.tilt_down_deg),
                               lo=-90.0, hi=90.0),
            roll_deg=_num(src, "mount.roll_deg", sec.get("roll_deg", mount.roll_deg), lo=-90.0, hi=90.0),
        )
    depth = defaults.depth
    if (sec := _section(src, data, "depth")) is not None:
        _check_keys(src, "depth", sec, {"width", "height", "fx", "fy", "cx", "cy"})
        base = depth or KINECT_DEPTH_INTRINSICS
        depth = Intrinsics(int(sec.get("width", base.width)), int(sec.get("height", base.height)),
                           *(_num(src, f"depth.{k}", sec.get(k, getattr(base, k)), positive=k in ("fx", "fy"))
                             for k in ("fx", "fy", "cx", "cy")))
    d2c = defaults.depth_to_color
    if (sec := _section(src, data, "depth_to_color")) is not None:
        _check_keys(src, "depth_to_color", sec, {"rotation", "translation_m"})
        base = d2c or KINECT_DEPTH_TO_COLOR
        try:
            R = np.asarray(sec.get("rotation", base.rotation), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(src, "depth_to_color.rotation", "must be a 3x3 list of numbers") from exc
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise ConfigError(src, "depth_to_color.rotation", f"must be a 3x3 list of numbers, got shape {R.shape}")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
            raise ConfigError(src, "depth_to_color.rotation", "is not a rotation matrix (R R^T != I or det < 0)")
        try:
            t = np.asarray(sec.get("translation_m", base.translation), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(src, "depth_to_color.translation_m", "must be a list of 3 numbers") from exc
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise ConfigError(src, "depth_to_color.translation_m", "must be a list of 3 numbers")
        if np.linalg.norm(t) > 0.5:
            raise ConfigError(src, "depth_to_color.translation_m",
                              f"baseline {np.linalg.norm(t):.3f} m is implausible (metres expected)")
        d2c = Extrinsics.from_arrays(R, t)
    return Calibration(color, mount, depth, d2c)


def load_calibration(path: str | Path, defaults: Calibration) -> Calibration:
    p = Path(path)
    return calibration_from_dict(read_yaml(p), defaults, str(p))


def save_calibration(path: str | Path, calib: Calibration, raw: bool | None = None,
                     header: str = "kinect-nav calibration (shared/specs/recordings.md)") -> None:
    p = Path(path)
    text = f"# {header}\n" + yaml.safe_dump(calib.to_dict(raw=raw), sort_keys=False, default_flow_style=None)
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, p)
