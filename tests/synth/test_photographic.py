"""The photographic style: deterministic for a seed, licences recorded, ground truth exact.

The scenes here use a small library of generated images written by the test (the real
one is installed by ``python -m recognition.synth.library`` and is not in the repo); the
licence test reads the real manifest where it is installed.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph import load_graph
from autosweep_cad.graph.camera import Intrinsics
from autosweep_cad.pipeline.preview import graph_mesh
from recognition.metrics import mask_iou
from recognition.raster import rasterize
from recognition.synth.engine import SynthConfig, generate, write_scene
from recognition.synth.library import DEFAULT_DIR, licence_of, load_library, write_manifest
from recognition.synth.photographic import make_photographic_scene
from recognition.synth.scene import render_scene

SIZE = 96


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    """Four backdrops and six materials: gradients, stripes and noise (not photos, but
    the same code path)."""
    root = tmp_path_factory.mktemp("photos")
    rng = np.random.default_rng(0)
    entries = []
    for kind, n in (("backdrop", 4), ("material", 6)):
        (root / f"{kind}s").mkdir()
        for i in range(n):
            yy, xx = np.mgrid[0:128, 0:160]
            img = np.stack([(xx * (i + 1)) % 256, (yy * 3 + 40 * i) % 256, rng.integers(0, 256, (128, 160))], -1)
            name = f"{kind}s/test_{i}.jpg"
            Image.fromarray(img.astype(np.uint8)).save(root / name, quality=90)
            digest = hashlib.sha256((root / name).read_bytes()).hexdigest()
            entries.append(
                {
                    "file": name,
                    "kind": kind,
                    "package": "test",
                    "version": "0",
                    "path": name,
                    "licence": "CC0-1.0",
                    "licence_files": "*",
                    "sha256": digest,
                }
            )
    write_manifest(root, entries)
    return root


def _cfg(library: Path, count: int = 4, seed: int = 3, workers: int = 1) -> SynthConfig:
    return SynthConfig(count=count, seed=seed, size=SIZE, style="photographic", photos=str(library), workers=workers)


def test_photographic_scenes_are_deterministic_for_a_seed(library, tmp_path):
    generate(_cfg(library), tmp_path / "a", progress=False)
    generate(_cfg(library, workers=2), tmp_path / "b", progress=False)
    for i in range(4):
        a, b = tmp_path / "a" / f"scene_{i:06d}", tmp_path / "b" / f"scene_{i:06d}"
        for f in ("image.jpg", "parts.json", "gt.npz"):
            assert (a / f).read_bytes() == (b / f).read_bytes(), (i, f)
        meta_a, meta_b = (json.loads((d / "scene.json").read_text()) for d in (a, b))
        assert meta_a["instances"] == meta_b["instances"] and meta_a["view"] == meta_b["view"]
    index = json.loads((tmp_path / "a" / "index.json").read_text())
    assert index["config"]["style"] == "photographic"
    assert index["config"]["library"] == load_library(library).digest


def test_a_set_is_not_resumed_with_another_library(library, tmp_path):
    generate(_cfg(library, count=1), tmp_path / "a", progress=False)
    other = tmp_path / "other"
    other.mkdir()
    doc = json.loads((library / "manifest.json").read_text())
    for e in doc["images"]:
        (other / e["file"]).parent.mkdir(exist_ok=True)
        (other / e["file"]).write_bytes((library / e["file"]).read_bytes())
    write_manifest(other, doc["images"][:-1])  # one image fewer: another digest
    with pytest.raises(BadInputError, match="other settings"):
        generate(_cfg(other, count=2), tmp_path / "a", progress=False)


def _projection(scene_dir: Path) -> tuple[tuple[str, ...], np.ndarray]:
    g = load_graph(scene_dir / "parts.json")
    mesh = graph_mesh(g)
    cam = g.camera
    from autosweep_cad.graph.camera import world_to_camera

    r = rasterize(world_to_camera(mesh.vertices, cam.world_from_camera), mesh.faces, Intrinsics.of(cam))
    return g.names, np.where(r.hit, mesh.part_of_face[np.maximum(r.face, 0)], -1)


def test_photographic_ground_truth_is_exact(library, tmp_path):
    """Every body mask is the visible pixels of its part: inside the part graph's own
    projection, and equal to the stored camera-frame mesh's raster where nothing is in
    front; several objects are each annotated."""
    cfg = _cfg(library, count=10, seed=21)
    generate(cfg, tmp_path, progress=False)
    bodies_seen = multi = 0
    for i in range(10):
        d = tmp_path / f"scene_{i:06d}"
        meta = json.loads((d / "scene.json").read_text())
        names, projected = _projection(d)
        gt = np.load(d / "gt.npz")
        parts_in_view = {e["part"] for e in meta["instances"] if e["file"] and e["class"].endswith("_body")}
        multi += len(parts_in_view) > 1 and any("_" in p and p.split("_")[-1].isdigit() for p in parts_in_view)
        for e in meta["instances"]:
            if not e["file"]:
                continue
            m = np.asarray(Image.open(d / e["file"])) >= 128
            assert m.sum() == e["pixels"]
            part = names.index(e["part"])
            assert (m & (projected != part)).sum() == 0, (i, e)
            assert ((gt["part"] == part) == m).all() if e["class"].endswith("_body") else True
            if e["class"].endswith("_body"):
                bodies_seen += 1
                assert mask_iou(m, gt["part"] == part) == 1.0
    assert bodies_seen >= 8 and multi >= 1


def test_empty_photos_have_no_instances(library):
    lib = load_library(library)
    empty = []
    for seed in range(120):
        s = make_photographic_scene(seed, 48, ("can", "box"), lib)
        if s.view["empty"]:
            empty.append(s)
    assert 2 <= len(empty) <= 20  # about 6% of photos hold no object
    r = render_scene(empty[0])
    assert (r.part < 0).all() and r.image.std() > 0


def test_layouts_and_framings_all_occur(library):
    lib = load_library(library)
    seen = [make_photographic_scene(seed, 48, ("can",), lib).view for seed in range(60)]
    assert {v["layout"] for v in seen} == {"tabletop", "product", "backdrop", "checker"}
    assert {v["framing"] for v in seen} == {"small", "normal", "close"}


def test_licence_is_read_from_the_last_matching_stanza():
    text = (
        "Format: https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/\n\n"
        "Files: *\nCopyright: someone\nLicense: GPL-2+\n\n"
        "Files:\n base/textures/a.png\n base/textures/b*.png\nCopyright: other\nLicense: CC-BY-3.0\n text\n"
    )
    assert licence_of(text, "base/textures/b7.png") == ("CC-BY-3.0", "base/textures/b*.png")
    assert licence_of(text, "base/textures/c.png") == ("GPL-2+", "*")


def test_missing_library_is_a_clear_error(tmp_path):
    with pytest.raises(BadInputError, match="no photo library"):
        load_library(tmp_path)
    with pytest.raises(BadInputError, match="no photo library"):
        write_scene(_cfg(tmp_path, count=1), 0, tmp_path)


FREE = {"GPL-2+", "GPL-2", "GPL-3+", "CC-BY-SA-3.0", "CC-BY-3.0", "CC0-1.0", "public-domain", "Expat", "LGPL-2.1+"}


@pytest.mark.skipif(not (DEFAULT_DIR / "manifest.json").is_file(), reason="photo library not installed")
def test_installed_library_records_a_free_licence_for_every_image():
    doc = json.loads((DEFAULT_DIR / "manifest.json").read_text())
    assert doc["images"]
    for e in doc["images"]:
        assert e["licence"] in FREE, e
        assert e["package"] and e["version"] and e["path"]
        assert hashlib.sha256((DEFAULT_DIR / e["file"]).read_bytes()).hexdigest() == e["sha256"]
