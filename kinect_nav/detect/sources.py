"""The proposal sources of the verification stage as one vocabulary: :class:`Source`.

Every edge line the verification measures (:class:`kinect_nav.detect.verify.FloorEdge`) says
which stage proposed it.  The stages (:mod:`kinect_nav.detect.stages.verify`), the pair score
(a height step's trust), the debug figures and the replay's pair terms use this enum instead of
the strings.  Its value is the string, so debug output and JSON keep their words.
"""

from __future__ import annotations

import enum


class Source(str, enum.Enum):
    """Which proposal stage made an edge line (docs/algorithm.md, "Proposals")."""

    PAPER = "paper"              # the paper's edges: the bridge stage's lines, with their grown pixels
    FOOT = "foot"                # the line through a row's foot points (the floor's end under its face)
    HEIGHT_STEP = "height_step"  # a side boundary of the floor-height region (depth)
    OVERHEAD = "overhead"        # the floor under the front of flat structure over it (a bench's top)
    SEGMENT = "segment"          # a long Canny segment on the floor (a Hough transform)
    CHROMA = "chroma"            # a long segment of the chromaticity's Canny edges on the floor
    PARALLEL = "parallel"        # a floor line at the remembered width from a clear edge
    MATERIAL = "material"        # a side boundary of the robot's own floor material

    def __str__(self) -> str:  # "paper", as the debug output writes it
        return self.value


#: the pair term (``pair_terms`` key) of a pair one of whose edges the width search found
#: (:attr:`Source.PARALLEL`): its width is the steering's remembered one, not a new measurement
#: (``steering.WidthTrack`` does not count it; replay's debug text names it)
WIDTH_SEARCH_TERM = "width_search"
