"""RGB-D capture: one interface, three backends chosen by ``capture.backend``.

>>> from kinect_nav.capture import open_capture
>>> with open_capture(cfg) as cam:            # CaptureSource; open() on enter
...     frame = cam.read(timeout_s=1.0)       # the newest frame; Frame.arrival = time.monotonic()

* ``files``: a recording (TUM or fakenect layout), paced or not, looping or not;
* ``freenect``: a Kinect v1 through libfreenect (ctypes; also fakenect playback);
* ``openni2``: OpenNI2 devices through the ``openni`` package and libOpenNI2;
* ``sim``: a synthetic row rendered from a simulated robot's pose (``kinect-nav sim``, docs/sim.md).

See docs/capture.md.
"""

from __future__ import annotations

import os
from pathlib import Path

from kinect_nav.capture.base import CaptureSource, CaptureStats
from kinect_nav.config import Config
from kinect_nav.errors import ConfigError
from kinect_nav.geometry import Mount
from kinect_nav.recordings.calibration import Calibration, default_calibration, load_calibration

__all__ = ["CaptureSource", "CaptureStats", "open_capture", "config_mount", "live_calibration"]


def config_mount(config: Config) -> Mount:
    m = config.sensor.mount
    return Mount(height_m=m.height_m, tilt_down_deg=m.tilt_down_deg, roll_deg=m.roll_deg)


def live_calibration(config: Config) -> Calibration:
    """Calibration of a live sensor: ``capture.calibration`` if set, else the Kinect v1 defaults.

    The mount is ``sensor.mount`` unless the calibration file gives one (the file,
    written by ``kinect-nav calibrate``, wins, as on replay).
    """
    defaults = default_calibration("fakenect", config_mount(config))
    path = config.capture.calibration
    if not path:
        return defaults
    if not Path(path).is_file():
        raise ConfigError("<config>", "capture.calibration", f"{path}: no such file")
    return load_calibration(path, defaults)


def open_capture(config: Config, keep_all: bool = False) -> CaptureSource:
    """The source named by ``capture.backend``, not yet opened.

    ``keep_all``: queue every frame instead of keeping only the newest (for
    ``kinect-nav record``, which must not drop frames a camera delivered).
    Raises :class:`~kinect_nav.errors.BackendUnavailable` (with the Debian
    package to install) when the backend's library is missing.
    """
    c = config.capture
    if c.backend == "files":
        from kinect_nav.capture.files import FilesSource

        if not c.path:
            raise ConfigError("<config>", "capture.path", "is empty: the files backend needs a recording directory")
        return FilesSource(c.path, mount=config_mount(config), realtime=c.realtime, loop=c.loop,
                           keep_all=keep_all)
    if c.backend == "freenect":
        from kinect_nav.capture.freenect import FreenectSource

        calib = live_calibration(config)
        played = os.environ.get("FAKENECT_PATH")
        if not c.calibration and played and (Path(played) / "calibration.yaml").is_file():
            # fakenect playback: the played recording's own calibration, as the files backend reads it
            calib = load_calibration(Path(played) / "calibration.yaml",
                                     default_calibration("fakenect", config_mount(config)))
        return FreenectSource(calib, device=c.device, keep_all=keep_all)
    if c.backend == "openni2":
        from kinect_nav.capture.openni2 import OpenNI2Source

        return OpenNI2Source(config, device=c.device, keep_all=keep_all)
    if c.backend == "sim":
        from kinect_nav.sim.capture import SimSource

        return SimSource.from_config(config, keep_all=keep_all)
    raise ConfigError("<config>", "capture.backend", f"unknown backend {c.backend!r}")  # pragma: no cover
