"""The part graph's relations as rules a graph keeps (README, "The part graph"): what
an edit may not break (:mod:`autosweep_cad.edit.tree` refuses it) and what the modeling
stage checks before it records a relation it found."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

from autosweep_cad.errors import PartGraphError
from autosweep_cad.graph.model import CurveKind, Part, PartGraph, RelationKind, floor_height

if TYPE_CHECKING:
    import numpy as np

__all__ = ["COAXIAL_RAD", "COAXIAL_REL", "FLOOR_REL", "PARALLEL_RAD", "check_relations"]

#: A coaxial member stays on its anchor's axis line within this share of the model's
#: size, and parallel to it within this 1 - cos(angle) (about 0.08 degrees): numerical
#: slack, not a tolerance a user could use up.
COAXIAL_REL = 1e-6
COAXIAL_RAD = 1e-6
#: Parallel members' axes agree within this 1 - cos(angle), and same-floor members'
#: lowest axis points lie within this share of the model's size of one height: the same
#: numerical slack as the coaxial check's.
PARALLEL_RAD = COAXIAL_RAD
FLOOR_REL = COAXIAL_REL
#: The way out of a refusal, as each one says it.
_UNTIE = "--set relations=[] unties them"


def _check_coaxial(graph: PartGraph, where: str, size: float) -> None:
    """Every coaxial relation's members straight, on their anchor's axis line (within
    :data:`COAXIAL_REL` of the model's ``size``)."""
    import numpy as np

    for r in graph.relations:
        if r.kind is not RelationKind.COAXIAL or not all(n in graph.names for n in r.parts):
            continue
        anchor = graph.part(r.parts[0])
        for n in r.parts:
            if graph.part(n).trajectory.curve is not CurveKind.LINE:
                raise PartGraphError(
                    "relations", f"{where} bends '{n}', which shares its axis with '{anchor.name}' (coaxial; {_UNTIE})"
                )
        a0 = np.asarray(anchor.trajectory.points[0], dtype=float)
        d = _direction(anchor)
        for n in r.parts[1:]:
            q = np.asarray(graph.part(n).trajectory.points, dtype=float)[[0, -1]]
            off = (q - a0) - np.outer((q - a0) @ d, d)
            e = _direction(graph.part(n))
            if float(np.linalg.norm(off, axis=1).max()) > COAXIAL_REL * size or 1 - abs(float(e @ d)) > COAXIAL_RAD:
                raise PartGraphError(
                    "relations",
                    f"{where} takes '{n}' off the axis it shares with '{anchor.name}' (coaxial; {_UNTIE})",
                )


def _direction(part: Part) -> np.ndarray:
    import numpy as np

    q = np.asarray(part.trajectory.points, dtype=float)[[0, -1]]
    return (q[1] - q[0]) / max(float(np.linalg.norm(q[1] - q[0])), 1e-300)


def _reference(members: tuple[str, ...], changed: Iterable[str]) -> str:
    """The member the others are judged against: the first the edit left alone (so that
    the refusal names the part edited), else the anchor."""
    return next((n for n in members if n not in changed), members[0])


def check_relations(graph: PartGraph, changed: Iterable[str], where: str) -> None:
    """Every relation of ``graph`` holds: coaxial members on their anchor's axis line,
    parallel members' axes parallel, same-floor members' lowest axis points at one height.
    Raises PartGraphError naming ``where`` (the edit, or what made the graph) and, for
    the last two, a member not in ``changed`` as the one the others are judged against."""
    import numpy as np

    if not graph.relations:
        return
    pts = np.array([pt for p in graph.parts for pt in p.trajectory.points], dtype=float)
    size = max(float(np.linalg.norm(np.ptp(pts, axis=0))), 1e-9)
    _check_coaxial(graph, where, size)
    changed = set(changed)
    for r in graph.relations:
        if r.kind is RelationKind.COAXIAL or not all(n in graph.names for n in r.parts):
            continue
        ref = _reference(r.parts, changed)
        others = sorted((n for n in r.parts if n != ref), key=lambda n: n not in changed)
        if r.kind is RelationKind.PARALLEL:
            for n in [*others, ref]:
                if graph.part(n).trajectory.curve is not CurveKind.LINE:
                    other = ref if n != ref else others[0]
                    raise PartGraphError(
                        "relations", f"{where} bends '{n}', which is parallel to '{other}' (parallel; {_UNTIE})"
                    )
            d = _direction(graph.part(ref))
            for n in others:
                if 1 - abs(float(_direction(graph.part(n)) @ d)) > PARALLEL_RAD:
                    raise PartGraphError(
                        "relations", f"{where} turns '{n}' out of parallel with '{ref}' (parallel; {_UNTIE})"
                    )
        elif r.kind is RelationKind.SAME_FLOOR:
            floor = floor_height(graph.part(ref))
            for n in others:
                if abs(floor_height(graph.part(n)) - floor) > FLOOR_REL * size:
                    raise PartGraphError(
                        "relations",
                        f"{where} takes '{n}' off the floor it shares with '{ref}' at z = {floor:.3f} mm "
                        f"(same_floor; {_UNTIE})",
                    )
