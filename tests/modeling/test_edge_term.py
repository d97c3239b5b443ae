"""The sweep's image-edge term (paper §5.4): each frame's size fitted to the photo's edges
near the mask's boundary as well as to the mask (``fit_parts(edges=...)``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import load_graph
from autosweep_cad.graph.camera import world_to_camera
from recognition.masks import Instance, MaskSet, load_photo, read_masks
from recognition.modeling import model_from_masks
from recognition.modeling.sweep import EDGE_BAND_PX, EDGE_WEIGHT, edge_runs
from recognition.synth.engine import SynthConfig, write_scene


def _scene(tmp_path: Path, family: str, seed: int) -> Path:
    write_scene(SynthConfig(count=1, seed=seed, size=256, families=(family,), clutter=False), 0, tmp_path)
    return tmp_path / "scene_000000"


def _dilated(masks: MaskSet, px: int) -> MaskSet:
    """Every instance grown by ``px`` pixels (a 3x3 cross, ``px`` times): a predicted
    mask that bleeds over the background."""
    import cv2

    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    grown = tuple(
        Instance(i.cls, i.number, cv2.dilate(i.mask.astype(np.uint8), cross, iterations=px) > 0, i.source)
        for i in masks.instances
    )
    return MaskSet(masks.width, masks.height, grown, masks.warnings)


def _radius_seen(graph, t: float) -> float:
    """The first part's radius over its distance from the camera, at ``t`` of the way
    down its straight axis from its top end (a single view fixes no more than that)."""
    part = graph.parts[0]
    pts = np.array(part.trajectory.points, dtype=float)
    scales = np.array(part.scales, dtype=float)
    if pts[0][2] < pts[-1][2]:
        pts, scales = pts[::-1], scales[::-1]
    at = pts[0] + t * (pts[-1] - pts[0])
    scale = float(np.interp(t, np.linspace(0.0, 1.0, len(scales)), scales))
    return (
        part.profile.radius * scale / float(np.linalg.norm(world_to_camera(at[None], graph.camera.world_from_camera)))
    )


def _edges(photo: np.ndarray) -> np.ndarray:
    from autosweep_cad.pipeline.run import photo_edges

    return photo_edges(photo)


@pytest.mark.parametrize("seed", [5, 6])
def test_the_edges_bring_a_dilated_masks_radius_back_to_the_truth(tmp_path, seed):
    # A mask grown by 3 px makes a can's radius 7-9% too large down its body; the
    # photo's edges lie 2-3 px inside the mask's boundary, within the band. (On a squat
    # can seen from above, seeds 3 and 4, most frames lie in the end cap's zone, whose
    # sizes follow the side frames' trend and the mask, and the term moves them under 1%.)
    d = _scene(tmp_path, "can", seed)
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = _dilated(read_masks(d / "masks"), 3)
    edges = _edges(load_photo(d / "image.jpg"))
    plain = model_from_masks(masks, focal_px=truth.camera.fx).graph
    fitted = model_from_masks(masks, focal_px=truth.camera.fx, edges=edges).graph
    for t in (0.25, 0.5, 0.75):  # down the body (the profile is the profile fit's)
        true = _radius_seen(truth, t)
        off_plain = abs(_radius_seen(plain, t) / true - 1)
        off_edges = abs(_radius_seen(fitted, t) / true - 1)
        assert off_plain > 0.05, "the dilation should have made the radius too large"
        # Measured: 1.8-2.4% against 6.6-8.7% with the mask alone.
        assert off_edges < 0.4 * off_plain, f"t={t}: {off_edges:.3f} vs {off_plain:.3f} with the mask alone"


@pytest.mark.parametrize("seed", [5, 6])
def test_with_exact_masks_the_edges_change_little(tmp_path, seed):
    from autosweep_cad.pipeline.preview import model_silhouette
    from recognition.metrics import mask_iou

    d = _scene(tmp_path, "can", seed)
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = read_masks(d / "masks")
    edges = _edges(load_photo(d / "image.jpg"))
    plain = model_from_masks(masks, focal_px=truth.camera.fx).graph
    fitted = model_from_masks(masks, focal_px=truth.camera.fx, edges=edges).graph
    for t in (0.25, 0.5, 0.75):
        assert _radius_seen(fitted, t) == pytest.approx(_radius_seen(plain, t), rel=0.005)
    union = masks.union()
    assert mask_iou(model_silhouette(fitted), union) >= mask_iou(model_silhouette(plain), union) - 0.002


def test_the_photo_edges_are_the_refinement_networks_contour_map_with_its_direction(tmp_path):
    from autosweep_cad.pipeline.run import photo_edges
    from recognition.vision.refine import image_maps

    photo = load_photo(_scene(tmp_path, "can", 5) / "image.jpg")
    grad = photo_edges(photo)
    assert grad.shape == (*photo.shape[:2], 2)
    contour = image_maps(photo)["contour"]
    np.testing.assert_allclose(np.clip(np.hypot(grad[..., 0], grad[..., 1]), 0, 1), contour, atol=1e-5)


def test_an_edge_map_without_edges_leaves_the_masks_fit(tmp_path):
    d = _scene(tmp_path, "can", 4)
    masks = read_masks(d / "masks")
    plain = model_from_masks(masks, focal_px=300.0).graph
    blank = model_from_masks(masks, focal_px=300.0, edges=np.zeros((masks.height, masks.width))).graph
    assert blank.parts[0].scales == plain.parts[0].scales
    assert blank.parts[0].profile == plain.parts[0].profile


def _ridges(*xs: float, shape=(40, 80)) -> np.ndarray:
    """An edge map of vertical ridges of response 1 (Gaussian across, sigma 1 px) at the
    image x coordinates ``xs`` (pixel centres at +0.5, as the sweep samples)."""
    x = np.arange(shape[1]) + 0.5
    row = np.max([np.exp(-0.5 * (x - at) ** 2) for at in xs], axis=0)
    return np.tile(row, (shape[0], 1))


LINE = (np.array([[30.0, 20.0]]), np.array([[1.0, 0.0]]))  # through (30, 20) along +x


def test_a_runs_end_moves_towards_the_edge_by_its_weight():
    # A run from x=10 to x=53; the photo's edge is at x=50, 3 px inside its far end.
    neg, pos = edge_runs(_ridges(50.0), *LINE, np.array([-20.0]), np.array([23.0]))
    # (x - 23)² + w (x - 20)² is least at 23 - 3 w / (1 + w); the near end sees no edge.
    assert pos[0] == pytest.approx(23.0 - 3.0 * EDGE_WEIGHT / (1 + EDGE_WEIGHT), abs=0.05)
    assert neg[0] == -20.0
    # The same 3 px outside (a mask that stops short), at x=56.
    assert edge_runs(_ridges(56.0), *LINE, np.array([-20.0]), np.array([23.0]))[1][0] == pytest.approx(
        23.0 + 3.0 * EDGE_WEIGHT / (1 + EDGE_WEIGHT), abs=0.05
    )


@pytest.mark.parametrize(
    ("why", "ridges", "ends"),
    [
        ("beyond the band", (53.0 - EDGE_BAND_PX - 1.5,), (-20.0, 23.0)),
        # A narrow run (x=25 to 35, half-width 5 px): inwards the band reaches 30% of it,
        # 1.5 px, and a texture edge 2.5 px inside is no edge of the side's.
        ("inside a narrow run", (32.5,), (-5.0, 5.0)),
        # Within a pixel of the mask's end: an exact mask, and the map's own offset.
        ("under a pixel", (52.4,), (-20.0, 23.0)),
        # Alike on both sides of the end: a drawn outline's two flanks.
        ("on both sides", (51.5, 54.5), (-20.0, 23.0)),
    ],
)
def test_an_end_stays_where_the_edge_is_not_its_own(why, ridges, ends):
    neg, pos = edge_runs(_ridges(*ridges), *LINE, np.array([ends[0]]), np.array([ends[1]]))
    assert (neg[0], pos[0]) == ends, why


def test_of_a_gradient_only_the_component_across_the_outline_counts():
    # The same ridge at x=50 as a gradient map: pointing along the line (an outline the
    # line crosses), it moves the end; pointing across it (a print's stripe that runs
    # along the line), it is no edge.
    ridge = _ridges(50.0)
    along, across = np.stack([ridge, 0 * ridge], axis=-1), np.stack([0 * ridge, ridge], axis=-1)
    moved = 23.0 - 3.0 * EDGE_WEIGHT / (1 + EDGE_WEIGHT)
    assert edge_runs(along, *LINE, np.array([-20.0]), np.array([23.0]))[1][0] == pytest.approx(moved, abs=0.05)
    assert edge_runs(across, *LINE, np.array([-20.0]), np.array([23.0]))[1][0] == 23.0


def test_a_moves_median_along_the_frames_keeps_what_most_of_them_see():
    # Seven frames down the image at y = 2, 7, ..., 32, each ending at x=53.
    ys = np.arange(2.0, 37.0, 5.0)
    origins, directions = np.column_stack([np.full(7, 30.0), ys]), np.tile([1.0, 0.0], (7, 1))
    neg, pos = np.full(7, -20.0), np.full(7, 23.0)
    moved = 23.0 - 3.0 * EDGE_WEIGHT / (1 + EDGE_WEIGHT)
    # An edge at x=50 through two frames (y=12, 17: a stripe the band reaches there) moves
    # none; one through all frames but y=17 (the mask's error, not seen at one) moves all.
    stripe, most = _ridges(50.0), _ridges(50.0)
    stripe[:10] = stripe[20:] = 0.0
    most[15:20] = 0.0
    for edges, seen, want in ((stripe, 2, 23.0), (most, 6, moved)):
        alone = edge_runs(edges, origins, directions, neg, pos)[1]
        assert (alone != 23.0).sum() == seen
        np.testing.assert_allclose(edge_runs(edges, origins, directions, neg, pos, along=7)[1], want, atol=0.05)


def test_a_bad_edge_map_is_named(tmp_path):
    d = _scene(tmp_path, "can", 4)
    masks = read_masks(d / "masks")
    with pytest.raises(BadInputError, match="edges"):
        model_from_masks(masks, focal_px=300.0, edges=np.zeros(10))
    with pytest.raises(BadInputError, match="aspect"):
        model_from_masks(masks, focal_px=300.0, edges=np.zeros((masks.height, 2 * masks.width)))
