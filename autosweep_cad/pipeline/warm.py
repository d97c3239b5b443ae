"""Warm batch workers: a Dask worker imports the CAD kernel and loads the networks when it
starts, not on its first photo.

A cold worker's first photo pays for importing build123d with OpenCascade (about 3 s),
the writers, the modeling stage's lazily imported libraries (OpenCV, scikit-image's
submodules, the part graph's JSON schema) and, for photos without masks, torch and the
GeoNet weights (about 2.5 s more). :class:`WarmWorker` is a Dask worker plugin whose
``setup`` runs :func:`warm_up`: a whole ``autosweep run`` on a small drawn cylinder (its
masks given), in a temporary folder, so every module and first kernel call a photo needs
is paid before the worker takes a task (a local cluster's worker registers with the
scheduler only after it; a nanny's replacement worker runs it again).
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

import numpy as np
from distributed import WorkerPlugin

from autosweep_cad.errors import AutosweepError, NothingFoundError

__all__ = ["WarmWorker", "warm_up"]

logger = logging.getLogger(__name__)

#: The drawn warm-up photo's side (px): large enough for the modeling stage to model it.
SIDE = 160


def _cylinder(folder: Path) -> tuple[Path, Path]:
    """A grey upright cylinder on white, seen from a little above: ``photo.png`` and
    ``masks/`` (its body and its top ellipse)."""
    from PIL import Image

    yy, xx = np.mgrid[:SIDE, :SIDE] + 0.5
    cx, top, bottom, r, ry = SIDE / 2, 0.25 * SIDE, 0.8 * SIDE, 0.22 * SIDE, 0.06 * SIDE
    top_face = ((xx - cx) / r) ** 2 + ((yy - top) / ry) ** 2 <= 1
    bottom_face = ((xx - cx) / r) ** 2 + ((yy - bottom) / ry) ** 2 <= 1
    body = top_face | bottom_face | ((np.abs(xx - cx) <= r) & (yy >= top) & (yy <= bottom))
    photo = np.full((SIDE, SIDE, 3), 245, np.uint8)
    photo[body] = (120, 130, 150)
    photo[top_face] = (190, 195, 205)
    masks = folder / "masks"
    masks.mkdir()
    Image.fromarray(photo).save(folder / "photo.png")
    Image.fromarray(body.astype(np.uint8) * 255).save(masks / "cylinder_body_0.png")
    Image.fromarray(top_face.astype(np.uint8) * 255).save(masks / "cylinder_profile_0.png")
    return folder / "photo.png", masks


def warm_up(*, recognition: bool = False) -> dict[str, float | str]:
    """Import and load in this process what a photo needs: one run on a drawn cylinder
    with its masks and, with ``recognition``, GeoNet and its refinement loaded and run
    on it. Writes only into a temporary folder; returns the seconds it took and,
    should the drawn cylinder not model, why (the imports are done all the same)."""
    from autosweep_cad.pipeline.run import run_with_masks, segmenter
    from recognition.masks import load_photo

    t0 = time.perf_counter()
    report: dict[str, float | str] = {}
    with tempfile.TemporaryDirectory(prefix="autosweep-warm-") as tmp:
        photo, masks = _cylinder(Path(tmp))
        try:
            run_with_masks(photo, masks, Path(tmp) / "out", fov_deg=40.0)
        except Exception as err:  # a warm-up that fails must not stop the worker: say so
            report["masks_run"] = f"{type(err).__name__}: {err}"
            logger.warning("warm-up run failed (photos will still run): %s", report["masks_run"])
        report["masks_s"] = time.perf_counter() - t0
        if recognition:  # the rest of a run without masks is the run above
            try:
                segmenter(True)(load_photo(photo))
            except NothingFoundError as err:  # the network may see no part in a drawing
                report["segment"] = str(err)
            except AutosweepError as err:  # missing weights: each photo will report it
                report["segment"] = str(err)
                logger.warning("warm-up could not load the networks: %s", err)
            report["recognition_s"] = time.perf_counter() - t0 - float(report["masks_s"])
    return report


class WarmWorker(WorkerPlugin):
    """Dask worker plugin: :func:`warm_up` when the worker starts (``recognition``: the
    networks too, for photos without masks)."""

    def __init__(self, *, recognition: bool = False):
        self.recognition = recognition
        self.name = "autosweep-warm" + ("-recognition" if recognition else "")

    def setup(self, worker) -> None:
        worker.autosweep_warm_up = warm_up(recognition=self.recognition)
