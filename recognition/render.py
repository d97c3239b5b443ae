"""A vectorized z-buffer rasterizer in numpy: triangle meshes seen through a pinhole camera.

Chosen over pyrender/OSMesa, VTK offscreen or Blender because it needs nothing beyond
numpy, runs headless on any CPU, is deterministic to the bit, and gives the exact ground
truth the data engine needs (per-pixel depth, triangle id and barycentrics, so masks,
normals, edges and texture coordinates come from the same pass as the image).

Conventions follow the part graph's camera: OpenCV axes (x right, y down, z forward),
intrinsics in pixels, pixel ``(row i, column j)`` centred at ``(j + 0.5, i + 0.5)``.

The core is :func:`rasterize`: every (triangle, pixel-in-its-bounding-box) pair is
tested at once with edge functions, and the nearest hit per pixel wins. Back faces are
culled, which is exact for the closed meshes this project renders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Intrinsics", "Raster", "rasterize", "world_to_camera"]

#: Triangles nearer than this to the camera plane (mm) are dropped, not clipped.
NEAR_MM = 1e-3
#: Upper bound on (triangle, pixel) pairs tested in one vectorized batch (memory cap).
BATCH_PAIRS = 2_000_000


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels for an image of ``width`` x ``height``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera for an image ``factor`` times larger (supersampling)."""
        return Intrinsics(
            round(self.width * factor), round(self.height * factor),
            self.fx * factor, self.fy * factor, self.cx * factor, self.cy * factor,
        )


@dataclass(frozen=True)
class Raster:
    """Per-pixel result of :func:`rasterize`, arrays of shape (H, W[, 3]).

    ``depth`` : z in the camera frame (inf where empty); ``face`` : triangle index or -1;
    ``bary`` : perspective-correct barycentric weights of the triangle's three vertices.
    """

    depth: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.face >= 0


def world_to_camera(points: np.ndarray, world_from_camera: np.ndarray) -> np.ndarray:
    """``points`` : (n, 3) world -> (n, 3) camera frame, given the 4x4 camera pose."""
    m = np.asarray(world_from_camera, dtype=float)
    r, t = m[:3, :3], m[:3, 3]
    return (np.asarray(points, dtype=float) - t) @ r


def rasterize(vertices: np.ndarray, faces: np.ndarray, k: Intrinsics) -> Raster:
    """Rasterize ``vertices`` : (n, 3) camera frame, ``faces`` : (m, 3) int."""
    h, w = k.height, k.width
    depth = np.full(h * w, np.inf)
    face_of = np.full(h * w, -1, dtype=np.int64)
    bary = np.zeros((h * w, 3))
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return Raster(depth.reshape(h, w), face_of.reshape(h, w), bary.reshape(h, w, 3))

    tri = v[f]  # (m, 3, 3)
    z = tri[:, :, 2]
    keep = (z > NEAR_MM).all(axis=1)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    keep &= np.einsum("ij,ij->i", normal, tri[:, 0]) < 0  # facing the camera
    ids = np.flatnonzero(keep)
    tri, z = tri[ids], z[ids]
    px = k.fx * tri[:, :, 0] / z + k.cx  # (m, 3) continuous pixel coords
    py = k.fy * tri[:, :, 1] / z + k.cy
    x0 = np.clip(np.floor(px.min(axis=1) - 0.5), 0, w).astype(np.int64)
    x1 = np.clip(np.ceil(px.max(axis=1) - 0.5), -1, w - 1).astype(np.int64)
    y0 = np.clip(np.floor(py.min(axis=1) - 0.5), 0, h).astype(np.int64)
    y1 = np.clip(np.ceil(py.max(axis=1) - 0.5), -1, h - 1).astype(np.int64)
    bw, bh = x1 - x0 + 1, y1 - y0 + 1
    ok = (bw > 0) & (bh > 0)
    area = (px[:, 1] - px[:, 0]) * (py[:, 2] - py[:, 0]) - (px[:, 2] - px[:, 0]) * (py[:, 1] - py[:, 0])
    ok &= np.abs(area) > 1e-12
    sel = np.flatnonzero(ok)
    counts = (bw * bh)[sel]

    # Batches of whole triangles, each under BATCH_PAIRS candidate pixels.
    cum = np.cumsum(counts)
    start = 0
    while start < len(sel):
        done = int(cum[start - 1]) if start else 0
        stop = max(start + 1, int(np.searchsorted(cum, done + BATCH_PAIRS, side="right")))
        t, c = sel[start:stop], counts[start:stop]
        start = stop
        owner = np.repeat(np.arange(len(t)), c)
        local = np.arange(c.sum()) - np.repeat(np.cumsum(c) - c, c)
        ti = t[owner]
        qx = x0[ti] + local % bw[ti]
        qy = y0[ti] + local // bw[ti]
        sx, sy = qx + 0.5, qy + 0.5
        ax, ay = px[ti], py[ti]
        # Barycentrics from edge functions, normalised by the signed area.
        l0 = ((ax[:, 1] - sx) * (ay[:, 2] - sy) - (ax[:, 2] - sx) * (ay[:, 1] - sy)) / area[ti]
        l1 = ((ax[:, 2] - sx) * (ay[:, 0] - sy) - (ax[:, 0] - sx) * (ay[:, 2] - sy)) / area[ti]
        l2 = 1.0 - l0 - l1
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        if not inside.any():
            continue
        ti, l0, l1, l2 = ti[inside], l0[inside], l1[inside], l2[inside]
        pix = qy[inside] * w + qx[inside]
        zt = z[ti]
        inv = l0 / zt[:, 0] + l1 / zt[:, 1] + l2 / zt[:, 2]
        d = 1.0 / inv
        # Nearest per pixel: sort by (pixel, depth), keep the first of each pixel, then
        # merge with what earlier batches left.
        order = np.lexsort((d, pix))
        pix, d = pix[order], d[order]
        first = np.concatenate([[True], pix[1:] != pix[:-1]])
        pix, d = pix[first], d[first]
        win = d < depth[pix]
        pix, d = pix[win], d[win]
        o = order[first][win]
        depth[pix] = d
        face_of[pix] = ids[ti[o]]
        pc = np.column_stack([l0[o] / zt[o, 0], l1[o] / zt[o, 1], l2[o] / zt[o, 2]]) * d[:, None]
        bary[pix] = pc
    return Raster(depth.reshape(h, w), face_of.reshape(h, w), bary.reshape(h, w, 3))
