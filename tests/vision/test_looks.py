"""Stage 1's look at each object of its own (``recognition.vision.looks``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from recognition.masks import MaskClass
from recognition.vision.looks import MAX_LOOKS, Look, look_boxes, of_look
from recognition.vision.scales import across_scales

BODY, PROFILE = MaskClass.CYLINDER_BODY, MaskClass.CYLINDER_PROFILE
MARGIN, BELOW, SHARE = 0.15, 0.85, 0.25
SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "mug.jpg"


def _square(x0: int, y0: int, side: int, size: int = 400) -> np.ndarray:
    p = np.zeros((size, size), np.float32)
    p[y0 : y0 + side, x0 : x0 + side] = 0.9
    return p


def test_objects_apart_get_a_look_each_and_touching_ones_share_one() -> None:
    tin, lid = (BODY, 0.6, _square(20, 40, 30)), (PROFILE, 0.8, _square(22, 30, 26))
    jar = (BODY, 0.5, _square(300, 300, 40))
    boxes = look_boxes([tin, lid, jar], MARGIN, BELOW, SHARE, min_score=0.3)
    assert len(boxes) == 2
    (x0, y0, side), (x1, y1, side1) = (b.crop for b in boxes)
    # The most confident group first (the lid's), each crop at least SHARE of the frame
    # and centred on its group.
    assert side == side1 == SHARE * 400
    assert abs(x0 + side / 2 - 35) < 1 and abs(y0 + side / 2 - 50) < 1
    assert abs(x1 + side1 / 2 - 320) < 1 and abs(y1 + side1 / 2 - 320) < 1


def test_weak_seeds_large_groups_and_more_than_max_looks_get_none() -> None:
    weak = (BODY, 0.2, _square(20, 20, 30))
    assert look_boxes([weak], MARGIN, BELOW, SHARE, min_score=0.3) == []
    assert len(look_boxes([weak], MARGIN, BELOW, SHARE, min_score=0.1)) == 1
    large = (BODY, 0.9, _square(10, 10, 320))  # its crop would be most of the frame
    assert look_boxes([large], MARGIN, BELOW, SHARE, min_score=0.3) == []
    many = [(BODY, 0.5 + 0.01 * k, _square(5 + 80 * k, 5 + 80 * k, 20)) for k in range(5)]
    boxes = look_boxes(many, MARGIN, BELOW, SHARE, min_score=0.3)
    assert len(boxes) == MAX_LOOKS
    x0, _, side = boxes[0].crop
    assert abs(x0 + side / 2 - (5 + 320 + 10)) < 1  # the most confident


def test_a_look_keeps_only_the_objects_it_was_made_for() -> None:
    look = Look((100.0, 100.0, 100.0), (120.0, 120.0, 170.0, 170.0))
    assert of_look(_square(125, 125, 40), look)
    assert not of_look(_square(150, 150, 60), look)  # runs past the crop's lower right
    assert not of_look(_square(172, 102, 20), look)  # inside the crop, beside the group
    # At the photo's border the crop ends with the photo: nothing lies beyond it.
    assert of_look(_square(0, 0, 30), Look((0.0, 0.0, 100.0), (0.0, 0.0, 40.0, 40.0)))
    assert not of_look(np.zeros((400, 400), np.float32), look)  # nothing there at all


def test_a_looks_instances_replace_theirs_and_keep_the_rest() -> None:
    coarse_tin = (BODY, 0.3, _square(20, 40, 28))
    elsewhere = (BODY, 0.7, _square(300, 300, 40))
    look_tin = (BODY, 0.6, _square(19, 39, 32))
    look_twice = (BODY, 0.5, _square(20, 40, 31))  # the same tin from a second look
    look_lid = (PROFILE, 0.8, _square(22, 30, 26))  # the other layer: an object of its own
    out = across_scales([coarse_tin, elsewhere], [look_twice, look_tin, look_lid], math.inf)
    assert [(c[0], c[1]) for c in out] == [(BODY, 0.7), (PROFILE, 0.8), (BODY, 0.6)]
    assert across_scales([coarse_tin], [], math.inf) == [coarse_tin]


def _nine_mugs(shrink: int) -> np.ndarray:
    """Nine mugs, the sample photo shrunk by ``shrink`` and tiled (as in test_scales): the
    joint box is the frame, and each mug is a group of its own."""
    import cv2

    from recognition.masks import load_photo

    photo = load_photo(SAMPLE)
    h, w = photo.shape[:2]
    return np.tile(cv2.resize(photo, (w // shrink, h // shrink), interpolation=cv2.INTER_AREA), (3, 3, 1))


def test_a_look_never_enlarges_the_photo_so_a_small_one_gets_none() -> None:
    from recognition.vision.segment import Segmenter

    # Nine mugs on a 255-px photo: their joint box is too large for the second look, but
    # a look's crop of the network's input in photo pixels is the whole photo.
    canvas = _nine_mugs(6)
    on, off = Segmenter(threads=1, looks=0.2), Segmenter(threads=1)
    assert off._zoom_box(off.heads(canvas), canvas.shape[:2]) is None
    a, b = on.proposals(canvas).probs, off.proposals(canvas).probs
    # Allowed to enlarge, the mugs would be looked at.
    assert look_boxes(b, MARGIN, BELOW, SHARE, min_score=0.2)
    assert len(a) == len(b) and all(np.array_equal(p[2], q[2]) for p, q in zip(a, b, strict=True))


def test_objects_apart_in_a_large_photo_are_each_looked_at(monkeypatch) -> None:
    from recognition.vision.looks import MAX_LOOKS
    from recognition.vision.segment import Segmenter

    canvas = _nine_mugs(3)
    crops: list = []
    look = Segmenter._look

    def counted(self, image, crop_w, ws, work_shape):
        crops.append(crop_w)
        return look(self, image, crop_w, ws, work_shape)

    monkeypatch.setattr(Segmenter, "_look", counted)
    seg = Segmenter(threads=1, looks=0.2)
    assert seg._zoom_box(seg.heads(canvas), canvas.shape[:2]) is None
    found = seg.proposals(canvas)
    # The most confident groups are looked at, no more than MAX_LOOKS, each crop holding
    # at least the network's input in photo pixels, and no two alike.
    ws = found.work.shape[1] / canvas.shape[1]
    assert len(crops) == MAX_LOOKS
    assert all(side >= seg.net.cfg.input_size * ws - 1e-6 for _, _, side in crops)
    assert len({(round(x0), round(y0)) for x0, y0, _ in crops}) == MAX_LOOKS
