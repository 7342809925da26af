"""GcWatch: the garbage collector's pauses counted and timed."""

from __future__ import annotations

import gc

import pytest

from kinect_nav.daemon.gcwatch import GcWatch
from kinect_nav.daemon.stats import LoopStats


@pytest.fixture
def watch():
    w = GcWatch().install()
    yield w
    w.remove()


def test_full_collections_are_counted_and_timed(watch):
    before = watch.collections
    gc.collect(0)
    gc.collect(2)
    gc.collect(2)
    assert watch.collections >= before + 3
    full, longest = watch.window()
    assert full >= 2
    assert longest > 0.0 and watch.max_pause_s >= longest
    # the window resets; the totals do not
    assert watch.window(reset=False) == (0, 0.0)
    assert watch.full >= 2


def test_removed_watch_counts_nothing():
    w = GcWatch().install()
    w.remove()
    gc.collect(2)
    assert w.collections == 0 and w.window() == (0, 0.0)


def test_status_line_shows_the_window_of_pauses():
    line = LoopStats().status_line(gc_window=(2, 0.0123))
    assert "gc_full=2" in line and "gc_max_ms=12.3" in line
    assert "gc_" not in LoopStats().status_line()
