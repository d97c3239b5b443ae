"""The pictures of a result: ``overlay.png`` (the photo with masks, model outline and a
legend) and ``preview.png`` (the model shaded from two viewpoints), written by ``run``,
``build`` and ``edit``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import binary_erosion, distance_transform_edt, label

from autosweep_cad.cli import main
from autosweep_cad.errors import ExitCode
from autosweep_cad.graph import load_graph
from autosweep_cad.pipeline.preview import (
    HALO_RGB,
    OUTLINE_RGB,
    PART_RGB,
    PREVIEW_BACKGROUND,
    legend_rows,
    model_silhouette,
    overlay,
)
from tests.helpers import ROOT

SAMPLES = ROOT / "samples"
BACKGROUND = np.round(np.asarray(PREVIEW_BACKGROUND) * 255).astype(int)


def _drawn(half: np.ndarray) -> float:
    """The share of a preview tile's pixels (below its caption) that are not background."""
    body = half[40:].astype(int)
    return float((np.abs(body - BACKGROUND).max(axis=-1) > 12).mean())


def _check_preview(path) -> None:
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape == (512, 1024, 3), "two square views side by side, 512 px tall"
    left, right = img[:, :511], img[:, 513:]
    assert _drawn(left) > 0.03 and _drawn(right) > 0.03, "the model is drawn in both views"


@pytest.fixture(scope="module")
def mug_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "mug"
    argv = ["run", str(SAMPLES / "mug.jpg"), "--masks", str(SAMPLES / "mug_masks"), "-o", str(out), "-q"]
    assert main(argv) == ExitCode.OK
    return out


def test_run_writes_an_overlay_of_the_photo_size_and_a_preview(mug_run):
    photo = Image.open(SAMPLES / "mug.jpg")
    with Image.open(mug_run / "overlay.png") as ov:
        assert ov.size == photo.size
    _check_preview(mug_run / "preview.png")
    assert not list(mug_run.parent.glob(".*")), "written in the run's one staging step"


def test_build_and_edit_write_a_preview_with_the_full_set_only(tmp_path, capsys):
    assert main(["build", str(SAMPLES / "tap.json"), "-o", str(tmp_path / "b"), "-q"]) == ExitCode.OK
    _check_preview(tmp_path / "b" / "preview.png")
    edit = ["edit", str(SAMPLES / "tap.json"), "--op", "scale:spout_0:1.1", "-o", str(tmp_path / "e"), "-q"]
    assert main(edit) == ExitCode.OK
    _check_preview(tmp_path / "e" / "preview.png")
    assert main(["build", str(SAMPLES / "tap.json"), "-o", str(tmp_path / "s"), "--formats", "json", "-q"]) == 0
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["parts.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "e", "s"], "no staging folder left behind"


@pytest.fixture(scope="module")
def lamp():
    """``samples/lamp.json``: three parts and a 640 x 480 camera."""
    return load_graph(SAMPLES / "lamp.json")


def _plain(graph, value: int) -> np.ndarray:
    return np.full((graph.camera.height, graph.camera.width, 3), value, dtype=np.uint8)


def test_the_legend_lists_every_part_with_its_kind_and_confidence(lamp):
    rows = legend_rows(lamp, {"base_0": 0.873, "shade_0": 1.0})
    assert rows == [("base_0", "cylinder", "0.87"), ("stem_0", "cylinder", "—"), ("shade_0", "cylinder", "1.00")]

    photo = _plain(lamp, 128)
    drawn = overlay(photo, lamp, [], confidences={"base_0": 0.873}).astype(int)
    bare = overlay(photo, lamp, [], legend=False).astype(int)
    changed = np.abs(drawn - bare).max(axis=-1) > 0
    ys, xs = np.nonzero(changed)
    box = drawn[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1]
    assert not model_silhouette(lamp)[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1].any(), "beside the model"
    assert np.median(box) < 60, "a dark panel"
    text = (box > 215).all(axis=-1)  # white text (the column titles are grey)
    bands, n = label(text.any(axis=1))
    assert n == 1 + len(lamp.parts), "a row for the model outline, then one per part"
    assert text.sum() > 100 * n


def test_the_model_outline_is_thick_and_bright_on_a_dark_halo(lamp):
    for value in (40, 230):  # dark and light photos
        img = overlay(_plain(lamp, value), lamp, [], legend=False).astype(int)
        sil = model_silhouette(lamp)
        line = (img == OUTLINE_RGB).all(axis=-1)
        assert line.any()
        outside = distance_transform_edt(~sil) - 0.5  # px from the silhouette's edge
        inside = distance_transform_edt(sil) - 0.5
        edge = sil & ~binary_erosion(sil)
        assert 2 <= line.sum() / edge.sum() <= 5, "about 3 px wide at 512 px (here 640 px)"
        for ring in (~sil & (outside > 2.5) & (outside <= 3.5), sil & (inside > 2.5) & (inside <= 3.5)):
            halo = img[ring & ~line].mean(axis=0)
            assert halo.sum() < 0.5 * sum(OUTLINE_RGB), "darker than the outline"
            assert halo.max() < value or value < 60, "darker than a light photo"
            assert np.abs(halo - HALO_RGB).max() < 120
    big = replace(
        lamp,
        camera=replace(
            lamp.camera,
            width=1280,
            height=960,
            fx=2 * lamp.camera.fx,
            fy=2 * lamp.camera.fy,
            cx=2 * lamp.camera.cx,
            cy=2 * lamp.camera.cy,
        ),
    )
    small_px = (overlay(_plain(lamp, 128), lamp, [], legend=False) == OUTLINE_RGB).all(axis=-1).sum()
    big_px = (overlay(_plain(big, 128), big, [], legend=False) == OUTLINE_RGB).all(axis=-1).sum()
    assert 3 < big_px / small_px < 7, "the line widens with the image (a fixed width: 2)"


def test_masks_are_outlined_and_hatched_in_their_parts_colours(lamp):
    photo = _plain(lamp, 128)
    sil = model_silhouette(lamp)
    img = overlay(photo, lamp, [("cylinder_body", sil)], legend=False)
    inside = img[distance_transform_edt(sil) > 8].astype(int)
    untouched = (inside == 128).all(axis=-1).mean()
    assert 0.4 < untouched < 0.95, "sparse hatching, not a solid tint: most of the photo shows"
    near = [(np.abs(inside - c).max(axis=-1) < 20).mean() for c in PART_RGB]
    assert max(near) > 0.03, "stripes in a part's colour"
    assert np.array_equal(img, overlay(photo, lamp, [("cylinder_body", sil)], legend=False)), "deterministic"


def test_overlay_keeps_its_positional_signature(lamp):
    photo = _plain(lamp, 128)
    assert overlay(photo, lamp, []).shape == photo.shape
