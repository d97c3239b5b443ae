"""Curved tubes: the plane of a curved axis read from the tube's widths; a bent bar's end
face placed by the body it starts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autosweep_cad.graph import PartKind, load_graph
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import read_masks
from recognition.modeling import model_from_masks
from recognition.modeling.fitted import Fitted, tube_mesh
from recognition.modeling.planes import constant_section_plane
from recognition.modeling.sweep import SweptAxis
from recognition.synth.engine import SynthConfig, write_scene
from tests.helpers import angle_deg, camera_normal

K = Intrinsics.square(300.0, 256, 256)
DEPTH = 330.0


def _plane(tilt_deg: float, turn_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A plane's normal, tilted ``tilt_deg`` from facing the camera about a direction at
    ``turn_deg`` in the image, and two unit directions in it."""
    t, a = math.radians(tilt_deg), math.radians(turn_deg)
    about = np.array([math.cos(a), math.sin(a), 0.0])
    n = math.cos(t) * np.array([0.0, 0.0, -1.0]) + math.sin(t) * np.cross(about, [0.0, 0.0, -1.0])
    e1 = about
    e2 = np.cross(n, e1)
    return n, e1, e2 / np.linalg.norm(e2)


def _tube(n_e1_e2, radius: float, scales: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mask of a tube along an arc (120 degrees of a 110 mm circle) in the given plane
    through (0, 0, DEPTH) mm, and the arc's image: its sections ``radius`` times ``scales``."""
    n, e1, e2 = n_e1_e2
    phi = np.linspace(-math.pi / 3, math.pi / 3, len(scales))
    centre = np.array([0.0, 0.0, DEPTH])
    pts = centre + 110.0 * (np.outer(np.sin(phi), e1) + np.outer(1.0 - np.cos(phi), e2)) - 40.0 * e2
    tang = np.gradient(pts, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    fitted = Fitted(None, PartKind.CYLINDER, SweptAxis(pts, tang, radius * scales), n, False, None)  # type: ignore[arg-type]
    from recognition.raster import rasterize

    v, f = tube_mesh(fitted)
    return rasterize(v, f, K).hit, K.project(pts)


def _depth_at_start(n_e1_e2) -> float:
    """The depth (mm) of the arc's first point in :func:`_tube`."""
    _, e1, e2 = n_e1_e2
    phi = -math.pi / 3
    return float(
        (np.array([0.0, 0.0, DEPTH]) + 110.0 * (math.sin(phi) * e1 + (1.0 - math.cos(phi)) * e2) - 40.0 * e2)[2]
    )


@pytest.mark.parametrize(("tilt", "turn"), [(0.0, 0.0), (35.0, 20.0), (50.0, 110.0)])
def test_a_pipes_widths_give_its_plane(tilt, turn):
    # A pipe of constant radius: the nearer parts are seen wider, and on a plane the
    # width is linear in the ray, with the plane's normal as its coefficients. (The
    # widths are read from a binary mask, to half a pixel: over this 25 px wide tube that
    # is a few percent, and the plane comes out within about 10 degrees.)
    plane = _plane(tilt, turn)
    mask, path2 = _tube(plane, 14.0, np.ones(60))
    n = constant_section_plane(path2, mask, K, np.eye(3))
    assert n is not None and angle_deg(n, plane[0]) <= 12.0
    # Its own profile's width at the start agrees with the reading.
    seen = 2.0 * K.f * 14.0 / _depth_at_start(plane)
    assert constant_section_plane(path2, mask, K, np.eye(3), start_width=seen) is not None


def test_a_profile_of_the_wrong_size_refuses_the_constant_reading():
    # A horn whose profile is its narrow end: its widths also read as a pipe running
    # away from the camera, but that pipe would be seen far wider at the profile than
    # the profile is.
    plane = _plane(30.0, 60.0)
    scales = np.linspace(0.35, 1.0, 60)
    mask, path2 = _tube(plane, 16.0, scales)
    seen = 2.0 * K.f * 16.0 * scales[0] / _depth_at_start(plane)
    assert constant_section_plane(path2, mask, K, np.eye(3), start_width=seen) is None


@pytest.mark.parametrize("seed", [0, 9])
def test_a_bent_pipe_seen_from_the_side_lies_in_its_true_plane(tmp_path: Path, seed):
    # No profile is seen, and the planes tried before turned about the chord of the
    # camera-facing lift, which puts both ends at one depth: here 31 and 75 degrees off
    # the true plane, with 3D errors of 9.8% and 5.9%. The widths give the plane itself
    # (3 degrees off on both; 3D errors 0.7% and 1.2%).
    from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
    from autosweep_cad.pipeline.run import trajectory_classifier

    write_scene(SynthConfig(count=1, seed=seed, size=256, families=("bent_pipe",), clutter=False), 0, tmp_path)
    d = tmp_path / "scene_000000"
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = read_masks(d / "masks")
    assert [i.cls.value for i in masks.instances] == ["cylinder_body"]
    graph = model_from_masks(masks, focal_px=truth.camera.fx, classifier=trajectory_classifier()).graph
    (part,) = graph.parts
    assert angle_deg(camera_normal(truth, truth.parts[0]), camera_normal(graph, part)) <= 10.0
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0))
    assert chamfer_error(graph, pts, np.random.default_rng(0)) <= 0.015


@pytest.mark.parametrize(("tilt", "turn"), [(30.0, 20.0), (50.0, 110.0), (65.0, 250.0)])
def test_a_small_end_face_is_placed_by_the_body_leaving_it(tilt, turn):
    # An end face 7-15 px across, its corners found to 0.3 px: its vanishing points put
    # its normal 23-53 degrees off in the median of 20 draws; square sides plus the image
    # direction in which the body leaves the face, under 4 degrees. (Its sides are turned
    # 30 degrees from the axis it tilts about: along that axis, it would be seen as a
    # rectangle at any tilt, and neither cue tells the tilt.)
    from recognition.modeling.profile_fit import rectangle_along, rectangle_from_quad

    n, about, across = _plane(tilt, turn)  # n faces the camera; about, across lie in the face
    u = math.cos(math.radians(30.0)) * about + math.sin(math.radians(30.0)) * across
    v = np.cross(n, u)
    c = np.array([20.0, -15.0, 400.0])
    corners = c + np.array([-9 * u - 6 * v, 9 * u - 6 * v, 9 * u + 6 * v, -9 * u + 6 * v])
    leaving = K.project(np.array([c, c - 30.0 * n]))
    rng = np.random.default_rng(0)
    along, vanishing = [], []
    for _ in range(20):
        quad = K.project(corners) + rng.normal(0.0, 0.3, (4, 2))
        rect = rectangle_along(quad, K, leaving[1] - leaving[0])
        assert rect is not None and abs(float(rect.u @ rect.v)) < 1e-9
        along.append(angle_deg(rect.normal, n))
        vanishing.append(angle_deg(rectangle_from_quad(quad, K).normal, n))
    assert np.median(along) <= 6.0
    assert np.median(vanishing) >= 20.0


@pytest.mark.parametrize(("seed", "most"), [(11, 0.02), (7, 0.03)])
def test_a_bent_bar_swept_from_its_end_face(tmp_path: Path, seed, most):
    # A bent bar whose end face is seen. Its face was refused as facing the camera (a unit
    # slip compared the normal's image over one unit with its half-size's), and the face's
    # vanishing points turned it far off: 15.0% and 6.2% 3D error here, from the side
    # view. Placed by the body leaving it, 1.6% and 2.2%. (bench/bench_bent_bars.py gives
    # the spread over many such bars; where they fail, they mostly bend about the wrong
    # one of the face's two sides, which the widths do not tell.)
    from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
    from autosweep_cad.pipeline.run import trajectory_classifier

    write_scene(SynthConfig(count=1, seed=seed, size=256, families=("bent_bar",), clutter=False), 0, tmp_path)
    d = tmp_path / "scene_000000"
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = read_masks(d / "masks")
    assert sorted(i.cls.value for i in masks.instances) == ["cuboid_body", "cuboid_profile"]
    res = model_from_masks(masks, focal_px=truth.camera.fx, classifier=trajectory_classifier())
    assert not res.warnings  # swept from its face, not from the side
    (part,) = res.graph.parts
    assert part.kind is PartKind.CUBOID and part.trajectory.curve.value == "spline"
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0))
    assert chamfer_error(res.graph, pts, np.random.default_rng(0)) <= most


@pytest.mark.parametrize(("seed", "index", "most"), [(404, 81, 0.02), (202, 12, 0.025)])
def test_a_bent_bar_seen_from_the_side_shows_no_end_face(tmp_path: Path, seed, index, most):
    # No end face of the bar was seen, so no plane that turns one to the camera is its
    # bend plane. Of the planes about the facing lift's chord the steadiest sizes chose
    # one 78 and 54 degrees off here (3D errors 5.1% and 5.3%); without those, 5 and 7
    # degrees (1.6% and 2.1%). (On the four sets of bench/bench_bent_bars.py it changed
    # 26 side-view bars: 18 better, 8 worse.)
    from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
    from autosweep_cad.pipeline.run import trajectory_classifier

    write_scene(SynthConfig(count=120, seed=seed, size=256, families=("bent_bar",)), index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = read_masks(d / "masks")
    assert not masks.profiles
    graph = model_from_masks(masks, focal_px=truth.camera.fx, classifier=trajectory_classifier()).graph
    (part,) = graph.parts
    assert angle_deg(camera_normal(truth, truth.parts[0]), camera_normal(graph, part)) <= 10.0
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0))
    assert chamfer_error(graph, pts, np.random.default_rng(0)) <= most


@pytest.mark.parametrize(("seed", "count", "index"), [(303, 40, 29), (404, 120, 30)])
def test_a_bent_bar_from_its_face_bends_where_its_far_end_hides(tmp_path: Path, seed, count, index):
    # A bar swept from its end face bends about one of the face's two sides. The steadiest
    # sizes chose the other one here (90 degrees off, 3D errors 16.8% and 12.5%); that
    # side's lift turned the far end's face, which no mask showed, to the camera. Without
    # it: 3.5 and 0.4 degrees, 1.7% and 1.4%. (On bench/bench_bent_bars.py's four sets it
    # changed four bars, all for the better.)
    from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
    from autosweep_cad.pipeline.run import trajectory_classifier

    write_scene(SynthConfig(count=count, seed=seed, size=256, families=("bent_bar",)), index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = read_masks(d / "masks")
    res = model_from_masks(masks, focal_px=truth.camera.fx, classifier=trajectory_classifier())
    assert masks.profiles and not any("profile-less" in w for w in res.warnings)  # swept from its face
    (part,) = res.graph.parts
    assert angle_deg(camera_normal(truth, truth.parts[0]), camera_normal(res.graph, part)) <= 10.0
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0))
    assert chamfer_error(res.graph, pts, np.random.default_rng(0)) <= 0.02


@pytest.mark.parametrize(
    "family, seed, index, from_face",
    [
        # A side-view bar (in the plane the search chooses: 12.9%).
        ("bent_bar", 404, 4, False),
        # A horn swept from its narrow end's face (searched: 15.5%, its plane 81 degrees off).
        ("horn", 202, 37, True),
    ],
)
def test_a_given_bend_plane_is_the_one_the_body_lies_in(tmp_path: Path, family, seed, index, from_face):
    # The benchmark's diagnostic (bench_bent_bars.py --true-plane) gives each curved
    # body its true plane; the model must then lie in it and come out near the truth,
    # whether seen from the side or swept from a face.
    from autosweep_cad.pipeline.evaluate import chamfer_error, surface_samples
    from autosweep_cad.pipeline.run import trajectory_classifier
    from recognition.modeling import ModelingOptions

    write_scene(SynthConfig(count=max(120, index + 1), seed=seed, size=256, families=(family,)), index, tmp_path)
    d = tmp_path / f"scene_{index:06d}"
    truth = load_graph(d / "parts.json")
    assert truth.camera is not None
    masks = read_masks(d / "masks")
    assert bool(masks.profiles) == from_face
    n = camera_normal(truth, truth.parts[0])
    options = ModelingOptions(bend_plane=(float(n[0]), float(n[1]), float(n[2])))
    res = model_from_masks(masks, focal_px=truth.camera.fx, classifier=trajectory_classifier(), options=options)
    if from_face:  # swept from the face, not refused and modeled without it
        assert not any("profile-less" in w for w in res.warnings)
    (part,) = res.graph.parts
    assert angle_deg(n, camera_normal(res.graph, part)) <= 1.0
    gt = np.load(d / "gt.npz")
    pts = surface_samples(gt["vertices"].astype(float), gt["faces"], 4000, np.random.default_rng(0))
    assert chamfer_error(res.graph, pts, np.random.default_rng(0)) <= 0.015
