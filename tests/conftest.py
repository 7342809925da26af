"""Shared fixtures: paths to the real Kinect frames (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
REAL_DATA = Path(os.environ.get("KINECT_NAV_REAL_DATA", REPO.parent / "shared" / "data" / "kinect-v1-real"))


@pytest.fixture
def real_data() -> Path:
    if not (REAL_DATA / "NYU_depth.pgm").is_file():
        pytest.skip(f"real Kinect frames not found at {REAL_DATA} (set KINECT_NAV_REAL_DATA)")
    return REAL_DATA
