"""`autosweep run PHOTO --box X0,Y0,X1,Y1` and boxes in `autosweep batch` lists: only the
object inside the box is modeled, from the whole photo's camera; a bad box is exit 2 and
an empty one exit 3, with nothing written either way."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autosweep_cad.cli import main
from autosweep_cad.errors import BadInputError, ExitCode
from recognition.masks import Box, Instance, MaskClass, MaskSet, read_masks
from tests.helpers import ROOT

MUG = ROOT / "samples" / "mug.jpg"  # 512 x 512; the mug and its handle lie in x 127..363, y 113..386
MUG_MASKS = ROOT / "samples" / "mug_masks"
AROUND_MUG = "100,90,400,420"
BACKGROUND = "0,0,100,100"  # the checkered floor in the top-left corner: no part there


def _parts(out) -> list[tuple[str, str]]:
    return [(p["name"], p["kind"]) for p in json.loads((out / "parts.json").read_text())["parts"]]


# --------------------------------------------------------------------------- the box itself


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("10,20,30", "not four integers"),
        ("10,20,abc,40", "not four integers"),
        ("1.5,2,30,40", "not four integers"),
        ("10,20,30,40,50", "not four integers"),
        ("100,100,50,200", "inverted"),
        ("100,100,100,200", "inverted"),
        ("10,10,17,100", "7x90 px is under 8 px a side"),
    ],
)
def test_a_malformed_box_is_refused_naming_it(text, what):
    with pytest.raises(BadInputError) as err:
        Box.parse(text, where="--box")
    assert str(err.value).startswith(f"--box {text}: ") and what in str(err.value)


def test_a_box_parses_and_must_lie_inside_the_photo():
    box = Box.parse(" 10, 20 ,200,300", where="--box")
    assert (box.x0, box.y0, box.x1, box.y1, box.width, box.height, str(box)) == (
        10,
        20,
        200,
        300,
        190,
        280,
        "10,20,200,300",
    )
    assert box.check_inside(200, 300) is box  # X1 and Y1 are exclusive: the last column is 199
    with pytest.raises(BadInputError, match=r"^box 10,20,200,300: reaches outside the 199x300 photo"):
        box.check_inside(199, 300)
    with pytest.raises(BadInputError, match="reaches outside"):
        Box(-1, 0, 50, 50).check_inside(100, 100)


def test_within_keeps_what_lies_mostly_inside_clipped_and_renumbered():
    h, w = 60, 80
    box = Box(20, 10, 60, 50)

    def rect(x0, y0, x1, y1):
        m = np.zeros((h, w), bool)
        m[y0:y1, x0:x1] = True
        return m

    neighbour = Instance(MaskClass.CUBOID_BODY, 0, rect(0, 0, 25, 60), "n")  # 5 of 25 columns inside
    body = Instance(MaskClass.CYLINDER_BODY, 1, rect(25, 15, 65, 45), "b")  # 35 of 40 columns inside
    profile = Instance(MaskClass.CYLINDER_PROFILE, 0, rect(25, 15, 65, 25), "p")
    stray = Instance(MaskClass.CUBOID_PROFILE, 0, rect(22, 46, 30, 50), "s")  # inside, on no kept body
    masks, names = MaskSet(w, h, (neighbour, body, profile, stray)).within(box)
    assert names == {"cylinder_body_1": "cylinder_body_0", "cylinder_profile_0": "cylinder_profile_0"}
    assert [i.name for i in masks.instances] == ["cylinder_body_0", "cylinder_profile_0"]
    assert np.array_equal(masks.instances[0].mask, rect(25, 15, 60, 45)), "clipped to the box"
    assert (masks.width, masks.height) == (w, h), "full size: the photo's camera stays"


# --------------------------------------------------------------------------- autosweep run --box


def test_a_box_around_the_mug_gives_the_parts_of_no_box(tmp_path, capsys):
    from autosweep_cad.pipeline.run import run_photo

    whole = run_photo(MUG, tmp_path / "whole")
    out = tmp_path / "boxed"
    assert main(["run", str(MUG), "--box", AROUND_MUG, "-o", str(out)]) == ExitCode.OK
    assert f"from {MUG} in box {AROUND_MUG} -> {out}" in capsys.readouterr().out
    assert _parts(out) == [(p.name, p.kind.value) for p in whole.graph.parts]
    assert [name for name, _ in _parts(out)] == ["body_0", "handle_0"]
    camera = json.loads((out / "parts.json").read_text())["camera"]
    assert (camera["width"], camera["height"], camera["cx"], camera["cy"]) == (512, 512, 256.0, 256.0)
    masks = read_masks(out / "masks")
    assert (masks.width, masks.height) == (512, 512)
    x0, y0, x1, y1 = map(int, AROUND_MUG.split(","))
    outside = masks.union().copy()
    outside[y0:y1, x0:x1] = False
    assert masks.bodies and not outside.any(), "every mask lies inside the box"
    scores = json.loads((out / "mask_scores.json").read_text())
    assert set(scores) == {i.name for i in masks.instances}


def test_a_box_on_background_is_exit_3_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(MUG), "--box", BACKGROUND, "-o", str(out)]) == ExitCode.NOTHING_FOUND
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {MUG}: no part found inside box {BACKGROUND}"], err
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--box", "10,20,30"], "--box 10,20,30: not four integers"),
        (["--box", "a,b,c,d"], "--box a,b,c,d: not four integers"),
        (["--box", "300,90,100,420"], "--box 300,90,100,420: inverted"),
        (["--box", "100,90,400,90"], "--box 100,90,400,90: inverted"),
        (["--box", "100,90,104,420"], "--box 100,90,104,420: 4x330 px is under 8 px a side"),
        (["--box", "100,90,600,420"], "box 100,90,600,420: reaches outside the 512x512 photo"),
        (["--box=-5,90,400,420"], "box -5,90,400,420: reaches outside the 512x512 photo"),
        (["--box", "100,90,600,420", "--masks", str(MUG_MASKS)], "box 100,90,600,420: reaches outside"),
    ],
)
def test_a_bad_box_is_exit_2_one_line_naming_it_and_writes_nothing(argv, named, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(MUG), *argv, "-o", str(out)]) == ExitCode.BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and named in err[0] and "Traceback" not in err[0], err
    assert not out.exists()


def test_a_box_picks_the_given_masks(tmp_path, capsys):
    # The sample's masks: the body (x 128..323) and the handle (x 298..364).
    whole, body, handle = tmp_path / "whole", tmp_path / "body", tmp_path / "handle"
    for out, box in ((whole, AROUND_MUG), (body, "100,90,330,420"), (handle, "330,200,400,400")):
        assert main(["run", str(MUG), "--masks", str(MUG_MASKS), "--box", box, "-o", str(out), "-q"]) == ExitCode.OK
    assert [n for n, _ in _parts(whole)] == ["body_0", "handle_0"]
    assert _parts(body) == [("body_0", "cylinder")], "the handle lies mostly outside the box"
    assert sorted(p.name for p in (body / "masks").iterdir()) == ["cylinder_body_0.png", "cylinder_profile_0.png"]
    assert len(_parts(handle)) == 1 and read_masks(handle / "masks").instances[0].area == 1951, "clipped to the box"
    nothing = tmp_path / "nothing"
    assert main(["run", str(MUG), "--masks", str(MUG_MASKS), "--box", BACKGROUND, "-o", str(nothing)]) == 3
    assert f"no part found inside box {BACKGROUND}" in capsys.readouterr().err and not nothing.exists()


# --------------------------------------------------------------------------- boxes in batch lists


def test_a_list_line_may_end_with_a_box(tmp_path):
    from PIL import Image

    from autosweep_cad.pipeline.batch import find_photos

    (tmp_path / "p").mkdir()
    for name in ("a b.jpg", "c.png", "x 1,2.png"):
        Image.new("RGB", (64, 64)).save(tmp_path / "p" / name)
    listing = tmp_path / "list.txt"
    listing.write_text("p/a b.jpg 10,20,50,60\np/a b.jpg\np/c.png\t 0,0,64,64\np/x 1,2.png\np/a b.jpg 10,20,50,60\n")
    found = [(p.name, box) for p, _, _, box in find_photos([listing])]
    assert found == [
        ("a b.jpg", Box(10, 20, 50, 60)),
        ("a b.jpg", None),
        ("c.png", Box(0, 0, 64, 64)),
        ("x 1,2.png", None),
    ]
    for line, what in (("p/c.png 10,20,5,60", "inverted"), ("p/c.png 1,2,3", "not four integers")):
        listing.write_text(f"p/a b.jpg\n{line}\n")
        with pytest.raises(BadInputError) as err:
            find_photos([listing])
        assert str(err.value).startswith(f"{listing}:2: box {line.split()[-1]}: {what}"), err.value


def test_a_batch_runs_each_listed_box(tmp_path, capsys):
    pytest.importorskip("distributed")
    listing = tmp_path / "photos.txt"
    listing.write_text(f"{MUG} {AROUND_MUG}\n{MUG} {BACKGROUND}\n{MUG} 100,90,600,420\n")
    out = tmp_path / "out"
    assert main(["batch", str(listing), "-o", str(out), "--workers", "2", "-q"]) == ExitCode.INTERNAL
    recs = [json.loads(line) for line in (out / "batch.jsonl").read_text().splitlines()]
    by_box = {tuple(r["box"]): r for r in recs}
    assert len(recs) == 3 and set(by_box) == {(100, 90, 400, 420), (0, 0, 100, 100), (100, 90, 600, 420)}, recs
    ok, empty, outside = by_box[(100, 90, 400, 420)], by_box[(0, 0, 100, 100)], by_box[(100, 90, 600, 420)]
    assert ok["status"] == "ok" and ok["parts"] == 2 and ok["out"] == "mug", ok
    assert _parts(out / "mug") == [("body_0", "cylinder"), ("handle_0", "cylinder")]
    assert empty["status"] == "no_part" and f"no part found inside box {BACKGROUND}" in empty["message"], empty
    assert outside["status"] == "error" and "box 100,90,600,420: reaches outside" in outside["message"], outside
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["mug"], "failed boxes leave no folder"
