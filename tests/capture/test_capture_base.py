"""The mailboxes between a source's threads and the consumer (no library, no device)."""

from __future__ import annotations

import threading

import pytest

from kinect_nav.capture.base import DecodingSlot
from kinect_nav.errors import CaptureTimeout, DeviceLost, EndOfStream
from kinect_nav.recordings.frame import Frame


class Decoder:
    """A decode function that records the thread it ran in; with ``gate``, each call says it has
    taken its raw capture, then waits until the test lets it finish."""

    def __init__(self, gate: bool = False):
        self.threads: set[str] = set()
        self.gate = threading.Semaphore(0) if gate else None
        self.taken = threading.Semaphore(0)

    def __call__(self, i: int) -> Frame:
        self.taken.release()
        if self.gate is not None:
            self.gate.acquire()
        self.threads.add(threading.current_thread().name)
        if i < 0:
            raise ValueError("a bug in decoding")
        return Frame(index=i, timestamp=float(i))


def test_decoding_runs_in_the_sources_thread_and_the_newest_capture_wins():
    drops = []
    dec = Decoder(gate=True)
    slot = DecodingSlot(dec, drops.append, who="test capture")
    slot.start()
    try:
        slot.put(0)
        assert dec.taken.acquire(timeout=5.0)   # the decoder is busy with capture 0
        for i in range(1, 5):                   # the device's thread never waits for decoding:
            slot.put(i)                         # 1..3 are overtaken by 4 before they are decoded
        assert sum(drops) == 3
        dec.gate.release()
        assert slot.get(2.0).index == 0
        dec.gate.release()
        assert slot.get(2.0).index == 4
        with pytest.raises(CaptureTimeout, match="test capture: no frame within"):
            slot.get(0.05)
        assert dec.threads == {"test capture-decode"} and threading.current_thread().name not in dec.threads
    finally:
        dec.gate.release(10)
        slot.stop()


def test_keep_all_delivers_every_frame_in_order_then_the_end():
    drops = []
    slot = DecodingSlot(Decoder(), drops.append, keep_all=True, who="test capture")
    slot.start()
    try:
        producer = threading.Thread(target=lambda: ([slot.put(i) for i in range(30)],
                                                    slot.finish(EndOfStream("done"))))
        producer.start()
        got = [slot.get(2.0).index for _ in range(30)]
        with pytest.raises(EndOfStream, match="done"):
            slot.get(2.0)
        producer.join(5.0)
    finally:
        slot.stop()
    assert got == list(range(30)) and drops == []


def test_a_decoding_failure_ends_the_stream_as_device_lost():
    slot = DecodingSlot(Decoder(), lambda n: None, who="test capture")
    slot.start()
    try:
        slot.put(-1)
        with pytest.raises(DeviceLost, match="test capture: decoding failed"):
            slot.get(2.0)
    finally:
        slot.stop()
