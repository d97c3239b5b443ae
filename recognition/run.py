"""``autosweep run``: photo (+ masks) in, every output file written atomically."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

from autosweep_cad.staging import check_output_dir, staged_dir

from .masks import MaskError, load_photo, read_masks, write_masks
from .modeling import ModelingResult, model_from_masks

__all__ = ["run_with_masks"]


def run_with_masks(
    photo: Path,
    masks: Path,
    out: Path,
    *,
    focal_px: float | None = None,
    fov_deg: float | None = None,
    size_mm: float = 100.0,
) -> ModelingResult:
    """Photo + masks -> part graph -> CAD files in ``out`` (nothing written on failure).

    Returns the modeling result, its ``seconds`` extended to every stage of the run.
    """
    from PIL import Image

    from autosweep_cad.build import build_model
    from autosweep_cad.export import write_into

    from .preview import overlay

    t0 = time.perf_counter()
    check_output_dir(out)
    image = load_photo(photo)
    mask_set = read_masks(masks, shape=image.shape[:2])
    if mask_set.width != image.shape[1] or mask_set.height != image.shape[0]:
        raise MaskError(str(masks), f"masks are {mask_set.width}x{mask_set.height} but the photo is {image.shape[1]}x{image.shape[0]}")
    if fov_deg is not None:
        focal_px = 0.5 * image.shape[0] / math.tan(math.radians(fov_deg) / 2)
    t1 = time.perf_counter()
    result = model_from_masks(mask_set, focal_px=focal_px, size_mm=size_mm, name=Path(photo).stem if Path(photo).stem.isidentifier() else "model")
    t2 = time.perf_counter()
    model = build_model(result.graph)
    t3 = time.perf_counter()
    with staged_dir(out) as stage:
        write_into(model, stage)
        Image.fromarray(overlay(image, result.graph, [(i.cls.value, i.mask) for i in mask_set.instances])).save(stage / "overlay.png")
        write_masks(mask_set, stage / "masks")
    t4 = time.perf_counter()
    seconds = {"read": t1 - t0, **{f"model.{k}": v for k, v in result.seconds.items()}, "build": t3 - t2, "write": t4 - t3}
    return replace(result, seconds=seconds)
