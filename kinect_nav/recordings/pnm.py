"""PPM/PGM files as the fakenect layout has them.

fakenect writes ``P6 640 480 255\\n`` + RGB bytes and ``P5 640 480 65535\\n`` +
16-bit samples in the *recording machine's* byte order (little-endian on x86
and ARM), although PGM says big-endian.  So these are parsed by hand, never
with ``cv2.imread`` (which would byte-swap them).  The header parser accepts any
whitespace and ``#`` comments, as netpbm does, and checks the sizes.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")


class PnmError(ValueError):
    """The file is not the expected PPM/PGM (the message says why)."""


def _parse_header(data: bytes) -> tuple[bytes, int, int, int, int]:
    tokens = []
    pos = 0
    for _ in range(4):
        m = _TOKEN.match(data, pos)
        if not m:
            raise PnmError("truncated header")
        tokens.append(m.group(1))
        pos = m.end()
    if pos >= len(data) or data[pos:pos + 1] not in (b"\n", b" ", b"\t", b"\r"):
        raise PnmError("no whitespace after the header")
    magic = tokens[0]
    try:
        w, h, maxval = (int(t) for t in tokens[1:])
    except ValueError as exc:
        raise PnmError(f"bad header {b' '.join(tokens)!r}") from exc
    return magic, w, h, maxval, pos + 1


def read_ppm(path: str | Path, width: int | None = None, height: int | None = None) -> np.ndarray:
    """An 8-bit RGB image (H, W, 3) from a binary PPM."""
    data = Path(path).read_bytes()
    magic, w, h, maxval, off = _parse_header(data)
    if magic != b"P6":
        raise PnmError(f"not a binary PPM (magic {magic!r})")
    if maxval != 255:
        raise PnmError(f"maxval {maxval}, expected 255")
    if (width and w != width) or (height and h != height):
        raise PnmError(f"size {w}x{h}, expected {width}x{height}")
    need = w * h * 3
    if len(data) - off < need:
        raise PnmError(f"truncated: {len(data) - off} of {need} pixel bytes")
    return np.frombuffer(data, dtype=np.uint8, count=need, offset=off).reshape(h, w, 3).copy()


def read_pgm16_le(path: str | Path, width: int | None = None, height: int | None = None) -> np.ndarray:
    """16-bit samples (H, W) uint16 from a fakenect depth PGM (little-endian samples)."""
    data = Path(path).read_bytes()
    magic, w, h, maxval, off = _parse_header(data)
    if magic != b"P5":
        raise PnmError(f"not a binary PGM (magic {magic!r})")
    if maxval < 256:
        raise PnmError(f"maxval {maxval}: not a 16-bit depth image")
    if (width and w != width) or (height and h != height):
        raise PnmError(f"size {w}x{h}, expected {width}x{height}")
    need = w * h * 2
    if len(data) - off < need:
        raise PnmError(f"truncated: {len(data) - off} of {need} sample bytes")
    return np.frombuffer(data, dtype="<u2", count=w * h, offset=off).reshape(h, w).astype(np.uint16)


def _atomic_write(path: Path, header: bytes, payload: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(header)
        f.write(payload)
    os.replace(tmp, path)


def write_ppm(path: str | Path, rgb: np.ndarray) -> None:
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    _atomic_write(Path(path), f"P6 {w} {h} 255\n".encode(), rgb.tobytes())


def write_pgm16_le(path: str | Path, samples: np.ndarray) -> None:
    s = np.ascontiguousarray(samples, dtype="<u2")
    h, w = s.shape
    _atomic_write(Path(path), f"P5 {w} {h} 65535\n".encode(), s.tobytes())
