"""The garbage collector's pauses in the navigation loop, measured.

CPython's cyclic collector stops every thread while it runs. Its youngest
generations take well under a millisecond. A full (generation 2) collection
walks every container object the process holds: the loaded modules, the
configuration, the detector's per-calibration tables, the telemetry writers.
Timed after a replay of the demo drive, one took 6-20 ms on the reference
machine. A frame that meets one can be late.

:class:`GcWatch` measures every collection through :data:`gc.callbacks`: the
count of full collections and the longest pause of any generation, per status
line window (``gc_full``, ``gc_max_ms``) and since the start. It is there to
tell a late DRIVE caused by the collector from one caused by anything else.

Measured (``benchmarks/soak.py --minutes 3 --fps 30``, docs/daemon.md): the
daemon made no full collection in three minutes at 30 fps, and its longest
pause was 1.3 ms. Freezing the long-lived heap after the warm-up
(:func:`gc.freeze`) was tried and not kept: there was nothing for it to
shorten, and that run had 3 late DRIVEs against 1 without it.

The callback only reads a monotonic clock and adds to counters. It runs in
whichever thread triggered the collection, so the counters are guarded by a
lock that is held for nothing else.
"""

from __future__ import annotations

import gc
import threading
import time
from typing import Optional


class GcWatch:
    """Counts and times the collector's pauses (see the module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._started: Optional[float] = None
        self._installed = False
        self.collections = 0          # all generations, since install()
        self.full = 0                 # generation 2 only
        self.max_pause_s = 0.0
        self._w_full = 0
        self._w_max_s = 0.0

    # ------------------------------------------------------------------ callbacks
    def _callback(self, phase: str, info: dict) -> None:
        now = time.monotonic()
        if phase == "start":
            self._started = now
            return
        started, self._started = self._started, None
        if started is None:
            return
        pause = now - started
        with self._lock:
            self.collections += 1
            if info.get("generation") == 2:
                self.full += 1
                self._w_full += 1
            self.max_pause_s = max(self.max_pause_s, pause)
            self._w_max_s = max(self._w_max_s, pause)

    def install(self) -> "GcWatch":
        if not self._installed:
            gc.callbacks.append(self._callback)
            self._installed = True
        return self

    def remove(self) -> None:
        if self._installed:
            try:
                gc.callbacks.remove(self._callback)
            except ValueError:
                pass
            self._installed = False

    # ------------------------------------------------------------------ the status line
    def window(self, reset: bool = True) -> tuple[int, float]:
        """(full collections, longest pause in s) since the last call that reset."""
        with self._lock:
            got = (self._w_full, self._w_max_s)
            if reset:
                self._w_full, self._w_max_s = 0, 0.0
        return got
