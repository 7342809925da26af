"""The safety policy and the loop's failure handling, with small fakes (the real pieces: test_daemon_e2e)."""

from __future__ import annotations

import dataclasses
import threading
from types import SimpleNamespace

import pytest

from kinect_nav.config import load_config
from kinect_nav.daemon.loop import Daemon
from firmware_io.link import LinkCounters, LinkStats
from firmware_io.protocol import StopReason
from kinect_nav.capture.base import CaptureStats
from kinect_nav.daemon.policy import (
    DriveCommand,
    SafetyPolicy,
    StopCommand,
    speed_limit,
)
from kinect_nav.errors import CaptureTimeout, DeviceLost, EndOfStream
from kinect_nav.recordings.frame import Frame


def _res(detected=True, heading=0.1, offset=-0.05, confidence=0.9, error=None):
    return SimpleNamespace(detected=detected, heading_rad=heading if detected else None,
                           offset_m=offset if detected else None, confidence=confidence,
                           left_seen=detected, right_seen=detected, error=error, extras={})


def test_daemon_speed_limit_falls_with_confidence():
    assert speed_limit(0.4, 0.4, 100, 400) == 100
    assert speed_limit(1.0, 0.4, 100, 400) == 400
    assert speed_limit(0.7, 0.4, 100, 400) == pytest.approx(250)
    assert speed_limit(2.0, 0.4, 100, 400) == 400
    assert speed_limit(0.9, 1.0, 100, 400) == 400


def test_daemon_policy_drive_low_confidence_and_lost():
    cfg = load_config(None, ["daemon.lost_after_frames=3", "daemon.min_confidence=0.5"]).daemon
    p = SafetyPolicy(cfg)
    cmd = p.decide(_res(confidence=1.0))
    assert isinstance(cmd, DriveCommand) and cmd.heading_rad == 0.1 and cmd.offset_m == -0.05
    assert cmd.speed_limit_mm_s == cfg.speed_max_mm_s
    assert p.decide(_res(confidence=0.49)) == StopCommand(StopReason.LOW_CONFIDENCE)
    # dropouts: low confidence, then corridor lost at the 3rd frame in a row
    assert p.decide(_res(detected=False)) == StopCommand(StopReason.LOW_CONFIDENCE)
    assert p.decide(None) == StopCommand(StopReason.LOW_CONFIDENCE)  # a bad frame counts as a dropout
    assert p.decide(_res(detected=False)) == StopCommand(StopReason.CORRIDOR_LOST)
    assert p.decide(_res(detected=False)) == StopCommand(StopReason.CORRIDOR_LOST)
    assert isinstance(p.decide(_res()), DriveCommand)  # a detection resets the count
    assert p.decide(_res(detected=False)) == StopCommand(StopReason.LOW_CONFIDENCE)
    assert p.decide(_res(heading=float("nan"))) == StopCommand(StopReason.LOW_CONFIDENCE)


class FakeLink:
    """A scripted :class:`kinect_nav.daemon.contracts.Link`: records what the loop queued."""

    def __init__(self):
        self.sent = []
        self.connected = True
        self.closed = False

    def start(self, require_port=True):
        return self

    def drive(self, h, o, s, c, left, right):
        self.sent.append(("DRIVE", round(h, 3), round(o, 3)))

    def stop(self, reason):
        self.sent.append(("STOP", reason))

    def counters(self):
        return LinkCounters(sent=len(self.sent), sent_drive=len(self.sent))

    def stats(self):
        return LinkStats(connected=True, **dataclasses.asdict(self.counters()), crc_errors=0, decode_errors=0,
                         drops={}, rtt_samples=1, rtt_p50_ms=1.0, rtt_p99_ms=2.0, rtt_max_ms=2.0)

    def close(self, send_stop=True):
        self.closed = True
        self.sent.append(("STOP", 3))


class FakeCapture:
    """A scripted :class:`kinect_nav.daemon.contracts.FrameSource`: plays Frames, or raises the
    exception instances in the script from read(); the first ``fail_opens`` opens raise ``open_error``."""

    def __init__(self, script, fail_opens=0, open_error=DeviceLost("no device")):
        self.script = list(script)
        self.fail_opens = fail_opens
        self.open_error = open_error
        self.opens = 0
        self.calibration = object()

    def open(self):
        self.opens += 1
        if self.fail_opens:
            self.fail_opens -= 1
            raise self.open_error

    def read(self, timeout_s):
        item = self.script.pop(0) if self.script else EndOfStream("end")
        if isinstance(item, BaseException):
            raise item
        return item

    def close(self):
        pass

    def stats(self):
        return CaptureStats()


class FakePipeline:
    def __init__(self, config, calibration):
        self.resets = 0

    def process(self, frame):
        if not frame.ok:  # the real Pipeline: not detected, error set
            return _res(detected=False, confidence=0.0, error=frame.error)
        if frame.index == 99:
            raise ValueError("boom")
        return _res(heading=frame.index / 1000.0)

    def reset(self):
        self.resets += 1

    def warm_up(self):
        return 0.0


def _frame(i, bad=False):
    return Frame.bad(i, float(i), "corrupt") if bad else Frame(index=i, timestamp=float(i))


def _run(script, fail_opens=0, overrides=(), pipeline_factory=FakePipeline):
    # capture.realtime false: the loop takes every frame of the script (a scripted source never waits)
    cfg = load_config(None, ["capture.reopen_initial_s=0.01", "capture.reopen_max_s=0.02",
                             "capture.path=fake", "capture.realtime=false", *overrides])
    link = FakeLink()
    cap = FakeCapture(script, fail_opens)
    d = Daemon(cfg, capture_factory=lambda c: cap, pipeline_factory=pipeline_factory, link_factory=lambda s: link)
    t = threading.Thread(target=d.run)
    t.start()
    t.join(20)
    assert not t.is_alive()
    return d, link, cap


def test_daemon_loop_bad_frames_and_camera_faults_never_end_it():
    script = [_frame(1), _frame(2, bad=True), _frame(99), CaptureTimeout("slow"), DeviceLost("unplugged"),
              _frame(3)]
    d, link, cap = _run(script, fail_opens=0)
    assert link.sent[0] == ("DRIVE", 0.001, -0.05)
    assert link.sent[1] == ("STOP", StopReason.LOW_CONFIDENCE)   # bad frame
    assert link.sent[2] == ("STOP", StopReason.LOW_CONFIDENCE)   # detector exception
    assert ("STOP", 2) in link.sent[3:6]                   # sensor fault while reopening
    assert ("DRIVE", 0.003, -0.05) in link.sent
    assert link.sent[-1] == ("STOP", 3) and link.closed     # end of stream: shutdown
    assert cap.opens >= 3 and d.stats.camera_failures == 2
    assert d.stats.bad_frames == 2 and d.stats.pipeline_errors == 1


def test_daemon_loop_retries_a_camera_that_is_absent_at_start():
    d, link, cap = _run([_frame(5)], fail_opens=3, overrides=["capture.backend=freenect"])
    assert cap.opens == 4
    assert link.sent.count(("STOP", 2)) >= 3 and link.sent[0] == ("STOP", 2)
    assert ("DRIVE", 0.005, -0.05) in link.sent


def test_daemon_loop_a_recording_absent_at_start_is_fatal():
    from kinect_nav.errors import RecordingError, RecordingUnavailable

    cfg = load_config(None, ["capture.path=fake"])
    link = FakeLink()
    absent = RecordingUnavailable("files capture: fake: no such recording")  # what the files backend raises
    d = Daemon(cfg, capture_factory=lambda c: FakeCapture([], fail_opens=1, open_error=absent),
               pipeline_factory=FakePipeline,
               link_factory=lambda s: link)
    with pytest.raises(RecordingError):
        d.run()
    assert link.closed and link.sent[-1] == ("STOP", 3)


class WarmPipeline(FakePipeline):
    warmed = 0

    def warm_up(self):
        WarmPipeline.warmed += 1
        return 0.001


def test_daemon_warms_the_detector_up_and_judges_the_first_drives_late_too():
    """The pipeline is warmed up once when the camera comes up; a DRIVE on a frame captured long
    before counts as late even before the camera's period is measured (the Kinect's 30 fps then)."""
    import time as _time

    old = _time.monotonic() - 1.0
    WarmPipeline.warmed = 0
    d, link, _ = _run([dataclasses.replace(_frame(i), arrival=old) for i in range(3)],
                      pipeline_factory=WarmPipeline)
    assert WarmPipeline.warmed == 1
    assert [s[0] for s in link.sent].count("DRIVE") == 3
    assert d.stats.late_drives == 3


class SlowWarmPipeline(FakePipeline):
    warmed_at = None

    def warm_up(self):
        import time as _time

        _time.sleep(0.15)
        SlowWarmPipeline.warmed_at = _time.monotonic()
        return 0.15


class TimedCapture(FakeCapture):
    first_read = None

    def read(self, timeout_s):
        import time as _time

        if TimedCapture.first_read is None:
            TimedCapture.first_read = _time.monotonic()
        return super().read(timeout_s)


def test_daemon_warms_the_detector_up_before_the_first_frame_is_read():
    """A warm-up runs before the capture thread reads its first frame: a frame read while the
    detector warms up would wait for it and be sent late (the soak's one late DRIVE, at the start)."""
    cfg = load_config(None, ["capture.path=fake", "capture.realtime=false"])
    link = FakeLink()
    TimedCapture.first_read = SlowWarmPipeline.warmed_at = None
    cap = TimedCapture([_frame(0), _frame(1)])
    d = Daemon(cfg, capture_factory=lambda c: cap, pipeline_factory=SlowWarmPipeline, link_factory=lambda s: link)
    t = threading.Thread(target=d.run)
    t.start()
    t.join(20)
    assert not t.is_alive()
    assert SlowWarmPipeline.warmed_at is not None and TimedCapture.first_read is not None
    assert TimedCapture.first_read >= SlowWarmPipeline.warmed_at
    assert [s[0] for s in link.sent].count("DRIVE") == 2


def test_daemon_says_when_replay_and_the_robot_use_different_thresholds(caplog):
    import logging

    for overrides, warned in (((), False), (("daemon.min_confidence=0.6",), True)):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="kinect_nav.daemon.loop"):
            _run([_frame(0)], overrides=overrides)
        said = [r.getMessage() for r in caplog.records if "differs from daemon.min_confidence" in r.getMessage()]
        assert bool(said) is warned, said


class SlowPipeline(FakePipeline):
    def process(self, frame):
        import time as _time

        _time.sleep(0.08)        # 2.4 periods of the Kinect's 30 fps: every DRIVE is late
        return super().process(frame)


def test_a_late_drive_is_logged_with_where_its_time_went(caplog):
    """A DRIVE older than 1.5 frame periods is counted and logged, and the log line splits its age
    into the wait before the detection thread took the frame and the time from then to the send."""
    import logging
    import re

    with caplog.at_level(logging.WARNING, logger="kinect_nav.daemon.loop"):
        d, link, _ = _run([_frame(0), _frame(1)], pipeline_factory=SlowPipeline)
    assert d.stats.late_drives == 2
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith("late DRIVE")]
    assert len(said) == 2, said
    m = re.search(r"sent ([\d.]+) ms .*: ([\d.]+) ms before the detection thread took it, ([\d.]+) ms from then "
                  r"to the send, ([\d.]+) ms of it on the detection thread's CPU", said[0])
    assert m, said[0]
    age, waited, detecting, cpu = (float(g) for g in m.groups())
    assert detecting >= 75.0 and waited >= 0.0
    assert age == pytest.approx(waited + detecting, abs=0.2)
    assert cpu < 0.5 * detecting      # a sleeping detector waits: its time is not its CPU's


class BusyPipeline(FakePipeline):
    def process(self, frame):
        import time as _time

        start = _time.thread_time()
        while _time.thread_time() - start < 0.08:     # 80 ms of this thread's own CPU time
            pass
        return super().process(frame)


def test_a_late_drive_says_how_much_of_its_time_was_the_detection_threads_own_work(caplog):
    """A frame that is late because its detection is slow (the thread computing, not waiting for
    a core or the interpreter lock) says so: its CPU time is the time from take to send."""
    import logging
    import re

    with caplog.at_level(logging.WARNING, logger="kinect_nav.daemon.loop"):
        d, _, _ = _run([_frame(0)], pipeline_factory=BusyPipeline)
    assert d.stats.late_drives == 1
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith("late DRIVE")]
    m = re.search(r"([\d.]+) ms from then to the send, ([\d.]+) ms of it on the detection thread's CPU", said[0])
    assert m, said
    detecting, cpu = (float(g) for g in m.groups())
    assert 80.0 <= cpu <= detecting + 0.2


class Slow60Pipeline(FakePipeline):
    def process(self, frame):
        import time as _time

        _time.sleep(0.06)        # 1.8 periods at 30 fps, 0.9 at 15 fps
        return super().process(frame)


class FifteenFpsCapture(FakeCapture):
    nominal_period_s = 1.0 / 15.0


def test_a_drive_is_late_by_the_period_the_source_declares_before_it_is_measured():
    """Before five frames have measured the camera's period, a DRIVE is judged late against the
    period the source declares (a recording's timestamps), and against the Kinect's 30 fps only
    where the source declares none: 60 ms is late at 30 fps, not at 15 fps."""
    cfg = load_config(None, ["capture.path=fake", "capture.realtime=false"])
    late = {}
    # one frame each: a scripted source delivers at once, so a second frame would wait for the first
    for cap in (FakeCapture([_frame(0)]), FifteenFpsCapture([_frame(0)])):
        d = Daemon(cfg, capture_factory=lambda c, cap=cap: cap, pipeline_factory=Slow60Pipeline,
                   link_factory=lambda s: FakeLink())
        t = threading.Thread(target=d.run)
        t.start()
        t.join(20)
        assert not t.is_alive()
        late[type(cap).__name__] = d.stats.late_drives
    assert late == {"FakeCapture": 1, "FifteenFpsCapture": 0}


def test_the_daemon_sets_opencvs_threads_from_its_configuration():
    """``daemon.opencv_threads``: 1 by default (the capture thread needs the other core), 0 for
    OpenCV's own default (one per core), any other count as given."""
    import cv2

    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(-1)
        default = cv2.getNumThreads()
        for overrides, expected in (((), 1), (("daemon.opencv_threads=0",), default),
                                    (("daemon.opencv_threads=3",), 3)):
            cv2.setNumThreads(7)
            _run([_frame(0)], overrides=overrides)
            assert cv2.getNumThreads() == expected, overrides
    finally:
        cv2.setNumThreads(before)
