"""The closed-loop bench: the real daemon drives a simulated robot down a synthetic row.

``kinect-nav sim`` (:mod:`.runner`) runs ``kinect-nav run`` unchanged against two
simulated pieces that share one lock-step clock (docs/sim.md):

* :mod:`.capture`: the ``sim`` capture backend, rendering each frame from the
  robot's pose in a synthetic greenhouse (:mod:`.world`, :mod:`.render`);
* the mock controller (``firmware_io.mock``) with a motion model
  (:mod:`.motion`) that integrates each DRIVE through a steering law.

:mod:`.clock` is the lock-step clock between them, :mod:`.report` the measures
of a run (cross-track error, stops, collisions, a top-down PNG).
"""
