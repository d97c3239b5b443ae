"""A mug's handle in its true plane and attached to its body (paper §5.4, last paragraph),
on generated mugs whose truth is known (seeds of ``bench/bench_handles.py``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autosweep_cad.graph import load_graph
from autosweep_cad.graph.camera import world_to_camera
from recognition.masks import read_masks
from recognition.modeling import model_from_masks
from recognition.modeling.attachments import apex_asymmetry
from recognition.synth.engine import SynthConfig, write_scene
from tests.helpers import angle_deg, bench_module, camera_normal

BENCH = bench_module("bench_handles")

#: The handle's plane within this many degrees of the true one.
PLANE_TOL_DEG = 10.0


def _mug(tmp_path: Path, seed: int):
    """A clutter-free generated mug: its true graph and the graph modeled from its true
    masks, the focal length given."""
    write_scene(SynthConfig(count=1, seed=seed, size=256, families=("mug",), clutter=False), 0, tmp_path)
    d = tmp_path / "scene_000000"
    truth = load_graph(d / "parts.json")
    return truth, model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx).graph


def _facing_off(truth) -> float:
    """Degrees between the true handle's plane and the plane through the body's axis that
    faces the camera (the previous rule's plane for a handle not seen in front)."""
    body = next(p for p in truth.parts if p.parent is None)
    handle = next(p for p in truth.parts if p.parent is not None)
    b = world_to_camera(np.array(body.trajectory.points)[[0, -1]], truth.camera.world_from_camera)
    a = (b[1] - b[0]) / np.linalg.norm(b[1] - b[0])
    to_cam = -b[0] - (-b[0] @ a) * a
    return angle_deg(camera_normal(truth, handle), to_cam)


def _plane_and_gaps(truth, graph) -> tuple[float, list[float]]:
    """The modeled handle's plane error (degrees) and both its ends' distances from the
    body's axis in body radii, nearer first."""
    (true_handle,) = [p for p in truth.parts if p.parent is not None]
    (handle,) = [p for p in graph.parts if p.name.startswith("handle_")]
    return angle_deg(camera_normal(truth, true_handle), camera_normal(graph, handle)), BENCH.attachment_gaps(graph)


@pytest.mark.parametrize(
    "seed",
    [
        12,  # beside the body, turned 21 degrees towards the camera
        28,  # beside and behind the body, turned 25 degrees away
        19,  # half in front, too little inside the body's outline to count as in front
    ],
)
def test_a_handle_beside_its_mug_lies_in_its_true_plane(tmp_path, seed):
    # Its ends are hidden where it meets the body, so they say nothing of its plane; the
    # elevation's shear of the arc does (the plane facing the camera is 21-38 degrees off
    # here: 1.5-4.2 with it). The arc is carried into the body's wall at both ends.
    truth, graph = _mug(tmp_path, seed)
    assert _facing_off(truth) >= 20.0  # the scene tells the two rules apart
    plane, gaps = _plane_and_gaps(truth, graph)
    assert plane <= PLANE_TOL_DEG
    assert gaps[0] <= 1.1 and gaps[1] <= 1.25


def test_a_handle_behind_its_mug_seen_over_the_rim_lies_in_its_true_plane(tmp_path):
    # Seed 53: the handle is straight behind the mug (the facing plane 80 degrees off) and
    # shows only its top arm over the far rim. Lifted onto the facing plane that arm would
    # rise above the mug; the plane that keeps it within the body's height is the true
    # one (1.6 degrees off), and the arm starts at the body's surface (1.2 radii from the
    # axis, against the widest radius; the other end is where it passes out of sight).
    truth, graph = _mug(tmp_path, 53)
    assert _facing_off(truth) >= 60.0
    plane, gaps = _plane_and_gaps(truth, graph)
    assert plane <= PLANE_TOL_DEG
    assert gaps[0] <= 1.25


def test_a_handle_in_front_of_its_mug_keeps_its_plane_and_attachment(tmp_path):
    # Seed 15: in front, turned 51 degrees towards the camera; its ends are seen on the
    # body, which the plane is turned to meet (2 degrees off).
    truth, graph = _mug(tmp_path, 15)
    assert _facing_off(truth) >= 40.0
    plane, gaps = _plane_and_gaps(truth, graph)
    assert plane <= PLANE_TOL_DEG
    assert gaps[0] <= 1.1 and gaps[1] <= 1.25


def test_apex_asymmetry_is_zero_on_a_symmetric_arc_and_signed_by_a_shear():
    # A half-ellipse handle in the x-z plane beside a vertical axis, one arm cut shorter
    # (as a body hides more of one than of the other): symmetric about the apex's height.
    s = np.linspace(-0.5 * math.pi, 0.45 * math.pi, 60)
    arc = np.column_stack([1.0 + 0.6 * np.cos(s), np.zeros_like(s), 0.5 + 0.3 * np.sin(s)])
    origin, a = np.zeros(3), np.array([0.0, 0.0, 1.0])
    assert apex_asymmetry(arc, origin, a) == pytest.approx(0.0, abs=0.02)
    sheared = arc + np.outer(0.2 * (arc[:, 0] - 1.0), a)  # the far part climbs
    assert apex_asymmetry(sheared, origin, a) > 0.1
    assert apex_asymmetry(arc - np.outer(0.2 * (arc[:, 0] - 1.0), a), origin, a) < -0.1


def test_a_cuboid_handle_mask_is_swept_square_and_builds(tmp_path):
    # The sample mug's handle mask given as a cuboid body (a bar handle; the studio's
    # class change): the handle is swept with square sections of its mask's width, in
    # the same plane, attached, and builds to a valid solid.
    from dataclasses import replace

    from autosweep_cad.graph import PartKind, Rectangle
    from autosweep_cad.solids.build import build_model
    from recognition.masks import MaskClass, MaskSet
    from tests.helpers import ROOT

    masks = read_masks(ROOT / "samples" / "mug_masks")
    handle = min(masks.bodies, key=lambda i: i.area)
    square = MaskSet(
        masks.width,
        masks.height,
        tuple(replace(i, cls=MaskClass.CUBOID_BODY, number=0) if i is handle else i for i in masks.instances),
    )
    round_graph = model_from_masks(masks).graph
    graph = model_from_masks(square).graph
    (bar,) = [p for p in graph.parts if p.parent is not None]
    (ring,) = [p for p in round_graph.parts if p.parent is not None]
    assert bar.kind is PartKind.CUBOID and isinstance(bar.profile, Rectangle) and ring.kind is PartKind.CYLINDER
    # Mid-way, the square's side is at most the round section's diameter, and at least
    # 1/sqrt(2) of it (a square seen turned looks wider than its side); the plane the same.
    assert bar.profile.width == pytest.approx(bar.profile.height)
    side = bar.profile.width * bar.scales[len(bar.scales) // 2]
    diameter = 2 * ring.profile.radius * ring.scales[len(ring.scales) // 2]
    assert 0.7 <= side / diameter <= 1.05
    assert angle_deg(camera_normal(graph, bar), camera_normal(round_graph, ring)) < 1.0
    assert BENCH.attachment_gaps(graph)[0] <= 1.1
    model = build_model(graph)
    assert [bp.name for bp in model.parts] == list(graph.names) and all(bp.solid.is_valid for bp in model.parts)
