"""``autosweep run``: photo (+ masks) in, every output file written atomically.

Two entries, one path: :func:`run_photo` segments the photo with GeoNet
(:mod:`recognition.vision.segment`) and :func:`run_with_masks` reads the user's masks; both then
model, build and write the same files (the masks used, in ``OUT/masks/``, included).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from autosweep_cad.errors import NothingFoundError
from autosweep_cad.staging import check_output_dir, staged_dir
from recognition.masks import MaskError, MaskSet, exif_focal_px, load_photo, read_masks, write_masks
from recognition.modeling import FittedParts, ModelingResult, fit_parts, graph_from_fit

__all__ = ["run_photo", "run_with_masks", "segmenter", "trajectory_classifier"]


@lru_cache(maxsize=2)
def segmenter(refine: bool = True):
    """The shipped GeoNet (+ refinement), loaded once per process."""
    from recognition.vision.segment import Segmenter

    return Segmenter(refine=None if refine else False)


@lru_cache(maxsize=1)
def trajectory_classifier():
    """The shipped straight/curved LeNet, loaded once per process."""
    from recognition.vision.trajectory_class import TrajectoryClassifier

    return TrajectoryClassifier()


def _focal(
    image: np.ndarray, photo: Path, focal_px: float | None, fov_deg: float | None
) -> tuple[float | None, str | None]:
    """The focal length the user gave (``--focal-px``, ``--fov``), else the photo's EXIF
    35 mm equivalent, else None (estimated from the masks); and which of those it is."""
    if fov_deg is not None:
        return 0.5 * image.shape[0] / math.tan(math.radians(fov_deg) / 2), "given"
    if focal_px is not None:
        return focal_px, "given"
    exif = exif_focal_px(photo)
    return exif, "EXIF" if exif is not None else None


def _name(photo: Path) -> str:
    stem = Path(photo).stem
    return stem if stem.isidentifier() else "model"


def _fit(image: np.ndarray, mask_set: MaskSet, photo: Path, *, focal_px, fov_deg) -> tuple[FittedParts, str | None]:
    """The modeling stage's fit (no CAD kernel needed), and where its focal came from."""
    focal, source = _focal(image, photo, focal_px, fov_deg)
    return fit_parts(mask_set, focal_px=focal, classifier=trajectory_classifier()), source


def _graph(fit: FittedParts, source: str | None, photo: Path, size_mm: float) -> ModelingResult:
    result = graph_from_fit(fit, size_mm=size_mm, name=_name(photo))
    return result if source is None else replace(result, focal_from=source)


def _build_and_write(
    image: np.ndarray,
    mask_set: MaskSet,
    result: ModelingResult,
    out: Path,
    *,
    scores: dict | None,
    seconds: dict,
    print_options=None,
) -> ModelingResult:
    from PIL import Image

    from autosweep_cad.files.export import write_into
    from autosweep_cad.pipeline.preview import overlay
    from autosweep_cad.solids.build import build_model

    t2 = time.perf_counter()
    model = build_model(result.graph)
    t3 = time.perf_counter()
    with staged_dir(out, whole=("masks",)) as stage:
        write_into(model, stage, photo=image)  # model.glb textured from the photo
        Image.fromarray(overlay(image, result.graph, [(i.cls.value, i.mask) for i in mask_set.instances])).save(
            stage / "overlay.png", compress_level=1
        )
        write_masks(mask_set, stage / "masks")
        if scores is not None:
            # Beside masks/, not in it: masks/ stays a valid --masks folder.
            (stage / "mask_scores.json").write_text(json.dumps(scores, indent=1, sort_keys=True))
        thin: list[str] = []
        if print_options is not None:
            # Inside the run's staging, so the run and its print land together or not at all.
            from autosweep_cad.solids.printing import prepare_print

            thin = list(prepare_print(result.graph, stage / "print", print_options).thin)
    t4 = time.perf_counter()
    seconds = {**seconds, **{f"model.{k}": v for k, v in result.seconds.items()}, "build": t3 - t2, "write": t4 - t3}
    return replace(result, seconds=seconds, warnings=(*result.warnings, *thin))


def run_with_masks(
    photo: Path,
    masks: Path,
    out: Path,
    *,
    focal_px: float | None = None,
    fov_deg: float | None = None,
    size_mm: float = 100.0,
    print_options=None,
) -> ModelingResult:
    """Photo + masks -> part graph -> CAD files in ``out`` (nothing written on failure).

    ``print_options`` (:class:`autosweep_cad.solids.printing.PrintOptions`) also writes the
    print files of ``autosweep print`` into ``out/print/``. Returns the modeling result,
    its ``seconds`` extended to every stage of the run.
    """
    t0 = time.perf_counter()
    check_output_dir(out)
    image = load_photo(photo)
    mask_set = read_masks(masks, shape=image.shape[:2])
    if mask_set.width != image.shape[1] or mask_set.height != image.shape[0]:
        raise MaskError(
            str(masks),
            f"masks are {mask_set.width}x{mask_set.height} but the photo is {image.shape[1]}x{image.shape[0]}",
        )
    seconds = {"read": time.perf_counter() - t0}
    result = _graph(*_fit(image, mask_set, photo, focal_px=focal_px, fov_deg=fov_deg), photo, size_mm)
    return _build_and_write(image, mask_set, result, out, scores=None, seconds=seconds, print_options=print_options)


def recognize(photo: Path, image: np.ndarray | None, *, refine: bool, focal_px, fov_deg):
    """The recognition half of :func:`run_photo`, writing nothing: the photo's predicted
    masks, their scores, the fitted parts, where the focal came from, stage seconds.

    Nothing here needs the CAD kernel: the part graph, whose sweeps the kernel checks,
    is made from the fitted parts by the caller."""
    t0 = time.perf_counter()
    if image is None:
        image = load_photo(photo)
    t1 = time.perf_counter()
    try:
        seg = segmenter(refine)(image)
    except NothingFoundError as err:
        raise NothingFoundError(str(photo), err.what) from None
    fit, source = _fit(image, seg.masks, photo, focal_px=focal_px, fov_deg=fov_deg)
    return seg.masks, seg.scores, fit, source, {"read": t1 - t0, **seg.seconds}


def recognize_beside_cad(photo: Path, **kw):
    """:func:`recognize` in a fresh worker process while this one imports the CAD side.

    A cold start spends about 2 s importing torch and 3 s importing build123d (with
    OpenCascade). Imports hold the GIL, so threads cannot overlap them; two processes on
    two cores can. Errors come back as the same exceptions."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        pending = pool.apply_async(recognize, (photo, None), kw)
        # Everything the graph, the build and the writers import, while the worker
        # segments (build123d alone finishes first, and this process would then wait).
        import build123d  # noqa: F401
        import trimesh  # noqa: F401
        from PIL import PngImagePlugin  # noqa: F401

        import autosweep_cad.files.export
        import autosweep_cad.files.texture
        import autosweep_cad.solids.build  # noqa: F401

        return pending.get()


def run_photo(
    photo: Path,
    out: Path,
    *,
    focal_px: float | None = None,
    fov_deg: float | None = None,
    size_mm: float = 100.0,
    refine: bool = True,
    print_options=None,
    overlap_imports: bool = False,
) -> ModelingResult:
    """Photo alone -> predicted masks -> part graph -> CAD files in ``out``.

    Raises :class:`~autosweep_cad.errors.NothingFoundError` (``no part found``) when the
    network finds no body, before anything is written. ``overlap_imports`` (the CLI's
    cold start): recognize in a worker process while this one imports build123d, when
    neither is imported yet.
    """
    import sys

    check_output_dir(out)
    image = load_photo(photo)
    kw: dict[str, Any] = {"refine": refine, "focal_px": focal_px, "fov_deg": fov_deg}
    if overlap_imports and not {"torch", "build123d"} & set(sys.modules):
        masks, scores, fit, source, seconds = recognize_beside_cad(photo, **kw)
    else:
        masks, scores, fit, source, seconds = recognize(photo, image, **kw)
    result = _graph(fit, source, photo, size_mm)
    result = _build_and_write(image, masks, result, out, scores=scores, seconds=seconds, print_options=print_options)
    return replace(result, warnings=(*masks.warnings, *result.warnings))
