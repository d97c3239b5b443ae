"""Part masks in, validated: the mask-directory convention and COCO instance JSON.

A mask directory holds one PNG per instance named ``<class>_<k>.png`` with ``class`` one of
:class:`MaskClass` and ``k`` a per-class number that says nothing about which profile
belongs to which body. A pixel is inside when its gray value is >= 128 (and its alpha,
if any, is >= 128). A COCO JSON (what CVAT and labelme export) with those four category
names is accepted too.

Everything wrong with the input is a :class:`MaskError` naming the file; things that can
be skipped (a tiny speck, an empty profile) become warnings returned with the masks.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from autosweep_cad.errors import BadInputError

__all__ = ["MaskClass", "Instance", "MaskSet", "MaskError", "read_masks", "write_masks", "load_photo"]

_NAME = re.compile(r"^(cylinder_body|cylinder_profile|cuboid_body|cuboid_profile)_(\d{1,4})\.png$")
#: Components smaller than this share of the image are specks and are dropped.
SPECK_FRACTION = 2e-4
#: Largest photo accepted (pixels); beyond it decoding is refused (decompression bombs).
MAX_PIXELS = 40_000_000


class MaskError(BadInputError):
    """A mask file or set that cannot be used."""


class MaskClass(str, Enum):
    CYLINDER_BODY = "cylinder_body"
    CYLINDER_PROFILE = "cylinder_profile"
    CUBOID_BODY = "cuboid_body"
    CUBOID_PROFILE = "cuboid_profile"

    @property
    def is_body(self) -> bool:
        return self.value.endswith("_body")

    @property
    def is_cylinder(self) -> bool:
        return self.value.startswith("cylinder")


@dataclass(frozen=True)
class Instance:
    """One instance mask: ``mask`` (H, W) bool."""

    cls: MaskClass
    number: int
    mask: np.ndarray
    source: str

    @property
    def name(self) -> str:
        return f"{self.cls.value}_{self.number}"

    @property
    def area(self) -> int:
        return int(self.mask.sum())


@dataclass(frozen=True)
class MaskSet:
    """All instances of one photo (all (H, W)) and the warnings met while reading them."""

    width: int
    height: int
    instances: tuple[Instance, ...]
    warnings: tuple[str, ...] = field(default=())

    def of(self, cls: MaskClass) -> list[Instance]:
        return [i for i in self.instances if i.cls is cls]

    @property
    def bodies(self) -> list[Instance]:
        return [i for i in self.instances if i.cls.is_body]

    @property
    def profiles(self) -> list[Instance]:
        return [i for i in self.instances if not i.cls.is_body]


def load_photo(path: Path) -> np.ndarray:
    """Read a photo as (H, W, 3) uint8 sRGB: EXIF orientation applied, any mode converted,
    decompression bombs refused before decoding."""
    from PIL import Image, ImageOps, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise BadInputError(str(path), "no such file")
    try:
        with Image.open(path) as im:
            if im.width * im.height > MAX_PIXELS:
                raise BadInputError(str(path), f"{im.width}x{im.height} is over the {MAX_PIXELS // 1_000_000} MP limit")
            im = ImageOps.exif_transpose(im)
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(im, dtype=np.float64)
                arr = np.uint8(np.clip(arr / max(arr.max(), 1) * 255, 0, 255))
                im = Image.fromarray(arr)
            rgb = np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError) as err:
        raise BadInputError(str(path), "not a readable image") from err
    except Image.DecompressionBombError as err:
        raise BadInputError(str(path), "refused: the image is too large (decompression bomb guard)") from err
    if min(rgb.shape[:2]) < 16:
        raise BadInputError(str(path), f"{rgb.shape[1]}x{rgb.shape[0]} is too small (at least 16 px a side)")
    return rgb


def _read_png_mask(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            if im.width * im.height > MAX_PIXELS:
                raise MaskError(str(path), "image too large")
            if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
                rgba = np.asarray(im.convert("LA"))
                return (rgba[..., 0] >= 128) & (rgba[..., 1] >= 128)
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                arr = np.asarray(im, dtype=np.float64)
                return arr >= 128 * (257 if arr.max() > 255 else 1)
            return np.asarray(im.convert("L")) >= 128
    except (UnidentifiedImageError, OSError) as err:
        raise MaskError(str(path), "not a readable PNG") from err


def _clean(mask: np.ndarray, source: str, warnings: list[str]) -> np.ndarray:
    """Drop specks; the largest component must hold the mask (one object per instance)."""
    from scipy.ndimage import label

    lab, n = label(mask)
    if n <= 1:
        return mask
    sizes = np.bincount(lab.ravel())[1:]
    speck = SPECK_FRACTION * mask.size
    big = np.flatnonzero(sizes >= speck) + 1
    if len(big) > 1:
        raise MaskError(source, f"has {len(big)} separate regions; one instance must be one region (split it into several files)")
    if len(big) == 0:
        big = np.array([int(np.argmax(sizes)) + 1])
    warnings.append(f"{source}: dropped {n - 1} speck(s) of under {int(speck)} px")
    return lab == big[0]


def read_masks(source: Path, *, shape: tuple[int, int] | None = None) -> MaskSet:
    """Read a mask directory or a COCO JSON; ``shape`` = (H, W) of the photo to match."""
    source = Path(source)
    if source.is_file() and source.suffix.lower() == ".json":
        return _read_coco(source, shape)
    if not source.is_dir():
        raise MaskError(str(source), "no such folder of masks (or COCO .json file)")
    warnings: list[str] = []
    instances = []
    files = sorted(p for p in source.iterdir() if not p.name.startswith("."))
    for p in files:
        m = _NAME.match(p.name)
        if not m:
            raise MaskError(str(p), "name is not <class>_<k>.png with class cylinder_body, cylinder_profile, cuboid_body or cuboid_profile")
        mask = _read_png_mask(p)
        if shape is not None and mask.shape != tuple(shape):
            raise MaskError(str(p), f"is {mask.shape[1]}x{mask.shape[0]} but the photo is {shape[1]}x{shape[0]}")
        cls = MaskClass(m.group(1))
        if not mask.any():
            if cls.is_body:
                raise MaskError(str(p), "is empty")
            warnings.append(f"{p}: empty profile, skipped")
            continue
        instances.append(Instance(cls, int(m.group(2)), _clean(mask, str(p), warnings), str(p)))
    return _finish(instances, warnings, source)


def _finish(instances: list[Instance], warnings: list[str], source: Path) -> MaskSet:
    if not instances:
        raise MaskError(str(source), "holds no masks")
    if not any(i.cls.is_body for i in instances):
        raise MaskError(str(source), "has profile masks but no body mask")
    shapes = {i.mask.shape for i in instances}
    if len(shapes) > 1:
        raise MaskError(str(source), "masks differ in size")
    h, w = instances[0].mask.shape
    return MaskSet(w, h, tuple(instances), tuple(warnings))


def _read_coco(path: Path, shape: tuple[int, int] | None) -> MaskSet:
    from PIL import Image, ImageDraw

    try:
        doc = json.loads(path.read_text())
        cats = {c["id"]: c["name"] for c in doc["categories"]}
        anns = doc["annotations"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise MaskError(str(path), "not a COCO instance-segmentation JSON (needs categories and annotations)") from err
    images = doc.get("images") or []
    if shape is None:
        if not images:
            raise MaskError(str(path), "has no images entry to take the size from")
        shape = (int(images[0]["height"]), int(images[0]["width"]))
    elif images and (int(images[0]["height"]), int(images[0]["width"])) != tuple(shape):
        raise MaskError(str(path), f"is for a {images[0]['width']}x{images[0]['height']} image but the photo is {shape[1]}x{shape[0]}")
    h, w = shape
    warnings: list[str] = []
    instances = []
    counters: dict[MaskClass, int] = {}
    for n, ann in enumerate(anns):
        name = cats.get(ann.get("category_id"))
        try:
            cls = MaskClass(name)
        except ValueError as err:
            raise MaskError(f"{path}: annotation {n}", f"category '{name}' is not one of {', '.join(c.value for c in MaskClass)}") from err
        seg = ann.get("segmentation")
        canvas = Image.new("L", (w, h), 0)
        if isinstance(seg, list):
            for poly in seg:
                if len(poly) >= 6:
                    ImageDraw.Draw(canvas).polygon([(float(poly[i]), float(poly[i + 1])) for i in range(0, len(poly) - 1, 2)], fill=255)
            mask = np.asarray(canvas) >= 128
        elif isinstance(seg, dict) and isinstance(seg.get("counts"), list):
            flat = np.zeros(h * w, dtype=bool)
            pos, val = 0, False
            for run in seg["counts"]:
                flat[pos : pos + int(run)] = val
                pos += int(run)
                val = not val
            mask = flat.reshape(w, h).T  # COCO RLE is column-major
        else:
            raise MaskError(f"{path}: annotation {n}", "segmentation must be polygons or uncompressed RLE")
        if not mask.any():
            warnings.append(f"{path}: annotation {n} is empty, skipped")
            continue
        k = counters.get(cls, 0)
        counters[cls] = k + 1
        instances.append(Instance(cls, k, _clean(mask, f"{path}: annotation {n}", warnings), f"{path}#{n}"))
    return _finish(instances, warnings, path)


def write_masks(masks: MaskSet, out: Path) -> None:
    """Write masks in the directory convention (into an existing, staged folder)."""
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    for inst in masks.instances:
        Image.fromarray(np.where(inst.mask, 255, 0).astype(np.uint8)).save(out / f"{inst.name}.png")
