"""GrabCut inside a box (the studio's box tool when the network finds nothing there):
the object comes back whole, what is already a part stays out, and a box with no object
in it is refused in one line."""

from __future__ import annotations

import numpy as np
import pytest

from autosweep_cad.errors import BadInputError, NothingFoundError
from recognition.masks import Box, load_photo, read_masks
from recognition.metrics import mask_iou
from recognition.vision.grabcut import grabcut_in_box
from tests.helpers import ROOT


def _floor(seed: int = 3) -> np.ndarray:
    """A noisy two-tone checkered floor, 256 px, (256, 256, 3) float."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:256, :256]
    tone = np.where(((xx // 32) + (yy // 32)) % 2 == 0, 200, 120).astype(np.float64)
    return np.stack([tone, tone * 0.6, tone * 0.9], axis=-1) + rng.normal(0, 6, (256, 256, 3))


def _scene(seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A green disc and a blue bar beside it on the floor; their masks."""
    yy, xx = np.mgrid[:256, :256]
    image = _floor(seed)
    disc = (xx - 150) ** 2 + (yy - 130) ** 2 <= 40**2
    bar = (np.abs(xx - 80) <= 12) & (np.abs(yy - 130) <= 60)
    image[disc] = (40, 170, 60)
    image[bar] = (40, 60, 190)
    return np.clip(image, 0, 255).astype(np.uint8), disc, bar


def test_the_object_in_a_box_comes_back():
    image, disc, _ = _scene()
    found = grabcut_in_box(image, Box(100, 80, 200, 180))
    assert mask_iou(found, disc) >= 0.9


def test_the_floor_seen_through_a_hole_stays_out_and_the_cut_repeats():
    # A ring (a handle seen face-on) whose hole shows the floor; OpenCV's random state
    # moved on between the two cuts must not change the mask.
    import cv2

    yy, xx = np.mgrid[:256, :256]
    r2 = (xx - 150) ** 2 + (yy - 130) ** 2
    ring = (r2 <= 40**2) & (r2 >= 22**2)
    image = _floor()
    image[ring] = (40, 170, 60)
    image = np.clip(image, 0, 255).astype(np.uint8)
    first = grabcut_in_box(image, Box(100, 80, 200, 180))
    cv2.randu(np.zeros((64, 64), np.float32), 0, 1)
    assert mask_iou(first, ring) >= 0.9
    assert np.array_equal(grabcut_in_box(image, Box(100, 80, 200, 180)), first)


@pytest.mark.parametrize("seed", range(4))
def test_the_sample_mugs_handle_is_cut_without_the_floor_in_its_hole(seed):
    # The body and its profile are parts already; the box is drawn around the handle.
    # Started from the box alone, GrabCut takes the grey floor square seen through the
    # handle for the handle for most seeds (IoU 0.78); started with the surroundings'
    # colours as probable background it does not (0.98).
    truth = read_masks(ROOT / "samples" / "mug_masks")
    handle = truth.instances[0].mask  # cylinder_body_0
    found = grabcut_in_box(
        load_photo(ROOT / "samples" / "mug.jpg"),
        Box(294, 235, 371, 351),
        exclude=truth.union(truth.instances[1:]),
        seed=seed,
    )
    assert mask_iou(found, handle) >= 0.9


def test_what_is_already_a_part_is_left_out():
    # A box over the bar and the disc, with the bar already a part: the disc is found.
    image, disc, bar = _scene()
    found = grabcut_in_box(image, Box(60, 60, 200, 200), exclude=bar)
    assert not (found & bar).any()
    assert mask_iou(found, disc) >= 0.85


@pytest.mark.parametrize("box", [Box(0, 0, 60, 60), Box(196, 196, 256, 256)])
def test_a_box_on_the_floor_alone_finds_nothing(box):
    image, _, _ = _scene()
    with pytest.raises(NothingFoundError, match=rf"^box {box}: no object"):
        grabcut_in_box(image, box)


def test_a_box_outside_the_photo_is_refused():
    image, _, _ = _scene()
    with pytest.raises(BadInputError, match=r"reaches outside the 256x256 photo"):
        grabcut_in_box(image, Box(200, 200, 300, 300))
