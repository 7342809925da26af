"""Stage 9: directional growth along the Canny map from the corresponding edges.

The paper (Fig. 5) grows the left edge upward by searching, from the current
pixel (i, j), four of its eight neighbours in a fixed order and moving to the
first edge pixel found:

* left-up:    (i-1, j-1), (i-1, j), (i-1, j+1), (i, j+1)   (the paper's order)

The other three are its mirror images.  Mirroring left-right (the right edge
leans the other way in the image) and rotating by 180 degrees (growing down
instead of up, which reverses the lateral direction too):

* right-up:   (i-1, j+1), (i-1, j), (i-1, j-1), (i, j-1)   (left-up mirrored left-right)
* left-down:  (i+1, j+1), (i+1, j), (i+1, j-1), (i, j-1)   (left-up rotated 180 degrees)
* right-down: (i+1, j-1), (i+1, j), (i+1, j+1), (i, j+1)   (right-up rotated 180 degrees)

Below the vanishing point the left corridor edge runs from the bottom left
towards the image centre, so growing it up moves right and growing it down
moves left: the one sideways step of each order points that way.  Growth stops
where none of the four is an edge pixel.  Every step moves up (down) or
sideways in one fixed direction, so a walk cannot loop; a visited set also
stops it where another walk has already been, which bounds the total work by
the number of edge pixels.

The walk is a plain Python loop over bytes (a few hundred pixels per edge): a
numpy scalar access costs ~100 ns, a bytearray access ~30 ns.
"""

from __future__ import annotations

import cv2
import numpy as np

NEIGHBOURHOODS: dict[str, tuple[tuple[int, int], ...]] = {
    "left-up": ((-1, -1), (-1, 0), (-1, 1), (0, 1)),
    "right-up": ((-1, 1), (-1, 0), (-1, -1), (0, -1)),
    "left-down": ((1, 1), (1, 0), (1, -1), (0, -1)),
    "right-down": ((1, -1), (1, 0), (1, 1), (0, 1)),
}


def _padded(allowed: np.ndarray) -> bytes:
    """The map padded by one zero pixel on every side (neighbours never leave it), as bytes
    (nonzero: allowed); indexing bytes is as fast as a bytearray and needs no second copy."""
    a = np.asarray(allowed)
    a = a.view(np.uint8) if a.dtype == bool else (a != 0).view(np.uint8) if a.dtype != np.uint8 else a
    return cv2.copyMakeBorder(np.ascontiguousarray(a), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0).tobytes()


def grow(allowed: np.ndarray, seeds_r: np.ndarray, seeds_c: np.ndarray, direction: str,
         max_steps: int = 100_000, _buf: bytes | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels reached by growing from the seeds in one direction (seeds excluded).

    ``allowed``: bool/uint8 map of the pixels growth may step on (the Canny
    edges, possibly restricted).  Returns (rows, cols) int arrays.
    """
    h, w = allowed.shape
    wp = w + 2
    buf = _padded(allowed) if _buf is None else _buf
    deltas = [di * wp + dj for di, dj in NEIGHBOURHOODS[direction]]
    d0, d1, d2, d3 = deltas
    visited = bytearray(len(buf))
    out: list[int] = []
    seeds = (np.asarray(seeds_r, np.int64) + 1) * wp + (np.asarray(seeds_c, np.int64) + 1)
    # a seed that is itself on an allowed pixel starts a walk; seeds count as visited (marked
    # through a numpy view of the bytearray: one scatter instead of a Python loop)
    np.frombuffer(visited, np.uint8)[seeds] = 1
    steps = 0
    for p in seeds.tolist():
        while steps < max_steps:
            steps += 1
            if buf[p + d0]:
                q = p + d0
            elif buf[p + d1]:
                q = p + d1
            elif buf[p + d2]:
                q = p + d2
            elif buf[p + d3]:
                q = p + d3
            else:
                break
            if visited[q]:
                break
            visited[q] = 1
            out.append(q)
            p = q
    if not out:
        e = np.zeros(0, np.intp)
        return e, e
    flat = np.asarray(out, np.int64)
    return (flat // wp - 1).astype(np.intp), (flat % wp - 1).astype(np.intp)


def directional_growth(allowed: np.ndarray, seeds_r: np.ndarray, seeds_c: np.ndarray, side: str
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Seeds plus their up- and down-growth for one side ("left" or "right")."""
    if side not in ("left", "right"):
        raise ValueError(f"side must be left or right, got {side!r}")
    buf = _padded(allowed)
    ur, uc = grow(allowed, seeds_r, seeds_c, f"{side}-up", _buf=buf)
    dr, dc = grow(allowed, seeds_r, seeds_c, f"{side}-down", _buf=buf)
    rows = np.concatenate([np.asarray(seeds_r, np.intp), ur, dr])
    cols = np.concatenate([np.asarray(seeds_c, np.intp), uc, dc])
    return rows, cols
