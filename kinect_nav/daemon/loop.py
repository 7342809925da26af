"""The navigation loop behind ``kinect-nav run``: capture -> detect -> policy -> motor link.

Two threads, so that the daemon is never behind the camera:

* the **capture thread** (:class:`~kinect_nav.daemon.camera.CameraSupervisor`)
  reads and decodes frames and hands the newest one over; it also reopens a
  failing camera with back-off;
* the **detection thread** (this loop, the process's main thread) takes the
  newest frame, runs the detector and steering, decides the command and
  queues it on the link::

      item    = handoff.get(...)              # the NEWEST frame (older ones were dropped and counted),
                                              # or what the camera did (down, up, ended)
      result  = pipeline.process(frame)       # the same Pipeline as `kinect-nav replay`
      command = policy.decide(result)         # DRIVE or STOP(reason), see policy.py
      link.drive(...) / link.stop(reason)     # non-blocking: the link's writer thread sends it
      tick()                                  # watchdog, status line, STATUS=, signals

  Each frame's result passes through :meth:`Daemon._on_result`, each command
  through :meth:`Daemon._send`, each status line through :meth:`Daemon._report`.

Failures, none of which ends the loop:

* a bad frame (``frame.ok`` False) or a detector exception: counted, treated as a
  frame without a detection (policy: STOP(low confidence), then STOP(corridor lost));
* the camera failing (:class:`CaptureTimeout`, :class:`DeviceLost`, any other
  retryable :class:`CaptureError`): STOP(sensor fault) at once, repeated at every
  reopen attempt and at least once a second; the capture thread closes the source
  and reopens it after ``capture.reopen_initial_s``, doubling to
  ``capture.reopen_max_s``; on success the detector's temporal filter and the
  policy's dropout count are reset;
* the motor link down (:class:`~kinect_nav.daemon.watchdog.LinkWatchdog`): the
  link reconnects by itself with its own back-off; commands sent meanwhile are
  discarded by the link (the controller's failsafe has stopped the robot).

Ends: SIGTERM/SIGINT (exit 0), the end of a non-looping recording (exit 0);
both close the link, which sends STOP(3 shutdown).  A camera error that is not
retryable at start (a recording that cannot be read, a configuration mistake)
ends the start, after STOP(shutdown).  SIGHUP reloads the configuration file
(with the same ``--set`` overrides); an invalid file is refused with one error
line and the running configuration kept.

systemd (:mod:`.sdnotify`): ``READY=1`` after the first attempt to open the
camera and the link, with ``STATUS=`` naming what is degraded (the service is
useful while degraded: it keeps the robot stopped and retries); ``WATCHDOG=1``
only from this loop, only while it makes progress (frames processed, or the
camera down and its reopen schedule kept), the capture thread is not stuck and
the link's writer is being served; ``STATUS=`` with live figures at every
status line.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from typing import Callable, Optional

from firmware_io.errors import FirmwareIOError
from firmware_io.protocol import StopReason
from kinect_nav.daemon.camera import CameraDown, CameraSupervisor, CameraUp, Event, StreamEnded
from kinect_nav.daemon.contracts import FramePipeline, FrameSource, Link, ProcessedFrame
from kinect_nav.daemon.gcwatch import GcWatch
from kinect_nav.daemon.policy import Command, DriveCommand, SafetyPolicy, StopCommand
from kinect_nav.daemon.reporter import StatusReporter
from kinect_nav.daemon.sdnotify import Notifier
from kinect_nav.daemon.stats import LoopStats
from kinect_nav.daemon.watchdog import LinkWatchdog
from kinect_nav.errors import KinectNavError
from kinect_nav.recordings.calibration import Calibration
from kinect_nav.recordings.frame import Frame
from kinect_nav.telemetry import NullTelemetry, open_telemetry

log = logging.getLogger(__name__)

#: longest wait of the detection thread for a frame (signals, watchdog, status line)
IDLE_STEP_S = 0.1
#: STOP(sensor fault) is repeated at least this often while the camera is down
FAULT_REPEAT_S = 1.0
#: processing one frame longer than this is logged as slow (a quarter of the
#: watchdog interval when that is shorter)
SLOW_ITERATION_S = 1.0
#: a DRIVE whose frame is older than this many frame periods is counted as late
LATE_PERIODS = 1.5
#: the frame period assumed for that until the camera's own is measured (its first 5 frames): the Kinect's 30 fps
NOMINAL_PERIOD_S = 1.0 / 30.0


def _default_capture_factory(config) -> FrameSource:
    from kinect_nav.capture import open_capture

    return open_capture(config)


def _default_pipeline_factory(config, calibration: Calibration) -> FramePipeline:
    from kinect_nav.pipeline import Pipeline

    return Pipeline(config, calibration)


def _default_link_factory(serial_cfg) -> Link:
    from firmware_io.link import MotorLink

    return MotorLink.from_config(serial_cfg)


def set_opencv_threads(n: int) -> None:
    """OpenCV's worker threads for the detector (``daemon.opencv_threads``; 0: OpenCV's default, one
    per core).  OpenCV reads 0 as "no threads" and a negative count as its default, hence the -1."""
    import cv2

    cv2.setNumThreads(n if n > 0 else -1)
    log.debug("OpenCV threads: %d", cv2.getNumThreads())


def _warn_thresholds(config) -> None:
    """Say so where replay's ``detected`` (steering.min_confidence) and the daemon's DRIVE
    (daemon.min_confidence) part: both are 0.5 by default, and docs/conventions.md reads replay's
    detected as what the robot steers by."""
    s, d = config.steering.min_confidence, config.daemon.min_confidence
    if abs(s - d) > 1e-9:
        log.warning("steering.min_confidence (%g) differs from daemon.min_confidence (%g): the frames replay "
                    "calls detected are not the frames the robot drives on", s, d)


class Daemon:
    """The navigation loop (see the module docstring).

    The factories build the collaborators (:mod:`.contracts`) from the
    configuration; the defaults are the real pieces.
    """

    def __init__(self, config, *, config_loader: Optional[Callable[[], object]] = None,
                 capture_factory: Callable[[object], FrameSource] = _default_capture_factory,
                 pipeline_factory: Callable[[object, Calibration], FramePipeline] = _default_pipeline_factory,
                 link_factory: Callable[[object], Link] = _default_link_factory,
                 notifier: Optional[Notifier] = None):
        self.config = config
        self.config_loader = config_loader
        self.pipeline_factory = pipeline_factory
        self.notifier = notifier if notifier is not None else Notifier()
        self.policy = SafetyPolicy(config.daemon)
        self.stats = LoopStats()
        self.camera = CameraSupervisor(config, capture_factory)
        self.link = LinkWatchdog(link_factory, config.serial)
        self.gcwatch = GcWatch()
        self.reporter = StatusReporter(self.stats, self.camera, self.link, self.notifier,
                                       config.daemon.status_interval_s, self.gcwatch)
        self.pipeline: Optional[FramePipeline] = None
        self._calibration: Optional[Calibration] = None
        self._stop_requested = threading.Event()
        self._reload_requested = threading.Event()
        self.exit_reason = ""
        self._camera_down = False
        self._last_fault_stop = -math.inf
        self._progress = False
        self._bad_logged = 0
        self._last_index: Optional[int] = None
        self._frame_started = 0.0           # when the detection thread took the current frame (monotonic)
        self._frame_cpu = 0.0               # the detection thread's CPU time then (time.thread_time)
        self.telemetry = NullTelemetry()   # MCAP/live outputs, started in run()

    # ------------------------------------------------------------------ control (signal-safe)
    def request_stop(self, reason: str = "requested") -> None:
        if not self.exit_reason:
            self.exit_reason = reason
        self._stop_requested.set()

    def request_reload(self) -> None:
        self._reload_requested.set()

    def install_signal_handlers(self) -> None:
        def on_term(signum, _frame):
            self.request_stop(signal.Signals(signum).name)

        def on_hup(_signum, _frame):
            self.request_reload()

        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        signal.signal(signal.SIGHUP, on_hup)

    # ------------------------------------------------------------------ main
    def run(self) -> int:
        """Run until stopped; returns the exit status (0 for every planned end)."""
        log.info("starting: capture %s %s, motor link %s", self.config.capture.backend,
                 self.config.capture.path or self.config.capture.device or "", self.config.serial.port)
        _warn_thresholds(self.config)
        set_opencv_threads(self.config.daemon.opencv_threads)
        self.gcwatch.install()
        self.telemetry = open_telemetry(self.config.telemetry, daemon=True)  # UsageError: exit 2
        self.link.start()
        try:
            # a recording that cannot be read or a configuration mistake ends the start here
            # (after STOP(shutdown) in the finally)
            if self.camera.open_first():
                # the detector is built and warmed up for the camera's calibration before the
                # capture thread reads a frame: a frame read during the warm-up would be sent late
                self._step(self.camera.handoff.get(0.0))
            self.camera.start()
            self.notifier.ready(status=self.reporter.readiness())
            log.info("ready: %s", self.reporter.readiness())
            while not self._stop_requested.is_set():
                if self._reload_requested.is_set():
                    self._reload_requested.clear()
                    self._reload()
                self._step(self.camera.handoff.get(IDLE_STEP_S))
                self._tick()
        finally:
            self._shutdown()
        return 0

    def _step(self, item: Optional[Event]) -> None:
        """Handle one thing from the capture thread (None: nothing arrived in time)."""
        now = time.monotonic()
        if isinstance(item, Frame):
            self._on_frame(item)
        elif isinstance(item, CameraDown):
            if item.failure:
                self.stats.camera_failures += 1
            self._camera_down = True
            self._fault_stop(now)
        elif isinstance(item, CameraUp):
            self._on_camera_up(item)
        elif isinstance(item, StreamEnded):
            log.info("end of the recording: stopping")
            self.request_stop("end of stream")
        if self._camera_down:
            if now - self._last_fault_stop >= FAULT_REPEAT_S:
                self._fault_stop(now)
            self._progress = True  # the reopen schedule is kept by the capture thread

    # ------------------------------------------------------------------ per frame
    def _on_frame(self, frame: Frame) -> None:
        if self._last_index is not None and frame.index < self._last_index and self.pipeline is not None:
            # a looping recording started again: a new drive, as replay would start it
            log.info("the recording starts again at frame %d: detector and policy reset", frame.index)
            self.pipeline.reset()
            self.policy.reset()
        self._last_index = frame.index
        t0 = self._frame_started = time.monotonic()
        self._frame_cpu = time.thread_time()
        result: Optional[ProcessedFrame]
        try:
            # bad frames go through the detector too (it reports them as not detected and
            # bridges them in its temporal filter), exactly as `kinect-nav replay` does
            result = self.pipeline.process(frame)
        except Exception as exc:  # the outer edge of one frame: the detector must never end the loop
            self.stats.pipeline_errors += 1
            log.debug("detector failed on frame %d", frame.index, exc_info=True)
            self._log_bad(f"detector failed on frame {frame.index}: {type(exc).__name__}: {exc}")
            result = None
        self._on_result(frame, result)
        self._check_slow(t0, time.monotonic())

    def _on_result(self, frame: Frame, result: Optional[ProcessedFrame]) -> None:
        """Every processed frame's result passes here (None: the detector failed on it)."""
        bad = result is None or not frame.ok or result.error is not None
        if bad and result is not None:
            self._log_bad(f"bad frame {frame.index}: {frame.error or result.error}")
        self.stats.count_frame(detected=result is not None and result.detected, bad=bad,
                               drift=None if result is None else result.extras.get("mount_drift"))
        self._send(self.policy.decide(result), frame.arrival or None)
        self._progress = True
        self.telemetry.frame(frame, result, self._calibration)   # queued for its thread, never blocks

    def _check_slow(self, t_start: float, t_done: float) -> None:
        """Warn about a frame long enough to endanger the watchdog (diagnostics for the journal)."""
        limit = SLOW_ITERATION_S
        if self.notifier.watchdog_s is not None:
            limit = min(limit, self.notifier.watchdog_s / 4.0)
        if t_done - t_start < limit:
            return
        self.stats.slow_iterations += 1
        if self.stats.slow_iterations <= 5 or self.stats.slow_iterations % 100 == 0:
            log.warning("slow iteration %d: %.0f ms processing and sending one frame",
                        self.stats.slow_iterations, (t_done - t_start) * 1000)

    def _log_bad(self, text: str) -> None:
        # the first few in full, then one in 100 (a corrupt recording must not flood the journal)
        self._bad_logged += 1
        if self._bad_logged <= 5 or self._bad_logged % 100 == 0:
            log.warning("%s (%d so far)", text, self._bad_logged)

    def _send(self, command: Command, arrival: Optional[float]) -> None:
        """Every command passes here: queue it on the link (never blocks) and count it.

        ``arrival``: when the frame it answers was captured (None for a STOP not caused by a frame).
        """
        link = self.link.link
        kind = "drive" if isinstance(command, DriveCommand) else StopReason(command.reason).key
        try:
            if isinstance(command, DriveCommand):
                link.drive(command.heading_rad, command.offset_m, command.speed_limit_mm_s,
                           command.confidence, command.left_seen, command.right_seen)
            else:
                link.stop(command.reason)
        except FirmwareIOError as exc:  # a closed link or a value it refuses: count, never fatal
            self.stats.link_errors += 1
            if self.stats.link_errors <= 3:
                log.error("cannot queue %s on the motor link: %s", kind, exc)
            return
        age = None if arrival is None else time.monotonic() - arrival
        period = self.camera.frame_period_s() or NOMINAL_PERIOD_S
        late = age is not None and age > LATE_PERIODS * period
        self.stats.count_command(kind, age, late=late)
        if late and kind == "drive" and (self.stats.late_drives <= 3 or self.stats.late_drives % 100 == 0):
            # where the time went: before the detection thread took the frame (the capture thread's
            # decoding, the hand-off) and from then to the send (detection, steering, policy)
            # and of the second, the detection thread's own CPU time: the rest it waited (for the
            # interpreter lock, or for a core: another thread, another process, the hypervisor)
            waited = max(0.0, self._frame_started - arrival)
            cpu = max(0.0, time.thread_time() - self._frame_cpu)
            log.warning("late DRIVE %d: sent %.1f ms after its frame's capture (%.1f frame periods of %.1f ms): "
                        "%.1f ms before the detection thread took it, %.1f ms from then to the send, "
                        "%.1f ms of it on the detection thread's CPU",
                        self.stats.late_drives, 1000.0 * age, age / period, 1000.0 * period,
                        1000.0 * waited, 1000.0 * (age - waited), 1000.0 * cpu)
        self.telemetry.command(command)   # every DRIVE/STOP queued on the link

    def _fault_stop(self, now: float) -> None:
        self._send(StopCommand(StopReason.SENSOR_FAULT), None)
        self._last_fault_stop = now

    # ------------------------------------------------------------------ camera
    def _on_camera_up(self, event: CameraUp) -> None:
        if self.pipeline is None or event.calibration is not self._calibration:
            self.pipeline = self.pipeline_factory(self.config, event.calibration)
            self._calibration = event.calibration
            self._warm_up()
        else:
            self.pipeline.reset()
        if event.reopened:
            self.stats.camera_reopens += 1
        self._camera_down = False
        self.policy.reset()
        self._last_index = None

    def _warm_up(self) -> None:
        """The new pipeline's per-calibration tables built before its first frame."""
        try:
            took = self.pipeline.warm_up()
        except Exception:  # a warm-up that fails must not stop the robot's loop: the first frame builds them
            log.exception("detector warm-up failed; the first frame builds the tables")
            return
        log.info("detector warmed up for this calibration in %.0f ms", 1000.0 * took)

    # ------------------------------------------------------------------ periodic work
    def _tick(self) -> None:
        now = time.monotonic()
        if self.link.changed():
            self.notifier.status(self.reporter.readiness())
        if (self._progress and self.notifier.watchdog_due(now) and self.camera.alive(now)
                and self.link.served(now)):
            last = self.notifier.last_watchdog
            if (self.notifier.watchdog_s is not None and math.isfinite(last)
                    and now - last > 0.75 * self.notifier.watchdog_s):
                log.warning("watchdog ping %.0f ms after the previous one (interval %.0f ms)",
                            (now - last) * 1000, self.notifier.watchdog_s * 1000)
            self.notifier.watchdog(now)
        self._progress = False
        if self.reporter.due(now):
            self._report(now)

    def _report(self, now: float) -> None:
        """Every status line passes here (the periodic ones and the last one)."""
        self.telemetry.status(self.reporter.emit(now))   # the status line's fields

    # ------------------------------------------------------------------ reload
    def _reload(self) -> None:
        self.notifier.reloading()
        if self.config_loader is None:
            log.warning("SIGHUP: no configuration file to reload")
            self.notifier.ready(status=self.reporter.readiness())
            return
        try:
            new = self.config_loader()
        except KinectNavError as exc:
            log.error("reload refused, keeping the running configuration: %s", exc)
            self.notifier.ready(status=self.reporter.readiness())
            return
        old = self.config
        self.config = new
        self.stats.reloads += 1
        self.policy.reconfigure(new.daemon)
        self.reporter.interval_s = new.daemon.status_interval_s
        logging.getLogger("kinect_nav").setLevel(new.logging.level)
        changed = [name for name, a, b in (
            ("capture", old.capture, new.capture), ("sensor", old.sensor, new.sensor),
            ("serial", old.serial, new.serial), ("detect", old.detect, new.detect),
            ("steering", old.steering, new.steering), ("daemon", old.daemon, new.daemon),
            ("logging", old.logging, new.logging)) if a != b]
        if new.serial != old.serial:
            log.warning("serial settings changed: reopening the motor link")
            self.link.restart(new.serial)
        if new.capture != old.capture or new.sensor != old.sensor:
            log.warning("capture settings changed: reopening the camera")
            self._camera_down = True
            self._fault_stop(time.monotonic())
            self.pipeline = None
            self.camera.restart(new)
        elif new.detect != old.detect or new.steering != old.steering:
            self.pipeline = self.pipeline_factory(new, self._calibration)
            self._warm_up()
        log.warning("configuration reloaded (%s)", ", ".join(changed) if changed else "no change")
        _warn_thresholds(new)
        self.notifier.ready(status=self.reporter.readiness())

    # ------------------------------------------------------------------ shutdown
    def _shutdown(self) -> None:
        log.info("stopping (%s): STOP(shutdown) to the controller", self.exit_reason or "requested")
        self._report(time.monotonic())  # the last figures
        self.notifier.stopping(status=f"stopping ({self.exit_reason or 'requested'})")
        if self.link.link is not None:
            self.link.flush(self.stats.drives + sum(self.stats.stops.values()), 0.25)
            self.link.close()
        self.camera.stop()  # after the link: STOP(shutdown) does not wait for the capture thread's read
        self.telemetry.close()  # flush the queue, close the MCAP file, stop the server
        self.gcwatch.remove()
        log.info("stopped: %d frames, %d DRIVE, STOP %s", self.stats.frames, self.stats.drives,
                 ", ".join(f"{k} {v}" for k, v in sorted(self.stats.stops.items())) or "none")
