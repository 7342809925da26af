"""The exception tree of :mod:`firmware_io`."""

from __future__ import annotations


class FirmwareIOError(Exception):
    """Base of every error raised on purpose by firmware_io."""

    exit_code = 1


class DecodeError(FirmwareIOError):
    """A packet could not be decoded (COBS, CRC, version, type or size)."""

    def __init__(self, reason: str, message: str, *, seq: int | None = None, type: int | None = None):
        # short counter name: "cobs", "oversize", "short", "crc", "version", "type", "size"
        self.reason = reason
        # set when the packet's CRC and version were valid (reason "type"): lets a
        # controller ACK an unknown type with result 2
        self.seq = seq
        self.type = type
        super().__init__(message)


class EncodeError(FirmwareIOError):
    """A message cannot be encoded (a field out of its range)."""


class LinkError(FirmwareIOError):
    """The serial link failed to open or broke."""


class PortUnavailable(LinkError):
    """The serial port cannot be opened (absent, busy or no permission)."""

    exit_code = 3
