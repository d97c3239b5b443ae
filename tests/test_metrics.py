"""Mask metrics: IoU and AP of predicted against true instances."""

from __future__ import annotations

import numpy as np
import pytest

from recognition.masks import MaskClass
from recognition.metrics import MaskScores


def test_mask_scores_perfect_and_empty_predictions():
    a = np.zeros((20, 20), bool)
    a[2:8, 2:8] = True
    b = np.zeros((20, 20), bool)
    b[10:18, 10:18] = True
    true = [(MaskClass.CYLINDER_BODY, a), (MaskClass.CYLINDER_PROFILE, b)]
    s = MaskScores()
    s.add(true, [(c, m, 0.9) for c, m in true])
    assert s.iou()["mean"] == 1.0 and s.ap(0.9)["mean"] == pytest.approx(1.0)
    s = MaskScores()
    s.add(true, [])
    assert s.iou()["mean"] == 0.0 and s.ap(0.5)["mean"] == 0.0
    # A false positive ranked above the true positive halves the precision at that recall.
    s = MaskScores()
    s.add([(MaskClass.CYLINDER_BODY, a)], [(MaskClass.CYLINDER_BODY, b, 0.9), (MaskClass.CYLINDER_BODY, a, 0.5)])
    assert s.ap(0.5)["mean"] == pytest.approx(0.5, abs=0.01)


def test_false_parts_count_instances_off_every_object_per_photo():
    obj = np.zeros((20, 20), bool)
    obj[5:15, 5:15] = True
    on = obj.copy()
    half_off = np.zeros_like(obj)
    half_off[5:15, 12:20] = True  # 30 of 80 pixels on the object: under half
    off = np.zeros_like(obj)
    off[0:3, 0:3] = True
    s = MaskScores()
    s.add(
        [(MaskClass.CYLINDER_BODY, obj)], [(MaskClass.CYLINDER_BODY, on, 0.9), (MaskClass.CUBOID_BODY, half_off, 0.5)]
    )
    s.add([], [(MaskClass.CUBOID_BODY, off, 0.4)])  # an empty photo with a part on its backdrop
    s.add([], [])  # an empty photo, nothing found: counts as a photo
    assert s.false_parts == 2 and s.photos == 3
    assert s.summary()["false_parts_per_photo"] == pytest.approx(2 / 3)
