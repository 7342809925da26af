"""The motor link's session state: its counters and the ACK tracker.

* :class:`LinkCounters`: every counter of the link, one field each (the
  meaning of each is in :mod:`firmware_io.link`'s docstring).
* :class:`AckTracker`: sequence numbers (0..255, wrapping), the packets
  waiting for their ACK with their deadlines, and the round trips of the
  ACKed ones.  An ACK within ``ack_timeout_s`` of the send acknowledges the
  packet; a later one is counted in ``late_acks`` and does not undo the miss;
  a deadline that passes is a miss.  ACK result 1 (rejected, e-stop) and 2
  (unknown type) count as acknowledged and in ``rejected``/``unknown_type``.

Neither takes a lock: :class:`~firmware_io.link.MotorLink` calls them with its
own lock held.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Optional

from firmware_io import protocol as P

log = logging.getLogger("firmware_io.link")


def percentile(sorted_values: list[float], p: float) -> Optional[float]:
    """Nearest-rank percentile of an ascending list (None if empty)."""
    if not sorted_values:
        return None
    k = max(1, math.ceil(p / 100.0 * len(sorted_values)))
    return sorted_values[min(k, len(sorted_values)) - 1]


@dataclass
class LinkCounters:
    """The link's cumulative counters (see :mod:`firmware_io.link`)."""

    sent: int = 0
    sent_drive: int = 0
    sent_stop: int = 0
    sent_ping: int = 0
    acknowledged: int = 0
    rejected: int = 0
    unknown_type: int = 0
    missed: int = 0
    late_acks: int = 0
    consecutive_missed: int = 0
    superseded: int = 0
    stale: int = 0
    status_received: int = 0
    reconnects: int = 0
    links_lost: int = 0
    serial_errors: int = 0

    def count_sent(self, message: P.Message, delta: int = 1) -> None:
        """Count ``message`` as sent (``delta`` -1: its write failed after all)."""
        self.sent += delta
        if isinstance(message, P.Drive):
            self.sent_drive += delta
        elif isinstance(message, P.Stop):
            self.sent_stop += delta
        else:
            self.sent_ping += delta

    def copy(self) -> "LinkCounters":
        return dataclasses.replace(self)


@dataclass(frozen=True)
class RttSummary:
    samples: int
    p50_ms: Optional[float]
    p99_ms: Optional[float]
    max_ms: Optional[float]


@dataclass
class _Pending:
    seq: int
    name: str
    sent_at: float


class AckTracker:
    """Sequence numbers, pending ACKs and round trips (see the module docstring)."""

    def __init__(self, counters: LinkCounters, ack_timeout_s: float, rtt_window: int = 10000):
        self.counters = counters
        self.ack_timeout_s = float(ack_timeout_s)
        #: grace before a deadline is expired, so an ACK already received (its arrival
        #: time is what counts) is not misjudged by a writer that woke up late
        self.expiry_grace_s = min(0.005, self.ack_timeout_s / 4)
        self._seq = 0
        self._pending: dict[int, _Pending] = {}
        self._rtts: deque[float] = deque(maxlen=int(rtt_window))
        self._rtt_version = 0
        self._rtt_cache: Optional[tuple[int, RttSummary]] = None
        #: an ACK arrived since the last :meth:`reset` (the connection works)
        self.acked_since_reset = False

    def next_seq(self) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFF
        return seq

    def sent(self, seq: int, message: P.Message, at: float) -> None:
        """``message`` went out as ``seq`` at ``at``: its ACK is now awaited."""
        self._pending[seq] = _Pending(seq, message.NAME, at)

    def unsend(self, seq: int) -> bool:
        """The write of ``seq`` failed: forget it (True if it was pending)."""
        return self._pending.pop(seq, None) is not None

    def is_pending(self, seq: Optional[int]) -> bool:
        return seq is not None and seq in self._pending

    def reset(self) -> None:
        """A new connection: packets still pending on the old one count as missed."""
        self.counters.missed += len(self._pending)
        self._pending.clear()
        self.counters.consecutive_missed = 0
        self.acked_since_reset = False

    def on_ack(self, ack: P.Ack, t: float) -> Optional[int]:
        """Account an ACK that arrived at ``t``; the acknowledged seq, or None (late or unknown)."""
        p = self._pending.pop(ack.acked_seq, None)
        c = self.counters
        if p is None:
            c.late_acks += 1
            log.debug("ACK for seq %d, not pending (late or unknown)", ack.acked_seq)
            return None
        rtt = t - p.sent_at
        if rtt > self.ack_timeout_s:
            self._miss(p, late=True)
            return None
        c.acknowledged += 1
        c.consecutive_missed = 0
        self.acked_since_reset = True
        self._rtts.append(rtt)
        self._rtt_version += 1
        if ack.result == P.AckResult.REJECTED:
            c.rejected += 1
        elif ack.result == P.AckResult.UNKNOWN_TYPE:
            c.unknown_type += 1
            log.warning("controller does not know %s (seq %d)", p.name, p.seq)
        return p.seq

    def expire(self, now: float) -> Optional[float]:
        """Count the deadlines passed by ``now`` as misses; the next deadline, or None."""
        nxt = None
        limit = self.ack_timeout_s + self.expiry_grace_s
        for seq in list(self._pending):
            p = self._pending[seq]
            deadline = p.sent_at + limit
            if now >= deadline:
                del self._pending[seq]
                self._miss(p)
            elif nxt is None or deadline < nxt:
                nxt = deadline
        return nxt

    def _miss(self, p: _Pending, late: bool = False) -> None:
        c = self.counters
        c.missed += 1
        c.consecutive_missed += 1
        if late:
            c.late_acks += 1
        log.debug("no ACK within %.0f ms for %s seq %d%s", self.ack_timeout_s * 1000, p.name, p.seq,
                  " (late ACK)" if late else "")

    def rtt_samples(self) -> tuple[int, Optional[list[float]]]:
        """(version, the samples) when they changed since the summary was cached, else (version, None)."""
        cached = self._rtt_cache
        if cached is not None and cached[0] == self._rtt_version:
            return self._rtt_version, None
        return self._rtt_version, list(self._rtts)

    def cached_rtt(self) -> RttSummary:
        assert self._rtt_cache is not None
        return self._rtt_cache[1]

    def store_rtt(self, version: int, summary: RttSummary) -> None:
        if version == self._rtt_version:
            self._rtt_cache = (version, summary)

    @staticmethod
    def summarise(rtts: list[float]) -> RttSummary:
        """Percentiles of round trips in seconds, as milliseconds (sorts ``rtts`` in place)."""
        rtts.sort()
        if not rtts:
            return RttSummary(0, None, None, None)
        return RttSummary(len(rtts), percentile(rtts, 50) * 1000.0, percentile(rtts, 99) * 1000.0,
                          rtts[-1] * 1000.0)
