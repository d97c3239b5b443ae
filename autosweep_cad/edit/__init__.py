"""Scripted edits of a part graph: change parts by name, then rebuild and export.

Every function takes a :class:`PartGraph` and returns a new, validated one (graphs are
frozen). Two levels:

* **Low level**, :func:`set_value`: a dotted path into the graph's JSON form and a typed
  value, ``set_value(g, "body_0.profile.radius", 30)``. The value must have the type of
  the field it replaces; the whole graph is then re-validated.
* **High level**, the operations a designer asks for: :func:`scale` (uniform or along
  the axis only), :func:`set_length`, :func:`set_height`, :func:`set_profile`,
  :func:`taper`, :func:`bend`, :func:`straighten`, :func:`move`, :func:`rotate`,
  :func:`swap_profile`, :func:`duplicate`, :func:`delete` and :func:`add`.

Parts stay attached to their parents. Rigid edits (move, rotate, uniform scale) carry
a part's whole subtree along. An edit that changes a part's shape re-attaches each child:
the child's trajectory ends that touch the parent (its *anchors*) are expressed in the
parent's sweep coordinates (arc-length fraction, angle around the axis, and the gap to
the surface, or for a point inside the depth below the nearest side or end cap) and
mapped onto the edited parent. One anchor moves the child rigidly; two anchors (a handle) stretch it
along the line between them and keep its reach. Grandchildren follow in turn.

Every edit is checked: a bad path, a value of the wrong type, an unknown part or an
edit that makes a sweep self-intersect raises :class:`BadInputError` (or its subclass
:class:`PartGraphError`) with a one-line message, before anything is written.

The CLI spellings (``--set PATH=VALUE`` and ``--op NAME:PART[:ARGS]``) are parsed by
:func:`parse_set` and :func:`apply_op`; :func:`edit_graph` applies a list of both.

Modules: :mod:`.paths` (the low level), :mod:`.attach` (re-attaching children),
:mod:`.tree` (parts by name, the final check) and :mod:`.operations` (the high level).
"""

from autosweep_cad.edit.operations import (
    OPERATIONS,
    add,
    apply_op,
    arc_length,
    bend,
    delete,
    duplicate,
    edit_graph,
    move,
    place,
    rotate,
    scale,
    set_height,
    set_length,
    set_profile,
    straighten,
    swap_profile,
    taper,
)
from autosweep_cad.edit.paths import parse_set, set_value

__all__ = [
    "OPERATIONS",
    "add",
    "apply_op",
    "arc_length",
    "bend",
    "delete",
    "duplicate",
    "edit_graph",
    "move",
    "parse_set",
    "place",
    "rotate",
    "scale",
    "set_height",
    "set_length",
    "set_profile",
    "set_value",
    "straighten",
    "swap_profile",
    "taper",
]
