"""The networks at inference: their building blocks, safe weights, and the shipped GeoNet
on generated scenes (a photo, a line drawing, an empty table).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from autosweep_cad.errors import NothingFoundError, WeightsError
from recognition.masks import load_photo
from recognition.metrics import mask_iou
from recognition.vision.geonet import FORMAT as GEONET_FORMAT
from recognition.vision.instances import group_layer
from recognition.vision.refine import DeformConv2d, RefineConfig, RefineNet
from recognition.vision.weights import (
    WEIGHTS_DIR,
    load_checkpoint,
    save_checkpoint,
    sha256,
    shipped,
)
from tests.helpers import styled_scene

SHIPPED = ("geonet.pt", "refine.pt", "trajectory.pt")


def test_deformable_conv_with_zero_offsets_is_a_plain_conv():
    torch.manual_seed(0)
    d = DeformConv2d(4, 5)
    x = torch.rand(2, 4, 9, 11)
    plain = torch.nn.functional.conv2d(x, d.weight.weight.view(5, 4, 3, 3), padding=1)
    assert torch.allclose(d(x), plain, atol=1e-5)


def test_deformable_conv_follows_its_offsets():
    # An offset of exactly one pixel to the right for every tap samples the shifted image.
    d = DeformConv2d(1, 1)
    with torch.no_grad():
        d.weight.weight.zero_()
        d.weight.weight[0, 4] = 1.0  # the centre tap only
        d.offset.bias.view(9, 2)[:, 0] = 1.0
    x = torch.arange(30.0).view(1, 1, 5, 6)
    y = d(x)
    assert torch.allclose(y[0, 0, :, :5], x[0, 0, :, 1:])


def test_untrained_refinement_returns_its_input():
    net = RefineNet(RefineConfig()).eval()
    prob = torch.rand(1, 1, 64, 64) * 0.98 + 0.01
    x = torch.cat([prob, torch.rand(1, 2, 64, 64)], 1)
    assert torch.allclose(torch.sigmoid(net(x)), prob, atol=1e-5)


def test_grouping_separates_touching_instances_by_their_centres():
    # Two touching bodies of one class; offsets point to each one's centre.
    h, w = 32, 64
    logits = torch.full((3, h, w), -5.0)
    logits[1, 8:24, 4:60] = 5.0
    logits[0, :, :] = torch.where(logits[1] > 0, -5.0, 5.0)
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    cx = torch.where(xs < 32, 17.5, 45.5)
    offset = torch.stack([(cx - xs) / 32, (15.5 - ys) / 32])
    heat = torch.full((h, w), -8.0)
    heat[15, 17] = heat[15, 45] = 4.0
    props = group_layer(logits, heat, offset, layer=0)
    assert len(props) == 2
    left = min(props, key=lambda p: np.nonzero(p.mask)[1].mean())
    assert left.mask[8:24, 4:32].all() and not left.mask[:, 32:].any()
    assert all(p.cls == 1 and 0 < p.score <= 1 for p in props)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_weights_match_their_checksums_and_provenance(name):
    path = shipped(name)
    assert path.stat().st_size <= 20 * 2**20
    sums = (WEIGHTS_DIR / "SHA256SUMS").read_text()
    assert f"{sha256(path)}  {name}" in sums
    data = torch.load(path, weights_only=True)
    assert data["provenance"]["command"].startswith("autosweep train")
    assert data["provenance"]["steps"] > 0 and data["provenance"]["metrics"]


def test_missing_corrupt_and_foreign_weights_fail_clearly(tmp_path):
    with pytest.raises(WeightsError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt", GEONET_FORMAT)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x80\x04 not a checkpoint")
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_checkpoint(bad, GEONET_FORMAT)
    other = tmp_path / "other.pt"
    save_checkpoint(other, "autosweep.trajectory/1", {}, {}, {})
    with pytest.raises(WeightsError, match="expected weights of format"):
        load_checkpoint(other, GEONET_FORMAT)


def test_weights_that_would_run_code_are_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "evil.pt"
    torch.save({"format": GEONET_FORMAT, "config": {}, "state_dict": {}, "provenance": {"x": Evil()}}, path)
    with pytest.raises(WeightsError, match="not a readable weights file"):
        load_checkpoint(path, GEONET_FORMAT)


def _first_scenes(tmp: Path) -> list[tuple[str, str, Path]]:
    """The first photo and the first line drawing of every family at seed 4242: a fixed set
    that nobody picked by looking at the network's answers."""
    from recognition.synth.families import FAMILIES

    found = []
    for family in FAMILIES:
        for style in ("photo", "sketch"):
            (tmp / f"{family}_{style}").mkdir()
            found.append((family, style, styled_scene(tmp / f"{family}_{style}", style=style, family=family)))
    return found


@pytest.fixture(scope="module")
def generated_scores(tmp_path_factory) -> list[dict]:
    """The shipped network on the fixed set: per scene, the object's foreground IoU and the
    mean over true instances of the best same-class predicted IoU."""
    from autosweep_cad.pipeline.run import segmenter
    from recognition.synth.engine import scene_masks

    segment = segmenter(True)
    rows = []
    for family, style, scene in _first_scenes(tmp_path_factory.mktemp("scenes")):
        seg = segment(load_photo(scene / "image.jpg"))
        truth = scene_masks(scene)
        true_fg = np.any([m for c, m in truth if c.is_body], 0)
        pred_fg = np.any([i.mask for i in seg.masks.bodies], 0)
        best = [max((mask_iou(p.mask, m) for p in seg.masks.instances if p.cls is c), default=0.0) for c, m in truth]
        assert set(seg.scores) == {i.name for i in seg.masks.instances}
        rows.append(
            {
                "family": family,
                "style": style,
                "foreground": mask_iou(pred_fg, true_fg),
                "instances": float(np.mean(best)),
            }
        )
    return rows


#: The issue's bar: IoU >= 0.8 against the ground truth of generated scenes. It is held by
#: the mean over the fixed set, for photos and for line drawings each (the shipped network
#: gives about 0.81 and 0.94; a bottle's cast shadow or a bent bar's dark side still pull
#: single photo scenes to 0.3-0.5, see README "Recognition benchmark").
MIN_FOREGROUND_IOU = 0.8


#: Instances are harder: each true mask against its best same-class prediction (the
#: shipped network: about 0.71 over the set; the benchmark's AP@0.7 is 0.47).
MIN_INSTANCE_IOU = 0.6


@pytest.mark.parametrize("style", ["photo", "sketch"])
def test_segments_generated_scenes_against_their_truth(generated_scores, style):
    rows = [r for r in generated_scores if r["style"] == style]
    assert len(rows) == len(generated_scores) // 2
    assert np.mean([r["foreground"] for r in rows]) >= MIN_FOREGROUND_IOU
    assert np.mean([r["instances"] for r in rows]) >= MIN_INSTANCE_IOU


def test_segments_every_family_somewhere(generated_scores):
    # No family is lost outright: in each, the photo or the drawing has most of the object.
    for family in {r["family"] for r in generated_scores}:
        assert max(r["foreground"] for r in generated_scores if r["family"] == family) >= 0.75, family


def test_segmenter_raises_nothing_found_directly():
    from autosweep_cad.pipeline.run import segmenter

    with pytest.raises(NothingFoundError, match="no part found"):
        segmenter(True)(np.full((128, 128, 3), 200, np.uint8))
