"""Regenerate the README's figures from the samples.

    python docs/make_figures.py        # writes docs/samples.png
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


if __name__ == "__main__":
    Image.fromarray(samples_strip()).save(ROOT / "docs" / "samples.png", optimize=True)
    print("wrote docs/samples.png")
