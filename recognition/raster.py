"""A vectorized z-buffer rasterizer in numpy: triangle meshes seen through a pinhole camera.

Chosen over pyrender/OSMesa, VTK offscreen or Blender because it needs nothing beyond
numpy, runs headless on any CPU, is deterministic to the bit, and gives the exact ground
truth the data engine needs (per-pixel depth, triangle id and barycentrics, so masks,
normals, edges and texture coordinates come from the same pass as the image).

Conventions follow the part graph's camera: OpenCV axes (x right, y down, z forward),
intrinsics in pixels, pixel ``(row i, column j)`` centred at ``(j + 0.5, i + 0.5)``.

The core is :func:`rasterize`: every (triangle, pixel near it) pair is tested at once
with edge functions, and the nearest hit per pixel wins. Back faces are culled, which is
exact for the closed meshes this project renders.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from autosweep_cad.graph.camera import Intrinsics

__all__ = ["Raster", "rasterize"]

#: Triangles nearer than this to the camera plane (mm) are dropped, not clipped.
NEAR_MM = 1e-3
#: Upper bound on (triangle, pixel) pairs tested in one vectorized batch (memory cap).
BATCH_PAIRS = 2_000_000
_NO_PAIR = np.iinfo(np.int64).max
#: Candidate pixels of a row reach this far (px) beyond the triangle, up and down and to
#: the sides: far more than the rounding of the edge functions that decide.
_ROW_MARGIN = 0.25
#: Rows of a bounding box at least this many pixels wide are narrowed to the triangle.
_NARROW_PX = 4
#: An edge that rises less than this (px) counts as level where a row's span is found.
_LEVEL_PX = 1e-3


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


def rasterize(vertices: np.ndarray, faces: np.ndarray, k: Intrinsics, *, orthographic: bool = False) -> Raster:
    """Rasterize ``vertices`` : (n, 3) camera frame, ``faces`` : (m, 3) int.

    ``orthographic``: project along z with ``fx``/``fy`` in pixels per mm (shadow maps);
    depth then interpolates linearly.
    """
    h, w = k.height, k.width
    depth = np.full(h * w, np.inf)
    face_of = np.full(h * w, -1, dtype=np.int64)
    bary = np.zeros((h * w, 3))
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return Raster(depth.reshape(h, w), face_of.reshape(h, w), bary.reshape(h, w, 3))

    tri = v[f]  # (m, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    if orthographic:
        facing = normal[:, 2] < 0
    else:
        facing = np.einsum("ij,ij->i", normal, tri[:, 0]) < 0  # same for any vertex of the plane
    z = tri[:, :, 2]
    front = z > NEAR_MM
    whole = facing & front.all(axis=1)
    ids = np.flatnonzero(whole)
    tri = tri[ids]
    # ``sub`` maps a rasterized triangle's barycentrics to its source face's: identity,
    # except for the pieces of faces clipped at the near plane.
    sub = np.broadcast_to(np.eye(3), (len(ids), 3, 3))
    n_whole = len(ids)  # the pieces of clipped faces come after the whole ones
    straddle = np.flatnonzero(facing & front.any(axis=1) & ~front.all(axis=1))
    if len(straddle):
        ctri, csub, cids = _clip_near(v[f[straddle]], straddle)
        tri = np.concatenate([tri, ctri])
        sub = np.concatenate([sub, csub])
        ids = np.concatenate([ids, cids])
    z = tri[:, :, 2]
    w_ = np.ones_like(z) if orthographic else z  # perspective divide
    px = k.fx * tri[:, :, 0] / w_ + k.cx  # (m, 3) continuous pixel coords
    py = k.fy * tri[:, :, 1] / w_ + k.cy
    x0 = np.clip(np.floor(px.min(axis=1) - 0.5), 0, w).astype(np.int64)
    x1 = np.clip(np.ceil(px.max(axis=1) - 0.5), -1, w - 1).astype(np.int64)
    y0 = np.clip(np.floor(py.min(axis=1) - 0.5), 0, h).astype(np.int64)
    y1 = np.clip(np.ceil(py.max(axis=1) - 0.5), -1, h - 1).astype(np.int64)
    bw, bh = x1 - x0 + 1, y1 - y0 + 1
    ok = (bw > 0) & (bh > 0)
    area = (px[:, 1] - px[:, 0]) * (py[:, 2] - py[:, 0]) - (px[:, 2] - px[:, 0]) * (py[:, 1] - py[:, 0])
    ok &= np.abs(area) > 1e-12
    sel = np.flatnonzero(ok)

    rows = _candidate_rows(px, py, x0, x1, y0, bh, sel)
    counts = np.add.reduceat(rows.cols, rows.first) if len(sel) else np.zeros(0, dtype=np.int64)

    # Per-triangle columns, contiguous: each pair below takes its triangle's values by
    # np.repeat (rows come in order), cheaper than gathering rows of (m, 3) arrays.
    ax_, ay_ = [np.ascontiguousarray(px[:, i]) for i in range(3)], [np.ascontiguousarray(py[:, i]) for i in range(3)]

    # Per pixel, the nearest depth of a batch and its first pair there; reset after each.
    nearest = np.full(h * w, np.inf)
    first_pair = np.full(h * w, _NO_PAIR, dtype=np.int64)
    # Batches of whole triangles, each under BATCH_PAIRS candidate pixels. A pixel keeps
    # the first triangle at its nearest depth, however the triangles are batched.
    cum = np.cumsum(counts)
    start = 0
    while start < len(sel):
        done = int(cum[start - 1]) if start else 0
        stop = max(start + 1, int(np.searchsorted(cum, done + BATCH_PAIRS, side="right")))
        batch = slice(rows.first[start], rows.first[stop] if stop < len(sel) else len(rows.tri))
        start = stop
        rt, c = rows.tri[batch], rows.cols[batch]
        ti = np.repeat(rt, c)
        qx = np.repeat(rows.x[batch], c) + (np.arange(c.sum()) - np.repeat(np.cumsum(c) - c, c))
        qy = np.repeat(rows.y[batch], c)
        sx, sy = qx + 0.5, qy + 0.5
        ax0, ax1, ax2 = (np.repeat(a[rt], c) for a in ax_)
        ay0, ay1, ay2 = (np.repeat(a[rt], c) for a in ay_)
        at = np.repeat(area[rt], c)
        # Barycentrics from edge functions, normalised by the signed area.
        l0 = ((ax1 - sx) * (ay2 - sy) - (ax2 - sx) * (ay1 - sy)) / at
        l1 = ((ax2 - sx) * (ay0 - sy) - (ax0 - sx) * (ay2 - sy)) / at
        l2 = 1.0 - l0 - l1
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        if not inside.any():
            continue
        ti, l0, l1, l2 = ti[inside], l0[inside], l1[inside], l2[inside]
        pix = qy[inside] * w + qx[inside]
        zt = z[ti]
        if orthographic:
            d = l0 * zt[:, 0] + l1 * zt[:, 1] + l2 * zt[:, 2]
        else:
            d = 1.0 / (l0 / zt[:, 0] + l1 / zt[:, 1] + l2 / zt[:, 2])
        # The nearest per pixel, then merged with what earlier batches left.
        o = _first_nearest(pix, d, nearest, first_pair)
        pix, d = pix[o], d[o]
        win = d < depth[pix]
        pix, d = pix[win], d[win]
        o = o[win]
        depth[pix] = d
        face_of[pix] = ids[ti[o]]
        if orthographic:
            lam = np.column_stack([l0[o], l1[o], l2[o]])
        else:
            lam = np.column_stack([l0[o] / zt[o, 0], l1[o] / zt[o, 1], l2[o] / zt[o, 2]]) * d[:, None]
        # To the source face's barycentrics: the identity for a whole face (adding 0.0
        # is what the product with it does to finite weights, -0.0 becoming 0.0).
        source = lam + 0.0
        piece = np.flatnonzero(ti[o] >= n_whole)
        if len(piece):
            source[piece] = np.einsum("pk,pkj->pj", lam[piece], sub[ti[o][piece]])
        bary[pix] = source
    return Raster(depth.reshape(h, w), face_of.reshape(h, w), bary.reshape(h, w, 3))


class _Rows(NamedTuple):
    """The rows of candidate pixels, triangle by triangle in order, each (r,) int: the
    triangle ``tri``, its pixel row ``y``, first column ``x`` and number of columns
    ``cols`` (0: none); ``first`` : (t,) each triangle's first row."""

    tri: np.ndarray
    y: np.ndarray
    x: np.ndarray
    cols: np.ndarray
    first: np.ndarray


def _candidate_rows(
    px: np.ndarray, py: np.ndarray, x0: np.ndarray, x1: np.ndarray, y0: np.ndarray, bh: np.ndarray, sel: np.ndarray
) -> _Rows:
    """Candidate pixels of the triangles ``sel``, row by row: in each row of a triangle's
    bounding box (``x0``..``x1``, ``bh`` rows from ``y0``), the columns within
    ``_ROW_MARGIN`` of where the triangle crosses the row (a long thin triangle covers a
    small part of its box). The edge functions decide; a pixel centre they count in lies
    far closer to the triangle than that, so the candidates hold every one of them."""
    rows_of = bh[sel]
    tri = np.repeat(sel, rows_of)
    first = np.cumsum(rows_of) - rows_of
    y = np.repeat(y0[sel], rows_of) + (np.arange(len(tri)) - np.repeat(first, rows_of))
    x, x_last = x0[tri], x1[tri]  # the whole row of the box, unless narrowed
    wide = np.flatnonzero(x_last - x >= _NARROW_PX)
    if len(wide):
        yc, tw = y[wide] + 0.5, tri[wide]
        lo, hi = _row_spans(px[tw], py[tw], yc - _ROW_MARGIN, yc + _ROW_MARGIN)
        col0 = np.maximum(x[wide], np.ceil(lo - _ROW_MARGIN - 0.5))  # centre >= lo - margin
        col1 = np.minimum(x_last[wide], np.floor(hi + _ROW_MARGIN - 0.5))  # centre <= hi + margin
        missed = col1 < col0  # also where the band misses the triangle (lo = inf)
        x[wide] = np.where(missed, 0, col0)
        x_last[wide] = np.where(missed, -1, col1)
    return _Rows(tri, y, x, x_last - x + 1, first)


def _first_nearest(pix: np.ndarray, d: np.ndarray, nearest: np.ndarray, first_pair: np.ndarray) -> np.ndarray:
    """Indices of the pairs that win their pixel ``pix`` : (p,): the nearest ``d`` : (p,),
    the first of those at that depth (as a stable sort by pixel and depth picks). Scatters,
    not a sort; fmin ignores NaN as the sort put it last. ``nearest`` and ``first_pair`` :
    (h * w,) scratch, +inf and ``_NO_PAIR``, and left so."""
    np.fmin.at(nearest, pix, d)
    cand = np.flatnonzero(d == nearest[pix])
    np.minimum.at(first_pair, pix[cand], cand)
    won = cand[first_pair[pix[cand]] == cand]
    nearest[pix] = np.inf
    first_pair[pix[won]] = _NO_PAIR
    return won


def _row_spans(px: np.ndarray, py: np.ndarray, y_lo: np.ndarray, y_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The x extent (lo, hi) of each triangle ``px``, ``py`` : (r, 3) within the band
    ``y_lo <= y <= y_hi`` : (r,), or a little more; (inf, -inf) where the band misses it.

    The part of a triangle in a band is a convex polygon: its corners are the triangle's
    corners in the band and the points where its edges cross the band's two lines. A
    corner just outside the band counts too: where an edge is almost level, where it
    crosses a line is ill-conditioned, and both its ends stand in for it."""
    slack = _LEVEL_PX
    corner_in = (py >= (y_lo - slack)[:, None]) & (py <= (y_hi + slack)[:, None])
    lo = np.where(corner_in, px, np.inf).min(axis=1)
    hi = np.where(corner_in, px, -np.inf).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            ya, dy, xa, dx = py[:, a], py[:, b] - py[:, a], px[:, a], px[:, b] - px[:, a]
            for line in (y_lo, y_hi):
                t = (line - ya) / dy  # nan or inf for a level edge, whose corners count above
                x = np.where((t >= 0) & (t <= 1), xa + t * dx, np.nan)
                lo, hi = np.fmin(lo, x), np.fmax(hi, x)
    return lo, hi


def _clip_near(tris: np.ndarray, face_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip triangles that cross the near plane; the pieces keep their source face.

    Returns the pieces (k, 3, 3), each piece's vertices as barycentric weights of its
    source triangle (k, 3, 3), and the source face ids (k,). Few triangles cross (large
    floor and wall quads), so a plain loop is fine here.
    """
    out_tri, out_sub, out_ids = [], [], []
    eye = np.eye(3)
    for t, fid in zip(tris, face_ids):
        poly = [(t[i], eye[i]) for i in range(3)]
        clipped = []
        for i in range(3):
            (p, bp), (q, bq) = poly[i], poly[(i + 1) % 3]
            p_in, q_in = p[2] > NEAR_MM, q[2] > NEAR_MM
            if p_in:
                clipped.append((p, bp))
            if p_in != q_in:
                a = (NEAR_MM - p[2]) / (q[2] - p[2])
                clipped.append((p + a * (q - p), bp + a * (bq - bp)))
        for j in range(1, len(clipped) - 1):  # fan: 1 or 2 triangles
            piece = [clipped[0], clipped[j], clipped[j + 1]]
            out_tri.append(np.array([x[0] for x in piece]))
            out_sub.append(np.array([x[1] for x in piece]))
            out_ids.append(fid)
    if not out_tri:
        return np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros(0, dtype=np.int64)
    return np.array(out_tri), np.array(out_sub), np.array(out_ids, dtype=np.int64)
