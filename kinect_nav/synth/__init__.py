"""Synthetic greenhouse RGB-D scenes with exact ground truth (``kinect-nav synth``).

* :mod:`.scene` -- the scene model (corridor, plant rows, greenhouse) built from a seed;
* :mod:`.render` -- the per-frame ray-caster / polygon rasteriser;
* :mod:`.sensor` -- the Kinect v1 depth and colour sensor models;
* :mod:`.truth` -- sensor pose, steering truth, edge label maps;
* :mod:`.scenarios` -- the scenario families;
* :mod:`.suite` -- writing recordings (TUM / fakenect layout) with truth, and the suite.

See docs/synth.md.
"""

from kinect_nav.synth.suite import FrameRenderer, generate, generate_suite
from kinect_nav.synth.scenarios import FAMILIES, SCENARIOS, get_scenario, scenario_names

__all__ = ["FrameRenderer", "generate", "generate_suite", "FAMILIES", "SCENARIOS", "get_scenario",
           "scenario_names"]
