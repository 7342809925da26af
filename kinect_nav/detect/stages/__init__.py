"""The detector's stages, one module each; :mod:`kinect_nav.detect.compositions` chains them.

A stage is a callable ``stage(state) -> bool`` with a ``name`` (its key in the
per-stage timings): it reads what earlier stages left in the
:class:`~kinect_nav.detect.state.FrameState` and adds its own results.  False
ends the frame early (too few corridor candidates: no corridor).  Options that
differ between the detector's modes are constructor arguments, so each mode is a
composition of the same stages, not a branch inside them.

| module | stage | the paper's step |
| --- | --- | --- |
| ``prepare`` | the region of interest below the horizon, reduced | - |
| ``floor`` | valid points, floor-height candidates, this frame's floor plane | 1, 2 |
| ``palette`` | octree quantisation, the dominant colour(s) | 3 |
| ``regions`` | corridor-candidate and dominant-colour binary maps | 4, 5 |
| ``roots`` | root edges, split by the corridor's centre line | 6 |
| ``canny`` | Canny of the median-filtered grey ROI | 7 |
| ``growth`` | corresponding edges, guard band, directional growth | 8, 9 |
| ``bridge`` | gaps bridged, foot points, refinement (beyond the paper) | - |
| ``verify`` | proposals verified in the floor plane, the corridor decided | - |
| ``depth_edges`` | the depth-only baseline's region boundaries | - |
"""
