"""The `autosweep` command: outputs, exit codes, one-line errors, atomic writes."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from autosweep_cad import __version__
from autosweep_cad.cli import main
from autosweep_cad.graph import CurveKind
from tests.helpers import ROOT, arc_points, cylinder

MUG = ROOT / "samples" / "mug.json"


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert __version__ in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "autosweep build samples/mug.json -o out/mug" in text
    assert "exit status" in text


def test_build_writes_every_file(tmp_path, capsys):
    code, out, err = run(["build", MUG, "-o", tmp_path / "mug"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "mug").iterdir()) == [
        "model.3mf",
        "model.glb",
        "model.step",
        "model.stl",
        "model_build123d.py",
        "model_cadquery.py",
        "parts.json",
        "preview.png",
    ]
    assert "built 2 part(s)" in out
    assert [p.name for p in tmp_path.iterdir()] == ["mug"], "no staging folder left behind"


def test_build_formats_subset(tmp_path, capsys):
    code, _, err = run(["build", MUG, "-o", tmp_path / "o", "--formats", "step,json", "-q"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["model.step", "parts.json"]


def test_unknown_format_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["build", str(MUG), "-o", str(tmp_path / "o"), "--formats", "obj"])
    assert info.value.code == 2
    assert "unknown format 'obj'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _doc():
    return json.loads(MUG.read_text())


def _set(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


BAD = {
    "malformed": ('{"schema": "autosweep.partgraph/1", "parts": [', "not valid JSON (line 1"),
    "missing_field": (
        _set(_doc(), ["parts", 0], {k: v for k, v in _doc()["parts"][0].items() if k != "scales"}),
        "body_0: missing field 'scales'",
    ),
    "unknown_kind": (_set(_doc(), ["parts", 0, "kind"], "torus"), "body_0.kind: must be one of cylinder, cuboid"),
    "nan": (
        json.dumps(_set(_doc(), ["parts", 0, "profile", "radius"], 1.5)).replace("1.5", "NaN"),
        "body_0.profile.radius: must be a finite number",
    ),
    "inf": (
        json.dumps(_set(_doc(), ["parts", 1, "scales", 0], 1.5)).replace("1.5", "1e999"),
        "handle_0.scales[0]: must be a finite number",
    ),
    "zero_radius": (_set(_doc(), ["parts", 0, "profile", "radius"], 0), "body_0.profile.radius: must be > 0 (got 0)"),
    "negative_scale": (_set(_doc(), ["parts", 1, "scales", 1], -1), "handle_0.scales[1]: must be > 0 (got -1)"),
    "one_point": (
        _set(_doc(), ["parts", 0, "trajectory", "points"], [[0, 0, 0]]),
        "body_0.trajectory.points: needs at least 2 items (got 1)",
    ),
    "duplicate_name": (_set(_doc(), ["parts", 1, "name"], "body_0"), "body_0.name: duplicate part name"),
    "dotdot_name": (_set(_doc(), ["parts", 1, "name"], "../x"), 'parts[1].name: not a safe name (got "../x")'),
    "empty_name": (_set(_doc(), ["parts", 1, "name"], ""), "parts[1].name: not a safe name"),
    "space_name": (_set(_doc(), ["parts", 1, "name"], "my handle"), "parts[1].name: not a safe name"),
    "self_intersecting": (
        _set(
            _doc(),
            ["parts", 1],
            cylinder("handle_0", radius=15, points=arc_points(10, 90), curve=CurveKind.SPLINE).to_dict(),
        ),
        "handle_0.trajectory: bends to a radius",
    ),
    "wrong_schema": (_set(_doc(), ["schema"], "autosweep.partgraph/9"), "schema: must be one of autosweep.partgraph/1"),
    "not_an_object": ("[]", "graph: must be a JSON object"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_exit_2_nothing_written(case, tmp_path, capsys):
    content, expected = BAD[case]
    src = tmp_path / "in.json"
    src.write_text(content if isinstance(content, str) else json.dumps(content))
    out = tmp_path / "out"
    code, stdout, err = run(["build", src, "-o", out], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert expected in lines[0]
    assert "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.json"]


def test_missing_graph_file(tmp_path, capsys):
    code, _, err = run(["build", tmp_path / "nope.json", "-o", tmp_path / "o"], capsys)
    assert code == 2 and err.strip().endswith("nope.json: no such file")


def test_output_path_that_is_a_file(tmp_path, capsys):
    (tmp_path / "o").write_text("keep me")
    code, _, err = run(["build", MUG, "-o", tmp_path / "o"], capsys)
    assert code == 2 and "exists and is not a directory" in err
    assert (tmp_path / "o").read_text() == "keep me"


def test_failed_run_never_replaces_a_good_output(tmp_path, capsys, monkeypatch):
    out = tmp_path / "mug"
    assert run(["build", MUG, "-o", out], capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "notes.txt").write_text("mine")

    # A kernel failure halfway through the export (after STEP and STL were staged).
    import autosweep_cad.files.export as export

    def broken(*args, **kwargs):
        raise export.ExportError("model.3mf", "disk on fire")

    monkeypatch.setattr(export, "write_3mf", broken)
    code, _, err = run(["build", MUG, "-o", out], capsys)
    assert code == 1 and err.strip() == "error: model.3mf: disk on fire"
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.name != "notes.txt"}
    assert after == before
    assert (out / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mug"], "staging folder removed"


def test_rebuild_replaces_files_in_place(tmp_path, capsys):
    out = tmp_path / "o"
    assert run(["build", MUG, "-o", out], capsys)[0] == 0
    doc = _doc()
    doc["parts"][0]["profile"]["radius"] = 45.0
    (tmp_path / "g.json").write_text(json.dumps(doc))
    assert run(["build", tmp_path / "g.json", "-o", out], capsys)[0] == 0
    assert json.loads((out / "parts.json").read_text())["parts"][0]["profile"]["radius"] == 45.0


def test_kernel_failure_names_the_part_and_exits_1(tmp_path, capsys, monkeypatch):
    import autosweep_cad.solids.build as build

    def refuse(part):
        raise build.SweepError(part.name, "OpenCascade could not sweep the profile along the trajectory")

    monkeypatch.setattr(build, "build_part", refuse)
    code, _, err = run(["build", MUG, "-o", tmp_path / "o"], capsys)
    assert code == 1 and err.startswith("error: body_0: OpenCascade could not sweep")
    assert not (tmp_path / "o").exists()


def test_real_process_bad_input_has_no_traceback(tmp_path):
    src = tmp_path / "g.json"
    src.write_text(json.dumps(_set(_doc(), ["parts", 0, "profile", "radius"], -2)))
    res = subprocess.run(
        [sys.executable, "-m", "autosweep_cad", "build", str(src), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2
    assert res.stderr == "error: body_0.profile.radius: must be > 0 (got -2)\n"
    res = subprocess.run(
        [sys.executable, "-m", "autosweep_cad", "--debug", "build", str(src), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and "Traceback" in res.stderr


def test_cli_start_imports_nothing_heavy():
    code = "import sys, autosweep_cad, autosweep_cad.cli; print(sorted(m for m in ('numpy', 'build123d', 'OCP', 'torch', 'scipy') if m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.stdout.strip() == "[]"


def test_library_api_matches_cli(tmp_path):
    from autosweep_cad import build_model, load_graph, write_outputs

    model = build_model(load_graph(MUG))
    paths = write_outputs(model, tmp_path / "api")
    assert all(p.is_file() for p in paths)
    assert [p.name for p in paths] == [
        "model.step",
        "model.stl",
        "model.3mf",
        "model.glb",
        "parts.json",
        "model_build123d.py",
        "model_cadquery.py",
    ]
    assert math.isclose(model.parts[0].solid.volume, math.pi * 40**2 * 95, rel_tol=1e-6)
