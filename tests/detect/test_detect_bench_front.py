"""A verified floor line with no image edge along it is still the corridor's edge.

A bench's front stands over the floor beneath it: the floor under the bench is the corridor's own
material and the bench's legs stand on a line that has (nearly) no Canny pixels.  The verification
finds that line on the floor; the edge's pixels are then the line itself where it lies on the
floor, not "no edge" (before, such a frame was reported "no right edge" at a verified score).
"""

import math

import pytest

from kinect_nav.config import load_config
from kinect_nav.pipeline import Pipeline
from kinect_nav.recordings import open_recording


@pytest.fixture(scope="module")
def bench_recording(random_recording):
    # random seed 6, index 64: a benches recording of the tuning data (docs/accuracy.md), drawn
    # before the lamps and the fogged lens were added (the draw now has both)
    return random_recording(6, 64, "benches", lamps=False, fog=False)


def test_bench_front_without_canny_pixels_is_steered_by(bench_recording):
    import json

    rec = open_recording(bench_recording)
    truth = json.loads((bench_recording / "truth.jsonl").read_text().splitlines()[0])
    pipe = Pipeline(load_config(None, []), rec.calibration)
    fr = next(iter(rec.frames()))
    r = pipe.process(fr)
    assert r.detected, r.extras
    assert abs(math.degrees(r.heading_rad - truth["heading_rad"])) < 2.0
    assert abs(r.offset_m - truth["offset_m"]) < 0.05
    # both edges are in the edge map, the right one (the bench's) drawn along its line
    assert (r.edges == 1).sum() >= 30 and (r.edges == 2).sum() >= 30
