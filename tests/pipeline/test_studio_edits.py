"""The studio's second increment without a browser: a part's numbers changed through
`autosweep edit`'s own operations (the fit kept, the edit library's graph built), and a
profile assigned to the body the user chooses (the masks fitted again with that pair
forced; `fit_parts(..., assign=...)` at the modeling stage, checked here on a generated
mug).

The session tests run on the sample mug from its true masks (``mug_studio``, shared);
each test undoes what it did and leaves OUT as the first version saves it.
"""

from __future__ import annotations

import json

import pytest

from autosweep_cad.edit import OPERATIONS, apply_op, edit_graph
from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import Circle, load_graph
from autosweep_cad.pipeline.studio.actions import EDIT_ARGUMENTS, act
from autosweep_cad.pipeline.studio.corrections import Measure, measured
from autosweep_cad.pipeline.studio.session import STUDIO_FILE, Session
from autosweep_cad.pipeline.studio.view import describe
from recognition.masks import MaskClass, read_masks
from recognition.modeling import fit_parts, graph_from_fit
from recognition.modeling.labelling import label_instances
from tests.pipeline.test_studio import _saved_by_hand

#: The generated mug: seed 3 of the synthetic engine's mugs (no clutter) has a body
#: (cylinder_body_0, ~14000 px), a handle (cylinder_body_1, ~1300 px) and the rim's
#: profile (cylinder_profile_0), which the labelling puts on the body.
SCENE_SEED = 3
#: On the sample mug's true masks: the body is cylinder_body_1, the handle cylinder_body_0.
PROFILE, BODY, HANDLE = "cylinder_profile_0", "cylinder_body_1", "cylinder_body_0"


@pytest.fixture(scope="module")
def mug_masks(tmp_path_factory):
    from recognition.synth.engine import SynthConfig, write_scene

    out = tmp_path_factory.mktemp("synth")
    write_scene(SynthConfig(count=1, seed=SCENE_SEED, families=("mug",), clutter=False), 0, out)
    return read_masks(out / "scene_000000" / "masks")


def _graph_json(masks, **kw) -> str:
    return json.dumps(graph_from_fit(fit_parts(masks, focal_px=300.0, **kw)).graph.to_dict(), sort_keys=True)


# ------------------------------------------------------------------ the modeling stage's assign


def test_a_forced_profile_caps_the_body_it_is_given(mug_masks):
    chosen = label_instances(mug_masks)
    assert [p.name for p in chosen.profiles_of["cylinder_body_0"]] == ["cylinder_profile_0"]
    assert chosen.forced == frozenset()
    forced = label_instances(mug_masks, assign={"cylinder_profile_0": "cylinder_body_1"})
    assert [p.name for p in forced.profiles_of["cylinder_body_1"]] == ["cylinder_profile_0"]
    assert forced.profiles_of["cylinder_body_0"] == [] and forced.unassigned == []
    assert forced.forced == frozenset({"cylinder_profile_0"})
    # The body left without a profile hangs from the nearest one, as a handle does.
    assert forced.parent_of["cylinder_body_0"] == "cylinder_body_1"


def test_fit_parts_with_a_profile_forced_onto_the_wrong_body_and_back(mug_masks):
    labelled = fit_parts(mug_masks, focal_px=300.0)
    wrong = fit_parts(mug_masks, focal_px=300.0, assign={"cylinder_profile_0": "cylinder_body_1"})
    sources = graph_from_fit(labelled).sources
    assert sources["body_0"] == ("cylinder_body_0", "cylinder_profile_0")
    moved = graph_from_fit(wrong).sources
    assert ("cylinder_body_1", "cylinder_profile_0") in moved.values()
    assert ("cylinder_body_0",) in moved.values()  # the real body, now profile-less
    assert _graph_json(mug_masks, assign={"cylinder_profile_0": "cylinder_body_1"}) != _graph_json(mug_masks)
    # Forced onto the body the labelling chooses, or no pairs at all: the labelling's model.
    plain = _graph_json(mug_masks)
    assert _graph_json(mug_masks, assign={"cylinder_profile_0": "cylinder_body_0"}) == plain
    assert _graph_json(mug_masks, assign={}) == plain
    assert _graph_json(mug_masks, assign=None) == plain


@pytest.mark.parametrize(
    ("assign", "error"),
    [
        ({"cylinder_profile_7": "cylinder_body_0"}, r"^profile cylinder_profile_7: no such profile mask \(profiles: "),
        ({"cylinder_body_1": "cylinder_body_0"}, r"^profile cylinder_body_1: no such profile mask"),
        ({"cylinder_profile_0": "cylinder_profile_0"}, r"^body cylinder_profile_0: no such body mask \(bodies: "),
    ],
)
def test_a_forced_pair_must_name_a_profile_and_a_body(mug_masks, assign, error):
    with pytest.raises(BadInputError, match=error):
        fit_parts(mug_masks, focal_px=300.0, assign=assign)


# ------------------------------------------------------------------ number edits in the session


def test_the_page_offers_every_edit_operation_but_add():
    assert set(EDIT_ARGUMENTS) == (set(OPERATIONS) - {"add"}) | {"set"}


def test_an_edit_is_the_edit_librarys_graph_built_without_fitting_again(studio):
    before = studio.current
    v = studio.edit("op", "size:body_0:radius=40")
    assert v.fit is before.fit and v.work.edits == (("op", "size:body_0:radius=40"),)
    assert v.result.graph.part("body_0").profile == Circle(40.0)
    # The very graph the library makes of the fitted one (the build adds only confidences).
    expected = apply_op(graph_from_fit(before.fit, size_mm=before.work.size_mm, name="mug").graph, v.work.edits[0][1])
    for got, want in zip(v.result.graph.parts, expected.parts, strict=True):
        assert got.to_dict() | {"confidence": None} == want.to_dict() | {"confidence": None}
    assert load_graph(v.folder / "parts.json") == v.result.graph  # the files are the edited model's
    assert v.result.sources == before.result.sources
    # --set is the library's too; edits stack in the order given.
    w = studio.edit("set", "body_0.profile.radius=30")
    assert w.result.graph.part("body_0").profile == Circle(30.0) and len(w.work.edits) == 2
    state = describe(studio, w)
    assert state["edits"] == ["--op size:body_0:radius=40", "--set body_0.profile.radius=30"]
    assert next(p for p in state["parts"] if p["name"] == "body_0")["profile_mm"] == "⌀ 60.0"
    assert studio.undo() is v and studio.undo() is before and studio.redo() is v


@pytest.mark.parametrize(
    ("kind", "text", "error"),
    [
        ("op", "scale:body_0:x", r"^scale body_0: the factor must be a number > 0 \(got 'x'\)$"),
        ("op", "scale:wing_0:2", r"^scale wing_0: no part named 'wing_0' \(parts: body_0, handle_0\)$"),
        ("op", "fly:body_0", r"^--op fly:body_0: unknown operation 'fly'"),
        ("set", 'body_0.profile.radius="a"', r'^body_0\.profile\.radius: must be a number \(got "a"\)$'),
        ("set", "body_0.profile.radius=-3", r"^body_0\.profile\.radius: must be > 0 \(got -3\)$"),  # PartGraphError
        ("op", "add:/etc/passwd", r"^--op add:/etc/passwd: adds a part from its JSON, which the studio does not take"),
        ("op", "scale:body_0:2\nscale:body_0:3", r"^--op: must be one line"),
        ("run", "scale:body_0:2", r"^edit: is an op"),
    ],
)
def test_a_bad_edit_is_the_librarys_sentence_and_the_model_stays(studio, kind, text, error):
    before = studio.current
    with pytest.raises(BadInputError, match=error) as err:
        studio.edit(kind, text)
    assert "\n" not in str(err.value)
    assert studio.current is before


def test_a_correction_of_the_masks_drops_the_number_edits_of_the_parts_it_changes_and_says_so(studio):
    studio.edit("op", "scale:handle_0:1.1")
    message = act(studio, {"op": "edit", "part": "body_0", "operation": "size", "args": "radius=40"})
    assert message == "Applied --op size:body_0:radius=40; the model has 2 number edits now."
    edited = studio.current
    # The handle's masks go with it, and its edit; the body's masks stay, and its edit.
    message = act(studio, {"op": "delete_part", "part": "handle_0"})
    v = studio.current
    assert v.work.edits == (("op", "size:body_0:radius=40"),) and v.dropped == (("op", "scale:handle_0:1.1"),)
    assert message.endswith(
        "The model's 1 number edit was dropped: a correction of the masks fits the model to them again."
    )
    assert v.result.graph.part("body_0").profile == Circle(40.0)
    assert studio.undo() is edited  # the edits come back with their version
    # The body's own mask deleted instead: its edit goes with it.
    v = studio.delete_mask(BODY)
    assert ("op", "size:body_0:radius=40") in v.dropped and ("op", "size:body_0:radius=40") not in v.work.edits
    assert all(p.profile != Circle(40.0) for p in v.result.graph.parts)
    assert studio.undo() is edited
    assert act(studio, {"op": "undo"}).startswith("Undid: applied --op size:body_0:radius=40")


def test_an_edit_on_a_part_a_dropped_edit_made_is_dropped_with_it(studio):
    # The handle's copy exists only through the duplicate edit, which the handle's
    # deleted mask takes away: the copy's own edit cannot be kept either.
    studio.edit("op", "duplicate:handle_0:handle_copy:0,0,10")
    studio.edit("op", "scale:handle_copy:1.2")
    edited = studio.edit("op", "size:body_0:radius=40")
    v = studio.delete_mask(HANDLE)
    assert v.work.edits == (("op", "size:body_0:radius=40"),)
    assert v.dropped == (("op", "duplicate:handle_0:handle_copy:0,0,10"), ("op", "scale:handle_copy:1.2"))
    assert "handle_copy" not in v.result.graph.names
    assert studio.undo() is edited


def test_a_handle_mask_made_a_cuboid_makes_a_square_handle(studio):
    # The class change reaches the part's kind: a cuboid body mask without a profile
    # hanging from the mug is swept with square sections.
    v = studio.set_class(HANDLE, MaskClass.CUBOID_BODY)
    (handle,) = [p for p in v.result.graph.parts if p.parent == "body_0"]
    assert handle.kind.value == "cuboid" and handle.profile.width == handle.profile.height
    studio.undo()


def test_a_new_dimension_keeps_the_number_edits(studio):
    studio.edit("op", "size:body_0:radius=40")
    v = studio.set_dimension("body_0", Measure.HEIGHT, 95.0)
    assert v.work.edits == (("op", "size:body_0:radius=40"),)
    assert v.result.graph.part("body_0").profile == Circle(40.0)
    assert measured(v.result.graph, "body_0", Measure.HEIGHT) == pytest.approx(95.0, rel=1e-3)
    # An edit in mm that holds the measure: no scale reaches it, and the model stays.
    # (At 80 mm the scaled handle would bend tighter than its section first, which is
    # refused as such.)
    held = studio.edit("op", "height:body_0:85")
    with pytest.raises(BadInputError, match=r"^height of body_0: scaling the model does not make it 95 mm"):
        studio.set_dimension("body_0", Measure.HEIGHT, 95.0)
    assert studio.current is held


def test_edits_are_saved_and_reopened(studio):
    studio.edit("op", "size:body_0:radius=40")
    v = studio.edit("op", "bend:handle_0:20")
    out = studio.save()
    try:
        doc = json.loads((out / STUDIO_FILE).read_text())
        assert doc["edits"] == [["op", "size:body_0:radius=40"], ["op", "bend:handle_0:20"]] and doc["assign"] == {}
        reopened = Session.reopen(out)
        try:
            assert reopened.current.work.edits == v.work.edits
            assert (reopened.current.folder / "parts.json").read_text() == (out / "parts.json").read_text()
            assert reopened.current.result.graph.part("body_0").profile == Circle(40.0)
        finally:
            reopened.close()
        # Revert brings the edits back as a new version.
        while studio.can_undo:
            studio.undo()
        assert studio.revert().work.edits == v.work.edits
    finally:
        while studio.can_undo:
            studio.undo()
        studio.save()


def test_the_same_edits_through_autosweep_edit_give_the_same_graph(studio):
    # The studio adds no edit of its own: `edit_graph` of the fitted graph is its graph.
    before = studio.current
    edits = [("op", "taper:body_0:0.8"), ("set", "handle_0.profile.radius=3.8")]
    for kind, text in edits:
        studio.edit(kind, text)
    want = edit_graph(graph_from_fit(before.fit, size_mm=before.work.size_mm, name="mug").graph, edits)
    got = studio.current.result.graph
    assert [p.to_dict() | {"confidence": None} for p in got.parts] == [
        p.to_dict() | {"confidence": None} for p in want.parts
    ]


# ------------------------------------------------------------------ a profile's body in the session


def test_a_profile_assigned_to_another_body_refits_and_can_be_released(studio):
    first = studio.current
    assert first.result.sources["body_0"] == (BODY, PROFILE)
    v = studio.assign_profile(PROFILE, HANDLE)
    assert v.work.assign == ((PROFILE, HANDLE),) and v.fit is not first.fit
    assert (HANDLE, PROFILE) in v.result.sources.values() and (BODY,) in v.result.sources.values()
    rows = {m["name"]: m for m in describe(studio, v)["masks"]}
    assert rows[PROFILE]["body"] == HANDLE and rows[PROFILE]["assigned"] == HANDLE
    assert rows[BODY]["body"] is None and rows[BODY]["assigned"] is None
    message = act(studio, {"op": "assign_profile", "profile": PROFILE, "body": ""})
    assert (
        message == f"The labelling chooses {PROFILE}'s body again; it is body_0's profile, and the model has 2 parts."
    )
    back = studio.current
    assert back.work.assign == ()
    assert (back.folder / "parts.json").read_text() == (first.folder / "parts.json").read_text()


@pytest.mark.parametrize(
    ("profile", "body", "error"),
    [
        (BODY, HANDLE, rf"^mask {BODY}: is a body mask: choose a profile"),
        (PROFILE, PROFILE, rf"^mask {PROFILE}: is a profile mask: a profile belongs to a body mask$"),
        ("cylinder_profile_5", BODY, r"^mask cylinder_profile_5: no such mask in this version$"),
        (PROFILE, "cuboid_body_3", r"^mask cuboid_body_3: no such mask in this version$"),
        (PROFILE, None, rf"^profile {PROFILE}: is not assigned by hand: the labelling already chooses its body$"),
    ],
)
def test_a_bad_assignment_is_one_sentence_and_the_model_stays(studio, profile, body, error):
    before = studio.current
    with pytest.raises(BadInputError, match=error):
        studio.assign_profile(profile, body)
    assert studio.current is before


def test_an_assignment_is_kept_by_later_corrections_saved_and_reopened(studio):
    studio.assign_profile(PROFILE, HANDLE)
    with pytest.raises(BadInputError, match=rf"^profile {PROFILE}: is already assigned to {HANDLE}$"):
        studio.assign_profile(PROFILE, HANDLE)
    edited = studio.edit("op", "scale:body_0:1.1")
    # A mask correction keeps the pair (and the number edit of body_0, which the pair
    # makes of the handle's mask and the profile, both untouched); re-classing the
    # profile takes its pair with it.
    assert edited.result.sources["body_0"] == (HANDLE, PROFILE)
    v = studio.delete_mask(BODY)
    assert v.work.assign == ((PROFILE, HANDLE),) and v.work.edits == edited.work.edits and v.dropped == ()
    studio.undo()
    assert studio.set_class(PROFILE, MaskClass.CUBOID_PROFILE).work.assign == ()
    studio.undo()
    out = studio.save()
    try:
        assert json.loads((out / STUDIO_FILE).read_text())["assign"] == {PROFILE: HANDLE}
        reopened = Session.reopen(out)
        try:
            assert reopened.current.work.assign == ((PROFILE, HANDLE),)
            assert reopened.current.work.edits == edited.work.edits
            assert (reopened.current.folder / "parts.json").read_text() == (out / "parts.json").read_text()
        finally:
            reopened.close()
    finally:
        while studio.can_undo:
            studio.undo()
        studio.save()


@pytest.mark.parametrize(
    ("doc", "what"),
    [
        (
            {"assign": {"cylinder_profile_0": "cylinder_body_7"}},
            "assigns a profile or a body that masks/ does not hold",
        ),
        ({"assign": ["cylinder_profile_0"]}, "assign is not a map of profile masks to body masks"),
        ({"edits": "scale:body_0:2"}, "edits are not a list of [op or set, text] pairs"),
        ({"edits": [["op", "add:/etc/passwd"]]}, "holds an edit the studio does not take"),
        ({"edits": [["op", "scale:wing_0:2"]]}, "what it holds cannot be modeled again (scale wing_0: no part named"),
    ],
)
def test_a_saved_folder_with_damaged_corrections_is_refused_in_one_line(tmp_path, doc, what):
    folder = _saved_by_hand(tmp_path / "out", **doc)
    with pytest.raises(BadInputError) as err:
        Session.reopen(folder)
    assert what in str(err.value) and str(err.value).startswith(str(folder)) and "\n" not in str(err.value)


def test_a_folder_saved_before_these_corrections_reopens(tmp_path):
    folder = _saved_by_hand(tmp_path / "out")  # no assign, no edits in its studio.json
    reopened = Session.reopen(folder)
    try:
        assert reopened.current.work.assign == () and reopened.current.work.edits == ()
    finally:
        reopened.close()
