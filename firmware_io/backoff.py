"""One back-off rule, used by the motor link (port reopen) and the daemon (camera reopen).

:class:`Backoff` is a value: the first wait and the cap.  The waits double
from ``initial_s`` up to ``max_s``; whoever retries keeps the current wait
(``None`` before the first failure, or after a success) and asks for the next::

    backoff = Backoff(0.5, 5.0)
    wait = backoff.next(None)      # 0.5
    wait = backoff.next(wait)      # 1.0, 2.0, 4.0, 5.0, 5.0, ...
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class Backoff:
    """Waits that double from ``initial_s`` to the cap ``max_s`` (a cap below the first wait is raised to it)."""

    initial_s: float
    max_s: float
    factor: float = 2.0

    def __post_init__(self) -> None:
        if not self.initial_s > 0:
            raise ValueError(f"the first back-off wait must be positive, got {self.initial_s!r}")
        if not self.factor >= 1.0:
            raise ValueError(f"the back-off factor must be at least 1, got {self.factor!r}")
        object.__setattr__(self, "max_s", max(float(self.max_s), float(self.initial_s)))

    def next(self, current: Optional[float]) -> float:
        """The wait after ``current`` (``None``: the first wait)."""
        if current is None:
            return float(self.initial_s)
        return min(float(current) * self.factor, float(self.max_s))
