"""The navigation daemon behind ``kinect-nav run`` (docs/daemon.md).

* :mod:`.loop`: :class:`Daemon`, the per-frame loop with its failsafes;
* :mod:`.policy`: :class:`SafetyPolicy`, what is sent to the controller when;
* :mod:`.sdnotify`: :class:`Notifier`, sd_notify(3) by hand (READY, WATCHDOG, STATUS);
* :mod:`.stats`: counters and the one-line ``key=value`` status line;
* :mod:`.logsetup`: stderr logging fit for journald.
"""

from kinect_nav.daemon.loop import Daemon
from kinect_nav.daemon.policy import DriveCommand, SafetyPolicy, StopCommand, speed_limit
from kinect_nav.daemon.sdnotify import Notifier

__all__ = ["Daemon", "SafetyPolicy", "DriveCommand", "StopCommand", "speed_limit", "Notifier"]
