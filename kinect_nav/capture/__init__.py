"""RGB-D capture: one interface, backends chosen by ``capture.backend`` from :data:`BACKENDS`.

>>> from kinect_nav.capture import open_capture
>>> with open_capture(cfg) as cam:            # CaptureSource; open() on enter
...     frame = cam.read(timeout_s=1.0)       # the newest frame; Frame.arrival = time.monotonic()

* ``files``: a recording (TUM or fakenect layout), paced or not, looping or not;
* ``freenect``: a Kinect v1 through libfreenect (ctypes; also fakenect playback);
* ``openni2``: OpenNI2 devices through the ``openni`` package and libOpenNI2;
* ``sim``: frames rendered from a simulated robot's pose (``kinect-nav sim``, docs/sim.md).

**Adding a backend** is one class and one registry entry: a
:class:`~kinect_nav.capture.base.CaptureSource` subclass with the classmethod
``from_config(config, keep_all=False)``, and its ``"module:Class"`` path in
:data:`BACKENDS` (or, from outside this package, ``register_backend(name, cls)``
before ``open_capture``).  Paths are imported only when their backend is opened,
so no backend's library is loaded by another's users.  The name must also be
accepted by ``capture.backend`` in ``kinect_nav/config.py``.

This package imports nothing heavy at import time (the interface and the
backends load on first use), so that :mod:`kinect_nav.recordings` can use
:mod:`kinect_nav.capture.pairing` without importing the backends.

See docs/capture.md.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Union

from kinect_nav.errors import BackendUnavailable, ConfigError

if TYPE_CHECKING:
    from kinect_nav.capture.base import CaptureSource
    from kinect_nav.config import Config
    from kinect_nav.geometry import Mount
    from kinect_nav.recordings.calibration import Calibration

__all__ = ["BACKENDS", "CaptureSource", "CaptureStats", "backend_class", "config_mount", "live_calibration",
           "open_capture", "register_backend"]

#: backend name (``capture.backend``) -> its class, or ``"module:Class"`` imported on first use
BACKENDS: dict[str, Union[str, type]] = {
    "files": "kinect_nav.capture.files:FilesSource",
    "freenect": "kinect_nav.capture.freenect:FreenectSource",
    "openni2": "kinect_nav.capture.openni2:OpenNI2Source",
    "sim": "kinect_nav.sim.capture:SimSource",
}


def register_backend(name: str, cls: Union[str, type]) -> None:
    """Make ``capture.backend: <name>`` open ``cls`` (a CaptureSource subclass or ``"module:Class"``).

    Registering an existing name replaces it.
    """
    if not name or not isinstance(name, str):
        raise ValueError(f"a backend name is a non-empty string, got {name!r}")
    BACKENDS[name] = cls


def backend_class(name: str) -> type:
    """The class registered as ``name``, imported if it is still a path.

    Raises :class:`ConfigError` (key ``capture.backend``, listing the names) for
    an unknown name, :class:`BackendUnavailable` when the module cannot be imported.
    """
    try:
        entry = BACKENDS[name]
    except KeyError:
        raise ConfigError("<config>", "capture.backend",
                          f"unknown backend {name!r}; known: {', '.join(sorted(BACKENDS))}") from None
    if not isinstance(entry, str):
        return entry
    module, _, attr = entry.partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise BackendUnavailable(f"capture backend {name!r}: cannot load {entry} ({exc})") from exc
    BACKENDS[name] = cls
    return cls


def open_capture(config: "Config", keep_all: bool = False) -> "CaptureSource":
    """The source named by ``capture.backend``, not yet opened: ``BACKENDS[name].from_config(config, keep_all)``.

    ``keep_all``: queue every frame instead of keeping only the newest (for
    ``kinect-nav record``, which must not drop frames a camera delivered).
    Raises :class:`ConfigError` for an unknown backend or a setting it cannot
    use; ``open()`` raises :class:`~kinect_nav.errors.BackendUnavailable` (with
    the Debian package to install) when the backend's library is missing.
    """
    return backend_class(config.capture.backend).from_config(config, keep_all=keep_all)


def config_mount(config: "Config") -> "Mount":
    """``sensor.mount`` as a :class:`~kinect_nav.geometry.Mount`."""
    from kinect_nav.geometry import Mount

    m = config.sensor.mount
    return Mount(height_m=m.height_m, tilt_down_deg=m.tilt_down_deg, roll_deg=m.roll_deg)


def live_calibration(config: "Config") -> "Calibration":
    """Calibration of a live sensor: ``capture.calibration`` if set, else the Kinect v1 defaults.

    The mount is ``sensor.mount`` unless the calibration file gives one (the file,
    written by ``kinect-nav calibrate``, wins, as on replay).
    """
    from kinect_nav.recordings.calibration import default_calibration, load_calibration

    defaults = default_calibration("fakenect", config_mount(config))
    path = config.capture.calibration
    if not path:
        return defaults
    if not Path(path).is_file():
        raise ConfigError("<config>", "capture.calibration", f"{path}: no such file")
    return load_calibration(path, defaults)


def __getattr__(name: str):
    # the interface, loaded on first use (see the module docstring)
    if name in ("CaptureSource", "CaptureStats"):
        from kinect_nav.capture import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
