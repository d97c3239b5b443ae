"""Photo texture (autosweep_cad.files.texture): model.glb carries UVs into the photo, the visible
side maps to its own projection and the hidden side to the same part's visible side."""

from __future__ import annotations

import numpy as np
import pytest

from autosweep_cad.files.export import Format, mesh_model, write_into
from autosweep_cad.files.texture import densify, depth_buffer, project, project_photo
from autosweep_cad.graph import load_graph
from autosweep_cad.solids.build import build_model
from tests.helpers import ROOT

MUG = ROOT / "samples" / "mug.json"


@pytest.fixture(scope="module")
def mug():  # here, the sample mug built and textured from a coded photo
    g = load_graph(MUG)
    model = build_model(g)
    cam = g.camera
    yy, xx = np.mgrid[0 : cam.height, 0 : cam.width]
    # The photo encodes its own pixel position: red = column, green = row.
    photo = np.stack([xx * 255 // (cam.width - 1), yy * 255 // (cam.height - 1), np.full_like(xx, 60)], -1).astype(
        np.uint8
    )
    return g, model, photo


def test_glb_loads_with_uvs_named_nodes_and_the_photo(mug, tmp_path):
    trimesh = pytest.importorskip("trimesh")
    g, model, photo = mug
    write_into(model, tmp_path, [Format.GLB], photo=photo)
    scene = trimesh.load(tmp_path / "model.glb", process=False)
    assert sorted(scene.graph.nodes_geometry) == sorted(g.names)
    for name in g.names:
        geom = scene.geometry[name]
        uv = geom.visual.uv
        assert uv is not None and uv.shape == (len(geom.vertices), 2)
        assert uv.min() >= 0 and uv.max() <= 1
        image = geom.visual.material.baseColorTexture
        assert image.size == (photo.shape[1], photo.shape[0])
        assert geom.is_watertight
    # Without a photo the GLB stays plain: colours, no texture coordinates.
    (tmp_path / "plain").mkdir()
    write_into(model, tmp_path / "plain", [Format.GLB])
    plain = trimesh.load(tmp_path / "plain" / "model.glb", process=False)
    assert all(getattr(gm.visual, "uv", None) is None for gm in plain.geometry.values())


def test_visible_vertices_map_to_their_own_pixel(mug):
    g, model, photo = mug
    cam = g.camera
    textures = project_photo(g, mesh_model(model), photo)
    for tex in textures:
        seen = tex.visible
        assert 0.3 < seen.mean() < 0.7  # about the half that faces the camera
        xy, _ = project(cam, tex.vertices[seen])
        uvpx = np.column_stack([tex.uv[seen, 0] * cam.width, (1 - tex.uv[seen, 1]) * cam.height])
        assert np.abs(uvpx - xy).max() < 1e-6
        # and the photo at that UV is what the camera saw there (the encoding round-trips)
        col = np.clip((tex.uv[seen, 0] * cam.width).astype(int), 0, cam.width - 1)
        assert np.abs(photo[0, col, 0].astype(int) - col * 255 // (cam.width - 1)).max() == 0


def test_hidden_side_takes_the_same_parts_visible_side(mug):
    g, model, photo = mug
    cam = g.camera
    meshes = [(n, densify(m)) for n, m in mesh_model(model)]
    all_depth = depth_buffer(cam, [m for _, m in meshes])
    textures = project_photo(g, mesh_model(model), photo)
    for (name, mesh), tex in zip(meshes, textures):
        own = depth_buffer(cam, [mesh])
        # (the handle's ends are buried in the body wall: nothing of theirs is visible)
        buried = (np.hypot(tex.vertices[:, 0], tex.vertices[:, 1]) < 40.0) & (name != "body_0")
        hidden = ~tex.visible & ~buried
        col = np.clip((tex.uv[hidden, 0] * cam.width).astype(int), 0, cam.width - 1)
        row = np.clip(((1 - tex.uv[hidden, 1]) * cam.height).astype(int), 0, cam.height - 1)
        on_self = np.isfinite(own[row, col]) & (own[row, col] <= all_depth[row, col] + 0.5)
        # near silhouettes and occlusion edges a few land just off: 95% land on the part itself
        assert on_self.mean() > 0.95, name
    assert (~textures[0].visible).mean() > 0.3, "the body's back half is mirrored, not seen"
