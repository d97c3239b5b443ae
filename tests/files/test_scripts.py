"""Emitted scripts (autosweep_cad.files.scripts): each runs with its own library alone and
rebuilds solids whose names and volumes match the project's build."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from autosweep_cad.files.scripts import SCRIPT_FILENAMES, build123d_script, cadquery_script, write_scripts
from autosweep_cad.graph import load_graph
from autosweep_cad.solids.build import build_model
from tests.helpers import ROOT, SAMPLES, read_step_parts

VOLUME_REL = 0.005  # the issue's tolerance


def step_volumes(path):
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    out = {}
    for name, shape in read_step_parts(path).items():
        props = GProp_GProps()
        BRepGProp.VolumeProperties_s(shape, props)
        out[name] = abs(props.Mass())
    return out


def run_script(folder, name, *args):
    # A clean environment: the script must not need this project on the path.
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    proc = subprocess.run(
        [sys.executable, "-I", name, *args], cwd=folder, capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda p: p.stem)
@pytest.mark.parametrize("script", SCRIPT_FILENAMES)
def test_script_rebuilds_the_same_parts(tmp_path, sample, script):
    pytest.importorskip("cadquery" if "cadquery" in script else "build123d")
    graph = load_graph(sample)
    write_scripts(graph, tmp_path)
    text = (tmp_path / script).read_text()
    assert "import autosweep" not in text and "from autosweep" not in text, "the script must not import this project"
    if "cadquery" in script:
        assert "build123d" not in text, "the CadQuery script must not need build123d"
    else:
        assert "cadquery" not in text, "the build123d script must not need CadQuery"
    assert_builds_as_the_model(graph, tmp_path, script)


def assert_builds_as_the_model(graph, folder, script) -> None:
    """The script (written in ``folder``) run on its own makes the graph's parts, by name,
    each with the volume the project's build gives it."""
    run_script(folder, script, "out.step")
    got = step_volumes(folder / "out.step")
    want = {bp.name: bp.solid.volume for bp in build_model(graph).parts}
    assert sorted(got) == sorted(want)
    for name, v in want.items():
        assert got[name] == pytest.approx(v, rel=VOLUME_REL), name


def test_parameters_at_the_top_drive_the_model(tmp_path):
    """Doubling the body's radius in the script's parameters quadruples its volume."""
    graph = load_graph(ROOT / "samples" / "mug.json")
    text = build123d_script(graph)
    head, _, body = text.partition("def scale_law")
    assert '"radius": 40.0' in head and '"length": 95.0' in head and '"spline": [' in head
    (tmp_path / "m.py").write_text(text.replace('"radius": 40.0', '"radius": 80.0'))
    run_script(tmp_path, "m.py", "m.step")
    v = step_volumes(tmp_path / "m.step")
    base = build_model(graph).parts[0].solid.volume
    assert v["body_0"] == pytest.approx(4 * base, rel=VOLUME_REL)


def test_scripts_are_valid_python_with_named_parts():
    graph = load_graph(ROOT / "samples" / "lamp.json")
    for text in (build123d_script(graph), cadquery_script(graph)):
        compile(text, "<script>", "exec")
        for name in graph.names:
            assert f"{name.upper()} = {{" in text and f"'{name}': {name.upper()}" in text
        assert "attached to base_0" in text  # the stem says what it hangs on


def test_build_writes_the_scripts_beside_the_step(tmp_path):
    from autosweep_cad.cli import main

    out = tmp_path / "o"
    assert main(["build", str(ROOT / "samples" / "tap.json"), "-o", str(out), "-q"]) == 0
    assert {"model.step", *SCRIPT_FILENAMES} <= {p.name for p in out.iterdir()}
    assert (
        main(["build", str(ROOT / "samples" / "tap.json"), "-o", str(tmp_path / "p"), "--formats", "step", "-q"]) == 0
    )
    assert [p.name for p in (tmp_path / "p").iterdir()] == ["model.step"]


@pytest.mark.parametrize("script", SCRIPT_FILENAMES)
def test_scripts_run_without_warnings(tmp_path, script):
    """CadQuery 2.7 deprecates ``Assembly.save`` (a FutureWarning on every run): the
    scripts use only APIs that print nothing."""
    pytest.importorskip("cadquery" if "cadquery" in script else "build123d")
    write_scripts(load_graph(ROOT / "samples" / "mug.json"), tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONWARNINGS")}
    proc = subprocess.run(
        [sys.executable, "-I", "-W", "error::FutureWarning", script, "out.step"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Warning" not in proc.stderr, proc.stderr[-2000:]
    assert (tmp_path / "out.step").is_file()
