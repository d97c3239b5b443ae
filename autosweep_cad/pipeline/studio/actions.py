"""The page's requests (``POST /api/op``, a JSON object with an ``op``) checked and
applied to a :class:`~.session.Session`. Each returns the sentence the page shows; a bad
request is a BadInputError in one sentence, and the session is left as it was."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autosweep_cad.errors import BadInputError
from autosweep_cad.pipeline.studio.session import Session
from recognition.masks import Box, MaskClass

__all__ = ["ACTIONS", "act"]


def _text(doc: dict, key: str, op: str) -> str:
    value = doc.get(key)
    if not isinstance(value, str) or not value or len(value) > 100:
        raise BadInputError(op, f"needs {key} (a name)")
    return value


def _parts_left(session: Session) -> str:
    n = len(session.current.result.graph.parts)
    return f"{n} part{'s' if n != 1 else ''}"


def _delete_part(session: Session, doc: dict) -> str:
    part = _text(doc, "part", "delete_part")
    session.delete_part(part)
    return f"Deleted {part}; the model has {_parts_left(session)} now."


def _delete_mask(session: Session, doc: dict) -> str:
    mask = _text(doc, "mask", "delete_mask")
    session.delete_mask(mask)
    return f"Deleted mask {mask}; the model has {_parts_left(session)} now."


def _mask_class(value: Any, op: str) -> MaskClass:
    try:
        return MaskClass(value)
    except ValueError:
        raise BadInputError(op, f"class must be one of {', '.join(c.value for c in MaskClass)}") from None


def _set_class(session: Session, doc: dict) -> str:
    mask = _text(doc, "mask", "set_class")
    cls = _mask_class(doc.get("cls"), "set_class")
    session.set_class(mask, cls)
    return f"{mask} is a {cls.value.replace('_', ' ')} mask now ({session.current.note.split()[-1]})."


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
    return f"{session.current.note[0].upper()}{session.current.note[1:]}; the model has {_parts_left(session)} now."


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
    "dimension": _dimension,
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
