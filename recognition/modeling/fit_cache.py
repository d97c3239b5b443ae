"""Per-body fits kept between calls of the modeling stage on masks that share bodies.

The studio fits the photo's masks again after every correction, yet most corrections
touch one part: deleting a handle leaves the body's masks as they were. A body with a
profile is fitted (:func:`~recognition.modeling.body.fit_body`, most of the stage's time)
from its own two masks, the camera, its straight/curved probability, the options, the
photo's edges and the pixel where its axis ends (where the strokes gave one) only, so the same inputs give the same fit and it can be kept.
What follows the per-body fits (the profile-less parts hung from them, the placement
by contact, the coaxial snap) depends on every part, so it runs again each time, on
copies: nothing the cache holds is ever handed out to be changed.

``autosweep run`` fits each photo once and has no use for it; the modeling stage without
a cache is what it was.
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import Instance
from recognition.modeling.fitted import Fitted
from recognition.modeling.options import ModelingOptions

__all__ = ["FitCache"]


def _digest(*arrays: np.ndarray) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(repr((a.shape, a.dtype.str)).encode())
        h.update(a.tobytes())
    return h.digest()


class FitCache:
    """The last ``size`` per-body fits, by everything that determines them."""

    def __init__(self, size: int = 64) -> None:
        self.size = size
        self._fits: OrderedDict[bytes, Fitted] = OrderedDict()
        self.hits = self.misses = 0

    @staticmethod
    def key(
        body: Instance,
        profile: Instance,
        k: Intrinsics,
        curved: float | None,
        options: ModelingOptions,
        edges: bytes | None,
        *,
        end: tuple[float, float] | None = None,
        occluders: np.ndarray | None = None,
    ) -> bytes:
        """What the body's fit depends on: both masks (names, classes, pixels), the
        camera, the classifier's word, the options, the edge map's digest and the pixel
        where its axis ends (``end``, None: not given), and the other parts' pixels that its
        sections are measured across (``occluders``)."""
        end_px = None if end is None else (float(end[0]), float(end[1]))
        head = repr(
            (body.name, body.cls.value, profile.name, profile.cls.value, k, curved, options, edges, end_px)
        ).encode()
        masks = (body.mask, profile.mask) if occluders is None else (body.mask, profile.mask, occluders)
        return hashlib.blake2b(head, digest_size=16).digest() + _digest(*masks)

    @staticmethod
    def edges_digest(edges: np.ndarray | None) -> bytes | None:
        return None if edges is None else _digest(edges)

    def fitted(self, key: bytes, fit: Callable[[], Fitted]) -> Fitted:
        """A copy of the fit kept under ``key``, or ``fit()`` (kept, a copy returned).
        A fit that raises is not kept: it raises again the next time."""
        kept = self._fits.get(key)
        if kept is None:
            self.misses += 1
            kept = fit()
            self._fits[key] = kept
            while len(self._fits) > self.size:
                self._fits.popitem(last=False)
        else:
            self.hits += 1
            self._fits.move_to_end(key)
        return copy.deepcopy(kept)
