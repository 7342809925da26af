"""The one back-off rule of the link and the daemon."""

from __future__ import annotations

import pytest

from firmware_io.backoff import Backoff


def test_backoff_doubles_from_the_first_wait_to_the_cap():
    b = Backoff(0.5, 5.0)
    waits, w = [], None
    for _ in range(7):
        w = b.next(w)
        waits.append(w)
    assert waits == [0.5, 1.0, 2.0, 4.0, 5.0, 5.0, 5.0]


def test_backoff_cap_below_the_first_wait_is_the_first_wait():
    b = Backoff(0.3, 0.1)
    assert b.max_s == 0.3 and b.next(b.next(None)) == 0.3


def test_backoff_refuses_a_wait_that_is_not_positive():
    with pytest.raises(ValueError):
        Backoff(0.0, 1.0)
