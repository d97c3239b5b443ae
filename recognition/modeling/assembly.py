"""From fitted parts to one part graph: touching parts brought to one depth, the camera
frame turned into the graph's world frame and scale, and every sweep made valid (a
kinked skeleton smoothed, a section thinned at a tight bend) or its part dropped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from autosweep_cad.errors import AutosweepError, NothingFoundError, PartGraphError, SweepError
from autosweep_cad.graph import (
    Camera,
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Profile,
    Rectangle,
    Relation,
    RelationKind,
    Trajectory,
    TrajectoryPlane,
    Vec3,
)
from autosweep_cad.graph.axis import check_sweep
from autosweep_cad.graph.camera import Intrinsics
from autosweep_cad.graph.transform import scaled_profile
from recognition.modeling.axis import stands
from recognition.modeling.fitted import Fitted, tube_mesh
from recognition.modeling.profile_fit import (
    Circle3D,
    Rect3D,
)
from recognition.modeling.relations import Coaxial, coaxial_pair, reach_hidden, root_of
from recognition.modeling.sweep import SweptAxis

TRAJECTORY_POINTS = 24

#: Two parts touch where their masks come within this share of the image height.
CONTACT_GAP = 0.02


def _vec3(v: np.ndarray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _row4(r: np.ndarray) -> tuple[float, float, float, float]:
    return (float(r[0]), float(r[1]), float(r[2]), float(r[3]))


def _scaled_fit(f: Fitted, s: float) -> Fitted:
    """The fitted part scaled by ``s`` about the camera centre: the same image, nearer or
    farther (the one ambiguity of a single view)."""
    sw = f.swept
    prof = f.profile
    if isinstance(prof, Circle3D):
        prof = Circle3D(prof.centre * s, prof.normal, prof.radius * s)
        sizes = sw.sizes * s  # a cylinder's sizes are radii
    elif isinstance(prof, Rect3D):
        prof = Rect3D(prof.centre * s, prof.u, prof.v, prof.width * s, prof.height * s)
        sizes = sw.sizes  # a box's sizes are relative to its rectangle
    else:
        sizes = sw.sizes * s
    return replace(f, swept=SweptAxis(sw.centres * s, sw.tangents, sizes), profile=prof)


def _depth_at(fitted: dict[str, Fitted], members: list[str], k: Intrinsics, at: np.ndarray) -> float:
    """Depth of the group's axis point that projects nearest the contact pixel ``at``."""
    centres = np.concatenate([fitted[n].swept.centres for n in members])
    return float(centres[int(np.argmin(np.linalg.norm(k.project(centres) - at, axis=1))), 2])


def place_by_contact(
    fitted: dict[str, Fitted], unions: dict[str, np.ndarray], k: Intrinsics, height: int, *, coaxial: bool = True
) -> list[Coaxial]:
    """Put touching parts at a common depth (in place); returns the coaxial pairs used.

    Every part with a profile is fitted with the profile at the same reference depth, so
    stacked parts (a lamp's base and shade, with the stem between) come out at unrelated
    scales. A part and its attached profile-less parts (handles, stems) form one rigid
    group. Starting from the largest group, each group that touches a placed one in the
    image is scaled about the camera centre so that its axis, where the two meet, lies at
    the placed group's axis depth there. Groups that touch nothing keep their own depth.
    """
    from scipy.ndimage import binary_dilation

    groups: dict[str, list[str]] = {}
    for n in fitted:
        groups.setdefault(root_of(fitted, n), []).append(n)
    pairs: list[Coaxial] = []
    if len(groups) < 2:
        return pairs
    reach = max(1, int(round(CONTACT_GAP * height)))
    mask = {g: np.logical_or.reduce([unions[n] for n in members]) for g, members in groups.items()}
    grown = {g: binary_dilation(m, iterations=reach) for g, m in mask.items()}
    order = sorted(groups, key=lambda g: -int(mask[g].sum()))
    placed, todo = [order[0]], order[1:]
    while todo:
        best = None
        for g in todo:
            for p in placed:
                touch = grown[p] & mask[g]
                count = int(touch.sum())
                if count and (best is None or count > best[2]):
                    best = (g, p, count, touch)
        if best is None:
            return pairs
        g, p, _, touch = best
        ys, xs = np.nonzero(touch)
        at = np.array([xs.mean(), ys.mean()]) + 0.5
        s = _depth_at(fitted, groups[p], k, at) / _depth_at(fitted, groups[g], k, at)
        pair = coaxial_pair(fitted, groups[g], groups[p], k, s) if coaxial else None
        if pair is not None:
            s = pair.scale
            pairs.append(pair)
        for n in groups[g]:
            fitted[n] = _scaled_fit(fitted[n], s)
        if pair is not None:
            # A stem of either group may run on, hidden, into the other's coaxial part.
            reach_hidden(fitted, groups[p], pair.moved, unions[pair.moved], k)
            reach_hidden(fitted, groups[g], pair.fixed, unions[pair.fixed], k)
        placed.append(g)
        todo.remove(g)
    return pairs


def part_names(fitted: list[Fitted]) -> dict[str, str]:
    """Mask body name -> part name: ``body_i``, ``box_i``, ``leg_i`` or ``handle_i``."""
    counters: dict[str, int] = {}
    names_of: dict[str, str] = {}
    for f in fitted:
        stem = "body" if f.parent is None else "leg" if f.straight else "handle"
        if f.kind is PartKind.CUBOID and f.parent is None:
            stem = "box"
        n = counters.get(stem, 0)
        counters[stem] = n + 1
        names_of[f.body.name] = f"{stem}_{n}"
    return names_of


def _validated_dropping(
    parts: list[Part], cam: Camera, name: str, warnings: list[str], relations: tuple[Relation, ...] = ()
) -> PartGraph:
    """The validated graph. A part the fit left outside the graph's rules (a size below
    the floor, say) is dropped with its attached parts and a warning; the rest stands.

    None of this is the user's input: with every part dropped there is nothing found
    (exit 3), and a rule broken by no part (the fitted camera) is an internal error."""
    graph = PartGraph(parts=tuple(parts), camera=cam, name=name, relations=relations)
    while True:
        try:
            return graph.validated()
        except PartGraphError as err:
            bad = err.where.split(".", 1)[0]
            if bad not in graph.names:
                raise AutosweepError("model", f"the fitted part graph is invalid ({err})") from err
            gone = {bad} | {p.name for p in graph.parts if p.parent == bad}
            if len(gone) == len(graph.parts):
                raise NothingFoundError(
                    "masks", f"no part could be modeled ({', '.join(sorted(gone))} dropped: {err.what})"
                ) from err
            graph = graph.keeping(p.name for p in graph.parts if p.name not in gone)
            warnings.append(f"{', '.join(sorted(gone))}: dropped ({err.what})")


def to_graph(
    fitted: list[Fitted],
    k: Intrinsics,
    width: int,
    height: int,
    size_mm: float,
    name: str,
    warnings: list[str],
    *,
    review: Callable[[Part], Part] | None = None,
    coaxial: tuple[tuple[str, ...], ...] = (),
    parallel: tuple[tuple[str, ...], ...] = (),
    same_floor: tuple[tuple[str, ...], ...] = (),
) -> PartGraph:
    """The fitted parts as a validated graph in the world frame (Z up: the first
    profile's outward normal; origin under the object; largest dimension ``size_mm``).
    ``coaxial`` lists sets of bodies (mask names) on one axis: each becomes a coaxial
    relation anchored at its lowest part (the base a stack stands on), less any member
    that is no longer straight. ``parallel`` and ``same_floor`` list sets of legs made
    parallel and put on one floor: each becomes a relation of that kind where it holds
    in the graph."""
    up = _up(fitted, coaxial, same_floor)
    x = np.array([1.0, 0, 0]) - up[0] * up
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0, 1.0, 0]) - up[1] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    basis = np.stack([x, y, up], axis=1)  # columns: world axes in camera coordinates
    # Sample the surfaces to place and scale the model.
    surf = np.concatenate([tube_mesh(f, 16)[0] for f in fitted])
    local = surf @ basis
    lo, hi = local.min(axis=0), local.max(axis=0)
    scale = size_mm / float((hi - lo).max())
    # World origin: base centre, in camera coordinates (after scaling about the camera).
    origin_local = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]])
    origin_cam = basis @ origin_local * scale

    def world(p: np.ndarray) -> np.ndarray:
        return (np.atleast_2d(p) * scale - origin_cam) @ basis

    parts = []
    names_of = part_names(fitted)
    for f in fitted:
        centres = world(f.swept.centres)
        plane_n = f.ref @ basis
        plane_n /= np.linalg.norm(plane_n)
        # Project the points exactly into the plane (float noise).
        origin = centres[0]
        centres = centres - np.outer((centres - origin) @ plane_n, plane_n)
        if f.straight:
            pts = centres[[0, -1]]
            curve = CurveKind.LINE
        else:
            idx = np.unique(np.linspace(0, len(centres) - 1, TRAJECTORY_POINTS).round().astype(int))
            pts = centres[idx]
            curve = CurveKind.SPLINE
        sizes = f.swept.sizes
        scales = tuple(float(s / sizes[0]) for s in sizes)
        profile: Profile
        if isinstance(f.profile, Rect3D):
            profile = Rectangle(float(f.profile.width * scale), float(f.profile.height * scale), 0.0)
        else:
            profile = Circle(float(sizes[0] * scale))
        part = Part(
            name=names_of[f.body.name],
            kind=f.kind,
            profile=profile,
            trajectory=Trajectory(curve, TrajectoryPlane(_vec3(origin), _vec3(plane_n)), tuple(_vec3(p) for p in pts)),
            scales=scales,
            parent=names_of.get(f.parent) if f.parent else None,
        )
        part = sweepable(part, centres)
        parts.append(part if review is None else review(part))
    # world_from_camera: p_w = B^T (p_c - O)  =>  R = B^T, t = -B^T O.
    m = np.eye(4)
    m[:3, :3] = basis.T
    m[:3, 3] = -basis.T @ origin_cam
    cam = Camera(width, height, k.f, k.f, k.cx, k.cy, tuple(_row4(row) for row in m))
    relations = _coaxial_relations(coaxial, names_of, parts) + _leg_relations(parallel, same_floor, names_of, parts)
    return _validated_dropping(parts, cam, name, warnings, relations)


def _up(
    fitted: list[Fitted], coaxial: tuple[tuple[str, ...], ...], same_floor: tuple[tuple[str, ...], ...] = ()
) -> np.ndarray:
    """The world's up in the camera frame: the first profile's outward normal (with none,
    side views only, the first straight body's axis where it stands
    (:func:`~recognition.modeling.axis.stands`), turned to the image's up: a bottle seen from the side and
    tilted by its ends, :func:`recognition.modeling.side_view.fit_side_view`, stands
    upright; else the image's up); where parts were stacked, the stack's shared axis,
    turned to agree: it keeps the stack exactly vertical, so that moving a part up it
    keeps the part on the axis (the longest stack's); else, where legs stand on one
    floor, the floor's normal (their common axis), which puts their feet at one height
    (the largest set's)."""
    first = next((f.profile for f in fitted if f.profile is not None), None)
    up = first.normal.copy() if first is not None else _standing_axis(fitted)
    up /= np.linalg.norm(up)
    fits = {f.body.name: f for f in fitted}
    stack = max((c for c in coaxial if all(b in fits for b in c)), key=len, default=None)
    if stack is None:
        stack = max((c for c in same_floor if all(b in fits for b in c)), key=len, default=None)
    if stack is not None:
        c = fits[stack[0]].swept.centres
        axis = (c[-1] - c[0]) / max(float(np.linalg.norm(c[-1] - c[0])), 1e-12)
        up = axis if axis @ up >= 0 else -axis
    return up


def _standing_axis(fitted: list[Fitted]) -> np.ndarray:
    """The first straight body's axis turned to the image's up, where it stands
    (:func:`~recognition.modeling.axis.stands`, on the axis's x and y in the camera
    frame, nearly its image direction); else the image's up, (0, -1, 0)."""
    image_up = np.array([0.0, -1.0, 0.0])
    for f in fitted:
        if f.straight:
            c = f.swept.centres
            axis = (c[-1] - c[0]) / max(float(np.linalg.norm(c[-1] - c[0])), 1e-12)
            if stands(axis[:2]):
                return axis if axis @ image_up >= 0 else -axis
            break
    return image_up


def _coaxial_relations(
    coaxial: tuple[tuple[str, ...], ...], names_of: dict[str, str], parts: list[Part]
) -> tuple[Relation, ...]:
    """Each set of bodies on one axis as a coaxial relation of their parts, anchored at
    the lowest (the base a stack stands on), less any member no longer straight."""
    by_name = {p.name: p for p in parts}
    relations = []
    for bodies in coaxial:
        members = [by_name[names_of[b]] for b in bodies if b in names_of and names_of[b] in by_name]
        members = [p for p in members if p.trajectory.curve is CurveKind.LINE]
        if len(members) >= 2:
            members.sort(key=lambda p: min(pt[2] for pt in p.trajectory.points))
            relations.append(Relation(RelationKind.COAXIAL, tuple(p.name for p in members)))
    return tuple(relations)


def _leg_relations(
    parallel: tuple[tuple[str, ...], ...],
    same_floor: tuple[tuple[str, ...], ...],
    names_of: dict[str, str],
    parts: list[Part],
) -> tuple[Relation, ...]:
    """Each set of legs as a parallel and a same-floor relation of their parts, kept only
    where the graph's own check passes (a floor across a stack's axis, which sets the
    world's up first, is not a floor at one height)."""
    from autosweep_cad.graph.relations import check_relations

    by_name = {p.name: p for p in parts}
    relations = []
    for kind, sets in ((RelationKind.PARALLEL, parallel), (RelationKind.SAME_FLOOR, same_floor)):
        for bodies in sets:
            members = tuple(names_of[b] for b in bodies if b in names_of and names_of[b] in by_name)
            if len(members) < 2:
                continue
            relation = Relation(kind, members)
            try:
                check_relations(PartGraph(parts=tuple(parts), relations=(relation,)), (), "model")
            except PartGraphError:
                continue
            relations.append(relation)
    return tuple(relations)


#: Ever smoother, sparser trajectories tried when a fitted curve bends tighter than its
#: profile: (Gaussian sigma in frames, number of spline points, share of frames cut at
#: each end, where skeleton ends hook).
SMOOTHING_LADDER = ((2.0, 16, 0.0), (2.0, 12, 0.06), (4.0, 10, 0.06), (8.0, 7, 0.1), (16.0, 5, 0.1))


#: Where a fitted section is wider than its bend allows, it is thinned to this share of
#: the bend's radius.
BEND_CLEARANCE = 0.85


def _thinned_at_bends(part: Part) -> Part | None:
    """The part with its sections thinned where the axis bends tighter than they are wide.

    Across a bend the mask is wider than the tube (the run across the projected axis cuts
    the bend obliquely), so the fitted size is too large exactly where the check fails;
    thinning it there keeps the fitted path, where smoothing the path would straighten
    the whole part."""
    from autosweep_cad.graph.axis import sweep_path

    try:
        path = sweep_path(part)
    except (PartGraphError, ValueError):
        return None
    s = path.samples
    half = part.profile.half_extent_in_plane()
    frac = s.arclength / max(float(s.arclength[-1]), 1e-12)
    m = len(part.scales)
    scales = np.array(part.scales, dtype=float)
    for i in range(m):
        # The tightest bend within a frame's reach of this frame.
        near = np.abs(frac - i / (m - 1)) <= 1.0 / (m - 1)
        curv = float(s.curvature[near].max()) if near.any() else 0.0
        if curv > 0:
            scales[i] = min(scales[i], BEND_CLEARANCE / (curv * half))
    if np.allclose(scales, part.scales):
        return None
    return replace(
        part,
        profile=scaled_profile(part.profile, float(scales[0] / part.scales[0])),
        scales=tuple(float(v) for v in scales / scales[0]),
    )


def sweepable(part: Part, centres: np.ndarray) -> Part:
    """The part itself if its sweep is valid, else the first smoother trajectory that is
    (a kinked skeleton bends tighter than the tube around it), else a straight one."""
    from scipy.ndimage import gaussian_filter1d

    def ok(p: Part) -> bool:
        try:
            check_sweep(p)
            return True
        except (PartGraphError, SweepError):  # SweepError: no spline through the points
            return False

    if part.trajectory.curve is CurveKind.LINE or ok(part):
        return part
    thinned = _thinned_at_bends(part)
    if thinned is not None and ok(thinned):
        return thinned
    normal = np.asarray(part.trajectory.plane.normal)
    origin = np.asarray(part.trajectory.plane.origin)
    for sigma, n, trim in SMOOTHING_LADDER:
        cut = int(round(trim * len(centres)))
        kept = centres[cut : len(centres) - cut]
        scales = np.asarray(part.scales)
        scales = scales[int(round(trim * len(scales))) : len(scales) - int(round(trim * len(scales)))]
        smooth = np.column_stack([gaussian_filter1d(kept[:, i], sigma, mode="nearest") for i in range(3)])
        idx = np.unique(np.linspace(0, len(smooth) - 1, n).round().astype(int))
        pts = smooth[idx] - np.outer((smooth[idx] - origin) @ normal, normal)
        candidate = replace(
            part,
            trajectory=replace(part.trajectory, points=tuple(_vec3(p) for p in pts)),
            scales=tuple(float(v) for v in scales / scales[0]) if len(scales) >= 2 else part.scales,
            profile=scaled_profile(part.profile, float(scales[0])) if len(scales) >= 2 else part.profile,
        )
        if ok(candidate):
            return candidate
    return replace(
        part,
        trajectory=replace(
            part.trajectory, curve=CurveKind.LINE, points=(part.trajectory.points[0], part.trajectory.points[-1])
        ),
    )
