"""The verification stage: proposals measured on the floor, pairs scored as corridors."""

import dataclasses
import json
import math

import numpy as np
import pytest

from kinect_nav.config import load_config
from kinect_nav.detect import Detector
from kinect_nav.detect.bridge import ImageLine
from kinect_nav.detect.simple_scene import SimpleScene, render
from kinect_nav.detect.verify import (MIXED_FLOOR_CAP, THIN_EVIDENCE, FloorEdge, FloorMaps, MaterialReads,
                                      _inner_relation, _inner_strips, _material_split, _one_material, _read,
                                      _strips_alike,
                                      appearance_relation, choose_pair, effective_mount, floor_edge, local_texture,
                                      mount_drift, rival_margin, same_material, score_pair, UNCLEAR_EVIDENCE,
                                      HEIGHT_STEP_TRUST, INNER_MATERIAL, INNER_STRAIGHT_STEP, SHADOW_EVIDENCE)
from kinect_nav.detect.sources import Source
from kinect_nav.evaluate import edge_match_counts
from kinect_nav.geometry import Mount, pixels_to_floor, world_to_pixel
from kinect_nav.recordings import default_calibration
from kinect_nav.steering import Steering

CAL = default_calibration("tum")
WIDTHS = (0.4, 1.6)


def _estimate(scene, mount=Mount(), sets=()):
    cfg = load_config(None, list(sets))
    cal = CAL.with_mount(mount)
    rgb, depth, truth = render(scene, cal.color, mount)
    det = Detector(cfg.detect, cal, WIDTHS).detect(rgb, depth, debug=True)
    est = Steering(cfg.steering, cal).measure(det)
    tp, n_p, tt, n_t = edge_match_counts(det.edges, truth)
    return det, est, tp / max(n_p, 1), tt / max(n_t, 1)


FOIL = SimpleScene(foil_m=0.35, stem_spacing_m=0.4, floor_rgb=(150, 150, 150))


@pytest.mark.parametrize("scene", [FOIL, dataclasses.replace(FOIL, heading_rad=0.2, offset_m=0.1),
                                   dataclasses.replace(FOIL, foil_rgb=(25, 25, 28), heading_rad=-0.1)])
def test_a_path_on_foil_at_the_same_height_is_found_by_its_material_edge(scene):
    """White (or black) ground foil at path height with stems standing on it: no height step
    marks the path's edge, only the change of material; the stems are vertical structure."""
    det, est, precision, recall = _estimate(scene)
    assert est.detected, est.reason
    assert abs(math.degrees(est.heading_rad - scene.heading_rad)) < 1.0
    assert abs(est.offset_m - scene.offset_m) < 0.03
    assert precision > 0.9 and recall > 0.9
    assert det.score > 0.5


@pytest.mark.parametrize("lighter", [1.15, 1.22])
def test_a_cover_a_little_lighter_than_the_path_is_not_the_path(lighter):
    """A cover of the path's own chromaticity, 15-22 % lighter (a white mat beside grey concrete in
    diffuse light), within the 20 % that 'same' allows for light changing across a path: brighter
    beyond a line along the corridor is another material (a shadow only darkens), so the corridor
    is the path, not the path with the cover on both sides (1.4 m)."""
    floor = (150, 130, 110)
    scene = SimpleScene(width_m=0.8, heading_rad=0.05, offset_m=0.05, foil_m=0.3,
                        floor_rgb=floor, foil_rgb=tuple(int(round(c * lighter)) for c in floor))
    det, est, precision, recall = _estimate(scene)
    assert est.detected, est.reason
    assert est.width_m == pytest.approx(0.8, abs=0.05)
    assert abs(est.offset_m - scene.offset_m) < 0.03 and recall > 0.8


def test_without_verification_the_foil_scene_is_not_steered_right():
    """The same scene through the paper's steps alone: the edges are not the path's (the
    verification is what finds them; this keeps the test above from passing trivially)."""
    det, est, precision, recall = _estimate(FOIL, sets=["detect.verify=false"])
    assert not (est.detected and abs(est.offset_m) < 0.03 and recall > 0.9)


def test_appearance_keeps_brightness_and_models_shadows():
    grey = np.full((20, 3), 120, np.uint8)
    assert appearance_relation(grey, grey + 5) == "same"
    assert appearance_relation(grey, np.full((20, 3), 230, np.uint8)) == "different"   # white foil
    assert appearance_relation(grey, np.full((20, 3), 15, np.uint8)) == "different"    # black foil
    assert appearance_relation(grey, (grey * 0.5).astype(np.uint8)) == "shadow"        # a cast shadow
    green = np.tile(np.array([[60, 120, 40]], np.uint8), (20, 1))
    assert appearance_relation(grey, green) == "different"


def test_where_the_sun_clipped_one_side_only_the_relation_is_unclear():
    """A soil path half in noon sun: the clipped half has lost its chromaticity and texture, so beside
    the shaded half it is neither 'same' nor 'different'; where both sides are clipped, or neither,
    the relation is read as before."""
    soil = np.tile(np.array([[190, 160, 130]], np.uint8), (20, 1))
    clipped = np.full((20, 3), 252, np.uint8)
    assert appearance_relation(soil, clipped) == "unclear"
    assert appearance_relation(soil, clipped, edge=True) == "unclear"
    assert appearance_relation(clipped, soil) == "unclear"
    assert appearance_relation(clipped, clipped - 2) == "same"
    assert appearance_relation(soil, np.full((20, 3), 230, np.uint8)) == "different"   # white, not clipped


def test_the_corridors_own_floor_in_the_sun_beyond_a_shadows_edge_is_a_shadow_not_another_material():
    """The shadow model read the other way round: beyond a line along the path, the same floor 1.25-4
    times brighter (one chromaticity, its texture within SAMPLE_TEXTURE_RATIO) is the path in the
    sun beside its own shade, 'shadow' at an edge.  A light cover (a white mat: smooth beside
    textured gravel), a brighter floor of another colour, a step brighter than any shadow, and one
    read inside a pair rather than at an edge stay as they were."""
    rng = np.random.default_rng(5)
    grain = rng.normal(0.0, 1.0, (40, 1))
    shade = np.clip(np.array([[70, 68, 66]]) * (1.0 + 0.2 * grain), 0, 255).astype(np.uint8)
    sun = np.clip(np.array([[140, 136, 132]]) * (1.0 + 0.3 * grain), 0, 255).astype(np.uint8)

    def tex(x, t):
        return np.concatenate([x.astype(np.float32), np.full((x.shape[0], 1), t, np.float32)], axis=1)

    # the gravel's grain: its contrast a little higher in the sun (0.3 against 0.2)
    assert appearance_relation(tex(shade, 0.2), tex(sun, 0.3), edge=True) == "shadow"
    assert appearance_relation(tex(shade, 0.2), tex(sun, 0.3)) == "different"      # not at an edge
    # a smooth white mat beside the shaded gravel: its texture is another surface's
    assert appearance_relation(tex(shade, 0.2), tex(sun, 0.02), edge=True) == "different"
    # brighter than a shadow ever makes it, or brighter and of another colour
    dark = np.clip(np.array([[40, 39, 38]]) * (1.0 + 0.2 * grain), 0, 255).astype(np.uint8)
    bright = np.clip(dark.astype(np.float32) * 4.5, 0, 240).astype(np.uint8)
    assert appearance_relation(tex(dark, 0.2), tex(bright, 0.2), edge=True) == "different"
    assert appearance_relation(tex(dark, 0.2), tex((dark * 3).astype(np.uint8), 0.2), edge=True) == "shadow"
    ochre = np.clip(np.array([[170, 135, 90]]) * (1.0 + 0.3 * grain), 0, 255).astype(np.uint8)
    assert appearance_relation(tex(shade, 0.2), tex(ochre, 0.3), edge=True) == "different"
    # the darker side beyond (the ordinary shadow) is read as before
    assert appearance_relation(tex(sun, 0.3), tex(shade, 0.2), edge=True) == "shadow"


def _maps(scene=SimpleScene(), mount=Mount()):
    rgb, depth, _ = render(scene, CAL.color, mount)
    height = np.zeros(depth.shape, np.float32)
    valid = depth > 0
    from kinect_nav.geometry import world_heights
    height = world_heights(depth, CAL.color, mount) + np.float32(mount.height_m)
    canny = np.zeros(depth.shape, np.uint8)
    return FloorMaps(height, valid, rgb, canny, 0, 1, CAL.color, mount), depth


def _line_through_floor(x0, slope, mount=Mount(), y=(1.2, 3.5)):
    """The image line of the floor line X = x0 + slope * Y."""
    Y = np.array(y)
    P = np.stack([x0 + slope * Y, Y, np.full(2, -mount.height_m)], axis=1)
    u, v, _ = world_to_pixel(P, CAL.color, mount)
    a = (u[0] - u[1]) / (v[0] - v[1])
    return ImageLine(float(a), float(u[0] - a * v[0]), 100, 100, int(min(v)), int(max(v)), 0.5)


def test_floor_edge_recovers_the_floor_line_and_rejects_a_line_up_a_row():
    maps, _ = _maps()
    horizon = lambda u: 240.0  # noqa: E731  (level mount, cy 239.5)
    fe = floor_edge(_line_through_floor(0.45, 0.0), "test", maps, horizon, 0.06)
    assert fe is not None and fe.on_floor[0] > 0.9
    assert fe.x0 == pytest.approx(0.45, abs=0.01) and fe.slope == pytest.approx(0.0, abs=0.01)
    # a line on the left row's wall (X = 0.45 is the wall; a line 0.3 m up it)
    up = _line_through_floor(0.6, 0.0)   # on the floor this is beyond the wall: its pixels see the wall
    fe_up = floor_edge(up, "test", maps, horizon, 0.06)
    assert fe_up is None or max(fe_up.on_floor) < 0.3


def _edge(x0, slope=0.0, on=1.0):
    line = ImageLine(0.0, 0.0, 50, 50, 250, 470, 0.5)
    return FloorEdge(line, Source.SEGMENT, x0, slope, 1.0, 4.0, (on, on), 20, 1.0)


def test_pairs_must_be_parallel_wide_enough_and_hold_the_sensor():
    maps, _ = _maps()
    kw = dict(width_range=WIDTHS, max_angle_deg=5.0, block_height_m=0.05)
    assert score_pair(_edge(0.45), _edge(-0.45), maps, [], **kw).score > 0.5
    assert score_pair(_edge(0.45, 0.0), _edge(-0.45, math.tan(math.radians(12))), maps, [], **kw) is None
    assert score_pair(_edge(0.15), _edge(-0.15), maps, [], **kw) is None            # 0.3 m: too narrow
    assert score_pair(_edge(-0.5), _edge(-1.4), maps, [], **kw) is None             # the sensor is not in it


def test_a_rival_corridor_that_steers_differently_takes_the_margin():
    maps, _ = _maps(SimpleScene(width_m=1.8))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05, min_on_floor=0.5)
    slope = math.tan(math.radians(3.0))
    alone = choose_pair([_edge(0.45), _edge(-0.45)], maps, **kw)
    # a second, equally good pair, turned 3 degrees and 10 cm to one side, sharing no edge with the
    # first (only the two pairs are parallel enough to be corridors); both lie on the open floor
    # between the rows, so neither has a row's face inside it (which the material split would read)
    both = choose_pair([_edge(0.45), _edge(-0.45), _edge(0.50, slope), _edge(-0.30, slope)], maps, **kw)
    assert alone is not None and both is not None
    assert both[2].score < 0.5 * alone[2].score
    assert "rival" in both[2].terms
    # a pair sharing an edge with the best one, whose other edge has the corridor's own floor
    # beyond it (a seam, a leaf line): it costs the best pair almost nothing
    maps9, _ = _maps(SimpleScene(width_m=0.9))      # the rows stand at +-0.45 m
    true = choose_pair([_edge(0.45), _edge(-0.45)], maps9, **kw)
    nested = choose_pair([_edge(0.45), _edge(-0.45), _edge(-0.25)], maps9, **kw)
    assert true is not None and true[2].score > 0.5
    assert nested is not None and nested[2].score >= 0.9 * true[2].score
    assert nested[0].x0 == 0.45 and nested[1].x0 == -0.45


@pytest.mark.parametrize("true_mount", [Mount(0.55, 4.0, -2.0), Mount(0.45, 14.0, 3.0)])
def test_mount_drift_is_measured_and_the_frame_floor_used(true_mount):
    """The camera was bumped: the calibration says level at 0.5 m, the floor says otherwise."""
    calibrated = Mount()
    # the true floor in the calibrated mount's paper frame: three floor points, seen through the truth
    u = np.array([100.0, 500.0, 320.0])
    v = np.array([400.0, 420.0, 300.0])
    X, Y, ok = pixels_to_floor(u, v, CAL.color, true_mount)
    assert ok.all()
    # the same rays in the calibrated frame, at the true depths
    Pt = np.stack([X, Y, np.full(3, -true_mount.height_m)], axis=1)
    cam = Pt @ true_mount.camera_to_world()          # camera frame
    Pc = cam @ calibrated.camera_to_world().T        # paper frame of the calibrated mount
    A = np.stack([Pc[:, 0], Pc[:, 1], np.ones(3)], axis=1)
    plane = np.linalg.solve(A, Pc[:, 2])
    m = effective_mount(tuple(plane), calibrated)
    assert m.height_m == pytest.approx(true_mount.height_m, abs=1e-6)
    assert m.tilt_down_deg == pytest.approx(true_mount.tilt_down_deg, abs=1e-6)
    assert m.roll_deg == pytest.approx(true_mount.roll_deg, abs=1e-6)
    d = mount_drift(tuple(plane), calibrated)
    assert d[0] == pytest.approx(true_mount.tilt_down_deg) and d[2] == pytest.approx(true_mount.height_m - 0.5)


def test_a_bumped_camera_still_steers_right():
    """Calibrated level, truly tilted 6 deg down and rolled 3 deg: the per-frame floor is used."""
    true_mount = Mount(0.5, 6.0, 3.0)
    cfg = load_config(None, [])
    scene = SimpleScene(heading_rad=0.1, offset_m=0.08)
    rgb, depth, _ = render(scene, CAL.color, true_mount)
    det = Detector(cfg.detect, CAL.with_mount(Mount()), WIDTHS).detect(rgb, depth)
    est = Steering(cfg.steering, CAL.with_mount(Mount())).measure(det)
    assert det.mount_drift is not None and abs(det.mount_drift[0] - 6.0) < 1.0
    assert est.detected
    assert abs(math.degrees(est.heading_rad - 0.1)) < 1.5 and abs(est.offset_m - 0.08) < 0.04


def test_proposals_of_one_edge_each_are_one_corridor_steered_by_the_inner_edges():
    """Two proposals 8 cm apart on each side (the path's edge and the foil strip's far side, a row's
    foot and the leaf line beside it) verify alike: they are one corridor with uncertain edges,
    not rival corridors. The frame is detected, on the innermost edges, whatever order the
    proposals come in, so the steer keeps clear of every line."""
    maps, _ = _maps(SimpleScene(width_m=0.9, foil_m=0.08, foil_rgb=(120, 110, 100)))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05, min_on_floor=0.5)
    alone = choose_pair([_edge(0.45), _edge(-0.45)], maps, **kw)
    for edges in ([_edge(0.53), _edge(-0.53), _edge(0.45), _edge(-0.45)],
                  [_edge(0.45), _edge(-0.53), _edge(0.53), _edge(-0.45)]):
        both = choose_pair(edges, maps, **kw)
        assert alone is not None and both is not None
        assert "rival" not in both[2].terms and both[2].terms.get("ambiguous", 0) >= 1
        assert both[2].score >= 0.9 * alone[2].score
        assert (both[0].x0, both[1].x0) == (0.45, -0.45)
    # a pair 20 cm to the side is another corridor: that is a rival, not an ambiguity
    maps13, _ = _maps(SimpleScene(width_m=1.3))
    slope = math.tan(math.radians(3.0))
    far = choose_pair([_edge(0.45), _edge(-0.45), _edge(0.62, slope), _edge(-0.25, slope)], maps13, **kw)
    assert far is not None and "ambiguous" not in far[2].terms and "rival" in far[2].terms


def _short_fit(x_at, y_at, dangle_deg, y_lo, y_hi):
    """An edge line through (x_at, y_at) on the floor, turned dangle_deg, seen from y_lo to y_hi."""
    slope = math.tan(math.radians(dangle_deg))
    return dataclasses.replace(_edge(x_at - slope * y_at, slope), y_lo=y_lo, y_hi=y_hi)


def test_a_second_fit_of_the_same_edge_line_is_no_rival():
    """A short line of foot points along one row's foot, 3 degrees off the long line of the same
    foot and crossing it, pairs with the other edge too. Extrapolated to the sensor the two fits
    part by 16 cm, so their centre lines differ by 8 cm: a rival by the centre lines alone, which
    took away the margin of frames of the easiest rows. Over the floor where both are seen they
    are one line, so the pair keeps its score. A line running beside the edge 9 cm off all along,
    without crossing it, is another boundary, and still rivals."""
    from kinect_nav.detect.verify import _refits_of_its_edges, _steers_differently

    left, right = _edge(0.45), _edge(-0.45)
    refit = _short_fit(-0.45, 3.0, 3.0, 2.5, 3.5)            # crosses the right edge 3 m ahead
    beside = _short_fit(-0.54, 3.0, 1.0, 1.5, 4.0)           # 9 cm out along all of it
    assert _steers_differently((left, right), (left, refit))
    assert _refits_of_its_edges((left, right), (left, refit))
    assert not _refits_of_its_edges((left, right), (left, beside))
    assert not _refits_of_its_edges((left, right), (left, _short_fit(-0.45, 3.0, 3.0, 2.8, 3.2)))  # 0.4 m: too short
    assert not _refits_of_its_edges((left, right), (left, _short_fit(-0.45, 3.0, 8.0, 2.5, 3.5)))  # 8 degrees off
    maps, _ = _maps(SimpleScene(width_m=0.9))
    kw = dict(width_range=WIDTHS, max_angle_deg=5.0, block_height_m=0.05, min_on_floor=0.5)
    alone = choose_pair([left, right], maps, **kw)
    both = choose_pair([left, right, refit], maps, **kw)
    assert alone is not None and both is not None
    assert "rival" not in both[2].terms
    assert both[2].score == pytest.approx(alone[2].score)
    assert (both[0], both[1]) == (left, right)


def _patch(rgb, n=40, seed=0):
    rng = np.random.default_rng(seed)
    return np.clip(np.array(rgb, np.float64) + rng.normal(0.0, 2.0, (n, 3)), 0, 255).astype(np.uint8)


def test_a_sky_lit_shadow_on_a_coloured_path_is_a_shadow_not_a_cover():
    """Under a low sun a row's shadow on a red brick path is lit by the sky alone: 30-40 % darker
    and bluer (the colours of round 41's rand9173_003). The straight border of that shadow is not
    where the path ends. A black mat beside the same path is darker still and grey, so it is another
    material. Beside a grey path, a darker, slightly bluer strip (black foil) is still 'different':
    there the sky's shift cannot tell a shadow from a dark cover."""
    from kinect_nav.detect.verify import appearance_relation, same_material

    brick, brick_shade, mat = _patch((161, 112, 95)), _patch((100, 77, 73), seed=1), _patch((53, 50, 55), seed=2)
    assert appearance_relation(brick, brick_shade, edge=True) == "sky_shadow"
    assert appearance_relation(brick, mat, edge=True) == "different"
    ref = np.median(brick.astype(np.float32), axis=0)
    assert same_material(brick_shade, ref).mean() > 0.9
    assert same_material(mat, ref).mean() < 0.1
    concrete, foil = _patch((150, 148, 140), seed=3), _patch((66, 68, 76), seed=4)
    assert appearance_relation(concrete, foil, edge=True) == "different"
    assert same_material(foil, np.median(concrete.astype(np.float32), axis=0)).mean() < 0.1


def test_every_relation_beyond_an_edge_has_its_evidence():
    """The relations are one vocabulary (detect/relations.py): every one that the floor beyond an
    edge can be read as has an evidence weight, and the straight step exists only inside a pair."""
    from kinect_nav.detect.relations import Relation
    from kinect_nav.detect.verify import _EVIDENCE, _INNER_KEEPS, appearance_relation

    assert set(_EVIDENCE) == set(Relation) - {Relation.STRAIGHT_STEP}
    assert set(_INNER_KEEPS) <= set(Relation)
    rel = appearance_relation(_patch((150, 148, 140)), _patch((150, 148, 140), seed=5), edge=True)
    assert rel is Relation.SAME and rel == "same" and str(rel) == "same"


def test_a_thin_line_lying_on_the_path_is_not_its_edge():
    """A painted strip (or a hose) along the path: just beyond its near side the material
    differs, as beyond an edge, but 20-40 cm out the corridor's own floor comes back with
    nothing standing on it, so the line is not the floor's end on that side."""
    maps, _ = _maps(SimpleScene(width_m=1.5))   # the rows stand at +-0.75 m
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    colour = maps.colour.copy()
    # a 12 cm orange strip on the floor from X = 0.30 to 0.42 m, 1.2 to 4 m ahead
    near = world_to_pixel(np.array([[0.30, 1.2, -0.5], [0.30, 4.0, -0.5]]), CAL.color, Mount())
    far = world_to_pixel(np.array([[0.42, 1.2, -0.5], [0.42, 4.0, -0.5]]), CAL.color, Mount())
    (un, vn, _), (uf, _, _) = near, far
    for k in range(int(vn[1]), int(vn[0]) + 1):
        t = (k - vn[1]) / max(vn[0] - vn[1], 1)
        c_near, c_far = un[1] + t * (un[0] - un[1]), uf[1] + t * (uf[0] - uf[1])
        colour[k, int(c_far):int(c_near) + 1] = (230, 120, 30)
    strip = dataclasses.replace(maps, colour=colour)
    real = score_pair(_edge(0.75), _edge(-0.75), strip, [], **kw)
    on_strip = score_pair(_edge(0.29), _edge(-0.75), strip, [], **kw)
    assert real is not None and on_strip is not None
    assert on_strip.terms["outside"][0] < 0.5 <= real.terms["outside"][0]


@pytest.mark.parametrize("lighter", [1.15, 1.22])
def test_a_wide_lighter_cover_beside_the_path_is_not_the_path_coming_back(lighter):
    """White foil 15-22 % lighter than the concrete (diffuse light), 0.6 m wide with nothing standing
    on it: 20-40 cm beyond the edge is still the foil.  Brighter beyond a line along the corridor is
    another material there as at the edge, so the far strip does not read as the corridor's own floor
    coming back (that read made a 'thin line on the path' of the foil's edge: outside 0.2)."""
    floor = (150, 150, 150)
    maps, _ = _maps(SimpleScene(width_m=0.8, foil_m=0.6, floor_rgb=floor, noise=0.0,
                                foil_rgb=tuple(int(round(c * lighter)) for c in floor)))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    ps = score_pair(_edge(0.4), _edge(-0.4), maps, [], **kw)
    assert ps is not None
    assert min(ps.terms["outside"]) >= 0.9


def _shaded_path_beside_foil(shade: float, foil_gain: float):
    """Maps of a 0.8 m grey path with white foil 0.6 m wide beside it at path height: the path's
    brightness falls off as a parabola toward its edges (by ``shade`` at them: the rows' shade),
    the foil is ``foil_gain`` times the path's middle."""
    centre = 150.0
    maps, depth = _maps(SimpleScene(width_m=0.8, foil_m=0.6, floor_rgb=(150, 150, 150), noise=0.0,
                                    foil_rgb=(round(centre * foil_gain),) * 3))
    # each floor pixel's lateral X (+X left): depth Z at column u lies (cx - u) Z / fx to the left
    h, w = depth.shape
    u = np.arange(w)[None, :].astype(np.float64)
    X = (CAL.color.cx - u) * depth / CAL.color.fx
    on_path = (depth > 0) & (np.abs(X) < 0.4) & (maps.height < 0.02)
    gain = np.where(on_path, 1.0 - shade * (X / 0.4) ** 2, 1.0)
    colour = np.clip(maps.colour.astype(np.float64) * gain[..., None], 0, 255).astype(np.uint8)
    return dataclasses.replace(maps, colour=colour)


def test_a_cover_lighter_than_the_shaded_path_beside_it_is_another_material():
    """White foil only 5-9 % lighter than the path's median, beside a path its rows' shade darkens
    by 12 % toward them: carried on to the edge, the light's trend across the path says what the
    path would be there, and the foil is 15-20 % lighter than that: another material, on each side
    (read against the median alone, 'same', and the true pair got no outside evidence)."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    shaded = score_pair(_edge(0.4), _edge(-0.4), _shaded_path_beside_foil(0.12, 1.05), [], **kw)
    assert shaded is not None and min(shaded.terms["outside"]) >= 0.9
    # an evenly lit path with the same foil: no trend to carry, and 5 % lighter is the same floor
    even = score_pair(_edge(0.4), _edge(-0.4), _shaded_path_beside_foil(0.0, 1.05), [], **kw)
    assert even is not None and max(even.terms["outside"]) <= 0.2


def test_a_shadow_like_step_across_a_straight_unbroken_edge_is_another_material():
    """Black cover 53 % as bright as a grey path, beside it at path height: within the shadow
    model's range, so it read as the path in a row's shadow and each edge got a tenth of an edge's
    evidence.  A plant row's shadow has a ragged border; along an edge line with an image edge all
    along it (a straight, unbroken boundary) the step is a boundary of materials.  Along a broken
    line (an image edge on half of it) the step is still read as a shadow's."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    maps, _ = _maps(SimpleScene(width_m=0.8, foil_m=0.6, floor_rgb=(150, 150, 150), noise=0.0,
                                foil_rgb=(80, 80, 80)))
    straight = score_pair(_edge(0.4), _edge(-0.4), maps, [], **kw)
    assert straight is not None and min(straight.terms["outside"]) >= 0.9
    ragged = [dataclasses.replace(_edge(x), canny=0.5) for x in (0.4, -0.4)]
    broken = score_pair(ragged[0], ragged[1], maps, [], **kw)
    assert broken is not None and max(broken.terms["outside"]) <= 0.15


def test_a_straight_shadow_like_step_inside_a_pair_may_be_a_cover_or_a_straight_shadow():
    """The same black cover (53 % of the path's brightness) read from inside a wider pair, whose
    left edge is the cover's outer side (the rows stand there): the path's edge runs inside it.
    Its step read as a shadow's, so the inner-line rule let the wider pair be.  A straight,
    unbroken step inside a pair is a darker cover or the shadow of straight structure (a raised
    bed's side under the lamps): the pair keeps INNER_STRAIGHT_STEP of its score, more than with a
    material boundary inside (another colour: INNER_MATERIAL) and less than with a mark; along a
    ragged line (an image edge on 70 % of it) the step is a plant row's shadow and takes nothing.
    The narrower pair then has the wider one as a rival: its frame is not steered by."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    maps, _ = _maps(SimpleScene(width_m=0.8, foil_m=0.4, floor_rgb=(150, 150, 150), noise=0.0,
                                foil_rgb=(80, 80, 80)))
    straight = score_pair(_edge(0.8), _edge(-0.4), maps, [_edge(0.4)], **kw)
    assert straight is not None and straight.terms["inner_line"] == INNER_STRAIGHT_STEP
    assert INNER_MATERIAL < INNER_STRAIGHT_STEP < 1.0
    ragged = score_pair(_edge(0.8), _edge(-0.4), maps, [dataclasses.replace(_edge(0.4), canny=0.7)], **kw)
    assert ragged is not None and ragged.terms["inner_line"] == 1.0
    # another colour inside (green foil): a boundary of materials
    green, _ = _maps(SimpleScene(width_m=0.8, foil_m=0.4, floor_rgb=(150, 150, 150), noise=0.0,
                                 foil_rgb=(60, 140, 60)))
    other = score_pair(_edge(0.8), _edge(-0.4), green, [_edge(0.4)], **kw)
    assert other is not None and other.terms["inner_line"] == INNER_MATERIAL
    # the narrower pair beside the wider: a rival that takes most of its margin
    narrow = score_pair(_edge(0.4), _edge(-0.4), maps, [], **kw)
    edges = [_edge(0.8), _edge(0.4), _edge(-0.4)]
    best = choose_pair(edges, maps, width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05, min_on_floor=0.6)
    assert best is not None and "rival" in best[2].terms
    assert best[2].score < 0.75 * max(narrow.score, straight.score)


def _shade_floor(maps, x_from, x_to, factor):
    """``maps`` with the floor darkened toward -X: brightness 1 at X >= ``x_from``, ``factor`` at X <=
    ``x_to``, linear between (a step blurred over that band, as the reduced grid blurs a far one),
    and the local texture of that colour."""
    colour = maps.colour.astype(np.float32)
    h, w = colour.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    X, _, ok = pixels_to_floor(u.astype(np.float64), v.astype(np.float64), CAL.color, Mount())
    f = np.where(ok, np.interp(X, [x_to, x_from], [factor, 1.0]), 1.0)
    colour = np.clip(colour * f[..., None], 0, 255).astype(np.uint8)
    return dataclasses.replace(maps, colour=colour, texture=local_texture(colour))


def test_an_inner_line_is_read_as_the_edge_of_the_narrower_pair_it_makes():
    """A grey path with a strip of darker grey gravel (0.6 of its brightness, one chromaticity) along
    its right side, the step spread over 70 cm about the line between them (the reduced grid's blur
    far off, the light falling toward the row), and a wider pair that takes the gravel in.  Across the line its two strips,
    4-15 cm either side, straddle the blur and differ by less than a shadow's step: read alone they
    made the line a mark on one floor, and the wider pair kept all its score, while the narrower
    pair that has the line for its edge read the same floor beyond it as a straight step, a
    boundary of materials.  The line (an unbroken image edge along it) is read as that edge too,
    the wider pair's floor past it against the strip beyond: a straight step inside the wider pair
    (INNER_STRAIGHT_STEP).  Along a broken line the strips' reading alone holds."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    plain, _ = _maps(SimpleScene(width_m=1.4, noise=2.0, floor_rgb=(150, 150, 150)))
    maps = _shade_floor(plain, 0.0, -0.7, 0.6)
    line = _edge(-0.35)
    narrow = score_pair(_edge(0.7), line, maps, [], **kw)
    assert narrow is not None and narrow.terms["outside"][1] == 1.0         # a boundary at the narrower pair
    wide = score_pair(_edge(0.7), _edge(-0.7), maps, [line], **kw)
    assert wide is not None and "split" not in wide.terms
    assert wide.terms["inner_line"] == INNER_STRAIGHT_STEP
    # the strips either side of the line alone read the same floor: the wider pair kept its score
    far, near = _inner_strips(line, 1.0, 4.0, 1)
    got, _ = _read(maps, [far, near], [], -Mount().height_m)
    assert _inner_relation(got[0], got[1], line.canny) == "same"
    # a broken line: not asked, the strips' reading holds
    broken = dataclasses.replace(_edge(-0.35), canny=0.7)
    assert score_pair(_edge(0.7), _edge(-0.7), maps, [broken], **kw).terms["inner_line"] == 1.0
    # no step (the floor plain): nothing either way
    assert score_pair(_edge(0.7), _edge(-0.7), plain, [_edge(-0.35)], **kw).terms["inner_line"] == 1.0


def _tint_floor(maps, x_from, x_to, gain):
    """``maps`` with the floor's colour scaled channel by channel, by 1 at X <= ``x_from`` and by
    ``gain`` at X >= ``x_to``, linear between (a lamp's colour growing across the floor), and the
    local texture of that colour."""
    colour = maps.colour.astype(np.float32)
    h, w = colour.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    X, _, ok = pixels_to_floor(u.astype(np.float64), v.astype(np.float64), CAL.color, Mount())
    t = np.where(ok, np.clip((X - x_from) / (x_to - x_from), 0.0, 1.0), 0.0)[..., None]
    colour = np.clip(colour * (1.0 + t * (np.array(gain, np.float32) - 1.0)), 0, 255).astype(np.uint8)
    return dataclasses.replace(maps, colour=colour, texture=local_texture(colour))


def test_the_lights_change_across_the_floor_is_not_an_edge_at_a_broken_line():
    """One open concrete floor 2.4 m between the rows, a warm lamp's light growing across it toward
    the left (red up to 1.1 times, blue down to 0.8), and a pair of lines 1.2 m apart on it, an
    image edge along half of each.  Beyond each line the floor differs from the pair's median in
    chromaticity, so each side read 'different', full evidence: the open floor verified as a
    corridor.  The floor just inside each line (the grid's strip next to it) is the floor beyond it:
    the difference is the light's, across the path, and each side's evidence is a shadow's.  Lines
    with an unbroken image edge along them keep theirs (a boundary the reduced grid blurs)."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    plain, _ = _maps(SimpleScene(width_m=2.4, noise=2.0, floor_rgb=(150, 150, 150)))
    lamp = _tint_floor(plain, -0.6, 1.2, (1.1, 1.0, 0.8))
    broken = [dataclasses.replace(_edge(x), canny=0.5) for x in (0.6, -0.6)]
    across = score_pair(broken[0], broken[1], lamp, [], **kw)
    assert across is not None and across.terms["uniform"] == 1.0
    assert across.terms["outside"] == [SHADOW_EVIDENCE, SHADOW_EVIDENCE]
    assert across.score < 0.15
    unbroken = score_pair(_edge(0.6), _edge(-0.6), lamp, [], **kw)
    assert unbroken is not None and unbroken.terms["outside"] == [1.0, 1.0]
    # the same broken lines on the evenly lit floor: no evidence either way, as before
    assert score_pair(broken[0], broken[1], plain, [], **kw).terms["outside"] == [0.0, 0.0]


def test_moss_lying_on_the_floor_beside_the_path_is_clutter_on_it_not_where_it_ends():
    """A strip of moss (plant green at the floor's height) 0.4 m wide along each side of a soil
    path, the rows standing beyond it.  Read as another material, it made the path's own margin
    the corridor's edge: a pair 0.24-0.42 m too narrow (low green on the path, 12-21 cm off).  Plant
    matter lying on the floor with nothing standing there is clutter on the corridor's floor, and
    beyond an edge it is worth a shadow's evidence.  (Inside a pair it still empties its strip: a
    green cover at the floor's height beside a path cannot be told from moss by colour and height.)
    White foil in the same place is still another material."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    moss, _ = _maps(SimpleScene(width_m=0.8, foil_m=0.4, floor_rgb=(140, 110, 80), noise=0.0,
                                foil_rgb=(70, 110, 45)))
    path = score_pair(_edge(0.4), _edge(-0.4), moss, [], **kw)
    assert path is not None and max(path.terms["outside"]) <= 0.1
    foil, _ = _maps(SimpleScene(width_m=0.8, foil_m=0.4, floor_rgb=(140, 110, 80), noise=0.0))
    beside = score_pair(_edge(0.4), _edge(-0.4), foil, [], **kw)
    assert beside is not None and min(beside.terms["outside"]) >= 0.9


def test_the_sunlit_path_beyond_a_shadows_edge_is_no_evidence_of_an_edge():
    """Hard sun: the path's right part (X < -0.1 m) in sun, clipped white, its left part in a row's
    shade.  The shadow's edge is a line on the path; beyond it the clipped path has lost its
    chromaticity and texture ('unclear').  That was worth half an edge, and 15 of the 37 detected tuning frames
    with a side worth 0.5 steered wrongly, such pairs 21-76 cm narrow.  It is worth no more than
    a cast shadow now: nothing stands beyond the line, so it is not the corridor's edge."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    maps, depth = _maps(SimpleScene(width_m=1.5, noise=0.0))   # the rows stand at +-0.75 m
    u = np.arange(depth.shape[1])[None, :].astype(np.float64)
    X = (CAL.color.cx - u) * depth / CAL.color.fx
    sunlit = (depth > 0) & (X < -0.1) & (np.abs(maps.height) < 0.02)
    colour = maps.colour.copy()
    colour[sunlit] = 253
    sun = dataclasses.replace(maps, colour=colour)
    to_shadow = score_pair(_edge(0.75), _edge(-0.1), sun, [], **kw)
    assert to_shadow is not None
    assert to_shadow.terms["outside"][0] >= 0.9          # the left row stands beyond the left edge
    assert to_shadow.terms["outside"][1] <= 0.1          # the sunlit path beyond the shadow's edge
    assert to_shadow.score < 0.3
    # the same pair without the sun: the path's own floor beyond the line, no evidence either
    plain = score_pair(_edge(0.75), _edge(-0.1), maps, [], **kw)
    assert plain is not None and plain.terms["outside"][1] <= 0.1


def _strips(medians, beyond):
    """The inside grid (8 rows of 9) of a pair whose 9 strips (right edge to left) have these grey
    brightnesses (R + G + B + 3, as the appearance reads them), and the stats of a floor strip
    beyond an edge of the given brightness."""
    from kinect_nav.detect.verify import _stats
    grey = np.repeat(np.asarray(medians, np.float32)[None, :] / 3.0 - 1.0, 8, axis=0).reshape(-1)
    col = np.stack([grey, grey, grey, np.full_like(grey, 0.03)], axis=1)
    inside = np.ones(col.shape[0], bool)
    out = np.tile(np.array([[beyond / 3.0 - 1.0] * 3 + [0.03]], np.float32), (12, 1))
    return col, inside, _stats(col), _stats(out)


def test_the_light_trend_is_carried_to_the_edge_not_beyond_it():
    """A line on the path taken for an edge (a bench row's brick path, measured strips 266-310 from the
    black cover's side to the line, the floor beyond the line 300): the parabola through the strips
    falls 14 % below the path's median 15 cm beyond the line, and read there the path itself came
    out 'another material' (a wrong steer 10 cm off).  The trend is known only between the edges:
    it is read at the edge, where the same floor beyond is the same floor.  The shaded concrete
    beside white foil (strips 354-409, the foil 401) is another material at the edge too."""
    from kinect_nav.detect.verify import _beyond_relation, _brightness_trend
    for medians, beyond, want in (([266, 287, 296, 305, 295, 302, 310, 304, 282], 300.0, "same"),
                                  ([354, 378, 392, 402, 409, 408, 398, 383, 362], 401.0, "different")):
        col, inside, st_in, st_out = _strips(medians, beyond)
        assert _brightness_trend(col, inside) is not None
        trend = lambda: _brightness_trend(col, inside)  # noqa: E731
        assert _beyond_relation(st_in, st_out, True, trend, 1.0) == want
        # without the trend both read 'same': the beyond floor is within 12 % of the median
        assert _beyond_relation(st_in, st_out, True, lambda: None, 1.0) == "same"


def test_material_lines_find_a_path_between_foil_at_the_same_height():
    """Grey path, white foil beside it at path height: no height step, but the floor of the
    robot's own material ends at the path's edge on each side."""
    from kinect_nav.detect.proposals import material_lines
    from kinect_nav.detect.verify import local_texture
    from kinect_nav.geometry import world_heights
    scene = SimpleScene(foil_m=0.35, floor_rgb=(150, 150, 150))
    mount = Mount()
    rgb, depth, _ = render(scene, CAL.color, mount)
    height = world_heights(depth, CAL.color, mount) + np.float32(mount.height_m)
    app = np.concatenate([rgb.astype(np.float32), local_texture(rgb)[..., None]], axis=2)
    standing = (depth > 0) & (height > 0.05)
    h, w = depth.shape
    seed = (slice(h - 20, h), slice(w // 2 - 10, w // 2 + 11))
    lines = material_lines(app, standing, seed, 1, 0)
    assert len(lines) == 2
    for line, x in zip(sorted(lines, key=lambda ln: ln.col(400.0)), (0.45, -0.45)):
        # the path's edge X = +-0.45 m (left of the image is +X) at 2 m ahead
        u, v, _ = world_to_pixel(np.array([[x, 2.0, -mount.height_m]]), CAL.color, mount)
        assert abs(line.col(float(v[0])) - float(u[0])) < 3.0


def test_a_nested_rival_takes_the_margin_as_it_comes_close():
    """Another corridor takes its whole score from the best pair's; a rival sharing an edge (the
    other edge on a second parallel floor line) takes little while it is weak, and most once it
    scores near the best: the corridor's width is then uncertain, and the frame is not steered by."""
    assert rival_margin(0.9, 0.6, nested=False) == pytest.approx(0.3)
    weak, close = rival_margin(1.0, 0.2, nested=True), rival_margin(1.0, 0.6, nested=True)
    assert weak >= 0.95
    assert close <= 0.65
    assert rival_margin(1.0, 0.9, nested=True) < 0.2


def _with_joint(maps, x_m: float, factor: float, half_px: int = 1):
    """``maps`` with a paving joint painted along the corridor at floor X = ``x_m`` (its colour
    times ``factor``, 2 half_px + 1 pixels wide), and the local texture of that colour."""
    colour = maps.colour.copy()
    P = np.array([[x_m, 1.0, -0.5], [x_m, 6.0, -0.5]])
    u, v, _ = world_to_pixel(P, CAL.color, Mount())
    for k in range(int(v[1]), min(int(v[0]), colour.shape[0] - 1) + 1):
        c = int(round(u[1] + (k - v[1]) / (v[0] - v[1]) * (u[0] - u[1])))
        px = colour[k, c - half_px:c + half_px + 1].astype(np.float32) * factor
        colour[k, c - half_px:c + half_px + 1] = np.clip(px, 0, 255).astype(np.uint8)
    return dataclasses.replace(maps, colour=colour, texture=local_texture(colour))


def test_a_joint_along_the_path_is_read_out_of_the_texture_beside_it():
    """A paving's joint along the corridor raises the local texture of the samples whose window
    reaches it to several times the paving's; they read as another material and the corridor's
    one-material term fell (0.25 on the true pair of a drive-test row).  A floor line inside the
    pair with the same floor on both sides is a mark on that floor: the samples beside it are
    judged on colour and brightness.  A strip of another material inside the pair still empties
    its strip of the grid."""
    maps, _ = _maps(SimpleScene(width_m=1.2, noise=2.0))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    joint = _with_joint(maps, 0.0, 0.6)
    mark = _edge(0.0)
    unaware = score_pair(_edge(0.6), _edge(-0.6), joint, [], **kw)
    aware = score_pair(_edge(0.6), _edge(-0.6), joint, [mark], **kw)
    assert unaware is not None and aware is not None
    assert unaware.terms["uniform"] < 0.6 <= aware.terms["uniform"]
    assert aware.terms["inner_line"] == 1.0          # not a material boundary
    # a wide strip of white foil inside the pair, along the same line: a material boundary
    foil = _with_joint(maps, 0.1, 1.6, half_px=40)
    strip = score_pair(_edge(0.6), _edge(-0.6), foil, [mark], **kw)
    assert strip is None or strip.score < 0.5 * aware.score


def _draw_floor_line(canny, x0, mount=Mount(), y=(1.2, 3.5), dash_m=None):
    """Canny pixels along the floor line X = x0 (straight ahead), dashed every ``dash_m`` of Y."""
    import cv2
    ys = np.arange(y[0], y[1], dash_m) if dash_m else np.array(y)
    for k in range(0, len(ys) - 1, 2 if dash_m else 1):
        P = np.array([[x0, ys[k], -mount.height_m], [x0, ys[k + 1], -mount.height_m]])
        u, v, _ = world_to_pixel(P, CAL.color, mount)
        cv2.line(canny, (int(round(u[0])), int(round(v[0]))), (int(round(u[1])), int(round(v[1]))), 255, 1)


def test_the_other_edge_is_looked_for_where_the_corridor_width_puts_it():
    """A clear left edge, and a right edge whose Canny pixels are broken into dashes: the floor line
    parallel to the left edge at the remembered width, with the image's edge along it, is proposed;
    at a width where the image has no edge, nothing is."""
    from kinect_nav.detect.proposals import parallel_lines
    maps, _ = _maps()
    canny = np.zeros_like(maps.canny)
    _draw_floor_line(canny, 0.45)
    _draw_floor_line(canny, -0.45, dash_m=0.12)
    maps = dataclasses.replace(maps, canny=canny)
    horizon = lambda u: 240.0  # noqa: E731  (level mount, cy 239.5)
    left = floor_edge(_line_through_floor(0.45, 0.0), Source.PAPER, maps, horizon, 0.06)
    assert left is not None and left.canny > 0.9
    got = parallel_lines([left], maps, np.arange(0.86, 0.94 + 1e-9, 0.01))
    assert got, "the broken right edge is not proposed"
    fe = floor_edge(got[0], Source.PARALLEL, maps, horizon, 0.06)
    assert fe.x(2.0) == pytest.approx(-0.45, abs=0.012) and abs(fe.slope) < 0.01
    assert parallel_lines([left], maps, np.arange(0.60, 0.68 + 1e-9, 0.01)) == []
    # the search starts from clear edges only (an image edge along half of it at least)
    faint = dataclasses.replace(left, canny=0.4)
    assert parallel_lines([faint], maps, np.arange(0.86, 0.94 + 1e-9, 0.01)) == []


def _paint_floor(maps, spots, rgb, radius_m):
    """``maps`` with discs of ``rgb`` painted on the floor at the (X, Y) ``spots``, and the local
    texture of that colour."""
    colour = maps.colour.copy()
    h, w = colour.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    X, Y, ok = pixels_to_floor(u.astype(np.float64), v.astype(np.float64), CAL.color, Mount())
    for x0, y0 in spots:
        colour[ok & ((X - x0) ** 2 + (Y - y0) ** 2 <= radius_m ** 2)] = rgb
    return dataclasses.replace(maps, colour=colour, texture=local_texture(colour))


def test_weeds_scattered_on_the_path_are_not_another_material():
    """Weeds along the middle of the path, one at every other sample of a strip of the inside
    grid: half of that strip is plants, but scattered, so the strip is still the path's floor.
    Blue debris in the same places is not plant matter and still lowers the strip; a continuous
    strip of plants along the corridor (leaves leaning in, a verge) still empties it."""
    maps, _ = _maps(SimpleScene(width_m=1.2, noise=2.0))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    left, right = _edge(0.6), _edge(-0.6)
    x_mid = -0.6 + 1.2 * 0.50                          # the middle strip of the inside grid
    ys = np.linspace(1.0, 4.0, 8)                      # the grid's rows along the corridor
    spots = [(x_mid, y) for y in ys[::2]]
    weeds = score_pair(left, right, _paint_floor(maps, spots, (60, 140, 50), 0.05), [], **kw)
    debris = score_pair(left, right, _paint_floor(maps, spots, (60, 60, 140), 0.05), [], **kw)
    verge = score_pair(left, right, _paint_floor(maps, [(x_mid, y) for y in np.linspace(1.0, 4.0, 60)],
                                                 (60, 140, 50), 0.05), [], **kw)
    assert weeds.terms["uniform"] >= 0.85
    assert debris.terms["uniform"] < 0.6          # (below 0.6 the term lowers the score)
    assert verge.terms["uniform"] <= 0.15


def _reads(col, rows=8):
    """MaterialReads of an inside grid of ``rows`` x 9 samples (``col``: N x 4), all in view, its
    reference the median, 'same' as the one-material test reads it."""
    inside = np.ones(len(col), bool)
    ref = np.median(col, axis=0)
    return MaterialReads(col, inside, ref, same_material(col, ref) & inside)


def test_strips_of_one_mix_are_alike_and_a_strip_of_another_material_is_not():
    """Moss and soil in patches over the whole path (a sample of either, at random, in every strip)
    leave no strip mostly the median's, but every strip holds the same mix; a strip of black cover
    along one side of the same floor differs from the rest far more than within itself."""
    rng = np.random.default_rng(3)
    soil, moss = np.array([120.0, 95.0, 70.0, 0.05]), np.array([70.0, 110.0, 45.0, 0.09])
    pick = rng.random((8, 9)) < 0.5
    mosaic = np.where(pick[..., None], moss, soil).reshape(-1, 4) + rng.normal(0, [3, 3, 3, 0.005], (72, 4))
    strip = np.where(np.arange(9)[None, :, None] >= 7, np.array([25.0, 25.0, 28.0, 0.02]), soil)
    strip = np.broadcast_to(strip, (8, 9, 4)).reshape(-1, 4) + rng.normal(0, [3, 3, 3, 0.005], (72, 4))
    m_mix, m_strip = _reads(mosaic.astype(np.float32)), _reads(strip.astype(np.float32))
    assert _strips_alike(m_mix) == pytest.approx(1.0)
    assert _strips_alike(m_strip) == 0.0
    # the one-material term: the mix is worth MIXED_FLOOR_CAP, short of full evidence; the strip none
    assert _one_material(m_mix) == pytest.approx(MIXED_FLOOR_CAP)
    assert _one_material(m_strip) == pytest.approx(0.0)


#: the strips' medians of the wide pair of a drive-test frame (rand9871_000_low_green, step 4): a
#: brown soil path (the first six strips) and the grey gravel strip beside it, to the stems (the
#: last three); R, G, B and the local texture
_SOIL_THEN_GRAVEL = np.array([[107, 87, 71, .03], [109, 88, 74, .03], [120, 94, 77, .03], [126, 100, 82, .02],
                              [125, 96, 79, .02], [116, 92, 77, .02], [111, 99, 87, .06], [118, 105, 93, .05],
                              [119.5, 107.5, 95, .05]])


def _strip_grid(strips, rng, rows=8):
    """An inside grid of ``rows`` x 9 samples, strip j of appearance ``strips[j]`` plus a little noise."""
    col = np.broadcast_to(strips, (rows, 9, 4)).reshape(-1, 4) + rng.normal(0, [2, 2, 2, 0.003], (rows * 9, 4))
    return _reads(col.astype(np.float32))


def test_two_materials_side_by_side_inside_a_pair_are_split_where_they_meet():
    """The inside of a pair that runs over a soil path and the gravel strip beside it: their median
    lies between them, so the one-material term could pass both, yet the strips split into two
    materials where the gravel begins (strip 6, counted from the pair's right edge).  A shadow along one side of one floor, a brightness
    trend across it, leaves lying along one side (plant matter, which the one-material term weighs)
    and a mosaic of two materials in every strip are no split; a dark cover along one side is."""
    rng = np.random.default_rng(1)
    assert _material_split(_strip_grid(_SOIL_THEN_GRAVEL, rng)) == 6
    soil = _SOIL_THEN_GRAVEL[4]
    shade = np.where(np.arange(9)[:, None] >= 5, soil * [0.5, 0.5, 0.5, 1.0], soil)
    assert _material_split(_strip_grid(shade, rng)) is None
    trend = np.concatenate([soil[:3] * np.linspace(0.8, 1.1, 9)[:, None], np.full((9, 1), soil[3])], axis=1)
    assert _material_split(_strip_grid(trend, rng)) is None
    cover = np.where(np.arange(9)[:, None] >= 7, np.array([25.0, 25.0, 28.0, 0.02]), soil)
    assert _material_split(_strip_grid(cover, rng)) == 7
    moss = np.array([70.0, 110.0, 45.0, 0.09])
    # leaves lying along one side of the path are plant matter, weighed by the one-material term
    leaves = np.where(np.arange(9)[:, None] >= 6, moss, soil)
    assert _material_split(_strip_grid(leaves, rng)) is None
    pick = rng.random((8, 9)) < 0.5
    mosaic = np.where(pick[..., None], moss, soil).reshape(-1, 4) + rng.normal(0, [3, 3, 3, 0.005], (72, 4))
    assert _material_split(_reads(mosaic.astype(np.float32))) is None


def test_a_pair_over_the_path_and_the_strip_beside_it_keeps_what_an_inner_boundary_leaves():
    """A brown path with a strip of another material of nearly its colour along the right of the
    pair's inside (gravel between the path and the row, chromaticity 0.05 off the path's) and no
    line proposed where it begins: every sample passes the one-material term (within 0.06 of the
    median), but the strips split where the gravel ends (strip 3, counted from the right edge), and
    the pair keeps INNER_MATERIAL of its score, as beside a proposed inner line of that boundary."""
    maps, _ = _maps(SimpleScene(width_m=1.2, noise=2.0, floor_rgb=(125, 96, 79)))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    left, right = _edge(0.6), _edge(-0.6)
    plain = score_pair(left, right, maps, [], **kw)
    spots = [(x, y) for x in np.arange(-0.6, -0.15, 0.04) for y in np.arange(0.8, 4.5, 0.04)]
    gravel = score_pair(left, right, _paint_floor(maps, spots, (120, 99, 86), 0.03), [], **kw)
    assert plain is not None and "split" not in plain.terms and plain.terms["inner_line"] == 1.0
    assert gravel is not None and gravel.terms["uniform"] >= 0.6
    assert gravel.terms["inner_line"] == INNER_MATERIAL and gravel.terms["split"] == 3
    assert gravel.score <= INNER_MATERIAL * plain.score + 1e-9


def test_a_floor_of_patches_is_one_floor_short_of_full_evidence():
    """A path covered in moss patches everywhere (60 discs at random over the inside): the median
    is neither moss nor path, so no strip is mostly 'same', yet the strips hold one mix: the term
    reads MIXED_FLOOR_CAP, where the share of the emptiest strip alone is less.  A verge of the same
    moss along the middle (a continuous strip) still empties it."""
    maps, _ = _maps(SimpleScene(width_m=1.2, noise=2.0))
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    left, right = _edge(0.6), _edge(-0.6)
    rng = np.random.default_rng(5)
    spots = list(zip(rng.uniform(-0.6, 0.6, 60), rng.uniform(0.9, 4.2, 60)))
    patches = score_pair(left, right, _paint_floor(maps, spots, (70, 120, 50), 0.13), [], **kw)
    assert patches.terms["uniform"] == pytest.approx(MIXED_FLOOR_CAP, abs=1e-3)
    verge = score_pair(left, right, _paint_floor(maps, [(0.0, y) for y in np.linspace(1.0, 4.0, 60)],
                                                 (70, 120, 50), 0.05), [], **kw)
    assert verge.terms["uniform"] <= 0.15


def _washed_out(scene, x_below):
    """The scene's frame with the depth gone on the floor where its X (paper frame) is below
    ``x_below``: noon sun on a bright floor, beyond the Kinect's infrared (the rows keep theirs)."""
    rgb, depth, truth = render(scene, CAL.color, Mount())
    from kinect_nav.geometry import world_heights
    h = world_heights(depth, CAL.color, Mount()) + np.float32(Mount().height_m)
    u = np.arange(depth.shape[1])[None, :].astype(np.float64)
    X = (CAL.color.cx - u) * depth / CAL.color.fx
    depth = np.where((depth > 0) & (X < x_below) & (np.abs(h) < 0.02), 0.0, depth).astype(np.float32)
    return rgb, depth, truth


def test_an_edge_where_the_sun_took_the_depth_is_still_an_edge_beside_one_the_depth_verifies():
    """Noon sun: a soil path between white foil strips, its right half and the foil beyond it
    without depth.  An edge line with no depth along it was not usable at all, so the corridor was
    not found (15 frames of round 34's noon depth loss, the true edges proposed).  The floor plane
    still holds where the depth is gone: such a line, long and straight in the image, is taken as on
    the floor at a lower share (BLIND_ON), beside a partner the depth verifies; two such lines are
    never a corridor."""
    cfg = load_config(None, [])
    scene = SimpleScene(width_m=0.8, foil_m=0.4, floor_rgb=(170, 140, 100), offset_m=0.05, heading_rad=0.05)
    rgb, depth, truth = _washed_out(scene, 0.0)
    det = Detector(cfg.detect, CAL, WIDTHS).detect(rgb, depth, debug=True)
    est = Steering(cfg.steering, CAL).measure(det)
    assert est.detected, est.reason
    assert abs(math.degrees(est.heading_rad - scene.heading_rad)) < 1.0
    assert abs(est.offset_m - scene.offset_m) < 0.03
    assert est.width_m == pytest.approx(0.8, abs=0.05)
    # less is known of a blind edge than of one the depth verifies: the same pair, its depth all
    # there, scores higher (BLIND_ON 0.5 gives 0.49 against 0.99; at 0.8 the bound would not drop)
    rgb_d, depth_d, _ = _washed_out(scene, -10.0)
    measured = Detector(cfg.detect, CAL, WIDTHS).detect(rgb_d, depth_d, debug=True)
    assert det.score <= 0.7 * measured.score
    # the depth gone on the whole floor: both edges blind, no corridor
    rgb, depth, _ = _washed_out(scene, 10.0)
    det = Detector(cfg.detect, CAL, WIDTHS).detect(rgb, depth, debug=True)
    assert not Steering(cfg.steering, CAL).measure(det).detected


def _low_top(maps, depth, x_lo, x_hi, top_m, rgb):
    """``maps`` (with ``depth``) and a low flat object on the floor from X = ``x_lo`` to ``x_hi``,
    1-4.5 m ahead: its top ``top_m`` above the floor in the height map, its colour ``rgb``."""
    h, w = maps.colour.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    X, Y, ok = pixels_to_floor(u.astype(np.float64), v.astype(np.float64), CAL.color, Mount())
    on = ok & (X >= x_lo) & (X <= x_hi) & (Y >= 1.0) & (Y <= 4.5) & maps.valid
    height, colour = maps.height.copy(), maps.colour.copy()
    height[on] = np.float32(top_m)
    colour[on] = rgb
    return dataclasses.replace(maps, height=height, colour=colour, depth=depth)


def test_a_tray_lying_on_the_path_along_a_row_is_not_where_the_corridor_ends():
    """Seedling trays (5 cm high, 0.4 m across) on the path along a row: beyond the tray's inner
    side something stands and looks different, as beyond a row's foot, so the pair on the tray's
    side was the corridor, 15-35 cm narrow (round 36's tuning sets: 18 of 26 wrong steers in low
    green).  A row's low base (a bag, a slab) carries its crop; nothing stands 20-35 cm high within
    25 cm beyond a tray's side.  That side is no evidence either way; a bag's is still an edge."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    base, depth = _maps(SimpleScene(width_m=1.5, floor_rgb=(150, 150, 150), noise=0.0))   # rows at +-0.75 m
    tray = _low_top(base, depth, 0.30, 0.70, 0.05, (10, 10, 12))
    on_tray = score_pair(_edge(0.30), _edge(-0.75), tray, [], **kw)
    assert on_tray is not None and on_tray.terms["outside"][0] <= UNCLEAR_EVIDENCE
    assert on_tray.score < 0.5
    # the same object without its depth map (nothing to probe for a crop): read as before
    blind = score_pair(_edge(0.30), _edge(-0.75), dataclasses.replace(tray, depth=None), [], **kw)
    assert blind is not None and blind.terms["outside"][0] >= 0.9
    # a bag 8 cm high and 15 cm deep at a row's foot: its crop (the row) stands just beyond it
    rows, depth = _maps(SimpleScene(width_m=0.9, floor_rgb=(150, 150, 150), noise=0.0))   # rows at +-0.45 m
    bag = _low_top(rows, depth, 0.30, 0.45, 0.08, (10, 10, 12))
    at_bag = score_pair(_edge(0.30), _edge(-0.45), bag, [], **kw)
    assert at_bag is not None and at_bag.terms["outside"][0] >= 0.9 and at_bag.score > 0.5


def test_a_pair_on_the_floor_region_boundary_keeps_less_of_its_score():
    """The floor-height region's side boundary is where the floor the depth sees ends: at a step,
    or where the sun took the depth, or under leaves. Pairs with such an edge steered wrongly in 18 %
    of the tuning sets' frames against 1.2 % for the rest, so such a pair keeps HEIGHT_STEP_TRUST of
    its score; the same lines from another source keep all of it."""
    maps, _ = _maps()
    kw = dict(width_range=WIDTHS, max_angle_deg=5.0, block_height_m=0.05)
    measured = score_pair(_edge(0.45), _edge(-0.45), maps, [], **kw)
    maps, _ = _maps()
    step = score_pair(dataclasses.replace(_edge(0.45), source=Source.HEIGHT_STEP), _edge(-0.45), maps, [], **kw)
    assert measured is not None and step is not None and measured.score > 0.5
    assert step.score == pytest.approx(HEIGHT_STEP_TRUST * measured.score)
    # the terms say so (the debug montage's caption), and only where it applies
    assert step.terms["trust"] == HEIGHT_STEP_TRUST and "trust" not in measured.terms


def test_every_proposal_names_its_stage_from_one_vocabulary():
    """The proposals carry a :class:`Source` (defined once, in ``detect.sources``): the paper's
    edges come first, the debug figure has a colour for every source, and the value is the word
    the debug output and JSON write."""
    from kinect_nav.detect.figures import SOURCE_COLOURS

    det, _, _, _ = _estimate(SimpleScene())
    sources = [p[0] for p in det.debug["proposals"]]
    assert sources and all(isinstance(s, Source) for s in sources)
    assert sources[0] is Source.PAPER
    assert set(SOURCE_COLOURS) == set(Source)
    assert str(Source.HEIGHT_STEP) == "height_step" and json.dumps([Source.PAPER]) == '["paper"]'


def test_a_path_beside_a_cover_of_its_own_brightness_is_found_by_the_chromaticity():
    """A brown soil path between strips of a greyer cover of the same grey level (gravel beside the
    path, grey 103 against 103): the grey image has no edge where the path ends.  With the material
    boundaries off, so that no other colour-reading source proposes it, the path is found only with
    the chromaticity's edges as proposals, and then it is steered right."""
    scene = SimpleScene(width_m=0.8, foil_m=0.4, floor_rgb=(125, 96, 79), foil_rgb=(112, 100, 96), offset_m=0.05,
                        heading_rad=0.04, noise=2.0)
    rgb, depth, _ = render(scene, CAL.color, Mount())
    results = {}
    for on in (True, False):
        cfg = load_config(None, [f"detect.chroma_segments={str(on).lower()}", "detect.material_lines=false"])
        det = Detector(cfg.detect, CAL, WIDTHS).detect(rgb, depth, debug=True)
        results[on] = (Steering(cfg.steering, CAL).measure(det), det)
    blind, _ = results[False]
    est, det = results[True]
    assert not blind.detected
    assert est.detected, est.reason
    assert abs(est.offset_m - scene.offset_m) < 0.02
    assert abs(math.degrees(est.heading_rad - scene.heading_rad)) < 1.0
    assert Source.CHROMA in {src for src, _, _ in det.debug["proposals"]}


def test_what_stands_inside_the_pair_is_weighed_as_standing_not_as_another_floor_material():
    """A dark box 10 cm high standing on the path along the pair's middle: its top is not the
    floor's material. The inside-floor term weighs it (what stands above block_height_m), and the
    one-material term reads the floor around it. The same dark patch at the floor's own height (a
    cover inside the pair) is another material, and it empties its strip."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    base, depth = _maps(SimpleScene(width_m=1.5, floor_rgb=(150, 150, 150), noise=2.0))   # rows at +-0.75 m
    plain = score_pair(_edge(0.75), _edge(-0.75), base, [], **kw)
    box = score_pair(_edge(0.75), _edge(-0.75), _low_top(base, depth, -0.1, 0.1, 0.10, (10, 10, 12)), [], **kw)
    cover = score_pair(_edge(0.75), _edge(-0.75), _low_top(base, depth, -0.1, 0.1, 0.0, (10, 10, 12)), [], **kw)
    assert plain is not None and box is not None and cover is not None
    assert plain.terms["uniform"] >= 0.85 and plain.terms["inside_floor"] == 1.0
    # the box: standing, so the inside-floor term is lowered, and the floor around it is one material
    assert box.terms["inside_floor"] < 0.95
    assert box.terms["uniform"] >= 0.85
    # the cover: on the floor, so the inside is all floor, but not of one material
    assert cover.terms["inside_floor"] == 1.0
    assert cover.terms["uniform"] < 0.6


def test_a_hose_lying_along_the_path_is_not_its_edge():
    """A garden hose (2.5 cm wide, orange) lying along the path 30 cm left of its centre line, on a
    1.2 m path between rows. The texture windows beside it straddle it, so the floor just beyond it
    reads 'different' by texture alone; in colour and brightness it is the path's own, and the line
    itself is orange: a thin thing lying on the path, which keeps THIN_EVIDENCE of the evidence. The
    path's own edges are untouched, and a boundary between two floors (foil beside the path) is
    not a thin thing: its line has the one floor or the other on it."""
    kw = dict(width_range=WIDTHS, max_angle_deg=2.0, block_height_m=0.05)
    maps, _ = _maps(SimpleScene(width_m=1.2, floor_rgb=(150, 150, 150), noise=2.0))   # rows at +-0.6 m
    h, w = maps.colour.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    X, Y, ok = pixels_to_floor(u.astype(np.float64), v.astype(np.float64), CAL.color, Mount())
    colour, texture = maps.colour.copy(), local_texture(maps.colour)     # (_maps has no texture map)
    colour[ok & (np.abs(X - 0.3) <= 0.0125)] = (170, 60, 20)
    texture[ok & (np.abs(X - 0.3) <= 0.12)] = 0.3            # the windows that straddle the hose
    hose = dataclasses.replace(maps, colour=colour, texture=texture)
    on_hose = score_pair(_edge(0.3), _edge(-0.6), hose, [], **kw)
    path = score_pair(_edge(0.6), _edge(-0.6), hose, [], **kw)
    assert on_hose is not None and path is not None
    assert on_hose.terms["outside"][0] <= THIN_EVIDENCE
    assert path.terms["outside"] == [1.0, 1.0]
    # white foil beyond the line instead (the same texture band): a boundary of two floors
    foil_col = maps.colour.copy()
    foil_col[ok & (X > 0.3)] = (200, 200, 200)
    foil = dataclasses.replace(maps, colour=foil_col, texture=texture)
    at_foil = score_pair(_edge(0.3), _edge(-0.6), foil, [], **kw)
    assert at_foil is not None and at_foil.terms["outside"][0] == 1.0
