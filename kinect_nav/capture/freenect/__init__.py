"""The ``freenect`` backend: a Kinect v1 through libfreenect 0.5 (ctypes), or a fakenect playback.

* :mod:`~kinect_nav.capture.freenect.bindings`: the library, its structs and prototypes;
* :mod:`~kinect_nav.capture.freenect.source`: :class:`FreenectSource`, the
  ``CaptureSource``, and its two pairers;
* :mod:`~kinect_nav.capture.freenect.fakenect`: playing a fakenect-layout
  recording (the environment, the played TIMEs, unplayable files).

Importing this package loads no library; ``FreenectSource.open()`` does.
"""

from kinect_nav.capture.freenect.fakenect import check_playable, fakenect_env, fakenect_library_dir, played_times
from kinect_nav.capture.freenect.source import ArrivalPairer, FreenectSource, PlaybackPairer

__all__ = ["ArrivalPairer", "FreenectSource", "PlaybackPairer", "check_playable", "fakenect_env",
           "fakenect_library_dir", "played_times"]
