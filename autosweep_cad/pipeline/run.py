"""``autosweep run``: photo (+ masks) in, every output file written atomically.

Two entries, one path: :func:`run_photo` segments the photo with GeoNet
(:mod:`recognition.vision.segment`) and :func:`run_with_masks` reads the user's masks; both then
model, build and write the same files (the masks used, in ``OUT/masks/``, included).
A ``box`` (``--box``) narrows either to the object inside it: the network segments a crop
around it, or the given masks are picked by it (:meth:`recognition.masks.MaskSet.within`);
modeling then sees the whole photo, as without a box.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from autosweep_cad.errors import NothingFoundError
from autosweep_cad.solids.build import Model
from autosweep_cad.staging import check_output_dir, staged_dir
from recognition.masks import Box, MaskError, MaskSet, exif_focal_px, load_photo, read_masks, write_masks
from recognition.modeling import FittedParts, ModelingOptions, ModelingResult, fit_parts, graph_from_fit

if TYPE_CHECKING:
    from collections.abc import Iterable

    from autosweep_cad.files.export import Format
    from autosweep_cad.graph import PartGraph

__all__ = [
    "build_and_write",
    "fit_mask_set",
    "model_name",
    "photo_edges",
    "run_photo",
    "run_with_masks",
    "segmenter",
    "trajectory_classifier",
]


def segmenter(refine: bool = True, objectness: bool = True):
    """The shipped GeoNet (+ refinement, + objectness test), loaded once per process."""
    # One cache key however it is called (segmenter(True) warms what recognize() uses).
    return _segmenter(bool(refine), bool(objectness))


@lru_cache(maxsize=4)
def _segmenter(refine: bool, objectness: bool):
    from recognition.vision.segment import Segmenter

    return Segmenter(refine=None if refine else False, objectness=None if objectness else False)


@lru_cache(maxsize=1)
def trajectory_classifier():
    """The shipped straight/curved LeNet, loaded once per process."""
    # The numpy forward pass of the LeNet: no torch import for a run on given masks.
    from recognition.vision.trajectory_infer import TrajectoryClassifier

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


#: Stems that name no object (``image``, ``photo-2``, ``Screenshot_3``): the folder names it.
_GENERIC_STEM = re.compile(
    r"(?:image|photo|img|picture|pic|frame|capture|snapshot|screenshot|untitled|download)[0-9_-]*", re.IGNORECASE
)
#: A camera roll's numbered names (``IMG_1234``, ``IMG_20240101_123456``) stay as they are.
_CAMERA_ROLL = re.compile(r"img[_-]?[0-9]{4}[0-9_-]*", re.IGNORECASE)
#: The part graph's identifier rule (autosweep_cad/graph/schema: ``#/$defs/identifier``).
_GRAPH_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


def model_name(photo: Path) -> str:
    """The model's name: the photo's stem, or its folder's name when the stem is a generic
    one and the folder's name is a valid name; ``model`` when the stem is not one."""
    photo = Path(os.path.abspath(photo))
    stem = photo.stem
    if _GENERIC_STEM.fullmatch(stem) and not _CAMERA_ROLL.fullmatch(stem):
        if _GRAPH_NAME.fullmatch(photo.parent.name):
            return photo.parent.name
    return stem if _GRAPH_NAME.fullmatch(stem) else "model"


#: The gray photo is blurred by this sigma (px) before its gradient is taken, as for the
#: refinement network's contour map (:func:`recognition.vision.refine.image_maps`).
EDGE_SIGMA_PX = 2.0


def photo_edges(image: np.ndarray) -> np.ndarray:
    """The edge map (H', W', 2) float32 that the modeling stage fits predicted masks'
    sizes to: the gradient (x, y) of the photo (H, W, 3) uint8, gray and blurred by
    :data:`EDGE_SIGMA_PX`, at the stage's working resolution
    (:data:`recognition.modeling.stage.WORK_PX`), over the 99th percentile of its
    magnitude. Its magnitude is the refinement network's contour map; the direction is
    kept, because only the component across a body's outline counts
    (:func:`recognition.modeling.sweep.edge_runs`)."""
    import cv2

    from recognition.modeling.stage import WORK_PX

    h, w = image.shape[:2]
    s = WORK_PX / max(h, w)
    if s < 1:
        image = cv2.resize(image, (max(8, round(w * s)), max(8, round(h * s))), interpolation=cv2.INTER_AREA)
    gray = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255
    smooth = cv2.GaussianBlur(gray, (0, 0), EDGE_SIGMA_PX)
    grad = np.stack([cv2.Sobel(smooth, cv2.CV_32F, 1, 0), cv2.Sobel(smooth, cv2.CV_32F, 0, 1)], axis=-1)
    return grad / max(float(np.percentile(np.hypot(grad[..., 0], grad[..., 1]), 99)), 1e-3)


def fit_mask_set(
    image: np.ndarray,
    mask_set: MaskSet,
    photo: Path,
    *,
    focal_px,
    fov_deg,
    assign=None,
    predicted: bool = False,
    network: bool = False,
    cache=None,
    ends=None,
) -> tuple[FittedParts, str | None]:
    """The modeling stage's fit (no CAD kernel needed), and where its focal came from.
    ``assign``: profile mask -> body mask pairs that override the labelling (the studio's
    "this profile belongs to that body"). ``predicted``: the masks are the network's for
    this photo, and the sizes are fitted to the photo's edges as well (:func:`photo_edges`;
    given masks are the user's word for the outline and are fitted alone). ``network``
    (which ``predicted`` implies): the masks are the network's, at least in part; their
    outlines are a few pixels off, so the focal length, when none is given, is not read
    from the far rims or a box's outline (``ModelingOptions.for_masks``). ``cache``: a
    :class:`~recognition.modeling.fit_cache.FitCache` of per-body fits (the studio's).
    ``ends``: body mask -> the pixel where its axis ends (the studio's stroked parts;
    ``fit_parts(ends=...)``)."""
    focal, source = _focal(image, photo, focal_px, fov_deg)
    edges = photo_edges(image) if predicted else None
    fit = fit_parts(
        mask_set,
        focal_px=focal,
        classifier=trajectory_classifier(),
        assign=assign,
        edges=edges,
        cache=cache,
        ends=ends,
        options=ModelingOptions.for_masks(network or predicted),
    )
    return fit, source


def _graph(fit: FittedParts, source: str | None, photo: Path, size_mm: float) -> ModelingResult:
    result = graph_from_fit(fit, size_mm=size_mm, name=model_name(photo))
    return result if source is None else replace(result, focal_from=source)


def _trusted(
    model: Model, masks: MaskSet, sources: dict, scores: dict | None, min_confidence: float | None
) -> tuple[Model, dict[str, float], list[str], np.ndarray]:
    """The model with its calibrated confidences in its graph (:mod:`.confidence`), less
    the parts under ``min_confidence`` and those hanging from them; the part confidences;
    the warnings that say what was dropped, or that the model is probably wrong; and the
    part each pixel of the photo sees (:func:`~.preview.parts_seen`, for the overlay).
    Raises NothingFoundError (nothing written yet) when no part is left."""
    from autosweep_cad.pipeline.confidence import LOW_CONFIDENCE, confidence
    from autosweep_cad.pipeline.preview import parts_seen

    graph = model.graph
    seen = parts_seen(graph)
    conf = confidence(graph, masks, sources, scores, seen=seen)
    warnings: list[str] = []
    if min_confidence is not None:
        gone: set[str] = set()
        for p in graph.parts:  # parents come before their children
            if p.parent in gone:
                gone.add(p.name)
                warnings.append(f"{p.name}: dropped (it hangs from {p.parent}, which was dropped)")
            elif conf.parts.get(p.name, 1.0) < min_confidence:
                gone.add(p.name)
                warnings.append(
                    f"{p.name}: dropped (confidence {conf.parts[p.name]:.2f} below --min-confidence {min_confidence:g})"
                )
        if len(gone) == len(graph.parts):
            best = max(conf.parts.values(), default=0.0)
            raise NothingFoundError(
                "--min-confidence", f"no part found at or above {min_confidence:g} (the most trusted has {best:.2f})"
            )
        if gone:
            graph = graph.keeping(p.name for p in graph.parts if p.name not in gone)
            seen = parts_seen(graph)
            conf = confidence(graph, masks, sources, scores, seen=seen)
    parts = tuple(
        replace(p, confidence=round(conf.parts[p.name], 4) if p.name in conf.parts else None) for p in graph.parts
    )
    graph = replace(graph, parts=parts, confidence=round(conf.model, 4))
    built = tuple(replace(bp, part=graph.part(bp.name)) for bp in model.parts if bp.name in graph.names)
    if conf.model < LOW_CONFIDENCE:
        warnings.append(f"low confidence ({conf.model:.2f}): the model may not match the photo; see overlay.png")
    return Model(graph=graph, parts=built), conf.parts, warnings, seen


def _write_overlay(
    image: np.ndarray, graph, mask_set: MaskSet, confidences: dict[str, float], seen: np.ndarray, stage: Path
) -> None:
    """``overlay.png``: the masks and the model's outline over the photo."""
    from PIL import Image

    from autosweep_cad.pipeline.preview import OVERLAY_FILENAME, overlay

    masks_drawn = [(i.cls.value, i.mask) for i in mask_set.instances]
    drawn = overlay(image, graph, masks_drawn, confidences=confidences, seen=seen)
    Image.fromarray(drawn).save(stage / OVERLAY_FILENAME, compress_level=1)


def build_and_write(
    image: np.ndarray,
    mask_set: MaskSet,
    result: ModelingResult,
    out: Path,
    *,
    scores: dict | None,
    seconds: dict,
    print_options=None,
    min_confidence: float | None = None,
    formats: Iterable[Format] | None = None,
    preview: bool = True,
) -> ModelingResult:
    """Build ``result``'s graph, measure its confidence and write every file of a run
    into ``out`` atomically. ``formats`` (None: all) and ``preview`` choose the model's
    files; the rest (the overlay, the masks) are always written. The studio writes only
    what its page shows and the rest later (:func:`write_remaining`)."""
    from concurrent.futures import Future, ThreadPoolExecutor

    from autosweep_cad.files.export import Format, write_into
    from autosweep_cad.pipeline.preview import write_preview
    from autosweep_cad.solids.build import build_what_builds

    t2 = time.perf_counter()
    model, dropped = build_what_builds(result.graph)
    model, confidences, trust, seen = _trusted(model, mask_set, result.sources, scores, min_confidence)
    result = replace(result, graph=model.graph, warnings=(*result.warnings, *dropped, *trust))
    t3 = time.perf_counter()
    # The two pictures are numpy and zlib work, which mostly runs outside the GIL: drawn in
    # two threads beside the CAD files, they take the second core. Each thread writes its
    # own file, so the files are those of a run in one thread, byte for byte.
    with staged_dir(out, whole=("masks",)) as stage, ThreadPoolExecutor(2) as pool:
        pictures: list[Future[Any]] = [
            pool.submit(_write_overlay, image, result.graph, mask_set, confidences, seen, stage)
        ]
        if preview:  # preview.png: the model from the photo's camera and a 3/4 view
            pictures.append(pool.submit(write_preview, result.graph, stage))
        write_into(model, stage, tuple(Format) if formats is None else formats, photo=image)  # GLB textured
        write_masks(mask_set, stage / "masks")
        if scores is not None:
            # Beside masks/, not in it: masks/ stays a valid --masks folder.
            (stage / "mask_scores.json").write_text(json.dumps(scores, indent=1, sort_keys=True))
        thin: list[str] = []
        if print_options is not None:
            # Inside the run's staging, so the run and its print land together or not at all.
            from autosweep_cad.solids.printing import prepare_print

            thin = list(prepare_print(result.graph, stage / "print", print_options).thin)
        for job in pictures:
            job.result()
    t4 = time.perf_counter()
    seconds = {**seconds, **{f"model.{k}": v for k, v in result.seconds.items()}, "build": t3 - t2, "write": t4 - t3}
    return replace(result, seconds=seconds, warnings=(*result.warnings, *thin))


def write_remaining(graph: PartGraph, folder: Path, formats: Iterable[Format], *, preview: bool) -> None:
    """The files of a run that :func:`build_and_write` was told to leave out, written
    into ``folder`` later: ``graph`` (the run's final graph, confidences included) is
    built again (the same solids: the confidence does not change them) and the files
    land in ``folder`` only once all are written."""
    import shutil
    import tempfile

    from autosweep_cad.files.export import write_into
    from autosweep_cad.pipeline.preview import PREVIEW_FILENAME, write_preview
    from autosweep_cad.solids.build import build_what_builds

    model, _ = build_what_builds(graph)
    stage = Path(tempfile.mkdtemp(prefix=".remaining-", dir=folder))
    try:
        names = write_into(model, stage, formats)
        if preview:
            write_preview(graph, stage)
            names.append(PREVIEW_FILENAME)
        for name in names:
            os.replace(stage / name, folder / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def run_with_masks(
    photo: Path,
    masks: Path,
    out: Path,
    *,
    focal_px: float | None = None,
    fov_deg: float | None = None,
    size_mm: float = 100.0,
    print_options=None,
    min_confidence: float | None = None,
    box: Box | None = None,
    overlap_imports: bool = False,
) -> ModelingResult:
    """Photo + masks -> part graph -> CAD files in ``out`` (nothing written on failure).

    ``print_options`` (:class:`autosweep_cad.solids.printing.PrintOptions`) also writes the
    print files of ``autosweep print`` into ``out/print/``. ``min_confidence`` drops the
    parts whose calibrated confidence is below it (NothingFoundError when none is left). ``box`` keeps
    the masks that lie mostly inside it, clipped to it (BadInputError when it reaches outside the photo,
    NothingFoundError when no body mask is left). ``overlap_imports`` (the CLI's cold
    start): read and fit in a worker process while this one imports build123d, when it is
    not imported yet. Returns the modeling result, its ``seconds`` extended to every
    stage of the run.
    """
    import sys

    check_output_dir(out)
    kw: dict[str, Any] = {"focal_px": focal_px, "fov_deg": fov_deg, "box": box}
    if overlap_imports and "build123d" not in sys.modules:
        image, mask_set, fit, source, seconds = beside_cad(fit_masks, photo, masks, **kw)
    else:
        image, mask_set, fit, source, seconds = fit_masks(photo, masks, **kw)
    return build_and_write(
        image,
        mask_set,
        _graph(fit, source, photo, size_mm),
        out,
        scores=None,
        seconds=seconds,
        print_options=print_options,
        min_confidence=min_confidence,
    )


def fit_masks(photo: Path, masks: Path, *, focal_px, fov_deg, box: Box | None = None):
    """The modeling half of :func:`run_with_masks`, writing nothing and needing neither
    torch nor the CAD kernel: the photo, its checked masks (those inside ``box``), the
    fitted parts, where the focal came from, stage seconds."""
    t0 = time.perf_counter()
    image = load_photo(photo)
    if box is not None:
        box.check_inside(image.shape[1], image.shape[0])
    mask_set = read_masks(masks, shape=image.shape[:2])
    if mask_set.width != image.shape[1] or mask_set.height != image.shape[0]:
        raise MaskError(
            str(masks),
            f"masks are {mask_set.width}x{mask_set.height} but the photo is {image.shape[1]}x{image.shape[0]}",
        )
    if box is not None:
        mask_set = mask_set.within(box)[0]
        if not mask_set.bodies:
            raise NothingFoundError(str(masks), f"no part found inside box {box}")
    seconds = {"read": time.perf_counter() - t0}
    return (image, mask_set, *fit_mask_set(image, mask_set, photo, focal_px=focal_px, fov_deg=fov_deg), seconds)


def recognize(
    photo: Path,
    image: np.ndarray | None,
    *,
    refine: bool,
    focal_px,
    fov_deg,
    box: Box | None = None,
    objectness: bool = True,
):
    """The recognition half of :func:`run_photo`, writing nothing: the photo's predicted
    masks, their scores, the fitted parts, where the focal came from, stage seconds.
    With ``box`` (checked to lie inside the photo), only the object inside it;
    ``objectness`` False keeps every instance the network finds.

    Nothing here needs the CAD kernel: the part graph, whose sweeps the kernel checks,
    is made from the fitted parts by the caller."""
    t0 = time.perf_counter()
    if image is None:
        image = load_photo(photo)
    t1 = time.perf_counter()
    try:
        seg = segmenter(refine, objectness)
        seg = seg(image) if box is None else seg.in_box(image, box)
    except NothingFoundError as err:
        raise NothingFoundError(str(photo), err.what if box is None else f"{err.what} inside box {box}") from None
    # The sweep's edge term (fit_mask_set(predicted=True)) is not on in photo runs yet: it is
    # tested on generated scenes, and its effect on the recognition benchmarks and on
    # real photos is still to be measured (issue 18).
    fit, source = fit_mask_set(image, seg.masks, photo, focal_px=focal_px, fov_deg=fov_deg, network=True)
    return seg.masks, seg.scores, fit, source, {"read": t1 - t0, **seg.seconds}


def beside_cad(fn, *args, **kw):
    """``fn(*args, **kw)`` in a fresh worker process while this one imports the CAD side:
    :func:`recognize` (photo alone) or :func:`fit_masks` (photo and masks).

    A cold start spends about 2 s importing torch and 3 s importing build123d (with
    OpenCascade). Imports hold the GIL, so threads cannot overlap them; two processes on
    two cores can. Errors come back as the same exceptions."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        pending = pool.apply_async(fn, args, kw)
        # Everything the graph, the build and the writers import, while the worker
        # segments (build123d alone finishes first, and this process would then wait),
        # and what the graph's check, the confidence and the pictures import on first use.
        import build123d  # noqa: F401
        import jsonschema  # noqa: F401
        import trimesh  # noqa: F401
        from PIL import ImageDraw, ImageFont, PngImagePlugin  # noqa: F401

        import autosweep_cad.files.export
        import autosweep_cad.files.texture
        import autosweep_cad.pipeline.confidence
        import autosweep_cad.pipeline.preview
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
    min_confidence: float | None = None,
    box: Box | None = None,
    objectness: bool = True,
) -> ModelingResult:
    """Photo alone -> predicted masks -> part graph -> CAD files in ``out``.

    Raises :class:`~autosweep_cad.errors.NothingFoundError` (``no part found``) when the
    network finds no body, before anything is written. ``overlap_imports`` (the CLI's
    cold start): recognize in a worker process while this one imports build123d, when
    neither is imported yet. ``box``: recognize only the object inside it
    (:meth:`recognition.vision.segment.Segmenter.in_box`; BadInputError when it reaches
    outside the photo). ``objectness`` False: keep the instances the objectness test
    would drop as background (:mod:`recognition.vision.objectness`).
    """
    import sys

    check_output_dir(out)
    image = load_photo(photo)
    if box is not None:
        box.check_inside(image.shape[1], image.shape[0])
    kw: dict[str, Any] = {
        "refine": refine,
        "focal_px": focal_px,
        "fov_deg": fov_deg,
        "box": box,
        "objectness": objectness,
    }
    if overlap_imports and not {"torch", "build123d"} & set(sys.modules):
        masks, scores, fit, source, seconds = beside_cad(recognize, photo, None, **kw)
    else:
        masks, scores, fit, source, seconds = recognize(photo, image, **kw)
    result = _graph(fit, source, photo, size_mm)
    result = build_and_write(
        image,
        masks,
        result,
        out,
        scores=scores,
        seconds=seconds,
        print_options=print_options,
        min_confidence=min_confidence,
    )
    return replace(result, warnings=(*masks.warnings, *result.warnings))
