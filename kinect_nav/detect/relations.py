"""How the floor beyond a line compares with the floor before it, as one vocabulary: :class:`Relation`.

The verification (:mod:`kinect_nav.detect.verify`) reads the floor's appearance either side of an
edge line, or of a line inside a pair, and names the relation; the evidence that the floor ends at
an edge and the inner-line rule are keyed by it.  Its value is the string, so logs and debug output
keep their words.
"""

from __future__ import annotations

import enum


class Relation(str, enum.Enum):
    """The appearance relation across a line along the corridor (docs/algorithm.md, "Verification")."""

    SAME = "same"                    # one chromaticity, brightness within 20 %: the same floor
    SHADOW = "shadow"                # 25-80 % as bright, the chromaticity kept: a cast shadow (or a dark grey cover)
    SKY_SHADOW = "sky_shadow"        # as a shadow, bluer: a coloured floor lit by the sky alone
    DIFFERENT = "different"          # another material: chromaticity, brightness or texture
    UNCLEAR = "unclear"              # the sun clipped one side and not the other: nothing to compare
    STRAIGHT_STEP = "straight_step"  # a shadow-like step along a straight unbroken line, inside a pair

    def __str__(self) -> str:
        return self.value
