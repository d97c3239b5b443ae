"""The focal length from a box's whole outline (recognition/modeling/focal.py box_focal)."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from autosweep_cad.graph import PartGraph
from autosweep_cad.graph.camera import Camera, Intrinsics, world_to_camera
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import Instance, MaskClass, MaskSet
from recognition.modeling.box_fit import box_residuals_across
from recognition.modeling.focal import DEFAULT_FOCAL_PER_SIDE, _trial_cameras, box_focal, estimate_focal
from recognition.modeling.labelling import label_instances
from recognition.modeling.profile_fit import fit_quad
from tests.helpers import cuboid, filled_polygon


def _box(elevation_deg: float, vfov_deg: float, side: float = 60.0, height: float = 90.0, azimuth_deg: float = 30.0):
    """A square box standing on z = 0, seen from ``elevation_deg`` above the horizontal with
    a ``vfov_deg`` camera (256 px), framed to fill about 0.7 of the view: its body and top
    face masks and the camera's focal length in pixels."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    dist = math.hypot(height / 2, side * 0.71) / math.sin(math.radians(vfov_deg) / 2 * 0.7)
    eye = (dist * math.cos(e) * math.cos(a), dist * math.cos(e) * math.sin(a), height / 2 + dist * math.sin(e))
    camera = Camera.look_at(eye, (0.0, 0.0, height / 2), width=256, height=256, vfov_deg=vfov_deg)
    part = cuboid(width=side, height=side, points=((0, 0, 0), (0, 0, height)))
    silhouette = model_silhouette(PartGraph(parts=(part,), name="box", camera=camera))
    k = Intrinsics.of(camera)
    h = side / 2
    corners = np.array([[-h, -h, height], [h, -h, height], [h, h, height], [-h, h, height]])
    top = filled_polygon(k.project(world_to_camera(corners, camera.world_from_camera)), silhouette.shape)
    body = Instance(MaskClass.CUBOID_BODY, 0, silhouette & ~top, "body")
    face = Instance(MaskClass.CUBOID_PROFILE, 0, top & silhouette, "face")
    return MaskSet(256, 256, (body, face)), k.fx


@pytest.mark.parametrize(("elevation", "vfov"), [(30.0, 30.0), (35.0, 45.0), (25.0, 65.0)])
def test_a_boxs_outline_gives_the_focal_length(elevation, vfov):
    # The typical camera's focal length (a 45-degree FoV across the long side) is 24-66%
    # off at the outer two FoVs; the box's outline puts it within 10% at all three.
    masks, truth = _box(elevation, vfov)
    labels = label_instances(masks)
    f = box_focal(masks, labels)
    assert f is not None
    assert f == pytest.approx(truth, rel=0.10)
    assert estimate_focal(masks, labels, 128, 128) == f
    # without the box's outline, the end face's vanishing points (or the default)
    assert estimate_focal(masks, labels, 128, 128, boxes=False) != f


def test_the_residuals_are_least_near_the_true_focal_length_and_give_up_beyond():
    masks, truth = _box(30.0, 50.0)
    body, face = masks.instances
    fovs, cameras = _trial_cameras(masks, 128, 128)
    quad = fit_quad(face.mask, face.source)
    start = 12  # 44 degrees
    full = box_residuals_across(quad, face.mask, body.mask | face.mask, cameras, start)
    best = cameras[int(np.argmin(full))].f
    assert best == pytest.approx(truth, rel=0.10)
    # where the fit gives up, the cameras beyond get the residual it gave up at; those it
    # fitted are fitted as without giving up (the same descents from the same fits)
    margin = 0.05 * float(np.ptp(full))
    short = box_residuals_across(quad, face.mask, body.mask | face.mask, cameras, start, margin)
    # a camera not fitted repeats its neighbour's residual (the one nearer the start)
    fitted = np.ones(len(short), bool)
    fitted[start + 1 :] = short[start + 1 :] != short[start:-1]
    fitted[:start] = short[:start] != short[1 : start + 1]
    assert not fitted.all()
    np.testing.assert_array_equal(short[fitted], full[fitted])
    assert short.min() == full.min()


def test_a_curved_box_is_not_read():
    # A bent bar's far end does not lie on a straight box's edges.
    masks, _ = _box(30.0, 45.0)
    labels = label_instances(masks)
    assert box_focal(masks, labels, {"cuboid_body_0": 0.9}) is None
    assert box_focal(masks, labels, {"cuboid_body_0": 0.05}) is not None
    # with neither the box nor another cue, the end face's vanishing points or the default
    f = estimate_focal(masks, labels, 128, 128, {"cuboid_body_0": 0.9})
    assert f == estimate_focal(masks, labels, 128, 128, boxes=False)


def test_generated_boxes_get_their_focal_length_within_ten_percent(tmp_path):
    # Generated boxes, books, fridges and tapered blocks (seed 7032, not used to set the
    # weight), their true masks. On the thirteen of these sixteen seen with their end face
    # the median error is 4.8% (the typical camera's 28%); on all forty of the seed, 5.4%
    # where the end faces' vanishing points give 6.9%.
    from autosweep_cad.graph import load_graph
    from autosweep_cad.pipeline.run import trajectory_classifier
    from recognition.masks import read_masks
    from recognition.modeling.stage import WORK_PX, _p_curved, downsample
    from recognition.synth.engine import SynthConfig, write_scene

    config = SynthConfig(count=16, seed=7032, size=256, families=("box", "book", "fridge", "tapered_block"))
    errors, typical = [], []
    for index in range(16):
        write_scene(config, index, tmp_path)
        d = tmp_path / f"scene_{index:06d}"
        masks, scale = downsample(read_masks(d / "masks"), WORK_PX)
        if not masks.profiles:
            continue
        truth = load_graph(d / "parts.json").camera.fx * scale
        labels = label_instances(masks)
        f = estimate_focal(masks, labels, masks.width / 2, masks.height / 2, _p_curved(trajectory_classifier(), masks))
        errors.append(abs(f / truth - 1))
        typical.append(abs(DEFAULT_FOCAL_PER_SIDE * max(masks.width, masks.height) / truth - 1))
    assert len(errors) >= 12
    assert statistics.median(errors) < 0.10
    assert statistics.median(errors) < statistics.median(typical) / 2


def test_the_networks_masks_keep_the_vanishing_points():
    # On the network's masks the outlines made the benchmark's 3D error worse: from them
    # the focal length is what the previous release gave (the end face's vanishing
    # points, else the default).
    from recognition.modeling import ModelingOptions
    from recognition.modeling.stage import fit_parts

    masks, truth = _box(25.0, 65.0)
    labels = label_instances(masks)
    before = estimate_focal(masks, labels, 128, 128, rims=False, boxes=False)
    assert fit_parts(masks, options=ModelingOptions.for_masks(network=True)).focal_px == pytest.approx(before)
    assert fit_parts(masks, options=ModelingOptions.for_masks(network=False)).focal_px == pytest.approx(
        box_focal(masks, labels), rel=1e-9
    )
    assert abs(fit_parts(masks).focal_px / truth - 1) < 0.10


def test_the_box_fits_batched_residuals_and_jacobian_are_the_plain_ones_to_the_bit():
    # The box fit's Jacobian evaluates its ten parameter vectors together (their outline
    # distances in one pass, their rotations once per distinct value); each row must be
    # what the one-at-a-time residuals give, and the Jacobian least squares' own forward
    # differences at its diff_step, so that the fits are unchanged.
    from scipy.optimize._numdiff import approx_derivative

    from recognition.modeling import box_fit

    masks, truth = _box(35.0, 45.0)
    body, face = masks.instances
    k = Intrinsics.square(truth, 256, 256)
    union = body.mask | face.mask
    target = box_fit._BoxTarget.of(face.mask, union, k, box_fit.REFERENCE_DEPTH)
    x0, args, _ = box_fit._fit_from_starts(
        target, fit_quad(face.mask, "face"), face.mask, union, box_fit.REFERENCE_DEPTH
    )
    rng = np.random.default_rng(3)
    xs = [x0 + rng.normal(0.0, 0.05, box_fit.N_PARAMS) for _ in range(6)] + [np.zeros(box_fit.N_PARAMS)]
    many = target.residuals_many(xs, *args)
    for x, corners in zip(xs, target.corners_many(xs, *args)):
        assert corners is not None and np.array_equal(corners, target.corners(x, *args))
    for x, row in zip(xs, many):
        one = target.residuals(x, *args)
        assert np.array_equal(row, one)
        ref = approx_derivative(lambda y: target.residuals(y, *args), x, rel_step=box_fit.DIFF_STEP, method="2-point")
        assert np.array_equal(target.jacobian(x, *args), ref)
    # A polygon padded with its last corner repeated keeps its own distances.
    outline = rng.random((40, 2)) * 30
    dist = rng.random((61, 61)) * 5
    tri, hexagon = rng.random((3, 2)) * 30, rng.random((6, 2)) * 30
    both = box_fit._outline_residuals_many([tri, hexagon], outline, dist)
    assert np.array_equal(both[0], box_fit._outline_residuals(tri, outline, dist))
    assert np.array_equal(both[1], box_fit._outline_residuals(hexagon, outline, dist))
