"""Finding parts in a graph by name, and the check every edit ends with.

A part's *subtree* is what moves with it: its children, theirs, and the other members
of a coaxial relation it anchors (a lamp's shade moves with its base), so that the rigid
edits (move, rotate, uniform scale) keep a stack on its axis. :func:`finish` refuses an
edit that takes a member off the axis it shares (the relation names the way out:
``--set relations=[]``)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph import (
    CurveKind,
    Part,
    PartGraph,
    RelationKind,
)

#: A coaxial member stays on its anchor's axis line within this share of the model's
#: size, and parallel to it within this 1 - cos(angle) (about 0.08 degrees): numerical
#: slack, not a tolerance a user could use up.
COAXIAL_REL = 1e-6
COAXIAL_RAD = 1e-6


def find_part(graph: PartGraph, name: str, where: str | None = None) -> Part:
    try:
        return graph.part(name)
    except KeyError:
        raise BadInputError(where or name, f"no part named '{name}' (parts: {', '.join(graph.names)})") from None


def children(graph: PartGraph, name: str) -> list[Part]:
    return [p for p in graph.parts if p.parent == name]


def subtree(graph: PartGraph, name: str) -> list[str]:
    """``name`` and every part that moves with it: below it in parent chains, and the
    members of the coaxial relations it anchors (with what hangs from them)."""
    out, todo = [], [name]
    while todo:
        n = todo.pop(0)
        if n in out:
            continue
        out.append(n)
        todo.extend(c.name for c in children(graph, n))
        for r in graph.relations:
            if r.kind is RelationKind.COAXIAL and r.parts[0] == n:
                todo.extend(r.parts[1:])
    return out


def _check_coaxial(graph: PartGraph, where: str) -> None:
    import numpy as np

    if not graph.relations:
        return
    pts = np.array([pt for p in graph.parts for pt in p.trajectory.points], dtype=float)
    size = max(float(np.linalg.norm(np.ptp(pts, axis=0))), 1e-9)
    for r in graph.relations:
        if r.kind is not RelationKind.COAXIAL or not all(n in graph.names for n in r.parts):
            continue
        anchor = graph.part(r.parts[0])
        untie = "(coaxial; --set relations=[] unties them)"
        for n in r.parts:
            if graph.part(n).trajectory.curve is not CurveKind.LINE:
                raise PartGraphError(
                    "relations", f"{where} bends '{n}', which shares its axis with '{anchor.name}' {untie}"
                )
        a0, a1 = (np.asarray(anchor.trajectory.points[i], dtype=float) for i in (0, -1))
        d = (a1 - a0) / max(float(np.linalg.norm(a1 - a0)), 1e-300)
        for n in r.parts[1:]:
            q = np.asarray(graph.part(n).trajectory.points, dtype=float)[[0, -1]]
            off = (q - a0) - np.outer((q - a0) @ d, d)
            e = (q[1] - q[0]) / max(float(np.linalg.norm(q[1] - q[0])), 1e-300)
            if float(np.linalg.norm(off, axis=1).max()) > COAXIAL_REL * size or 1 - abs(float(e @ d)) > COAXIAL_RAD:
                raise PartGraphError(
                    "relations", f"{where} takes '{n}' off the axis it shares with '{anchor.name}' {untie}"
                )


def replace_parts(graph: PartGraph, new: dict[str, Part]) -> PartGraph:
    return replace(graph, parts=tuple(new.get(p.name, p) for p in graph.parts))


def finish(graph: PartGraph, changed: Iterable[str], where: str) -> PartGraph:
    """Validate the edited graph and refuse sweeps that would self-intersect."""
    from autosweep_cad.graph.axis import check_sweep

    _check_coaxial(graph, where)
    graph = graph.validated()
    for name in changed:
        if name in graph.names:
            try:
                check_sweep(graph.part(name))
            except PartGraphError as err:
                raise PartGraphError(err.where, f"{err.what} (after {where})") from err
    return graph
