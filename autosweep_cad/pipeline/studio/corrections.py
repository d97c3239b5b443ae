"""The studio's corrections as operations on a photo's masks and on a model's size.

Each takes the masks (and the segmenter's scores of them) a version was modeled from and
returns those of the next version; nothing here fits or builds. A mask keeps its name
(``<class>_<k>``) from version to version, so the page's lists and an undo stay readable;
a new or re-classed mask takes the next free number of its class. A mask the user made
or confirmed scores 1, as given masks do in the confidence model
(:mod:`autosweep_cad.pipeline.confidence`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from enum import Enum

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import PartGraph
from recognition.masks import Instance, MaskClass, MaskSet

__all__ = ["Measure", "added", "measured", "reclassed", "without"]

#: A found instance adds a part only when at least this share of it is new (not already
#: under a mask): a box around a missed handle also finds the body beside it.
NEW_SHARE = 0.5

Scores = dict[str, float] | None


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


def _append(
    instances: list[Instance],
    scores: dict[str, float] | None,
    cls: MaskClass,
    mask: np.ndarray,
    found_scores: Mapping[str, float] | None,
    found_name: str,
) -> str:
    inst = Instance(cls, _free_number(instances, cls), mask, "studio")
    instances.append(inst)
    if scores is not None:
        scores[inst.name] = 1.0 if found_scores is None else float(found_scores.get(found_name, 1.0))
    return inst.name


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
