"""Render a part graph through a camera: figures, overlays and silhouettes.

The meshes come from :func:`autosweep_cad.graph.tube.mesh_part`, the same tessellation the STL
holds, so what is drawn is what is exported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autosweep_cad.graph import Camera, PartGraph
from autosweep_cad.graph.camera import Intrinsics, world_to_camera
from autosweep_cad.graph.tube import mesh_part
from recognition.raster import Raster, rasterize
from recognition.synth.shading import Light, linear_to_srgb, pixel_normals, shade, srgb_to_linear

__all__ = ["SceneMesh", "frame_camera", "graph_mesh", "render_graph"]

DEFAULT_COLOR = "#B4B4B4"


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


def frame_camera(
    graph: PartGraph,
    *,
    width: int,
    height: int,
    vfov_deg: float = 35.0,
    elevation_deg: float = 25.0,
    azimuth_deg: float = -60.0,
    margin: float = 1.15,
) -> Camera:
    """A camera that frames the whole model (for figures)."""
    v = graph_mesh(graph).vertices
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    radius = float(np.linalg.norm(v - centre, axis=1).max())
    half = math.radians(min(vfov_deg, vfov_deg * width / height) / 2)
    dist = margin * radius / math.sin(half)
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    eye = centre + dist * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return Camera.look_at(tuple(eye), tuple(centre), width=width, height=height, vfov_deg=vfov_deg)


def _rasterize_graph(graph: PartGraph, camera: Camera, supersample: int = 1) -> tuple[SceneMesh, np.ndarray, Raster]:
    scene = graph_mesh(graph)
    k = Intrinsics.of(camera).scaled(supersample)
    vc = world_to_camera(scene.vertices, camera.world_from_camera)
    return scene, vc, rasterize(vc, scene.faces, k)


def render_graph(
    graph: PartGraph, camera: Camera | None = None, *, background=(1.0, 1.0, 1.0), supersample: int = 2
) -> np.ndarray:
    """sRGB image (H, W, 3) uint8 of the model in its part colours, two lights."""
    camera = camera or graph.camera
    if camera is None:
        raise ValueError("the graph has no camera; pass one (see frame_camera)")
    scene, vc, r = _rasterize_graph(graph, camera, supersample)
    hit = r.hit
    normals = pixel_normals(r, vc, scene.faces)[hit]
    h, w = r.face.shape
    k = Intrinsics.of(camera).scaled(supersample)
    jj, ii = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays = np.stack([(jj - k.cx) / k.fx, (ii - k.cy) / k.fy, np.ones_like(jj)], -1)[hit]
    view = -rays / np.linalg.norm(rays, axis=1, keepdims=True)
    colors = [p.color or DEFAULT_COLOR for p in graph.parts]
    table = srgb_to_linear(np.array([[int(c[i : i + 2], 16) / 255 for i in (1, 3, 5)] for c in colors]))
    part = scene.part_of_face[r.face[hit]]
    n = hit.sum()
    lights = [Light((0.4, 0.7, 0.6), intensity=0.85), Light((-0.6, 0.2, 0.8), intensity=0.35)]
    rgb = shade(normals, view, table[part], np.full(n, 0.25), np.full(n, 40.0), np.zeros(n), lights, ambient=0.22)
    img = np.empty((h, w, 3))
    img[:] = srgb_to_linear(np.asarray(background, dtype=float))
    img[hit] = rgb
    img = linear_to_srgb(img)
    if supersample > 1:
        img = img.reshape(h // supersample, supersample, w // supersample, supersample, 3).mean(axis=(1, 3))
    return np.round(img * 255).astype(np.uint8)


def model_silhouette(graph: PartGraph, camera: Camera | None = None) -> np.ndarray:
    """(H, W) bool: where the model covers the image through ``camera`` (default: its own)."""
    camera = camera or graph.camera
    if camera is None:
        raise ValueError("the graph has no camera")
    _, _, r = _rasterize_graph(graph, camera)
    return r.hit


def overlay(photo: np.ndarray, graph: PartGraph, masks: list[tuple[str, np.ndarray]]) -> np.ndarray:
    """The photo with the masks tinted over it and the model's outline drawn in.

    ``masks`` : (class name, (H, W) bool) pairs. Bodies are tinted red (cylinders) or blue
    (cuboids), profiles yellow; the model's silhouette outline is green.
    """
    from scipy.ndimage import binary_dilation

    tint = {
        "cylinder_body": (230, 60, 50),
        "cuboid_body": (50, 120, 235),
        "cylinder_profile": (250, 220, 0),
        "cuboid_profile": (0, 230, 200),
    }
    out = photo.astype(float).copy()
    for cls, m in sorted(masks, key=lambda x: x[0].endswith("profile")):
        out[m] = 0.6 * out[m] + 0.4 * np.array(tint.get(cls, (255, 255, 255)))
    sil = model_silhouette(graph)
    width = max(1, round(max(photo.shape[:2]) / 400))
    edge = binary_dilation(sil, iterations=width) ^ sil  # a ring just outside the silhouette
    out[edge] = (40, 255, 60)
    return np.round(out).astype(np.uint8)
