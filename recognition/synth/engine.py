"""The data engine: N scenes with ground truth into a folder, deterministic, in parallel.

Scene ``i`` of a set depends only on ``(seed, i, size, families, supersample, clutter, busy, style)``
(and, for the photographic style, the photo library, whose digest the set records): its own
seed is ``SeedSequence([seed, i])``, so a set is the same however many workers make it,
and an interrupted run resumes where it stopped (a scene folder appears, by rename, only
when all its files are written; existing ones are kept). The layout is documented in
``docs/synthetic-data.md``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from autosweep_cad.errors import BadInputError
from autosweep_cad.graph.camera import world_to_camera
from autosweep_cad.staging import write_text_atomic
from recognition.masks import MaskClass
from recognition.synth.families import FAMILIES
from recognition.synth.library import DEFAULT_DIR, PhotoLibrary, load_library
from recognition.synth.scene import PART

__all__ = ["SCENE_FORMAT", "STYLES", "SynthConfig", "generate", "scene_masks", "scene_seed", "write_scene"]

SCENE_FORMAT = "autosweep.synthscene/1"
STYLES = ("default", "photographic")


@dataclass(frozen=True)
class SynthConfig:
    """What ``autosweep synth`` makes. ``families`` empty means all of them."""

    count: int
    seed: int = 0
    size: int = 256
    families: tuple[str, ...] = ()
    supersample: int = 1
    clutter: bool = True
    #: Real-photo framings: close-ups the frame cuts, a second object (see ``make_scene``).
    busy: bool = False
    #: ``default`` (procedural rooms) or ``photographic`` (:mod:`recognition.synth.photographic`).
    style: str = "default"
    #: The photographic style's library: its digest is part of the set's identity, its folder is not.
    library: str = ""
    photos: str = str(DEFAULT_DIR)
    workers: int = 2

    def check(self) -> SynthConfig:
        if self.count < 1:
            raise BadInputError("N", f"must be at least 1 (got {self.count})")
        if not 32 <= self.size <= 2048:
            raise BadInputError("--size", f"must be within 32..2048 pixels (got {self.size})")
        unknown = [f for f in self.families if f not in FAMILIES]
        if unknown:
            raise BadInputError("--families", f"unknown family '{unknown[0]}' (choose from {', '.join(FAMILIES)})")
        if self.supersample not in (1, 2, 3, 4):
            raise BadInputError("--supersample", f"must be 1..4 (got {self.supersample})")
        if self.style not in STYLES:
            raise BadInputError("--style", f"unknown style '{self.style}' (choose from {', '.join(STYLES)})")
        if self.workers < 1:
            raise BadInputError("--workers", f"must be at least 1 (got {self.workers})")
        return self

    @property
    def min_pixels(self) -> int:
        """Smallest visible instance kept as a mask (0.03% of the image, at least 12 px)."""
        return max(12, round(3e-4 * self.size * self.size))


def scene_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def scene_name(index: int) -> str:
    return f"scene_{index:06d}"


def write_scene(cfg: SynthConfig, index: int, out: Path) -> dict:
    """Render scene ``index`` into ``out/scene_NNNNNN/`` (atomically); returns its summary."""
    from PIL import Image

    from recognition.synth.scene import instance_masks, make_scene, render_scene

    final = out / scene_name(index)
    if (final / "scene.json").is_file():
        return json.loads((final / "scene.json").read_text())["summary"]
    t0 = time.perf_counter()
    seed = scene_seed(cfg.seed, index)
    if cfg.style == "photographic":
        from recognition.synth.photographic import make_photographic_scene

        scene = make_photographic_scene(seed, cfg.size, cfg.families or None, _library(cfg.photos, cfg.library))
    else:
        scene = make_scene(seed, cfg.size, cfg.families or None, clutter=cfg.clutter, busy=cfg.busy)
    rendered = render_scene(scene, cfg.supersample)
    instances = instance_masks(scene, rendered, np.random.default_rng(seed + 1), cfg.min_pixels)

    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=out))
    try:
        (stage / "masks").mkdir()
        Image.fromarray(rendered.image).save(stage / "image.jpg", quality=scene.post["jpeg_quality"])
        listed = []
        for inst in instances:
            entry = {k: inst[k] for k in ("class", "part", "cap", "pixels")}
            if "file" in inst:
                Image.fromarray(np.where(inst["mask"], 255, 0).astype(np.uint8)).save(
                    stage / "masks" / inst["file"], compress_level=1
                )
                entry["file"] = f"masks/{inst['file']}"
            else:
                entry["file"] = None  # hidden or too small to count as an instance
            listed.append(entry)
        (stage / "parts.json").write_text(scene.graph.to_json())
        Image.fromarray(np.where(rendered.edges, 255, 0).astype(np.uint8)).save(stage / "edges.png", compress_level=1)
        obj = np.array([s.kind == PART for s in scene.surfaces])[scene.owner]
        used = np.unique(scene.faces[obj])
        remap = np.full(len(scene.vertices), -1)
        remap[used] = np.arange(len(used))
        np.savez_compressed(
            stage / "gt.npz",
            depth=rendered.depth,
            part=rendered.part,
            region=rendered.region,
            vertices=world_to_camera(scene.vertices[used], scene.camera.world_from_camera).astype(np.float32),
            faces=remap[scene.faces[obj]].astype(np.int32),
            face_part=np.array([s.part for s in scene.surfaces])[scene.owner[obj]].astype(np.int16),
            face_region=scene.region[obj],
        )
        summary = {
            "index": index,
            "family": scene.family,
            "group": FAMILIES[scene.family].group,
            "style": scene.style,
            "parts": len(scene.graph.parts),
            "instances": sum(1 for e in listed if e["file"]),
            "seconds": round(time.perf_counter() - t0, 4),
        }
        meta = {
            "format": SCENE_FORMAT,
            "seed": seed,
            "size": cfg.size,
            "family": scene.family,
            "group": FAMILIES[scene.family].group,
            "style": scene.style,
            "view": scene.view,
            "post": {k: v for k, v in scene.post.items() if k != "background_seed"},
            "instances": listed,
            "summary": summary,
        }
        # scene.json last: its presence marks the folder complete.
        (stage / "scene.json").write_text(json.dumps(meta, indent=1) + "\n")
        os.chmod(stage, 0o755)
        os.rename(stage, final)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return summary


@lru_cache(maxsize=2)
def _library(root: str, digest: str) -> PhotoLibrary:
    lib = load_library(Path(root))
    if digest and lib.digest != digest:
        raise BadInputError(root, f"holds photo library {lib.digest}, but this set was made with {digest}")
    return lib


def with_library(cfg: SynthConfig) -> SynthConfig:
    """``cfg`` with its photo library's digest filled in (photographic style only)."""
    if cfg.style != "photographic":
        return cfg
    return replace(cfg, library=load_library(Path(cfg.photos)).digest)


def scene_masks(scene_dir: Path) -> list[tuple[MaskClass, np.ndarray]]:
    """A written scene's true instance masks as they are: an occluded part can be in two
    pieces, which :func:`~recognition.masks.read_masks` (made for masks a user draws,
    where two pieces mean two objects) refuses."""
    from PIL import Image

    out = []
    for png in sorted((Path(scene_dir) / "masks").glob("*.png")):
        cls = MaskClass(png.stem.rsplit("_", 1)[0])
        out.append((cls, np.asarray(Image.open(png)) >= 128))
    return out


@contextmanager
def _single_threaded_blas():
    """Environment for spawned workers (read when they start); restored afterwards."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {n: os.environ.get(n) for n in names}
    for n in names:
        os.environ.setdefault(n, "1")
    try:
        yield
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def _work(args: tuple[SynthConfig, int, str]) -> dict:
    cfg, index, out = args
    return write_scene(cfg, index, Path(out))


def _set_config(cfg: SynthConfig) -> dict:
    """What defines a set's scenes (JSON types, as index.json holds it)."""
    return json.loads(json.dumps({k: v for k, v in asdict(cfg).items() if k not in ("workers", "photos")}))


def generate(cfg: SynthConfig, out: Path, *, progress: bool = True) -> list[dict]:
    """Make scenes ``0..count-1`` in ``out`` (kept ones are reused); returns summaries."""
    import multiprocessing as mp

    from tqdm import tqdm

    cfg = with_library(cfg.check())
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInputError(str(out), "exists and is not a directory")
    made = _set_config(cfg)
    if (out / "index.json").is_file():
        # Keys a set made before they existed had their defaults.
        before = {**_set_config(SynthConfig(count=1)), **json.loads((out / "index.json").read_text()).get("config", {})}
        before.pop("count")
        if before != {k: v for k, v in made.items() if k != "count"}:
            raise BadInputError(
                str(out), "holds scenes made with other settings (see its index.json); give another folder"
            )
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob(".scene_*"):  # staging folders of an interrupted run
        shutil.rmtree(stale, ignore_errors=True)
    jobs = [(cfg, i, str(out)) for i in range(cfg.count)]
    bar = tqdm(total=cfg.count, desc="synth", unit="scene", disable=not progress, smoothing=0.05)
    summaries: list[dict] = []
    try:
        if cfg.workers == 1:
            for job in jobs:
                summaries.append(_work(job))
                bar.update()
        else:
            # spawn: every worker imports OpenCascade itself (no state shared by fork).
            # One BLAS thread per worker: the workers already fill the cores, and
            # oversubscribed BLAS threads cost more than they give.
            with _single_threaded_blas(), mp.get_context("spawn").Pool(cfg.workers) as pool:
                for summary in pool.imap_unordered(_work, jobs, chunksize=4):
                    summaries.append(summary)
                    bar.update()
    finally:
        bar.close()
    summaries.sort(key=lambda s: s["index"])
    index = {
        "format": "autosweep.synthset/1",
        "config": made,
        "families": sorted({s["family"] for s in summaries}),
        "count": len(summaries),
        "scenes": [scene_name(s["index"]) for s in summaries],
    }
    write_text_atomic(out / "index.json", json.dumps(index, indent=1) + "\n")
    return summaries
