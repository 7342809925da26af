"""firmware_io: the host side of the motor-controller link (shared/specs/motor-link.md).

Modules:

* :mod:`firmware_io.protocol`: COBS, CRC-16/CCITT-FALSE, the message dataclasses,
  the vocabulary (``StopReason``, ``AckResult``, ``ControllerState``),
  packet encode/decode and the streaming decoder.
* :mod:`firmware_io.link`: :class:`~firmware_io.link.MotorLink`, the link the
  daemon uses (the writer thread, PING, reconnect), composed of
  :mod:`firmware_io.transport` (the port and its reader thread),
  :mod:`firmware_io.session` (the ACK tracker and the counters) and
  :mod:`firmware_io.mailbox` (the DRIVE/STOP slots).
* :mod:`firmware_io.backoff`: :class:`~firmware_io.backoff.Backoff`, the one
  back-off rule (the link's reopen, the daemon's camera reopen).
* :mod:`firmware_io.mock`: :class:`~firmware_io.mock.MockController`, an
  emulation of the firmware on a pty (``kinect-nav mock-controller``).
* :mod:`firmware_io.errors`: the exception tree (:class:`FirmwareIOError` and below).

How the host behaves on the wire, for firmware authors: ``docs/motor-link.md``.
"""
