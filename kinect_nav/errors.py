"""The exception tree of :mod:`kinect_nav`.

Every error the package raises on purpose derives from :class:`KinectNavError`.
Low-level errors (OSError, cv2.error, yaml.YAMLError, ctypes failures) are
translated at the boundary with ``raise ... from``.  The CLI turns any
:class:`KinectNavError` into one line on stderr and the exit status in
``exit_code``.

``retryable`` tells the daemon's camera supervisor what to do with an error of
opening or reading the camera: retry it with back-off while the robot is held
stopped (the device may come back: :class:`DeviceLost`,
:class:`CaptureTimeout`, :class:`BackendUnavailable`), or not (a configuration
mistake or a recording that cannot be read: the daemon refuses to start;
:class:`EndOfStream`: the stream is over).
"""

from __future__ import annotations


class KinectNavError(Exception):
    """Base of every error raised on purpose by kinect_nav."""

    exit_code = 1
    #: the camera supervisor retries it with back-off (see the module docstring)
    retryable = False


class ConfigError(KinectNavError):
    """A configuration (or calibration) file is missing, malformed or invalid.

    The message always names the file, the key path and the problem.
    """

    exit_code = 2

    def __init__(self, source: str, key: str, problem: str):
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


class UsageError(KinectNavError):
    """The command line asks for something impossible."""

    exit_code = 2


class RecordingError(KinectNavError):
    """A recording directory cannot be read at all (not a single bad frame)."""


class CalibrationError(KinectNavError):
    """The floor or mount could not be calibrated from the data."""


class CaptureError(KinectNavError):
    """Base of camera capture errors (retryable unless a subclass says otherwise)."""

    retryable = True


class BackendUnavailable(CaptureError):
    """The capture library or device is not installed or not present."""


class DeviceLost(CaptureError):
    """The camera stopped delivering frames; the backend can be reopened."""


class CaptureTimeout(CaptureError):
    """No frame arrived within the requested timeout."""


class EndOfStream(CaptureError):
    """A finite source (a recording) has no more frames (a looping one never raises it)."""

    retryable = False


class MotorDeviceError(CaptureError):
    """The Kinect's motor/accelerometer USB device is absent or not accessible."""


class RecordingUnavailable(RecordingError, BackendUnavailable):
    """The files capture backend cannot open its recording (both a RecordingError and
    a BackendUnavailable, so either handler catches it).  Not retryable: a recording
    does not appear later."""

    retryable = False


class SimError(KinectNavError):
    """A closed-loop simulation (``kinect-nav sim``) could not run to its end."""
