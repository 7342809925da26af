"""Corridor edge detection (Qiu & Meng 2015, IEEE-Cyber), one module per stage.

1. :func:`~kinect_nav.detect.points.valid_points`: depth within the trusted range;
2. :func:`~kinect_nav.detect.candidates.corridor_candidates`: points at floor height;
3. :func:`~kinect_nav.detect.octree.octree_quantize`: the dominant colour (reducible octree);
4. :func:`~kinect_nav.detect.regions.candidate_binary_map`;
5. :func:`~kinect_nav.detect.regions.dominant_binary_map`;
6. :func:`~kinect_nav.detect.edges.root_edges`: the edges the two regions share;
7. :func:`~kinect_nav.detect.edges.canny_edges`: Canny of the median-filtered grey image;
8. :func:`~kinect_nav.detect.edges.corresponding_edges`;
9. :func:`~kinect_nav.detect.growth.directional_growth`;
10. :func:`~kinect_nav.detect.bridge.bridge_gaps` (beyond the paper: breaks in the edge);
11. :func:`~kinect_nav.detect.colorspace.quant_channels` (beyond the paper: lighting).

:class:`~kinect_nav.detect.detector.Detector` chains them; docs/algorithm.md explains.
"""

from kinect_nav.detect.detector import Detection, Detector, EdgeSide

__all__ = ["Detector", "Detection", "EdgeSide"]
