"""B-rep solids -> closed triangle meshes, for shapes that are not a single sweep.

:func:`mesh_solid` triangulates any B-rep with OpenCascade (fused or shelled prints);
face triangulations are welded at shared edges. A single swept part is meshed from its
definition instead, by :func:`autosweep_cad.graph.tube.mesh_part`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from autosweep_cad import tolerances as tol
from autosweep_cad.errors import ExportError
from autosweep_cad.graph.tube import TriMesh

if TYPE_CHECKING:
    from build123d import Solid

__all__ = ["deflection_for", "mesh_solid"]


def deflection_for(solid: Solid) -> float:
    """Linear mesh deflection for a solid: relative to its size, clamped (tolerances.py)."""
    bb = solid.bounding_box()
    diag = float(np.linalg.norm([bb.size.X, bb.size.Y, bb.size.Z]))
    return float(np.clip(tol.MESH_DEFLECTION_REL * diag, tol.MESH_DEFLECTION_MIN_MM, tol.MESH_DEFLECTION_MAX_MM))


def mesh_solid(solid: Solid, name: str, deflection: float | None = None) -> TriMesh:
    """Triangulate ``solid`` into one merged, closed mesh."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.IMeshTools import IMeshTools_Parameters
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    lin = deflection_for(solid) if deflection is None else deflection
    params = IMeshTools_Parameters()
    params.Deflection = lin
    params.Angle = tol.MESH_ANGULAR_RAD
    params.ControlSurfaceDeflection = True
    params.InParallel = False
    BRepMesh_IncrementalMesh(solid.wrapped, params)
    verts, faces, offset = [], [], 0
    explorer = TopExp_Explorer(solid.wrapped, TopAbs_FACE)
    while explorer.More():
        face = TopoDS.Face_s(explorer.Current())
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(face, loc)
        if tri is None:
            raise ExportError(name, "OpenCascade produced no triangulation for a face")
        trsf = loc.Transformation()
        nodes = np.empty((tri.NbNodes(), 3))
        for i in range(1, tri.NbNodes() + 1):
            p = tri.Node(i).Transformed(trsf)
            nodes[i - 1] = (p.X(), p.Y(), p.Z())
        tris = np.empty((tri.NbTriangles(), 3), dtype=np.int64)
        for i in range(1, tri.NbTriangles() + 1):
            tris[i - 1] = tri.Triangle(i).Get()
        tris -= 1
        if face.Orientation() == TopAbs_REVERSED:
            tris = tris[:, [0, 2, 1]]
        verts.append(nodes)
        faces.append(tris + offset)
        offset += len(nodes)
        explorer.Next()
    if not verts:
        raise ExportError(name, "the solid has no faces to mesh")
    return _merge(np.concatenate(verts), np.concatenate(faces), lin * tol.MESH_MERGE_REL)


def _merge(vertices: np.ndarray, faces: np.ndarray, radius: float) -> TriMesh:
    """Weld vertices closer than ``radius`` and drop triangles that collapse."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(vertices).query_pairs(radius, output_type="ndarray")
    n = len(vertices)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    # One representative (the first member) per welded cluster.
    order = np.argsort(label, kind="stable")
    first = order[np.concatenate([[True], np.diff(label[order]) != 0])]
    new_vertices = vertices[first]
    new_faces = label[faces]
    keep = (
        (new_faces[:, 0] != new_faces[:, 1])
        & (new_faces[:, 1] != new_faces[:, 2])
        & (new_faces[:, 0] != new_faces[:, 2])
    )
    return TriMesh(new_vertices, new_faces[keep])
