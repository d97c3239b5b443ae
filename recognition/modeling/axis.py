"""Trajectory axis (paper §5.3): thinning skeleton, spur pruning, straight or curved.

The skeleton of body ∪ profile is pruned as the paper does: repeatedly remove the
shortest path from an end point to a branch point until no branch point is left. What
remains is one path, ordered from the end nearest the profile.

The straight/curved decision is geometric until the recognition issue's LeNet replaces
it: a path that stays within ``STRAIGHT_DEVIATION`` of its length from the profile's
projected axis line is straight (:func:`follows_line`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "STANDING_DEG",
    "STRAIGHT_DEVIATION",
    "follows_line",
    "resample",
    "skeleton_path",
    "smooth_polyline",
    "stands",
]

STRAIGHT_DEVIATION = 0.06
#: A body whose image axis is within this many degrees of the image's vertical stands
#: (:func:`stands`).
STANDING_DEG = 45.0


def stands(direction2: np.ndarray) -> bool:
    """Whether an image direction (2,) (x right, y down) is within :data:`STANDING_DEG`
    of the image's vertical: a standing body's axis, not a lying one's."""
    norm = float(np.linalg.norm(direction2))
    return norm > 1e-9 and abs(float(direction2[1])) >= np.cos(np.radians(STANDING_DEG)) * norm


_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def _graph(skel: np.ndarray) -> dict[tuple[int, int], set[tuple[int, int]]]:
    """Pixel adjacency of a skeleton. A diagonal step is an edge only when no 4-connected
    detour exists; otherwise staircase corners look like branch points and pruning would
    eat the main path."""
    pts = set(zip(*np.nonzero(skel)))
    g: dict[tuple[int, int], set[tuple[int, int]]] = {}
    for p in pts:
        nb = set()
        for dy, dx in _NEIGHBOURS:
            q = (p[0] + dy, p[1] + dx)
            if q not in pts:
                continue
            if dy and dx and ((p[0] + dy, p[1]) in pts or (p[0], p[1] + dx) in pts):
                continue
            nb.add(q)
        g[p] = nb
    return g


def _prune(g: dict) -> dict:
    """Remove the shortest end-to-branch path until no branch point is left."""
    while True:
        branches = [p for p, n in g.items() if len(n) >= 3]
        if not branches:
            return g
        ends = [p for p, n in g.items() if len(n) == 1]
        spurs = []
        for e in ends:
            path, prev, cur = [e], None, e
            while len(g[cur]) <= 2:
                nxt = [q for q in g[cur] if q != prev]
                if not nxt:
                    break
                prev, cur = cur, nxt[0]
                if len(g[cur]) >= 3:
                    break
                path.append(cur)
            spurs.append(path)
        if not spurs:  # a loop with branches only: cut at a branch point
            p = branches[0]
            for q in list(g[p]):
                g[q].discard(p)
            del g[p]
            continue
        shortest = min(spurs, key=len)
        for p in shortest:
            for q in g.pop(p, set()):
                if q in g:
                    g[q].discard(p)


def skeleton_path(mask: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The pruned skeleton as an ordered polyline (n, 2) of (x, y) pixel centres,
    beginning at the end nearest ``start`` (x, y)."""
    from skimage.morphology import skeletonize

    skel = skeletonize(mask)
    g = _graph(skel)
    if not g:
        return np.zeros((0, 2))
    # Keep the largest connected piece.
    seen: set[tuple[int, int]] = set()
    pieces: list[list[tuple[int, int]]] = []
    for p in g:
        if p in seen:
            continue
        stack, comp = [p], []
        seen.add(p)
        while stack:
            c = stack.pop()
            comp.append(c)
            for q in g[c]:
                if q not in seen:
                    seen.add(q)
                    stack.append(q)
        pieces.append(comp)
    largest = max(pieces, key=len)
    keep = set(largest)
    g = {p: {q for q in n if q in keep} for p, n in g.items() if p in keep}
    g = _prune(g)
    ends = [p for p, n in g.items() if len(n) <= 1]
    if not ends:  # a closed loop: open it at the point nearest the start
        ends = [min(g, key=lambda p: (p[1] - start[0]) ** 2 + (p[0] - start[1]) ** 2)]
    first = min(ends, key=lambda p: (p[1] + 0.5 - start[0]) ** 2 + (p[0] + 0.5 - start[1]) ** 2)
    path, prev, cur = [first], None, first
    while True:
        nxt = [q for q in g[cur] if q != prev and q not in path[-3:]]
        if not nxt:
            break
        prev, cur = cur, nxt[0]
        if cur == first:
            break
        path.append(cur)
    arr = np.array(path, dtype=float)
    return arr[:, ::-1] + 0.5


def follows_line(path: np.ndarray, origin: np.ndarray, direction: np.ndarray, trim: float = 0.15) -> bool:
    """Whether the path (all but its last ``trim``) stays within STRAIGHT_DEVIATION of its
    length from the line through ``origin`` along ``direction``: the paper's "straight
    axis rectified against the profile" test, immune to skeleton branches at corners."""
    if len(path) < 3:
        return True
    d = direction / np.linalg.norm(direction)
    normal = np.array([-d[1], d[0]])
    s = arc_length(path)
    length = float(np.ptp((path - origin) @ d))
    if length <= 1e-9:
        return True
    keep = s <= (1 - trim) * s[-1]
    if keep.sum() < 2:
        keep[:] = True
    dev = np.abs((path[keep] - origin) @ normal).max()
    return bool(dev / length < STRAIGHT_DEVIATION)


def arc_length(path: np.ndarray) -> np.ndarray:
    """The length along a polyline (m, d) from its first point to each of its points (m,)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def resample(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced by arc length along a polyline (m, d)."""
    s = arc_length(path)
    if s[-1] <= 0:
        return np.repeat(path[:1], n, axis=0)
    t = np.linspace(0, s[-1], n)
    return np.column_stack([np.interp(t, s, path[:, k]) for k in range(path.shape[1])])


def smooth_polyline(path: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along the path (ends held), ``sigma`` in samples."""
    from scipy.ndimage import gaussian_filter1d

    if len(path) < 5 or sigma <= 0:
        return path
    out = np.column_stack([gaussian_filter1d(path[:, k], sigma, mode="nearest") for k in range(path.shape[1])])
    out[0], out[-1] = path[0], path[-1]
    return out


def pixel_axes(mask: np.ndarray, min_pixels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The mask's pixel centres (n, 2), their mean (2,) and principal directions (2, 2),
    longest first; None under ``min_pixels`` pixels."""
    ys, xs = np.nonzero(mask)
    if len(xs) < min_pixels:
        return None
    pts = np.column_stack([xs, ys]) + 0.5
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    return pts, c, vt
