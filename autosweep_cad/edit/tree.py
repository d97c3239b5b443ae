"""Finding parts in a graph by name, and the check every edit ends with."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph import (
    Part,
    PartGraph,
)


def find_part(graph: PartGraph, name: str, where: str | None = None) -> Part:
    try:
        return graph.part(name)
    except KeyError:
        raise BadInputError(where or name, f"no part named '{name}' (parts: {', '.join(graph.names)})") from None


def children(graph: PartGraph, name: str) -> list[Part]:
    return [p for p in graph.parts if p.parent == name]


def subtree(graph: PartGraph, name: str) -> list[str]:
    """``name`` and every part below it, parents before children."""
    out, todo = [], [name]
    while todo:
        n = todo.pop(0)
        out.append(n)
        todo.extend(c.name for c in children(graph, n))
    return out


def replace_parts(graph: PartGraph, new: dict[str, Part]) -> PartGraph:
    return replace(graph, parts=tuple(new.get(p.name, p) for p in graph.parts))


def finish(graph: PartGraph, changed: Iterable[str], where: str) -> PartGraph:
    """Validate the edited graph and refuse sweeps that would self-intersect."""
    from autosweep_cad.graph.axis import check_sweep

    graph = graph.validated()
    for name in changed:
        if name in graph.names:
            try:
                check_sweep(graph.part(name))
            except PartGraphError as err:
                raise PartGraphError(err.where, f"{err.what} (after {where})") from err
    return graph
