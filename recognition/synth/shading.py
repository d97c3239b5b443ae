"""Shading of a rasterized scene: normals, lights and materials -> linear RGB.

Per-pixel normals interpolate per-corner normals: at each corner of a triangle, the
average of the normals of the triangles around that vertex that lie within
``CREASE_DEG`` of this one. Smooth surfaces shade smoothly, and creases (the rim of a
cap, the edges of a box) stay sharp.

The reflectance model is Lambert plus Blinn-Phong with a Schlick-like metallic tint: a
small, fast model that still gives the diffuse / glossy / metallic looks the data
engine randomizes over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recognition.raster import Raster

__all__ = ["Light", "Material", "corner_normals", "face_normals", "pixel_normals", "shade"]

CREASE_DEG = 35.0


@dataclass(frozen=True)
class Light:
    """A directional light: ``direction`` points from the light towards the scene (camera frame)."""

    direction: tuple[float, float, float]
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0


@dataclass(frozen=True)
class Material:
    """Linear-RGB ``albedo``; ``specular`` 0..1; ``shininess`` Blinn-Phong exponent; ``metallic`` 0..1."""

    albedo: tuple[float, float, float]
    specular: float = 0.2
    shininess: float = 32.0
    metallic: float = 0.0


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (m, 3) of triangles ``faces`` (m, 3) over ``vertices`` (n, 3)."""
    t = vertices[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def corner_normals(vertices: np.ndarray, faces: np.ndarray, crease_deg: float = CREASE_DEG) -> np.ndarray:
    """Unit normals (m, 3, 3) at each triangle corner, smoothed up to the crease angle."""
    t = vertices[faces]
    weighted = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])  # length = 2 x area
    unit = weighted / np.maximum(np.linalg.norm(weighted, axis=1, keepdims=True), 1e-300)
    m = len(faces)
    inc_v = faces.ravel()
    inc_f = np.repeat(np.arange(m), 3)
    order = np.argsort(inc_v, kind="stable")
    v_sorted, f_sorted = inc_v[order], inc_f[order]
    starts = np.flatnonzero(np.concatenate([[True], v_sorted[1:] != v_sorted[:-1]]))
    deg = np.diff(np.append(starts, len(v_sorted)))
    # Every ordered pair (i, j) of incidences at the same vertex.
    group_start = np.repeat(starts, deg)  # per incidence (sorted order)
    group_deg = np.repeat(deg, deg)
    i = np.repeat(np.arange(len(v_sorted)), group_deg)
    j = np.repeat(group_start, group_deg) + (np.arange(len(i)) - np.repeat(np.cumsum(group_deg) - group_deg, group_deg))
    fi, fj = f_sorted[i], f_sorted[j]
    same_side = np.einsum("pj,pj->p", unit[fi], unit[fj]) > np.cos(np.radians(crease_deg))
    acc = np.zeros((len(v_sorted), 3))
    np.add.at(acc, i[same_side], weighted[fj[same_side]])
    acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-300)
    out = np.empty((m * 3, 3))
    out[order] = acc
    return out.reshape(m, 3, 3)


def pixel_normals(raster: Raster, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (H, W, 3) in the frame of ``vertices``; zeros where nothing was hit."""
    hit = raster.hit
    out = np.zeros(raster.face.shape + (3,))
    cn = corner_normals(vertices, faces)[raster.face[hit]]  # (p, 3, 3)
    n = np.einsum("pk,pkj->pj", raster.bary[hit], cn)
    out[hit] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return out


def shade(
    normals: np.ndarray,
    view_dirs: np.ndarray,
    albedo: np.ndarray,
    specular: np.ndarray,
    shininess: np.ndarray,
    metallic: np.ndarray,
    lights: list[Light],
    ambient: float = 0.25,
    shadow: np.ndarray | None = None,
) -> np.ndarray:
    """Linear RGB (p, 3) for p shaded points.

    ``normals``, ``view_dirs`` (towards the camera) : (p, 3) unit; ``albedo`` : (p, 3);
    ``specular``, ``shininess``, ``metallic`` : (p,); ``shadow`` : (p, len(lights)) in
    0..1, the share of each light that reaches the point (1 = lit).
    """
    rgb = ambient * albedo
    spec_color = (1 - metallic)[:, None] * 1.0 + metallic[:, None] * albedo
    diffuse_w = (1 - 0.85 * metallic)[:, None]
    for i, light in enumerate(lights):
        to_light = -np.asarray(light.direction, dtype=float)
        to_light /= np.linalg.norm(to_light)
        ndl = np.clip(normals @ to_light, 0.0, None)
        half = view_dirs + to_light
        half /= np.maximum(np.linalg.norm(half, axis=1, keepdims=True), 1e-300)
        ndh = np.clip(np.einsum("pj,pj->p", normals, half), 0.0, None)
        spec = specular * ndh**shininess * (ndl > 0)
        lit = 1.0 if shadow is None else shadow[:, i]
        color = np.asarray(light.color) * light.intensity
        rgb = rgb + (lit * ndl)[:, None] * diffuse_w * albedo * color + (lit * spec)[:, None] * spec_color * color
    return rgb


def linear_to_srgb(rgb: np.ndarray) -> np.ndarray:
    """Linear RGB 0..1 -> sRGB 0..1 (the standard piecewise curve)."""
    rgb = np.clip(rgb, 0.0, 1.0)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    rgb = np.clip(rgb, 0.0, 1.0)
    return np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
