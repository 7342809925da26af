"""The long straight lines on the floor (proposals.floor_segments, proposals.oriented_lines): each Canny
pixel votes only for the lines along its own edge direction, so a textured floor's pixels do not make
lines across it, and the straight edge beside the texture is found."""

import cv2
import numpy as np
import pytest

from kinect_nav.detect import proposals as P
from kinect_nav.detect.edges import canny_edges

S = 2


def _gravel_beside_foil(a=-0.9, b=420.0, h=300, w=640, seed=0):
    """Grey ROI (h x w): gravel (stones of every shade and direction) left of the image line
    col = a row + b, dark smooth foil right of it."""
    rng = np.random.default_rng(seed)
    gravel = np.full((h, w), 120, np.uint8)
    for _ in range(5000):
        y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
        r = int(rng.integers(2, 6))
        cv2.ellipse(gravel, (x, y), (r + int(rng.integers(0, 4)), r), float(rng.uniform(0, 180)), 0, 360,
                    int(rng.integers(60, 220)), -1)
    rows, cols = np.mgrid[0:h, 0:w]
    return np.where(cols < a * rows + b, gravel, np.uint8(40))


def _segments(grey, above=None):
    rgb = np.repeat(grey[..., None], 3, axis=2)
    canny = canny_edges(rgb, 5, 50, 150)
    hs, ws = grey.shape[0] // S, grey.shape[1] // S
    grey_s = cv2.resize(grey, (ws, hs), interpolation=cv2.INTER_AREA)
    if above is None:
        above = np.zeros((hs, ws), bool)
    return P.floor_segments(canny, above, grey_s, S, 0)


def _off(line, a, b, rows=(50, 150, 250)):
    return max(abs(line.a * r + line.b - (a * r + b)) for r in rows)


@pytest.mark.parametrize("a, b", [(-0.9, 420.0), (0.7, 150.0)])
def test_the_edge_beside_gravel_is_the_strongest_line(a, b):
    # over all the pixels at once (a probabilistic Hough transform), the longest lines ran across
    # the gravel, 50-80 px from its edge, and the edge came second or not at all
    lines = _segments(_gravel_beside_foil(a, b))
    assert lines, "no line found"
    assert _off(lines[0], a, b) < 2.0
    assert abs(lines[0].a - a) < 0.01


def test_cells_standing_above_the_floor_do_not_vote():
    grey = _gravel_beside_foil()
    hs, ws = grey.shape[0] // S, grey.shape[1] // S
    # the same edge, standing above the floor everywhere (a face, a post): no floor line
    assert _segments(grey, above=np.ones((hs, ws), bool)) == []


def test_oriented_lines_are_strongest_first_and_not_near_each_other():
    # two straight dark lines on a plain floor, one twice as long as the other
    h, w = 150, 320
    img = np.full((h, w), 150, np.uint8)
    cv2.line(img, (40, 0), (140, h - 1), 30, 2)
    cv2.line(img, (250, 75), (200, h - 1), 30, 2)
    voters = cv2.Canny(img, 50, 150) > 0
    got = P.oriented_lines(voters, img, keep=12)
    assert len(got) >= 2
    a0, b0 = got[0]
    assert abs(a0 - 100.0 / (h - 1)) < 0.05 and abs(b0 - 40.0) < 4.0
    q0, q1 = 0.25 * h, 0.75 * h
    for i, (a, b) in enumerate(got):
        for c, d in got[:i]:
            assert not (abs(a * q0 + b - (c * q0 + d)) < 2.0 and abs(a * q1 + b - (c * q1 + d)) < 2.0)
    # the shorter line is found too
    assert any(abs(a - (-50.0 / 74)) < 0.1 and abs(a * 120 + b - (250 - 50.0 / 74 * 45)) < 4.0 for a, b in got)
