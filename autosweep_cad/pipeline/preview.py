"""Render a part graph through a camera: figures, overlays, previews and silhouettes.

The meshes come from :func:`autosweep_cad.graph.tube.mesh_part`, the same tessellation the STL
holds, so what is drawn is what is exported.

* :func:`overlay` (``overlay.png``): the photo with each mask outlined and sparsely hatched
  in its part's colour, the model's outline (bright, on a dark halo) and a legend.
* :func:`preview` (``preview.png``): the model shaded, side by side from two viewpoints.

Both are deterministic: the same graph and photo give the same pixels.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from autosweep_cad.graph import Camera, PartGraph
from autosweep_cad.graph.camera import Intrinsics, world_to_camera
from autosweep_cad.graph.tube import mesh_part
from recognition.raster import Raster, rasterize
from recognition.synth.shading import Light, linear_to_srgb, pixel_normals, shade, srgb_to_linear

__all__ = [
    "SceneMesh",
    "frame_camera",
    "graph_mesh",
    "legend_rows",
    "model_silhouette",
    "overlay",
    "part_silhouettes",
    "parts_seen",
    "preview",
    "render_graph",
    "write_preview",
]

DEFAULT_COLOR = "#B4B4B4"
#: Held while text is laid out or drawn: a run draws its overlay and its preview in two
#: threads, and a FreeType face must not be used by two at once.
_TEXT = threading.Lock()


@dataclass(frozen=True)
class SceneMesh:
    """All parts as one mesh: ``vertices`` (n, 3) world, ``faces`` (m, 3), ``part_of_face`` (m,)."""

    vertices: np.ndarray
    faces: np.ndarray
    part_of_face: np.ndarray
    names: tuple[str, ...]


def graph_mesh(graph: PartGraph) -> SceneMesh:
    verts, faces, owner, offset = [], [], [], 0
    for i, part in enumerate(graph.parts):
        m = mesh_part(part)
        verts.append(m.vertices)
        faces.append(m.faces + offset)
        owner.append(np.full(len(m.faces), i))
        offset += len(m.vertices)
    return SceneMesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(owner), graph.names)


#: :func:`frame_camera`'s vertical field of view (degrees) and the room it leaves round
#: the model's bounding sphere.
FRAME_VFOV_DEG = 35.0
FRAME_MARGIN = 1.15


def frame_camera(
    graph: PartGraph,
    *,
    width: int,
    height: int,
    vfov_deg: float = FRAME_VFOV_DEG,
    elevation_deg: float = 25.0,
    azimuth_deg: float = -60.0,
    margin: float = FRAME_MARGIN,
) -> Camera:
    """A camera that frames the whole model (for figures)."""
    return _frame(
        graph_mesh(graph).vertices,
        width=width,
        height=height,
        vfov_deg=vfov_deg,
        elevation_deg=elevation_deg,
        azimuth_deg=azimuth_deg,
        margin=margin,
    )


def _frame(
    v: np.ndarray,
    *,
    width: int,
    height: int,
    elevation_deg: float,
    azimuth_deg: float,
    vfov_deg: float = FRAME_VFOV_DEG,
    margin: float = FRAME_MARGIN,
) -> Camera:
    """:func:`frame_camera` of the model's vertices ``v`` : (n, 3) world."""
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    radius = float(np.linalg.norm(v - centre, axis=1).max())
    half = math.radians(min(vfov_deg, vfov_deg * width / height) / 2)
    dist = margin * radius / math.sin(half)
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    eye = centre + dist * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return Camera.look_at(tuple(eye), tuple(centre), width=width, height=height, vfov_deg=vfov_deg)


def _rasterize_graph(graph: PartGraph, camera: Camera, supersample: int = 1) -> tuple[SceneMesh, np.ndarray, Raster]:
    scene = graph_mesh(graph)
    return (scene, *_rasterize_scene(scene, camera, supersample))


def _rasterize_scene(scene: SceneMesh, camera: Camera, supersample: int = 1) -> tuple[np.ndarray, Raster]:
    """The scene's vertices in the camera frame, and its raster through ``camera``."""
    k = Intrinsics.of(camera).scaled(supersample)
    vc = world_to_camera(scene.vertices, camera.world_from_camera)
    return vc, rasterize(vc, scene.faces, k)


def render_graph(
    graph: PartGraph,
    camera: Camera | None = None,
    *,
    background=(1.0, 1.0, 1.0),
    supersample: int = 2,
    edges: bool = False,
) -> np.ndarray:
    """sRGB image (H, W, 3) uint8 of the model in its part colours, two lights.

    ``edges`` : darken the model's outline and the borders between its parts."""
    camera = camera or graph.camera
    if camera is None:
        raise ValueError("the graph has no camera; pass one (see frame_camera)")
    return _render(graph_mesh(graph), graph, camera, background=background, supersample=supersample, edges=edges)


def _render(
    scene: SceneMesh, graph: PartGraph, camera: Camera, *, background, supersample: int, edges: bool
) -> np.ndarray:
    """:func:`render_graph` of ``graph`` whose mesh is ``scene`` (:func:`graph_mesh`)."""
    vc, r = _rasterize_scene(scene, camera, supersample)
    hit = r.hit
    normals = pixel_normals(r, vc, scene.faces)[hit]
    h, w = r.face.shape
    k = Intrinsics.of(camera).scaled(supersample)
    ii, jj = np.nonzero(hit)  # the hit pixels, in the order of a boolean index
    rays = np.stack([(jj + 0.5 - k.cx) / k.fx, (ii + 0.5 - k.cy) / k.fy, np.ones(len(jj))], -1)
    view = -rays / np.linalg.norm(rays, axis=1, keepdims=True)
    colors = [p.color or DEFAULT_COLOR for p in graph.parts]
    table = srgb_to_linear(np.array([[int(c[i : i + 2], 16) / 255 for i in (1, 3, 5)] for c in colors]))
    part = scene.part_of_face[r.face[hit]]
    n = hit.sum()
    lights = [Light((0.4, 0.7, 0.6), intensity=0.85), Light((-0.6, 0.2, 0.8), intensity=0.35)]
    rgb = shade(normals, view, table[part], np.full(n, 0.25), np.full(n, 40.0), np.zeros(n), lights, ambient=0.22)
    # To sRGB pixel by pixel: the background's colour once, the model's where it is.
    img = np.empty((h, w, 3))
    img[:] = linear_to_srgb(srgb_to_linear(np.asarray(background, dtype=float)))
    img[hit] = linear_to_srgb(rgb)
    if edges:
        owner = np.full((h, w), -1)
        owner[hit] = part
        img[_borders(owner, supersample)] = 0.18
    if supersample > 1:
        img = img.reshape(h // supersample, supersample, w // supersample, supersample, 3).mean(axis=(1, 3))
    return np.round(img * 255).astype(np.uint8)


def _borders(owner: np.ndarray, width: int) -> np.ndarray:
    """(H, W) bool: pixels within ``width`` of a change of ``owner`` (-1: background)."""
    edge = np.zeros(owner.shape, bool)
    for k in range(1, width + 1):
        dy, dx = owner[k:] != owner[:-k], owner[:, k:] != owner[:, :-k]
        edge[k:] |= dy
        edge[:-k] |= dy
        edge[:, k:] |= dx
        edge[:, :-k] |= dx
    return edge & (owner >= 0)


def model_silhouette(graph: PartGraph, camera: Camera | None = None) -> np.ndarray:
    """(H, W) bool: where the model covers the image through ``camera`` (default: its own)."""
    camera = camera or graph.camera
    if camera is None:
        raise ValueError("the graph has no camera")
    _, _, r = _rasterize_graph(graph, camera)
    return r.hit


def parts_seen(graph: PartGraph, camera: Camera | None = None) -> np.ndarray:
    """(H, W) int: the part (its index in ``graph.parts``) each pixel sees through
    ``camera`` (default: the graph's own), -1 where none. One rasterization serves the
    confidence (:func:`part_silhouettes`) and the overlay (:func:`overlay`)."""
    camera = camera or graph.camera
    if camera is None:
        raise ValueError("the graph has no camera")
    scene, _, r = _rasterize_graph(graph, camera)
    owner = np.full(r.face.shape, -1)
    owner[r.hit] = scene.part_of_face[r.face[r.hit]]
    return owner


def part_silhouettes(
    graph: PartGraph, camera: Camera | None = None, *, seen: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Part name -> (H, W) bool: where that part is the nearest surface through ``camera``
    (default: the graph's own), as a mask of the photo shows it (occluded parts lose
    what is in front of them). ``seen``: :func:`parts_seen` of the graph, when known."""
    owner = parts_seen(graph, camera) if seen is None else seen
    return {name: owner == i for i, name in enumerate(graph.names)}


# --- overlay.png ----------------------------------------------------------------------------

#: The photo with the masks and the model's outline (:func:`overlay`, written by ``run``).
OVERLAY_FILENAME = "overlay.png"

#: The model's outline (bright) and the halo under it (dark): one reads on light photos,
#: the other on dark ones.
OUTLINE_RGB = (70, 255, 70)
HALO_RGB = (8, 8, 8)
#: One colour per part, for its masks and its legend row (none of them the outline's green).
PART_RGB = (
    (255, 150, 0),
    (0, 200, 255),
    (255, 70, 200),
    (255, 235, 40),
    (170, 130, 255),
    (255, 75, 75),
    (0, 230, 210),
    (245, 245, 245),
)
#: A mask no part of the model covers.
STRAY_RGB = (190, 190, 190)
NO_CONFIDENCE = "—"
_BOX = tuple[slice, slice]


def _scale(shape: tuple[int, ...]) -> float:
    """Line widths and text grow with the image: 1 at 512 px (its longer side)."""
    return max(shape[0], shape[1]) / 512


def _box(mask: np.ndarray, pad: int) -> _BOX | None:
    """The mask's bounding box grown by ``pad`` (within the image); None when empty."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return None
    h, w = mask.shape
    return slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, h)), slice(
        max(cols[0] - pad, 0), min(cols[-1] + pad + 1, w)
    )


def _edge_distance(mask: np.ndarray) -> np.ndarray:
    """Signed distance (px) of each pixel centre to the mask's boundary, < 0 inside."""
    from scipy.ndimage import distance_transform_edt

    return np.where(mask, 0.5 - distance_transform_edt(mask), distance_transform_edt(~mask) - 0.5)


def _paint(out: np.ndarray, cover: np.ndarray, rgb: Sequence[float]) -> None:
    """Blend ``rgb`` into ``out`` (h, w, 3) float where ``cover`` (h, w) in 0..1 says."""
    a = cover[..., None]
    out *= 1 - a
    out += a * np.asarray(rgb, dtype=float)


def _line(out: np.ndarray, mask: np.ndarray, rgb, width: float, halo: float, *, centre: float = 0.0) -> None:
    """Draw the boundary of ``mask`` as a band ``width`` px wide (anti-aliased) centred
    ``centre`` px from it (< 0: inside), on a dark halo ``halo`` px wide either side."""
    box = _box(mask, math.ceil(abs(centre) + width / 2 + halo) + 2)
    if box is None:
        return
    dist = np.abs(_edge_distance(mask[box]) - centre)
    _paint(out[box], np.clip(width / 2 + halo + 0.5 - dist, 0, 1), HALO_RGB)
    _paint(out[box], np.clip(width / 2 + 0.5 - dist, 0, 1), rgb)


def _hatch(out: np.ndarray, mask: np.ndarray, rgb, period: float, width: float, rising: bool) -> None:
    """Sparse diagonal stripes over ``mask``, each with a dark edge beside it: ``/`` when
    ``rising``, else ``\\``. The stripes are laid in image coordinates, so they line up."""
    box = _box(mask, 0)
    if box is None:
        return
    ii, jj = np.mgrid[box]
    u = ((jj + ii if rising else jj - ii) / math.sqrt(2)) % period
    inside = mask[box]
    stripe = np.clip(width / 2 + 0.5 - np.abs(u - period / 2), 0, 1) * inside
    shade = np.clip(1.0 - np.abs(u - period / 2 - width / 2 - 0.5), 0, 1) * inside
    _paint(out[box], 0.5 * shade, HALO_RGB)
    _paint(out[box], 0.9 * stripe, rgb)


def _mask_colour(mask: np.ndarray, owner: np.ndarray) -> int | None:
    """The part whose visible pixels cover most of ``mask``; None when no part does."""
    seen = owner[mask]
    seen = seen[seen >= 0]
    return int(np.bincount(seen).argmax()) if len(seen) else None


def legend_rows(graph: PartGraph, confidences: Mapping[str, float] | None = None) -> list[tuple[str, str, str]]:
    """The overlay legend's rows, one per part: name, kind, and confidence (two decimals,
    ``—`` when ``confidences`` has none for the part)."""
    conf = confidences or {}

    def text(name: str) -> str:
        c = conf.get(name)
        return f"{float(c):.2f}" if c is not None and math.isfinite(c) else NO_CONFIDENCE

    return [(p.name, p.kind.value, text(p.name)) for p in graph.parts]


@lru_cache(maxsize=8)
def _font(size: int) -> Any:
    """DejaVu Sans when the system has it, else Pillow's own font (nothing is downloaded)."""
    from PIL import ImageFont

    for name in ("DejaVuSans.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"):
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            continue
    return ImageFont.load_default(size)


def _cell(text: str, font: Any) -> str:
    """``text``, with an ASCII dash where the font is Pillow's old bitmap one."""
    from PIL import ImageFont

    return text if isinstance(font, ImageFont.FreeTypeFont) else text.replace(NO_CONFIDENCE, "-")


@dataclass(frozen=True)
class _Layout:
    """Where the legend's panel and its columns go, in pixels."""

    font: Any
    row: int
    pad: int
    columns: tuple[int, ...]  # x of swatch, name, kind, confidence (from the panel's left)
    width: int
    height: int


def _layout(rows: list[tuple[str, str, str]], size: int) -> _Layout:
    font = _font(size)
    pad, swatch, gap = max(3, size // 2), size, max(6, size)
    header = ("part", "kind", "conf")
    widths = [math.ceil(max(font.getlength(_cell(r[c], font)) for r in [header, *rows])) for c in range(3)]
    x = [pad, pad + swatch + gap]
    x.append(x[1] + widths[0] + gap)
    x.append(x[2] + widths[1] + gap)
    width = max(x[3] + widths[2], x[1] + math.ceil(font.getlength("model outline"))) + pad
    row = round(1.4 * size)
    return _Layout(font, row, pad, tuple(x), width, 2 * pad + row * (len(rows) + 2))


def _place(rows: list[tuple[str, str, str]], busy: np.ndarray) -> tuple[_Layout, tuple[int, int]]:
    """The legend's layout and its top-left corner: in an image corner, its text up to
    14 px at 512 px, smaller when that keeps it off ``busy`` (the model and the masks) or
    inside the image; the least covering of ``busy`` when nothing clears it."""
    h, w = busy.shape
    largest = max(9, round(14 * _scale(busy.shape)))
    margin = max(4, round(8 * _scale(busy.shape)))
    best: tuple[int, _Layout, tuple[int, int]] | None = None
    for size in range(largest, max(7, round(0.6 * largest)) - 1, -1):
        lay = _layout(rows, size)
        if lay.width > w - 2 * margin or lay.height > h - 2 * margin:
            continue
        for y in (margin, h - lay.height - margin):
            for x in (margin, w - lay.width - margin):
                covered = int(busy[y : y + lay.height, x : x + lay.width].sum())
                if best is None or covered < best[0]:
                    best = (covered, lay, (x, y))
        if best is not None and best[0] == 0:
            break
    if best is None:  # a tiny image: the smallest legend, over whatever is there
        lay = _layout(rows, 7)
        return lay, (0, 0)
    return best[1], best[2]


def _swatch(draw: Any, box: tuple[int, int, int, int], rgb: tuple[int, int, int]) -> None:
    """A part's legend swatch: its colour outlined and hatched, as its masks are drawn."""
    x0, y0, x1, y1 = box
    step = max(4, (y1 - y0) // 2)
    for x in range(x0 - (y1 - y0), x1, step):  # "/" lines clipped to the box
        a, b = (x, y1), (x + (y1 - y0), y0)
        if a[0] < x0:
            a = (x0, y1 - (x0 - x))
        if b[0] > x1:
            b = (x1, y0 + (b[0] - x1))
        if a[0] <= b[0]:
            draw.line([a, b], fill=rgb, width=1)
    draw.rectangle(box, outline=rgb, width=2)


def _draw_legend(img: Any, rows: list[tuple[str, str, str]], colours: list[tuple[int, int, int]], busy) -> None:
    """The legend on ``img`` (a PIL image, RGB): a dark panel, white text."""
    from PIL import Image, ImageDraw

    lay, (x0, y0) = _place(rows, busy)
    panel = Image.new("RGBA", (lay.width, lay.height), (12, 14, 18, 200))
    img.paste(panel, (x0, y0), panel)
    draw = ImageDraw.Draw(img)
    f, cx, s = lay.font, lay.columns, lay.row
    y = y0 + lay.pad
    mid = y + s // 2
    draw.line([(x0 + cx[0], mid), (x0 + cx[1] - lay.pad, mid)], fill=HALO_RGB, width=max(3, s // 3))
    draw.line([(x0 + cx[0], mid), (x0 + cx[1] - lay.pad, mid)], fill=OUTLINE_RGB, width=max(2, s // 6))
    draw.text((x0 + cx[1], mid), "model outline", fill=(255, 255, 255), font=f, anchor="lm")
    y += s
    for c, title in zip(cx[1:], ("part", "kind", "conf")):
        draw.text((x0 + c, y + s // 2), title, fill=(170, 175, 185), font=f, anchor="lm")
    for row, rgb in zip(rows, colours):
        y += s
        _swatch(draw, (x0 + cx[0], y + max(2, s // 5), x0 + cx[1] - lay.pad, y + s - max(2, s // 5)), rgb)
        for c, text in zip(cx[1:], row):
            draw.text((x0 + c, y + s // 2), _cell(text, f), fill=(255, 255, 255), font=f, anchor="lm")


def overlay(
    photo: np.ndarray,
    graph: PartGraph,
    masks: list[tuple[str, np.ndarray]],
    *,
    confidences: Mapping[str, float] | None = None,
    legend: bool = True,
    seen: np.ndarray | None = None,
) -> np.ndarray:
    """The photo with the masks and the model's outline drawn over it, and a legend.

    ``masks`` : (class name, (H, W) bool) pairs. Each mask is outlined and sparsely
    hatched (``/`` bodies, ``\\`` profiles) in the colour of the part that covers it most,
    so the photo's own colours stay readable. The model's silhouette outline is bright
    green on a dark halo. The legend lists each part: its colour, name, kind and its
    confidence from ``confidences`` (part name -> 0..1; ``—`` when absent). ``seen``:
    :func:`parts_seen` of the graph, when known.
    """
    from PIL import Image

    k = _scale(photo.shape)
    owner = parts_seen(graph) if seen is None else seen
    sil = owner >= 0
    out = photo[..., :3].astype(float)
    busy = sil.copy()
    for cls, m in sorted(masks, key=lambda x: x[0].endswith("profile")):
        part = _mask_colour(m, owner)
        rgb = STRAY_RGB if part is None else PART_RGB[part % len(PART_RGB)]
        _hatch(out, m, rgb, period=max(7.0, 14 * k), width=max(1.0, 1.6 * k), rising=not cls.endswith("profile"))
        _line(out, m, rgb, width=max(1.0, 1.8 * k), halo=max(0.6, 0.8 * k), centre=-max(1.0, 1.8 * k) / 2)
        busy |= m
    _line(out, sil, OUTLINE_RGB, width=max(2.0, 3 * k), halo=max(1.0, 1.5 * k))
    img = Image.fromarray(np.round(np.clip(out, 0, 255)).astype(np.uint8))
    if legend:
        colours = [PART_RGB[i % len(PART_RGB)] for i in range(len(graph.parts))]
        with _TEXT:
            _draw_legend(img, legend_rows(graph, confidences), colours, busy)
    return np.asarray(img)


# --- preview.png ----------------------------------------------------------------------------

PREVIEW_BACKGROUND = (0.95, 0.95, 0.94)
PREVIEW_FILENAME = "preview.png"


def _framed(vertices: np.ndarray, cam: Camera, size: int) -> Camera:
    """``cam`` with its image cropped square around the model (``vertices`` : (n, 3)
    world) and scaled to ``size``: the same viewpoint, the model filling the picture."""
    v = world_to_camera(vertices, cam.world_from_camera)
    v = v[v[:, 2] > 1e-6]
    if len(v):
        px = cam.intrinsics.project(v)
        lo, hi = px.min(axis=0), px.max(axis=0)
        side = 1.15 * float((hi - lo).max())
        x0, y0 = 0.5 * (lo + hi) - side / 2
    else:
        side, x0, y0 = float(max(cam.width, cam.height)), 0.0, 0.0
    s = size / max(side, 1e-9)
    return Camera(size, size, cam.fx * s, cam.fy * s, (cam.cx - x0) * s, (cam.cy - y0) * s, cam.world_from_camera)


def _caption(tile: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(tile)
    size = max(9, round(tile.shape[0] / 32))
    with _TEXT:
        ImageDraw.Draw(img).text((size // 2, size // 2), text, fill=(90, 90, 90), font=_font(size))
    return np.asarray(img)


def preview(graph: PartGraph, *, height: int = 512, from_camera: bool = True) -> np.ndarray:
    """(height, 2 * height, 3) uint8: the model shaded on a light background, side by side
    from its recovered camera and from a three-quarter view (30° above, 45° round from the
    front); without the camera (none in the graph, or ``from_camera`` false: a built or
    edited graph), from the three-quarter view and the front (-Y)."""
    scene = graph_mesh(graph)  # one tessellation for the framing and both views
    quarter = _frame(scene.vertices, width=height, height=height, elevation_deg=30.0, azimuth_deg=-45.0)
    if from_camera and graph.camera is not None:
        views = [("photo's camera", graph.camera), ("three-quarter", quarter)]
    else:
        front = _frame(scene.vertices, width=height, height=height, elevation_deg=0.0, azimuth_deg=-90.0)
        views = [("three-quarter", quarter), ("front", front)]
    views = [(title, _framed(scene.vertices, cam, height)) for title, cam in views]
    # No supersampling: the dark edges hide the stair steps, at a quarter of the cost.
    tiles = [
        _caption(_render(scene, graph, cam, background=PREVIEW_BACKGROUND, supersample=1, edges=True), t)
        for t, cam in views
    ]
    rule = np.full((height, 1, 3), 200, dtype=np.uint8)
    return np.concatenate([tiles[0][:, :-1], rule, tiles[1]], axis=1)


def write_preview(graph: PartGraph, folder: Path, *, from_camera: bool = True) -> list[str]:
    """Write ``preview.png`` (see :func:`preview`) into ``folder`` (a staging folder);
    returns its name."""
    from PIL import Image

    Image.fromarray(preview(graph, from_camera=from_camera)).save(Path(folder) / PREVIEW_FILENAME, compress_level=6)
    return [PREVIEW_FILENAME]
