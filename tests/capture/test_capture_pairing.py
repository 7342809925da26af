"""The colour/depth pairing rule (shared/specs/recordings.md), offline and online, without any library."""

from __future__ import annotations

import subprocess
import sys

import pytest

from kinect_nav.capture.pairing import PAIR_TOLERANCE_S, StreamPairer, nearest, pair_times, partner


def test_nearest_ties_go_to_the_earlier():
    times = [1.0, 2.0, 3.0]
    assert [nearest(times, t) for t in (0.0, 1.4, 1.5, 1.6, 2.5, 9.0)] == [0, 0, 0, 1, 1, 2]


def test_partner_is_the_nearest_within_20_ms():
    assert PAIR_TOLERANCE_S == 0.020
    times = [1.000, 1.108, 1.290, 1.310]
    assert partner(times, 1.100) == 1          # 8 ms after
    assert partner(times, 1.200) is None       # 90 ms from the nearest
    assert partner(times, 1.300) == 2          # 10 ms either side: the earlier
    assert partner(times, 1.0201) is None and partner(times, 1.0199) == 0
    assert partner([], 1.0) is None


def test_pair_times_takes_depth_in_any_order_and_indexes_it_as_given():
    rgb = [1.000, 1.100, 1.200, 1.300]
    assert pair_times(rgb, [1.000, 1.108, 1.290, 1.310]) == [0, 1, None, 2]
    assert pair_times(rgb, [1.310, 1.290, 1.108, 1.000]) == [3, 2, None, 1]
    assert pair_times(rgb, [1.100, 1.100]) == [None, 0, None, None]  # equal times: the first given
    assert pair_times(rgb, []) == [None] * 4


def _pairs(done):
    return [(p.colour, p.depth) for p in done]


def test_stream_depth_just_before_colour_waits_only_until_no_nearer_depth_can_come():
    p = StreamPairer()
    assert p.depth(10.000, "a") == []
    assert p.colour(10.0005, 0) == []
    assert p.deadline() == pytest.approx(10.001)  # no nearer depth can come after 0.5 ms
    assert p.release_due(10.0009) == []
    assert _pairs(p.release_due(10.0011)) == [(0, "a")]
    assert p.deadline() is None


def test_stream_prefers_a_nearer_later_depth_and_drops_far_ones():
    p = StreamPairer()
    out = []
    out += p.depth(1.000, "a")
    out += p.colour(1.015, 0)           # 'a' is 15 ms before
    out += p.depth(1.023, "b")          # 8 ms after: nearer, and final
    assert _pairs(out) == [(0, "b")]
    out += p.colour(1.060, 1)           # 'b' is 37 ms before: too far, maybe a later one
    out += p.depth(1.085, "c")          # 25 ms after: too far as well
    assert _pairs(out)[1] == (1, None)
    out += p.colour(1.095, 2)           # 'c' 10 ms before
    out += p.depth(1.106, "d")          # 11 ms after: not nearer
    assert _pairs(out)[2] == (2, "c")
    out += p.colour(1.200, 3)
    out += p.release_due(1.2199)        # 'd' is 94 ms before: nothing to wait for but the 20 ms window
    assert len(out) == 3
    out += p.release_due(1.2201)
    assert _pairs(out)[3] == (3, None) and [c for c, _ in _pairs(out)] == [0, 1, 2, 3]


def test_stream_equal_distance_keeps_the_earlier_depth():
    p = StreamPairer()
    p.depth(2.000, "early")
    p.colour(2.010, 0)
    assert _pairs(p.depth(2.020, "late")) == [(0, "early")]


def test_stream_next_colour_releases_the_waiting_one():
    p = StreamPairer()
    p.colour(1.0, 0)
    assert _pairs(p.colour(1.033, 1)) == [(0, None)]
    assert _pairs(p.flush()) == [(1, None)]


def test_stream_depth_read_before_colour_from_another_queue_pairs_at_once():
    # OpenNI2: the depth queue may run ahead, so a depth later than the colour is already known
    p = StreamPairer()
    p.depth(5.000, "d0")
    p.depth(5.034, "d1")
    p.depth(5.066, "d2")
    done = p.colour(5.030, 0)       # d1 is 4 ms after, and a later depth was seen: final
    assert [(x.colour, x.depth, x.depth_time) for x in done] == [(0, "d1", 5.034)]
    # a late (out-of-order) earlier depth still counts while the colour waits
    q = StreamPairer()
    q.colour(7.000, 0)
    assert q.depth(6.995, "near") == []
    assert _pairs(q.depth(7.033, "later")) == [(0, "near")]


def test_stream_reset_forgets_depths():
    p = StreamPairer()
    p.depth(1.0, "a")
    p.reset()
    p.colour(1.001, 0)
    assert _pairs(p.flush()) == [(0, None)]


def test_recordings_do_not_import_the_capture_backends():
    code = ("import sys, kinect_nav.recordings; "
            "print(sorted(m for m in sys.modules if m.startswith('kinect_nav.capture')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "['kinect_nav.capture', 'kinect_nav.capture.pairing']"
