"""The exception tree of :mod:`firmware_io`."""

from __future__ import annotations


class FirmwareIOError(Exception):
    """Base of every error raised on purpose by firmware_io."""

    exit_code = 1


class DecodeError(FirmwareIOError):
    """A packet could not be decoded (COBS, CRC, version, type or size)."""

    def __init__(self, reason: str, message: str):
        self.reason = reason  # short counter name: "cobs", "crc", "version", "type", "size", "oversize"
        super().__init__(message)


class EncodeError(FirmwareIOError):
    """A message cannot be encoded (a field out of its range)."""


class LinkError(FirmwareIOError):
    """The serial link failed to open or broke."""


class PortUnavailable(LinkError):
    """The serial port cannot be opened (absent, busy or no permission)."""

    exit_code = 3
