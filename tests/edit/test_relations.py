"""Relations in the part graph: recorded, validated, kept by edits, narrowed when a
member goes, and shown in the emitted scripts. Coaxial: a base carries its stack, a
member may slide along the shared axis but not leave it. Parallel and same floor: a
table's legs may move across the floor or change shape above it, but not turn out of
parallel or leave the floor; the top carries them all."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autosweep_cad import edit as E
from autosweep_cad.errors import PartGraphError
from autosweep_cad.files.scripts import build123d_script
from autosweep_cad.graph import (
    CurveKind,
    PartGraph,
    Relation,
    RelationKind,
    TrajectoryPlane,
    load_graph,
    save_graph,
)
from tests.helpers import ROOT, arc_points, cuboid, cylinder, graph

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
        ({"kind": "perpendicular", "parts": ["base", "pot"]}, "relations"),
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


# ----------------------------------------------------------------- parallel, same floor

LEGS = ("leg_0", "leg_1", "leg_2", "leg_3")
#: Where the table's legs stand and how tall they are (mm).
CORNERS = ((-50.0, -30.0), (50.0, -30.0), (50.0, 30.0), (-50.0, 30.0))
LEG_MM = 70.0


def table() -> PartGraph:
    """A top on four legs that rise from the floor (z = 0) to its underside, parallel and
    on one floor as the relations say, each the top's child."""
    from dataclasses import replace

    top = cuboid("top", 120.0, 80.0, ((0, 0, LEG_MM), (0, 0, LEG_MM + 5)))
    legs = [
        cylinder(n, 4.0, ((x, y, 0), (x, y, LEG_MM)), plane=TrajectoryPlane((x, y, 0.0), (0.0, 1.0, 0.0)), parent="top")
        for n, (x, y) in zip(LEGS, CORNERS)
    ]
    g = graph(top, *legs)
    return replace(
        g, relations=(Relation(RelationKind.PARALLEL, LEGS), Relation(RelationKind.SAME_FLOOR, LEGS))
    ).validated()


def feet(g: PartGraph) -> list[float]:
    return [min(p[2] for p in g.part(n).trajectory.points) for n in LEGS if n in g.names]


def test_leg_relations_round_trip():
    g = table()
    doc = g.to_dict()
    assert doc["relations"] == [
        {"kind": "parallel", "parts": list(LEGS)},
        {"kind": "same_floor", "parts": list(LEGS)},
    ]
    assert PartGraph.from_json(g.to_json()) == g


def test_a_parallel_part_must_be_straight_but_one_on_the_floor_need_not():
    arm = cylinder("arm", 5.0, arc_points(80, 60), scales=(1.0,) * 5, curve=CurveKind.SPLINE)
    doc = graph(cylinder("base", 40.0), arm).to_dict()
    doc["relations"] = [{"kind": "parallel", "parts": ["base", "arm"]}]
    with pytest.raises(PartGraphError, match="'arm' is not straight, so it has no axis to keep parallel"):
        PartGraph.from_dict(doc)
    doc["relations"] = [{"kind": "same_floor", "parts": ["base", "arm"]}]
    assert PartGraph.from_dict(doc).relations[0].kind is RelationKind.SAME_FLOOR


def test_a_leg_moves_across_the_floor_or_changes_shape_above_it():
    g = table()
    across = E.move(g, "leg_1", (5.0, -3.0, 0.0))
    assert np.allclose(points(across, "leg_1")[:, :2], np.add(CORNERS[1], (5.0, -3.0)))
    assert across.relations == g.relations and feet(across) == [0.0] * 4
    # The legs rise from the floor, so lengthening one about its first point keeps its
    # foot there (the others are untouched).
    longer = E.set_length(g, "leg_2", 90.0)
    assert points(longer, "leg_2")[1, 2] == pytest.approx(90.0) and feet(longer) == [0.0] * 4
    thicker = E.set_profile(E.taper(g, "leg_3", 0.5), "leg_3", radius=6.0)
    assert thicker.relations == g.relations


def test_an_edit_that_lifts_or_turns_a_leg_is_refused():
    g = table()
    with pytest.raises(
        PartGraphError,
        match=r"^relations: move leg_1 takes 'leg_1' off the floor it shares with 'leg_0' at z = 0\.000 mm "
        r"\(same_floor; --set relations=\[\] unties them\)$",
    ):
        E.move(g, "leg_1", (0.0, 0.0, 4.0))
    with pytest.raises(PartGraphError, match=r"rotate leg_2 turns 'leg_2' out of parallel with 'leg_0' \(parallel;"):
        E.rotate(g, "leg_2", "x", 10.0)
    with pytest.raises(PartGraphError, match=r"bend leg_0 bends 'leg_0', which is parallel to 'leg_1'"):
        E.bend(g, "leg_0", 30.0)
    # Untied, the same move is the user's to make.
    free = E.set_value(g, "relations", [])
    assert feet(E.move(free, "leg_1", (0.0, 0.0, 4.0)))[1] == pytest.approx(4.0)


def test_the_top_carries_its_legs_on_their_floor():
    g = table()
    raised = E.move(g, "top", (10.0, 0.0, 25.0))
    assert feet(raised) == [25.0] * 4 and raised.relations == g.relations
    spun = E.rotate(g, "top", "z", 30.0)
    assert np.allclose(feet(spun), 0.0, atol=1e-9) and spun.relations == g.relations
    # Tipped over, the table no longer stands on one floor: refused.
    with pytest.raises(PartGraphError, match=r"rotate top takes 'leg_2' off the floor it shares with 'leg_0'"):
        E.rotate(g, "top", "x", 20.0)


def test_deleting_legs_narrows_the_leg_relations():
    g = table()
    three = E.delete(g, "leg_3")
    assert [r.parts for r in three.relations] == [LEGS[:3], LEGS[:3]]
    one = E.delete(E.delete(three, "leg_2"), "leg_1")
    assert one.relations == ()


def _parameter_block(text: str) -> dict:
    head = text.split("# --------------------------------------------------------------------------- parameters")[1]
    scope: dict = {}
    exec(head.split("def scale_law")[0], scope)  # the parameter block is plain Python
    return scope


def test_the_script_derives_the_legs_from_one_floor_and_one_direction():
    g = table()
    text = build123d_script(g)
    assert "# Parallel to leg_0: leg_1, leg_2, leg_3 keep its direction" in text
    assert "# Same floor: leg_0, leg_1, leg_2, leg_3 stand on z = FLOOR_0" in text
    before = _parameter_block(text)
    for n in LEGS:
        assert np.allclose(before[n.upper()]["start"], g.part(n).trajectory.points[0]), n
    # Raise the floor, and turn the first leg: every leg follows both.
    edited = text.replace("FLOOR_0 = 0.0", "FLOOR_0 = 12.0", 1)
    at = edited.index("LEG_0 = {")
    edited = edited[:at] + edited[at:].replace('"direction": (0.0, 0.0, 1.0),', '"direction": (0.0, 0.6, 0.8),', 1)
    after = _parameter_block(edited)
    for n in LEGS:
        assert np.allclose(after[n.upper()]["direction"], (0.0, 0.6, 0.8)), n
        assert after[n.upper()]["start"][2] == pytest.approx(12.0), n


@pytest.mark.parametrize("script", ["model_build123d.py", "model_cadquery.py"])
def test_a_table_script_builds_the_same_solids(tmp_path, script):
    pytest.importorskip("cadquery" if "cadquery" in script else "build123d")
    from autosweep_cad.files.scripts import write_scripts
    from tests.files.test_scripts import assert_builds_as_the_model

    g = table()
    write_scripts(g, tmp_path)
    assert_builds_as_the_model(g, tmp_path, script)
