"""Stage 1 at two scales (``recognition.vision.scales``): which pass gives each object."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from recognition.masks import MaskClass, load_photo
from recognition.vision.scales import FINE_BELOW, across_scales

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "mug.jpg"
BODY, PROFILE = MaskClass.CYLINDER_BODY, MaskClass.CYLINDER_PROFILE


def _square(x0: int, y0: int, side: int, size: int = 200) -> np.ndarray:
    p = np.zeros((size, size), np.float32)
    p[y0 : y0 + side, x0 : x0 + side] = 0.9
    return p


def test_without_fine_instances_the_coarse_ones_are_unchanged() -> None:
    coarse = [(BODY, 0.8, _square(10, 10, 100)), (PROFILE, 0.6, _square(20, 20, 30))]
    assert across_scales(coarse, []) == coarse


def test_a_small_object_seen_finely_replaces_its_coarse_instance() -> None:
    small_coarse = (BODY, 0.9, _square(150, 150, 20))
    small_fine = (BODY, 0.6, _square(151, 149, 21))
    large = (BODY, 0.7, _square(0, 0, 100))
    out = across_scales([large, small_coarse], [small_fine])
    # The fine one wins although it scores less: each scale is trusted for its sizes.
    assert [c[1] for c in out] == [0.7, 0.6]


def test_the_fine_pass_adds_what_the_coarse_one_missed_and_only_small_things() -> None:
    coarse = [(BODY, 0.7, _square(0, 0, 100))]
    missed = (BODY, 0.6, _square(150, 150, 20))
    side = int(np.ceil(np.sqrt(FINE_BELOW) * 200)) + 2  # just over the share
    too_large = (BODY, 0.9, _square(110, 0, side))
    assert [c[1] for c in across_scales(coarse, [missed, too_large])] == [0.7, 0.6]


def test_a_piece_of_a_large_object_is_not_an_object_of_its_own() -> None:
    label = (BODY, 0.8, _square(30, 30, 20))  # a label on the large body, seen finely
    rim = (PROFILE, 0.8, _square(10, 10, 20))  # the other layer: its profile
    out = across_scales([(BODY, 0.7, _square(0, 0, 100))], [label, rim])
    assert [(c[0], c[1]) for c in out] == [(BODY, 0.7), (PROFILE, 0.8)]


def test_two_fine_instances_of_one_object_give_one() -> None:
    a, b = (BODY, 0.6, _square(150, 150, 20)), (BODY, 0.55, _square(152, 152, 20))
    assert [c[1] for c in across_scales([], [b, a])] == [0.6]


def test_small_objects_far_apart_are_found_by_the_fine_pass() -> None:
    import cv2

    from autosweep_cad.errors import NothingFoundError
    from recognition.vision.segment import Segmenter

    photo = load_photo(SAMPLE)
    h, w = photo.shape[:2]
    fine, coarse = Segmenter(threads=1), Segmenter(threads=1, fine_side=None)
    mug = max(fine(photo).masks.bodies, key=lambda i: i.mask.sum()).mask
    # Nine mugs, the sample photo shrunk to a third and tiled: their joint box is the
    # frame (no second look), and stage 1 at 256 px sees each mug about 40 px across.
    sh, sw = h // 3, w // 3
    tile = cv2.resize(photo, (sw, sh), interpolation=cv2.INTER_AREA)
    truth = cv2.resize(mug.astype(np.uint8), (sw, sh), interpolation=cv2.INTER_NEAREST).astype(bool)
    canvas = np.tile(tile, (3, 3, 1))

    def found(seg: Segmenter) -> int:
        try:
            bodies = seg(canvas).masks.bodies
        except NothingFoundError:
            return 0
        hits = 0
        for i in range(3):
            for j in range(3):
                cells = [b.mask[i * sh : (i + 1) * sh, j * sw : (j + 1) * sw] for b in bodies]
                hits += max(((c & truth).sum() / (c | truth).sum() for c in cells), default=0) > 0.6
        return hits

    assert found(fine) >= 7
    assert found(coarse) <= 2


def test_the_calibration_takes_the_best_setting_that_costs_the_default_set_nothing() -> None:
    from tests.helpers import bench_module

    choose = bench_module("calibrate_fine").choose

    def sets(iou_p, iou_d, ap_d, false_p=0.3, false_d=0.1):
        return {
            "held_out_photographic": {"iou_mean": iou_p, "ap70_mean": 0.4, "false_parts_per_photo": false_p},
            "held_out_default": {"iou_mean": iou_d, "ap70_mean": ap_d, "false_parts_per_photo": false_d},
        }

    grid = {
        None: sets(0.60, 0.80, 0.50),
        (0.3, 0.05): sets(0.70, 0.80, 0.50, false_p=0.4),  # best IoU, more false parts
        (0.4, 0.05): sets(0.68, 0.80, 0.49),  # default AP@0.7 lower
        (0.5, 0.05): sets(0.62, 0.80, 0.50),
        (0.6, 0.05): sets(0.61, 0.80, 0.51),
    }
    assert choose(grid) == (0.5, 0.05)
    assert choose({None: grid[None], (0.3, 0.05): grid[(0.3, 0.05)]}) is None


def test_the_calibrations_print_their_grid_with_the_chosen_row_marked(capsys) -> None:
    from tests.helpers import bench_module

    print_grid = bench_module("calibrate_fine").print_grid
    cells = {"iou_mean": 0.6, "ap70_mean": 0.3, "false_parts_per_photo": 0.44}
    grid = {
        None: {"held_out_photographic": cells, "held_out_default": cells},
        0.2: {"held_out_photographic": cells, "held_out_default": {**cells, "iou_mean": 0.87}},
    }
    print_grid("LOOKS", grid, 0.2, lambda v: "none" if v is None else f"{v}")
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| LOOKS | photographic IoU") and lines[1] == "|" + "---:|" * 7
    assert lines[2] == "| none | 0.600 | 0.300 | 0.44 | 0.600 | 0.300 | 0.44 |"
    assert lines[3] == "| 0.2 (chosen) | 0.600 | 0.300 | 0.44 | 0.870 | 0.300 | 0.44 |"
