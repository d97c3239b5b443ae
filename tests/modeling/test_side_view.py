"""Bodies seen from the side with no profile: the tilt their round ends' arcs show."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autosweep_cad.graph import PartGraph
from autosweep_cad.graph.camera import Camera, Intrinsics, world_to_camera
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import Instance, MaskClass
from recognition.modeling import ModelingOptions
from recognition.modeling.side_view import fit_side_view
from tests.helpers import angle_deg, cylinder


def _can_seen_from(elevation_deg: float, azimuth_deg: float = 30.0):
    """A can 120 tall, 30 in radius, standing on z = 0, seen from ``elevation_deg`` above
    the horizontal (256 px, 40-degree FoV): its silhouette alone (no profile mask), the
    camera's intrinsics and the can's axis in the camera frame."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    eye = (600 * math.cos(e) * math.cos(a), 600 * math.cos(e) * math.sin(a), 60 + 600 * math.sin(e))
    camera = Camera.look_at(eye, (0.0, 0.0, 60.0), width=256, height=256, vfov_deg=40.0)
    can = PartGraph(parts=(cylinder(radius=30.0, points=((0, 0, 0), (0, 0, 120))),), name="can", camera=camera)
    mask = model_silhouette(can)
    ends = world_to_camera(np.array([(0.0, 0.0, 0.0), (0.0, 0.0, 120.0)]), camera.world_from_camera)
    return Instance(MaskClass.CYLINDER_BODY, 0, mask, "can"), Intrinsics.of(camera), ends[1] - ends[0]


def _axis_error_deg(fitted, truth: np.ndarray) -> float:
    c = fitted.swept.centres
    return angle_deg(c[-1] - c[0], truth)


@pytest.mark.parametrize("elevation", [12.0, 25.0])
def test_a_can_seen_from_above_is_tilted_as_its_ends_arcs_show(elevation):
    # Lying in the plane facing the camera, the can's axis is off by about the camera's
    # elevation; its ends, half ellipses as deep as that tilt makes them, put it back
    # within a few degrees.
    body, k, truth = _can_seen_from(elevation)
    flat = fit_side_view(body, k, options=ModelingOptions(side_tilt=False))
    tilted = fit_side_view(body, k)
    assert flat is not None and tilted is not None
    assert _axis_error_deg(flat, truth) > elevation - 3.0
    assert _axis_error_deg(tilted, truth) < 4.0


def test_a_can_seen_level_is_left_in_the_plane_facing_the_camera():
    # Seen from the height of its middle, the can's ends are straight cuts: no tilt fits
    # them better than none.
    body, k, truth = _can_seen_from(0.0)
    tilted = fit_side_view(body, k)
    assert tilted is not None
    assert _axis_error_deg(tilted, truth) < 2.0


def test_an_end_the_arcs_cannot_be_read_from_keeps_the_facing_plane():
    # A can whose lower end is cut off square by something in front (an object that is
    # not a part): one end is an arc, the other a straight cut, and no one tilt fits both.
    body, k, _ = _can_seen_from(25.0)
    mask = body.mask.copy()
    rows = np.flatnonzero(mask.any(axis=1))
    mask[rows[-1] - 12 :] = False
    cut = Instance(body.cls, 0, mask, "cut can")
    tilted = fit_side_view(cut, k)
    flat = fit_side_view(cut, k, options=ModelingOptions(side_tilt=False))
    assert tilted is not None and flat is not None
    np.testing.assert_allclose(tilted.swept.centres, flat.swept.centres)


@pytest.mark.parametrize(("seed", "index"), [(7010, 28), (7011, 3)])
def test_a_generated_bottle_seen_from_the_side_is_tilted(tmp_path, seed, index):
    # Generated bottles whose top is not seen (bottles, vases and cans; seed 7011 held
    # out, scored only once the constants were set): lifted into the plane facing the
    # camera, their axes were 28 and 18 degrees off the truth; tilted by their ends, 6 and 7.
    from autosweep_cad.graph import load_graph
    from recognition.masks import read_masks
    from recognition.modeling.stage import model_from_masks
    from recognition.synth.engine import SynthConfig, write_scene

    write_scene(SynthConfig(count=40, seed=seed, size=256, families=("bottle", "vase", "can")), index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    masks = read_masks(d / "masks")

    def axis_error(options: ModelingOptions) -> float:
        graph = model_from_masks(masks, focal_px=truth.camera.fx, options=options).graph
        ends = []
        for g in (truth, graph):
            pts = world_to_camera(np.array(g.parts[0].trajectory.points), g.camera.world_from_camera)
            ends.append(pts[-1] - pts[0])
        return angle_deg(ends[0], ends[1])

    assert axis_error(ModelingOptions(side_tilt=False)) > 12.0
    assert axis_error(ModelingOptions()) < 8.0
    # Tilted out of the image's up, the bottle still stands upright in the part graph:
    # the world's up is its axis, so that a CAD tool shows it standing on the XY plane.
    points = np.array(model_from_masks(masks, focal_px=truth.camera.fx).graph.parts[0].trajectory.points)
    assert angle_deg(points[-1] - points[0], np.array([0.0, 0.0, 1.0])) < 0.5


def test_a_horn_that_tapers_all_along_is_not_tilted_by_its_base(tmp_path):
    # A generated horn (seed 7013) whose outline runs straight while it bends in depth:
    # its base's arc tells the base's tilt, not the chord's, and tilted by it the model
    # went 3.98% -> 5.08% in 3D error. Its width is not steady anywhere, so it is not.
    from autosweep_cad.graph import load_graph
    from recognition.masks import read_masks
    from recognition.synth.engine import SynthConfig, write_scene

    write_scene(SynthConfig(count=40, seed=7013, size=256, families=("horn",)), 3, tmp_path)
    masks = read_masks(tmp_path / "scene_000003" / "masks")
    (body,) = masks.bodies
    assert not masks.profiles
    k = Intrinsics.of(load_graph(tmp_path / "scene_000003" / "parts.json").camera)
    flat = fit_side_view(body, k, options=ModelingOptions(side_tilt=False))
    tilted = fit_side_view(body, k)
    assert flat is not None and tilted is not None and flat.straight
    np.testing.assert_allclose(tilted.swept.centres, flat.swept.centres)
