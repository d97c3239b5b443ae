"""Regenerate the README's figures.

    python docs/make_figures.py        # writes docs/samples.png and docs/synth_contact_sheet.png

The contact sheet shows 24 scenes of `autosweep synth 24 --seed 2026` (as the network sees
them, at 256 px, with one row of their ground-truth masks below each image).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from autosweep_cad.graph import load_graph
from recognition.preview import frame_camera, render_graph

ROOT = Path(__file__).resolve().parent.parent
ORDER = ["mug", "tap", "lamp", "book", "bent_bar"]


def samples_strip(size: int = 320) -> np.ndarray:
    tiles = []
    for name in ORDER:
        g = load_graph(ROOT / "samples" / f"{name}.json")
        cam = frame_camera(g, width=size, height=size, elevation_deg=22, azimuth_deg=-65)
        tiles.append(render_graph(g, cam))
    return np.concatenate(tiles, axis=1)


def contact_sheet(count: int = 24, seed: int = 2026, size: int = 256, columns: int = 6) -> np.ndarray:
    """Images with their instance masks tinted over them, from a fresh synthetic set."""
    import json
    import tempfile

    from recognition.synth.engine import SynthConfig, generate

    with tempfile.TemporaryDirectory() as tmp:
        generate(SynthConfig(count=count, seed=seed, size=size), Path(tmp), progress=False)
        tiles = []
        for i in range(count):
            d = Path(tmp) / f"scene_{i:06d}"
            img = np.asarray(Image.open(d / "image.jpg").convert("RGB"))
            meta = json.loads((d / "scene.json").read_text())
            over = img.astype(float).copy()
            palette = {"cylinder_body": (255, 80, 60), "cuboid_body": (60, 140, 255), "cylinder_profile": (255, 230, 0), "cuboid_profile": (0, 255, 200)}
            for e in sorted((e for e in meta["instances"] if e["file"]), key=lambda e: e["class"].endswith("profile")):
                m = np.asarray(Image.open(d / e["file"])) >= 128
                over[m] = 0.45 * over[m] + 0.55 * np.array(palette[e["class"]])
            tiles.append(np.concatenate([img, over.astype(np.uint8)], axis=0))
    rows = [np.concatenate(tiles[i : i + columns], axis=1) for i in range(0, count, columns)]
    return np.concatenate(rows, axis=0)


if __name__ == "__main__":
    Image.fromarray(samples_strip()).save(ROOT / "docs" / "samples.png", optimize=True)
    # A 256-colour palette keeps the 1536x2048 sheet under 1 MB as PNG.
    sheet = Image.fromarray(contact_sheet()).quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    sheet.save(ROOT / "docs" / "synth_contact_sheet.png", optimize=True)
    print("wrote docs/samples.png, docs/synth_contact_sheet.png")
