"""libfreenect 0.5 through ctypes: the library, its structs and the prototypes the backend calls.

Uses libfreenect's callback API (the sync wrapper ``libfreenect_sync`` is not
used: over fakenect it fails to load, drops frames and hangs at the end).
``freenect_find_video_mode`` / ``freenect_find_depth_mode`` return
``struct freenect_frame_mode`` BY VALUE, declared below exactly as in
libfreenect.h 0.5.  The same prototypes serve Debian's fakenect library, which
the dynamic loader picks instead when ``LD_LIBRARY_PATH`` names its directory
(see :mod:`kinect_nav.capture.freenect.fakenect`).
"""

from __future__ import annotations

import ctypes
import threading
from typing import Optional

from kinect_nav.errors import BackendUnavailable

LIBRARY = "libfreenect.so.0.5"
INSTALL_HINT = "apt-get install libfreenect0.5 (and libfreenect-bin for fakenect playback)"
UDEV_HINT = "check the USB connection and permissions (udev rule systemd/60-kinect-nav.rules)"

# libfreenect.h 0.5 enums
FREENECT_RESOLUTION_MEDIUM = 1
FREENECT_VIDEO_RGB = 0
FREENECT_DEPTH_11BIT = 0
FREENECT_DEVICE_MOTOR = 0x01
FREENECT_DEVICE_CAMERA = 0x02
FREENECT_LOG_WARNING = 2
LIBUSB_ERROR_INTERRUPTED = -10

#: the only modes used (and the only ones fakenect supports): MEDIUM, 640x480
WIDTH, HEIGHT = 640, 480


class FrameMode(ctypes.Structure):
    """``freenect_frame_mode`` (libfreenect.h 0.5): 24 bytes, returned by value."""

    _fields_ = [
        ("reserved", ctypes.c_uint32),
        ("resolution", ctypes.c_int),          # freenect_resolution
        ("format", ctypes.c_int32),            # union {int32 dummy; video_format; depth_format}
        ("bytes", ctypes.c_int32),
        ("width", ctypes.c_int16),
        ("height", ctypes.c_int16),
        ("data_bits_per_pixel", ctypes.c_int8),
        ("padding_bits_per_pixel", ctypes.c_int8),
        ("framerate", ctypes.c_int8),
        ("is_valid", ctypes.c_int8),
    ]


class RawTiltState(ctypes.Structure):
    """``freenect_raw_tilt_state``: int16 x, y, z; int8 tilt_angle; tilt_status (enum)."""

    _fields_ = [("accelerometer_x", ctypes.c_int16), ("accelerometer_y", ctypes.c_int16),
                ("accelerometer_z", ctypes.c_int16), ("tilt_angle", ctypes.c_int8),
                ("tilt_status", ctypes.c_int)]


class Timeval(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_usec", ctypes.c_long)]


#: ``freenect_video_cb`` / ``freenect_depth_cb``: (device, buffer, 32-bit sensor stamp)
CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32)

_LIB: Optional[ctypes.CDLL] = None
_LIB_LOCK = threading.Lock()


def load_library() -> ctypes.CDLL:
    """libfreenect (or fakenect, by LD_LIBRARY_PATH) with its prototypes declared, loaded once.

    Raises :class:`BackendUnavailable` (with the package to install) when it is
    missing or is not libfreenect 0.5.
    """
    global _LIB
    with _LIB_LOCK:
        if _LIB is not None:
            return _LIB
        try:
            lib = ctypes.CDLL(LIBRARY)
        except OSError as exc:
            raise BackendUnavailable(f"freenect capture: cannot load {LIBRARY} ({exc}); "
                                     f"install it: {INSTALL_HINT}") from exc
        vp, i, P = ctypes.c_void_p, ctypes.c_int, ctypes.POINTER
        protos = {
            "freenect_init": (i, [P(vp), vp]),
            "freenect_shutdown": (i, [vp]),
            "freenect_set_log_level": (None, [vp, i]),
            "freenect_select_subdevices": (None, [vp, i]),
            "freenect_num_devices": (i, [vp]),
            "freenect_open_device": (i, [vp, P(vp), i]),
            "freenect_close_device": (i, [vp]),
            "freenect_find_video_mode": (FrameMode, [i, i]),
            "freenect_find_depth_mode": (FrameMode, [i, i]),
            "freenect_set_video_mode": (i, [vp, FrameMode]),
            "freenect_set_depth_mode": (i, [vp, FrameMode]),
            "freenect_set_video_callback": (None, [vp, CALLBACK]),
            "freenect_set_depth_callback": (None, [vp, CALLBACK]),
            "freenect_start_video": (i, [vp]),
            "freenect_start_depth": (i, [vp]),
            "freenect_stop_video": (i, [vp]),
            "freenect_stop_depth": (i, [vp]),
            "freenect_process_events_timeout": (i, [vp, P(Timeval)]),
            "freenect_update_tilt_state": (i, [vp]),
            "freenect_get_tilt_state": (P(RawTiltState), [vp]),
        }
        for name, (res, args) in protos.items():
            try:
                fn = getattr(lib, name)
            except AttributeError as exc:
                raise BackendUnavailable(f"freenect capture: {LIBRARY} lacks {name}: not libfreenect 0.5; "
                                         f"install {INSTALL_HINT}") from exc
            fn.restype = res
            fn.argtypes = args
        _LIB = lib
        return lib


def is_fakenect(lib: ctypes.CDLL) -> bool:
    """fakenect exports its helpers ``sleep_highres``/``get_time``; the real library does not."""
    return hasattr(lib, "sleep_highres")
