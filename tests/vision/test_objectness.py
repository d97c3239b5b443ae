"""The objectness stage: its evidence, its shipped model, and the segmenter's use of it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autosweep_cad.errors import NothingFoundError
from recognition.masks import MaskClass
from recognition.vision.objectness import FEATURES, Objectness, proposal_features, shipped_objectness
from recognition.vision.refine import image_maps
from tests.helpers import bench_module


def _scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A red disc on a grey table, and a mask of the table's left half (background)."""
    rgb = np.full((128, 128, 3), 120, np.uint8)
    yy, xx = np.mgrid[:128, :128]
    disc = (yy - 70) ** 2 + (xx - 80) ** 2 < 20**2
    rgb[disc] = (200, 30, 30)
    table = (xx < 40).astype(np.float32)
    return rgb, disc.astype(np.float32), table


def test_a_contrasting_part_and_a_backdrop_strip_give_opposite_evidence():
    rgb, disc, table = _scene()
    probs = [(MaskClass.CYLINDER_BODY, 0.6, disc), (MaskClass.CUBOID_BODY, 0.6, table)]
    part, strip = proposal_features(probs, rgb, image_maps(rgb))
    assert set(part) == set(FEATURES) == set(strip)
    # The disc stands out from its ring and ends on image edges, inside the frame.
    assert part["contrast"] > 3 and strip["contrast"] < 0.5
    assert part["outline"] > strip["outline"]
    assert part["border"] == 0.0 and strip["border"] > 0.4
    assert part["solidity"] > 0.95
    assert (part["cuboid"], strip["cuboid"], part["profile"]) == (0.0, 1.0, 0.0)


def test_a_profile_on_its_body_is_its_partner():
    rgb, disc, _ = _scene()
    yy, xx = np.mgrid[:128, :128]
    cap = (((yy - 62) / 5.0) ** 2 + ((xx - 80) / 14.0) ** 2 < 1).astype(np.float32)
    probs = [(MaskClass.CYLINDER_BODY, 0.6, disc), (MaskClass.CYLINDER_PROFILE, 0.6, cap)]
    body, profile = proposal_features(probs, rgb, image_maps(rgb))
    assert profile["partner"] == pytest.approx(1.0)
    assert body["partner"] == pytest.approx(1.0)
    assert profile["profile"] == 1.0


def test_a_handle_is_held_by_the_body_it_joins():
    rgb, disc, table = _scene()
    yy, xx = np.mgrid[:128, :128]
    handle = ((np.abs(yy - 70) < 8) & (xx >= 100) & (xx < 110)).astype(np.float32)
    probs = [(MaskClass.CYLINDER_BODY, 0.6, disc), (MaskClass.CYLINDER_BODY, 0.2, handle)]
    body, held = proposal_features(probs, rgb, image_maps(rgb))
    assert held["beside"] > 0.1 and held["partner"] == 0.0
    (alone,) = proposal_features([(MaskClass.CYLINDER_BODY, 0.2, handle)], rgb, image_maps(rgb))
    assert alone["beside"] == 0.0


def test_an_empty_mask_has_no_evidence():
    rgb, disc, _ = _scene()
    (f,) = proposal_features([(MaskClass.CYLINDER_BODY, 0.5, np.zeros_like(disc))], rgb, image_maps(rgb))
    assert f is None


def test_the_shipped_model_is_calibrated_and_recorded():
    model = shipped_objectness()
    assert set(model.weights) == {"bias", *FEATURES}
    assert 0.0 <= model.threshold < 1.0
    from importlib import resources

    data = json.loads(resources.files("recognition.vision").joinpath("objectness.json").read_text())
    prov = data["provenance"]
    assert prov["command"].startswith("python bench/calibrate_objectness.py")
    assert prov["held_out"] and all("auc_objectness" in r for r in prov["held_out"].values())
    # The evidence points the way it was meant to: a sharper, contrasting outline is more
    # likely a part, on the same network score.
    rgb, disc, table = _scene()
    part, strip = proposal_features(
        [(MaskClass.CYLINDER_BODY, 0.3, disc), (MaskClass.CYLINDER_BODY, 0.3, table)], rgb, image_maps(rgb)
    )
    assert model(part) > model(strip)


def test_the_segmenter_drops_what_its_objectness_model_refuses(tmp_path):
    from recognition.masks import load_photo
    from recognition.vision.segment import Segmenter
    from tests.helpers import styled_scene

    image = load_photo(styled_scene(tmp_path, style="photo", family="vase") / "image.jpg")
    keep_all = Segmenter(objectness=Objectness({"bias": 30.0, **dict.fromkeys(FEATURES, 0.0)}, 0.5))(image)
    off = Segmenter(objectness=False)(image)
    assert [i.name for i in keep_all.masks.instances] == [i.name for i in off.masks.instances]
    for a, b in zip(keep_all.masks.instances, off.masks.instances, strict=True):
        assert np.array_equal(a.mask, b.mask)
    refuse_all = Segmenter(objectness=Objectness({"bias": -30.0, **dict.fromkeys(FEATURES, 0.0)}, 0.5))
    with pytest.raises(NothingFoundError):
        refuse_all(image)
    # Without the refinement the model is left out, as it was calibrated on refined masks.
    assert Segmenter(refine=False).objectness is None
    assert Segmenter().objectness == shipped_objectness()


def test_run_no_objectness_keeps_what_the_test_would_drop(tmp_path, monkeypatch, capsys):
    import torch  # noqa: F401  (imported: the run recognizes in this process, where the patch holds)

    from autosweep_cad.cli import main
    from autosweep_cad.errors import ExitCode
    from autosweep_cad.pipeline import run
    from tests.helpers import ROOT

    refuse_all = Objectness({"bias": -30.0, **dict.fromkeys(FEATURES, 0.0)}, 0.5)
    monkeypatch.setattr("recognition.vision.segment.shipped_objectness", lambda: refuse_all)
    run._segmenter.cache_clear()
    try:
        mug = ROOT / "samples" / "mug.jpg"
        assert main(["run", str(mug), "-o", str(tmp_path / "tested"), "-q"]) == ExitCode.NOTHING_FOUND
        assert "no part found" in capsys.readouterr().err
        assert not (tmp_path / "tested").exists()
        assert main(["run", str(mug), "-o", str(tmp_path / "kept"), "-q", "--no-objectness"]) == ExitCode.OK
        assert (tmp_path / "kept" / "model.step").is_file()
    finally:
        run._segmenter.cache_clear()


def _row(iou: float, ap70: float, false_parts: float) -> dict:
    return {"iou_mean": iou, "ap70_mean": ap70, "false_parts_per_photo": false_parts}


def test_the_threshold_is_never_one_with_more_false_parts_than_the_model_before():
    cal = bench_module("calibrate_objectness")  # the rule that chooses the threshold
    ts = cal.THRESHOLDS
    # Mean IoU peaks at 0.5, false parts fall as the threshold rises; the model shipped
    # before gave 0.31 false parts per photo on the same proposals.
    photographic = {t: _row(0.6 + 0.01 * min(t, 0.5), 0.3, 1.0 - t) for t in ts} | {cal.SHIPPED: _row(0.6, 0.3, 0.31)}
    default = {t: _row(0.8, 0.5, 0.2) for t in ts} | {cal.SHIPPED: _row(0.8, 0.5, 0.2)}
    grids = {"held_out_photographic": photographic, "held_out_default": default}
    assert cal._choose(grids) == 0.7  # 0.5 and 0.6 leave more false parts than before
    photographic[0.7] = _row(0.6, 0.3, 0.32)
    assert cal._choose(grids) is None  # none is a fair replacement: the model is kept
    # A default-style set whose AP@0.7 falls below the model's before rules a threshold out.
    photographic[0.7] = _row(0.6, 0.3, 0.29)
    default[0.7] = _row(0.8, 0.49, 0.2)
    assert cal._choose(grids) is None
