"""Helpers of the firmware_io tests: a raw test host on a pty, log access, polling."""

from __future__ import annotations

import time

import serial

from firmware_io import protocol as P
from firmware_io.mock import MockController


class RawHost:
    """A minimal host on a pty, for checking the mock controller packet by packet."""

    def __init__(self, path: str):
        self.port = serial.serial_for_url(path, baudrate=115200, timeout=0.02)
        self.decoder = P.StreamDecoder(accept=P.CONTROLLER_TYPES)
        self.seq = 0
        self.received: list[tuple[float, P.Packet]] = []

    def send(self, message: P.Message, seq: int | None = None) -> int:
        if seq is None:
            seq = self.seq
            self.seq = (self.seq + 1) & 0xFF
        self.port.write(P.encode_packet(message, seq))
        return seq

    def send_raw(self, raw: bytes) -> None:
        self.port.write(raw)

    def pump(self, seconds: float) -> list[tuple[float, P.Packet]]:
        """Read for ``seconds``; returns (arrival monotonic, packet) pairs."""
        end = time.monotonic() + seconds
        got = []
        while time.monotonic() < end:
            data = self.port.read(max(1, self.port.in_waiting))
            if data:
                t = time.monotonic()
                got += [(t, p) for p in self.decoder.feed(data)]
        self.received += got
        return got

    def wait_ack(self, seq: int, timeout: float = 1.0) -> P.Ack | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for _, p in self.pump(0.01):
                if isinstance(p.message, P.Ack) and p.message.acked_seq == seq:
                    return p.message
        return None

    def acks(self) -> list[P.Ack]:
        return [p.message for _, p in self.received if isinstance(p.message, P.Ack)]

    def statuses(self) -> list[tuple[float, P.Status]]:
        return [(t, p.message) for t, p in self.received if isinstance(p.message, P.Status)]

    def close(self) -> None:
        self.port.close()


def records(mock: MockController, type_: str | None = None) -> list[dict]:
    with mock._log_lock:
        recs = list(mock.records)
    return [r for r in recs if type_ is None or r["type"] == type_]


def wait_until(predicate, timeout: float = 5.0, poll: float = 0.01) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())
