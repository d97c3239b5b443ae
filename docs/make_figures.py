"""Regenerate the README's figures.

    python docs/make_figures.py        # writes docs/samples.png, docs/synth_contact_sheet.png, ...
    python docs/make_figures.py edit scripts print texture busy   # only the named figures

The contact sheet shows 24 scenes of `autosweep synth 24 --seed 2026` (as the network sees
them, at 256 px, with one row of their ground-truth masks below each image); the busy
sheet 12 of `autosweep synth 12 --seed 2026 --busy`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from autosweep_cad.graph import load_graph
from autosweep_cad.pipeline.preview import frame_camera, render_graph

ROOT = Path(__file__).resolve().parent.parent
ORDER = ["mug", "tap", "lamp", "book", "bent_bar"]


def samples_strip(size: int = 320) -> np.ndarray:
    tiles = []
    for name in ORDER:
        g = load_graph(ROOT / "samples" / f"{name}.json")
        cam = frame_camera(g, width=size, height=size, elevation_deg=22, azimuth_deg=-65)
        tiles.append(render_graph(g, cam))
    return np.concatenate(tiles, axis=1)


def contact_sheet(
    count: int = 24, seed: int = 2026, size: int = 256, columns: int = 6, busy: bool = False
) -> np.ndarray:
    """Images with their instance masks tinted over them, from a fresh synthetic set."""
    import json
    import tempfile

    from recognition.synth.engine import SynthConfig, generate

    with tempfile.TemporaryDirectory() as tmp:
        generate(SynthConfig(count=count, seed=seed, size=size, busy=busy), Path(tmp), progress=False)
        tiles = []
        for i in range(count):
            d = Path(tmp) / f"scene_{i:06d}"
            img = np.asarray(Image.open(d / "image.jpg").convert("RGB"))
            meta = json.loads((d / "scene.json").read_text())
            over = img.astype(float).copy()
            palette = {
                "cylinder_body": (255, 80, 60),
                "cuboid_body": (60, 140, 255),
                "cylinder_profile": (255, 230, 0),
                "cuboid_profile": (0, 255, 200),
            }
            for e in sorted((e for e in meta["instances"] if e["file"]), key=lambda e: e["class"].endswith("profile")):
                m = np.asarray(Image.open(d / e["file"])) >= 128
                over[m] = 0.45 * over[m] + 0.55 * np.array(palette[e["class"]])
            tiles.append(np.concatenate([img, over.astype(np.uint8)], axis=0))
    rows = [np.concatenate(tiles[i : i + columns], axis=1) for i in range(0, count, columns)]
    return np.concatenate(rows, axis=0)


# --------------------------------------------------------------------------- issue 6: edit, scripts, print, texture


def render_mesh(vertices, faces, camera, *, rgb=(0.7, 0.7, 0.7), face_rgb=None, uv=None, texture=None, supersample=2):
    """sRGB image of a triangle mesh through ``camera``: one colour, a colour per face
    (sRGB 0..1), or a texture (``uv`` : (n, 2), v up; ``texture`` : (h, w, 3) uint8)."""
    from autosweep_cad.graph.camera import Intrinsics, world_to_camera
    from recognition.raster import rasterize
    from recognition.synth.shading import Light, linear_to_srgb, pixel_normals, shade, srgb_to_linear

    k = Intrinsics.of(camera).scaled(supersample)
    vc = world_to_camera(vertices, camera.world_from_camera)
    r = rasterize(vc, faces, k)
    hit = r.hit
    n = int(hit.sum())
    normals = pixel_normals(r, vc, faces)[hit]
    h, w = r.face.shape
    jj, ii = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays = np.stack([(jj - k.cx) / k.fx, (ii - k.cy) / k.fy, np.ones_like(jj)], -1)[hit]
    view = -rays / np.linalg.norm(rays, axis=1, keepdims=True)
    face = r.face[hit]
    if texture is not None:
        corner_uv = uv[faces[face]]  # (p, 3, 2)
        p_uv = np.einsum("pc,pcd->pd", r.bary[hit], corner_uv)
        th, tw = texture.shape[:2]
        col = np.clip((p_uv[:, 0] * tw).astype(int), 0, tw - 1)
        row = np.clip(((1 - p_uv[:, 1]) * th).astype(int), 0, th - 1)
        albedo = srgb_to_linear(texture[row, col] / 255.0)
        lights, ambient = [Light((0.3, 0.6, 0.7), intensity=0.45)], 0.7  # mostly the photo's own light
    else:
        base = np.asarray(rgb, dtype=float)[None].repeat(n, 0) if face_rgb is None else np.asarray(face_rgb)[face]
        albedo = srgb_to_linear(base)
        lights, ambient = [Light((0.4, 0.7, 0.6), intensity=0.85), Light((-0.6, 0.2, 0.8), intensity=0.35)], 0.22
    out = shade(normals, view, albedo, np.full(n, 0.2), np.full(n, 40.0), np.zeros(n), lights, ambient=ambient)
    img = np.ones((h, w, 3))
    img[hit] = out
    img = linear_to_srgb(img)
    if supersample > 1:
        img = img.reshape(h // supersample, supersample, w // supersample, supersample, 3).mean(axis=(1, 3))
    return np.round(img * 255).astype(np.uint8)


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    from PIL import ImageDraw

    im = Image.fromarray(tile)
    draw = ImageDraw.Draw(im)
    y = 6
    for line in text.split("\n"):
        draw.text((8, y), line, fill=(30, 30, 30))
        y += 13
    return np.asarray(im)


def _hex_rgb(c):
    c = c or "#B4B4B4"
    return [int(c[i : i + 2], 16) / 255 for i in (1, 3, 5)]


def edit_figure(size: int = 300) -> np.ndarray:
    """The mug and three edits of it; the handle follows the body every time."""
    from autosweep_cad.edit import edit_graph

    mug = load_graph(ROOT / "samples" / "mug.json")
    edits = [
        ("samples/mug.json", []),
        (
            "--set body_0.profile.radius=52\n--op height:body_0:125",
            [("set", "body_0.profile.radius=52"), ("op", "height:body_0:125")],
        ),
        ("--op taper:body_0:0.65", [("op", "taper:body_0:0.65")]),
        (
            "--op swap:body_0 --op duplicate:handle_0:handle_1\n--op rotate:handle_1:z:180:0,0,0",
            [("op", "swap:body_0"), ("op", "duplicate:handle_0:handle_1"), ("op", "rotate:handle_1:z:180:0,0,0")],
        ),
    ]
    graphs = [edit_graph(mug, e) for _, e in edits]
    cam = frame_camera(graphs[1], width=size, height=size, elevation_deg=20, azimuth_deg=-70)
    return np.concatenate([_label(render_graph(g, cam), t) for g, (t, _) in zip(graphs, edits)], axis=1)


def scripts_figure(size: int = 300) -> np.ndarray:
    """The lamp, and what its emitted CadQuery script builds after two parameters change."""
    import subprocess
    import sys
    import tempfile

    from build123d import import_step

    from autosweep_cad.files.scripts import cadquery_script
    from autosweep_cad.solids.mesh import mesh_solid

    lamp = load_graph(ROOT / "samples" / "lamp.json")
    text = cadquery_script(lamp)
    edited = text.replace('"radius": 110.0', '"radius": 80.0').replace('"scales": [1.0, 0.8]', '"scales": [1.0, 0.45]')
    assert edited.count('"radius": 80.0') == 1 and edited.count('"scales": [1.0, 0.45]') == 1
    tiles = [_label(render_graph(lamp, frame_camera(lamp, width=size, height=size)), "samples/lamp.json")]
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "model_cadquery.py").write_text(edited)
        subprocess.run([sys.executable, "model_cadquery.py", "lamp.step"], cwd=tmp, check=True, capture_output=True)
        shape = import_step(str(Path(tmp) / "lamp.step"))
    colors = {p.name: _hex_rgb(p.color) for p in lamp.parts}
    verts, faces, face_rgb, offset = [], [], [], 0
    for i, solid in enumerate(shape.solids()):
        m = mesh_solid(solid, "lamp")
        verts.append(m.vertices)
        faces.append(m.faces + offset)
        color = colors.get(solid.label) or _hex_rgb(lamp.parts[i].color)  # the reader may drop labels: graph order
        face_rgb.append(np.tile(color, (len(m.faces), 1)))
        offset += len(m.vertices)
    v, f, c = np.concatenate(verts), np.concatenate(faces), np.concatenate(face_rgb)
    cam = frame_camera(lamp, width=size, height=size)
    tiles.append(
        _label(
            render_mesh(v, f, cam, face_rgb=c),
            'model_cadquery.py with\nSHADE_0 "radius": 80.0,\nBASE_0 "scales": [1.0, 0.45]',
        )
    )
    return np.concatenate(tiles, axis=1)


def print_figure(size: int = 300) -> np.ndarray:
    """`autosweep print samples/mug.json --shell 2`: the print, and the print cut in half."""
    from build123d import Box, Location

    from autosweep_cad.graph import Camera
    from autosweep_cad.solids.mesh import mesh_solid
    from autosweep_cad.solids.printing import PrintOptions, make_print

    mug = load_graph(ROOT / "samples" / "mug.json")
    fused, _, report = make_print(mug, PrintOptions(shell_mm=2.0))
    b = fused.bounding_box()
    half = fused.intersect(Box(400, 200, 400).locate(Location((0, 100, 150))))
    orange = (0.95, 0.55, 0.2)
    centre = (b.center().X, b.center().Y, b.center().Z)
    tiles = []
    for shape, eye, text in (
        (fused, (centre[0] - 150, centre[1] - 220, 260), "print.stl (--shell 2):\nopen at the top"),
        (half, (centre[0] - 60, centre[1] - 300, 120), "cut in half: 2 mm walls,\nsolid handle, flat bed side"),
    ):
        m = mesh_solid(shape, "print")
        cam = Camera.look_at(eye, centre, width=size, height=size, vfov_deg=38)
        tiles.append(_label(render_mesh(m.vertices, m.faces, cam, rgb=orange), text))
    return np.concatenate(tiles, axis=1)


def texture_figure(size: int = 300) -> np.ndarray:
    """samples/mug.jpg through `autosweep run`, its textured model.glb seen from new sides."""
    import math
    import tempfile

    from autosweep_cad.files.export import mesh_model
    from autosweep_cad.files.texture import project_photo
    from autosweep_cad.pipeline.run import run_with_masks
    from autosweep_cad.solids.build import build_model
    from recognition.masks import load_photo

    photo = load_photo(ROOT / "samples" / "mug.jpg")
    with tempfile.TemporaryDirectory() as tmp:
        run_with_masks(ROOT / "samples" / "mug.jpg", ROOT / "samples" / "mug_masks", Path(tmp) / "out")
        g = load_graph(Path(tmp) / "out" / "parts.json")
    textures = project_photo(g, mesh_model(build_model(g)), photo)
    v = np.concatenate([t.vertices for t in textures])
    offsets = np.cumsum([0] + [len(t.vertices) for t in textures[:-1]])
    f = np.concatenate([t.faces + o for t, o in zip(textures, offsets)])
    uv = np.concatenate([t.uv for t in textures])
    eye = np.asarray(g.camera.world_from_camera)[:3, 3]
    az = math.degrees(math.atan2(eye[1], eye[0]))
    tiles = [_label(np.asarray(Image.fromarray(photo).resize((size, size))), "samples/mug.jpg")]
    for turn, text in ((70, "model.glb, turned 70 deg"), (180, "model.glb from behind\n(the mirrored side)")):
        cam = frame_camera(g, width=size, height=size, elevation_deg=20, azimuth_deg=az + turn)
        tiles.append(_label(render_mesh(v, f, cam, uv=uv, texture=photo), text))
    return np.concatenate(tiles, axis=1)


FIGURES = {
    "edit": ("docs/edit.png", edit_figure),
    "scripts": ("docs/scripts.png", scripts_figure),
    "print": ("docs/print.png", print_figure),
    "texture": ("docs/texture.png", texture_figure),
}


if __name__ == "__main__":
    import sys

    wanted = sys.argv[1:] or ["samples", "contact", "busy", *FIGURES]
    if "samples" in wanted:
        Image.fromarray(samples_strip()).save(ROOT / "docs" / "samples.png", optimize=True)
        print("wrote docs/samples.png")
    if "contact" in wanted:
        # A 256-colour palette keeps the 1536x2048 sheet under 1 MB as PNG.
        sheet = Image.fromarray(contact_sheet()).quantize(
            colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
        )
        sheet.save(ROOT / "docs" / "synth_contact_sheet.png", optimize=True)
        print("wrote docs/synth_contact_sheet.png")
    if "busy" in wanted:
        sheet = Image.fromarray(contact_sheet(12, busy=True)).quantize(
            colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
        )
        sheet.save(ROOT / "docs" / "synth_busy_sheet.png", optimize=True)
        print("wrote docs/synth_busy_sheet.png")
    for name in wanted:
        if name in FIGURES:
            path, make = FIGURES[name]
            Image.fromarray(make()).save(ROOT / path, optimize=True)
            print(f"wrote {path}")
