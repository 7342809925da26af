"""firmware_io: the host side of the motor-controller link (shared/specs/motor-link.md)."""
