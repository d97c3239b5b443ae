"""Masks that provoke degenerate fits: the run ends with a model and warnings (exit 0) or
with "no part found" (exit 3), never with exit 2 (that is for the user's own input) or an
internal error (exit 1). A fit gone wrong is the fit's failure: it costs that part, not the
photo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from autosweep_cad.cli import main
from autosweep_cad.errors import ExitCode, NothingFoundError

SIZE = 256


def _disc(cx: float, cy: float, rx: float, ry: float) -> np.ndarray:
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    return ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1.0


def _rect(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    m = np.zeros((SIZE, SIZE), bool)
    m[y0:y1, x0:x1] = True
    return m


def _cup(cx: float = 128, top: float = 70, bottom: float = 200, r: float = 50) -> tuple[np.ndarray, np.ndarray]:
    body = _rect(int(cx - r), int(top), int(cx + r), int(bottom)) | _disc(cx, bottom, r, r * 0.3)
    return _disc(cx, top, r, r * 0.3), body


def _cases() -> dict[str, dict[str, np.ndarray]]:
    prof, body = _cup()
    thin_prof, thin_body = _disc(128, 40, 2, 1), _rect(127, 40, 130, 230)
    return {
        # a body one or two pixels wide, and its profile a dot
        "sliver": {"cylinder_profile_0": thin_prof, "cylinder_body_0": thin_body},
        # specks just over the reader's floor, as bodies and as a profile
        "specks": {
            "cylinder_body_0": _disc(40, 40, 3, 3),
            "cuboid_body_0": _disc(200, 60, 3, 2),
            "cylinder_profile_0": _disc(120, 200, 3, 2),
        },
        # a profile larger than its body
        "profile larger than body": {
            "cylinder_profile_0": _disc(128, 120, 110, 40),
            "cylinder_body_0": _rect(118, 120, 138, 180),
        },
        # a body cut by the frame on three sides, its profile at the edge
        "at the frame's edge": {
            "cylinder_profile_0": _disc(128, 2, 120, 20),
            "cylinder_body_0": _rect(0, 0, SIZE, SIZE),
        },
        # a profile squashed to a line (a degenerate ellipse), on a real body
        "edge-on profile": {"cylinder_profile_0": _rect(78, 69, 178, 71), "cylinder_body_0": body},
        # a cuboid profile that is a triangle, and a body that is a thin diagonal line
        "bad quad": {
            "cuboid_profile_0": _disc(60, 60, 30, 1) | _rect(60, 30, 62, 90),
            "cuboid_body_0": np.eye(SIZE, dtype=bool) | np.eye(SIZE, k=1, dtype=bool),
        },
        # a profile-less body far from the only fitted part, and one across the whole frame
        "far handle": {
            "cylinder_profile_0": prof,
            "cylinder_body_0": body,
            "cylinder_body_1": _rect(0, 250, SIZE, 253),
        },
    }


@pytest.mark.parametrize("case", sorted(_cases()))
def test_degenerate_masks_give_a_model_or_nothing_found(case, tmp_path: Path, capsys):
    masks = tmp_path / "masks"
    masks.mkdir()
    for name, mask in _cases()[case].items():
        Image.fromarray(mask.astype(np.uint8) * 255).save(masks / f"{name}.png")
    photo = tmp_path / "photo.png"
    Image.fromarray(np.full((SIZE, SIZE, 3), 128, np.uint8)).save(photo)
    out = tmp_path / "out"
    code = main(["run", str(photo), "--masks", str(masks), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert code in (ExitCode.OK, ExitCode.NOTHING_FOUND), err
    assert "Traceback" not in err
    if code == ExitCode.OK:
        assert (out / "model.step").is_file() and (out / "parts.json").is_file()
    else:
        assert not out.exists()


def test_a_lone_profile_from_the_network_is_nothing_found():
    # Given by a user, a profile without a body is a malformed mask set (exit 2, tested
    # with the CLI); from the segmenter it is a photo in which no part was found.
    from recognition.masks import Instance, MaskClass, MaskSet
    from recognition.modeling import model_from_masks

    prof, _ = _cup()
    masks = MaskSet(SIZE, SIZE, (Instance(MaskClass.CYLINDER_PROFILE, 0, prof, "net"),), ())
    with pytest.raises(NothingFoundError):
        model_from_masks(masks, focal_px=300.0)
