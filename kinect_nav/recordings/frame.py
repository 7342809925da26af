"""The frame every source yields (recording readers and live capture alike)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass(eq=False)
class Frame:
    """One colour frame with its registered depth.

    * ``color``: (H, W, 3) uint8, RGB channel order.
    * ``depth``: (H, W) float32 metres along the optical axis, registered to the
      colour image, 0 = no reading; ``None`` when the colour frame has no depth
      partner.
    * ``accel``: (ax, ay, az) m/s^2 from the Kinect's accelerometer, if recorded.
    * ``error``: set (and ``color``/``depth`` None) for a bad frame: the reason.
      Bad frames are yielded so that frame indices stay those of the recording;
      consumers count and skip them.
    """

    index: int
    timestamp: float
    color: Optional[np.ndarray] = None
    depth: Optional[np.ndarray] = None
    accel: Optional[tuple[float, float, float]] = None
    error: Optional[str] = None
    depth_timestamp: Optional[float] = None
    source: str = ""
    arrival: float = field(default=0.0)  # time.monotonic() when the frame reached the process (live capture)

    @property
    def ok(self) -> bool:
        return self.error is None

    @staticmethod
    def bad(index: int, timestamp: float, reason: str, source: str = "") -> "Frame":
        return Frame(index=index, timestamp=timestamp, error=reason, source=source)
