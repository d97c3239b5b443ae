"""Small fixes: the model's name from a generic photo name, and the modes of what is written."""

from __future__ import annotations

import json
import os
import shutil
import stat
from pathlib import Path

import pytest

from autosweep_cad.cli import main
from autosweep_cad.errors import ExitCode
from autosweep_cad.pipeline.run import model_name
from autosweep_cad.staging import staged_dir, write_bytes_atomic
from tests.helpers import ROOT

MUG = ROOT / "samples" / "mug.json"


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture
def umask():
    """Set a umask for one test and restore the one before."""
    saved = os.umask(0o022)
    try:
        yield lambda mask: os.umask(mask)
    finally:
        os.umask(saved)


# --------------------------------------------------------------------------- model name


@pytest.mark.parametrize(
    "stem",
    ["image", "IMAGE", "photo", "img", "picture", "pic", "frame", "capture", "snapshot", "Screenshot", "untitled"]
    + ["download", "image_1", "photo-2", "img_1", "Frame_0001", "pic-3_4", "image12"],
)
def test_a_generic_stem_takes_the_folder_name(tmp_path, stem):
    assert model_name(tmp_path / "mug" / f"{stem}.jpg") == "mug"


@pytest.mark.parametrize("stem", ["IMG_1234", "img_1234", "IMG_20240101_123456", "DSC01234", "PXL_20240101_123456789"])
def test_a_camera_roll_name_stays(tmp_path, stem):
    assert model_name(tmp_path / "mug" / f"{stem}.jpg") == stem


@pytest.mark.parametrize("stem", ["teapot", "imagery", "photos_of_mug", "my_image"])
def test_a_telling_stem_stays(tmp_path, stem):
    assert model_name(tmp_path / "mug" / f"{stem}.jpg") == stem


@pytest.mark.parametrize("folder", ["2457bd208e12900", "coffee-mug", "tasse_café", "a" * 65])
def test_an_unusable_folder_keeps_the_stem(tmp_path, folder):
    assert model_name(tmp_path / folder / "image.jpg") == "image"
    assert model_name(tmp_path / folder / "photo-2.jpg") == "model"  # the stem is no valid name either


def test_the_name_is_a_valid_part_graph_name(tmp_path):
    # The graph's identifier rule is ASCII and at most 64 characters (str.isidentifier is neither).
    assert model_name(tmp_path / "x" / "café.jpg") == "model"
    assert model_name(tmp_path / "x" / f"{'a' * 65}.jpg") == "model"
    assert model_name(tmp_path / "x" / f"{'a' * 64}.jpg") == "a" * 64


def test_a_relative_photo_path_uses_its_folder(tmp_path, monkeypatch):
    (tmp_path / "mug").mkdir()
    monkeypatch.chdir(tmp_path / "mug")
    assert model_name(Path("image.jpg")) == "mug"
    assert model_name(Path("..") / "mug" / "image.jpg") == "mug"


def test_run_names_the_model_after_the_folder_and_writes_plain_modes(tmp_path, umask):
    """``autosweep run .../mug/image.jpg`` names the model ``mug``; OUT and OUT/masks/ are
    0o755 and their files 0o644 under a umask of 0o022."""
    photo = tmp_path / "mug" / "image.jpg"
    photo.parent.mkdir()
    shutil.copy(ROOT / "samples" / "mug.jpg", photo)
    out = tmp_path / "out"
    umask(0o022)
    argv = ["run", str(photo), "--masks", str(ROOT / "samples" / "mug_masks"), "-o", str(out), "-q"]
    assert main(argv) == ExitCode.OK
    assert json.loads((out / "parts.json").read_text())["name"] == "mug"
    assert mode(out) == 0o755 and mode(out / "masks") == 0o755
    for f in [*out.iterdir(), *(out / "masks").iterdir()]:
        if f.is_file():
            assert mode(f) == 0o644, f.name


# --------------------------------------------------------------------------- output modes


@pytest.mark.parametrize("mask", [0o022, 0o002], ids=oct)
def test_build_writes_plain_modes(tmp_path, capsys, umask, mask):
    out = tmp_path / "OUT"
    umask(mask)
    assert main(["build", str(MUG), "-o", str(out)]) == ExitCode.OK
    assert mode(out) == 0o777 & ~mask
    assert mode(out / "model.step") == 0o666 & ~mask
    for f in out.iterdir():
        assert mode(f) == 0o666 & ~mask, f.name


def test_staged_subfolders_and_temp_files_get_plain_modes(tmp_path, umask):
    umask(0o022)
    out = tmp_path / "out"
    with staged_dir(out, whole=("set",)) as stage:
        assert mode(stage) == 0o700  # private while staged
        write_bytes_atomic(stage / "a.bin", b"a")  # a mkstemp file (0o600)
        (stage / "set").mkdir(mode=0o700)
        (stage / "set" / "b.txt").write_text("b")
        os.chmod(stage / "set" / "b.txt", 0o600)
    assert mode(out) == 0o755 and mode(out / "set") == 0o755
    assert mode(out / "a.bin") == 0o644 and mode(out / "set" / "b.txt") == 0o644
    # Into an existing folder: the folder's own mode is the user's; what lands is plain.
    os.chmod(out, 0o750)
    with staged_dir(out, whole=("set",)) as stage:
        write_bytes_atomic(stage / "c.bin", b"c")
        (stage / "set").mkdir(mode=0o700)
        write_bytes_atomic(stage / "set" / "d.bin", b"d")
    assert mode(out) == 0o750
    assert mode(out / "c.bin") == 0o644 and mode(out / "set") == 0o755 and mode(out / "set" / "d.bin") == 0o644
    assert sorted(p.name for p in out.iterdir()) == ["a.bin", "c.bin", "set"]


def test_a_single_atomic_file_gets_a_plain_mode(tmp_path, umask):
    umask(0o022)
    write_bytes_atomic(tmp_path / "f.json", b"{}")
    assert mode(tmp_path / "f.json") == 0o644
