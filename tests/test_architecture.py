"""The layers' import rules, read from the code's own imports (module level and inside
functions alike), so that a rule broken anywhere fails here rather than in review.

The layers (docs/architecture.md draws them):

* base: ``autosweep_cad`` itself, ``errors``, ``tolerances``, ``staging``;
* the contract: ``autosweep_cad.graph`` (the part graph, its camera, the rules of a sweep);
* the CAD side: ``autosweep_cad.solids``, ``.files``, ``.edit``;
* the image side: ``recognition`` (``masks``, ``metrics``, ``raster``, ``vision``,
  ``modeling``, ``training``, ``synth``);
* the top: ``autosweep_cad.pipeline`` and the CLI, the only ones that import both sides.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("autosweep_cad", "recognition")

CAD_SIDE = ("autosweep_cad.solids", "autosweep_cad.files", "autosweep_cad.edit")
TOP = ("autosweep_cad.pipeline", "autosweep_cad.cli", "autosweep_cad.__main__")
KERNEL = ("build123d", "OCP", "cadquery", "autosweep_cad.solids")
EXPORTERS = ("autosweep_cad.files",)
RENDERER = ("recognition.synth",)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """Every module of the two packages -> the modules it imports (absolute names)."""
    out: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            name = _module_name(path)
            here = name if path.name == "__init__.py" else name.rpartition(".")[0]
            found: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    found.update(a.name for a in node.names)
                elif isinstance(node, ast.ImportFrom):
                    if node.level:
                        base = here.split(".")[: len(here.split(".")) - node.level + 1]
                        mod = ".".join(base + ([node.module] if node.module else []))
                    else:
                        mod = node.module or ""
                    found.add(mod)
                    # ``from pkg import sub`` imports the submodule pkg.sub
                    found.update(f"{mod}.{a.name}" for a in node.names)
            out[name] = found
    return out


IMPORTS = _imports()


def _in(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _offenders(importers: tuple[str, ...], forbidden: tuple[str, ...], *, allow: tuple[str, ...] = ()) -> list[str]:
    return sorted(
        f"{mod} imports {imp}"
        for mod, imps in IMPORTS.items()
        if _in(mod, importers) and not _in(mod, allow)
        for imp in imps
        if _in(imp, forbidden) and imp in _known_or_external(imp)
    )


def _known_or_external(imp: str) -> set[str]:
    # ``from pkg import name`` also yields pkg.name, which is a module only sometimes:
    # keep the pair for project names only when that module exists.
    if imp.split(".")[0] in PACKAGES and imp not in IMPORTS:
        return set()
    return {imp}


def test_the_module_reader_sees_the_packages():
    # A rule over no modules could never fail.
    assert "recognition.modeling.stage" in IMPORTS and "autosweep_cad.solids.build" in IMPORTS
    assert "autosweep_cad.graph.axis" in IMPORTS["autosweep_cad.solids.build"]
    assert len(IMPORTS) > 50


def test_inference_never_imports_training():
    assert _offenders(("recognition.vision",), ("recognition.training",)) == []


def test_modeling_never_imports_the_kernel_the_exporters_the_renderer_or_the_networks():
    forbidden = (
        KERNEL + EXPORTERS + RENDERER + ("autosweep_cad.edit", "recognition.vision", "recognition.training", "torch")
    )
    assert _offenders(("recognition.modeling",), forbidden) == []


def test_the_cad_side_never_imports_the_image_side():
    assert _offenders(("autosweep_cad",), ("recognition",), allow=TOP) == []


def test_only_the_pipeline_and_the_cli_import_both_sides():
    assert _offenders(("recognition",), CAD_SIDE + TOP) == []


def test_nothing_below_the_top_imports_it():
    assert _offenders(PACKAGES, TOP, allow=TOP) == []


def test_only_the_studio_server_imports_the_web_framework():
    # The studio's session, corrections and views are a library; its web server alone
    # needs aiohttp, and only `autosweep studio` imports it.
    assert _offenders(PACKAGES, ("aiohttp",), allow=("autosweep_cad.pipeline.studio.server",)) == []
    assert "aiohttp" in IMPORTS["autosweep_cad.pipeline.studio.server"]


def test_the_contract_stands_on_the_base_alone():
    # The graph package imports no side; its one reach into OpenCascade is the curve
    # evaluation of graph/axis.py (the rules must judge the curve the kernel sweeps).
    assert _offenders(("autosweep_cad.graph",), CAD_SIDE + TOP + ("recognition", "build123d", "cadquery")) == []
    assert _offenders(("autosweep_cad.graph",), ("OCP",), allow=("autosweep_cad.graph.axis",)) == []


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_import_circles(pkg):
    graph = {
        m: {i for i in imps if i in IMPORTS and i != m and not m.startswith(i + ".")}
        for m, imps in IMPORTS.items()
        if _in(m, (pkg,))
    }
    # Tarjan's strongly connected components; any component of two or more is a circle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert circles == []


#: Functions allowed past the length cap, with the reason: the rasterizer's kernel keeps
#: its vectorized batch loop in one piece, where splitting it would copy its arrays.
LONG_ALLOWED = {"recognition.raster.rasterize"}
MAX_FUNCTION_LINES = 80


def test_no_function_is_over_the_length_cap():
    long = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    name = f"{_module_name(path)}.{node.name}"
                    if lines > MAX_FUNCTION_LINES and name not in LONG_ALLOWED:
                        long.append(f"{name}: {lines} lines")
    assert long == []
