"""The two corridor edges as one vocabulary: :class:`Side`.

Every module that speaks of the left or the right edge (the detector's stages,
steering, the replay's edge labels) uses this enum instead of the strings
``"left"``/``"right"``.  Its value is the string, so JSON and log lines keep
their words.
"""

from __future__ import annotations

import enum


class Side(str, enum.Enum):
    """A corridor edge, seen from the sensor looking along the corridor."""

    LEFT = "left"
    RIGHT = "right"

    @property
    def index(self) -> int:
        """0 for the left edge, 1 for the right (the order of every (left, right) pair)."""
        return 0 if self is Side.LEFT else 1

    @property
    def sign(self) -> float:
        """Image-column direction from the corridor towards this edge's row: -1 left, +1 right.

        In the paper's frame (X to the left) the floor X of a left edge is positive, so the
        floor-frame sign is ``-sign``."""
        return -1.0 if self is Side.LEFT else 1.0

    @property
    def label(self) -> int:
        """The value of this edge's pixels in an edge map (replay-output.md: 1 left, 2 right)."""
        return self.index + 1

    @property
    def other(self) -> "Side":
        return Side.RIGHT if self is Side.LEFT else Side.LEFT

    def __str__(self) -> str:  # "left", as the JSON and the logs write it
        return self.value


SIDES = (Side.LEFT, Side.RIGHT)
