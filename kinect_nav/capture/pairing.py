"""The colour/depth pairing rule of shared/specs/recordings.md, written once.

**The rule.** A colour image is paired with the depth image nearest to it in
time, if that depth is at most :data:`PAIR_TOLERANCE_S` (20 ms) away; at equal
distance the earlier depth wins.  A colour image with no depth that near has no
depth (the frame is delivered without depth).

Two forms of the same rule:

* :func:`pair_times`: offline, when every timestamp is known (the recording
  readers, fakenect playback from INDEX.txt's recorded TIMEs, ROS bags by
  header stamp);
* :class:`StreamPairer`: online, when images arrive one by one in time order
  per stream (live cameras).  A colour image is released as soon as its
  partner is certain: when a depth at or after it in time has been seen (a
  later depth can only be farther), when the next colour image arrives, or
  when the stream clock passes ``t + min(tolerance, distance to the nearest
  earlier depth)`` (no nearer depth can come any more).

Pure: the standard library only, no threads, no I/O, so that
:mod:`kinect_nav.recordings` imports it without importing the capture backends
(``kinect_nav/capture/__init__.py`` imports nothing heavy at import time).
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass
from typing import Generic, Optional, Sequence, TypeVar

#: colour and depth more than this apart are not a pair (spec: 20 ms)
PAIR_TOLERANCE_S = 0.020

C = TypeVar("C")
D = TypeVar("D")


def nearest(sorted_times: Sequence[float], t: float) -> int:
    """Index of the value nearest to ``t`` in a non-empty sorted sequence (ties: the earlier)."""
    i = bisect.bisect_left(sorted_times, t)
    if i == 0:
        return 0
    if i == len(sorted_times):
        return i - 1
    return i if sorted_times[i] - t < t - sorted_times[i - 1] else i - 1


def partner(sorted_times: Sequence[float], t: float, tolerance_s: float = PAIR_TOLERANCE_S) -> Optional[int]:
    """Index in ``sorted_times`` of the partner of a colour image at ``t``, or None (the rule)."""
    if not sorted_times:
        return None
    j = nearest(sorted_times, t)
    return j if abs(sorted_times[j] - t) <= tolerance_s else None


def pair_times(colour_times: Sequence[float], depth_times: Sequence[float],
               tolerance_s: float = PAIR_TOLERANCE_S) -> list[Optional[int]]:
    """For each colour time, the index into ``depth_times`` of its partner, or None.

    ``depth_times`` may be in any order (indices refer to it as given); among equal
    depth times the first given wins.  Two colour images may share a partner.
    """
    order = sorted(range(len(depth_times)), key=lambda j: depth_times[j])
    sorted_t = [depth_times[j] for j in order]
    out: list[Optional[int]] = []
    for t in colour_times:
        j = partner(sorted_t, t, tolerance_s)
        out.append(order[j] if j is not None else None)
    return out


@dataclass(frozen=True)
class Paired(Generic[C, D]):
    """A colour item released by :class:`StreamPairer` with its depth item and time (or None)."""

    colour: C
    depth: Optional[D]
    depth_time: Optional[float]


def _nearer(t: float, a: float, b: Optional[float]) -> bool:
    """Whether a depth at ``a`` is a better partner for ``t`` than one at ``b`` (ties: the earlier)."""
    if b is None:
        return True
    da, db = abs(a - t), abs(b - t)
    return da < db or (da == db and a < b)


class StreamPairer(Generic[C, D]):
    """The rule online, for two streams each delivered in time order.

    Times are in one clock per pairer (arrival ``time.monotonic()`` for
    libfreenect, the device's timestamps for OpenNI2).  ``colour`` and ``depth``
    take one image each and return the colour images released by it, oldest
    first; ``release_due(now)`` releases a colour image whose partner is certain
    by the stream clock ``now``; ``flush`` releases whatever waits.  The last
    ``keep`` depth images are remembered (two streams read from separate queues
    may run a frame apart).  Not thread-safe: the caller holds its own lock.
    """

    def __init__(self, tolerance_s: float = PAIR_TOLERANCE_S, keep: int = 4):
        self.tolerance_s = tolerance_s
        self._depths: deque[tuple[float, D]] = deque(maxlen=keep)
        self._pending: Optional[tuple[float, C]] = None
        self._best: Optional[tuple[float, D]] = None  # nearest depth so far to the pending colour

    def _release(self) -> list[Paired[C, D]]:
        if self._pending is None:
            return []
        t, item = self._pending
        best = self._best
        self._pending = self._best = None
        if best is not None and abs(best[0] - t) <= self.tolerance_s:
            return [Paired(item, best[1], best[0])]
        return [Paired(item, None, None)]

    def colour(self, t: float, item: C) -> list[Paired[C, D]]:
        """A colour image at ``t``: releases the one waiting, and this one if its partner is certain."""
        out = self._release()
        self._pending = (t, item)
        for d in self._depths:
            if self._best is None or _nearer(t, d[0], self._best[0]):
                self._best = d
        if any(d[0] >= t for d in self._depths):
            out += self._release()
        return out

    def depth(self, t: float, item: D) -> list[Paired[C, D]]:
        """A depth image at ``t``: it may be the waiting colour image's partner, which it then releases."""
        self._depths.append((t, item))
        if self._pending is None:
            return []
        tc = self._pending[0]
        if _nearer(tc, t, None if self._best is None else self._best[0]):
            self._best = (t, item)
        return self._release() if t >= tc else []

    def deadline(self) -> Optional[float]:
        """Stream time from which the waiting colour image's partner is certain (None: none waits)."""
        if self._pending is None:
            return None
        t = self._pending[0]
        gap = abs(t - self._best[0]) if self._best is not None else float("inf")
        return t + min(self.tolerance_s, gap)

    def release_due(self, now: float) -> list[Paired[C, D]]:
        """Release the waiting colour image if ``now`` has reached its :meth:`deadline`."""
        due = self.deadline()
        return self._release() if due is not None and now >= due else []

    def flush(self) -> list[Paired[C, D]]:
        """Release the waiting colour image with the best depth seen (the stream ended or paused)."""
        return self._release()

    def reset(self) -> None:
        """Forget everything (a reopened device)."""
        self._depths.clear()
        self._pending = self._best = None
