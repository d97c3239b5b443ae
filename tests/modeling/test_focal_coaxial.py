"""The focal length from two coaxial round profiles (recognition/modeling/focal.py)."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from autosweep_cad.graph import PartGraph
from autosweep_cad.graph.camera import Camera, Intrinsics, world_to_camera
from autosweep_cad.pipeline.preview import model_silhouette
from recognition.masks import Instance, MaskClass, MaskSet
from recognition.modeling.focal import coaxial_focal, estimate_focal
from recognition.modeling.labelling import label_instances
from tests.helpers import cylinder, filled_polygon


def _top(k: Intrinsics, camera: Camera, centre, axis, radius: float, shape) -> np.ndarray:
    """The filled image of the circle of ``radius`` about ``centre`` across ``axis`` (world)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    e1 = np.cross(axis, [0.0, 1.0, 0.0] if abs(axis[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rim = np.asarray(centre, float) + radius * (np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2))
    return filled_polygon(k.project(world_to_camera(rim, camera.world_from_camera)), shape)


def _stack(elevation_deg: float, vfov_deg: float, *, shift: float = 0.0, tilt_deg: float = 0.0):
    """A low drum (radius 40, 0-15 high) and a can above it (radius 25, 90-130), apart,
    on one vertical axis, seen from ``elevation_deg`` with a ``vfov_deg`` camera (256
    px): the four masks (each body less its top face) and the focal length in pixels.
    ``shift`` moves the can sideways (x); ``tilt_deg`` turns it about y."""
    e, a = math.radians(elevation_deg), math.radians(30.0)
    dist = 75.0 / math.sin(math.radians(vfov_deg) / 2 * 0.7)
    eye = (dist * math.cos(e) * math.cos(a), dist * math.cos(e) * math.sin(a), 65.0 + dist * math.sin(e))
    camera = Camera.look_at(eye, (0.0, 0.0, 65.0), width=256, height=256, vfov_deg=vfov_deg)
    k = Intrinsics.of(camera)
    t = math.radians(tilt_deg)
    axis = (math.sin(t), 0.0, math.cos(t))
    foot = np.array([shift, 0.0, 90.0])
    head = foot + 40.0 * np.array(axis)
    drum = cylinder("drum", radius=40.0, points=((0, 0, 0), (0, 0, 15)))
    can = cylinder("can", radius=25.0, points=(tuple(foot), tuple(head)))
    out = []
    for index, (part, centre, along, radius) in enumerate(
        [(drum, (0.0, 0.0, 15.0), (0.0, 0.0, 1.0), 40.0), (can, head, axis, 25.0)]
    ):
        silhouette = model_silhouette(PartGraph(parts=(part,), name="stack", camera=camera))
        top = _top(k, camera, centre, along, radius, silhouette.shape)
        out.append(Instance(MaskClass.CYLINDER_BODY, index, silhouette & ~top, f"body {index}"))
        out.append(Instance(MaskClass.CYLINDER_PROFILE, index, top & silhouette, f"top {index}"))
    drum_body, drum_top, can_body, can_top = out
    assert not ((drum_body.mask | drum_top.mask) & (can_body.mask | can_top.mask)).any()  # apart in the image
    return MaskSet(256, 256, tuple(out)), k.fx


@pytest.mark.parametrize(("elevation", "vfov"), [(20.0, 30.0), (35.0, 45.0), (25.0, 60.0), (45.0, 50.0)])
def test_two_coaxial_profiles_give_the_focal_length(elevation, vfov):
    # Each profile alone allows any focal length; the two on one axis fix it. The far
    # rims here are 3-18% off; the pair within 1.5%, and the estimate follows it.
    masks, truth = _stack(elevation, vfov)
    labels = label_instances(masks)
    f = coaxial_focal(masks, labels)
    assert f is not None
    assert f == pytest.approx(truth, rel=0.03)
    assert estimate_focal(masks, labels, 128, 128) == pytest.approx(truth, rel=0.03)


def test_profiles_off_one_axis_are_not_read():
    # The can moved sideways: the line through the two tops' centres no longer runs along
    # their minor axes. Tilted by 25 degrees (its top's image still in line with the
    # drum's), no coaxial pair fits both outlines within the pixels' quantization.
    for kw in ({"shift": 60.0}, {"tilt_deg": 25.0}, {"tilt_deg": -25.0}):
        masks, _ = _stack(30.0, 45.0, **kw)
        assert coaxial_focal(masks, label_instances(masks)) is None, kw


def test_a_curved_body_is_not_read():
    masks, _ = _stack(30.0, 45.0)
    labels = label_instances(masks)
    assert coaxial_focal(masks, labels, {"cylinder_body_0": 0.9, "cylinder_body_1": 0.0}) is None
    assert coaxial_focal(masks, labels, {"cylinder_body_0": 0.05, "cylinder_body_1": 0.0}) is not None


def test_a_profile_hidden_for_the_most_part_is_not_read(monkeypatch):
    # A part over the drum top's far rim (a band 3 px wide along its outline, down past its
    # middle): the outline left free is its near arc, under half of it. From that arc the
    # pair would put the focal length 18% off; it is not read.
    from scipy.ndimage import binary_erosion

    import recognition.modeling.focal as focal

    masks, truth = _stack(30.0, 45.0)
    drum_body, drum_top, can_body, can_top = masks.instances
    ys = np.nonzero(drum_top.mask)[0]
    rows = np.arange(256)[:, None] < ys.mean() + 0.3 * (ys.max() - ys.mean())
    band = drum_top.mask & ~binary_erosion(drum_top.mask, iterations=3) & rows
    hidden = [Instance(i.cls, i.number, i.mask & ~band, i.source) for i in (drum_body, drum_top)]
    occluded = MaskSet(256, 256, (*hidden, can_body, can_top, Instance(MaskClass.CYLINDER_BODY, 2, band, "rim")))
    labels = label_instances(occluded)
    assert coaxial_focal(occluded, labels) is None
    monkeypatch.setattr(focal, "COAXIAL_SEEN", 0.0)
    f = coaxial_focal(occluded, labels)
    assert f is not None and abs(f / truth - 1) > 0.1


def test_generated_lamps_get_their_focal_length_within_five_percent(tmp_path):
    # Generated lamps (seed 7052, not used to set the pair's constants): the typical
    # camera's focal length is 22% off in the median, the far rims alone 17% on the
    # development lamps; the coaxial shade and base 2-3%.
    from autosweep_cad.graph import load_graph
    from autosweep_cad.pipeline.run import trajectory_classifier
    from recognition.masks import read_masks
    from recognition.modeling.stage import model_from_masks
    from recognition.synth.engine import SynthConfig, write_scene

    config = SynthConfig(count=8, seed=7052, size=256, families=("lamp",))
    errors = []
    for index in range(8):
        write_scene(config, index, tmp_path)
        d = tmp_path / f"scene_{index:06d}"
        res = model_from_masks(read_masks(d / "masks"), classifier=trajectory_classifier())
        assert res.focal_estimated
        errors.append(abs(res.focal_px / load_graph(d / "parts.json").camera.fx - 1))
    assert statistics.median(errors) < 0.05
