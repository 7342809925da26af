"""The conditions of real greenhouses (issue 10): ground foil at path height, hard sun,
low green on the path, a cross aisle, more path materials; each a suite family with
truth that follows the definitions of docs/synth.md."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect_nav.geometry import TUM_DEFAULT_INTRINSICS, Mount
from kinect_nav.synth import render as R
from kinect_nav.synth import scene as S
from kinect_nav.synth import sensor as SN
from kinect_nav.synth import textures as tx
from kinect_nav.synth import truth as T
from kinect_nav.synth.scenarios import SCENARIOS, get_scenario
from kinect_nav.synth.suite import FrameRenderer
from kinect_nav.synth.truthcheck import label_problems

INTR = TUM_DEFAULT_INTRINSICS.scaled(320, 240)
NEW_FAMILIES = {"foil", "hard_sun", "low_green", "side_path", "materials"}


def _view(name: str, pose=None, rgb=False, seed=3):
    sc = get_scenario(name)
    fr = FrameRenderer(sc, seed, "tum", 2, INTR)
    pose = pose or T.Pose.from_truth(0.0, 0.0, 0.5, sc.mount)
    o, M = pose.colour_camera()
    return fr, R.render(fr.scene, o, M, INTR, fr.light, want_rgb=rgb)


def test_new_families_are_in_the_default_suite():
    fams = {s.family for s in SCENARIOS}
    assert NEW_FAMILIES <= fams
    for f in NEW_FAMILIES:
        assert sum(s.family == f for s in SCENARIOS) >= 2
    assert any(s.mount.tilt_down_deg >= 14 and s.mount.roll_deg <= -3 for s in SCENARIOS)
    assert any(s.mount.tilt_down_deg <= 3 and abs(s.mount.roll_deg) == 4 for s in SCENARIOS)


def test_foil_edge_is_a_change_of_material_at_path_height():
    """On foil_white_concrete the labelled edge is where the concrete meets the foil: both at
    Z = 0, the boundary at |X| = width/2, the foil much brighter than the path, the stems
    standing back on the foil."""
    fr, r = _view("foil_white_concrete", rgb=True)
    lab = T.edge_labels(r.cls)
    assert not label_problems(r.cls, lab)
    assert T.corridor_visible(lab, True)
    X, _Y, Z = r.world
    hw = fr.scene.half_width
    for val, dx in ((1, -1), (2, 1)):
        ry, rx = np.nonzero(lab == val)
        nb = r.cls[ry, rx + dx]
        on_foil = nb == S.ROW_BED
        assert on_foil.mean() > 0.8                  # across the edge: the foil under the row
        assert np.abs(Z[ry, rx + dx][on_foil]).max() < 1e-3          # at path height
        assert np.median(np.abs(np.abs(X[ry, rx]) - hw)) < 0.03
        foil = r.rgb[ry[on_foil], rx[on_foil] + dx].mean()
        path = r.rgb[ry, rx - 3 * dx].mean()
        assert foil > 1.4 * path
    # the stems stand back: no plant closer to the path than the setback on the floor
    plant = r.cls == S.PLANT
    low = plant & (Z < 0.05)
    assert (np.abs(X[low]) > hw + 0.8 * fr.scene.setback).all()


def test_cross_aisle_continues_on_both_sides_without_labels():
    pose = T.Pose.from_truth(0.0, 0.0, 0.0, Mount())
    fr, r = _view("cross_aisle", pose)
    y0, y1 = fr.scene.params.side_path[1:]
    X, Y, Z = r.world
    side = r.cls == S.FLOOR_SIDE
    in_aisle = side & (Y > y0) & (Y < y1)
    assert (in_aisle & (X > 0)).sum() > 50 and (in_aisle & (X < 0)).sum() > 50
    assert np.abs(Z[in_aisle]).max() < 1e-3
    lab = T.edge_labels(r.cls)
    assert not label_problems(r.cls, lab)
    ly = Y[lab > 0]
    assert not ((ly > y0 + 0.1) & (ly < y1 - 0.1)).any()       # no edge where the aisle crosses


def test_low_green_trays_and_moss():
    fr, r = _view("low_green_trays", T.Pose.from_truth(0.0, 0.0, 0.0, Mount()))
    trays = [b for b in fr.scene.boxes if b[3] == S.WEED]
    assert len(trays) == 5 and all(b[1][2] <= 0.05 for b in trays)
    pol = fr.scene.polys
    seedlings = pol.cls == S.WEED
    assert seedlings.any() and pol.verts[seedlings][..., 2].max() < 0.1
    assert (r.cls == S.WEED).sum() > 200
    # moss lies flat: it is still the corridor floor, only greener
    fr2, r2 = _view("low_green_moss", T.Pose.from_truth(0.0, 0.0, 0.0, Mount()), rgb=True)
    assert fr2.scene.moss
    X, Y, _Z = r2.world
    floor = r2.cls == S.FLOOR_CORRIDOR
    mx, my, rx, ry = max(fr2.scene.moss, key=lambda m: m[2] * m[3])
    inside = floor & (((X - mx) / rx) ** 2 + ((Y - my) / ry) ** 2 < 0.3)
    if inside.sum() > 20:
        g = r2.rgb[inside]
        rest = r2.rgb[floor & ~inside]
        assert (g[:, 1] / g.sum(axis=1)).mean() > (rest[:, 1] / rest.sum(axis=1)).mean() + 0.03


def test_noon_sun_loses_depth_on_the_bright_floor():
    """Hard noon sun washes the projected pattern out: large holes on the sunlit floor."""
    pose = T.Pose.from_truth(0.0, 0.0, 0.5, Mount())
    lost = {}
    for name in ("paper_concrete", "sun_noon_depth_loss"):
        sc = get_scenario(name)
        fr, r = _view(name, pose)
        raw = SN.kinect_raw_depth(r.z, r.cls, r.ir, r.gloss, r.sunlit, INTR, sc.depth, np.random.default_rng(0))
        floor = (r.cls == S.FLOOR_CORRIDOR) | (r.cls == S.ROW_BED)
        lost[name] = float((raw[floor] == 2047).mean())
    assert lost["paper_concrete"] < 0.15
    assert lost["sun_noon_depth_loss"] > 0.4


@pytest.mark.parametrize("name", ["paving", "brick", "asphalt"])
def test_new_path_materials(name):
    t = getattr(tx, name)(np.random.default_rng(1))
    img = t.pyramid[0]
    lum = img.mean(axis=2)
    assert 0 < lum.min() and lum.max() <= 1
    if name in ("paving", "brick"):
        # joints: thin lines darker than the slabs / bricks
        assert ((lum < 0.75 * np.median(lum)).mean()) > 0.02
    else:
        assert np.median(lum) < 0.2                  # asphalt is dark


def test_tilt14_roll_truth_holds_with_the_mount():
    """The labelled edges lie on the projected base lines for the strongly tilted, rolled mount."""
    sc = get_scenario("tilt14_roll_foil")
    pose = T.Pose.from_truth(math.radians(5), 0.05, 0.5, sc.mount)
    fr, r = _view("tilt14_roll_foil", pose)
    lab = T.edge_labels(r.cls)
    assert T.corridor_visible(lab, True)
    lines = T.project_corridor_lines(pose, fr.scene.half_width, INTR, np.linspace(pose.y + 0.3, pose.y + 12, 400))
    for name, val in (("left", 1), ("right", 2)):
        u, v, z = lines[name]
        order = np.argsort(v[z > 0])
        vs, us = v[z > 0][order], u[z > 0][order]
        rows, cols = np.nonzero(lab == val)
        k = (rows >= vs.min()) & (rows <= vs.max())
        assert np.median(np.abs(cols[k] - np.interp(rows[k], vs, us))) < 2.0
