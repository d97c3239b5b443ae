"""The low level of editing: a dotted path into the graph's JSON form and a typed value
(``set_value(g, "body_0.profile.radius", 30)``, ``--set PATH=VALUE``)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

from autosweep_cad.edit.attach import propagate
from autosweep_cad.edit.tree import finish, subtree
from autosweep_cad.errors import BadInputError, PartGraphError
from autosweep_cad.graph import (
    Part,
    PartGraph,
)


def _tokens(path: str) -> list[str | int]:
    """``body_0.trajectory.points[1][2]`` -> ['body_0', 'trajectory', 'points', 1, 2]."""
    out: list[str | int] = []
    for chunk in path.split("."):
        if not chunk:
            raise BadInputError(path, "empty name in the path")
        head, _, rest = chunk.partition("[")
        if head:
            out.append(head)
        if rest:
            for idx in ("[" + rest).split("[")[1:]:
                if not idx.endswith("]") or not idx[:-1].lstrip("-").isdigit():
                    raise BadInputError(path, f"bad index '[{idx}' (use [0], [1], ...)")
                out.append(int(idx[:-1]))
    return out


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, dict):
        return "an object"
    return "null"


def _coerce(old: Any, value: Any, where: str, raw: str | None) -> Any:
    """Check that ``value`` may replace ``old`` (same JSON type; strings/null interchange)."""
    if isinstance(old, bool) or isinstance(value, bool):
        if isinstance(old, bool) and isinstance(value, bool):
            return value
    elif isinstance(old, (int, float)):
        if isinstance(value, (int, float)):
            if not math.isfinite(float(value)):
                raise PartGraphError(where, f"must be a finite number (got {value})")
            return value
    elif old is None or isinstance(old, str):
        if value is None or isinstance(value, str):
            return value
        if raw is not None and isinstance(old, str):
            return raw  # a name like 123 given bare on the command line
    elif isinstance(old, list):
        if isinstance(value, list):
            return value
    elif isinstance(old, dict):
        if isinstance(value, dict):
            return value
    raise PartGraphError(where, f"must be {_type_name(old)} (got {_describe(value)})")


def _describe(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def set_value(graph: PartGraph, path: str, value: Any, *, raw: str | None = None) -> PartGraph:
    """Set the field at dotted ``path`` (``body_0.profile.radius``) to ``value``.

    The first name is a part (or ``name``/``camera``/``relations`` of the graph;
    ``relations=[]`` unties every part). ``value`` must have
    the JSON type of the value it replaces. Renaming a part renames its children's
    ``parent``. Children of a part whose shape changes are re-attached.
    """
    tokens = _tokens(path)
    doc = graph.to_dict()
    head = tokens[0]
    node, index = _head(graph, doc, head, path)
    keys = tokens[1:] if index is not None else tokens
    if not keys:
        raise BadInputError(path, "names a whole part: add a field, e.g. " + f"{head}.profile.radius")
    where = str(head)
    for k, key in enumerate(keys):
        last = k == len(keys) - 1
        if isinstance(key, int):
            if not isinstance(node, list):
                raise BadInputError(path, f"{where} is not a list")
            if not -len(node) <= key < len(node):
                raise BadInputError(path, f"no such index ({where} has {len(node)} items)")
            where = f"{where}[{key}]"
        else:
            if not isinstance(node, dict):
                raise BadInputError(path, f"{where} has no fields")
            if key not in node:
                raise BadInputError(path, f"unknown field '{key}' in {where} (fields: {', '.join(node)})")
            where = f"{where}.{key}" if where else key
        if last:
            node[key] = _coerce(node[key], value, path, raw)
        else:
            node = node[key]
    if index is not None and keys == ["name"] and isinstance(value, str):
        for pd in doc["parts"]:
            if pd["parent"] == head:
                pd["parent"] = value
        for rd in doc.get("relations", []):
            rd["parts"] = [value if n == head else n for n in rd["parts"]]
    edited = PartGraph.from_dict(doc)
    if index is None:
        return finish(edited, (), f"--set {path}")
    new_name = edited.parts[index].name
    base = graph if new_name == head else _rename(graph, str(head), new_name)
    edited = propagate(edited, base, [new_name])
    return finish(edited, subtree(edited, new_name), f"--set {path}")


def _head(graph: PartGraph, doc: dict, head: str | int, path: str) -> tuple[Any, int | None]:
    """Where a path starts: a part's object and its index, or the graph's (index None)."""
    if isinstance(head, str) and head in graph.names:
        index = graph.names.index(head)
        return doc["parts"][index], index
    if head in ("name", "camera", "relations"):
        doc.setdefault("relations", [])
        return doc, None
    raise BadInputError(path, f"no part named '{head}' (parts: {', '.join(graph.names)}; or name, camera, relations)")


def _rename(graph: PartGraph, old: str, new: str) -> PartGraph:
    def one(p: Part) -> Part:
        p = replace(p, name=new) if p.name == old else p
        return replace(p, parent=new) if p.parent == old else p

    relations = tuple(replace(r, parts=tuple(new if n == old else n for n in r.parts)) for r in graph.relations)
    return replace(graph, parts=tuple(one(p) for p in graph.parts), relations=relations)


def parse_set(text: str) -> tuple[str, Any, str]:
    """``PATH=VALUE`` -> (path, value, raw). VALUE is JSON, or else a bare string."""
    path, sep, raw = text.partition("=")
    path, raw = path.strip(), raw.strip()
    if not sep or not path:
        raise BadInputError(f"--set {text}", "expected PATH=VALUE, e.g. body_0.profile.radius=30")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return path, value, raw
