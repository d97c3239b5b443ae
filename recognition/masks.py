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
import math
import re
import struct
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from warnings import catch_warnings, simplefilter

import numpy as np

from autosweep_cad.errors import BadInputError

__all__ = [
    "Box",
    "Instance",
    "MaskClass",
    "MaskError",
    "MaskSet",
    "exif_focal_px",
    "label_regions",
    "largest_piece",
    "load_photo",
    "read_masks",
    "write_masks",
]

_NAME = re.compile(r"^(cylinder_body|cylinder_profile|cuboid_body|cuboid_profile)_(\d{1,4})\.png$")
#: Components smaller than this share of the image are specks and are dropped.
SPECK_FRACTION = 2e-4
#: Largest photo accepted (pixels); beyond it decoding is refused (decompression bombs).
MAX_PIXELS = 40_000_000
#: Most instance masks read for one photo (a body and a profile for each of up to 200 parts).
MAX_INSTANCES = 400
#: A box prompt (``--box``) is at least this many pixels a side: below it no part's
#: mask is large enough to fit a profile to.
MIN_BOX_SIDE = 8
#: An instance belongs to a box when at least this share of its pixels lies inside it: a
#: part of the object that pokes out of a tight box stays, a neighbour that reaches into it goes.
BOX_KEEP_SHARE = 0.5
_BOX_TEXT = re.compile(r"\s*([-+]?[0-9]+)\s*,\s*([-+]?[0-9]+)\s*,\s*([-+]?[0-9]+)\s*,\s*([-+]?[0-9]+)\s*", re.ASCII)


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
class Box:
    """A box prompt in photo pixels (x right, y down, of the photo as displayed, its EXIF
    orientation applied): columns ``x0 .. x1 - 1`` and rows ``y0 .. y1 - 1``. ``x1`` and
    ``y1`` are exclusive, as in a Pillow crop box or a numpy slice."""

    x0: int
    y0: int
    x1: int
    y1: int

    @classmethod
    def parse(cls, text: str, *, where: str) -> Box:
        """``"X0,Y0,X1,Y1"`` -> Box; BadInputError naming ``where`` and the text when it is
        not four integers, is inverted, or is under :data:`MIN_BOX_SIDE` px a side."""
        at = f"{where} {text}"
        m = _BOX_TEXT.fullmatch(text)
        if m is None:
            raise BadInputError(at, "not four integers X0,Y0,X1,Y1")
        box = cls(*(int(g) for g in m.groups()))
        if box.x1 <= box.x0 or box.y1 <= box.y0:
            raise BadInputError(at, "inverted: X1 must be greater than X0 and Y1 greater than Y0")
        if min(box.width, box.height) < MIN_BOX_SIDE:
            raise BadInputError(at, f"{box.width}x{box.height} px is under {MIN_BOX_SIDE} px a side")
        return box

    @property
    def width(self) -> int:
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        return self.y1 - self.y0

    def __str__(self) -> str:
        return f"{self.x0},{self.y0},{self.x1},{self.y1}"

    def check_inside(self, width: int, height: int) -> Box:
        """This box, or a BadInputError naming it when it reaches outside a width x height photo."""
        if self.x0 < 0 or self.y0 < 0 or self.x1 > width or self.y1 > height:
            raise BadInputError(
                f"box {self}",
                f"reaches outside the {width}x{height} photo (0 <= X0 < X1 <= {width}, 0 <= Y0 < Y1 <= {height})",
            )
        return self


@dataclass(frozen=True)
class MaskSet:
    """All instances of one photo (all (H, W)) and the warnings met while reading them."""

    width: int
    height: int
    instances: tuple[Instance, ...]
    warnings: tuple[str, ...] = field(default=())

    def of(self, cls: MaskClass) -> list[Instance]:
        return [i for i in self.instances if i.cls is cls]

    def union(self, instances: list[Instance] | None = None) -> np.ndarray:
        """(H, W) bool: the pixels of ``instances`` (default: of every instance)."""
        out = np.zeros((self.height, self.width), dtype=bool)
        for inst in self.instances if instances is None else instances:
            out |= inst.mask
        return out

    @property
    def bodies(self) -> list[Instance]:
        return [i for i in self.instances if i.cls.is_body]

    @property
    def profiles(self) -> list[Instance]:
        return [i for i in self.instances if not i.cls.is_body]

    def within(self, box: Box) -> tuple[MaskSet, dict[str, str]]:
        """The instances of the object in ``box``, and their old name -> new name.

        An instance is kept when :data:`BOX_KEEP_SHARE` of its pixels lie inside the box;
        it is clipped to the box (its largest piece, one region per instance) and the kept
        ones are numbered again from 0 per class. A profile is kept only with a kept body
        under it (a body's mask includes its visible profile). No body kept: no instance."""
        inside = np.zeros((self.height, self.width), dtype=bool)
        inside[box.y0 : box.y1, box.x0 : box.x1] = True
        kept: list[Instance] = []
        for inst in self.instances:
            clipped = inst.mask & inside
            if clipped.sum() >= BOX_KEEP_SHARE * inst.area:
                kept.append(Instance(inst.cls, inst.number, largest_piece(clipped), inst.source))
        bodies = self.union([i for i in kept if i.cls.is_body])
        kept = [i for i in kept if i.cls.is_body or (i.mask & bodies).any()]
        names: dict[str, str] = {}
        counters: dict[MaskClass, int] = {}
        renumbered = []
        for inst in kept:
            k = counters.get(inst.cls, 0)
            counters[inst.cls] = k + 1
            renumbered.append(Instance(inst.cls, k, inst.mask, inst.source))
            names[inst.name] = renumbered[-1].name
        return MaskSet(self.width, self.height, tuple(renumbered), self.warnings), names


def label_regions(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The regions of a mask, labelled 1..n, and n. A region is 8-connected (pixels that
    touch at a side or a corner), for every writer and reader of masks alike: the
    segmenter keeps an instance's largest such piece, and a folder it wrote must read."""
    from scipy.ndimage import label

    lab, n = label(mask, structure=np.ones((3, 3), dtype=bool))
    return lab, int(n)


def largest_piece(mask: np.ndarray) -> np.ndarray:
    """The largest region of a mask (a mask clipped by a box, or by the pixels other
    bodies hold, may fall apart)."""
    lab, n = label_regions(mask)
    if n <= 1:
        return mask
    return lab == 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))


#: The formats read, by Pillow's names (JPEG includes the multi-picture MPO files of some cameras).
#: Anything else is refused unread: EPS, for one, would run Ghostscript.
IMAGE_FORMATS = ("JPEG", "PNG", "WEBP", "TIFF", "BMP")
#: What Pillow's decoders raise on a damaged file (besides OSError), turned into BadInputError.
_DECODE_ERRORS = (
    OSError,
    ValueError,
    SyntaxError,
    EOFError,
    IndexError,
    TypeError,
    KeyError,
    ZeroDivisionError,
    struct.error,
    MemoryError,
)


def _decode(path: Path, error: type[BadInputError], *, orient: bool):
    """Open and decode one image file as a loaded Pillow image.

    The format is checked and the size read from the header first, so a decompression
    bomb or an unsupported format is refused before any pixel is decoded. ``orient``
    applies the EXIF orientation. Every failure is an ``error`` naming the file.
    """
    from PIL import Image, ImageOps, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise error(str(path), "no such file")
    with catch_warnings():
        # Pillow warns above its own (higher) limit; the check below says it in one line.
        simplefilter("ignore", Image.DecompressionBombWarning)
        simplefilter("ignore", UserWarning)  # e.g. "Corrupt EXIF data": the pixels still decode
        try:
            im = Image.open(path, formats=IMAGE_FORMATS)
        except Image.DecompressionBombError as err:
            raise error(
                str(path), f"refused: over the {MAX_PIXELS // 1_000_000} MP limit (decompression bomb guard)"
            ) from err
        except UnidentifiedImageError as err:
            raise error(str(path), "not a readable image (JPEG, PNG, WebP, TIFF or BMP)") from err
        except _DECODE_ERRORS as err:
            raise error(str(path), f"cannot read ({type(err).__name__}: {err})") from err
        with im:
            if im.width * im.height > MAX_PIXELS:
                raise error(str(path), f"{im.width}x{im.height} is over the {MAX_PIXELS // 1_000_000} MP limit")
            try:
                im.load()
                return ImageOps.exif_transpose(im) if orient else im.copy()
            except Image.DecompressionBombError as err:
                raise error(
                    str(path), f"refused: over the {MAX_PIXELS // 1_000_000} MP limit (decompression bomb guard)"
                ) from err
            except _DECODE_ERRORS as err:
                raise error(str(path), f"damaged or truncated image ({type(err).__name__})") from err


def _to_8bit(im):
    """16-bit and float gray images to 8-bit "L" (full range scaled, not stretched)."""
    from PIL import Image

    if im.mode.startswith("I;16") or im.mode == "I":
        arr = np.asarray(im, dtype=np.float64) / 257.0
    elif im.mode == "F":
        arr = np.nan_to_num(np.asarray(im, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        arr = arr * 255.0 if arr.max(initial=0.0) <= 1.0 else arr
    else:
        return im
    return Image.fromarray(np.uint8(np.clip(np.rint(arr), 0, 255)))


def load_photo(path: Path) -> np.ndarray:
    """Read a photo as (H, W, 3) uint8 sRGB.

    JPEG, PNG, WebP, TIFF and BMP are read; any other format is refused. The EXIF
    orientation is applied; 16-bit and float images are scaled to 8 bits over their
    full range; palette, gray, CMYK and other modes are converted; transparent pixels
    are composited over white. Images over :data:`MAX_PIXELS` are refused from their
    header, before decoding (decompression bombs).
    """
    from PIL import Image

    path = Path(path)
    im = _to_8bit(_decode(path, BadInputError, orient=True))
    if (im.mode == "P" and "transparency" in im.info) or im.mode in ("RGBA", "LA", "PA", "RGBa", "La"):
        rgba = im.convert("RGBA")
        white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
        im = Image.alpha_composite(white, rgba)
    rgb = np.asarray(im.convert("RGB"))
    if min(rgb.shape[:2]) < 16:
        raise BadInputError(str(path), f"{rgb.shape[1]}x{rgb.shape[0]} is too small (at least 16 px a side)")
    return rgb


#: The diagonal of a 35 mm film frame (36 x 24 mm), on which EXIF's 35 mm-equivalent
#: focal length is defined.
FILM_DIAGONAL_MM = math.hypot(36.0, 24.0)


def exif_focal_px(path: Path) -> float | None:
    """The photo's focal length in pixels from its EXIF ``FocalLengthIn35mmFilm``, or None.

    The 35 mm equivalent is defined on the frame's diagonal, so it survives resizing and
    cropping to another aspect only approximately, and rotation exactly. Phones and most
    cameras write it; screenshots, renders and edited files usually do not.
    """
    from PIL import Image

    try:
        with Image.open(path) as im:
            f35 = im.getexif().get_ifd(0x8769).get(41989)
            w, h = im.size
    except (OSError, ValueError, SyntaxError):
        return None
    if f35 is None:  # tag absent
        return None
    try:
        f35 = float(f35)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(f35) and 4.0 <= f35 <= 2000.0):  # absent (0) or absurd
        return None
    return f35 * math.hypot(w, h) / FILM_DIAGONAL_MM


def read_png_mask(path: Path) -> np.ndarray:
    im = _decode(path, MaskError, orient=False)
    if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
        rgba = np.asarray(im.convert("LA"))
        return (rgba[..., 0] >= 128) & (rgba[..., 1] >= 128)
    if im.mode.startswith("I;16") or im.mode == "I":
        arr = np.asarray(im, dtype=np.float64)
        return arr >= 128 * (257 if arr.max() > 255 else 1)
    return np.asarray(_to_8bit(im).convert("L")) >= 128


def _clean(mask: np.ndarray, source: str, warnings: list[str]) -> np.ndarray:
    """Drop specks; the largest region must hold the mask (one object per instance)."""
    lab, n = label_regions(mask)
    if n <= 1:
        return mask
    sizes = np.bincount(lab.ravel())[1:]
    speck = SPECK_FRACTION * mask.size
    big = np.flatnonzero(sizes >= speck) + 1
    if len(big) > 1:
        raise MaskError(
            source, f"has {len(big)} separate regions; one instance must be one region (split it into several files)"
        )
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
    try:
        files = sorted(p for p in source.iterdir() if not p.name.startswith("."))
    except OSError as err:
        raise MaskError(str(source), f"cannot list the folder ({err.strerror})") from err
    if len(files) > MAX_INSTANCES:
        raise MaskError(str(source), f"holds {len(files)} files; at most {MAX_INSTANCES} masks are read for one photo")
    for p in files:
        m = _NAME.match(p.name)
        if not m:
            raise MaskError(
                str(p),
                "name is not <class>_<k>.png with class cylinder_body, cylinder_profile, cuboid_body or cuboid_profile",
            )
        mask = read_png_mask(p)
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


def _coco_size(value: object, where: str) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or value != int(value)
        or not 16 <= value <= MAX_PIXELS // 16
    ):
        raise MaskError(where, f"must be a whole number of pixels, 16..{MAX_PIXELS // 16} (got {value!r:.40})")
    return int(value)


def _coco_polygon_mask(seg: list, shape: tuple[int, int], where: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    h, w = shape
    canvas = Image.new("L", (w, h), 0)
    draw = ImageDraw.Draw(canvas)
    for poly in seg:
        if not isinstance(poly, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in poly):
            raise MaskError(where, "a polygon must be a list of numbers x0, y0, x1, y1, ...")
        xy = np.asarray(poly, dtype=np.float64)
        if not np.isfinite(xy).all() or np.abs(xy).max(initial=0.0) > 1e6:
            raise MaskError(where, "polygon coordinates must be finite and within the image's reach")
        if len(poly) >= 6:
            draw.polygon([(float(poly[i]), float(poly[i + 1])) for i in range(0, len(poly) - 1, 2)], fill=255)
    return np.asarray(canvas) >= 128


def _coco_rle_mask(counts: list, shape: tuple[int, int], where: str) -> np.ndarray:
    h, w = shape
    if not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0 for r in counts):
        raise MaskError(where, "RLE counts must be whole numbers >= 0")
    if sum(counts) != h * w:
        raise MaskError(where, f"RLE counts add up to {sum(counts)} pixels, not the image's {w}x{h} = {h * w}")
    flat = np.zeros(h * w, dtype=bool)
    pos, val = 0, False
    for run in counts:
        flat[pos : pos + run] = val
        pos += run
        val = not val
    return flat.reshape(w, h).T  # COCO RLE is column-major


def _coco_document(path: Path) -> tuple[dict, dict[object, object]]:
    """The decoded COCO file and its category id -> name map (MaskError naming the file)."""
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, ValueError, RecursionError) as err:
        raise MaskError(str(path), "not a COCO instance-segmentation JSON (cannot be read as JSON)") from err
    shape_text = "needs categories and annotations lists"
    if (
        not isinstance(doc, dict)
        or not isinstance(doc.get("categories"), list)
        or not isinstance(doc.get("annotations"), list)
    ):
        raise MaskError(str(path), f"not a COCO instance-segmentation JSON ({shape_text})")
    cats: dict[object, object] = {}
    for c in doc["categories"]:
        if not isinstance(c, dict) or not isinstance(c.get("id"), (int, str)) or "name" not in c:
            raise MaskError(f"{path}: categories", "each category needs an id and a name")
        cats[c["id"]] = c["name"]
    if len(doc["annotations"]) > MAX_INSTANCES:
        raise MaskError(
            str(path),
            f"has {len(doc['annotations'])} annotations; at most {MAX_INSTANCES} masks are read for one photo",
        )
    return doc, cats


def _coco_shape(path: Path, doc: dict, shape: tuple[int, int] | None) -> tuple[int, int]:
    """The masks' (height, width): the photo's, checked against the file's images entry."""
    images = doc.get("images") or []
    if not isinstance(images, list) or (images and not isinstance(images[0], dict)):
        raise MaskError(f"{path}: images", "must be a list of objects with width and height")
    size = None
    if images:
        size = (
            _coco_size(images[0].get("height"), f"{path}: images[0].height"),
            _coco_size(images[0].get("width"), f"{path}: images[0].width"),
        )
    if shape is None:
        if size is None:
            raise MaskError(str(path), "has no images entry to take the size from")
        shape = size
    elif size is not None and size != tuple(shape):
        raise MaskError(str(path), f"is for a {size[1]}x{size[0]} image but the photo is {shape[1]}x{shape[0]}")
    h, w = shape
    if h * w > MAX_PIXELS:
        raise MaskError(str(path), f"{w}x{h} is over the {MAX_PIXELS // 1_000_000} MP limit")
    return h, w


def _coco_annotation(
    ann: object, cats: dict[object, object], shape: tuple[int, int], where: str
) -> tuple[MaskClass, np.ndarray]:
    """One annotation's class and full-size mask."""
    if not isinstance(ann, dict):
        raise MaskError(where, "must be an object")
    cat = ann.get("category_id")
    name = cats.get(cat) if isinstance(cat, (int, str)) else None
    try:
        cls = MaskClass(name)
    except ValueError as err:
        raise MaskError(where, f"category {name!r:.40} is not one of {', '.join(c.value for c in MaskClass)}") from err
    seg = ann.get("segmentation")
    if isinstance(seg, list):
        return cls, _coco_polygon_mask(seg, shape, where)
    if isinstance(seg, dict) and isinstance(seg.get("counts"), list):
        return cls, _coco_rle_mask(seg["counts"], shape, where)
    raise MaskError(where, "segmentation must be polygons or uncompressed RLE")


def _read_coco(path: Path, shape: tuple[int, int] | None) -> MaskSet:
    doc, cats = _coco_document(path)
    h, w = _coco_shape(path, doc, shape)
    warnings: list[str] = []
    instances = []
    counters: dict[MaskClass, int] = {}
    for n, ann in enumerate(doc["annotations"]):
        where = f"{path}: annotation {n}"
        cls, mask = _coco_annotation(ann, cats, (h, w), where)
        if not mask.any():
            warnings.append(f"{where} is empty, skipped")
            continue
        k = counters.get(cls, 0)
        counters[cls] = k + 1
        instances.append(Instance(cls, k, _clean(mask, where, warnings), f"{path}#{n}"))
    return _finish(instances, warnings, path)


def write_masks(masks: MaskSet, out: Path) -> None:
    """Write masks in the directory convention (into an existing, staged folder)."""
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    for inst in masks.instances:
        # Two-level images compress well at any level; the fastest is 5x quicker than the default.
        Image.fromarray(np.where(inst.mask, 255, 0).astype(np.uint8)).save(out / f"{inst.name}.png", compress_level=1)
