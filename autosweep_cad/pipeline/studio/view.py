"""What the studio's page shows of a version: its parts and masks as JSON, and the
photo's masks tinted in one picture (each mask in its own colour, the list beside it in
the same colours)."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from autosweep_cad.graph import Circle, Part
from autosweep_cad.pipeline.studio.session import Session, Version
from recognition.masks import MaskSet

__all__ = ["PALETTE", "describe", "mask_colours", "photo_png", "tint_png"]

#: Mask colours, in the masks' order (the ten of matplotlib's ``tab10``).
PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
#: The tint's opacity inside a mask, and on its one-pixel outline.
FILL_ALPHA = 110
EDGE_ALPHA = 255


def mask_colours(masks: MaskSet) -> dict[str, str]:
    return {inst.name: PALETTE[k % len(PALETTE)] for k, inst in enumerate(masks.instances)}


def _rgb(colour: str) -> tuple[int, int, int]:
    return int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16)


def _png(pixels: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def photo_png(image: np.ndarray) -> bytes:
    """The photo as the modeling stage saw it (EXIF orientation applied), as PNG."""
    return _png(image)


def tint_png(masks: MaskSet) -> bytes:
    """An RGBA PNG the photo's size: each mask filled and outlined in its colour."""
    from scipy.ndimage import binary_erosion

    out = np.zeros((masks.height, masks.width, 4), np.uint8)
    colours = mask_colours(masks)
    # Bodies first, so that a profile (inside its body's mask) is drawn over it.
    for inst in sorted(masks.instances, key=lambda i: not i.cls.is_body):
        edge = inst.mask & ~binary_erosion(inst.mask, iterations=2)
        out[inst.mask] = (*_rgb(colours[inst.name]), FILL_ALPHA)
        out[edge] = (*_rgb(colours[inst.name]), EDGE_ALPHA)
    return _png(out)


def _part_size(part: Part) -> dict[str, Any]:
    """A part's bounding box (mm, world X/Y/Z), its profile and its axis length."""
    from autosweep_cad.edit.operations import arc_length
    from autosweep_cad.graph.tube import mesh_part

    span = np.ptp(mesh_part(part).vertices, axis=0)
    prof = part.profile
    profile = f"⌀ {2 * prof.radius:.1f}" if isinstance(prof, Circle) else f"{prof.width:.1f} × {prof.height:.1f}"
    return {
        "box_mm": [round(float(v), 2) for v in span],
        "profile_mm": profile,
        "length_mm": round(arc_length(part), 2),
    }


def _mask_rows(
    masks: MaskSet, scores: dict[str, float] | None, sources: dict[str, tuple[str, ...]], assign: dict[str, str]
) -> list[dict[str, Any]]:
    """One row per mask; a profile's row says the body mask it caps in this version (None:
    no part is modeled from it) and the one it was assigned to by hand, if any."""
    colours = mask_colours(masks)
    part_of = {m: p for p, names in sources.items() for m in names}
    body_of = {names[1]: names[0] for names in sources.values() if len(names) > 1}
    rows = []
    for inst in masks.instances:
        ys, xs = np.nonzero(inst.mask)
        rows.append(
            {
                "name": inst.name,
                "cls": inst.cls.value,
                "score": None if scores is None else scores.get(inst.name),
                "area": int(len(xs)),
                "box": [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1] if len(xs) else None,
                "centre": [float(xs.mean()), float(ys.mean())] if len(xs) else None,
                "colour": colours[inst.name],
                "part": part_of.get(inst.name),
                "body": None if inst.cls.is_body else body_of.get(inst.name),
                "assigned": assign.get(inst.name),
            }
        )
    return rows


def describe(session: Session, version: Version) -> dict[str, Any]:
    """The page's view of ``version`` (JSON-ready): parts, masks, the model's confidence,
    the warnings of its run, what made it, its number edits, the edit operations the
    page offers, and where it would be saved."""
    from autosweep_cad.pipeline.studio.actions import EDIT_ARGUMENTS
    from autosweep_cad.pipeline.studio.corrections import spelled

    result = version.result
    graph = result.graph
    colours = mask_colours(version.work.masks)
    parts = [
        {
            "name": p.name,
            "kind": p.kind.value,
            "parent": p.parent,
            "confidence": p.confidence,
            "masks": list(result.sources.get(p.name, ())),
            "colour": colours.get(next(iter(result.sources.get(p.name, ())), ""), "#b4b4b4"),
            **_part_size(p),
        }
        for p in graph.parts
    ]
    return {
        "version": version.number,
        "note": version.note,
        "seconds": round(version.seconds, 2),
        "name": graph.name,
        "confidence": graph.confidence,
        "size_mm": round(version.work.size_mm, 3),
        "focal_px": round(result.focal_px, 1),
        "focal_from": result.focal_from,
        "photo": {"width": version.work.masks.width, "height": version.work.masks.height},
        "parts": parts,
        "masks": _mask_rows(version.work.masks, version.work.scores, result.sources, dict(version.work.assign)),
        "edits": [spelled(e) for e in version.work.edits],
        "edit_operations": [{"name": k, "args": v} for k, v in EDIT_ARGUMENTS.items()],
        "warnings": list(result.warnings),
        "out": str(session.out),
    }
