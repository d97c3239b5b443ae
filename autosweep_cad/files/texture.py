"""Texture from the photo: each part's visible side projected, mirrored to its hidden side.

This is the paper's texturing. The photo is the texture image, and the texture
coordinates of a vertex are where the recovered camera sees it:

* A vertex that faces the camera and is not hidden behind another part (a depth buffer
  of every part, rendered here at the photo's size) takes its own projection.
* A vertex on the far side takes the projection of its mirror image on the near side:
  the point of the same ring reflected across the plane through the axis that faces
  the camera (for a rectangle, across its sides that face away), so the back of a mug
  shows the front's pattern. Where that point, or a front vertex itself, is hidden
  behind another part (the body behind a handle), the point with left and right
  swapped is used instead when the camera sees it.

The meshes are those of :func:`autosweep_cad.graph.tube.mesh_part` (rings of the profile,
ring-major, then two cap centres), so every ring vertex knows its ring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from autosweep_cad.graph import Camera, Circle, PartGraph
from autosweep_cad.graph.tube import TriMesh

__all__ = ["PartTexture", "project", "project_photo"]

#: Rings per part at least, for texturing: the photo is mapped per vertex, so a straight
#: part's two rings would stretch one projection over its whole length.
MIN_RINGS = 64
#: A vertex counts as unoccluded when it lies within this fraction of the model's size
#: behind the nearest surface the depth buffer saw.
DEPTH_SLACK_REL = 5e-3
#: Samples per triangle edge at most, in :func:`depth_buffer`.
MAX_STEPS = 256
#: Samples splatted per batch by :func:`depth_buffer`: few enough that the batch's work
#: arrays stay in the CPU's cache (all of a triangle group's samples at once were several
#: times slower).
SPLAT_BATCH = 1 << 15


@dataclass(frozen=True)
class PartTexture:
    """A part's mesh with texture coordinates into ``image``.

    ``vertices`` : (n, 3), ``faces`` : (m, 3), ``uv`` : (n, 2) in [0, 1] with v up (as
    trimesh writes glTF), ``visible`` : (n,) bool (seen directly), ``image`` : (h, w, 3) uint8.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    visible: np.ndarray
    image: np.ndarray


def _camera_matrices(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    wfc = np.asarray(camera.world_from_camera, dtype=float)
    cfw = np.linalg.inv(wfc)
    k = np.array([[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy], [0, 0, 1.0]])
    return cfw, k, wfc[:3, 3]


def project(camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (n, 3) -> pixel coordinates (n, 2) and camera depth (n,)."""
    cfw, k, _ = _camera_matrices(camera)
    pc = points @ cfw[:3, :3].T + cfw[:3, 3]
    z = pc[:, 2]
    px = pc @ k.T
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = px[:, :2] / z[:, None]
    return xy, z


def depth_buffer(camera: Camera, meshes: Sequence[TriMesh]) -> np.ndarray:
    """Nearest depth per pixel of every triangle, by splatting barycentric samples.

    Each triangle is sampled at a density of about two points per pixel edge, so the
    buffer has no holes inside a triangle. Pixels nothing covers hold +inf.
    """
    return _splat(camera.height, camera.width, [(*project(camera, m.vertices), m.faces) for m in meshes])


def _splat(h: int, w: int, projected: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> np.ndarray:
    """:func:`depth_buffer` of meshes already projected: ``(xy (n, 2), z (n,), faces (m, 3))``
    each."""
    buf = np.full(h * w + 1, np.inf)  # the last cell takes the samples outside the image
    # Work arrays for one batch, reused: a triangle's samples at least.
    cap = max(SPLAT_BATCH, (MAX_STEPS + 1) * (MAX_STEPS + 2) // 2)
    pts_work, index_work, cell_work = np.empty((cap, 2)), np.empty(cap), np.empty(cap, dtype=np.intp)
    for xy, z, faces in projected:
        tri_xy, tri_z = xy[faces], z[faces]
        front = (tri_z[:, 0] > 0) & (tri_z[:, 1] > 0) & (tri_z[:, 2] > 0)
        tri_xy, tri_z = tri_xy[front], tri_z[front]
        # The longest edge in pixels, and the box round the corners (reductions over
        # a short axis written out: several times faster, and the same numbers).
        a, b, c = tri_xy[:, 0], tri_xy[:, 1], tri_xy[:, 2]
        edge = np.maximum(np.maximum(_length(a - c), _length(b - a)), _length(c - b))
        steps = np.clip(np.ceil(2 * edge).astype(int), 1, MAX_STEPS)
        # A triangle whose corners lie a pixel inside the image has all its samples in it
        # (a sample is a convex combination of the corners, off by rounding only).
        lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
        inside = (lo[:, 0] >= 1) & (lo[:, 1] >= 1) & (hi[:, 0] < w - 1) & (hi[:, 1] < h - 1)
        for k in np.unique(steps).tolist():
            sel = np.flatnonzero(steps == k)
            bary = _lattice(k)
            # The depths in one product over the whole group: BLAS rounds an entry in the
            # last bit differently by where it falls in the product, and a group at once
            # gives the buffer of one pass over the group, to the bit.
            dep = tri_z[sel] @ bary.T  # (n, p)
            per = max(1, SPLAT_BATCH // len(bary))
            for start in range(0, len(sel), per):
                t = sel[start : start + per]
                n = len(t) * len(bary)
                pts, index, cell = pts_work[:n], index_work[:n], cell_work[:n]
                # Batched products (BLAS), one per triangle: einsum took most of the
                # export's time here.
                np.matmul(bary, tri_xy[t], out=pts.reshape(len(t), len(bary), 2))
                np.floor(pts, out=pts)
                col, row = pts[:, 0], pts[:, 1]
                np.multiply(row, w, out=index)
                index += col  # y * w + x, exact: whole numbers far below 2**53
                if not inside[t].all():
                    index[(col < 0) | (col >= w) | (row < 0) | (row >= h)] = h * w
                np.copyto(cell, index, casting="unsafe")
                np.minimum.at(buf, cell, dep[start : start + per].reshape(-1))
    return buf[: h * w].reshape(h, w)


def _lattice(k: int) -> np.ndarray:
    """(p, 3) barycentric weights of the samples ``(i / k, j / k)``, ``i + j <= k``, ``i``
    major: ``(1 - a - b, a, b)``."""
    step = np.arange(k + 1) / k  # i / k and j / k, each divided once
    run = np.arange(k + 1, 0, -1)  # the samples of each i
    j = np.arange(len(step) * (k + 2) // 2) - np.repeat(np.cumsum(run) - run, run)
    out = np.empty((len(j), 3))
    out[:, 1] = np.repeat(step, run)
    out[:, 2] = step[j]
    out[:, 0] = 1 - out[:, 1] - out[:, 2]
    return out


def _length(d: np.ndarray) -> np.ndarray:
    """Lengths of the vectors ``d`` : (n, 2), as ``np.linalg.norm(d, axis=1)`` gives them."""
    x, y = d[:, 0], d[:, 1]
    return np.sqrt(x * x + y * y)


def _vertex_normals(mesh: TriMesh) -> np.ndarray:
    v = mesh.vertices[mesh.faces]
    fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    # Each vertex sums its faces' normals in the order np.add.at over the three corner
    # columns would: bincount adds its weights in input order too, and is much faster.
    corner = mesh.faces.T.ravel()
    n_v = len(mesh.vertices)
    out = np.column_stack([np.bincount(corner, weights=np.tile(fn[:, d], 3), minlength=n_v) for d in range(3)])
    n = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.maximum(n, 1e-300)


def _rings(mesh: TriMesh) -> tuple[int, int]:
    """(k rings, m vertices per ring) of a sweep mesh."""
    assert mesh.coords is not None, "a sweep mesh carries coords"
    m = int(np.count_nonzero(mesh.coords[:-2, 0] == mesh.coords[0, 0]))
    k = (len(mesh.vertices) - 2) // m
    return k, m


def densify(mesh: TriMesh, rings: int = MIN_RINGS) -> TriMesh:
    """Insert rings between a sweep mesh's rings (linearly, on the mesh's own quads) so
    that no ring step exceeds 1/``rings`` of the length."""
    from autosweep_cad.graph.tube import Region, tube_faces

    assert mesh.coords is not None, "a sweep mesh carries coords"
    k, m = _rings(mesh)
    grid = mesh.vertices[: k * m].reshape(k, m, 3)
    frac = mesh.coords[: k * m : m, 0]
    t = np.unique(np.concatenate([frac, np.linspace(0.0, 1.0, rings + 1)]))
    j = np.clip(np.searchsorted(frac, t, side="right") - 1, 0, k - 2)
    w = ((t - frac[j]) / (frac[j + 1] - frac[j]))[:, None, None]
    dense = (1 - w) * grid[j] + w * grid[j + 1]
    kk = len(t)
    vertices = np.concatenate([dense.reshape(-1, 3), mesh.vertices[k * m :]])
    faces = tube_faces(kk, m)
    if mesh.volume() * TriMesh(vertices, faces).volume() < 0:
        faces = faces[:, [0, 2, 1]]
    around = mesh.coords[:m, 1:]
    coords = np.concatenate(
        [np.column_stack([np.repeat(t, m), np.tile(around[:, 0], kk), np.tile(around[:, 1], kk)]), mesh.coords[k * m :]]
    )
    n_side = 2 * (kk - 1) * m
    regions = np.concatenate([np.full(n_side, Region.SIDE), np.full(m, Region.START_CAP), np.full(m, Region.END_CAP)])
    return TriMesh(vertices, faces, regions.astype(np.int8), coords)


def _mirrored(mesh: TriMesh, part, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two reflections of every ring vertex (cap centres stay):

    * to the camera's side of its ring (the back mirrored onto the front);
    * that point reflected again across the line of sight through the axis (left and
      right swapped), for where the first is hidden behind another part.
    """
    k, m = _rings(mesh)
    rings = mesh.vertices[: k * m].reshape(k, m, 3)
    centres = rings.mean(axis=1)  # circle: even angles; rectangle: its four corners
    tangents = np.gradient(centres, axis=0)  # a sweep mesh has at least two rings
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-300)
    binormal = np.asarray(part.trajectory.plane.normal, dtype=float)
    normals = np.cross(binormal, tangents)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    view = eye - centres
    view -= np.einsum("ij,ij->i", view, tangents)[:, None] * tangents
    view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-300)
    off = rings - centres[:, None, :]
    if isinstance(part.profile, Circle):
        d = np.einsum("kmj,kj->km", off, view)
        front = off - 2 * np.where(d < 0, d, 0.0)[:, :, None] * view[:, None, :]
        d = np.einsum("kmj,kj->km", front, view)
        swapped = 2 * d[:, :, None] * view[:, None, :] - front
    else:
        a = math.radians(part.profile.angle_deg)
        ax_w = math.cos(a) * normals + math.sin(a) * binormal  # the width direction
        ax_h = np.cross(tangents, ax_w)
        front = off.copy()
        facing = []
        for ax in (ax_w, ax_h):
            f = np.einsum("kj,kj->k", ax, view)  # how much this side faces the camera
            u = np.einsum("kmj,kj->km", off, ax)
            flip = u * f[:, None] < 0  # on the side of this axis that faces away
            front -= np.where(flip, 2 * u, 0.0)[:, :, None] * ax[:, None, :]
            facing.append(np.abs(f))
        # left-right: flip along the axis that faces the camera least
        side = np.where((facing[0] < facing[1])[:, None], ax_w, ax_h)
        u = np.einsum("kmj,kj->km", front, side)
        swapped = front - 2 * u[:, :, None] * side[:, None, :]
    out1, out2 = mesh.vertices.copy(), mesh.vertices.copy()
    out1[: k * m] = (centres[:, None, :] + front).reshape(-1, 3)
    out2[: k * m] = (centres[:, None, :] + swapped).reshape(-1, 3)
    return out1, out2


def project_photo(graph: PartGraph, meshes: Sequence[tuple[str, TriMesh]], photo: np.ndarray) -> list[PartTexture]:
    """Texture coordinates into ``photo`` for every part mesh (``graph`` needs its camera).

    ``photo`` : (h, w, 3) uint8; its size may differ from the camera's (coordinates are
    fractions of the image).
    """
    camera = graph.camera
    if camera is None:
        raise ValueError("the graph has no camera to project the photo through")
    meshes = [(name, densify(mesh)) for name, mesh in meshes]
    _, _, eye = _camera_matrices(camera)
    projected = [project(camera, m.vertices) for _, m in meshes]
    depth = _splat(camera.height, camera.width, [(xy, z, m.faces) for (xy, z), (_, m) in zip(projected, meshes)])
    allv = np.concatenate([m.vertices for _, m in meshes])
    size = float(np.linalg.norm(np.ptp(allv, axis=0)))
    slack = DEPTH_SLACK_REL * size
    out = []
    for (_, mesh), part, (xy, z) in zip(meshes, graph.parts, projected):
        normals = _vertex_normals(mesh)
        to_eye = eye - mesh.vertices
        cos = np.einsum("ij,ij->i", normals, to_eye) / np.maximum(np.linalg.norm(to_eye, axis=1), 1e-300)
        # A pixel spans z / f mm of surface, and more in depth where the surface slants.
        tol = slack + 2.0 * (z / camera.fx) / np.maximum(cos, 0.1)
        visible = (cos > 0) & _unoccluded(xy, z, depth, tol)
        # Not seen: the mirror image on the camera's side, or, where another part hides
        # that, the same point with left and right swapped if the camera sees it.
        front, swapped = _mirrored(mesh, part, eye)
        fxy, fz = project(camera, front)
        sxy, sz = project(camera, swapped)
        loose = slack + 2.0 * (np.abs(z) / camera.fx) / 0.3
        use_swapped = ~_unoccluded(fxy, fz, depth, loose) & _unoccluded(sxy, sz, depth, loose)
        uvpx = np.where(visible[:, None], xy, np.where(use_swapped[:, None], sxy, fxy))
        uv = np.column_stack([uvpx[:, 0] / camera.width, 1.0 - uvpx[:, 1] / camera.height])
        uv = np.clip(np.nan_to_num(uv, nan=0.5), 0.0, 1.0)
        out.append(
            PartTexture(mesh.vertices, mesh.faces, uv, visible, np.ascontiguousarray(photo[..., :3], dtype=np.uint8))
        )
    return out


def _unoccluded(xy: np.ndarray, z: np.ndarray, depth: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Whether each vertex is within ``tol`` of the nearest surface in its pixel."""
    h, w = depth.shape
    col = np.clip(np.floor(np.nan_to_num(xy[:, 0], nan=-1)).astype(int), -1, w)
    row = np.clip(np.floor(np.nan_to_num(xy[:, 1], nan=-1)).astype(int), -1, h)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h) & (z > 0)
    ok = np.zeros(len(z), dtype=bool)
    ok[inside] = z[inside] <= depth[row[inside], col[inside]] + tol[inside]
    return ok
