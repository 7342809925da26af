"""The navigation daemon behind ``kinect-nav run`` (docs/daemon.md).

* :mod:`.loop`: :class:`Daemon`, the detection thread's loop with its failsafes;
* :mod:`.camera`: :class:`~.camera.CameraSupervisor`, the capture thread, its
  hand-off of the newest frame and the camera's reopen with back-off;
* :mod:`.watchdog`: :class:`~.watchdog.LinkWatchdog`, the motor link's state and liveness;
* :mod:`.reporter`: :class:`~.reporter.StatusReporter`, the status line and ``STATUS=``;
* :mod:`.contracts`: the ``typing.Protocol`` of the capture source, the pipeline and the link;
* :mod:`.policy`: :class:`SafetyPolicy`, what is sent to the controller when;
* :mod:`.sdnotify`: :class:`Notifier`, sd_notify(3) by hand (READY, WATCHDOG, STATUS);
* :mod:`.stats`: counters and the one-line ``key=value`` status line;
* :mod:`.logsetup`: stderr logging fit for journald.
"""

from kinect_nav.daemon.loop import Daemon
from kinect_nav.daemon.policy import DriveCommand, SafetyPolicy, StopCommand, speed_limit
from kinect_nav.daemon.sdnotify import Notifier

__all__ = ["Daemon", "SafetyPolicy", "DriveCommand", "StopCommand", "speed_limit", "Notifier"]
