"""Procedural textures and backgrounds for domain randomization.

Textures are functions of per-pixel surface attributes, evaluated only on the pixels a
surface covers: for parts, the arc-length fraction ``s`` along the axis and the angle
``a`` around it (from :class:`autosweep_cad.graph.tube.TriMesh` ``coords``); for the table,
the wall and distractors, the world position. Everything is vectorized numpy and
seeded, so a scene is a pure function of its seed.

There is no photo library on this machine, so backgrounds are procedural: gradients,
multi-octave value noise and clutter (rectangles, ellipses, lines, blobs), blurred and
graded to look like out-of-focus rooms rather than like noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFilter

from recognition.synth.shading import srgb_to_linear

__all__ = ["PartTexture", "background", "draw_part_texture", "label_image", "random_color", "value_noise"]

Rng = np.random.Generator


#: Noise tiles: TILE_PX pixels cover TILE_UNITS lattice units, periodic. Seeds share a
#: pool of TILE_POOL tiles per octave count, each seed looking at its tile through its
#: own offset, so making a tile (a cubic zoom) is paid once per process, not per texture.
TILE_PX, TILE_UNITS, TILE_POOL = 128, 8, 16


@lru_cache(maxsize=32)
def _noise_tile(seed: int, octaves: int) -> np.ndarray:
    """A periodic (TILE_PX, TILE_PX) tile of multi-octave value noise in [0, 1]."""
    from scipy.ndimage import zoom

    rs = np.random.default_rng(seed)
    tile = np.zeros((TILE_PX, TILE_PX))
    amp, norm = 1.0, 0.0
    for o in range(octaves):
        cells = TILE_UNITS * 2**o
        grid = rs.random((cells, cells))
        tile += amp * zoom(grid, TILE_PX / cells, order=3, mode="grid-wrap")
        norm += amp
        amp *= 0.5
    tile /= norm
    return (tile - tile.min()) / max(float(np.ptp(tile)), 1e-9)


def _lookup(tile: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping lookup of ``tile`` at lattice coordinates ``uv`` : (p, 2)."""
    q = uv * (TILE_PX / TILE_UNITS)
    i0 = np.floor(q).astype(np.int64)
    f = q - i0
    i0 %= TILE_PX
    i1 = (i0 + 1) % TILE_PX
    return (
        tile[i0[:, 1], i0[:, 0]] * (1 - f[:, 0]) * (1 - f[:, 1])
        + tile[i0[:, 1], i1[:, 0]] * f[:, 0] * (1 - f[:, 1])
        + tile[i1[:, 1], i0[:, 0]] * (1 - f[:, 0]) * f[:, 1]
        + tile[i1[:, 1], i1[:, 0]] * f[:, 0] * f[:, 1]
    )


def value_noise(points: np.ndarray, seed: int, octaves: int = 3) -> np.ndarray:
    """Smooth noise in [0, 1] at ``points`` : (p, 2) or (p, 3); unit lattice spacing.

    Looked up in a cached periodic tile (fast: four gathers a point); 3D points blend
    two planar lookups, which is plenty for texture variation.
    """
    seed = int(seed) % (1 << 31)
    tile = _noise_tile(seed % TILE_POOL, int(octaves))
    offset = np.array([(seed >> 4) % 997, (seed >> 14) % 991]) * (TILE_UNITS / 997.0)
    if points.shape[1] == 2:
        return _lookup(tile, points + offset)
    a = _lookup(tile, points[:, :2] + offset)
    b = _lookup(tile, points[:, 1:] + offset[::-1] + 3.7)
    return 0.5 * (a + b)


def random_color(rng: Rng, *, saturation=(0.0, 0.9), value=(0.15, 0.95)) -> np.ndarray:
    """A random colour as linear RGB (3,), drawn in HSV."""
    import colorsys

    h = rng.random()
    s = rng.uniform(*saturation)
    v = rng.uniform(*value)
    return srgb_to_linear(np.array(colorsys.hsv_to_rgb(h, s, v)))


def label_image(rng: Rng, width: int = 256, height: int = 96) -> np.ndarray:
    """A printed label: coloured field, a band, and lines of random 'text' (linear RGB)."""
    bg = tuple(int(c) for c in rng.integers(0, 256, 3))
    img = Image.new("RGB", (width, height), bg)
    draw = ImageDraw.Draw(img)
    ink = tuple(int(255 - c) if rng.random() < 0.7 else int(c) for c in rng.integers(0, 256, 3))
    if rng.random() < 0.6:
        y0 = int(rng.integers(0, height // 2))
        draw.rectangle(
            [0, y0, width, y0 + int(rng.integers(6, height // 3))], fill=tuple(int(c) for c in rng.integers(0, 256, 3))
        )
    letters = "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 "
    for line in range(int(rng.integers(1, 5))):
        text = "".join(rng.choice(list(letters), size=int(rng.integers(4, 24))))
        draw.text((int(rng.integers(0, width // 3)), 6 + line * 20 + int(rng.integers(0, 6))), text, fill=ink)
    if rng.random() < 0.5:
        cx, cy, r = int(rng.integers(0, width)), int(rng.integers(0, height)), int(rng.integers(8, 30))
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], outline=ink, width=3)
    return srgb_to_linear(np.asarray(img, dtype=float) / 255)


@dataclass(frozen=True)
class PartTexture:
    """How a part's albedo varies over (s, a): one of a few printed/painted looks."""

    kind: str  # uniform | noise | bands | stripes | checker | label
    base: np.ndarray
    second: np.ndarray
    freq: float
    seed: int
    band: tuple[float, float] = (0.3, 0.7)
    label: np.ndarray | None = None

    def albedo(self, s: np.ndarray, a: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Linear RGB (p, 3) at arc fraction ``s`` (p,), angle ``a`` (p,), world ``pos`` (p, 3)."""
        base, second = self.base[None], self.second[None]
        if self.kind == "uniform":
            t = np.zeros_like(s)
        elif self.kind == "noise":
            t = value_noise(pos * self.freq / 100.0, self.seed)
        elif self.kind == "bands":
            t = (np.sin(2 * math.pi * self.freq * s) > 0).astype(float)
        elif self.kind == "stripes":
            t = (np.sin(self.freq * a) > 0).astype(float)
        elif self.kind == "checker":
            t = ((np.floor(self.freq * s * 4) + np.floor(self.freq * a / math.pi)) % 2).astype(float)
        elif self.kind == "label":
            lo, hi = self.band
            inside = (s >= lo) & (s <= hi)
            out = np.repeat(base, len(s), axis=0)
            lab = self.label
            assert lab is not None
            v = np.clip((s[inside] - lo) / (hi - lo), 0, 1)
            u = (a[inside] % (2 * math.pi)) / (2 * math.pi)
            iy = np.clip(((1 - v) * (lab.shape[0] - 1)).astype(int), 0, lab.shape[0] - 1)
            ix = np.clip((u * (lab.shape[1] - 1)).astype(int), 0, lab.shape[1] - 1)
            out[inside] = lab[iy, ix]
            return out
        elif self.kind == "image":  # a photo, tiled ``freq`` times around and along
            lab = self.label
            assert lab is not None
            h, w = lab.shape[:2]
            x = ((a / (2 * math.pi) * self.freq) % 1.0) * (w - 1)
            y = (1 - (s * self.freq) % 1.0) * (h - 1)
            x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
            fx, fy = (x - x0)[:, None], (y - y0)[:, None]
            x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
            top = lab[y0, x0] * (1 - fx) + lab[y0, x1] * fx  # bilinear: photos are magnified
            return np.asarray(top * (1 - fy) + (lab[y1, x0] * (1 - fx) + lab[y1, x1] * fx) * fy, dtype=float)
        else:
            raise ValueError(self.kind)
        grain = 0.9 + 0.2 * value_noise(pos * 0.05, self.seed + 1, octaves=2)
        return ((1 - t)[:, None] * base + t[:, None] * second) * grain[:, None]


def draw_part_texture(rng: Rng, seed: int) -> PartTexture:
    kind = str(rng.choice(["uniform", "uniform", "noise", "bands", "stripes", "checker", "label", "label"]))
    base = random_color(rng)
    second = random_color(rng)
    label = label_image(rng) if kind == "label" else None
    lo = rng.uniform(0.1, 0.5)
    return PartTexture(
        kind, base, second, float(rng.uniform(2, 10)), seed, (lo, min(0.95, lo + rng.uniform(0.2, 0.5))), label
    )


def background(rng: Rng, width: int, height: int) -> np.ndarray:
    """An out-of-focus procedural room: (H, W, 3) linear RGB.

    Drawn at half resolution and enlarged: it is blurred anyway, and this is 4x cheaper.
    """
    full = (width, height)
    width, height = max(8, width // 2), max(8, height // 2)
    top, bottom = random_color(rng, value=(0.2, 0.95)), random_color(rng, value=(0.1, 0.8))
    t = np.linspace(0, 1, height)[:, None, None]
    img = (1 - t) * top + t * bottom
    img = np.broadcast_to(img, (height, width, 3)).copy()
    yy, xx = np.mgrid[0:height, 0:width]
    pts = np.column_stack([xx.ravel(), yy.ravel()]) / (width / rng.uniform(2, 12))
    n = value_noise(pts, int(rng.integers(1 << 30)), octaves=4).reshape(height, width, 1)
    img *= 0.7 + 0.6 * n
    canvas = Image.fromarray(np.uint8(np.clip(img ** (1 / 2.2), 0, 1) * 255))
    draw = ImageDraw.Draw(canvas)
    for _ in range(int(rng.integers(0, 25))):
        c = tuple(int(v) for v in rng.integers(0, 256, 3))
        x0, y0 = int(rng.integers(-width // 4, width)), int(rng.integers(-height // 4, height))
        x1, y1 = x0 + int(rng.integers(4, width // 2)), y0 + int(rng.integers(4, height // 2))
        shape = rng.integers(0, 3)
        if shape == 0:
            draw.rectangle([x0, y0, x1, y1], fill=c)
        elif shape == 1:
            draw.ellipse([x0, y0, x1, y1], fill=c)
        else:
            draw.line([x0, y0, x1, y1], fill=c, width=int(rng.integers(1, 8)))
    canvas = canvas.filter(ImageFilter.GaussianBlur(float(rng.uniform(0.3, 3.0)) * width / 128))
    arr = np.asarray(canvas.resize(full, Image.Resampling.BILINEAR), dtype=float) / 255
    return arr**2.2
