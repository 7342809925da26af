"""firmware_io: the host side of the motor-controller link (shared/specs/motor-link.md).

Modules:

* :mod:`firmware_io.protocol`: COBS, CRC-16/CCITT-FALSE, the message dataclasses,
  packet encode/decode and the streaming decoder.
* :mod:`firmware_io.link`: :class:`~firmware_io.link.MotorLink`, the link the
  daemon uses (reader/writer threads, ACK tracking, PING, reconnect).
* :mod:`firmware_io.mock`: :class:`~firmware_io.mock.MockController`, an
  emulation of the firmware on a pty (``kinect-nav mock-controller``).
* :mod:`firmware_io.errors`: the exception tree (:class:`FirmwareIOError` and below).

How the host behaves on the wire, for firmware authors: ``docs/motor-link.md``.
"""
