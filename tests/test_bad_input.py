"""Bad input across the CLI: image files of every kind, the exit-code table, one-line
messages, --debug tracebacks, and output paths that no name can steer outside OUT."""

from __future__ import annotations

import json
import re
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from autosweep_cad.cli import main
from autosweep_cad.errors import BadInputError
from recognition.masks import MAX_PIXELS, MaskError, load_photo, read_png_mask
from tests.helpers import ROOT

MUG = ROOT / "samples" / "mug.json"
RGB = (np.random.default_rng(0).random((40, 50, 3)) * 255).astype(np.uint8)
_Y, _X = np.mgrid[0:40, 0:50]
SMOOTH = np.dstack([_X * 5, _Y * 6, 255 - _X * 2]).astype(np.uint8)  # what a lossy codec keeps


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def png_claiming(path: Path, width: int, height: int) -> Path:
    """A tiny PNG whose header claims width x height gray pixels (a decompression bomb)."""
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", header)
        + _png_chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + _png_chunk(b"IEND", b"")
    )
    return path


def tiff_rgb16(path: Path, arr: np.ndarray) -> Path:
    """An uncompressed 48-bit RGB TIFF (Pillow does not write these)."""
    h, w, _ = arr.shape
    data = arr.astype("<u2").tobytes()
    entries = [
        (256, 3, 1, w),
        (257, 3, 1, h),
        (258, 3, 3, None),
        (259, 3, 1, 1),
        (262, 3, 1, 2),
        (273, 4, 1, None),
        (277, 3, 1, 3),
        (278, 3, 1, h),
        (279, 4, 1, len(data)),
    ]
    bps_at = 8 + 2 + 12 * len(entries) + 4
    out = b"II*\0" + struct.pack("<I", 8) + struct.pack("<H", len(entries))
    for tag, kind, count, value in entries:
        if tag == 258:
            out += struct.pack("<HHII", tag, kind, count, bps_at)
        elif tag == 273:
            out += struct.pack("<HHII", tag, kind, count, bps_at + 6)
        elif kind == 3:
            out += struct.pack("<HHIHH", tag, kind, count, value, 0)
        else:
            out += struct.pack("<HHII", tag, kind, count, value)
    path.write_bytes(out + struct.pack("<I", 0) + struct.pack("<HHH", 16, 16, 16) + data)
    return path


# --------------------------------------------------------------------------- photos


@pytest.mark.parametrize("fmt", ["JPEG", "PNG", "WEBP", "TIFF", "BMP"])
def test_photo_formats(fmt, tmp_path):
    path = tmp_path / f"p.{fmt.lower()}"
    Image.fromarray(SMOOTH).save(path, format=fmt, **({"quality": 95} if fmt in ("JPEG", "WEBP") else {}))
    got = load_photo(path)
    assert got.shape == SMOOTH.shape and got.dtype == np.uint8
    err = np.abs(got.astype(int) - SMOOTH)
    assert err.max() == 0 if fmt in ("PNG", "TIFF", "BMP") else err.mean() < 3, (fmt, err.mean())


def test_photo_modes_are_converted(tmp_path):
    gray16 = np.arange(40 * 50, dtype=np.uint16).reshape(40, 50) * 30  # 0..59970
    Image.fromarray(gray16).save(tmp_path / "g16.png")
    got = load_photo(tmp_path / "g16.png")
    assert np.array_equal(got[..., 0], np.rint(gray16 / 257).astype(np.uint8)), (
        "16-bit scaled over its full range, not stretched"
    )
    assert np.array_equal(load_photo(tiff_rgb16(tmp_path / "rgb16.tif", RGB.astype(np.uint16) * 257)), RGB)
    Image.fromarray(RGB).quantize(64).save(tmp_path / "pal.png")
    assert np.array_equal(load_photo(tmp_path / "pal.png"), np.asarray(Image.open(tmp_path / "pal.png").convert("RGB")))
    rgba = np.dstack([RGB, np.where(np.arange(50) < 25, 0, 255).astype(np.uint8)[None, :].repeat(40, 0)])
    Image.fromarray(rgba, "RGBA").save(tmp_path / "rgba.png")
    got = load_photo(tmp_path / "rgba.png")
    assert (got[:, :25] == 255).all() and np.array_equal(got[:, 25:], RGB[:, 25:]), "transparent pixels over white"
    Image.fromarray(RGB).convert("CMYK").save(tmp_path / "cmyk.jpg", quality=95)
    assert load_photo(tmp_path / "cmyk.jpg").shape == RGB.shape
    Image.fromarray(RGB[..., 0] > 128).save(tmp_path / "bw.png")
    assert set(np.unique(load_photo(tmp_path / "bw.png"))) <= {0, 255}
    Image.fromarray(np.linspace(0, 1, 2000, dtype=np.float32).reshape(40, 50)).save(tmp_path / "f.tif")
    assert load_photo(tmp_path / "f.tif")[-1, -1, 0] == 255


def test_exif_orientation_is_applied(tmp_path):
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90 degrees clockwise to display
    Image.fromarray(RGB).save(tmp_path / "o.jpg", exif=exif, quality=95)
    assert load_photo(tmp_path / "o.jpg").shape == (50, 40, 3)


@pytest.mark.parametrize(
    ("width", "height", "expected"),
    [(8000, 6000, "8000x6000 is over the 40 MP limit"), (20000, 20000, "decompression bomb")],
)
def test_decompression_bombs_refused_before_decoding(width, height, expected, tmp_path):
    path = png_claiming(tmp_path / "bomb.png", width, height)
    assert path.stat().st_size < 200
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even Pillow's warning on stderr: one line only
        with pytest.raises(BadInputError, match=expected):
            load_photo(path)
        with pytest.raises(MaskError, match=expected):
            read_png_mask(path)
    assert width * height > MAX_PIXELS


@pytest.mark.parametrize(
    ("name", "data", "expected"),
    [
        ("empty.jpg", b"", "not a readable image (JPEG, PNG, WebP, TIFF or BMP)"),
        ("text.png", b"hello", "not a readable image"),
        ("anim.gif", None, "not a readable image"),  # GIF is not one of the formats
        (
            "doc.eps",
            b"%!PS-Adobe-3.0 EPSF-3.0\n%%BoundingBox: 0 0 10 10\n",
            "not a readable image",
        ),  # never handed to Ghostscript
        ("tiny.png", "tiny", "is too small"),
        ("cut.png", "cut", "damaged or truncated image"),
    ],
)
def test_unreadable_photos_are_bad_input(name, data, expected, tmp_path):
    path = tmp_path / name
    if data is None:
        Image.fromarray(RGB).save(path, format="GIF")
    elif data == "tiny":
        Image.new("RGB", (8, 64)).save(path)
    elif data == "cut":
        Image.fromarray(RGB).save(path)
        path.write_bytes(path.read_bytes()[:-60])
    else:
        path.write_bytes(data)
    with pytest.raises(BadInputError, match=re.escape(expected)):
        load_photo(path)


# --------------------------------------------------------------------------- every command, the exit-code table


def _cli(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _scene(tmp_path: Path) -> tuple[Path, Path]:
    """A 64x64 photo and a masks folder with one squat cylinder body and no profile (no
    axis to sweep, so nothing can be modeled)."""
    photo = tmp_path / "photo.png"
    Image.fromarray(RGB).resize((64, 64)).save(photo)
    masks = tmp_path / "masks"
    masks.mkdir()
    body = np.zeros((64, 64), np.uint8)
    body[24:40, 24:40] = 255
    Image.fromarray(body).save(masks / "cylinder_body_0.png")
    return photo, masks


CASES = {
    "build: missing file": (["build", "{t}/nope.json", "-o", "{t}/o"], 2, "nope.json: no such file"),
    "build: a folder": (["build", "{t}", "-o", "{t}/o"], 2, "is a directory, not a part graph file"),
    "build: output inside a file": (
        ["build", MUG, "-o", "{t}/photo.png/o"],
        2,
        "is a file, so no folder can be made here",
    ),
    "build: output where no folder can be made": (
        ["build", MUG, "-o", "/proc/autosweep-out"],
        2,
        "cannot write into /proc",
    ),
    "run: missing photo": (["run", "{t}/nope.jpg", "--masks", "{t}/masks", "-o", "{t}/o"], 2, "no such file"),
    "run: no masks": (["run", "{t}/photo.png", "--masks", "{t}/nope", "-o", "{t}/o"], 2, "no such folder of masks"),
    "run: nothing found": (
        ["run", "{t}/photo.png", "--masks", "{t}/masks", "-o", "{t}/o", "--fov", "40"],
        3,
        "no part could be modeled",
    ),
    "run: bad size": (
        ["run", "{t}/photo.png", "--masks", "{t}/masks", "-o", "{t}/o", "--size", "-1"],
        2,
        "--size: must be a positive length",
    ),
    "synth: bad count": (["synth", "0", "-o", "{t}/o"], 2, "N: must be at least 1"),
    "synth: bad size": (["synth", "2", "-o", "{t}/o", "--size", "3"], 2, "--size: must be within"),
    "eval: missing set": (["eval", "{t}/nope", "-o", "{t}/o"], 2, "no such folder"),
    "batch: missing input": (["batch", "{t}/nope", "-o", "{t}/o"], 2, "no such file or folder"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_command_follows_the_exit_code_table(case, tmp_path, capsys):
    _scene(tmp_path)
    argv, status, expected = CASES[case]
    code, _, err = _cli([str(a).replace("{t}", str(tmp_path)) for a in argv], capsys)
    lines = err.strip().splitlines()
    assert code == status, err
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "o").exists(), "nothing written on an error"


def test_debug_shows_the_traceback(tmp_path, capsys):
    code, _, err = _cli(["build", tmp_path / "nope.json", "-o", tmp_path / "o", "--debug"], capsys)
    assert (
        code == 2
        and "Traceback (most recent call last)" in err
        and err.strip().splitlines()[-1].endswith("nope.json: no such file")
    )


def test_messages_stay_on_one_line_whatever_the_file_name(tmp_path, capsys):
    odd = tmp_path / "two\nlines.json"
    odd.write_text("{")
    code, _, err = _cli(["build", odd, "-o", tmp_path / "o"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "two\\nlines.json: not valid JSON" in err


# --------------------------------------------------------------------------- output paths stay inside OUT


def test_no_part_name_or_file_name_writes_outside_out(tmp_path, capsys):
    doc = json.loads(MUG.read_text())
    for bad in ("../escape", "/abs", "..", "a/b", "x\\y", "con.", ".hidden"):
        doc["parts"][1]["name"] = bad
        src = tmp_path / "g.json"
        src.write_text(json.dumps(doc))
        code, _, err = _cli(["build", src, "-o", tmp_path / "out"], capsys)
        assert code == 2 and "not a safe name" in err, (bad, err)
    doc["name"] = "../../model"
    doc["parts"][1]["name"] = "handle_0"
    src.write_text(json.dumps(doc))
    assert _cli(["build", src, "-o", tmp_path / "out"], capsys)[0] == 2
    doc["name"] = "mug"
    src.write_text(json.dumps(doc))
    assert _cli(["build", src, "-o", tmp_path / "out", "-q"], capsys)[0] == 0
    inside = {p.relative_to(tmp_path).parts[0] for p in tmp_path.rglob("*")}
    assert inside == {"g.json", "out"}, inside
    # Mask files name their class and number only; anything else is refused.
    (tmp_path / "s").mkdir()
    photo, masks = _scene(tmp_path / "s")
    (masks / "cylinder_body_0.png").rename(masks / "cylinder_body_..png")
    code, _, err = _cli(["run", photo, "--masks", masks, "-o", tmp_path / "s" / "o"], capsys)
    assert code == 2 and "name is not <class>_<k>.png" in err
