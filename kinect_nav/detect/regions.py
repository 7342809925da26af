"""Stages 4 and 5: the corridor-candidate-binary map and the dominant-colour-binary map."""

from __future__ import annotations

import cv2
import numpy as np


def largest_component(mask: np.ndarray, connectivity: int = 8) -> np.ndarray:
    """The largest connected region of a binary map (bool), empty if there is none."""
    m = np.asarray(mask).astype(np.uint8, copy=False)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=connectivity, ltype=cv2.CV_32S)
    if n <= 1:
        return np.zeros(m.shape, bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def component_overlapping(mask: np.ndarray, reference: np.ndarray, connectivity: int = 8) -> np.ndarray:
    """The connected region of ``mask`` that overlaps ``reference`` most (bool).

    When nothing overlaps (an empty reference), the largest region is returned.
    """
    m = np.asarray(mask).astype(np.uint8, copy=False)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=connectivity, ltype=cv2.CV_32S)
    if n <= 1:
        return np.zeros(m.shape, bool)
    ov = np.bincount(labels[np.asarray(reference, bool)], minlength=n)
    ov[0] = 0
    if ov.max() == 0:
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    else:
        best = int(np.argmax(ov))
    return labels == best


def candidate_binary_map(palette_index: np.ndarray, candidates: np.ndarray, dominant: int) -> np.ndarray:
    """Stage 4: candidates whose colour maps to the dominant colour, largest connected region."""
    return largest_component((palette_index == dominant) & candidates)


def dominant_binary_map(palette_index: np.ndarray, dominant: int, candidate_region: np.ndarray,
                        keep: str = "overlap") -> np.ndarray:
    """Stage 5: the dominant colour over the whole image, one connected region.

    The paper keeps "the biggest connected region".  In a greenhouse the largest
    floor-coloured region is not always the corridor (the floor under the
    benches, a side path, a sunlit wall), so by default (``keep="overlap"``) the
    region kept is the one overlapping the candidate region most: the corridor
    the candidates found, which is what the paper means.  ``keep="largest"`` is
    the paper's literal rule.
    """
    m = palette_index == dominant
    if keep == "largest":
        return largest_component(m)
    return component_overlapping(m, candidate_region)
