"""The studio's corrections as operations on a photo's masks, on the profiles' bodies,
on a model's size and on its numbers.

Each takes the masks (and the segmenter's scores of them) a version was modeled from and
returns those of the next version; nothing here fits or builds. The brush
(:func:`brush_stroke`, :func:`brushed`) paints or erases a round brush along a stroke
into one mask, or paints a new one; a mask stays one region, as
:func:`recognition.masks.read_masks` reads it (so that a saved folder reopens). A mask keeps its name
(``<class>_<k>``) from version to version, so the page's lists and an undo stay readable;
a new or re-classed mask takes the next free number of its class. A mask the user made
or confirmed scores 1, as given masks do in the confidence model
(:mod:`autosweep_cad.pipeline.confidence`).

A profile the user assigned to a body is a pair of mask names (:func:`assigned`), which
the modeling stage forces (``fit_parts(..., assign=...)``); a number edit is one edit of
``autosweep edit`` (:func:`checked_edit`), applied to the fitted graph by the edit
library itself (:func:`edited`). A stroked part's far end is a pair of its body mask's
name and the pixel where its axis ends (:func:`kept_ends`), which the modeling stage
takes as its length's (``fit_parts(..., ends=...)``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from enum import Enum
from itertools import pairwise

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import PartGraph
from recognition.masks import SPECK_FRACTION, Instance, MaskClass, MaskSet, label_regions, largest_piece
from recognition.modeling import ModelingResult

__all__ = [
    "Edit",
    "Measure",
    "added",
    "assigned",
    "brush_stroke",
    "brushed",
    "checked_edit",
    "edited",
    "kept_assignments",
    "kept_edits",
    "measured",
    "reclassed",
    "spelled",
    "stroked",
    "without",
]

#: A found instance adds a part only when at least this share of it is new (not already
#: under a mask): a box around a missed handle also finds the body beside it.
NEW_SHARE = 0.5

Scores = dict[str, float] | None
#: Profile mask -> body mask pairs forced by the user, in the order given.
Assignments = tuple[tuple[str, str], ...]
#: One edit as :func:`autosweep_cad.edit.edit_graph` takes it: ``("op", "NAME:PART[:ARGS]")``
#: or ``("set", "PATH=VALUE")``, the spellings of ``autosweep edit --op`` and ``--set``.
Edit = tuple[str, str]
#: Body mask name -> the pixel (x, y) where its stroked axis ends, as pairs.
Ends = tuple[tuple[str, tuple[float, float]], ...]
#: The longest edit text taken (a path and a value, or an operation and its arguments).
MAX_EDIT = 200
#: The brush's radius, whole px, at least and at most ...
BRUSH_RADIUS_PX = (1, 200)
#: ... and the points of one stroke (a click is one point).
BRUSH_POINTS = (1, 5000)


class Measure(str, Enum):
    """What a real dimension given by the user measures (in the part graph's world frame:
    Z up, the base on the XY plane)."""

    HEIGHT = "height"  #: extent along Z
    WIDTH = "width"  #: extent along X
    DEPTH = "depth"  #: extent along Y
    LARGEST = "largest"  #: the largest of the three
    LENGTH = "length"  #: a part's axis, along its arc (a part only)


def _free_number(masks: Iterable[Instance], cls: MaskClass) -> int:
    return 1 + max((i.number for i in masks if i.cls is cls), default=-1)


def _find(masks: MaskSet, name: str) -> Instance:
    for inst in masks.instances:
        if inst.name == name:
            return inst
    raise BadInputError(f"mask {name}", "no such mask in this version")


def without(masks: MaskSet, scores: Scores, names: Iterable[str]) -> tuple[MaskSet, Scores]:
    """The masks less those named (each must exist; a body must be left to model)."""
    gone = {_find(masks, n).name for n in names}
    kept = tuple(i for i in masks.instances if i.name not in gone)
    if not any(i.cls.is_body for i in kept):
        raise BadInputError(
            f"mask {', '.join(sorted(gone))}", "is the last body mask: deleting it would leave nothing to model"
        )
    left = None if scores is None else {k: v for k, v in scores.items() if k not in gone}
    return MaskSet(masks.width, masks.height, kept, masks.warnings), left


def reclassed(masks: MaskSet, scores: Scores, name: str, cls: MaskClass) -> tuple[MaskSet, Scores, str]:
    """The masks with ``name`` given the class ``cls`` (under the next free name of that
    class, confirmed by the user), and that new name."""
    inst = _find(masks, name)
    if inst.cls is cls:
        raise BadInputError(f"mask {name}", f"is already a {cls.value.replace('_', ' ')} mask")
    moved = Instance(cls, _free_number(masks.instances, cls), inst.mask, "studio")
    instances = tuple(moved if i.name == name else i for i in masks.instances)
    if not any(i.cls.is_body for i in instances):
        raise BadInputError(f"mask {name}", "is the last body mask: as a profile it would leave nothing to model")
    new_scores = None if scores is None else {**{k: v for k, v in scores.items() if k != name}, moved.name: 1.0}
    return MaskSet(masks.width, masks.height, instances, masks.warnings), new_scores, moved.name


def added(
    masks: MaskSet, scores: Scores, found: MaskSet, found_scores: Mapping[str, float] | None, *, where: str
) -> tuple[MaskSet, Scores, list[str]]:
    """The masks with the new instances of ``found`` (full-size masks of the same photo)
    added, and the names they got. A found body keeps only the pixels no body claims yet,
    and is added when at least :data:`NEW_SHARE` of it is new; a found profile comes with
    a body added beside it. Raises BadInputError (``where``) when nothing is new."""
    taken = masks.union(masks.bodies)
    instances = list(masks.instances)
    new_scores = None if scores is None else dict(scores)
    names: list[str] = []
    new_bodies = np.zeros_like(taken)
    for inst in found.bodies:
        fresh = inst.mask & ~taken
        if fresh.sum() < NEW_SHARE * inst.area:
            continue
        new_bodies |= fresh
        names.append(_append(instances, new_scores, inst.cls, fresh, found_scores, inst.name))
    for inst in found.profiles:
        on_new = inst.mask & new_bodies
        if on_new.sum() >= NEW_SHARE * inst.area:
            names.append(_append(instances, new_scores, inst.cls, on_new, found_scores, inst.name))
    if not names:
        raise BadInputError(where, "what was found inside the box is already a part (no new part there)")
    return MaskSet(masks.width, masks.height, tuple(instances), masks.warnings), new_scores, names


def stroked(
    masks: MaskSet, scores: Scores, body: np.ndarray, profile: np.ndarray, cylinder: bool
) -> tuple[MaskSet, Scores, list[str]]:
    """The masks with a part given by 3-Sweep strokes added (its body and profile masks,
    (H, W) bool, from :func:`recognition.modeling.strokes.masks_from_strokes`), confirmed
    by the user. As a boxed part, it keeps only the pixels no body claims yet, and must be
    at least :data:`NEW_SHARE` new (BadInputError otherwise: the strokes outline a part
    already there)."""
    taken = masks.union(masks.bodies)
    fresh = body & ~taken
    if fresh.sum() < NEW_SHARE * max(int(body.sum()), 1):
        raise BadInputError("strokes", "outline a part that is already modeled: delete it first to stroke it again")
    on_new = profile & fresh
    if on_new.sum() < NEW_SHARE * max(int(profile.sum()), 1):
        raise BadInputError("strokes", "the stroked end lies on a part that is already modeled")
    kind = "cylinder" if cylinder else "cuboid"
    instances = list(masks.instances)
    new_scores = None if scores is None else dict(scores)
    names = [
        _append(instances, new_scores, MaskClass(f"{kind}_body"), fresh, None, ""),
        _append(instances, new_scores, MaskClass(f"{kind}_profile"), on_new, None, ""),
    ]
    return MaskSet(masks.width, masks.height, tuple(instances), masks.warnings), new_scores, names


def _append(
    instances: list[Instance],
    scores: dict[str, float] | None,
    cls: MaskClass,
    mask: np.ndarray,
    found_scores: Mapping[str, float] | None,
    found_name: str,
) -> str:
    inst = Instance(cls, _free_number(instances, cls), largest_piece(mask), "studio")
    instances.append(inst)
    if scores is not None:
        scores[inst.name] = 1.0 if found_scores is None else float(found_scores.get(found_name, 1.0))
    return inst.name


def brush_stroke(points: object, radius_px: object, width: int, height: int) -> np.ndarray:
    """(H, W) bool: what a round brush of ``radius_px`` covers along the polyline
    ``points`` (n, 2), photo pixels (x right, y down; pixel (i, j) covers [i, i + 1) x
    [j, j + 1)), clipped to the ``width`` x ``height`` photo: a disc at each point and a
    line ``2 r`` px thick between consecutive ones (OpenCV's, to 1/16 px), within about
    half a pixel of the pixels whose centres lie within ``r`` of the polyline.

    BadInputError in one sentence when the radius is not a whole number in
    :data:`BRUSH_RADIUS_PX`, the stroke has not :data:`BRUSH_POINTS` finite points, or a
    point lies further off the photo than the radius (the brush would not touch it)."""
    import cv2

    low, high = BRUSH_RADIUS_PX
    if isinstance(radius_px, bool) or not isinstance(radius_px, (int, np.integer)) or not low <= radius_px <= high:
        raise BadInputError(
            "brush", f"its radius must be a whole number of px from {low} to {high} (got {radius_px!r:.20})"
        )
    r = int(radius_px)
    least, most = BRUSH_POINTS
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        pts = np.zeros((0, 3))
    if pts.ndim != 2 or pts.shape[1] != 2 or not least <= len(pts) <= most:
        raise BadInputError("brush stroke", f"must be {least} to {most} [x, y] points in photo pixels")
    if not np.isfinite(pts).all():
        raise BadInputError("brush stroke", "its points must be finite numbers")
    off = (pts[:, 0] < -r) | (pts[:, 0] > width + r) | (pts[:, 1] < -r) | (pts[:, 1] > height + r)
    if off.any():
        x, y = pts[np.argmax(off)]
        raise BadInputError(
            "brush stroke",
            f"point ({x:.0f}, {y:.0f}) is off the {width}x{height} photo by more than the brush's radius",
        )
    canvas = np.zeros((height, width), dtype=np.uint8)
    fixed = [(int(x), int(y)) for x, y in np.rint((pts - 0.5) * 16)]  # cv2's pixel centres are whole numbers
    for p in fixed:
        cv2.circle(canvas, p, r * 16, 1, thickness=-1, lineType=cv2.LINE_8, shift=4)
    for p, q in pairwise(fixed):
        cv2.line(canvas, p, q, 1, thickness=2 * r, lineType=cv2.LINE_8, shift=4)
    return canvas > 0


def _one_region(mask: np.ndarray, name: str, doing: str) -> np.ndarray:
    """``mask`` as :func:`recognition.masks.read_masks` keeps it: its specks (pieces under
    :data:`~recognition.masks.SPECK_FRACTION` of the photo) dropped, and BadInputError
    when two larger pieces are left (one instance is one region)."""
    lab, n = label_regions(mask)
    if n <= 1:
        return mask
    sizes = np.bincount(lab.ravel())[1:]
    big = np.flatnonzero(sizes >= SPECK_FRACTION * mask.size) + 1
    if len(big) > 1:
        raise BadInputError(
            "brush",
            f"{doing} would leave mask {name} in {len(big)} separate pieces; a mask is one region "
            "(paint a new mask for another part)",
        )
    return lab == (big[0] if len(big) else 1 + int(np.argmax(sizes)))


def brushed(
    masks: MaskSet, scores: Scores, name: str | None, cls: MaskClass | None, stroke: np.ndarray, *, erase: bool
) -> tuple[MaskSet, Scores, str]:
    """The masks with ``stroke`` ((H, W) bool, :func:`brush_stroke`) painted into the mask
    ``name`` (``erase``: taken out of it), or, ``name`` None, painted as a new mask of
    class ``cls`` under the next free name of its class; the mask, confirmed by the user,
    scores 1. Returns that mask's name too.

    A body mask takes only the pixels no other body claims (bodies do not overlap; a
    profile lies over its body and takes every pixel painted). The mask is kept one
    region as read back from a saved folder (:func:`_one_region`). BadInputError, in one
    sentence, when the mask is unknown, ``cls`` is missing for a new mask or is not the
    named mask's class, a new mask is erased, the erasing would leave the mask empty, or
    nothing changes."""
    bodies = {i.name: i.mask for i in masks.bodies}
    if name is None:
        if erase:
            raise BadInputError("brush", "erasing needs a mask to erase from: choose one")
        if cls is None:
            raise BadInputError("brush", "a new mask needs its class (cylinder or cuboid, body or profile)")
        inst = Instance(cls, _free_number(masks.instances, cls), np.zeros_like(stroke), "studio")
    else:
        inst = _find(masks, name)
        if cls is not None and cls is not inst.cls:
            raise BadInputError(
                "brush",
                f"mask {name} is a {inst.cls.value.replace('_', ' ')} mask: the class is for a new mask "
                "(change a mask's class in its row)",
            )
    target = inst.name
    if erase:
        mask = inst.mask & ~stroke
        if not mask.any():
            raise BadInputError("brush", f"erasing would leave mask {target} empty; delete it instead")
    else:
        taken = np.zeros_like(stroke)
        if inst.cls.is_body:
            for other, pixels in bodies.items():
                if other != target:
                    taken |= pixels
        mask = inst.mask | (stroke & ~taken)
    doing = "erasing" if erase else "painting"
    if not mask.any():  # a new body painted over other bodies only
        raise BadInputError("brush", f"the stroke lies on other bodies' masks only: painting adds nothing to {target}")
    mask = _one_region(mask, target, doing)
    if np.array_equal(mask, inst.mask):
        why = "the stroke misses it" if erase else "its pixels are in it already, or another body's"
        raise BadInputError("brush", f"{doing} changes nothing in mask {target} ({why})")
    new = Instance(inst.cls, inst.number, mask, "studio")
    instances = tuple(new if i.name == target else i for i in masks.instances)
    if name is None:
        instances = (*instances, new)
    new_scores = None if scores is None else {**scores, target: 1.0}
    return MaskSet(masks.width, masks.height, instances, masks.warnings), new_scores, target


def measured(graph: PartGraph, part: str | None, measure: Measure) -> float:
    """The model's (``part`` None) or one part's ``measure`` in mm, from the same
    tessellation as its STL (:func:`autosweep_cad.graph.tube.mesh_part`)."""
    from autosweep_cad.graph.tube import mesh_part

    if part is not None and part not in graph.names:
        raise BadInputError(f"part {part}", "no such part in this version")
    if measure is Measure.LENGTH:
        if part is None:
            raise BadInputError("length", "is the length of one part's axis: choose a part")
        from autosweep_cad.edit.operations import arc_length

        return arc_length(graph.part(part))
    chosen = graph.parts if part is None else (graph.part(part),)
    verts = np.concatenate([mesh_part(p).vertices for p in chosen])
    span = np.ptp(verts, axis=0)
    if measure is Measure.LARGEST:
        return float(span.max())
    return float(span[{Measure.WIDTH: 0, Measure.DEPTH: 1, Measure.HEIGHT: 2}[measure]])


def assigned(masks: MaskSet, assign: Assignments, profile: str, body: str | None) -> Assignments:
    """The forced pairs with ``profile`` assigned to the body mask ``body`` (None: left to
    the labelling again). BadInputError when ``profile`` is not a profile mask, ``body``
    not a body mask, or nothing would change."""
    prof = _find(masks, profile)
    if prof.cls.is_body:
        raise BadInputError(f"mask {profile}", "is a body mask: choose a profile to assign to a body")
    pairs = dict(assign)
    if body is None:
        if profile not in pairs:
            raise BadInputError(f"profile {profile}", "is not assigned by hand: the labelling already chooses its body")
        del pairs[profile]
    else:
        if not _find(masks, body).cls.is_body:
            raise BadInputError(f"mask {body}", "is a profile mask: a profile belongs to a body mask")
        if pairs.get(profile) == body:
            raise BadInputError(f"profile {profile}", f"is already assigned to {body}")
        pairs[profile] = body
    return tuple(pairs.items())


def kept_assignments(masks: MaskSet, assign: Assignments) -> Assignments:
    """The forced pairs whose masks are still a profile and a body of ``masks`` (a deleted
    or re-classed mask takes its pair with it)."""
    profiles = {i.name for i in masks.profiles}
    bodies = {i.name for i in masks.bodies}
    return tuple((p, b) for p, b in assign if p in profiles and b in bodies)


def kept_ends(before: MaskSet, after: MaskSet, ends: Ends) -> Ends:
    """The stroked bodies' far ends whose body mask ``after`` still holds with the pixels
    it had ``before`` (a deleted, re-classed, painted or erased body takes its end with
    it: the strokes no longer describe that mask)."""
    changed = _changed_masks(before, after)
    bodies = {i.name for i in after.bodies}
    return tuple((name, px) for name, px in ends if name in bodies and name not in changed)


def checked_edit(kind: object, text: object) -> Edit:
    """One edit as ``autosweep edit`` spells it, checked at the studio's boundary: ``kind``
    ``op`` or ``set``, ``text`` one line of at most :data:`MAX_EDIT` characters. ``add``
    is refused (it takes a part's JSON or a file's path, not a part: use the command);
    everything else is for the edit library to judge when it is applied."""
    if kind not in ("op", "set"):
        raise BadInputError("edit", "is an op (NAME:PART[:ARGS]) or a set (PATH=VALUE)")
    if not isinstance(text, str) or not text.strip():
        raise BadInputError(f"--{kind}", "needs its text (NAME:PART[:ARGS] or PATH=VALUE)")
    if len(text) > MAX_EDIT or not text.isprintable():
        raise BadInputError(f"--{kind}", f"must be one line of at most {MAX_EDIT} characters")
    if kind == "op" and text.partition(":")[0].strip().lower() == "add":
        raise BadInputError(
            f"--op {text:.40}", "adds a part from its JSON, which the studio does not take (use autosweep edit)"
        )
    return kind, text.strip()


def spelled(edit: Edit) -> str:
    """An edit as ``autosweep edit`` takes it on its command line: ``--op scale:body_0:1.2``."""
    return f"--{edit[0]} {edit[1]}"


def edited(result: ModelingResult, edits: Sequence[Edit]) -> ModelingResult:
    """``result`` with ``edits`` applied in order by :func:`autosweep_cad.edit.edit_graph`
    (BadInputError, or its PartGraphError, in the library's one sentence when one is
    bad), its ``sources`` following the parts: a renamed part keeps its masks, a deleted
    one takes its entry away, a duplicate has none."""
    from autosweep_cad.edit import edit_graph

    graph, sources = result.graph, dict(result.sources)
    for edit in edits:
        new = edit_graph(graph, [edit])
        if len(new.names) == len(graph.names):  # the edits keep the parts' order
            sources = {n: sources[o] for o, n in zip(graph.names, new.names, strict=True) if o in sources}
        else:
            sources = {n: v for n, v in sources.items() if n in new.names}
        graph = new
    return replace(result, graph=graph, sources=sources)


def _changed_masks(before: MaskSet, after: MaskSet) -> set[str]:
    """The names of the masks that a correction removed, added or changed (pixels)."""
    old = {i.name: i for i in before.instances}
    new = {i.name: i for i in after.instances}
    return {
        n
        for n in old.keys() | new.keys()
        if n not in old or n not in new or not np.array_equal(old[n].mask, new[n].mask)
    }


def _named(graph: PartGraph, edit: Edit) -> set[str]:
    """The part an edit names (``scale:body_0:1.1``, ``body_0.profile.radius=30``); none
    for a graph-level one (``relations=[]``)."""
    kind, text = edit
    name = text.partition(":")[2].partition(":")[0] if kind == "op" else text.partition("=")[0].split(".")[0]
    name = name.partition("[")[0].strip()
    return {name} if name in graph.names else set()


def _changed(graph: PartGraph, new: PartGraph) -> set[str]:
    """The names of the parts that differ between ``graph`` and ``new`` (either's)."""
    parts = {n: graph.part(n).to_dict() for n in graph.names}
    return {n for n in new.names if parts.get(n) != new.part(n).to_dict()} | {n for n in parts if n not in new.names}


def kept_edits(
    before: ModelingResult, after: ModelingResult, masks_before: MaskSet, masks_after: MaskSet, edits: Sequence[Edit]
) -> tuple[tuple[Edit, ...], tuple[Edit, ...]]:
    """Which of ``edits`` (made on ``before``, the fitted model of ``masks_before``,
    unedited) still hold on ``after``, the fit of the corrected masks: those whose parts
    come from the same masks, unchanged, and that no dropped edit before them touched
    (a rename, say). Returns (kept, dropped), each in order.

    A number edit describes a fitted part, so one made on a part whose masks the
    correction changed (or which it re-paired, or named anew) no longer means what the
    user meant and is dropped; one on a part the correction left alone is kept, whatever
    the correction did elsewhere (a brushed handle leaves the body's radius edit). The
    model's overall scale may change with the correction; the edits are in the graph's
    units and are applied again to the new fit as they were to the old."""
    from autosweep_cad.edit import edit_graph

    changed = _changed_masks(masks_before, masks_after)
    # A part is affected when it is gone, comes from other masks now, or from a changed mask.
    affected = {
        name for name, src in before.sources.items() if after.sources.get(name) != src or any(m in changed for m in src)
    } | {n for n in before.graph.names if n not in before.sources}
    graph = before.graph
    kept: list[Edit] = []
    dropped: list[Edit] = []
    for edit in edits:
        try:
            new = edit_graph(graph, [edit])
        except BadInputError:
            dropped.append(edit)
            continue
        if _named(graph, edit) & affected:
            dropped.append(edit)
            # What it changed is not there for the edits after it (a renamed part).
            affected |= _changed(graph, new)
        else:
            kept.append(edit)
        if len(new.names) == len(graph.names):  # the parts' order kept: follow renames
            affected = {dict(zip(graph.names, new.names, strict=True)).get(n, n) for n in affected}
        graph = new
    return tuple(kept), tuple(dropped)
