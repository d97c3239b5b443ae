"""`autosweep studio`'s session without a browser: each correction makes a new version
(what `run --masks` makes of the corrected masks), a failed one leaves the last good
model, undo and redo move between versions built, and Save writes what `run` writes,
so that the folder reopens.

The corrections run on the sample mug from its true masks (``mug_studio``, shared); each
test undoes what it did.
"""

from __future__ import annotations

import json
import math
import shutil
import time

import numpy as np
import pytest

from autosweep_cad.cli import main
from autosweep_cad.errors import BadInputError, ExitCode, NothingFoundError
from autosweep_cad.graph import PartKind, load_graph
from autosweep_cad.pipeline.studio.corrections import Measure, measured, without
from autosweep_cad.pipeline.studio.session import STUDIO_FILE, Session
from recognition.masks import Box, MaskClass, read_masks
from recognition.metrics import mask_iou
from tests.helpers import ROOT

MUG = ROOT / "samples" / "mug.jpg"
MUG_MASKS = ROOT / "samples" / "mug_masks"
#: The handle of the sample mug (its true mask cylinder_body_0 lies in x 298..364, y 243..347).
AROUND_HANDLE = Box(295, 235, 372, 352)
BACKGROUND = Box(0, 0, 100, 100)  # the checkered floor in the top-left corner
RUN_FILES = {
    "model.step",
    "model.stl",
    "model.3mf",
    "model.glb",
    "parts.json",
    "overlay.png",
    "preview.png",
    "model_build123d.py",
    "model_cadquery.py",
}


def _names(version) -> set[str]:
    return {i.name for i in version.work.masks.instances}


def test_the_first_version_is_what_run_with_masks_writes(studio, tmp_path):
    from autosweep_cad.pipeline.run import run_with_masks

    run_with_masks(MUG, MUG_MASKS, tmp_path / "run")
    v = studio.current
    shown = {p.name for p in v.folder.iterdir() if p.is_file()}
    assert shown == {"model.glb", "parts.json", "overlay.png"}  # what the page shows; the rest when asked
    assert studio.complete(v) == v.folder
    assert {p.name for p in v.folder.iterdir() if p.is_file()} == {
        p.name for p in (tmp_path / "run").iterdir() if p.is_file()
    }
    for name in ("parts.json", "model.stl", "model.glb", "overlay.png", "preview.png", "model_build123d.py"):
        assert (v.folder / name).read_bytes() == (tmp_path / "run" / name).read_bytes(), name
    assert v.result.graph.names == ("body_0", "handle_0")


def test_deleting_a_part_refits_without_its_masks_and_undo_is_free(studio):
    v = studio.delete_part("handle_0")
    assert v.result.graph.names == ("body_0",)
    assert _names(v) == {"cylinder_body_1", "cylinder_profile_0"}  # the handle's mask went with it
    assert load_graph(v.folder / "parts.json").names == ("body_0",)
    t0 = time.perf_counter()
    assert studio.undo().result.graph.names == ("body_0", "handle_0")
    assert studio.redo() is v
    assert time.perf_counter() - t0 < 0.5  # versions already built: nothing is fitted again
    with pytest.raises(BadInputError, match=r"^redo: nothing to redo$"):
        studio.redo()


def test_a_box_around_the_deleted_handle_finds_it_again(studio):
    studio.delete_part("handle_0")
    v = studio.add_box(AROUND_HANDLE)
    assert set(v.result.graph.names) == {"body_0", "handle_0"}
    assert "GrabCut" in v.note or "network" in v.note
    new = [i for i in v.work.masks.instances if i.source == "studio"]
    true_handle = next(i for i in read_masks(MUG_MASKS).instances if i.name == "cylinder_body_0")
    assert len(new) == 1 and mask_iou(new[0].mask, true_handle.mask) >= 0.9
    assert v.result.graph.part("handle_0").parent == "body_0"


def test_a_box_with_no_object_keeps_the_last_good_model(studio):
    before = studio.current
    with pytest.raises(NothingFoundError, match=rf"^box {BACKGROUND}: no object"):
        studio.add_box(BACKGROUND)
    with pytest.raises(BadInputError, match="reaches outside the 512x512 photo"):
        studio.add_box(Box(480, 480, 560, 560))
    assert studio.current is before


def test_a_real_dimension_scales_the_whole_model_without_fitting_again(studio):
    before = studio.current
    old = before.result.graph
    v = studio.set_dimension("body_0", Measure.HEIGHT, 95.0)
    new = v.result.graph
    assert measured(new, "body_0", Measure.HEIGHT) == pytest.approx(95.0, rel=1e-3)
    factor = 95.0 / measured(old, "body_0", Measure.HEIGHT)
    for measure in (Measure.LENGTH, Measure.WIDTH):
        assert measured(new, "handle_0", measure) == pytest.approx(
            factor * measured(old, "handle_0", measure), rel=2e-3
        )
    assert v.fit is before.fit
    assert load_graph(v.folder / "parts.json") == new  # the files are the scaled model's
    assert studio.set_dimension(None, "largest", 120.0).work.size_mm == pytest.approx(120.0, rel=1e-3)


@pytest.mark.parametrize("mm", [0.0, -5.0, math.nan, math.inf])
def test_a_dimension_of_zero_or_less_is_refused_and_the_model_stays(studio, mm):
    before = studio.current
    with pytest.raises(BadInputError, match=r"^height of body_0: must be a length in mm greater than 0"):
        studio.set_dimension("body_0", Measure.HEIGHT, mm)
    with pytest.raises(BadInputError, match=r"^length: is the length of one part's axis: choose a part$"):
        studio.set_dimension(None, Measure.LENGTH, 50.0)
    assert studio.current is before


def test_a_class_change_refits_with_the_new_class(studio):
    v = studio.set_class("cylinder_body_0", MaskClass.CUBOID_BODY)
    assert "cuboid_body_0" in _names(v) and "cylinder_body_0" not in _names(v)
    # The part is fitted again from the re-classed mask: a profile-less cuboid body hung
    # from a body is a handle swept with square sections.
    assert v.result.sources["handle_0"] == ("cuboid_body_0",)
    assert {p.name: p.kind for p in v.result.graph.parts} == {"body_0": PartKind.CYLINDER, "handle_0": PartKind.CUBOID}
    with pytest.raises(BadInputError, match=r"^mask cuboid_body_0: is already a cuboid body mask$"):
        studio.set_class("cuboid_body_0", MaskClass.CUBOID_BODY)


def test_the_last_body_mask_cannot_go():
    masks = read_masks(MUG_MASKS)
    with pytest.raises(BadInputError, match="is the last body mask"):
        without(masks, None, ["cylinder_body_0", "cylinder_body_1"])
    with pytest.raises(BadInputError, match=r"^mask nope_3: no such mask in this version$"):
        without(masks, None, ["nope_3"])


def test_save_writes_what_run_writes_and_the_folder_reopens(studio):
    studio.delete_part("handle_0")
    out = studio.save()
    assert studio.saved == studio.current.number
    files = {p.name for p in out.iterdir() if p.is_file()}
    assert RUN_FILES | {STUDIO_FILE, "photo.jpg"} <= files
    assert {p.name for p in (out / "masks").iterdir()} == {"cylinder_body_1.png", "cylinder_profile_0.png"}
    assert (out / "photo.jpg").read_bytes() == MUG.read_bytes()
    reopened = Session.reopen(out)
    try:
        assert reopened.current.result.graph.names == ("body_0",)
        assert (reopened.current.folder / "parts.json").read_text() == (out / "parts.json").read_text()
        assert reopened.saved == reopened.current.number and reopened.name == "mug"
    finally:
        reopened.close()
    # Saving the first version again brings its masks back as a set (the handle's too).
    studio.undo()
    studio.save()
    assert {p.name for p in (out / "masks").iterdir()} == {
        "cylinder_body_0.png",
        "cylinder_body_1.png",
        "cylinder_profile_0.png",
    }


def _saved_by_hand(folder, **doc):
    """A saved folder made without a build: the photo's copy, the true masks, studio.json."""
    folder.mkdir()
    shutil.copyfile(MUG, folder / "photo.jpg")
    shutil.copytree(MUG_MASKS, folder / "masks")
    base = {"schema": "autosweep.studio/1", "photo": "photo.jpg", "name": "mug", "size_mm": 100.0}
    (folder / STUDIO_FILE).write_text(json.dumps({**base, "mask_scores": False, **doc}))
    return folder


@pytest.mark.parametrize(
    ("damage", "what"),
    [
        (lambda f: (f / STUDIO_FILE).unlink(), "has no studio.json, so it was not saved by the studio"),
        (lambda f: (f / STUDIO_FILE).write_text("{not json"), "studio.json cannot be read"),
        (lambda f: (f / STUDIO_FILE).write_text('{"schema": "x"}'), "studio.json is not a autosweep.studio/1"),
        (lambda f: _rewrite(f, photo="../mug.jpg"), "studio.json is not a autosweep.studio/1"),
        (lambda f: _rewrite(f, size_mm=-1), "studio.json is not a autosweep.studio/1"),
        (lambda f: (f / "photo.jpg").unlink(), "the photo's copy photo.jpg is missing"),
        (lambda f: (f / "photo.jpg").write_bytes(b"not a photo"), "not a readable image"),
        (lambda f: shutil.rmtree(f / "masks"), "has no masks/ folder"),
        (lambda f: (f / "masks" / "cylinder_body_0.png").write_bytes(b"junk"), "not a readable image"),
        (lambda f: _rewrite(f, mask_scores=True), "mask_scores.json cannot be read"),
    ],
)
def test_a_damaged_saved_folder_is_refused_in_one_line(tmp_path, damage, what):
    folder = _saved_by_hand(tmp_path / "out")
    damage(folder)
    with pytest.raises(BadInputError) as err:
        Session.reopen(folder)
    assert what in str(err.value) and "\n" not in str(err.value)


def _rewrite(folder, **changes):
    doc = json.loads((folder / STUDIO_FILE).read_text())
    (folder / STUDIO_FILE).write_text(json.dumps({**doc, **changes}))


def test_revert_to_a_damaged_out_keeps_the_model(studio):
    studio.save()
    before = studio.current
    (studio.out / STUDIO_FILE).write_text("{damaged")
    try:
        with pytest.raises(BadInputError, match=r"studio\.json cannot be read"):
            studio.revert()
        assert studio.current is before
    finally:
        studio.save()


def test_the_studio_command_refuses_what_it_cannot_open(tmp_path, capsys):
    assert main(["studio", str(tmp_path / "nope.jpg"), "--no-browser"]) == ExitCode.BAD_INPUT
    assert "no such photo or saved folder" in capsys.readouterr().err
    assert main(["studio", str(tmp_path), "--no-browser"]) == ExitCode.BAD_INPUT
    assert "has no studio.json" in capsys.readouterr().err
    assert main(["studio", str(tmp_path), "-o", str(tmp_path / "x"), "--no-browser"]) == ExitCode.BAD_INPUT
    assert "--masks and -o go with a PHOTO" in capsys.readouterr().err
    assert main(["studio", str(MUG), "--size", "0", "--no-browser"]) == ExitCode.BAD_INPUT
    assert "--size: must be a positive length" in capsys.readouterr().err
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(np.zeros(10, np.uint8).tobytes())
    assert main(["studio", str(bad), "--no-browser", "-o", str(tmp_path / "o")]) == ExitCode.BAD_INPUT
    assert "not a readable image" in capsys.readouterr().err


def test_a_part_found_across_another_is_added_as_its_larger_piece(studio):
    """A part found in a box loses the pixels other bodies claim, which can cut it in two
    (here a bar found across the mug's body): the mask added is its larger piece, one
    region, as a saved folder must hold it to reopen."""
    from autosweep_cad.pipeline.studio.corrections import added
    from recognition.masks import Instance, MaskSet

    work = studio.current.work
    body = max(work.masks.bodies, key=lambda i: i.area).mask
    ys, xs = np.nonzero(body)
    bar = np.zeros_like(body)
    row, x0, x1 = int(ys.min()) + 20, int(xs.min()), int(xs.max())  # above the handle
    bar[row - 10 : row + 11, :x0] = True  # a wide piece out to the left,
    bar[row - 2 : row + 3, x0 : x1 + 1] = True  # a thin line across the body,
    bar[row - 10 : row + 11, x1 + 1 : x1 + 21] = True  # a small piece out to the right
    found = MaskSet(work.masks.width, work.masks.height, (Instance(MaskClass.CYLINDER_BODY, 0, bar, "test"),))
    masks, _, (name,) = added(work.masks, work.scores, found, None, where="box")
    from scipy.ndimage import label

    new = next(i for i in masks.instances if i.name == name)
    assert label(new.mask)[1] == 1
    assert new.mask[row, x0 - 20] and not new.mask[row, x1 + 10]  # the larger piece, on the left
