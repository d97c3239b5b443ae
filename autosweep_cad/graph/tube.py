"""A part's surface as a closed triangle mesh, straight from its sweep definition.

:func:`mesh_part` tessellates a swept part: rings of the profile at stations along the
evaluated axis (:mod:`autosweep_cad.graph.axis`), placed in the same frame and scaled by
the same law that :mod:`autosweep_cad.solids.build` hands OpenCascade, joined by quads and
closed by two caps. Watertight by construction and a few milliseconds per part.
OpenCascade's mesher needs 0.5-2 s on the high-degree B-spline faces of a curved sweep,
and turning its surface-deflection control off to speed it up loses 8% of the volume.

It needs no solid, so the renderer, the modeling stage's silhouettes and the exporters
share it; :func:`autosweep_cad.solids.mesh.mesh_solid` triangulates any B-rep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from autosweep_cad import tolerances as tol
from autosweep_cad.graph.axis import sweep_path
from autosweep_cad.graph.model import Circle, Part

__all__ = ["Region", "TriMesh", "mesh_part", "tube_faces"]


class Region(IntEnum):
    """Which surface of a swept part a triangle belongs to."""

    SIDE = 0
    START_CAP = 1  #: the profile at the trajectory's first point
    END_CAP = 2  #: the profile at its last point


@dataclass(frozen=True)
class TriMesh:
    """``vertices`` : (n, 3) float mm, ``faces`` : (m, 3) int, counter-clockwise outward.

    Sweeps also carry ``regions`` : (m,) :class:`Region` per face and ``coords`` : (n, 3)
    per vertex, ``(s, cos a, sin a)``: ``s`` the arc-length fraction along the axis and
    ``a`` the angle around it (the perimeter fraction for a rectangle, times 2 pi). The
    angle is stored as a point on the unit circle so it interpolates without a seam.
    """

    vertices: np.ndarray
    faces: np.ndarray
    regions: np.ndarray | None = None
    coords: np.ndarray | None = None

    def volume(self) -> float:
        v = self.vertices[self.faces]
        return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)

    def open_edges(self) -> int:
        """Edges not shared by exactly one face in each direction (0 for a closed mesh)."""
        e = np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]])
        fwd = {tuple(x) for x in e.tolist()}
        return sum(1 for a, b in fwd if (b, a) not in fwd) + (len(e) - len(fwd))


def _chord_angle(deflection: float, radius: float) -> float:
    """Largest angle a chord may span on a circle of ``radius`` within ``deflection``."""
    if radius <= deflection:
        return math.pi / 2
    return min(tol.MESH_ANGULAR_RAD, 2.0 * math.acos(1.0 - deflection / radius))


def mesh_part(part: Part, deflection: float | None = None) -> TriMesh:
    """Tessellate one part from its sweep definition (see the module docstring).

    Stations along the path are placed where the tangent has turned, or the scale law
    has left its chord, by as much as the deflection and angle allow.
    """
    swept = sweep_path(part)
    path, scale = swept.samples, swept.scale
    extent = part.profile.half_extent_in_plane() * scale
    if deflection is None:
        span = np.ptp(path.points, axis=0)
        diag = float(np.linalg.norm(span) + 2 * extent.max())
        deflection = float(
            np.clip(tol.MESH_DEFLECTION_REL * diag, tol.MESH_DEFLECTION_MIN_MM, tol.MESH_DEFLECTION_MAX_MM)
        )

    # Profile outline in the (in-plane normal, plane normal) coordinates of a frame.
    prof = part.profile
    if isinstance(prof, Circle):
        r = prof.radius * float(scale.max())
        m = int(np.clip(math.ceil(2 * math.pi / _chord_angle(deflection, r)), 12, 720))
        t = 2 * math.pi * np.arange(m) / m
        outline = prof.radius * np.column_stack([np.cos(t), np.sin(t)])
        around = t
    else:
        a = math.radians(prof.angle_deg)
        corners = 0.5 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [prof.width, prof.height]
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        outline = corners @ rot.T
        edge_len = np.array([prof.width, prof.height, prof.width, prof.height])
        around = 2 * math.pi * np.concatenate([[0.0], np.cumsum(edge_len)[:-1]]) / edge_len.sum()

    stations = _stations(path, extent, deflection)
    binormal = np.asarray(part.trajectory.plane.normal, dtype=float)
    centres = path.points[stations]
    tangents = path.tangents[stations]
    normals = np.cross(binormal, tangents)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    k, m = len(stations), len(outline)
    rings = centres[:, None, :] + scale[stations, None, None] * (
        outline[None, :, 0, None] * normals[:, None, :] + outline[None, :, 1, None] * binormal[None, None, :]
    )
    vertices = np.concatenate([rings.reshape(-1, 3), centres[[0, -1]]])
    faces = tube_faces(k, m)
    n_side = 2 * (k - 1) * m
    regions = np.concatenate([np.full(n_side, Region.SIDE), np.full(m, Region.START_CAP), np.full(m, Region.END_CAP)])
    frac = path.arclength[stations] / path.arclength[-1]
    coords = np.column_stack(
        [
            np.repeat(frac, m),
            np.tile(np.cos(around), k),
            np.tile(np.sin(around), k),
        ]
    )
    coords = np.concatenate([coords, [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]])
    mesh = TriMesh(vertices, faces, regions.astype(np.int8), coords)
    if mesh.volume() < 0:  # the outline's winding against the tangent decides; fix it once
        mesh = TriMesh(vertices, faces[:, [0, 2, 1]], mesh.regions, coords)
    return mesh


def tube_faces(k: int, m: int) -> np.ndarray:
    """Triangles of ``k`` rings of ``m`` vertices (ring-major, indices 0..k*m-1) closed by
    two fans around the centre vertices ``k*m`` (start) and ``k*m + 1`` (end).

    Order: the 2 (k - 1) m side triangles, then m start-cap and m end-cap triangles.
    """
    idx = np.arange(k * m).reshape(k, m)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    c, d = idx[1:], np.roll(idx[1:], -1, axis=1)
    side = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    cap0 = np.column_stack([np.full(m, k * m), np.roll(idx[0], -1), idx[0]])
    cap1 = np.column_stack([np.full(m, k * m + 1), idx[-1], np.roll(idx[-1], -1)])
    return np.concatenate([side, cap0, cap1])


def _stations(path, extent: np.ndarray, deflection: float) -> np.ndarray:
    """Indices of path samples to put rings at (always the first and the last).

    Greedy from the start: the next station is the farthest sample that the tangent
    reaches within the chord angle the outer side of the tube allows (curvature radius
    plus profile half-size), and before which the profile size stays within the
    deflection of its chord.
    """
    n = len(path.params)
    dots = np.clip(np.einsum("ij,ij->i", path.tangents[:-1], path.tangents[1:]), -1.0, 1.0)
    turn = np.concatenate([[0.0], np.cumsum(np.arccos(dots))])
    outer = 1.0 / np.maximum(path.curvature, 1e-12) + extent
    allowed = np.minimum(tol.MESH_ANGULAR_RAD, 2.0 * np.arccos(np.clip(1.0 - deflection / outer, -1.0, 1.0)))

    def law_ok(i: int, j: int) -> bool:
        u = (path.arclength[i : j + 1] - path.arclength[i]) / (path.arclength[j] - path.arclength[i])
        chord = extent[i] + u * (extent[j] - extent[i])
        return bool(np.abs(extent[i : j + 1] - chord).max() <= deflection)

    chosen = [0]
    i = 0
    while i < n - 1:
        j = int(np.searchsorted(turn, turn[i] + allowed[i], side="right")) - 1
        j = min(max(j, i + 1), n - 1)
        window_allowed = float(allowed[i : j + 1].min())
        j = min(max(int(np.searchsorted(turn, turn[i] + window_allowed, side="right")) - 1, i + 1), n - 1)
        while j > i + 1 and not law_ok(i, j):
            j = i + max(1, (j - i) // 2)
        chosen.append(j)
        i = j
    return np.asarray(chosen)
