"""Print preparation (autosweep_cad.solids.printing, `autosweep print`): one watertight solid on
the bed, a hollow mug open at the top, the thin-wall report, parts that do not touch printed as
separate objects side by side, and PrusaSlicer's verdict."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from autosweep_cad.cli import main
from autosweep_cad.graph import load_graph
from autosweep_cad.solids.printing import MIN_CONTACT_MM2, PrintOptions, make_print, prepare_print
from tests.helpers import ROOT, SAMPLES, cylinder, graph

MUG = ROOT / "samples" / "mug.json"
#: A synthetic mug scene (recognition.synth) whose automatic result is printed: when this
#: was written its handle came out loose, two objects (the print used to crash on that).
SCENE_SEED = 1


def read_stl(path):
    data = path.read_bytes()
    n = int.from_bytes(data[80:84], "little")
    rec = np.frombuffer(data[84:], dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")], count=n)
    return rec["v"].astype(float)


def prusa_info(path):
    exe = shutil.which("prusa-slicer")
    if exe is None:
        pytest.skip("PrusaSlicer is not installed")
    proc = subprocess.run([exe, "--info", str(path)], capture_output=True, text=True, timeout=300)
    info = {}
    for line in proc.stdout.splitlines():
        key, sep, value = line.partition("=")
        if sep:
            info[key.strip()] = value.strip()
    return info


def prusa_slice(path, out, *extra):
    exe = shutil.which("prusa-slicer")
    if exe is None:
        pytest.skip("PrusaSlicer is not installed")
    proc = subprocess.run(
        [exe, "--export-gcode", *extra, "-o", str(out), str(path)], capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    text = out.read_text()
    assert text.count("\nG1 ") > 100, "G-code with extrusion moves"
    return text


@pytest.fixture(scope="module", params=SAMPLES, ids=lambda p: p.stem)
def printed(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param.stem)
    report = prepare_print(load_graph(request.param), out)
    return load_graph(request.param), report, out


@pytest.fixture(scope="module")
def hollow_mug(tmp_path_factory):
    out = tmp_path_factory.mktemp("hollow")
    return prepare_print(load_graph(MUG), out, PrintOptions(shell_mm=2.0)), out


def test_print_is_one_watertight_solid_on_the_bed(printed):
    g, report, out = printed
    assert sorted(p.name for p in out.iterdir()) == ["print.3mf", "print.json", "print.stl"]
    tris = read_stl(out / "print.stl")
    assert tris[:, :, 2].min() == pytest.approx(0.0, abs=1e-4)  # standing on the bed
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    assert (lo[:2] + hi[:2]) / 2 == pytest.approx([0, 0], abs=0.05)  # centred on the bed
    assert report.bodies == 1
    assert report.contact_mm2 >= MIN_CONTACT_MM2
    info = prusa_info(out / "print.stl")
    assert info["manifold"] == "yes"
    assert int(info["number_of_parts"]) == 1
    assert float(info["volume"]) == pytest.approx(report.volume_mm3, rel=0.01)
    assert json.loads((out / "print.json").read_text())["volume_mm3"] == pytest.approx(report.volume_mm3)


def test_print_3mf_is_one_object_with_named_parts(printed, tmp_path):
    g, report, out = printed
    with zipfile.ZipFile(out / "print.3mf") as zf:
        model = zf.read("3D/3dmodel.model").decode()
        config = zf.read("Metadata/Slic3r_PE_model.config").decode()
    assert model.count("<object ") == 1
    for name in g.names:
        assert f'value="{name}"' in config
    # Sliced at 30% so that five samples fit the test's time on a two-core machine.
    prusa_slice(out / "print.3mf", tmp_path / "p.gcode", "--scale", "30%")


def test_hollow_mug_is_open_at_the_top(hollow_mug, tmp_path):
    report, out = hollow_mug
    assert report.opened == "body_0"
    assert "body_0" in report.hollowed and "handle_0" in report.left_solid  # 5.5 mm < 3 walls
    tris = read_stl(out / "print.stl")
    centroid = tris.mean(axis=1)
    axis_x = tris[:, :, 0].min() + 40.0  # the print is centred on its footprint, handle included
    r = np.hypot(centroid[:, 0] - axis_x, centroid[:, 1])
    # No surface covers the mouth: nothing inside the rim above the floor but the inner wall.
    lid = (tris[:, :, 2].min(axis=1) > 95 - 1e-3) & (r < 38 - 0.5)
    assert not lid.any()
    inside = (r < 38 - 0.5) & (centroid[:, 2] > 2.0 + 1e-3)
    assert not inside.any(), "the handle's buried ends are hollowed away: a smooth inside"
    floor = (np.abs(tris[:, :, 2] - 2.0).max(axis=1) < 1e-3) & (r < 37)
    assert floor.any(), "the inside floor is 2 mm above the bed"
    # body: outer cylinder minus a 38 mm cavity from z = 2 up, plus the handle outside the body
    body = math.pi * 40**2 * 95 - math.pi * 38**2 * 93
    assert body < report.volume_mm3 < body + 12000
    info = prusa_info(out / "print.stl")
    assert info["manifold"] == "yes" and int(info["number_of_parts"]) == 1
    prusa_slice(out / "print.3mf", tmp_path / "mug.gcode")


def test_thin_features_are_reported_with_where():
    g = graph(
        cylinder("base_0", radius=20, points=((0, 0, 0), (0, 0, 10))),
        cylinder("pin_0", radius=0.3, points=((0, 0, 8), (0, 0, 30)), parent="base_0"),
    )
    _, _, report = make_print(g, PrintOptions(min_wall_mm=0.8))
    assert len(report.thin) == 1
    assert report.thin[0].startswith("pin_0: 0.6 mm thick at 0% of its length (x=0.0, y=0.0, z=8.0 mm)")
    _, _, report = make_print(g, PrintOptions(min_wall_mm=0.5))
    assert report.thin == []


def test_base_auto_cuts_a_lying_cylinder_flat():
    g = graph(cylinder(radius=10, points=((0, 0, 10), (60, 0, 10))))
    _, _, none = make_print(g, PrintOptions(base="none"))
    assert none.contact_mm2 < MIN_CONTACT_MM2 and none.base_cut_mm == 0
    fused, _, auto = make_print(g, PrintOptions(base="auto"))
    assert auto.contact_mm2 >= MIN_CONTACT_MM2
    assert 0 < auto.base_cut_mm < 0.1 * 20
    assert fused.bounding_box().min.Z == pytest.approx(0.0, abs=1e-6)
    assert auto.size_mm[2] == pytest.approx(20 - auto.base_cut_mm, abs=1e-3)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--shell", "0"], "error: --shell: must be a wall thickness in mm > 0 (got 0.0)\n"),
        (["--min-wall", "-1"], "error: --min-wall: must be a thickness in mm >= 0 (got -1.0)\n"),
    ],
)
def test_cli_bad_print_option_exits_2_and_writes_nothing(tmp_path, capsys, argv, message):
    code = main(["print", str(MUG), "-o", str(tmp_path / "o"), *argv])
    assert code == 2
    assert capsys.readouterr().err == message
    assert list(tmp_path.iterdir()) == []


def test_cli_print_reports(tmp_path, capsys):
    g = graph(
        cylinder("base_0", radius=20, points=((0, 0, 0), (0, 0, 10))),
        cylinder("pin_0", radius=0.3, points=((0, 0, 8), (0, 0, 30)), parent="base_0"),
    )
    (tmp_path / "g.json").write_text(g.to_json())
    code = main(["print", str(tmp_path / "g.json"), "-o", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 0
    assert "warning: pin_0: 0.6 mm thick" in err
    assert "for printing: 40.0 x 40.0 x 30.0 mm" in out


# --------------------------------------------------------------------------- parts that do not touch


def _objects_of(path):
    """{object name: (volume names, (n, 3) vertices)} of a 3MF written by write_3mf."""
    import xml.etree.ElementTree as ET

    ns = {"m": "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"}
    with zipfile.ZipFile(path) as zf:
        model = ET.fromstring(zf.read("3D/3dmodel.model"))
        config = ET.fromstring(zf.read("Metadata/Slic3r_PE_model.config"))
    names = {
        o.get("id"): [m.get("value") for v in o.iter("volume") for m in v if m.get("key") == "name"]
        for o in config.iter("object")
    }
    out = {}
    for o in model.iter(f"{{{ns['m']}}}object"):
        vertices = np.array([[float(v.get(c)) for c in "xyz"] for v in o.iter(f"{{{ns['m']}}}vertex")])
        out[o.get("name")] = (names[o.get("id")], vertices)
    assert [i.get("objectid") for i in model.iter(f"{{{ns['m']}}}item")] == list(names)
    return out


@pytest.fixture(scope="module")
def loose(tmp_path_factory):
    """A disc and a post floating above it: two parts that do not touch."""
    g = graph(
        cylinder("base_0", radius=20, points=((0, 0, 0), (0, 0, 10))),
        cylinder("post_0", radius=5, points=((0, 0, 30), (0, 0, 60))),
    )
    out = tmp_path_factory.mktemp("loose")
    return g, prepare_print(g, out), out


def test_parts_that_do_not_touch_print_as_separate_objects(loose, tmp_path):
    g, report, out = loose
    assert report.objects == [["base_0"], ["post_0"]]  # largest first
    assert report.bodies == 2
    assert "2 separate objects (parts that do not touch): base_0 | post_0" in report.summary()
    assert json.loads((out / "print.json").read_text())["objects"] == [["base_0"], ["post_0"]]
    assert report.volume_mm3 == pytest.approx(math.pi * (20**2 * 10 + 5**2 * 30), rel=0.01)
    objects = _objects_of(out / "print.3mf")
    assert [names for names, _ in objects.values()] == [["base_0"], ["post_0"]]
    (base_lo, base_hi), (post_lo, post_hi) = [(v.min(0), v.max(0)) for _, v in objects.values()]
    assert base_lo[2] == pytest.approx(0, abs=1e-4) and post_lo[2] == pytest.approx(0, abs=1e-4)  # both on the bed
    assert base_hi[2] == pytest.approx(10, abs=1e-3) and post_hi[2] == pytest.approx(30, abs=1e-3)
    assert base_hi[0] + 4 < post_lo[0], "side by side along x, a gap apart"
    assert (base_lo[1] + base_hi[1]) / 2 == pytest.approx(0, abs=0.05) == (post_lo[1] + post_hi[1]) / 2
    assert (base_lo[0] + post_hi[0]) / 2 == pytest.approx(0, abs=0.05)  # the row centred on the bed
    tris = read_stl(out / "print.stl")
    assert tris[:, :, 2].min() == pytest.approx(0.0, abs=1e-4)
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    assert lo[0] == pytest.approx(base_lo[0], abs=0.05) and hi[0] == pytest.approx(post_hi[0], abs=0.05)
    info = prusa_info(out / "print.stl")
    assert info["manifold"] == "yes"
    assert float(info["volume"]) == pytest.approx(report.volume_mm3, rel=0.01)
    assert prusa_info(out / "print.3mf")["manifold"] == "yes"
    prusa_slice(out / "print.3mf", tmp_path / "loose.gcode")


def test_loose_parts_are_reported_where_they_are_printed(loose):
    g, _, _ = loose
    _, _, report = make_print(g, PrintOptions(min_wall_mm=12))
    post = next(t for t in report.thin if t.startswith("post_0"))
    assert "z=0.0 mm" in post, "the post's place in the print, on the bed"


def test_a_shell_too_thick_to_hollow_anything_warns(tmp_path, capsys):
    code = main(["print", str(MUG), "-o", str(tmp_path / "o"), "--shell", "50"])
    out, err = capsys.readouterr()
    assert code == 0
    assert "warning: shell: the 50 mm wall hollows no part" in err
    report = json.loads((tmp_path / "o" / "print.json").read_text())
    assert report["hollowed"] == [] and report["left_solid"] == ["body_0", "handle_0"]
    assert any(t.startswith("shell: the 50 mm wall hollows no part") for t in report["thin"])


def test_the_automatic_result_of_a_mug_scene_prints(tmp_path):
    from recognition.synth.engine import SynthConfig, write_scene

    write_scene(SynthConfig(count=1, seed=SCENE_SEED, size=256, families=("mug",), clutter=False), 0, tmp_path)
    scene = tmp_path / "scene_000000"
    out = tmp_path / "out"
    argv = ["run", str(scene / "image.jpg"), "--masks", str(scene / "masks"), "-o", str(out), "--print", "-q"]
    assert main(argv) == 0
    assert prusa_info(out / "print" / "print.3mf")["manifold"] == "yes"
    prusa_slice(out / "print" / "print.3mf", tmp_path / "scene.gcode", "--scale", "30%")
