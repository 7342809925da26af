"""Shared fixtures: paths to the real Kinect frames (skipped when absent); randomised synth recordings."""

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


@pytest.fixture(scope="session")
def random_recording(tmp_path_factory):
    """A factory: ``random_recording(seed, index, family, frames, lamps, fog)`` writes recording
    ``index`` of ``kinect-nav synth --random ... --seed seed`` (``--no-lamps`` / ``--no-fog``
    where ``lamps`` / ``fog`` is False; it must be of ``family``) with ``frames`` frames and returns
    its directory."""
    from kinect_nav.synth.randomized import random_draw
    from kinect_nav.synth.suite import generate_scenario

    def make(seed: int, index: int, family: str, frames: int = 1, lamps: bool = True, fog: bool = True) -> Path:
        sc, draw = random_draw(seed, index, lamps, fog)
        assert draw["family"] == family
        out = tmp_path_factory.mktemp(f"rand{seed}_{index}") / sc.name
        generate_scenario(out, sc, frames=frames, seed=seed, spec=("random", seed, index, lamps, fog))
        return out

    return make

