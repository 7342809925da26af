"""Stages 4 and 5: the corridor-candidate-binary map and the dominant-colour-binary map."""

from __future__ import annotations

import cv2
import numpy as np

from kinect_nav.detect.arrays import masked


def largest_component(mask: np.ndarray, connectivity: int = 8) -> np.ndarray:
    """The largest connected region of a binary map (bool), empty if there is none."""
    return component_overlapping(mask, None, connectivity)


def component_overlapping(mask: np.ndarray, reference: np.ndarray | None, connectivity: int = 8) -> np.ndarray:
    """The connected region of ``mask`` that overlaps ``reference`` most (bool).

    When nothing overlaps (an empty or absent reference), the largest region is returned.
    """
    m = np.asarray(mask)
    m = m.view(np.uint8) if m.dtype == bool else m.astype(np.uint8, copy=False)
    # (the labels of connectedComponentsWithStats, without the statistics: ~2x cheaper)
    n, labels = cv2.connectedComponents(m, connectivity=connectivity, ltype=cv2.CV_32S)
    if n <= 1:
        return np.zeros(m.shape, bool)
    if reference is not None:
        ov = np.bincount(masked(labels, np.asarray(reference, bool)), minlength=n)
        ov[0] = 0
        if ov.max() > 0:
            return labels == int(np.argmax(ov))
    area = np.bincount(labels.ravel(), minlength=n)
    return labels == 1 + int(np.argmax(area[1:]))


def select_labels(labels: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``keep[labels]``: the bool map of the pixels whose label is kept (``keep``: one bool per
    label).  One cv2.LUT pass when the labels fit a byte (~5x cheaper), else a flat take."""
    if keep.size <= 256:
        lut = np.zeros(256, np.uint8)
        lut[: keep.size] = keep
        return cv2.LUT(labels.astype(np.uint8), lut).view(bool)
    return keep.take(labels)


def is_dominant(palette_index: np.ndarray, dominant) -> np.ndarray:
    """Pixels whose palette index is the dominant colour (an int) or one of a set of them."""
    if np.isscalar(dominant):
        return palette_index == dominant
    lut = np.zeros(256, bool)
    lut[np.asarray(list(dominant), np.intp)] = True
    p = np.asarray(palette_index)
    if p.dtype == np.uint8 and p.ndim == 2:     # one cv2.LUT pass (~20x numpy's fancy indexing)
        return cv2.LUT(np.ascontiguousarray(p), lut.view(np.uint8)).view(bool)
    return lut[p]


def candidate_binary_map(palette_index: np.ndarray, candidates: np.ndarray, dominant) -> np.ndarray:
    """Stage 4: candidates whose colour maps to the dominant colour, largest connected region."""
    return largest_component(is_dominant(palette_index, dominant) & candidates)


def dominant_binary_map(palette_index: np.ndarray, dominant, candidate_region: np.ndarray,
                        keep: str = "overlap", exclude: np.ndarray | None = None,
                        dominant_mask: np.ndarray | None = None) -> np.ndarray:
    """Stage 5: the dominant colour over the whole image, one connected region.

    The paper keeps "the biggest connected region".  In a greenhouse the largest
    floor-coloured region is not always the corridor (the floor under the
    benches, a side path, a sunlit wall), so by default (``keep="overlap"``) the
    region kept is the one overlapping the candidate region most: the corridor
    the candidates found, which is what the paper means.  ``keep="largest"`` is
    the paper's literal rule.  ``exclude`` (beyond the paper, the depth veto):
    pixels that are not floor whatever their colour, e.g. those whose valid
    depth puts them above the floor (grow-bags as pale as a sunlit path).
    ``dominant_mask``: ``is_dominant(palette_index, dominant)`` when the caller has it (not modified).
    """
    if dominant_mask is None:
        m = is_dominant(palette_index, dominant)
        if exclude is not None:
            m &= ~exclude
    else:
        m = dominant_mask & ~exclude if exclude is not None else dominant_mask
    if keep == "largest":
        return largest_component(m)
    return component_overlapping(m, candidate_region)


def dominant_set(palette_means: np.ndarray, candidate_counts: np.ndarray, dominant: int, share: float,
                 chroma_dist: float) -> list[int]:
    """Beyond the paper: the palette colours that are the floor too.

    Under a hard shadow, or a smooth brightness gradient along the floor, the
    octree splits the floor into several palette colours of the same
    chromaticity; the paper's single dominant colour then covers only part of
    it.  A palette colour joins the dominant one when it covers at least
    ``share`` times as many candidates (floor-height points: floor evidence
    from depth) and its mean chromaticity (the first two quantised channels)
    is within ``chroma_dist``.  Colours of few candidates (grow-bags, plants
    at floor height) stay out whatever their colour.
    """
    out = [int(dominant)]
    if share <= 0 and chroma_dist <= 0:
        return out
    ref = palette_means[dominant, :2]
    need = share * candidate_counts[dominant]
    for i in range(palette_means.shape[0]):
        if i == dominant or candidate_counts[i] < need:
            continue
        if float(np.hypot(*(palette_means[i, :2] - ref))) <= chroma_dist:
            out.append(i)
    return out


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """The region with its holes filled (background not connected to the image border).

    Beyond the paper: a stain, a drain or a dropped leaf on the path leaves a
    hole in the dominant-colour region, and every hole has left and right
    boundaries of its own, which are not corridor edges.
    """
    m = np.ascontiguousarray(mask, bool)
    # the region padded by one background pixel all round, flooded from a corner (no flood mask:
    # ~3x cheaper than with an all-zero one, the same fill)
    ff = cv2.copyMakeBorder(m.view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    cv2.floodFill(ff, None, (0, 0), 2, flags=4)
    return ff[1:-1, 1:-1] != 2
