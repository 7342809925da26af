"""Counters and the status line of the navigation loop.

:class:`LoopStats` keeps cumulative counters and a window (since the last
status line) of per-frame latencies; :meth:`LoopStats.status_line` renders one
``key=value`` line, no ANSI, which journald shows as it is::

    status fps=29.9 frames=150 detected=97.3% drive=146 stop_low=4 stop_lost=0 stop_fault=0
    latency_p50_ms=18.2 latency_p99_ms=31.0 age_p50_ms=18.0 age_p99_ms=30.2 age_max_ms=33.9
    late=0 period_ms=33.3 rtt_p50_ms=0.41 rtt_p99_ms=1.20 link=up
    reconnects=0 drops=12 bad=0 camera=ok rss_mb=91.4 gc_full=0 gc_max_ms=0.4   (all on one line)

* ``latency_*``: from a frame's capture (``Frame.arrival``) to its command
  (DRIVE or STOP) queued on the motor link, over the window;
* ``age_*``: the same for DRIVEs only: the age of the frame a DRIVE steers by
  when it is handed to the link (whose writer sends it at once);
* ``late``: DRIVEs so far whose frame was older than 1.5 frame periods;
  ``period_ms``: the camera's frame period, measured (the median time per
  frame index between the last frames delivered, from their timestamps);
* ``drops``: frames never processed: overtaken in the source, or in the
  hand-off to the detection thread, by a newer one;
* ``drift_*``: this frame's floor minus the calibrated mount (the detector fits
  the floor on every frame), medians over the window: tilt and roll in degrees,
  height in cm.  A bumped camera shows here; beyond ``detect.mount_drift_deg`` /
  ``mount_drift_m`` the detector already measures on the frame's own floor.
* ``gc_full``, ``gc_max_ms``: the garbage collector's full collections and its
  longest pause (any generation) over the window (:mod:`.gcwatch`): a pause
  stops every thread, so a frame that meets a long one is late.
"""

from __future__ import annotations

import os
import time
from typing import Optional

import numpy as np

from firmware_io.link import LinkStats

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def rss_bytes(pid: Optional[int] = None) -> Optional[int]:
    """Resident set size of ``pid`` (default: this process) from /proc, or None."""
    try:
        with open(f"/proc/{pid or 'self'}/statm", "rb") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        return None


def _fmt(value: Optional[float], digits: int = 1) -> str:
    return "na" if value is None else f"{value:.{digits}f}"


class LoopStats:
    """What the loop counts; the window resets at every status line."""

    def __init__(self) -> None:
        self.started = time.monotonic()
        self.frames = 0            # processed frames (bad ones included)
        self.bad_frames = 0
        self.detected = 0
        self.drives = 0
        self.stops: dict[str, int] = {}
        self.camera_failures = 0
        self.camera_reopens = 0
        self.pipeline_errors = 0
        self.link_errors = 0
        self.reloads = 0
        self.slow_iterations = 0
        self._w_start = self.started
        self._w_frames = 0
        self._w_detected = 0
        self._w_latency: list[float] = []
        self._w_age: list[float] = []
        self._w_drift: list[tuple] = []
        self.late_drives = 0
        self.last_window: dict = {}

    def count_frame(self, detected: bool, bad: bool, drift: Optional[tuple] = None) -> None:
        """One processed frame; ``drift``: its floor's (tilt deg, roll deg, height m) minus the mount."""
        if drift is not None and len(self._w_drift) < 1_000_000:
            self._w_drift.append(tuple(drift))
        self.frames += 1
        self._w_frames += 1
        if bad:
            self.bad_frames += 1
        if detected:
            self.detected += 1
            self._w_detected += 1

    def count_command(self, kind: str, latency_s: Optional[float], late: bool = False) -> None:
        """One command queued: ``kind`` "drive" or a STOP reason's key; ``latency_s`` the age of its
        frame (None for a command not caused by a frame); ``late``: a DRIVE older than 1.5 periods."""
        if kind == "drive":
            self.drives += 1
            self.late_drives += int(late)
        else:
            self.stops[kind] = self.stops.get(kind, 0) + 1
        if latency_s is not None and len(self._w_latency) < 1_000_000:
            self._w_latency.append(latency_s)
            if kind == "drive":
                self._w_age.append(latency_s)

    def window(self, now: Optional[float] = None) -> dict:
        """Figures of the current window (fps, detection %, latency percentiles in ms)."""
        now = time.monotonic() if now is None else now
        span = max(1e-9, now - self._w_start)
        lat = np.asarray(self._w_latency, dtype=np.float64) * 1000.0
        p50, p99 = (np.percentile(lat, [50, 99]).tolist() if lat.size else (None, None))
        age = np.asarray(self._w_age, dtype=np.float64) * 1000.0
        a50, a99 = (np.percentile(age, [50, 99]).tolist() if age.size else (None, None))
        return {
            "fps": self._w_frames / span,
            "detected_pct": (100.0 * self._w_detected / self._w_frames) if self._w_frames else None,
            "latency_p50_ms": p50,
            "latency_p99_ms": p99,
            "age_p50_ms": a50,
            "age_p99_ms": a99,
            "age_max_ms": float(age.max()) if age.size else None,
            "frames": self._w_frames,
            "drift": np.median(np.asarray(self._w_drift, np.float64), axis=0).tolist() if self._w_drift else None,
        }

    def reset_window(self, now: Optional[float] = None) -> None:
        self._w_start = time.monotonic() if now is None else now
        self._w_frames = 0
        self._w_detected = 0
        self._w_latency = []
        self._w_age = []
        self._w_drift = []

    def status_line(self, link_stats: Optional[LinkStats] = None, link_up: Optional[bool] = None,
                    dropped: int = 0, camera: str = "ok", now: Optional[float] = None,
                    period_s: Optional[float] = None, reset: bool = True,
                    gc_window: Optional[tuple] = None) -> str:
        """``gc_window``: (full collections, longest pause in s) of the window (:mod:`.gcwatch`)."""
        w = self.window(now)
        self.last_window = w
        parts = [
            "status",
            f"fps={w['fps']:.1f}",
            f"frames={self.frames}",
            f"detected={_fmt(w['detected_pct'])}%" if w["detected_pct"] is not None else "detected=na",
            f"drive={self.drives}",
            f"stop_low={self.stops.get('low_confidence', 0)}",
            f"stop_lost={self.stops.get('corridor_lost', 0)}",
            f"stop_fault={self.stops.get('sensor_fault', 0)}",
            f"latency_p50_ms={_fmt(w['latency_p50_ms'])}",
            f"latency_p99_ms={_fmt(w['latency_p99_ms'])}",
            f"age_p50_ms={_fmt(w['age_p50_ms'])}",
            f"age_p99_ms={_fmt(w['age_p99_ms'])}",
            f"age_max_ms={_fmt(w['age_max_ms'])}",
            f"late={self.late_drives}",
            f"period_ms={_fmt(None if period_s is None else period_s * 1000.0)}",
            f"drift_tilt_deg={_fmt(None if w['drift'] is None else w['drift'][0], 2)}",
            f"drift_roll_deg={_fmt(None if w['drift'] is None else w['drift'][1], 2)}",
            f"drift_height_cm={_fmt(None if w['drift'] is None else 100.0 * w['drift'][2], 1)}",
        ]
        if link_stats is not None:
            parts += [f"rtt_p50_ms={_fmt(link_stats.rtt_p50_ms, 2)}",
                      f"rtt_p99_ms={_fmt(link_stats.rtt_p99_ms, 2)}"]
        else:
            parts += ["rtt_p50_ms=na", "rtt_p99_ms=na"]
        parts.append(f"link={'up' if link_up else 'down'}")
        parts.append(f"reconnects={link_stats.reconnects if link_stats is not None else 0}")
        parts.append(f"drops={dropped}")
        parts.append(f"bad={self.bad_frames}")
        parts.append(f"camera={camera}")
        rss = rss_bytes()
        parts.append(f"rss_mb={_fmt(None if rss is None else rss / 1048576.0)}")
        if gc_window is not None:
            parts += [f"gc_full={gc_window[0]}", f"gc_max_ms={_fmt(1000.0 * gc_window[1])}"]
        if reset:
            self.reset_window(now)
        return " ".join(parts)

    def short_status(self, link_up: bool, camera: str) -> str:
        """The text for systemd's STATUS= (what `systemctl status` shows)."""
        w = self.last_window or self.window()
        det = "na" if w.get("detected_pct") is None else f"{w['detected_pct']:.0f}%"
        p99 = w.get("latency_p99_ms")
        return (f"{w.get('fps', 0.0):.1f} fps, detected {det}, latency p99 {_fmt(p99)} ms, "
                f"camera {camera}, link {'up' if link_up else 'DOWN (robot stopped)'}")
