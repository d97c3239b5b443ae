"""Finding parts in a graph by name, and the check every edit ends with.

A part's *subtree* is what moves with it: its children, theirs, and the other members
of a coaxial relation it anchors (a lamp's shade moves with its base), so that the rigid
edits (move, rotate, uniform scale) keep a stack on its axis. :func:`finish` refuses an
edit that takes a member off the axis it shares, turns a parallel member out of
parallel, or takes a member off the floor it shares (each refusal names the relation and
the way out: ``--set relations=[]``). Parallel and same-floor members carry nothing: a
leg moved across the floor stays on it, and the table's top, whose subtree holds every
leg, moves them all."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph import (
    Part,
    PartGraph,
    RelationKind,
)
from autosweep_cad.graph.relations import check_relations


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


def replace_parts(graph: PartGraph, new: dict[str, Part]) -> PartGraph:
    return replace(graph, parts=tuple(new.get(p.name, p) for p in graph.parts))


def finish(graph: PartGraph, changed: Iterable[str], where: str) -> PartGraph:
    """Validate the edited graph and refuse sweeps that would self-intersect."""
    from autosweep_cad.graph.axis import check_sweep

    changed = list(changed)
    check_relations(graph, changed, where)
    graph = graph.validated()
    for name in changed:
        if name in graph.names:
            try:
                check_sweep(graph.part(name))
            except PartGraphError as err:
                raise PartGraphError(err.where, f"{err.what} (after {where})") from err
    return graph
