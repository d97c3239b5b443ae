"""The photographic style of the data engine: scenes laid out as real photos are.

The default style (:mod:`recognition.synth.scene`) puts one object on a procedural
table in front of a blurred procedural room, so a network trained on it learns "a
region that differs from a procedural backdrop is a part" (issue 15). This style keeps
the same objects, renderer and exact ground truth, and changes what surrounds them,
using real photographs and material textures from the photo library
(:mod:`recognition.synth.library`):

- layouts: a tabletop with a wall (a material or paint) or an out-of-focus photo behind;
  a product shot on a white, grey or black seamless backdrop; a cut-out on a
  transparency checkerboard; an object in front of a photo that fills the frame;
- framings: small objects (5-15% of the frame), close-ups the frame cuts, up to three
  objects on one table (each annotated), and photos with no object at all;
- materials: photo crops wrapped around parts as printed labels, glossy plastic,
  brass and chrome that reflect a photo as their environment, white on white, dark
  objects in dim light;
- distractors that are not parts but look made: papers, books' covers and screens (flat
  quads with photo textures) and textured blobs; texture alone never means "part";
- camera effects: defocus of the backdrop, vignetting, a low-resolution source
  enlarged (photos from about 150 px), besides the default style's blur, noise,
  exposure, white balance and JPEG quality.

Every choice comes from ``SeedSequence([seed, 2])`` and the library's images, so a
scene is a pure function of ``(seed, size, families, library)``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from autosweep_cad.graph import PartGraph
from autosweep_cad.graph.tube import mesh_part
from recognition.synth.families import FAMILIES, draw_object
from recognition.synth.library import PhotoLibrary
from recognition.synth.scene import (
    DISTRACTOR,
    PART,
    PLANE,
    WALL,
    Scene,
    Surface,
    _beside,
    _blob,
    _draw_camera,
    _draw_lights,
    _draw_post,
    _finish,
    _hex,
    _quad,
    _SceneMesh,
)
from recognition.synth.textures import PartTexture, draw_part_texture, random_color

__all__ = ["LAYOUTS", "make_photographic_scene"]

Rng = np.random.Generator

#: Layouts and their shares.
LAYOUTS = {"tabletop": 0.42, "product": 0.25, "backdrop": 0.23, "checker": 0.10}
#: Framings: the object's bounding sphere over the half field of view (over 1 the frame cuts it).
FILLS = {"small": ((0.22, 0.42), 0.25), "normal": ((0.5, 0.9), 0.5), "close": ((1.0, 1.8), 0.25)}
EMPTY_SHARE = 0.06
#: Up to this many more objects, with these shares of 0, 1, 2 more.
MORE_OBJECTS = (0.55, 0.3, 0.15)


def _pick(rng: Rng, shares: dict) -> str:
    names = list(shares)
    p = np.array([shares[n] if not isinstance(shares[n], tuple) else shares[n][1] for n in names], dtype=float)
    return str(names[int(rng.choice(len(names), p=p / p.sum()))])


def _crop(rng: Rng, img: np.ndarray, aspect: float, min_share: float = 0.35) -> np.ndarray:
    """A random crop of ``img`` with width/height ``aspect``, at least ``min_share`` of its side."""
    h, w = img.shape[:2]
    share = rng.uniform(min_share, 1.0)
    ch = int(max(8, min(h, w / aspect) * share))
    cw = int(max(8, min(w, ch * aspect)))
    y0, x0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    out = img[y0 : y0 + ch, x0 : x0 + cw]
    if rng.random() < 0.5:
        out = out[:, ::-1]
    return np.ascontiguousarray(out)


def _resize(img: np.ndarray, width: int, height: int) -> np.ndarray:
    from PIL import Image

    chans = [
        np.asarray(Image.fromarray(img[..., c].astype(np.float32)).resize((width, height), Image.Resampling.BILINEAR))
        for c in range(3)
    ]
    return np.stack(chans, -1)


def _photo_texture(rng: Rng, lib: PhotoLibrary, *, kind: str = "material", freq: float = 1.0) -> PartTexture:
    """A photo (crop) as a tiled texture, tinted a little so no two look alike."""
    names = lib.materials if kind == "material" or not lib.backdrops else lib.backdrops
    img = _crop(rng, lib.image(str(rng.choice(names)), 512), float(rng.uniform(0.6, 2.5)), 0.25)
    img = img * (1 + rng.uniform(-0.15, 0.15, 3)).astype(np.float32)
    mean = img.reshape(-1, 3).mean(0)
    return PartTexture("image", mean, mean, freq, int(rng.integers(1 << 30)), label=np.clip(img, 0, 1))


def _part_texture(rng: Rng, lib: PhotoLibrary, layout: str, ground: np.ndarray) -> tuple[PartTexture, tuple]:
    """A part's look: a printed photo label, plain/procedural paint, metal, or the
    colour of the ground it stands on (white on white)."""
    r = rng.random()
    if r < 0.3:  # a photo wrapped around: a printed label or a decal
        tex = _photo_texture(rng, lib, kind=str(rng.choice(["material", "backdrop"])), freq=1.0)
        if rng.random() < 0.5:  # a band, as on a can or a jar
            lo = float(rng.uniform(0.05, 0.4))
            tex = replace(tex, kind="label", base=random_color(rng), band=(lo, min(0.95, lo + rng.uniform(0.3, 0.6))))
        return tex, _finish(rng)
    if r < 0.45:  # brass, chrome, steel: the environment does the look
        base = np.array([[0.9, 0.65, 0.3], [0.85, 0.85, 0.85], [0.55, 0.56, 0.58]][int(rng.integers(3))])
        tex = PartTexture("uniform", base * rng.uniform(0.7, 1.0), base, 1.0, int(rng.integers(1 << 30)))
        return tex, (float(rng.uniform(0.7, 1.0)), float(rng.uniform(30, 200)), float(rng.uniform(0.8, 1.0)))
    if r < 0.55 and layout == "product":  # white on white, black on black
        tex = PartTexture("uniform", np.clip(ground * rng.uniform(0.85, 1.1), 0, 1), ground, 1.0, 0)
        return tex, _finish(rng)
    tex = draw_part_texture(rng, int(rng.integers(1 << 30)))
    if rng.random() < 0.2:  # a dark object
        tex = replace(tex, base=tex.base * 0.15, second=tex.second * 0.15)
    return tex, _finish(rng)


def _add_objects(
    rng: Rng, lib: PhotoLibrary, graph: PartGraph, mesh: _SceneMesh, layout: str, ground: np.ndarray, base: int = 0
) -> None:
    """The parts of ``graph``, numbered from ``base`` (the parts already in the scene)."""
    for i, part in enumerate(graph.parts):
        m = mesh_part(part)
        tex, fin = _part_texture(rng, lib, layout, ground)
        mesh.add(m.vertices, m.faces, Surface(PART, base + i, tex, *fin), m.regions, m.coords)


def _ground(rng: Rng, layout: str) -> np.ndarray:
    """The seamless backdrop's colour (product shots): mostly white or light grey."""
    if layout != "product":
        return random_color(rng)
    r = rng.random()
    v = rng.uniform(0.75, 1.0) if r < 0.6 else rng.uniform(0.0, 0.04) if r < 0.8 else rng.uniform(0.2, 0.5)
    tint = 1 + (rng.uniform(-0.04, 0.04, 3) if r < 0.8 else rng.uniform(-0.3, 0.3, 3))
    return np.clip(v * tint, 0, 1)


def _tiles(rng: Rng, radius: float) -> float:
    """Repeats per 200 mm of a photo texture on a table or wall: one copy spans 1.5 to 6
    object radii (a wooden table top, not a mosaic)."""
    return 200.0 / (max(radius, 10.0) * float(rng.uniform(1.5, 6.0)))


def _add_room(
    rng: Rng, lib: PhotoLibrary, mesh: _SceneMesh, layout: str, ground: np.ndarray, centre, radius, a
) -> None:
    """Table (or seamless floor) under the objects and a wall behind, as the layout has them."""
    if layout == "checker":
        return
    big = 60 * radius
    c = np.array([[-big, -big, 0], [big, -big, 0], [big, big, 0], [-big, big, 0]], float) + [centre[0], centre[1], 0]
    if layout == "product":
        tex = PartTexture("uniform", ground, ground, 1.0, 0)
    elif rng.random() < 0.75:
        tex = _photo_texture(rng, lib, freq=_tiles(rng, radius))
    else:
        tex = draw_part_texture(rng, int(rng.integers(1 << 30)))
    mesh.add(*_quad(c), Surface(PLANE, -1, tex, float(rng.uniform(0, 0.4)), float(rng.uniform(5, 80)), 0.0))
    if layout == "backdrop" or (layout == "tabletop" and rng.random() < 0.4):
        return  # the photo behind shows through
    back = -np.array([math.cos(a), math.sin(a), 0.0])
    side = np.array([-back[1], back[0], 0.0])
    at = centre + back * radius * rng.uniform(1.5, 6.0)
    at[2] = 0
    wc = np.array([at - side * big, at + side * big, at + side * big + [0, 0, big], at - side * big + [0, 0, big]])
    if layout == "product":
        wall = PartTexture("uniform", ground, ground, 1.0, 0)
    elif rng.random() < 0.5:
        wall = _photo_texture(rng, lib, freq=_tiles(rng, radius))
    else:
        wall = PartTexture("noise", random_color(rng, saturation=(0, 0.3)), random_color(rng), 2.0, 1)
    mesh.add(*_quad(wc), Surface(WALL, -1, wall, 0.05, 10.0, 0.0))


def _add_distractors(rng: Rng, lib: PhotoLibrary, mesh: _SceneMesh, layout: str, centre, radius, a) -> None:
    """Papers and covers flat on the table, screens and posters standing behind, blobs:
    made-looking things that are not parts."""
    if layout in ("checker", "product") and rng.random() < 0.7:
        return
    for _ in range(int(rng.integers(0, 6))):
        ang = rng.uniform(0, 2 * math.pi)
        dd = radius * rng.uniform(1.1, 3.5)
        pos = np.array([centre[0] + dd * math.cos(ang), centre[1] + dd * math.sin(ang), 0.0])
        size = radius * rng.uniform(0.3, 1.2)
        kind = rng.random()
        tex = _photo_texture(rng, lib, kind=str(rng.choice(["material", "backdrop"])), freq=1.0 / max(size, 1) * 200)
        if kind < 0.45:  # a paper, a cover or a keyboard, flat on the table
            t = rng.uniform(0, math.pi)
            u = np.array([math.cos(t), math.sin(t), 0.0]) * size
            v = np.array([-math.sin(t), math.cos(t), 0.0]) * size * rng.uniform(0.5, 1.5)
            z = np.array([0, 0, 0.3 + 0.002 * radius])
            corners = np.array([pos - u - v, pos + u - v, pos + u + v, pos - u + v]) + z
            mesh.add(*_quad(corners), Surface(DISTRACTOR, -1, tex, float(rng.uniform(0, 0.3)), 20.0, 0.0))
        elif kind < 0.7:  # a screen or a poster standing up, facing the camera roughly
            face = a + rng.uniform(-0.6, 0.6)
            side = np.array([-math.sin(face), math.cos(face), 0.0]) * size
            up = np.array([0, 0, size * rng.uniform(0.5, 1.4)])
            corners = np.array([pos - side, pos + side, pos + side + up, pos - side + up])
            mesh.add(*_quad(corners), Surface(DISTRACTOR, -1, tex, float(rng.uniform(0, 0.5)), 40.0, 0.0))
        else:
            rd = radius * rng.uniform(0.12, 0.5)
            bv, bf = _blob(rng, rd, pos + [0, 0, rd * 0.8])
            mesh.add(bv, bf, Surface(DISTRACTOR, -1, tex, *_finish(rng)))


def _backdrop(rng: Rng, lib: PhotoLibrary, layout: str, ground: np.ndarray, size: int) -> np.ndarray:
    """What the camera sees where no surface is: a defocused photo, the seamless colour,
    or a transparency checkerboard (linear RGB, size x size)."""
    from scipy.ndimage import gaussian_filter

    if layout == "checker":
        cell = int(rng.integers(4, 17)) * size // 256 + 1
        yy, xx = np.mgrid[0:size, 0:size] // cell
        light, dark = rng.uniform(0.9, 1.0), rng.uniform(0.55, 0.7)
        return np.repeat(np.where((yy + xx) % 2 == 0, light, dark)[..., None], 3, -1).astype(np.float32)
    if layout == "product":
        t = np.linspace(0, 1, size)[:, None, None]
        return (ground * (1 - 0.15 * t * rng.uniform(-1, 1))).astype(np.float32) * np.ones((size, size, 3), np.float32)
    img = _resize(_crop(rng, lib.image(str(rng.choice(lib.backdrops)), 1024), 1.0, 0.3), size, size)
    sigma = float(rng.uniform(0.0, 4.0)) * size / 256
    return gaussian_filter(img, (sigma, sigma, 0)) if sigma > 0.3 else img


def _camera_post(rng: Rng, layout: str) -> dict:
    post = _draw_post(rng)
    post["vignette"] = float(rng.uniform(0.0, 0.45)) if rng.random() < 0.5 else 0.0
    post["resample"] = float(rng.uniform(1.0, 2.2)) if rng.random() < 0.3 else 1.0
    if layout == "product":
        post["noise"] = post["noise"] * 0.5
    return post


def make_photographic_scene(seed: int, size: int, families: tuple[str, ...] | None, lib: PhotoLibrary) -> Scene:
    """Draw one photographic scene; everything random comes from ``seed`` (and ``lib``)."""
    rng = np.random.default_rng([seed, 2])
    names = tuple(families) if families else tuple(FAMILIES)
    family = str(rng.choice(names))
    graph = draw_object(rng, family)
    empty = rng.random() < EMPTY_SHARE
    # An empty photo needs something in it besides the backdrop: not the bare checkerboard.
    layout = _pick(rng, {k: v for k, v in LAYOUTS.items() if not (empty and k == "checker")})
    ground = _ground(rng, layout)

    mesh = _SceneMesh()
    _add_objects(rng, lib, graph, mesh, layout, ground)
    obj = np.concatenate(mesh.verts)
    lo, hi = obj.min(axis=0), obj.max(axis=0)
    centre, radius = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo) / 2)
    framing = _pick(rng, FILLS)
    fill_range = FILLS[framing][0]
    camera, a, view = _draw_camera(rng, rng, False, centre, radius, size, fill=float(rng.uniform(*fill_range)))
    view = {**view, "layout": layout, "framing": framing, "empty": empty}
    graph = replace(graph, camera=camera)
    for _ in range(int(rng.choice(len(MORE_OBJECTS), p=MORE_OBJECTS))):
        more = _beside(rng, names, family, centre, radius, a)
        more = replace(more, parts=tuple(replace(p, name=f"{p.name}_{len(graph.parts)}") for p in more.parts))
        _add_objects(rng, lib, more, mesh, layout, ground, base=len(graph.parts))
        graph = replace(graph, parts=graph.parts + more.parts)
    graph = replace(
        graph, parts=tuple(replace(p, color=_hex(mesh.surfaces[i].texture.base)) for i, p in enumerate(graph.parts))
    )
    if empty:  # no object in the photo: the room alone (the mesh holds only parts so far)
        mesh = _SceneMesh()
    _add_room(rng, lib, mesh, layout, ground, centre, radius, a)
    _add_distractors(rng, lib, mesh, layout, centre, radius, a)
    env = lib.image(str(rng.choice(lib.backdrops)), 256)
    backdrop = _backdrop(rng, lib, layout, ground, size)
    lights = _draw_lights(rng)
    ambient = float(rng.uniform(0.25, 0.5) if layout == "product" else rng.uniform(0.08, 0.35))
    post = _camera_post(rng, layout)
    return Scene(
        seed=seed,
        family=family,
        style="photographic",
        graph=graph,
        **mesh.arrays(),
        lights=tuple(lights),
        ambient=ambient,
        post=post,
        view=view,
        photos={"backdrop": backdrop, "environment": env},
    )
