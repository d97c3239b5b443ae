"""The page's requests (``POST /api/op``, a JSON object with an ``op``) checked and
applied to a :class:`~.session.Session`. Each returns the sentence the page shows; a bad
request is a BadInputError in one sentence, and the session is left as it was."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autosweep_cad.errors import BadInputError
from autosweep_cad.pipeline.studio.session import Session
from recognition.masks import Box, MaskClass

__all__ = ["ACTIONS", "EDIT_ARGUMENTS", "act"]

#: The operations of ``autosweep edit`` the page offers on a part, with what each takes
#: after ``NAME:PART:`` (``autosweep edit --help`` lists the same; ``add`` is not here: it
#: takes a part's JSON, not a part). ``set`` is ``--set PART.PATH=VALUE``.
EDIT_ARGUMENTS = {
    "scale": "FACTOR (uniform, with the part's children)",
    "stretch": "FACTOR (along the axis only)",
    "length": "MM (the axis's arc length)",
    "height": "MM (extent along Z)",
    "size": "radius=MM | width=MM,height=MM[,angle_deg=DEG]",
    "taper": "RATIO | S0,S1,... (end/start scale, or the scale law)",
    "bend": "DEGREES (the axis into an arc; 0 straightens)",
    "straighten": "",
    "move": "DX,DY,DZ (with the part's children)",
    "rotate": "AXIS:DEGREES[:X,Y,Z] (AXIS x, y, z or ax,ay,az)",
    "swap": "[radius=MM | width=MM,height=MM] (circle <-> rectangle)",
    "duplicate": "NEW_NAME[:DX,DY,DZ]",
    "delete": "",
    "set": "PATH=VALUE (a field of the part, e.g. profile.radius=30)",
}


def _text(doc: dict, key: str, op: str) -> str:
    value = doc.get(key)
    if not isinstance(value, str) or not value or len(value) > 100:
        raise BadInputError(op, f"needs {key} (a name)")
    return value


def _parts_left(session: Session) -> str:
    n = len(session.current.result.graph.parts)
    return f"{n} part{'s' if n != 1 else ''}"


def _dropped(session: Session) -> str:
    """What a correction that re-fitted the masks says of the number edits it dropped."""
    n = len(session.current.dropped)
    if not n:
        return ""
    edits = f"{n} number edit{'s were' if n != 1 else ' was'}"
    return f" The model's {edits} dropped: a correction of the masks fits the model to them again."


def _delete_part(session: Session, doc: dict) -> str:
    part = _text(doc, "part", "delete_part")
    session.delete_part(part)
    return f"Deleted {part}; the model has {_parts_left(session)} now.{_dropped(session)}"


def _delete_mask(session: Session, doc: dict) -> str:
    mask = _text(doc, "mask", "delete_mask")
    session.delete_mask(mask)
    return f"Deleted mask {mask}; the model has {_parts_left(session)} now.{_dropped(session)}"


def _mask_class(value: Any, op: str) -> MaskClass:
    try:
        return MaskClass(value)
    except ValueError:
        raise BadInputError(op, f"class must be one of {', '.join(c.value for c in MaskClass)}") from None


def _set_class(session: Session, doc: dict) -> str:
    mask = _text(doc, "mask", "set_class")
    cls = _mask_class(doc.get("cls"), "set_class")
    session.set_class(mask, cls)
    name = session.current.note.split()[-1]
    return f"{mask} is a {cls.value.replace('_', ' ')} mask now ({name}).{_dropped(session)}"


def _box(session: Session, doc: dict) -> str:
    value = doc.get("box")
    if not (
        isinstance(value, list)
        and len(value) == 4
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        raise BadInputError("box", "must be four whole pixel numbers X0, Y0, X1, Y1")
    box = Box.parse(",".join(str(v) for v in value), where="box")
    cls = _mask_class(doc.get("cls", MaskClass.CYLINDER_BODY.value), "box")
    session.add_box(box, cls)
    note = session.current.note
    return f"{note[0].upper()}{note[1:]}; the model has {_parts_left(session)} now.{_dropped(session)}"


def _stroke_points(
    doc: dict, key: str, count: int | None, *, name: str | None = None, least: int = 2, most: int = 1000
) -> list[list[float]]:
    """``doc[key]``: ``count`` (None: ``least`` to ``most``) [x, y] pixel pairs, or
    BadInputError naming the stroke (``name``, default ``key``)."""
    value = doc.get(key)
    n = f"{count} [x, y] points" if count is not None else f"{least} to {most} [x, y] points"
    bad = BadInputError(f"{name or key} stroke", f"must be {n} in photo pixels")
    if not isinstance(value, list) or not (len(value) == count if count is not None else least <= len(value) <= most):
        raise bad
    points = []
    for p in value:
        if not (isinstance(p, list) and len(p) == 2):
            raise bad
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p):
            raise bad
        points.append([float(p[0]), float(p[1])])
    return points


def _strokes(session: Session, doc: dict) -> str:
    from recognition.modeling.strokes import BoxStrokes, CylinderStrokes

    kind = doc.get("kind", "cylinder")
    axis = _stroke_points(doc, "axis", None)
    if kind == "cylinder":
        strokes: CylinderStrokes | BoxStrokes = CylinderStrokes(
            _stroke_points(doc, "across", 2), _stroke_points(doc, "width", 1)[0], axis
        )
    elif kind == "cuboid":
        strokes = BoxStrokes(_stroke_points(doc, "corners", 3), axis)
    else:
        raise BadInputError("strokes", "kind must be cylinder or cuboid")
    session.add_strokes(strokes)
    note = session.current.note
    return f"{note[0].upper()}{note[1:]}; the model has {_parts_left(session)} now.{_dropped(session)}"


def _paint(session: Session, doc: dict) -> str:
    from autosweep_cad.pipeline.studio.corrections import BRUSH_POINTS, BRUSH_RADIUS_PX

    mask = doc.get("mask") or None
    if mask is not None and (not isinstance(mask, str) or len(mask) > 100):
        raise BadInputError("paint", "mask must be a mask's name, or null to paint a new mask")
    cls = None if doc.get("cls") is None else _mask_class(doc["cls"], "paint")
    radius = doc.get("radius")
    if isinstance(radius, bool) or not isinstance(radius, int):
        low, high = BRUSH_RADIUS_PX
        raise BadInputError("brush", f"its radius must be a whole number of px from {low} to {high}")
    erase = doc.get("erase", False)
    if not isinstance(erase, bool):
        raise BadInputError("paint", "erase must be true or false")
    points = _stroke_points(doc, "points", None, name="brush", least=BRUSH_POINTS[0], most=BRUSH_POINTS[1])
    session.paint(mask, points, radius, erase=erase, cls=cls)
    note = session.current.note
    return f"{note[0].upper()}{note[1:]}; the model has {_parts_left(session)} now.{_dropped(session)}"


def _dimension(session: Session, doc: dict) -> str:
    from autosweep_cad.pipeline.studio.corrections import Measure

    part = doc.get("part") or None
    if part is not None and not isinstance(part, str):
        raise BadInputError("dimension", "part must be a part's name, or empty for the whole model")
    try:
        measure = Measure(doc.get("measure", Measure.HEIGHT.value))
    except ValueError:
        raise BadInputError("dimension", f"measure must be one of {', '.join(m.value for m in Measure)}") from None
    mm = doc.get("mm")
    if isinstance(mm, bool) or not isinstance(mm, (int, float)):
        raise BadInputError(f"{measure.value} of {part or 'the model'}", "must be a length in mm greater than 0")
    session.set_dimension(part, measure, float(mm))
    return f"Scaled the model: the {session.current.note}."


def _assign_profile(session: Session, doc: dict) -> str:
    profile = _text(doc, "profile", "assign_profile")
    body = doc.get("body") or None
    if body is not None and (not isinstance(body, str) or len(body) > 100):
        raise BadInputError("assign_profile", "body must be a body mask's name, or empty to let the labelling choose")
    session.assign_profile(profile, body)
    part = next((p for p, names in session.current.result.sources.items() if profile in names), None)
    where = f"it is {part}'s profile" if part is not None else "no part is modeled from it"
    told = f"{profile} belongs to {body}" if body is not None else f"The labelling chooses {profile}'s body again"
    return f"{told}; {where}, and the model has {_parts_left(session)}.{_dropped(session)}"


def _edit(session: Session, doc: dict) -> str:
    from autosweep_cad.pipeline.studio.corrections import spelled

    part = _text(doc, "part", "edit")
    operation = doc.get("operation")
    if operation not in EDIT_ARGUMENTS:
        raise BadInputError("edit", f"operation must be one of {', '.join(EDIT_ARGUMENTS)}")
    args = doc.get("args") or ""
    if not isinstance(args, str):
        raise BadInputError(f"{operation} {part}", "its arguments must be text, as autosweep edit takes them")
    args = args.strip()
    if operation == "set":
        if not args:
            raise BadInputError(f"set {part}", "needs PATH=VALUE, e.g. profile.radius=30")
        session.edit("set", f"{part}.{args}")
    else:
        session.edit("op", f"{operation}:{part}" + (f":{args}" if args else ""))
    edits = session.current.work.edits
    n = len(edits)
    return f"Applied {spelled(edits[-1])}; the model has {n} number edit{'s' if n != 1 else ''} now."


def _undo(session: Session, doc: dict) -> str:
    note = session.current.note
    session.undo()
    return f"Undid: {note}."


def _redo(session: Session, doc: dict) -> str:
    session.redo()
    return f"Redid: {session.current.note}."


def _save(session: Session, doc: dict) -> str:
    out = session.save()
    return f"Saved to {out}; `autosweep studio {out}` reopens it."


def _revert(session: Session, doc: dict) -> str:
    session.revert()
    return f"Reverted to what {session.out} holds."


ACTIONS: dict[str, Callable[[Session, dict], str]] = {
    "delete_part": _delete_part,
    "delete_mask": _delete_mask,
    "set_class": _set_class,
    "box": _box,
    "strokes": _strokes,
    "paint": _paint,
    "dimension": _dimension,
    "assign_profile": _assign_profile,
    "edit": _edit,
    "undo": _undo,
    "redo": _redo,
    "save": _save,
    "revert": _revert,
}


def act(session: Session, doc: Any) -> str:
    """Apply one request of the page; returns the sentence to show."""
    if not isinstance(doc, dict) or not isinstance(doc.get("op"), str):
        raise BadInputError("request", "must be a JSON object with an op")
    action = ACTIONS.get(doc["op"])
    if action is None:
        raise BadInputError(f"op {doc['op']:.40}", f"is not one of {', '.join(ACTIONS)}")
    return action(session, doc)
