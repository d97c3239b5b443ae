"""The studio's brush without a browser: a round brush painted or erased along a stroke
into one mask (or painted as a new one), the masks fitted again, undo, and every bad
input in one sentence with the session left as it was.

The session tests run on the sample mug from its true masks (``mug_studio``, shared);
each test undoes what it did. Its handle's mask (``cylinder_body_0``, x 298..364,
y 243..347) is a C: an arm from the body at the top, down the right side, and an arm back
to the body at the bottom.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from autosweep_cad.edit.operations import arc_length
from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import Circle
from autosweep_cad.pipeline.studio.actions import act
from autosweep_cad.pipeline.studio.corrections import brush_stroke, brushed
from autosweep_cad.pipeline.studio.session import Session
from recognition.masks import MaskClass, read_masks
from tests.helpers import ROOT

MUG_MASKS = ROOT / "samples" / "mug_masks"
PROFILE, BODY, HANDLE = "cylinder_profile_0", "cylinder_body_1", "cylinder_body_0"
#: A stroke along the handle's bottom arm, and a radius that takes the whole arm.
BOTTOM_ARM = [[300.0, 338.0], [318.0, 339.0], [336.0, 338.0]]
ARM_RADIUS = 9
#: The arm's middle line, and a radius about half its thickness: it paints the arm back.
ARM_LINE = [[302.0, 336.0], [320.0, 338.0], [340.0, 335.0], [352.0, 330.0]]
LINE_RADIUS = 6
#: Across the handle's right side, half-way down: it would cut the C in two.
ACROSS_THE_SIDE = [[340.0, 300.0], [370.0, 300.0]]
FLOOR = [[40.0, 40.0], [80.0, 60.0]]  # the checkered floor in the top-left corner: no mask


def _distance_to_polyline(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) each pixel centre's distance to the polyline ``points`` (n, 2)."""
    ys, xs = np.mgrid[: shape[0], : shape[1]]
    centres = np.stack([xs + 0.5, ys + 0.5], axis=-1).reshape(-1, 2)
    best = np.linalg.norm(centres - points[0], axis=1)
    for p, q in pairwise(points):
        d = q - p
        t = np.clip(((centres - p) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(centres - (p + t[:, None] * d), axis=1))
    return best.reshape(shape)


@pytest.mark.parametrize(
    ("points", "radius"),
    [
        ([[10.5, 10.5]], 1),
        ([[10.3, 20.8]], 6),
        ([[5.0, 16.0], [40.0, 18.5]], 3),
        ([[3.0, 3.0], [30.0, 40.0], [55.0, 10.0], [60.0, 60.0]], 7),
        ([[-4.0, 30.0], [30.0, 67.0]], 5),  # off the photo by less than the radius: clipped
    ],
)
def test_the_brush_covers_the_pixels_within_its_radius_of_the_stroke(points, radius):
    # Within about half a pixel of the exact round brush (OpenCV draws to 1/16 px on
    # whole pixels).
    got = brush_stroke(points, radius, 64, 64)
    assert got.shape == (64, 64) and got.dtype == bool
    d = _distance_to_polyline(np.asarray(points, dtype=float), (64, 64))
    assert got[d <= radius - 0.5].all()
    assert not got[d > radius + 0.75].any()


@pytest.mark.parametrize(
    ("points", "radius", "error"),
    [
        ([[10, 10]], 0, r"^brush: its radius must be a whole number of px from 1 to 200 \(got 0\)$"),
        ([[10, 10]], 201, r"^brush: its radius must be a whole number of px from 1 to 200 \(got 201\)$"),
        ([[10, 10]], 2.5, r"^brush: its radius must be a whole number of px from 1 to 200 \(got 2\.5\)$"),
        ([[10, 10]], True, r"^brush: its radius must be a whole number of px"),
        ([], 5, r"^brush stroke: must be 1 to 5000 \[x, y\] points in photo pixels$"),
        ([[1.0, 2.0]] * 5001, 5, r"^brush stroke: must be 1 to 5000 \[x, y\] points"),
        ([[1.0, 2.0, 3.0]], 5, r"^brush stroke: must be 1 to 5000 \[x, y\] points"),
        ("down", 5, r"^brush stroke: must be 1 to 5000 \[x, y\] points"),
        ([[10.0, float("nan")]], 5, r"^brush stroke: its points must be finite numbers$"),
        ([[10, 10], [75, 10]], 10, r"^brush stroke: point \(75, 10\) is off the 64x64 photo by more than"),
        ([[-11, 10]], 10, r"^brush stroke: point \(-11, 10\) is off the 64x64 photo by more than"),
    ],
)
def test_a_bad_stroke_or_radius_is_one_sentence(points, radius, error):
    with pytest.raises(BadInputError, match=error):
        brush_stroke(points, radius, 64, 64)


def _mask(version, name: str) -> np.ndarray:
    return next(i.mask for i in version.work.masks.instances if i.name == name)


def test_erasing_part_of_the_handle_and_painting_it_back(studio):
    first = studio.current
    handle = _mask(first, HANDLE)
    whole = arc_length(first.result.graph.part("handle_0"))
    erased = studio.paint(HANDLE, BOTTOM_ARM, ARM_RADIUS, erase=True)
    assert erased.note == f"erased part of {HANDLE} (brush radius {ARM_RADIUS} px)"
    cut = _mask(erased, HANDLE)
    stroke = brush_stroke(BOTTOM_ARM, ARM_RADIUS, 512, 512)
    assert not (cut & stroke).any() and (cut <= handle).all()
    # Only the handle's mask changed (and the specks the erasing cut off, if any, went).
    assert (handle & ~stroke & ~cut).sum() <= 60
    for name in (BODY, PROFILE):
        assert _mask(erased, name) is _mask(first, name)
    assert [i.name for i in erased.work.masks.instances] == [i.name for i in first.work.masks.instances]
    # The handle fitted again to what is left: its axis is shorter by the bottom arm.
    assert arc_length(erased.result.graph.part("handle_0")) < 0.85 * whole
    painted = studio.paint(HANDLE, ARM_LINE, LINE_RADIUS)
    assert painted.note == f"painted {HANDLE} (brush radius {LINE_RADIUS} px)"
    back = _mask(painted, HANDLE)
    assert not (back & _mask(first, BODY)).any()  # a body takes no other body's pixels
    iou = (back & handle).sum() / (back | handle).sum()
    assert iou >= 0.85
    assert arc_length(painted.result.graph.part("handle_0")) == pytest.approx(whole, rel=0.1)
    assert studio.undo() is erased and studio.undo() is first and studio.redo() is erased


def test_a_new_mask_is_painted_under_the_next_free_name(studio):
    first = studio.current
    # A cuboid body on the floor beside the mug: a new part.
    v = studio.paint(None, [[420.0, 120.0], [470.0, 130.0]], 20, cls=MaskClass.CUBOID_BODY)
    assert v.note == "painted a new mask cuboid_body_0 (brush radius 20 px)"
    assert [i.name for i in v.work.masks.instances] == [*(i.name for i in first.work.masks.instances), "cuboid_body_0"]
    assert len(v.result.graph.parts) == len(first.result.graph.parts) + 1
    assert ("cuboid_body_0",) in v.result.sources.values()
    # Its next stroke goes into it; a second new one of that class is cuboid_body_1.
    w = studio.paint("cuboid_body_0", [[470.0, 130.0], [470.0, 180.0]], 20)
    assert _mask(w, "cuboid_body_0").sum() > _mask(v, "cuboid_body_0").sum()
    # A new body painted from the mug's body onto the floor takes only the floor's pixels.
    x = studio.paint(None, [[250.0, 370.0], [420.0, 370.0]], 4, cls=MaskClass.CYLINDER_BODY)
    new = _mask(x, "cylinder_body_2")
    assert new.any() and not (new & _mask(first, BODY)).any()
    studio.undo()
    studio.undo()
    assert studio.undo() is first


@pytest.mark.parametrize(
    ("mask", "points", "radius", "erase", "cls", "error"),
    [
        ("cylinder_body_7", BOTTOM_ARM, 5, False, None, r"^mask cylinder_body_7: no such mask in this version$"),
        (HANDLE, BOTTOM_ARM, 0, True, None, r"^brush: its radius must be a whole number of px from 1 to 200"),
        (HANDLE, BOTTOM_ARM, 201, False, None, r"^brush: its radius must be a whole number of px from 1 to 200"),
        (HANDLE, [], 5, False, None, r"^brush stroke: must be 1 to 5000 \[x, y\] points in photo pixels$"),
        (HANDLE, [[300.0, 338.0]] * 5001, 5, False, None, r"^brush stroke: must be 1 to 5000"),
        (HANDLE, [[300, 338], [900, 338]], 5, False, None, r"^brush stroke: point \(900, 338\) is off the 512x512"),
        (
            HANDLE,
            [[330.0, 295.0]],
            120,
            True,
            None,
            rf"^brush: erasing would leave mask {HANDLE} empty; delete it instead$",
        ),
        (HANDLE, FLOOR, 8, True, None, rf"^brush: erasing changes nothing in mask {HANDLE} \(the stroke misses it\)$"),
        (
            HANDLE,
            [[200.0, 300.0]],
            8,
            False,
            None,
            rf"^brush: painting changes nothing in mask {HANDLE} \(its pixels are in it already, or another body's\)$",
        ),
        (
            HANDLE,
            ACROSS_THE_SIDE,
            4,
            True,
            None,
            rf"^brush: erasing would leave mask {HANDLE} in 2 separate pieces; a mask is one region",
        ),
        (HANDLE, [[420.0, 80.0]], 10, False, None, rf"^brush: painting would leave mask {HANDLE} in 2 separate"),
        (None, FLOOR, 8, True, None, r"^brush: erasing needs a mask to erase from: choose one$"),
        (None, FLOOR, 8, False, None, r"^brush: a new mask needs its class"),
        (
            HANDLE,
            BOTTOM_ARM,
            5,
            False,
            MaskClass.CUBOID_BODY,
            rf"^brush: mask {HANDLE} is a cylinder body mask: the class is for a new mask",
        ),
        (
            None,
            [[200.0, 300.0]],
            8,
            False,
            MaskClass.CUBOID_BODY,
            r"^brush: the stroke lies on other bodies' masks only: painting adds nothing to cuboid_body_0$",
        ),
    ],
    ids=[
        "unknown-mask",
        "radius-0",
        "radius-201",
        "no-points",
        "5001-points",
        "far-off-the-photo",
        "erased-empty",
        "erase-misses",
        "paint-changes-nothing",
        "erase-splits",
        "paint-apart",
        "erase-a-new-mask",
        "new-mask-no-class",
        "class-of-a-named-mask",
        "new-body-on-bodies-only",
    ],
)
def test_a_bad_brush_is_one_sentence_and_the_model_stays(studio, mask, points, radius, erase, cls, error):
    before = studio.current
    with pytest.raises(BadInputError, match=error) as err:
        studio.paint(mask, points, radius, erase=erase, cls=cls)
    assert "\n" not in str(err.value)
    assert studio.current is before


def test_the_paint_action_says_what_it_did_and_undoes(studio):
    first = studio.current
    message = act(studio, {"op": "paint", "mask": HANDLE, "points": BOTTOM_ARM, "radius": ARM_RADIUS, "erase": True})
    assert message == f"Erased part of {HANDLE} (brush radius {ARM_RADIUS} px); the model has 2 parts now."
    message = act(studio, {"op": "paint", "mask": None, "cls": "cuboid_body", "points": FLOOR, "radius": 8})
    assert message == "Painted a new mask cuboid_body_0 (brush radius 8 px); the model has 3 parts now."
    assert act(studio, {"op": "undo"}) == "Undid: painted a new mask cuboid_body_0 (brush radius 8 px)."
    studio.undo()
    assert studio.current is first


@pytest.mark.parametrize(
    ("doc", "error"),
    [
        ({"mask": 5}, r"^paint: mask must be a mask's name, or null to paint a new mask$"),
        ({"cls": "wheel"}, r"^paint: class must be one of cylinder_body, "),
        ({"radius": "8"}, r"^brush: its radius must be a whole number of px from 1 to 200$"),
        ({"radius": True}, r"^brush: its radius must be a whole number of px"),
        ({"radius": None}, r"^brush: its radius must be a whole number of px"),
        ({"erase": "yes"}, r"^paint: erase must be true or false$"),
        ({"points": "down"}, r"^brush stroke: must be 1 to 5000 \[x, y\] points in photo pixels$"),
        ({"points": [[1, 2, 3]]}, r"^brush stroke: must be 1 to 5000"),
        ({"points": [[1, True]]}, r"^brush stroke: must be 1 to 5000"),
        ({"points": []}, r"^brush stroke: must be 1 to 5000"),
        ({"mask": "cylinder_body_9"}, r"^mask cylinder_body_9: no such mask in this version$"),
    ],
)
def test_a_bad_paint_request_is_one_sentence_and_the_model_stays(studio, doc, error):
    before = studio.current
    good = {"op": "paint", "mask": HANDLE, "points": BOTTOM_ARM, "radius": ARM_RADIUS, "erase": True}
    with pytest.raises(BadInputError, match=error):
        act(studio, {**good, **doc})
    assert studio.current is before


def test_a_brush_drops_the_number_edits_of_the_brushed_part_only_and_undo_brings_them_back(studio):
    # The body's edit is kept (its masks are untouched), the handle's is dropped.
    studio.edit("op", "size:body_0:radius=40")
    edited = studio.edit("op", "scale:handle_0:1.1")
    message = act(studio, {"op": "paint", "mask": HANDLE, "points": BOTTOM_ARM, "radius": ARM_RADIUS, "erase": True})
    assert message.endswith(
        "The model's 1 number edit was dropped: a correction of the masks fits the model to them again."
    )
    v = studio.current
    assert v.work.edits == (("op", "size:body_0:radius=40"),)
    assert v.dropped == (("op", "scale:handle_0:1.1"),)
    assert v.result.graph.part("body_0").profile == Circle(40.0)
    assert studio.undo() is edited


def test_brushed_masks_are_saved_and_reopen_as_they_are(studio):
    # A mask is kept one region as read_masks reads it, so the saved folder reopens to
    # the very masks the brush made.
    studio.paint(HANDLE, BOTTOM_ARM, ARM_RADIUS, erase=True)
    v = studio.paint(None, FLOOR, 8, cls=MaskClass.CUBOID_BODY)
    out = studio.save()
    try:
        again = read_masks(out / "masks", shape=(512, 512))
        assert again.warnings == ()
        assert {i.name for i in again.instances} == {i.name for i in v.work.masks.instances}
        for inst in again.instances:
            assert np.array_equal(inst.mask, _mask(v, inst.name)), inst.name
        reopened = Session.reopen(out)
        try:
            assert (reopened.current.folder / "parts.json").read_text() == (v.folder / "parts.json").read_text()
        finally:
            reopened.close()
    finally:
        while studio.can_undo:
            studio.undo()
        studio.save()


def test_brushed_keeps_the_other_masks_and_names():
    masks = read_masks(MUG_MASKS)
    stroke = brush_stroke(BOTTOM_ARM, ARM_RADIUS, masks.width, masks.height)
    out, scores, name = brushed(masks, {HANDLE: 0.4, BODY: 0.9}, HANDLE, None, stroke, erase=True)
    assert name == HANDLE and scores == {HANDLE: 1.0, BODY: 0.9}  # the user's mask scores 1
    assert [i.name for i in out.instances] == [i.name for i in masks.instances]
    assert next(i for i in out.instances if i.name == HANDLE).source == "studio"
    out, scores, name = brushed(masks, None, None, MaskClass.CYLINDER_PROFILE, stroke, erase=False)
    assert name == "cylinder_profile_1" and scores is None
    assert np.array_equal(out.instances[-1].mask, stroke)  # a profile takes every pixel painted
