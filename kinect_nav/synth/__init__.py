"""Synthetic greenhouse RGB-D scenes with exact ground truth (``kinect-nav synth``).

* :mod:`.scene` -- the scene model (corridor, plant rows, greenhouse) built from a seed;
* :mod:`.render` -- the per-frame ray-caster / polygon rasteriser;
* :mod:`.sensor` -- the Kinect v1 depth and colour sensor models;
* :mod:`.truth` -- sensor pose, steering truth, edge label maps;
* :mod:`.scenarios` -- the scenario families;
* :mod:`.randomized` -- randomised scenarios drawn from (seed, index);
* :mod:`.suite` -- writing recordings (TUM / fakenect layout) with truth, the suite and the
  random suite; ``FrameRenderer.render_pose`` renders a scene from any sensor pose.

See docs/synth.md.
"""

from kinect_nav.synth.suite import FrameRenderer, generate, generate_random, generate_scenario, generate_suite
from kinect_nav.synth.scenarios import FAMILIES, SCENARIOS, get_scenario, scenario_names
from kinect_nav.synth.randomized import random_draw, random_scenario

__all__ = ["FrameRenderer", "generate", "generate_random", "generate_scenario", "generate_suite", "FAMILIES",
           "SCENARIOS", "get_scenario", "scenario_names", "random_draw", "random_scenario"]
