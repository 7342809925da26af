"""The drive-test benchmark's randomised rows travel to worker processes (``--workers``) as plain
data, and a worker draws the same scenario again from them."""

from __future__ import annotations

import importlib.util
import pickle
import sys
from pathlib import Path

from kinect_nav.synth.randomized import random_scenario

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(_BENCH))          # as when the script runs: its folder on sys.path (machine.py)
try:
    _SPEC = importlib.util.spec_from_file_location("drive_test", _BENCH / "drive_test.py")
    drive_test = importlib.util.module_from_spec(_SPEC)
    _SPEC.loader.exec_module(drive_test)
finally:
    sys.path.remove(str(_BENCH))


def test_random_rows_pickle_and_name_the_scenario_a_worker_draws_again():
    rows = drive_test._random_rows(3, 9201)
    assert len(rows) == 3
    back = pickle.loads(pickle.dumps(rows))      # what ProcessPoolExecutor does with a job
    for name, offset, yaw, row_end, draw in back:
        sc = random_scenario(*draw)
        assert sc.name == name and sc.positive
    assert [r[3] for r in back] == [False, False, True]      # the last row is the row end


def _result(**kw):
    r = {"scenario": "paper_concrete", "row_end": False, "end": "goal reached", "distance_made_good_m": 8.0,
         "cross_track_steady_cm": {"mean": 0.2, "p95": 0.5}, "collisions": 0, "stuck": False, "stuck_s": 0.0}
    r.update(kw)
    return r


def test_a_row_not_driven_in_the_time_limit_misses_a_target():
    """A row that stops and starts without any stop of 2 s, but does not reach its goal in the time
    limit, was not driven: the verdict names it (it had printed 'all met')."""
    assert drive_test.verdict([_result()]) == []
    slow = drive_test.verdict([_result(end="time limit", distance_made_good_m=5.86)])
    assert len(slow) == 1 and "time limit" in slow[0] and "5.86 m" in slow[0]
    stuck = drive_test.verdict([_result(end="stood still", stuck=True, stuck_s=3.1, distance_made_good_m=2.1)])
    assert stuck == ["paper_concrete: stuck 3.1 s"]
