"""The hand-off between the capture thread and the detection thread, and the camera supervisor's retry rule."""

from __future__ import annotations

import threading
import time

import pytest

from kinect_nav.config import load_config
from kinect_nav.daemon.camera import CameraDown, CameraSupervisor, CameraUp, FrameHandoff, StreamEnded
from kinect_nav.errors import BackendUnavailable, ConfigError, EndOfStream, RecordingUnavailable
from kinect_nav.recordings.frame import Frame


def _frame(i: int) -> Frame:
    return Frame(index=i, timestamp=float(i))


def test_handoff_newest_frame_wins_and_events_keep_their_order():
    h = FrameHandoff(every_frame=False)
    h.put_event(CameraUp(calibration=None, reopened=False))
    for i in range(5):
        h.put_frame(_frame(i))
    h.put_event(CameraDown(BackendUnavailable("gone"), failure=True))
    h.put_frame(_frame(5))
    got = [h.get(0.01) for _ in range(5)]
    assert isinstance(got[0], CameraUp)
    assert isinstance(got[1], Frame) and got[1].index == 4      # 0..3 overtaken, never queued
    assert isinstance(got[2], CameraDown)
    assert isinstance(got[3], Frame) and got[3].index == 5
    assert got[4] is None                                      # nothing more: a timeout
    assert h.dropped == 4


def test_handoff_every_frame_waits_for_the_consumer():
    h = FrameHandoff(every_frame=True)
    done = threading.Event()

    def producer():
        for i in range(20):
            h.put_frame(_frame(i))
        done.set()

    t = threading.Thread(target=producer)
    t.start()
    seen = []
    while len(seen) < 20:
        item = h.get(2.0)
        assert item is not None
        seen.append(item.index)
    t.join(5)
    assert done.is_set() and seen == list(range(20)) and h.dropped == 0


class _Source:
    """A scripted source whose open() raises ``error`` (when set)."""

    def __init__(self, error=None):
        self.error = error
        self.calibration = object()

    def open(self):
        if self.error is not None:
            raise self.error

    def read(self, timeout_s):
        raise EndOfStream("the script is over")

    def close(self):
        pass


def _config(*sets):
    return load_config(None, ["capture.path=x", "capture.reopen_initial_s=0.01", "capture.reopen_max_s=0.02",
                              *sets])


@pytest.mark.parametrize("error", [RecordingUnavailable("no recording"), ConfigError("f", "capture.path", "bad")])
def test_supervisor_refuses_to_start_on_an_error_that_is_not_retryable(error):
    sup = CameraSupervisor(_config(), lambda cfg: _Source(error))
    with pytest.raises(type(error)):
        sup.open_first()


def test_supervisor_retries_a_missing_backend_until_it_appears():
    src = _Source(BackendUnavailable("libfreenect0.5 is not installed"))
    sup = CameraSupervisor(_config(), lambda cfg: src)
    assert sup.open_first() is False and not sup.is_up
    assert isinstance(sup.handoff.get(0.01), CameraDown)
    sup.start()
    try:
        assert isinstance(sup.handoff.get(1.0), CameraDown)    # a second attempt, after the back-off
        src.error = None                                        # the device appears
        deadline = time.monotonic() + 5.0
        item = None
        while time.monotonic() < deadline and not isinstance(item, CameraUp):
            item = sup.handoff.get(0.1)
        assert isinstance(item, CameraUp) and item.reopened is False
        assert isinstance(sup.handoff.get(2.0), StreamEnded)   # its first read: the end of the script
    finally:
        sup.stop()
