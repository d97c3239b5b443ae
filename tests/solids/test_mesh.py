"""The sweep mesher against the B-rep it stands for."""

from __future__ import annotations

import numpy as np
import pytest

from autosweep_cad.graph import CurveKind
from autosweep_cad.graph.tube import mesh_part
from autosweep_cad.solids.build import build_part
from autosweep_cad.solids.mesh import mesh_solid
from tests.helpers import arc_points, cuboid, cylinder

CASES = {
    "straight_cylinder": cylinder(radius=10, points=((0, 0, 0), (0, 0, 80))),
    "curved_taper": cylinder(
        radius=8,
        points=[(0, 0, 0), (0, 0, 60), (30, 0, 100), (80, 0, 110)],
        curve=CurveKind.SPLINE,
        scales=np.linspace(1, 0.4, 30),
    ),
    "curved_cuboid": cuboid(
        width=14, height=6, angle_deg=20, points=arc_points(70, 100), curve=CurveKind.SPLINE, scales=(1.0, 1.3, 0.9)
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_mesh_is_closed_and_matches_the_solid(name):
    part = CASES[name]
    solid = build_part(part)
    mesh = mesh_part(part)
    assert mesh.open_edges() == 0
    # Inscribed polygons lose a little volume; 0.5% is the angular tolerance's bound.
    assert mesh.volume() == pytest.approx(solid.volume, rel=0.005)
    assert mesh.volume() <= solid.volume * (1 + 1e-6)


@pytest.mark.parametrize("name", sorted(CASES))
def test_mesh_vertices_lie_on_the_brep_surface(name):
    """Same frame, same scale law as the kernel's sweep: every ring vertex is on the B-rep."""
    from build123d import Vertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape

    part = CASES[name]
    solid = build_part(part)
    mesh = mesh_part(part)
    rng = np.random.default_rng(0)
    shell = solid.shells()[0].wrapped
    picks = rng.choice(len(mesh.vertices) - 2, size=40, replace=False)  # ring vertices, not cap centres
    size = float(np.ptp(mesh.vertices, axis=0).max())
    for v in mesh.vertices[picks]:
        dist = BRepExtrema_DistShapeShape(Vertex(*v).wrapped, shell)
        assert dist.Value() < 1e-4 * size, (name, v, dist.Value())


def test_occ_mesher_welds_faces_into_a_closed_mesh():
    solid = build_part(CASES["curved_cuboid"])
    mesh = mesh_solid(solid, "curved_cuboid")
    assert mesh.open_edges() == 0
    assert mesh.volume() == pytest.approx(solid.volume, rel=0.01)
