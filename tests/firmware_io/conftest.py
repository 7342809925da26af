"""Fixtures of the firmware_io tests: a mock controller on a real pty and a raw test host."""

from __future__ import annotations

import pytest
from fio_helpers import RawHost

from firmware_io.mock import MockController


@pytest.fixture
def mock(tmp_path):
    m = MockController(log_path=str(tmp_path / "mock.jsonl"), seed=1).start()
    yield m
    m.stop()


@pytest.fixture
def host(mock):
    h = RawHost(mock.path)
    yield h
    h.close()
