"""What hides a straight body's outline is not taken for it (``ModelingOptions(occlusion=)``):
a mug's handle seen against its body does not cut the body's sections short
(:func:`recognition.modeling.sweep.visible_runs`), and a cup's top face seen from above
does not widen the sections just below its rim."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autosweep_cad.graph import load_graph
from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import read_masks
from recognition.metrics import mask_iou
from recognition.modeling import model_from_masks
from recognition.modeling.options import ModelingOptions
from recognition.modeling.sweep import mask_runs, visible_runs
from recognition.synth.engine import SynthConfig, write_scene


def _runs(mask, occluders, y=20.0, x=30.0):
    """The horizontal line through (x, y): (neg, pos, hidden_neg, hidden_pos), each end
    within the half-pixel step of the samples."""
    neg, pos, hn, hp = visible_runs(mask, occluders, np.array([[x, y]]), np.array([[1.0, 0.0]]))
    return float(neg[0]), float(pos[0]), bool(hn[0]), bool(hp[0])


def _body():
    """A 40 px wide bar (x 10..49) on a 40 x 80 canvas."""
    mask = np.zeros((40, 80), dtype=bool)
    mask[:, 10:50] = True
    return mask


def test_a_part_in_front_is_measured_across():
    body, front = _body(), np.zeros((40, 80), dtype=bool)
    front[:, 36:42] = True  # a handle seen against the body
    body &= ~front
    assert mask_runs(body, np.array([[30.0, 20.0]]), np.array([[1.0, 0.0]]))[1][0] == pytest.approx(6.0, abs=0.5)
    neg, pos, hn, hp = _runs(body, front)
    assert (neg, pos) == pytest.approx((-20.0, 20.0), abs=0.5)
    assert not hn and not hp
    # From a line whose origin is on the handle, the body lies on both sides: measured.
    assert _runs(body, front, x=38.0)[:2] == pytest.approx((-28.0, 12.0), abs=0.5)


def test_an_end_against_a_part_or_the_border_is_hidden():
    body, beside = _body(), np.zeros((40, 80), dtype=bool)
    beside[:, 50:60] = True  # a part across the body's right outline (or touching it)
    neg, pos, hn, hp = _runs(body, beside)
    assert (neg, pos) == pytest.approx((-20.0, 20.0), abs=0.5)
    assert not hn and hp
    cut = np.zeros((40, 80), dtype=bool)
    cut[:, :30] = True  # a body cut by the photo's left border
    neg, pos, hn, hp = _runs(cut, np.zeros_like(cut), x=15.0)
    assert (neg, pos) == pytest.approx((-15.0, 15.0), abs=0.5)
    assert hn and not hp


def test_a_line_with_the_mask_on_one_side_only_is_not_measured():
    body, other = _body(), np.zeros((40, 80), dtype=bool)
    other[:, 50:70] = True
    assert np.isnan(_runs(body, other, x=62.0)[0])
    assert np.isnan(_runs(body, np.zeros_like(body), x=70.0)[0])


def _scores(tmp_path: Path, family: str, seed: int) -> dict[bool, tuple[float, float]]:
    """A clutter-free generated scene modeled from its true masks (focal given), without
    and with the rule: occlusion -> (silhouette IoU, 3D error)."""
    write_scene(SynthConfig(count=1, seed=seed, size=256, families=(family,), clutter=False), 0, tmp_path)
    d = tmp_path / "scene_000000"
    truth, masks = load_graph(d / "parts.json"), read_masks(d / "masks")
    gt = np.load(d / "gt.npz")
    scores = {}
    for occlusion in (False, True):
        rng = np.random.default_rng(0)
        pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, rng)
        graph = model_from_masks(masks, focal_px=truth.camera.fx, options=ModelingOptions(occlusion=occlusion)).graph
        scores[occlusion] = (mask_iou(model_silhouette(graph), masks.union()), chamfer_error(graph, pts, rng))
    return scores


@pytest.mark.parametrize("seed", [10, 16])
def test_a_mug_seen_behind_its_handle_keeps_its_width(tmp_path, seed):
    """Generated mugs whose handle is seen in front of the body's lower half: without the
    rule the body narrows behind it and its silhouette and 3D error suffer."""
    (iou_off, err_off), (iou_on, err_on) = _scores(tmp_path, "mug", seed).values()
    assert iou_on > iou_off + 0.04
    assert iou_on > 0.9
    assert err_on < 0.7 * err_off
    assert err_on < 0.02


@pytest.mark.parametrize("seed", [4, 11])
def test_a_cup_seen_from_above_narrows_behind_its_rim(tmp_path, seed):
    """Generated cups narrowing downwards, seen from above: the top face hides the
    sections just below the rim, whose runs are the face's chord; measured, they made
    the cup wider there."""
    (iou_off, err_off), (iou_on, err_on) = _scores(tmp_path, "cup", seed).values()
    assert iou_on > iou_off + 0.01
    assert err_on < 0.85 * err_off


def _depth_and_taper(part) -> tuple[float, float]:
    """A straight round part's length over its wider end's radius, and its narrower end's
    radius over its wider one's."""
    pts = np.asarray(part.trajectory.points)
    ends = part.profile.radius * np.array([part.scales[0], part.scales[-1]])
    return float(np.linalg.norm(pts[-1] - pts[0]) / ends.max()), float(ends.min() / ends.max())


@pytest.mark.parametrize("index", [10, 37])
def test_a_cup_whose_rim_hides_all_but_a_crescent_tapers_into_it(tmp_path, index):
    """Generated cups (seed 7012) seen so steeply from above that every section below the
    rim is behind the top face: none could be measured, so all kept the rim's size, and
    the cup came out a short cylinder (depth 0.36 and 0.21 rim radii, against 0.93 and
    0.66). Each such section takes the largest size that stays inside the mask, and the
    length search is told of the rim: the cup narrows and reaches 0.89 and 0.56 (0.65
    and 0.44 with the sections alone)."""
    write_scene(SynthConfig(count=40, seed=7012, size=256, families=("cup",)), index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    graph = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx).graph
    depth, taper = _depth_and_taper(graph.parts[0])
    true_depth, true_taper = _depth_and_taper(truth.parts[0])
    assert taper < 0.9 and abs(taper - true_taper) < 0.15
    assert depth > 0.8 * true_depth
