"""The detector's modes as compositions of the same stages (``detect.mode``).

* ``full`` (default): the paper's steps as proposals, beyond the paper where it
  fails (this frame's floor, chromaticity with brightness, inward root edges,
  guard band, gap bridging, foot points), and the verification in the floor plane
  deciding the corridor;
* ``paper``: the algorithm as published (RGB octree, largest regions, growth on the
  bare Canny map, no bridging, no verification);
* ``depth_only``: the baseline without colour: the side boundaries of the largest
  floor-height region;
* ``color_only``: the baseline without depth: the dominant colour of a window at the
  bottom centre (assumed floor), its region's side boundaries as root edges, then the
  same Canny growth and bridging as ``full``.

Each composition is (stages, finish): the stages run in order, and finish turns the
state into the edge map and lines.
"""

from __future__ import annotations

from kinect_nav.config import DetectConfig
from kinect_nav.detect.stages.balance import ColourBalance
from kinect_nav.detect.stages.bridge import Bridge
from kinect_nav.detect.stages.canny import Canny
from kinect_nav.detect.stages.depth_edges import DepthRegionEdges
from kinect_nav.detect.stages.finish import Finish, ObstacleLookahead
from kinect_nav.detect.stages.floor import FloorPoints, WindowCandidates
from kinect_nav.detect.stages.growth import Growth
from kinect_nav.detect.stages.palette import Palette
from kinect_nav.detect.stages.prepare import Prepare
from kinect_nav.detect.stages.regions import Regions
from kinect_nav.detect.stages.roots import RootEdges
from kinect_nav.detect.stages.verify import Verify


def full(cfg: DetectConfig, width_range: tuple):
    lookahead = ObstacleLookahead(cfg)
    fit = cfg.floor_fit
    stages = [
        ColourBalance(cfg),
        Prepare(),
        FloorPoints(cfg, fit=fit, keep_height=fit and (cfg.foot_points or cfg.verify)),
        Palette(cfg),
        Regions(cfg, pieces=cfg.candidates_in_region),
        RootEdges(cfg, kind="inward" if cfg.inward_search_px > 0 else "paper", split=True),
        Canny(cfg),
        Growth(cfg, inward=cfg.inward_search_px > 0, guard=cfg.guard_px > 0, boundary_sides=cfg.boundary_fill),
        Bridge(cfg, bridging=True, full=True),
    ]
    if cfg.verify and fit:
        stages.append(Verify(cfg, width_range, lookahead))
    return stages, Finish(cfg, max(cfg.edge_band_px, cfg.bridge_tolerance_px), lookahead)


def paper(cfg: DetectConfig, width_range: tuple):
    stages = [
        Prepare(),
        FloorPoints(cfg),
        Palette(cfg, paper=True),
        Regions(cfg, paper=True),
        RootEdges(cfg, kind="paper", split=False),
        Canny(cfg),
        Growth(cfg),
        Bridge(cfg, bridging=False),
    ]
    return stages, Finish(cfg, cfg.bridge_tolerance_px)


def depth_only(cfg: DetectConfig, width_range: tuple):
    return [Prepare(), FloorPoints(cfg), DepthRegionEdges()], \
        Finish(cfg, max(cfg.edge_band_px, cfg.bridge_tolerance_px))


def color_only(cfg: DetectConfig, width_range: tuple):
    stages = [
        Prepare(),
        WindowCandidates(cfg),
        Palette(cfg),
        Regions(cfg),
        RootEdges(cfg, kind="boundary", split=True),
        Canny(cfg),
        Growth(cfg, guard=cfg.guard_px > 0),
        Bridge(cfg, bridging=True),
    ]
    return stages, Finish(cfg, max(cfg.edge_band_px, cfg.bridge_tolerance_px))


COMPOSITIONS = {"full": full, "paper": paper, "depth_only": depth_only, "color_only": color_only}


def compose(cfg: DetectConfig, width_range: tuple):
    """(stages, finish) of ``cfg.mode``."""
    return COMPOSITIONS[cfg.mode](cfg, width_range)
