"""A spout: a profile-less curved part that leaves its parent, its plane read from the
widths of a tapering tube (:func:`recognition.modeling.attachments.tapered_plane`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from autosweep_cad.graph import PartKind, load_graph
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import read_masks
from recognition.modeling import attachments, model_from_masks
from recognition.modeling.attachments import BRIDGE_INSET, BRIDGE_REACH, bridged_to, leaves_parent, tapered_plane
from recognition.modeling.axis import resample
from recognition.modeling.fitted import Fitted, tube_mesh
from recognition.modeling.sweep import SweptAxis
from recognition.raster import rasterize
from recognition.synth.engine import SynthConfig, write_scene
from tests.helpers import angle_deg, camera_normal

K = Intrinsics.square(300.0, 256, 256)
#: The parent's axis starts here (camera frame, mm) and rises along AXIS (image up, and
#: a little away: the body is seen from above).
BASE = np.array([0.0, 50.0, 300.0])
AXIS = np.array([0.0, -1.0, 0.35]) / math.hypot(1.0, 0.35)
BASE_RADIUS = 25.0


def _frame() -> tuple[np.ndarray, np.ndarray]:
    """The normal of the plane through the parent's axis that faces the camera, and the
    normal a quarter turn from it."""
    ref = -BASE - (-BASE @ AXIS) * AXIS
    ref /= np.linalg.norm(ref)
    return ref, np.cross(AXIS, ref)


def _parent(length: float = 20.0) -> Fitted:
    """A round body along AXIS from BASE, ``length`` mm long (a tap's base is short)."""
    centres = np.array([BASE, BASE + length * AXIS])
    tangents = np.tile(AXIS, (2, 1))
    sizes = np.full(2, BASE_RADIUS)
    return Fitted(None, PartKind.CYLINDER, SweptAxis(centres, tangents, sizes), _frame()[0], True, None)  # type: ignore[arg-type]


def _part(turn_deg: float, ab: list[tuple[float, float]], radius: float, end_scale: float):
    """The mask, image path and plane normal of a tube from the parent's axis along the
    points ``ab`` (out from the axis, up along it; mm) of the plane through the axis turned
    ``turn_deg`` from facing the camera, its radius narrowing to ``end_scale`` of
    ``radius``."""
    ref, side = _frame()
    t = math.radians(turn_deg)
    n = math.cos(t) * ref + math.sin(t) * side
    out = np.cross(n, AXIS)
    ab_arr = np.array(ab, float)
    curve = make_interp_spline(np.linspace(0.0, 1.0, len(ab_arr)), ab_arr, k=3)(np.linspace(0.0, 1.0, 400))
    curve = resample(curve, 80)  # evenly spaced: the taper is linear along the length
    pts = BASE + np.outer(curve[:, 0], out) + np.outer(curve[:, 1], AXIS)
    tang = np.gradient(pts, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    sizes = radius * np.linspace(1.0, end_scale, len(pts))
    tube = Fitted(None, PartKind.CYLINDER, SweptAxis(pts, tang, sizes), n, False, None)  # type: ignore[arg-type]
    v, f = tube_mesh(tube)
    return rasterize(v, f, K).hit, K.project(pts), n


#: A tap's spout (as ``recognition.synth.families.spout`` draws it): up from the body's
#: axis, over and down.
SPOUT = [(0.0, 0.0), (0.0, 55.0), (10.0, 90.0), (38.0, 100.0), (70.0, 80.0)]
#: A mug's handle: out of the wall and back into it.
HANDLE = [(21.0, 70.0), (36.0, 74.0), (45.0, 50.0), (36.0, 24.0), (21.0, 28.0)]


@pytest.mark.parametrize("turn", [-45.0, 0.0, 30.0, 60.0])
def test_a_spouts_widths_give_its_plane(turn):
    # Nearer parts of a tube are seen wider, but so are its thicker parts: a linear taper
    # along the 3D length, fitted with the depths of each plane, tells them apart where
    # the path bends. (Widths read from a binary mask: within about 10 degrees.)
    mask, path2, n_true = _part(turn, SPOUT, 14.0, 0.7)
    parent = _parent()
    assert leaves_parent(parent, path2, K)
    n = tapered_plane(parent, path2, mask, K)
    assert n is not None and angle_deg(n, n_true) <= 10.0


def test_a_handle_does_not_leave_its_parent():
    # A handle comes back to its mug's wall: its plane is left to the handles' symmetry
    # rule, whatever the plane it is lifted onto.
    for turn in (-60.0, 0.0, 40.0):
        _, path2, _ = _part(turn, HANDLE, 4.0, 1.0)
        assert not leaves_parent(_parent(90.0), path2, K)


def test_a_blob_that_no_tapering_tube_explains_gets_no_reading():
    mask, path2, _ = _part(20.0, SPOUT, 9.0, 0.7)
    torn = mask.copy()
    rows = np.arange(torn.shape[0])
    torn[rows % 16 < 5] = False  # every few rows gone: the widths jump up and down
    assert tapered_plane(_parent(), path2, torn, K) is None


def _lifted(ab: list[tuple[float, float]]) -> SweptAxis:
    """A sweep along the points ``ab`` (out from the parent's axis, up along it; mm) of
    the plane through the axis that faces the camera."""
    ref, _ = _frame()
    curve = make_interp_spline(np.linspace(0.0, 1.0, len(ab)), np.array(ab, float), k=3)(np.linspace(0.0, 1.0, 60))
    pts = BASE + np.outer(curve[:, 0], np.cross(ref, AXIS)) + np.outer(curve[:, 1], AXIS)
    tang = np.gradient(pts, axis=0)
    return SweptAxis(pts, tang / np.linalg.norm(tang, axis=1, keepdims=True), np.full(len(pts), 4.0))


def _radial(p: np.ndarray) -> float:
    """How far ``p`` lies from the parent's axis line."""
    v = p - BASE
    return float(np.linalg.norm(v - (v @ AXIS) * AXIS))


def test_a_spout_seen_apart_from_its_body_is_carried_in_at_its_root_only():
    # A teapot's spout whose mask stops short of the body: its root is carried into the
    # wall, but its open end, also within reach of the axis, heads away from it; a bridge
    # back from there once folded the sweep on itself (generated teapots: a path 3x its
    # chord).
    r = BASE_RADIUS
    spout = _lifted([(1.15 * r, 45.0), (1.4 * r, 62.0), (1.6 * r, 82.0), (1.75 * r, 98.0)])
    assert 1.75 * r < BRIDGE_REACH * r
    out = bridged_to(_parent(100.0), spout)
    assert len(out.centres) > len(spout.centres)
    assert _radial(out.centres[0]) == pytest.approx(BRIDGE_INSET * r)
    np.testing.assert_allclose(out.centres[-1], spout.centres[-1])
    path = float(np.linalg.norm(np.diff(out.centres, axis=0), axis=1).sum())
    assert path <= 1.1 * float(np.linalg.norm(out.centres[-1] - out.centres[0]))


def test_a_handle_seen_apart_from_its_body_is_carried_in_at_both_ends():
    r = BASE_RADIUS
    handle = _lifted([(1.2 * r, 70.0), (1.8 * r, 74.0), (2.2 * r, 50.0), (1.8 * r, 24.0), (1.2 * r, 28.0)])
    out = bridged_to(_parent(90.0), handle)
    assert _radial(out.centres[0]) == pytest.approx(BRIDGE_INSET * r)
    assert _radial(out.centres[-1]) == pytest.approx(BRIDGE_INSET * r)


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_a_generated_taps_spout_lies_in_its_true_plane(tmp_path: Path, seed, monkeypatch):
    # Clutter-free generated taps, the focal length given: the spout is seen to leave the
    # base, and its plane comes from its widths (the facing plane, which the handles'
    # symmetry rule gives a part with no arc, was 16-44 degrees off on these).
    write_scene(SynthConfig(count=1, seed=seed, size=256, families=("tap",), clutter=False), 0, tmp_path)
    d = tmp_path / "scene_000000"
    truth = load_graph(d / "parts.json")
    seen: list[bool] = []

    def recorded(*args):
        seen.append(leaves_parent(*args))
        return seen[-1]

    monkeypatch.setattr(attachments, "leaves_parent", recorded)
    graph = model_from_masks(read_masks(d / "masks"), focal_px=truth.camera.fx).graph
    (true_spout,) = [p for p in truth.parts if p.parent is not None]
    (spout,) = [p for p in graph.parts if p.parent is not None]
    assert seen == [True]
    assert angle_deg(camera_normal(truth, true_spout), camera_normal(graph, spout)) <= 8.0
