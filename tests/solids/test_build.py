"""Graph -> B-rep: valid closed solids with the right volumes, shapes and frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autosweep_cad.errors import PartGraphError
from autosweep_cad.graph import CurveKind, TrajectoryPlane, load_graph
from autosweep_cad.solids.build import build_model, build_part, trajectory_edge
from tests.helpers import SAMPLES, arc_points, cuboid, cylinder, graph

# Volumes of the kernel's exact B-rep against closed forms; 0.5% is the bound,
# the sweeps here land within about 1e-6.
VOLUME_RTOL = 0.005


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.stem)
def test_every_sample_builds_valid_solids(path):
    g = load_graph(path)
    model = build_model(g)
    assert [bp.name for bp in model.parts] == list(g.names)
    for bp in model.parts:
        assert bp.solid.is_valid, bp.name
        assert len(bp.solid.solids()) == 1
        assert bp.solid.volume > 0


def test_straight_cylinder_matches_analytic_volume():
    s = build_part(cylinder(radius=12.5, points=((0, 0, 0), (0, 0, 80))))
    assert s.volume == pytest.approx(math.pi * 12.5**2 * 80, rel=VOLUME_RTOL)
    bb = s.bounding_box()
    assert (bb.size.X, bb.size.Y, bb.size.Z) == pytest.approx((25, 25, 80), abs=1e-3)


def test_straight_cuboid_matches_analytic_volume_and_axes():
    s = build_part(cuboid(width=30, height=12, points=((0, 0, 0), (0, 0, 50))))
    assert s.volume == pytest.approx(30 * 12 * 50, rel=VOLUME_RTOL)
    bb = s.bounding_box()
    # width runs along the in-plane normal (X here), height along the plane normal (Y).
    assert (bb.size.X, bb.size.Y, bb.size.Z) == pytest.approx((30, 12, 50), abs=1e-6)
    assert len(s.faces()) == 6


def test_rotated_rectangle_angle():
    s = build_part(cuboid(width=30, height=12, angle_deg=90, points=((0, 0, 0), (0, 0, 50))))
    bb = s.bounding_box()
    assert (bb.size.X, bb.size.Y) == pytest.approx((12, 30), abs=1e-6)


def test_linear_taper_is_a_frustum():
    r, h = 20.0, 60.0
    s = build_part(cylinder(radius=r, points=((0, 0, 0), (0, 0, h)), scales=(1.0, 0.25)))
    r2 = 0.25 * r
    assert s.volume == pytest.approx(math.pi * h / 3 * (r * r + r * r2 + r2 * r2), rel=VOLUME_RTOL)


def test_many_frames_follow_the_scale_law():
    # 200 frames of a linear law: the same frustum as two frames.
    s = build_part(cylinder(radius=20, points=((0, 0, 0), (0, 0, 60)), scales=np.linspace(1, 0.25, 200)))
    assert s.volume == pytest.approx(math.pi * 60 / 3 * (400 + 100 + 25), rel=VOLUME_RTOL)


def test_curved_tube_volume_by_pappus():
    part = cylinder(radius=4, points=arc_points(60, 120), curve=CurveKind.SPLINE)
    s = build_part(part)
    length = trajectory_edge(part).length
    assert length == pytest.approx(60 * math.radians(120), rel=1e-3)
    assert s.volume == pytest.approx(math.pi * 16 * length, rel=VOLUME_RTOL)
    assert s.is_valid


def test_rectangle_does_not_twist_along_a_curved_path():
    part = cuboid(width=10, height=6, points=arc_points(80, 90), curve=CurveKind.SPLINE)
    s = build_part(part)
    assert s.volume == pytest.approx(10 * 6 * trajectory_edge(part).length, rel=VOLUME_RTOL)
    # The height edges of every cross-section stay parallel to the plane normal (Y), so
    # the solid's Y extent is exactly the height all along the bend.
    assert s.bounding_box().size.Y == pytest.approx(6, abs=1e-6)
    end = max(s.faces(), key=lambda f: f.center().Z + f.center().X if f.geom_type == "PLANE" else -1e9)
    ys = sorted(v.Y for v in end.vertices())
    assert ys == pytest.approx([-3, -3, 3, 3], abs=1e-6)


def test_strong_taper_and_long_curved_path_with_200_frames():
    pts = [(0, 0, 0), (0, 0, 300), (150, 0, 500), (400, 0, 550)]
    part = cylinder(radius=30, points=pts, curve=CurveKind.SPLINE, scales=np.geomspace(1, 0.05, 200))
    s = build_part(part)
    assert s.is_valid and s.volume > 0


@pytest.mark.parametrize("scale", [0.05, 1.0, 40.0])
def test_parts_from_one_millimetre_to_two_metres(scale):
    # 1 mm long pins to 2 m long bars.
    length = 50 * scale
    s = build_part(cylinder(radius=5 * scale, points=((0, 0, 0), (0, 0, length))))
    assert s.volume == pytest.approx(math.pi * (5 * scale) ** 2 * length, rel=VOLUME_RTOL)
    c = build_part(
        cuboid(width=10 * scale, height=4 * scale, points=arc_points(30 * scale, 60), curve=CurveKind.SPLINE)
    )
    assert c.is_valid


def test_tilted_plane():
    n = np.array([1.0, 1.0, 0.3]) / np.linalg.norm([1.0, 1.0, 0.3])
    u = np.cross(n, [0, 0, 1.0])
    u /= np.linalg.norm(u)
    pts = [tuple(u * t + np.array([0, 0, 1.0]) * (0.002 * t * t)) for t in np.linspace(0, 100, 6)]
    pts = [tuple(p - n * np.dot(p, n)) for p in np.array(pts)]
    part = cylinder(radius=3, points=pts, curve=CurveKind.SPLINE, plane=TrajectoryPlane((0.0, 0.0, 0.0), tuple(n)))
    g = graph(part)
    assert build_part(g.parts[0]).is_valid


def test_bend_tighter_than_the_profile_is_refused():
    part = cylinder(radius=15, points=arc_points(10, 90), curve=CurveKind.SPLINE)
    with pytest.raises(PartGraphError, match=r"body_0\.trajectory: bends to a radius .* would self-intersect"):
        build_part(part)


def test_path_running_back_into_its_tube_is_refused():
    pts = [(0, 0, 0), (0, 0, 100), (50, 0, 150), (100, 0, 100), (50, 0, 50), (-30, 0, 50)]
    part = cylinder(radius=6, points=pts, curve=CurveKind.SPLINE)
    with pytest.raises(PartGraphError, match=r"passes within .* of itself"):
        build_part(part)


def test_scale_law_overshooting_to_zero_is_refused():
    part = cylinder(radius=5, points=((0, 0, 0), (0, 0, 100)), scales=(1, 1, 1, 0.01, 1, 1, 1, 0.01, 1))
    with pytest.raises(PartGraphError, match=r"body_0\.scales: the smooth scale law"):
        build_part(part)
