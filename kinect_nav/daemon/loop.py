"""The navigation loop behind ``kinect-nav run``: capture -> detect -> policy -> motor link.

One iteration::

    frame = capture.read(timeout)          # the NEWEST frame; stale ones are dropped (and counted)
    result = pipeline.process(frame)       # the same Pipeline as `kinect-nav replay`
    command = policy.decide(result)        # DRIVE or STOP(reason), see policy.py
    link.drive(...) / link.stop(reason)    # non-blocking: the link's writer thread sends it
    tick()                                 # watchdog, status line, STATUS=, signals

Failures, none of which ends the loop:

* a bad frame (``frame.ok`` False) or a detector exception: counted, treated as a
  frame without a detection (policy: STOP(low confidence), then STOP(corridor lost));
* the camera failing (:class:`CaptureTimeout`, :class:`DeviceLost`, any other
  :class:`CaptureError`): STOP(sensor fault) at once, the source is closed and
  reopened after ``capture.reopen_initial_s``, doubling to ``capture.reopen_max_s``;
  STOP(sensor fault) is repeated at every attempt; on success the detector's
  temporal filter and the policy's dropout count are reset;
* the motor link down: the link reconnects by itself with its own back-off;
  commands sent meanwhile are discarded by the link (the controller's failsafe
  has stopped the robot).

Ends: SIGTERM/SIGINT (exit 0), the end of a non-looping recording (exit 0);
both close the link, which sends STOP(3 shutdown).  SIGHUP reloads the
configuration file (with the same ``--set`` overrides); an invalid file is
refused with one error line and the running configuration kept.

systemd (:mod:`.sdnotify`): ``READY=1`` after the first attempt to open the
camera and the link, with ``STATUS=`` naming what is degraded (the service is
useful while degraded: it keeps the robot stopped and retries); ``WATCHDOG=1``
only from this loop, only while it makes progress (frames processed, or the
camera reopen schedule kept) and the link's writer is being served; ``STATUS=``
with live figures at every status line.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from typing import Callable, Optional

from kinect_nav.daemon.policy import (
    STOP_NAMES,
    STOP_SENSOR_FAULT,
    DriveCommand,
    SafetyPolicy,
    StopCommand,
)
from kinect_nav.daemon.sdnotify import Notifier
from kinect_nav.daemon.stats import LoopStats
from kinect_nav.errors import CaptureError, ConfigError, EndOfStream, KinectNavError, RecordingError
from kinect_nav.telemetry import NullTelemetry, open_telemetry  # telemetry

log = logging.getLogger(__name__)
status_log = logging.getLogger("kinect_nav.daemon.status")

#: with the link connected, its writer sends at least a PING every 100 ms; no
#: packet for this long means the writer is wedged and the watchdog is withheld
LINK_STALL_S = 2.0
#: longest sleep of the loop while the camera is down (signals, watchdog, status)
IDLE_STEP_S = 0.1
#: STOP(sensor fault) is repeated at least this often while the camera is down
FAULT_REPEAT_S = 1.0
#: an iteration (read + process + send) longer than this is logged as slow (a quarter of the
#: watchdog interval when that is shorter)
SLOW_ITERATION_S = 1.0


def _default_capture_factory(config):
    from kinect_nav.capture import open_capture

    return open_capture(config)


def _default_pipeline_factory(config, calibration):
    from kinect_nav.pipeline import Pipeline

    return Pipeline(config, calibration)


def _default_link_factory(serial_cfg):
    from firmware_io.link import MotorLink

    return MotorLink.from_config(serial_cfg)


class Daemon:
    """The navigation loop (see the module docstring).

    The factories exist so that unit tests can pass small fakes; the real
    pieces are used by default.
    """

    def __init__(self, config, *, config_loader: Optional[Callable[[], object]] = None,
                 capture_factory: Callable = _default_capture_factory,
                 pipeline_factory: Callable = _default_pipeline_factory,
                 link_factory: Callable = _default_link_factory,
                 notifier: Optional[Notifier] = None):
        self.config = config
        self.config_loader = config_loader
        self.capture_factory = capture_factory
        self.pipeline_factory = pipeline_factory
        self.link_factory = link_factory
        self.notifier = notifier if notifier is not None else Notifier()
        self.policy = SafetyPolicy(config.daemon)
        self.stats = LoopStats()
        self.capture = None
        self.pipeline = None
        self.link = None
        self._calibration = None
        self._stop_requested = threading.Event()
        self._reload_requested = threading.Event()
        self.exit_reason = ""
        # camera state
        self._camera_ok = False
        self._reopen_delay = config.capture.reopen_initial_s
        self._next_reopen = 0.0
        self._last_fault_stop = -math.inf
        # link state
        self._link_up: Optional[bool] = None
        self._link_sent = -1
        self._link_sent_at = time.monotonic()
        # periodic work
        self._next_status = time.monotonic() + config.daemon.status_interval_s
        self._progress = False
        self._bad_logged = 0
        self._last_index: Optional[int] = None
        self.telemetry = NullTelemetry()  # telemetry: MCAP/live outputs, started in run()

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
        self.telemetry = open_telemetry(self.config.telemetry, daemon=True)  # telemetry (UsageError: exit 2)
        self._start_link()
        try:
            # a source that cannot be built (ConfigError) or a recording that cannot be read
            # (RecordingError) ends the start here, after STOP(shutdown) in the finally
            self._try_open_camera(first=True)
            self.notifier.ready(status=self._readiness_text())
            log.info("ready: %s", self._readiness_text())
            while not self._stop_requested.is_set():
                if self._reload_requested.is_set():
                    self._reload_requested.clear()
                    self._reload()
                if not self._camera_ok:
                    self._camera_down_step()
                    self._tick()
                    continue
                t_start = time.monotonic()
                try:
                    frame = self.capture.read(self.config.capture.timeout_s)
                except EndOfStream:
                    log.info("end of the recording: stopping")
                    self.request_stop("end of stream")
                    break
                except CaptureError as exc:
                    self._camera_failed(exc)
                    self._tick()
                    continue
                t_read = time.monotonic()
                self._process(frame)
                self._check_slow(t_start, t_read, time.monotonic())
                self._tick()
        finally:
            self._shutdown()
        return 0

    # ------------------------------------------------------------------ per frame
    def _process(self, frame) -> None:
        t_read = time.monotonic()
        arrival = getattr(frame, "arrival", 0.0) or t_read
        result = None
        bad = not getattr(frame, "ok", True)
        index = getattr(frame, "index", None)
        if isinstance(index, int):
            if self._last_index is not None and index < self._last_index and self.pipeline is not None:
                # a looping recording started again: a new drive, as replay would start it
                log.info("the recording starts again at frame %d: detector and policy reset", index)
                self.pipeline.reset()
                self.policy.reset()
            self._last_index = index
        try:
            # bad frames go through the detector too (it reports them as not detected and
            # bridges them in its temporal filter), exactly as `kinect-nav replay` does
            result = self.pipeline.process(frame)
        except Exception as exc:  # the detector must never end the loop
            self.stats.pipeline_errors += 1
            bad = True
            result = None
            self._log_bad(f"detector failed on frame {getattr(frame, 'index', '?')}: "
                          f"{type(exc).__name__}: {exc}")
        if result is not None and getattr(result, "error", None):
            bad = True
        if bad and result is not None:
            self._log_bad(f"bad frame {getattr(frame, 'index', '?')}: "
                          f"{getattr(frame, 'error', None) or getattr(result, 'error', '')}")
        detected = bool(result is not None and getattr(result, "detected", False))
        self.stats.count_frame(detected=detected, bad=bad)
        command = self.policy.decide(result)
        self._send(command, arrival)
        self.telemetry.frame(frame, result, self._calibration)  # telemetry: queued for its thread, never blocks
        self._progress = True

    def _check_slow(self, t_start: float, t_read: float, t_done: float) -> None:
        """Warn about an iteration long enough to endanger the watchdog (diagnostics for the journal)."""
        limit = SLOW_ITERATION_S
        if self.notifier.watchdog_s is not None:
            limit = min(limit, self.notifier.watchdog_s / 4.0)
        if t_done - t_start < limit:
            return
        self.stats.slow_iterations += 1
        if self.stats.slow_iterations <= 5 or self.stats.slow_iterations % 100 == 0:
            # read longer than a frame period is a late frame (or a pause of the process), not a hang
            log.warning("slow iteration %d: %.0f ms (waiting for the frame %.0f ms, processing and sending "
                        "%.0f ms)", self.stats.slow_iterations, (t_done - t_start) * 1000,
                        (t_read - t_start) * 1000, (t_done - t_read) * 1000)

    def _log_bad(self, text: str) -> None:
        # the first few in full, then one in 100 (a corrupt recording must not flood the journal)
        self._bad_logged += 1
        if self._bad_logged <= 5 or self._bad_logged % 100 == 0:
            log.warning("%s (%d so far)", text, self._bad_logged)

    def _send(self, command, arrival: Optional[float]) -> None:
        link = self.link
        kind = "drive" if isinstance(command, DriveCommand) else STOP_NAMES.get(command.reason, "stop")
        try:
            if link is None:
                raise KinectNavError("no motor link")
            if isinstance(command, DriveCommand):
                link.drive(command.heading_rad, command.offset_m, command.speed_limit_mm_s,
                           command.confidence, command.left_seen, command.right_seen)
            else:
                link.stop(command.reason)
        except Exception as exc:  # a closed/broken link object: count, never fatal
            self.stats.link_errors += 1
            if self.stats.link_errors <= 3:
                log.error("cannot queue %s on the motor link: %s", kind, exc)
            return
        latency = None if arrival is None else time.monotonic() - arrival
        self.stats.count_command(kind, latency)
        self.telemetry.command(command)  # telemetry: every DRIVE/STOP queued on the link

    # ------------------------------------------------------------------ camera
    def _try_open_camera(self, first: bool = False) -> bool:
        try:
            if self.capture is None:
                self.capture = self.capture_factory(self.config)
            self.capture.open()
            calibration = self.capture.calibration
            if self.pipeline is None or calibration is not self._calibration:
                self.pipeline = self.pipeline_factory(self.config, calibration)
                self._calibration = calibration
            else:
                self.pipeline.reset()
        except (RecordingError, ConfigError) as exc:
            if first:
                raise  # a recording that cannot be read, a missing calibration: a configuration mistake
            return self._reopen_failed(exc)
        except CaptureError as exc:  # BackendUnavailable, DeviceLost, CaptureTimeout, ...
            if first and self.config.capture.backend == "files":
                # a recording does not appear later: refuse to start (one line, exit 1)
                raise RecordingError(str(exc)) from exc
            return self._reopen_failed(exc)
        except (KinectNavError, OSError) as exc:
            return self._reopen_failed(exc)
        if not self._camera_ok and not first:
            log.warning("camera reopened")
            self.stats.camera_reopens += 1
        self._camera_ok = True
        self._reopen_delay = self.config.capture.reopen_initial_s
        self.policy.reset()
        self._last_index = None
        return True

    def _reopen_failed(self, exc) -> bool:
        self._camera_ok = False
        self._close_capture()
        self._send(StopCommand(STOP_SENSOR_FAULT), None)
        self._last_fault_stop = time.monotonic()
        log.warning("camera unavailable: %s; next attempt in %.1f s", exc, self._reopen_delay)
        self._next_reopen = time.monotonic() + self._reopen_delay
        self._reopen_delay = min(self._reopen_delay * 2.0, self.config.capture.reopen_max_s)
        self._progress = True
        return False

    def _camera_failed(self, exc) -> None:
        self.stats.camera_failures += 1
        log.warning("camera failing: %s: %s; STOP(sensor fault), reopening in %.1f s",
                    type(exc).__name__, exc, self._reopen_delay)
        self._camera_ok = False
        self._send(StopCommand(STOP_SENSOR_FAULT), None)
        self._last_fault_stop = time.monotonic()
        self._close_capture()
        self._next_reopen = time.monotonic() + self._reopen_delay
        self._reopen_delay = min(self._reopen_delay * 2.0, self.config.capture.reopen_max_s)
        self._progress = True

    def _camera_down_step(self) -> None:
        now = time.monotonic()
        if now >= self._next_reopen:
            self._try_open_camera()
            return
        if now - self._last_fault_stop >= FAULT_REPEAT_S:
            self._send(StopCommand(STOP_SENSOR_FAULT), None)
            self._last_fault_stop = now
        self._stop_requested.wait(min(IDLE_STEP_S, max(0.0, self._next_reopen - now)))
        self._progress = True  # the reopen schedule is being kept: the loop is alive

    def _close_capture(self) -> None:
        cap = self.capture
        if cap is None:
            return
        try:
            cap.close()
        except Exception as exc:  # closing a broken device must not end the loop
            log.debug("closing the capture source: %s", exc)

    # ------------------------------------------------------------------ link
    def _start_link(self) -> None:
        self.link = self.link_factory(self.config.serial)
        try:
            self.link.start(require_port=False)
        except TypeError:  # a link without the keyword (fakes)
            self.link.start()
        self._link_up = bool(getattr(self.link, "connected", False))

    def _link_served(self, now: float) -> bool:
        """The link's writer is alive: when connected it sends at least a PING every 100 ms."""
        link = self.link
        if link is None:
            return False
        try:
            stats = link.stats()
        except Exception:
            return False
        sent = int(getattr(stats, "sent", 0))
        if sent != self._link_sent:
            self._link_sent = sent
            self._link_sent_at = now
            return True
        if not getattr(stats, "connected", False):
            return True  # reconnecting with back-off: nothing to send, nothing wedged
        return now - self._link_sent_at < LINK_STALL_S

    # ------------------------------------------------------------------ periodic work
    def _camera_text(self) -> str:
        return "ok" if self._camera_ok else "reopening"

    def _readiness_text(self) -> str:
        degraded = []
        if not self._camera_ok:
            degraded.append("camera not open (retrying, robot stopped)")
        if not getattr(self.link, "connected", False):
            degraded.append(f"motor link {self.config.serial.port} down (retrying, robot stopped)")
        if degraded:
            return "degraded: " + "; ".join(degraded)
        return f"running: camera {self.config.capture.backend}, motor link {self.config.serial.port}"

    def _tick(self) -> None:
        now = time.monotonic()
        link_up = bool(getattr(self.link, "connected", False))
        if link_up != self._link_up:
            if link_up:
                log.warning("motor link %s up", self.config.serial.port)
            else:
                log.warning("motor link %s down: the link reconnects with back-off", self.config.serial.port)
            self._link_up = link_up
            self.notifier.status(self._readiness_text())
        if self._progress and self.notifier.watchdog_due(now) and self._link_served(now):
            last = self.notifier.last_watchdog
            if (self.notifier.watchdog_s is not None and math.isfinite(last)
                    and now - last > 0.75 * self.notifier.watchdog_s):
                log.warning("watchdog ping %.0f ms after the previous one (interval %.0f ms)",
                            (now - last) * 1000, self.notifier.watchdog_s * 1000)
            self.notifier.watchdog(now)
        self._progress = False
        if now >= self._next_status:
            self._emit_status(now)

    def _emit_status(self, now: float) -> None:
        link_stats = None
        try:
            link_stats = self.link.stats() if self.link is not None else None
        except Exception:
            pass
        cap_stats = None
        try:
            cap_stats = self.capture.stats() if self.capture is not None else None
        except Exception:
            pass
        line = self.stats.status_line(link_stats, self._link_up, cap_stats, self._camera_text(), now)
        status_log.info("%s", line)
        self.telemetry.status(line)  # telemetry: the status line's fields
        self.notifier.status(self.stats.short_status(bool(self._link_up), self._camera_text()))
        self._next_status = now + self.config.daemon.status_interval_s

    # ------------------------------------------------------------------ reload
    def _reload(self) -> None:
        self.notifier.reloading()
        if self.config_loader is None:
            log.warning("SIGHUP: no configuration file to reload")
            self.notifier.ready(status=self._readiness_text())
            return
        try:
            new = self.config_loader()
        except KinectNavError as exc:
            log.error("reload refused, keeping the running configuration: %s", exc)
            self.notifier.ready(status=self._readiness_text())
            return
        old = self.config
        self.config = new
        self.stats.reloads += 1
        self.policy.reconfigure(new.daemon)
        logging.getLogger("kinect_nav").setLevel(new.logging.level)
        changed = [name for name in ("capture", "sensor", "serial", "detect", "steering", "daemon", "logging")
                   if getattr(new, name) != getattr(old, name)]
        if new.serial != old.serial:
            log.warning("serial settings changed: reopening the motor link")
            try:
                self.link.close(send_stop=False)
            except Exception as exc:
                log.debug("closing the old link: %s", exc)
            self._start_link()
        if new.capture != old.capture or new.sensor != old.sensor:
            log.warning("capture settings changed: reopening the camera")
            self._send(StopCommand(STOP_SENSOR_FAULT), None)
            self._close_capture()
            self.capture = None
            self.pipeline = None
            self._camera_ok = False
            self._reopen_delay = new.capture.reopen_initial_s
            self._next_reopen = 0.0
        elif new.detect != old.detect or new.steering != old.steering:
            self.pipeline = self.pipeline_factory(new, self._calibration)
        log.warning("configuration reloaded (%s)", ", ".join(changed) if changed else "no change")
        self.notifier.ready(status=self._readiness_text())

    # ------------------------------------------------------------------ shutdown
    def _flush_link(self, timeout_s: float) -> None:
        """Let the link send the last frame's command before close() replaces it with STOP(shutdown)."""
        queued = self.stats.drives + sum(self.stats.stops.values())
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                st = self.link.stats()
            except Exception:
                return
            if not getattr(st, "connected", False):
                return
            done = (getattr(st, "sent_drive", 0) + getattr(st, "sent_stop", 0) + getattr(st, "superseded", 0)
                    + getattr(st, "stale", 0))
            if done >= queued:
                return
            time.sleep(0.005)

    def _shutdown(self) -> None:
        log.info("stopping (%s): STOP(shutdown) to the controller", self.exit_reason or "requested")
        try:
            self._emit_status(time.monotonic())  # the last figures
        except Exception:  # pragma: no cover - never block the shutdown
            pass
        self.notifier.stopping(status=f"stopping ({self.exit_reason or 'requested'})")
        if self.link is not None:
            self._flush_link(0.25)
            try:
                self.link.close()
            except Exception as exc:
                log.error("closing the motor link: %s", exc)
        self._close_capture()
        self.telemetry.close()  # telemetry: flush the queue, close the MCAP file, stop the server
        log.info("stopped: %d frames, %d DRIVE, STOP %s", self.stats.frames, self.stats.drives,
                 ", ".join(f"{k} {v}" for k, v in sorted(self.stats.stops.items())) or "none")
