"""Coaxial relations in the part graph: recorded, validated, kept by edits (a base carries
its stack, a member may slide along the shared axis but not leave it), narrowed when a
member goes, and shown in the emitted scripts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autosweep_cad import edit as E
from autosweep_cad.errors import PartGraphError
from autosweep_cad.files.scripts import build123d_script
from autosweep_cad.graph import CurveKind, PartGraph, Relation, RelationKind, load_graph, save_graph
from tests.helpers import ROOT, arc_points, cylinder, graph

LAMP = ROOT / "samples" / "lamp.json"


def stack() -> PartGraph:
    """A base and a pot on one axis, neither the other's child (as recognition records a
    stack placed by its shared axis), and a handle hanging from the pot."""
    g = graph(
        cylinder("base", 40.0, ((0, 0, 0), (0, 0, 10))),
        cylinder("pot", 25.0, ((0, 0, 30), (0, 0, 90))),
        cylinder("knob", 3.0, ((0, 0, 90), (0, 0, 96)), parent="pot"),
    )
    from dataclasses import replace

    return replace(g, relations=(Relation(RelationKind.COAXIAL, ("base", "pot")),)).validated()


def points(g, name):
    return np.array(g.part(name).trajectory.points)


def test_relations_round_trip_and_are_optional(tmp_path):
    g = stack()
    save_graph(g, tmp_path / "g.json")
    assert load_graph(tmp_path / "g.json") == g
    doc = json.loads((tmp_path / "g.json").read_text())
    assert doc["relations"] == [{"kind": "coaxial", "parts": ["base", "pot"]}]
    # A graph without relations writes none (older files stay byte-identical).
    assert "relations" not in graph(cylinder()).to_dict()
    assert load_graph(LAMP).relations[0].parts == ("base_0", "stem_0", "shade_0")


@pytest.mark.parametrize(
    "relation, match",
    [
        ({"kind": "coaxial", "parts": ["base", "lid"]}, "no part named 'lid'"),
        ({"kind": "coaxial", "parts": ["base", "base"]}, "named twice"),
        ({"kind": "coaxial", "parts": ["base"]}, "relations"),
        ({"kind": "parallel", "parts": ["base", "pot"]}, "relations"),
    ],
)
def test_bad_relations_are_refused(relation, match):
    doc = stack().to_dict()
    doc["relations"] = [relation]
    with pytest.raises(PartGraphError, match=match):
        PartGraph.from_dict(doc)


def test_a_coaxial_part_must_be_straight():
    g = graph(
        cylinder("base", 40.0), cylinder("arm", 5.0, arc_points(80, 60), scales=(1.0,) * 5, curve=CurveKind.SPLINE)
    )
    doc = g.to_dict()
    doc["relations"] = [{"kind": "coaxial", "parts": ["base", "arm"]}]
    with pytest.raises(PartGraphError, match="'arm' is not straight"):
        PartGraph.from_dict(doc)


def test_moving_or_turning_the_anchor_carries_the_stack():
    g = stack()
    moved = E.move(g, "base", (5.0, -2.0, 7.0))
    for name in ("base", "pot", "knob"):
        assert np.allclose(points(moved, name) - points(g, name), [5.0, -2.0, 7.0]), name
    turned = E.rotate(g, "base", "x", 30.0)
    d = points(turned, "base")[1] - points(turned, "base")[0]
    q = points(turned, "pot") - points(turned, "base")[0]
    across = q - np.outer(q @ d, d) / (d @ d)
    assert np.abs(across).max() < 1e-9  # still on the base's axis line


def test_a_member_slides_along_the_axis_but_may_not_leave_it():
    g = stack()
    up = E.move(g, "pot", (0.0, 0.0, 12.0))
    assert np.allclose(points(up, "pot")[:, 2], [42.0, 102.0])
    assert np.allclose(points(up, "base"), points(g, "base"))  # a member does not carry the anchor
    with pytest.raises(PartGraphError, match="move pot takes 'pot' off the axis it shares with 'base'"):
        E.move(g, "pot", (3.0, 0.0, 0.0))
    with pytest.raises(PartGraphError, match="bends 'pot'"):
        E.bend(g, "pot", 30.0)
    # Untied, the same move is the user's to make.
    free = E.set_value(g, "relations", [])
    assert free.relations == ()
    assert np.allclose(points(E.move(free, "pot", (3.0, 0.0, 0.0)), "pot")[:, 0], 3.0)


def test_shape_edits_keep_the_stack():
    g = stack()
    g2 = E.set_profile(E.set_length(g, "base", 20.0), "pot", radius=30.0)
    assert g2.relations == g.relations
    g3 = E.taper(g, "pot", 0.5)
    assert g3.relations == g.relations


def test_deleting_or_renaming_a_member_updates_the_relation():
    lamp = load_graph(LAMP)
    narrowed = E.delete(lamp, "shade_0")
    assert narrowed.relations[0].parts == ("base_0", "stem_0")
    gone = E.delete(E.delete(stack(), "knob"), "pot")
    assert gone.relations == ()
    renamed = E.set_value(lamp, "base_0.name", "foot")
    assert renamed.relations[0].parts == ("foot", "stem_0", "shade_0")
    assert renamed.part("stem_0").parent == "foot"
    placed = E.place(lamp, np.eye(3), (100.0, 0.0, 0.0), prefix="b_")
    assert placed.relations[0].parts == ("b_base_0", "b_stem_0", "b_shade_0")


def test_the_script_derives_the_stack_from_its_anchor():
    """The emitted parameters set each member's start from the anchor's: moving the base's
    start in the script moves the stem and the shade with it."""
    lamp = load_graph(LAMP)
    text = build123d_script(lamp)
    head = text.split("# --------------------------------------------------------------------------- parameters")[1]
    head = head.split("def scale_law")[0]
    assert "Coaxial with base_0" in head

    def run(block: str) -> dict:
        scope: dict = {}
        exec(block, scope)  # the parameter block is plain Python (dicts and tuples)
        return scope

    before = run(head)
    after = run(head.replace('"start": (0.0, 0.0, 0.0),  # placement', '"start": (10.0, 0.0, 5.0),  # placement', 1))
    for name in ("STEM_0", "SHADE_0"):
        assert np.allclose(before[name]["start"], lamp.part(name.lower()).trajectory.points[0])
        assert np.allclose(np.subtract(after[name]["start"], before[name]["start"]), [10.0, 0.0, 5.0])
