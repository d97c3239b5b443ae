"""Training data for the networks, read from `autosweep synth` folders.

A synthetic set is first packed into a cache of flat ``.npy`` arrays (memory-mapped, so
thousands of scenes cost no RAM and no per-step PNG decoding):

- ``image``   (N, S, S, 3) uint8, the photo
- ``body``    (N, S, S) uint8, 0 background or 1 + the index of the body instance
- ``profile`` (N, S, S) uint8, the same for profile instances
- ``classes`` (N, 2, 32) uint8, per layer and instance index: 1 cylinder, 2 cuboid
- ``curved``  (N, 32) int8, per body instance: 1 curved axis, 0 straight, -1 unknown

From the cache, :class:`SegmentationData` draws augmented crops with the targets of
:mod:`recognition.vision.geonet`: semantic maps per layer, centre heat maps and offsets.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from recognition.masks import MaskClass

__all__ = ["CACHE_ARRAYS", "MAX_INSTANCES", "SegmentationData", "build_cache", "instance_targets", "open_cache"]

MAX_INSTANCES = 32
CACHE_ARRAYS = ("image", "body", "profile", "classes", "curved")
_CLS = {
    MaskClass.CYLINDER_BODY: (0, 1),
    MaskClass.CUBOID_BODY: (0, 2),
    MaskClass.CYLINDER_PROFILE: (1, 1),
    MaskClass.CUBOID_PROFILE: (1, 2),
}


def _scene_dirs(set_dir: Path) -> list[Path]:
    index = set_dir / "index.json"
    if index.is_file():
        names = [s["name"] if isinstance(s, dict) else s for s in json.loads(index.read_text()).get("scenes", [])]
        dirs = [set_dir / n for n in names]
        if dirs and all((d / "scene.json").is_file() for d in dirs):
            return dirs
    return sorted(p.parent for p in set_dir.glob("scene_*/scene.json"))


def _read_scene(scene: Path, size: int) -> dict[str, np.ndarray]:
    from PIL import Image

    meta = json.loads((scene / "scene.json").read_text())
    parts = {p["name"]: p for p in json.loads((scene / "parts.json").read_text())["parts"]}
    image = np.asarray(Image.open(scene / "image.jpg").convert("RGB"))
    if image.shape[:2] != (size, size):
        raise ValueError(f"{scene}: image is {image.shape[1]}x{image.shape[0]}, the cache is {size}x{size}")
    maps = np.zeros((2, size, size), np.uint8)
    classes = np.zeros((2, MAX_INSTANCES), np.uint8)
    curved = np.full(MAX_INSTANCES, -1, np.int8)
    count = [0, 0]
    for inst in meta["instances"]:
        if not inst["file"]:
            continue
        layer, cls = _CLS[MaskClass(inst["class"])]
        if count[layer] >= MAX_INSTANCES:
            continue
        mask = np.asarray(Image.open(scene / inst["file"])) >= 128
        k = count[layer]
        count[layer] += 1
        # Later instances never overwrite: bodies do not overlap, nor do profiles.
        maps[layer][mask & (maps[layer] == 0)] = k + 1
        classes[layer, k] = cls
        if layer == 0:
            curved[k] = int(parts[inst["part"]]["trajectory"]["curve"] != "line")
    return {"image": image, "body": maps[0], "profile": maps[1], "classes": classes, "curved": curved}


def build_cache(set_dir: Path, cache: Path, *, progress: bool = True) -> dict[str, np.ndarray]:
    """Pack every scene of ``set_dir`` into ``cache/*.npy``; reuse a cache that is complete."""
    from tqdm import tqdm

    scenes = _scene_dirs(set_dir)
    if not scenes:
        raise FileNotFoundError(f"{set_dir}: no synthetic scenes (run `autosweep synth` first)")
    done = cache / "cache.json"
    if done.is_file() and json.loads(done.read_text()).get("count") == len(scenes):
        return open_cache(cache)
    size = int(json.loads((scenes[0] / "scene.json").read_text())["size"])
    cache.mkdir(parents=True, exist_ok=True)
    shapes = {
        "image": (size, size, 3),
        "body": (size, size),
        "profile": (size, size),
        "classes": (2, MAX_INSTANCES),
        "curved": (MAX_INSTANCES,),
    }
    dtypes = {"image": np.uint8, "body": np.uint8, "profile": np.uint8, "classes": np.uint8, "curved": np.int8}
    arrays = {
        k: np.lib.format.open_memmap(cache / f"{k}.npy", "w+", dtypes[k], (len(scenes), *shapes[k]))
        for k in CACHE_ARRAYS
    }
    for i, scene in enumerate(tqdm(scenes, desc="cache", unit="scene", disable=not progress)):
        for k, v in _read_scene(scene, size).items():
            arrays[k][i] = v
    for a in arrays.values():
        a.flush()
    # Written last: a cache without it is rebuilt.
    done.write_text(json.dumps({"count": len(scenes), "size": size, "source": str(set_dir)}))
    return open_cache(cache)


def open_cache(cache: Path) -> dict[str, np.ndarray]:
    return {k: np.load(cache / f"{k}.npy", mmap_mode="r") for k in CACHE_ARRAYS}


class Stacked:
    """Same-shaped arrays read as one along their first axis, without copying (memory
    maps stay maps): several synthetic sets trained on as one."""

    def __init__(self, arrays: list[np.ndarray]):
        self.arrays = arrays
        self.ends = np.cumsum([len(a) for a in arrays])

    def __len__(self) -> int:
        return int(self.ends[-1])

    def __getitem__(self, i: int) -> np.ndarray:
        if not 0 <= i < len(self):
            raise IndexError(i)
        k = int(np.searchsorted(self.ends, i, side="right"))
        return self.arrays[k][i - (int(self.ends[k - 1]) if k else 0)]


def stack_caches(caches: list[dict[str, np.ndarray]]) -> dict:
    """One cache over several (one is returned as it is)."""
    if len(caches) == 1:
        return caches[0]
    shapes = {tuple(c["image"].shape[1:]) for c in caches}
    if len(shapes) > 1:
        raise ValueError(f"training sets of different image sizes cannot be stacked: {sorted(shapes)}")
    return {k: Stacked([c[k] for c in caches]) for k in CACHE_ARRAYS}


def instance_targets(inst: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre heat map (H, W) float32 and offsets (2, H, W) float32 (pixels, to the
    instance's centre of mass) for one instance map (H, W) (0 none, k > 0 instance)."""
    h, w = inst.shape
    heat = np.zeros((h, w), np.float32)
    offset = np.zeros((2, h, w), np.float32)
    ids = np.unique(inst)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    r = int(3 * sigma + 1)
    for k in ids[ids > 0]:
        sel = inst == k
        cy, cx = ys[sel].mean(), xs[sel].mean()
        offset[0][sel] = cx - xs[sel]
        offset[1][sel] = cy - ys[sel]
        y0, y1 = max(0, int(cy) - r), min(h, int(cy) + r + 2)
        x0, x1 = max(0, int(cx) - r), min(w, int(cx) + r + 2)
        g = np.exp(-((xs[y0:y1, x0:x1] - cx) ** 2 + (ys[y0:y1, x0:x1] - cy) ** 2) / (2 * sigma**2))
        heat[y0:y1, x0:x1] = np.maximum(heat[y0:y1, x0:x1], g)
        # The focal loss's positive: exactly 1 at the pixel nearest the centre (the
        # Gaussian alone peaks below 1 when the centre falls between pixels).
        iy, ix = int(round(cy)), int(round(cx))
        if 0 <= iy < h and 0 <= ix < w:
            heat[iy, ix] = 1.0
    return heat, offset


def _semantic(inst: np.ndarray, classes: np.ndarray) -> np.ndarray:
    lut = np.zeros(256, np.uint8)
    lut[1 : 1 + len(classes)] = classes
    return lut[inst]


def _jitter(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Photometric augmentation on top of the renderer's own randomization."""
    import cv2

    x: np.ndarray = image.astype(np.float32) / 255.0
    x = x * rng.uniform(0.7, 1.3) + rng.uniform(-0.1, 0.1)
    gray = x.mean(2, keepdims=True)
    x = gray + (x - gray) * rng.uniform(0.5, 1.4)
    x = x * rng.uniform(0.9, 1.1, 3)
    if rng.random() < 0.1:
        x = np.repeat(x.mean(2, keepdims=True), 3, 2)
    if rng.random() < 0.2:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.2))
    return np.clip(x, 0, 1)


class SegmentationData:
    """Augmented training crops for GeoNet from a cache (a torch ``Dataset``)."""

    def __init__(self, cache: dict[str, np.ndarray], *, crop: int, sigma: float, seed: int, augment: bool = True):
        self.cache, self.crop, self.sigma, self.seed, self.augment = cache, crop, sigma, seed, augment
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.cache["image"])

    def sample(self, i: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        import cv2

        c = self.cache
        image, body, prof = np.asarray(c["image"][i]), np.asarray(c["body"][i]), np.asarray(c["profile"][i])
        size = image.shape[0]
        if self.augment:
            # Objects as the renderer framed them and up to twice larger (real photos are
            # framed tighter); mostly windows around the object, so that most pixels of a
            # batch teach parts rather than background. One affine warp per array cuts
            # and scales at once (resizing whole images first cost more than the step).
            scale = rng.uniform(0.75, 2.0)
            win = self.crop / scale
            ys, xs = np.nonzero(body)
            if len(xs) and rng.random() < 0.8:
                cy = (ys.min() + ys.max()) / 2 + rng.normal(0, 0.15) * win
                cx = (xs.min() + xs.max()) / 2 + rng.normal(0, 0.15) * win
            else:
                cy, cx = rng.uniform(win / 2, max(win / 2, size - win / 2), 2)
            flip = rng.random() < 0.5
            sx = -scale if flip else scale
            m = np.array([[sx, 0, self.crop / 2 - sx * cx], [0, scale, self.crop / 2 - scale * cy]], np.float32)
            shape = (self.crop, self.crop)
            image = cv2.warpAffine(image, m, shape, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            body = cv2.warpAffine(
                body, m, shape, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
            prof = cv2.warpAffine(
                prof, m, shape, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
            x = _jitter(image, rng)
        else:
            x = image.astype(np.float32) / 255.0
        out = {"image": np.ascontiguousarray(x.transpose(2, 0, 1), dtype=np.float32)}
        for name, inst, layer in (("body", body, 0), ("profile", prof, 1)):
            inst = np.ascontiguousarray(inst)
            out[name] = _semantic(inst, c["classes"][i][layer]).astype(np.int64)
            out[f"{name}_heat"], out[f"{name}_offset"] = instance_targets(inst, self.sigma)
            out[f"{name}_inst"] = inst.astype(np.int64)
        return out

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        # One stream per (seed, epoch, item): reproducible whatever the loader's workers.
        rng = np.random.default_rng((self.seed, self.epoch, i))
        return self.sample(i, rng)
