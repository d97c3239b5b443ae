"""A box around one object -> its mask, by GrabCut (OpenCV): the fallback of a box prompt
when the network finds nothing inside the box (``autosweep studio``'s box tool).

GrabCut learns two colour models, the box's surroundings as background and its inside
as probable foreground, and cuts the box along the photo's edges. Two things keep it
from taking the floor for the object:

* inside the box, the pixels of a colour common in the surroundings (less what is
  already a part) start as probable background, not foreground: the floor seen through
  a handle's hole does not teach the object's colour model the floor's colours;
* its colour models start from OpenCV's random k-means: the seed is fixed, so the same
  box on the same photo gives the same mask.

It always returns some foreground, so the cut is judged before it is trusted: the
object must be one region that stays clear of the box's border (a box drawn around an
object touches it at its extremes only; a box drawn on a floor pattern cuts the pattern
all along its sides) and big enough to fit a profile to.
"""

from __future__ import annotations

import numpy as np

from autosweep_cad.errors import NothingFoundError
from recognition.masks import Box, largest_piece

__all__ = ["MAX_BORDER_SHARE", "MIN_AREA_SHARE", "grabcut_in_box"]

#: GrabCut sees the box grown by this share of its longer side on each side: enough
#: surroundings to learn the background's colours from, at a cost that stays small.
CONTEXT = 0.5
#: GrabCut's iterations (OpenCV's examples use 5; the cut changes little after).
ITERATIONS = 5
#: The seed of OpenCV's random numbers for GrabCut's k-means.
SEED = 0
#: Colours are compared in bins of 256 / LEVELS per channel; a colour is common in the
#: surroundings when at least COMMON_SHARE of their pixels fall in its bin.
LEVELS = 8
COMMON_SHARE = 0.005
#: The object is there when it covers at least this share of the box (and 64 px) ...
MIN_AREA_SHARE = 0.01
MIN_AREA_PX = 64
#: ... and at most this share of the box's one-pixel border is the object's.
MAX_BORDER_SHARE = 0.25


def _border(shape: tuple[int, int], box: Box) -> np.ndarray:
    """(H, W) bool: the one-pixel ring just inside ``box``."""
    ring = np.zeros(shape, dtype=bool)
    ring[box.y0 : box.y1, box.x0 : box.x1] = True
    ring[box.y0 + 1 : box.y1 - 1, box.x0 + 1 : box.x1 - 1] = False
    return ring


def _start_labels(crop: np.ndarray, inside: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """GrabCut's first labels of a crop (h, w, 3): background outside the box; inside it,
    probable background where the colour is common around the box (what is ``taken``
    left out of that count), probable foreground elsewhere."""
    import cv2

    q = (crop // (256 // LEVELS)).astype(np.int32)
    bins = (q[..., 0] * LEVELS + q[..., 1]) * LEVELS + q[..., 2]
    around = ~inside & ~taken
    share = np.bincount(bins[around], minlength=LEVELS**3) / max(1, int(around.sum()))
    labels = np.full(crop.shape[:2], cv2.GC_BGD, np.uint8)
    labels[inside] = cv2.GC_PR_FGD
    labels[inside & ~taken & (share[bins] >= COMMON_SHARE)] = cv2.GC_PR_BGD
    return labels


def grabcut_in_box(image: np.ndarray, box: Box, *, exclude: np.ndarray | None = None, seed: int = SEED) -> np.ndarray:
    """The mask (H, W) bool of the object inside ``box`` of ``image`` (H, W, 3) uint8 RGB.

    ``exclude`` (H, W) bool: pixels that belong to something else already (the parts
    already found), taken out of the cut before it is judged. ``seed``: of GrabCut's
    k-means (the same seed, the same mask). Raises NothingFoundError
    naming the box when no object stands out inside it (see the module docstring).
    """
    import cv2

    h, w = image.shape[:2]
    box.check_inside(w, h)
    where = f"box {box}"
    pad = round(CONTEXT * max(box.width, box.height))
    x0, y0 = max(0, box.x0 - pad), max(0, box.y0 - pad)
    x1, y1 = min(w, box.x1 + pad), min(h, box.y1 + pad)
    crop = np.ascontiguousarray(image[y0:y1, x0:x1, ::-1])  # OpenCV's BGR
    taken = np.zeros(crop.shape[:2], dtype=bool) if exclude is None else exclude[y0:y1, x0:x1]
    inside = np.zeros(crop.shape[:2], dtype=bool)
    inside[box.y0 - y0 : box.y1 - y0, box.x0 - x0 : box.x1 - x0] = True
    labels = _start_labels(crop, inside, taken)
    if not (labels == cv2.GC_PR_FGD).any():
        raise NothingFoundError(where, "no object found inside the box (it holds only the colours around it)")
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(seed)
    try:
        rect = (box.x0 - x0, box.y0 - y0, box.width, box.height)  # unused: the labels say it
        cv2.grabCut(crop, labels, rect, bgd, fgd, ITERATIONS, cv2.GC_INIT_WITH_MASK)
    except cv2.error as err:  # too few samples of one side to model its colours
        raise NothingFoundError(where, "no object found inside the box") from err
    found = np.zeros((h, w), dtype=bool)
    found[y0:y1, x0:x1] = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    if exclude is not None:
        found &= ~exclude
    found = largest_piece(found)
    if found.sum() < max(MIN_AREA_PX, MIN_AREA_SHARE * box.width * box.height):
        raise NothingFoundError(where, "no object found inside the box")
    if found[_border((h, w), box)].mean() > MAX_BORDER_SHARE:
        raise NothingFoundError(where, "no object stands out inside the box (draw it around one object)")
    return found
