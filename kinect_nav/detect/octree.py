"""Stage 3: the dominant colour by octree colour quantisation (vectorised).

A colour (c0, c1, c2) of 8-bit channels is a path in an octree: at level k
(k = 1 is the root's children) the child index is the k-th most significant
bit of each channel, (b0 << 2) | (b1 << 1) | b2.  Truncated to ``depth``
levels, the path is the *bit-interleaved code* of the colour, an integer in
[0, 8**depth).  Because the most significant bits come first, the colours of
one node at level l are exactly the codes in one contiguous range
[p << 3(depth - l), (p + 1) << 3(depth - l)), p being the node's own code.

The reducible octree (Gervautz & Purgathofer), in its insert-then-reduce form:

1. insert every colour: the leaf counts are one ``np.bincount`` over the codes;
2. while more than ``palette_colors`` leaves remain, merge the least populated
   node of the deepest level that still has children into a single leaf
   (ties: smaller code first).  All leaves are at one level until the final
   partial merge, so each level is one sorted array: merging its k least
   populated nodes removes sum(children - 1) leaves, and the k needed is one
   ``searchsorted`` on the cumulative sum;
   The root itself is never merged: with ``palette_colors`` < 8 the palette can
   keep up to 8 level-1 colours (never with the default 8);
3. the palette is the remaining leaves; a lookup table of 8**depth entries maps
   every colour code to its leaf (the contiguous ranges above), so the whole
   image is mapped with one indexing operation.

Colours absent from the quantised set (other pixels of the whole image) map to
the palette colour nearest their level-3 cell, or to :data:`NO_COLOR` when no
palette colour is within ``max_dist``.

:class:`ReferenceOctree` is the slow, obviously correct pointer-based version
the tests compare against.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinect_nav.detect.arrays import unique_ints

NO_COLOR = 255
_SPREAD_CACHE: dict = {}
_LUT16_CACHE: dict = {}
_COARSE = 3  # level at which unseen colours look for their nearest palette colour


def _spread_table(depth: int) -> np.ndarray:
    """spread[v]: the top ``depth`` bits of v, spaced three apart (MSB first)."""
    t = _SPREAD_CACHE.get(depth)
    if t is None:
        t = np.zeros(256, np.int32)
        for v in range(256):
            code = 0
            for k in range(depth):
                bit = (v >> (7 - k)) & 1
                code |= bit << (3 * (depth - 1 - k))
            t[v] = code
        _SPREAD_CACHE[depth] = t
    return t


def color_codes(channels: np.ndarray, depth: int = 5) -> np.ndarray:
    """Bit-interleaved octree codes of (..., 3) uint8 colours in [0, 8**depth) (uint16 or int32)."""
    if not 1 <= depth <= 8:
        raise ValueError(f"octree depth must be 1..8, got {depth}")
    sp = _spread_table(depth)
    c = np.asarray(channels)
    if depth <= 5 and c.dtype == np.uint8 and c.ndim == 3 and c.shape[2] == 3:
        # one OpenCV pass: per-channel table of pre-shifted bits, then the sum of the three
        # (disjoint bits, so sum == or); 15-bit codes fit uint16
        lut = _LUT16_CACHE.get(depth)
        if lut is None:
            lut = np.zeros((1, 256, 3), np.uint16)
            lut[0, :, 0], lut[0, :, 1], lut[0, :, 2] = sp << 2, sp << 1, sp
            _LUT16_CACHE[depth] = lut
        return cv2.transform(cv2.LUT(np.ascontiguousarray(c), lut), np.ones((1, 3), np.float32))
    code = np.take(sp, c[..., 0]) << 2
    code |= np.take(sp, c[..., 1]) << 1
    code |= np.take(sp, c[..., 2])
    return code


def code_of(color: tuple[int, int, int], depth: int) -> int:
    """The code of one colour (scalar helper)."""
    return int(color_codes(np.array([color], np.uint8), depth)[0])


@dataclass(frozen=True)
class Palette:
    """The quantisation result."""

    depth: int
    levels: np.ndarray     # (n,) int: level of each leaf (1..depth)
    prefixes: np.ndarray   # (n,) int: code of each leaf at its level
    counts: np.ndarray     # (n,) int64: colours (pixels) in each leaf
    means: np.ndarray      # (n, 3) float32: mean colour of each leaf
    lut: np.ndarray        # (8**depth,) uint8: code -> palette index (NO_COLOR: none)

    @property
    def size(self) -> int:
        return int(self.counts.size)

    def dominant(self) -> int:
        """Index of the palette colour covering most of the quantised colours (-1 if empty)."""
        return int(np.argmax(self.counts)) if self.counts.size else -1

    def map_codes(self, codes: np.ndarray) -> np.ndarray:
        return self.lut.take(codes)


_CENTRE_CACHE: dict = {}


def _cell_centres(depth: int, level: int) -> np.ndarray:
    """Centre colour of every node at ``level`` (8**level, 3) float32 (cached)."""
    key = (depth, level)
    if key in _CENTRE_CACHE:
        return _CENTRE_CACHE[key]
    n = 8 ** level
    codes = np.arange(n)
    ch = np.zeros((n, 3), np.int64)
    for k in range(level):
        tri = (codes >> (3 * (level - 1 - k))) & 7
        for c in range(3):
            ch[:, c] |= ((tri >> (2 - c)) & 1) << (7 - k)
    out = (ch + (1 << (8 - level)) / 2.0).astype(np.float32)
    out.setflags(write=False)
    _CENTRE_CACHE[key] = out
    return out


_CENTRE_T_CACHE: dict = {}


def _cell_centres_t(depth: int, level: int) -> np.ndarray:
    """``_cell_centres(depth, level).T`` as a C-contiguous (3, 8**level) array (cached)."""
    key = (depth, level)
    got = _CENTRE_T_CACHE.get(key)
    if got is None:
        got = _CENTRE_T_CACHE[key] = np.ascontiguousarray(_cell_centres(depth, level).T)
        got.setflags(write=False)
    return got


def reduce_counts(counts_leaf: np.ndarray, depth: int, max_leaves: int, nonzero: np.ndarray | None = None):
    """The reduction on node counts only: (levels, prefixes) of the final leaves, as arrays.

    ``nonzero``: ``np.flatnonzero(counts_leaf)`` when the caller has it already."""
    # (flatnonzero of a bool map: that of the int64 counts is ~5x slower with numpy 2.x)
    prefixes = np.flatnonzero(counts_leaf != 0) if nonzero is None else nonzero
    counts = counts_leaf[prefixes].astype(np.int64)
    levels = np.full(prefixes.size, depth, np.int64)
    level = depth
    while prefixes.size > max_leaves and level > 1:  # the root is never a leaf
        # all leaves are at `level`; their parents are the nodes of level - 1
        parents = unique_ints(prefixes >> 3)
        inverse = np.searchsorted(parents, prefixes >> 3)
        pcount = np.bincount(inverse, weights=counts, minlength=parents.size).astype(np.int64)
        nchild = np.bincount(inverse, minlength=parents.size)
        order = np.lexsort((parents, pcount))  # least populated first, then smaller code
        gain = np.cumsum(nchild[order] - 1)
        excess = prefixes.size - max_leaves
        if gain[-1] < excess:
            # merge the whole level and go up
            prefixes, counts = parents, pcount
            levels = np.full(prefixes.size, level - 1, np.int64)
            level -= 1
            continue
        k = int(np.searchsorted(gain, excess)) + 1  # first k merges reach <= max_leaves
        merged = np.zeros(parents.size, bool)
        merged[order[:k]] = True
        keep_child = ~merged[inverse]
        prefixes = np.concatenate([parents[merged], prefixes[keep_child]])
        counts = np.concatenate([pcount[merged], counts[keep_child]])
        levels = np.concatenate([np.full(int(merged.sum()), level - 1, np.int64),
                                 np.full(int(keep_child.sum()), level, np.int64)])
        break
    return levels, prefixes, counts


def octree_quantize(codes: np.ndarray, channels: np.ndarray | None = None, depth: int = 5,
                    palette_colors: int = 8, max_dist: float = 48.0) -> Palette:
    """Quantise the colours with these codes (1-D int array) to at most ``palette_colors``.

    ``channels`` (N, 3) are the same colours, for the palette's mean colours; if
    omitted the leaves' cell centres are used.
    """
    codes = np.asarray(codes).ravel()
    nleaf = 8 ** depth
    counts_leaf = np.bincount(codes, minlength=nleaf)
    nz = np.flatnonzero(counts_leaf != 0)
    levels, prefixes, counts = reduce_counts(counts_leaf, depth, palette_colors, nz)
    n = prefixes.size
    # mean colour of each final leaf: sums over its code range
    shift = 3 * (depth - levels)
    starts = prefixes << shift
    ends = (prefixes + 1) << shift
    means = np.zeros((n, 3), np.float32)
    if n:
        if channels is not None:
            ch = np.asarray(channels).reshape(-1, 3)
            sums = np.stack([np.bincount(codes, weights=ch[:, c], minlength=nleaf)[nz] for c in range(3)], axis=1)
        else:  # cell centres stand for the colours
            sums = _cell_centres(depth, depth)[nz] * counts_leaf[nz, None]
        lo = np.searchsorted(nz, starts)
        hi = np.searchsorted(nz, ends)
        # each leaf's sum over its code range as a difference of running sums: the sums are of
        # 8-bit values times counts (integers, or halves at depth 8), exact in float64 in any order,
        # so this is the per-leaf sum bit for bit, without a loop over the leaves
        run = np.zeros((nz.size + 1, 3), np.float64)
        np.cumsum(sums, axis=0, out=run[1:])
        means[:] = (run[hi] - run[lo]) / np.maximum(counts, 1)[:, None]
    if not n:
        lut = np.full(nleaf, NO_COLOR, np.uint8)
    else:
        # unseen colours: nearest palette colour of their coarse cell, if close enough
        coarse = min(_COARSE, depth)
        cct = _cell_centres_t(depth, coarse)
        # squared distances, one (palette colour, cell) plane per channel: the same float32
        # arithmetic as (cc[:, None, :] - means[None]) ** 2 summed left to right over the 3-long axis,
        # laid out so that no numpy loop runs over an axis of 3 or 8 (~10x cheaper)
        m = means.T
        d2 = (cct[0][None, :] - m[0][:, None]) ** 2
        d2 += (cct[1][None, :] - m[1][:, None]) ** 2
        d2 += (cct[2][None, :] - m[2][:, None]) ** 2
        near = np.argmin(d2, axis=0)             # (the first minimum, as argmin along the cells' rows)
        ok = d2.min(axis=0) <= max_dist ** 2     # (the value at the argmin)
        coarse_lut = np.where(ok, near, NO_COLOR).astype(np.uint8)
        lut = np.repeat(coarse_lut, 8 ** (depth - coarse))
        for i in range(n):  # at most palette_colors ranges
            lut[starts[i]:ends[i]] = i
    return Palette(depth, levels, prefixes, counts, means, lut)


# --------------------------------------------------------------------------- reference


class _Node:
    __slots__ = ("children", "count", "level", "code")

    def __init__(self, level: int, code: int):
        self.children: dict[int, _Node] = {}
        self.count = 0
        self.level = level
        self.code = code


class ReferenceOctree:
    """A slow, pointer-based reducible octree, written to be obviously correct.

    insert() walks every colour down ``depth`` levels, counting pixels in every
    node; reduce() repeatedly finds the deepest level holding a node with
    children and merges the least populated such node (ties: smaller code)
    into a leaf, until at most ``max_leaves`` leaves remain.
    """

    def __init__(self, depth: int = 5):
        self.depth = depth
        self.root = _Node(0, 0)

    def insert(self, color) -> None:
        node = self.root
        node.count += 1
        c0, c1, c2 = (int(x) for x in color)
        for k in range(self.depth):
            idx = (((c0 >> (7 - k)) & 1) << 2) | (((c1 >> (7 - k)) & 1) << 1) | ((c2 >> (7 - k)) & 1)
            child = node.children.get(idx)
            if child is None:
                child = node.children[idx] = _Node(k + 1, (node.code << 3) | idx)
            child.count += 1
            node = child

    def leaves(self) -> list[_Node]:
        out, stack = [], [self.root]
        while stack:
            n = stack.pop()
            if n.children:
                stack.extend(n.children.values())
            elif n is not self.root:
                out.append(n)
        return out

    def _internal(self) -> list[_Node]:
        out, stack = [], [self.root]
        while stack:
            n = stack.pop()
            if n.children:
                out.append(n)
                stack.extend(n.children.values())
        return out

    def reduce(self, max_leaves: int) -> None:
        while len(self.leaves()) > max_leaves:
            internal = self._internal()
            deepest = max(n.level for n in internal)
            if deepest == 0:  # only the root's children are left: the root is never merged
                break
            cands = [n for n in internal if n.level == deepest]
            victim = min(cands, key=lambda n: (n.count, n.code))
            victim.children = {}

    def palette(self) -> list[tuple[int, int, int]]:
        """Sorted (level, code, count) of the leaves."""
        return sorted((n.level, n.code, n.count) for n in self.leaves())

    def lookup(self, color) -> tuple[int, int] | None:
        """(level, code) of the leaf holding ``color``, or None if its path leaves the tree."""
        node = self.root
        c0, c1, c2 = (int(x) for x in color)
        for k in range(self.depth):
            if not node.children:
                return node.level, node.code
            idx = (((c0 >> (7 - k)) & 1) << 2) | (((c1 >> (7 - k)) & 1) << 1) | ((c2 >> (7 - k)) & 1)
            node = node.children.get(idx)
            if node is None:
                return None
        return node.level, node.code
