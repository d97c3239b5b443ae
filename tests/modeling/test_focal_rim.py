"""The focal length from a round body's far rim (recognition/modeling/focal.py)."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from autosweep_cad.graph import PartGraph
from autosweep_cad.graph.camera import Camera, Intrinsics, world_to_camera
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import Instance, MaskClass, MaskSet
from recognition.modeling.focal import DEFAULT_FOCAL_PER_SIDE, estimate_focal, rim_focal
from recognition.modeling.labelling import label_instances
from tests.helpers import cylinder, filled_polygon


def _can(elevation_deg: float, vfov_deg: float, radius: float = 30.0, height: float = 120.0):
    """A can standing on z = 0 seen from ``elevation_deg`` above the horizontal with a
    ``vfov_deg`` camera (256 px), framed to fill about 0.7 of the view: its body and top
    face masks and the camera's focal length in pixels."""
    e, a = math.radians(elevation_deg), math.radians(30.0)
    dist = math.hypot(height / 2, radius) / math.sin(math.radians(vfov_deg) / 2 * 0.7)
    eye = (dist * math.cos(e) * math.cos(a), dist * math.cos(e) * math.sin(a), height / 2 + dist * math.sin(e))
    camera = Camera.look_at(eye, (0.0, 0.0, height / 2), width=256, height=256, vfov_deg=vfov_deg)
    part = cylinder(radius=radius, points=((0, 0, 0), (0, 0, height)))
    silhouette = model_silhouette(PartGraph(parts=(part,), name="can", camera=camera))
    k = Intrinsics.of(camera)
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rim = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), np.full_like(phi, height)])
    top = filled_polygon(k.project(world_to_camera(rim, camera.world_from_camera)), silhouette.shape)
    body = Instance(MaskClass.CYLINDER_BODY, 0, silhouette & ~top, "body")
    face = Instance(MaskClass.CYLINDER_PROFILE, 0, top, "face")
    return MaskSet(256, 256, (body, face)), k.fx


def test_a_circles_conic_passes_through_its_projection():
    from recognition.modeling.profile_fit import circle_conic, conic_distance, crack_points

    k = Intrinsics.square(300.0, 256, 256)
    centre, normal = np.array([20.0, -10.0, 400.0]), np.array([0.2, -0.9, -0.3])
    normal /= np.linalg.norm(normal)
    e1 = np.cross(normal, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    phi = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    on = k.project(centre + 30.0 * (np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)))
    conic = circle_conic(k, centre, normal, 30.0)
    assert np.abs(conic_distance(conic, on)).max() < 1e-6
    # and a pixel off where the points are moved a pixel along the curve's normal
    grad = (np.column_stack([on, np.ones(len(on))]) @ conic)[:, :2]
    out = on + grad / np.linalg.norm(grad, axis=1)[:, None]
    np.testing.assert_allclose(np.abs(conic_distance(conic, out)), 1.0, atol=0.15)  # first order
    # A filled square's cracks lie on its edges, half a pixel out from its pixels' centres.
    square = np.zeros((6, 6), bool)
    square[1:4, 2:5] = True
    pts = crack_points(square)
    assert pts[:, 0].min() == 2.0 and pts[:, 0].max() == 5.0
    assert pts[:, 1].min() == 1.0 and pts[:, 1].max() == 4.0
    assert len(pts) == 12


@pytest.mark.parametrize(("elevation", "vfov"), [(20.0, 30.0), (35.0, 45.0), (25.0, 60.0)])
def test_a_cans_far_rim_gives_the_focal_length(elevation, vfov):
    # The typical camera's focal length (a 45-degree FoV across the long side) is 20-65%
    # off at these FoVs; the far rim's tilt against the top's puts it within 10%.
    masks, truth = _can(elevation, vfov)
    f = rim_focal(masks, label_instances(masks))
    assert f is not None
    assert f == pytest.approx(truth, rel=0.10)
    assert estimate_focal(masks, label_instances(masks), 128, 128) == f


def test_a_far_end_hidden_by_another_part_is_not_read():
    # Something in front of the can's lower end (another part's mask over it): what is
    # left of the outline there is the other part's, and no focal length is read from it.
    masks, _ = _can(30.0, 45.0)
    body, face = masks.instances
    rows = np.flatnonzero(body.mask.any(axis=1))
    cover = np.zeros_like(body.mask)
    cover[rows[-1] - 25 :, :] = True
    hidden = Instance(body.cls, 0, body.mask & ~cover, "body")
    front = Instance(MaskClass.CYLINDER_BODY, 1, cover & ~face.mask, "ball")
    occluded = MaskSet(256, 256, (hidden, face, front))
    labels = label_instances(occluded)
    assert labels.profiles_of["cylinder_body_0"] == [face]
    assert rim_focal(occluded, labels) is None
    # with no other cue, the typical camera's
    assert estimate_focal(occluded, labels, 128, 128) == pytest.approx(DEFAULT_FOCAL_PER_SIDE * 256)


def test_a_curved_body_is_not_read():
    # A body the trajectory classifier calls curved has no far end on its profile's axis.
    masks, _ = _can(30.0, 45.0)
    labels = label_instances(masks)
    assert rim_focal(masks, labels, {"cylinder_body_0": 0.9}) is None
    assert rim_focal(masks, labels, {"cylinder_body_0": 0.05}) is not None


def test_generated_round_objects_get_their_focal_length_within_ten_percent(tmp_path):
    # Generated cans, bottles and mugs seen with their top (seed 7020, not used to set the
    # rim's constants): the typical camera's focal length has a median error of 39% on
    # the seven with a top, the far rims 4% (two of them are 19% and 24% off).
    from autosweep_cad.graph import load_graph
    from autosweep_cad.pipeline.run import trajectory_classifier
    from recognition.masks import read_masks
    from recognition.modeling.stage import model_from_masks
    from recognition.synth.engine import SynthConfig, write_scene

    config = SynthConfig(count=8, seed=7020, size=256, families=("can", "bottle", "mug"))
    errors = []
    for index in range(8):
        write_scene(config, index, tmp_path)
        d = tmp_path / f"scene_{index:06d}"
        masks = read_masks(d / "masks")
        if not masks.profiles:
            continue
        res = model_from_masks(masks, classifier=trajectory_classifier())
        assert res.focal_estimated
        errors.append(abs(res.focal_px / load_graph(d / "parts.json").camera.fx - 1))
    assert len(errors) >= 5
    assert statistics.median(errors) < 0.10


def test_the_networks_masks_do_not_read_the_rims(tmp_path):
    # A predicted mask's outline is a few pixels off where the rim is read to a fraction
    # of one: the run from the network's masks keeps the typical camera's focal length.
    from PIL import Image

    from autosweep_cad.pipeline.run import fit_mask_set
    from recognition.modeling import ModelingOptions
    from recognition.modeling.stage import fit_parts

    masks, truth = _can(25.0, 60.0)
    typical = DEFAULT_FOCAL_PER_SIDE * 256
    assert fit_parts(masks).focal_px == pytest.approx(truth, rel=0.10)
    assert fit_parts(masks, options=ModelingOptions(rim_focal=False)).focal_px == pytest.approx(typical)
    photo = tmp_path / "can.png"
    image = np.zeros((256, 256, 3), np.uint8)
    Image.fromarray(image).save(photo)
    given, _ = fit_mask_set(image, masks, photo, focal_px=None, fov_deg=None)
    predicted, _ = fit_mask_set(image, masks, photo, focal_px=None, fov_deg=None, network=True)
    assert given.focal_px == pytest.approx(truth, rel=0.10)
    assert predicted.focal_px == pytest.approx(typical)
