"""GeoNet's second, enlarged look at an object that is small in the frame
(``Segmenter.proposals``, ``ZOOM_BELOW``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from recognition.masks import load_photo
from recognition.vision.segment import MIN_ZOOM_SHARE, ZOOM_BELOW, Segmenter

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "mug.jpg"


@pytest.fixture(scope="module")
def seg() -> Segmenter:
    return Segmenter(threads=1)


def test_the_second_look_runs_only_below_its_share(seg: Segmenter) -> None:
    photo = load_photo(SAMPLE)
    out = seg.heads(photo)
    # The sample mug's box, grown by the margin, is about 0.65 of the photo's side.
    seg.zoom_below = 0.5
    try:
        assert seg._zoom_box(out, photo.shape[:2]) is None
        seg.zoom_below = 0.8
        box = seg._zoom_box(out, photo.shape[:2])
    finally:
        seg.zoom_below = ZOOM_BELOW
    assert box is not None
    x0, y0, side = box
    h, w = photo.shape[:2]
    assert MIN_ZOOM_SHARE * max(h, w) <= side < 0.8 * max(h, w)
    # The crop is centred on the mug: the photo's centre region lies inside it.
    assert x0 < w / 2 < x0 + side and y0 < h / 2 < y0 + side


def test_a_small_object_is_found_through_its_second_look(seg: Segmenter) -> None:
    photo = load_photo(SAMPLE)
    h, w = photo.shape[:2]
    # The mug at a third of the frame: without the second look stage 1 sees it at 85 px.
    canvas = np.full((3 * h, 3 * w, 3), np.median(photo.reshape(-1, 3), axis=0), np.uint8)
    canvas[h : 2 * h, w : 2 * w] = photo
    alone = seg(photo).masks.bodies[0].mask
    found = seg(canvas).masks
    body = max(found.bodies, key=lambda i: i.mask.sum()).mask
    inter = (body[h : 2 * h, w : 2 * w] & alone).sum()
    assert inter / (body.sum() + alone.sum() - inter) > 0.8
