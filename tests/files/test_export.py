"""Exported files read back by independent readers: OCP/cadquery/gmsh (STEP),
trimesh (STL, GLB), lib3mf (3MF) and, when installed, PrusaSlicer."""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest

from autosweep_cad.files.export import write_outputs
from autosweep_cad.graph import load_graph
from autosweep_cad.solids.build import build_model, srgb_hex_to_linear
from tests.helpers import SAMPLES, read_step_parts

# A mesh of the exact solid loses at most this share of volume to chordal deflection.
MESH_VOLUME_RTOL = 0.01


@pytest.fixture(scope="module", params=SAMPLES, ids=lambda p: p.stem)
def exported(request, tmp_path_factory):
    g = load_graph(request.param)
    model = build_model(g)
    out = tmp_path_factory.mktemp(request.param.stem)
    write_outputs(model, out)
    return g, model, out


def test_all_files_written(exported):
    _, _, out = exported
    assert sorted(p.name for p in out.iterdir()) == [
        "model.3mf",
        "model.glb",
        "model.step",
        "model.stl",
        "model_build123d.py",
        "model_cadquery.py",
        "parts.json",
    ]


def test_step_reads_back_with_one_valid_named_solid_per_part(exported):
    from build123d import Solid

    g, model, out = exported
    parts = read_step_parts(out / "model.step")
    assert sorted(parts) == sorted(g.names)
    for bp in model.parts:
        solid = Solid(parts[bp.name])
        assert solid.is_valid
        assert solid.volume == pytest.approx(bp.solid.volume, rel=1e-6)


def test_step_reads_back_in_cadquery(exported):
    cq = pytest.importorskip("cadquery")
    g, model, out = exported
    shape = cq.importers.importStep(str(out / "model.step"))
    solids = shape.solids().vals()
    assert len(solids) == len(g.parts)
    assert sum(s.Volume() for s in solids) == pytest.approx(sum(bp.solid.volume for bp in model.parts), rel=1e-6)


def test_step_names_in_gmsh(exported):
    gmsh = pytest.importorskip("gmsh")
    g, _, out = exported
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("Geometry.OCCImportLabels", 1)
        gmsh.model.occ.importShapes(str(out / "model.step"))
        gmsh.model.occ.synchronize()
        names = {gmsh.model.getEntityName(3, tag).split("/")[-1] for _, tag in gmsh.model.getEntities(3)}
    finally:
        gmsh.finalize()
    assert names == set(g.names)


def test_step_carries_part_colours(exported):
    # build123d writes the sRGB form of its linear colours; the graph's #rrggbb is sRGB,
    # so the file must hold exactly the graph's colours.
    g, _, out = exported
    written = set()
    for line in (out / "model.step").read_text().splitlines():
        if "COLOUR_RGB" in line:
            rgb = line.split("(", 1)[1].rstrip(");").split(",")[1:]
            written.add(tuple(round(float(v) * 255) for v in rgb))
    wanted = {tuple(int(p.color[i : i + 2], 16) for i in (1, 3, 5)) for p in g.parts if p.color}
    assert wanted and wanted <= written
    assert srgb_hex_to_linear("#FFFFFF") == pytest.approx((1, 1, 1))


def test_stl_is_watertight_and_matches_the_solids(exported):
    trimesh = pytest.importorskip("trimesh")
    g, model, out = exported
    mesh = trimesh.load(out / "model.stl")
    assert mesh.is_watertight and mesh.is_winding_consistent
    shells = mesh.split(only_watertight=True)
    assert len(shells) == len(g.parts)
    assert mesh.volume == pytest.approx(sum(bp.solid.volume for bp in model.parts), rel=MESH_VOLUME_RTOL)
    bb = np.array(tuple(model.compound().bounding_box().size))
    assert mesh.extents == pytest.approx(bb, rel=1e-3)


def test_3mf_is_one_object_with_named_parts(exported):
    g, model, out = exported
    import lib3mf

    wrapper = lib3mf.get_wrapper()
    m = wrapper.CreateModel()
    m.QueryReader("3mf").ReadFromFile(str(out / "model.3mf"))
    objects = m.GetObjects()
    found = []
    while objects.MoveNext():
        found.append(objects.GetCurrentObject())
    assert len(found) == 1, "one printable object, so slicers keep the parts' placement"
    obj = found[0]
    assert obj.GetName() == g.name
    mesh = m.GetMeshObjectByID(obj.GetResourceID())
    group = m.GetBaseMaterialGroupByID(1)
    names = [group.GetName(group.GetAllPropertyIDs()[k]) for k in range(group.GetCount())]
    assert names == list(g.names)
    assert mesh.GetTriangleCount() > 0
    # PrusaSlicer's volume table names the same parts, in order.
    with zipfile.ZipFile(out / "model.3mf") as zf:
        cfg = ElementTree.fromstring(zf.read("Metadata/Slic3r_PE_model.config"))
    vol_names = [v.find("metadata[@key='name']").get("value") for v in cfg.iter("volume")]
    assert vol_names == list(g.names)
    last = [int(v.get("lastid")) for v in cfg.iter("volume")][-1]
    assert last == mesh.GetTriangleCount() - 1


def test_glb_has_named_nodes(exported):
    trimesh = pytest.importorskip("trimesh")
    g, _, out = exported
    scene = trimesh.load(out / "model.glb")
    assert sorted(scene.graph.nodes_geometry) == sorted(g.names)


def test_parts_json_is_the_normalized_graph(exported):
    g, _, out = exported
    assert load_graph(out / "parts.json") == g
    assert json.loads((out / "parts.json").read_text())["schema"] == "autosweep.partgraph/1"


@pytest.mark.skipif(shutil.which("prusa-slicer") is None, reason="PrusaSlicer not installed")
def test_prusaslicer_accepts_stl_and_slices_3mf(exported, tmp_path):
    g, _, out = exported
    info = subprocess.run(
        ["prusa-slicer", "--info", str(out / "model.stl")], capture_output=True, text=True, timeout=120
    )
    assert "manifold = yes" in info.stdout
    info3 = subprocess.run(
        ["prusa-slicer", "--info", str(out / "model.3mf")], capture_output=True, text=True, timeout=120
    )
    # One object (one [model.3mf] block) made of as many parts as the graph has.
    assert info3.stdout.count("[model.3mf]") == 1
    assert f"number_of_parts =  {len(g.parts)}" in info3.stdout
    gcode = tmp_path / "model.gcode"
    res = subprocess.run(
        [
            "prusa-slicer",
            "--export-gcode",
            "--layer-height",
            "0.3",
            "--bed-shape",
            "0x0,400x0,400x400,0x400",
            "-o",
            str(gcode),
            str(out / "model.3mf"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-500:]
    assert gcode.stat().st_size > 1000
