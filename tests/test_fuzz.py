"""Fuzzing the loaders with hypothesis: whatever comes in, the only exceptions that come
out of the graph loader and the mask loader are the documented ones (AutosweepError
subclasses, each a one-line message).

The seed is fixed (``derandomize``), and there is no example database, so every run
tries the same few thousand inputs.
"""

from __future__ import annotations

import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autosweep_cad.errors import AutosweepError
from autosweep_cad.graph import PartGraph, load_graph
from recognition.masks import MaskClass, read_masks
from tests.helpers import SAMPLES


def fuzz(n: int):
    return settings(
        max_examples=n, derandomize=True, database=None, deadline=None, suppress_health_check=list(HealthCheck)
    )


def _no_escape(call):
    """Run ``call``; an AutosweepError is fine (it must say something), anything else fails."""
    try:
        return call()
    except AutosweepError as err:
        text = str(err)
        assert text.strip() and "\n" not in text, repr(text)
        return None


# --------------------------------------------------------------------------- the graph loader

scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**6), max_value=10**6)
    | st.sampled_from([0, -1, 2**63, 10**400, -(10**400)])
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(
        [
            "cylinder",
            "cuboid",
            "circle",
            "rectangle",
            "line",
            "spline",
            "body_0",
            "../x",
            "#3A6EA5",
            "autosweep.partgraph/1",
            "",
        ]
    )
)
json_values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=10), inner, max_size=5),
    max_leaves=25,
)
DOCS = [json.loads(p.read_text()) for p in SAMPLES]


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated_docs(draw):
    """A sample graph with one to three of its fields replaced, deleted or added."""
    doc = json.loads(json.dumps(draw(st.sampled_from(DOCS))))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "replace", "delete", "add", "scale"]))
        key = path[-1]
        if action == "replace":
            parent[key] = draw(json_values)
        elif action == "delete":
            del parent[key]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(json_values)
        elif action == "add":
            parent.append(draw(json_values))
        elif isinstance(parent[key], float) or (
            isinstance(parent[key], int) and not isinstance(parent[key], bool) and abs(parent[key]) < 10**15
        ):
            parent[key] = parent[key] * draw(st.sampled_from([0, -1, 1e-9, 1e9, 1e300, 1.0000001]))
    return doc


def _round_trip(graph: PartGraph | None) -> None:
    if graph is not None:
        assert PartGraph.from_json(graph.to_json()) == graph


@fuzz(1000)
@given(mutated_docs())
def test_graph_from_dict_mutated_samples(doc):
    _round_trip(_no_escape(lambda: PartGraph.from_dict(doc)))


@fuzz(300)
@given(json_values)
def test_graph_from_dict_any_json_value(doc):
    _round_trip(_no_escape(lambda: PartGraph.from_dict(doc)))


TEXTS = [p.read_text() for p in SAMPLES]


@st.composite
def mangled_texts(draw):
    text = draw(st.sampled_from(TEXTS))
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        j = min(len(text), i + draw(st.integers(0, 6)))
        text = text[:i] + draw(st.text(alphabet='{}[]",:.-+eE0123456789 \ntruefalsn\\u', max_size=6)) + text[j:]
    return text


@fuzz(300)
@given(
    mangled_texts()
    | st.text(max_size=200)
    | st.sampled_from(["[" * 100_000, '{"a":' * 5000 + "1" + "}" * 5000, "9" * 5000, '{"parts": [' + "1" * 4400 + "]}"])
)
def test_graph_from_json_mangled_text(text):
    _round_trip(_no_escape(lambda: PartGraph.from_json(text)))


@fuzz(150)
@given(st.binary(max_size=300) | st.sampled_from([b"\xff\xfe{", '{"name": "\u00e9"}'.encode("latin-1"), b"\x00" * 10]))
def test_load_graph_any_bytes(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "g.json"
        path.write_bytes(data)
        _no_escape(lambda: load_graph(path))


# --------------------------------------------------------------------------- the mask loader

CLASSES = [c.value for c in MaskClass]
file_names = st.one_of(
    st.builds(lambda c, k: f"{c}_{k}.png", st.sampled_from(CLASSES), st.integers(0, 12)),
    st.text(
        alphabet=st.characters(blacklist_characters="/\\\x00", blacklist_categories=("Cs",)), min_size=1, max_size=16
    ).filter(lambda s: s not in (".", "..")),
)


@st.composite
def png_bytes(draw):
    from PIL import Image

    kind = draw(st.sampled_from(["mask", "mask", "mode", "junk", "truncated", "empty"]))
    if kind == "junk":
        return draw(st.binary(max_size=64))
    if kind == "empty":
        return b""
    w, h = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    mode = "L" if kind == "mask" else draw(st.sampled_from(["1", "L", "LA", "P", "RGB", "RGBA", "I;16", "I", "F"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if kind == "mask" or mode in ("1", "L", "P"):
        arr = np.zeros((h, w), np.uint8)
        y0, x0 = rng.integers(0, h), rng.integers(0, w)
        arr[y0 : y0 + rng.integers(1, h + 1), x0 : x0 + rng.integers(1, w + 1)] = 255
        im = Image.fromarray(arr).convert(mode)
    elif mode in ("I;16", "I", "F"):
        im = Image.fromarray(
            rng.integers(0, 65535, (h, w)).astype(
                np.uint16 if mode == "I;16" else np.int32 if mode == "I" else np.float32
            )
        )
    else:
        im = Image.fromarray(rng.integers(0, 256, (h, w, len(mode))).astype(np.uint8), mode)
    buf = io.BytesIO()
    formats = {"I": ["TIFF"], "F": ["TIFF"], "I;16": ["PNG", "TIFF"], "LA": ["PNG", "TIFF"]}.get(
        mode, ["PNG", "PNG", "TIFF", "BMP"]
    )
    im.save(buf, format=draw(st.sampled_from(formats)))
    data = buf.getvalue()
    return data[: draw(st.integers(8, max(8, len(data) - 1)))] if kind == "truncated" else data


@fuzz(250)
@given(st.lists(st.tuples(file_names, png_bytes()), max_size=5), st.sampled_from([None, (20, 20), (40, 40)]))
def test_read_masks_any_folder(files, shape):
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "masks"
        folder.mkdir()
        for name, data in files:
            try:
                (folder / name).write_bytes(data)
            except (OSError, ValueError):  # a name this file system refuses
                continue
        result = _no_escape(lambda: read_masks(folder, shape=shape))
        if result is not None:
            assert result.bodies and all(i.mask.shape == (result.height, result.width) for i in result.instances)


coords = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-100, 100) | st.text(max_size=3) | st.none()
segmentations = st.one_of(
    st.lists(st.lists(coords, max_size=12), max_size=3),
    st.lists(st.lists(st.floats(0, 40), min_size=6, max_size=12), min_size=1, max_size=2),
    st.fixed_dictionaries(
        {"counts": st.lists(st.integers(-5, 900) | st.floats(0, 10) | st.text(max_size=2), max_size=6)}
    ),
    st.fixed_dictionaries({"counts": st.just([0, 400, 1200])}),  # a valid 40x40 RLE
    st.fixed_dictionaries({"counts": st.text(max_size=6)}),
    json_values,
)
annotations = (
    st.fixed_dictionaries({"category_id": st.integers(0, 5) | json_values, "segmentation": segmentations}) | json_values
)
sizes = st.integers(-5, 50) | st.sampled_from([40, 10**9, 2**40, 1.5, "40", None, True])
coco_docs = (
    st.fixed_dictionaries(
        {
            "categories": st.lists(
                st.fixed_dictionaries(
                    {"id": st.integers(0, 5) | json_values, "name": st.sampled_from(CLASSES) | json_values}
                ),
                max_size=5,
            )
            | json_values,
            "annotations": st.lists(annotations, max_size=5) | json_values,
        },
        optional={
            "images": st.lists(st.fixed_dictionaries({"width": sizes, "height": sizes}), max_size=2) | json_values
        },
    )
    | json_values
)


@fuzz(600)
@given(coco_docs, st.sampled_from([None, (40, 40), (30, 50)]))
def test_read_masks_any_coco_json(doc, shape):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "labels.json"
        try:
            path.write_text(json.dumps(doc))
        except ValueError:  # nan is not JSON
            path.write_text(json.dumps(doc, allow_nan=True))
        result = _no_escape(lambda: read_masks(path, shape=shape))
        if result is not None:
            assert result.bodies and all(i.mask.shape == (result.height, result.width) for i in result.instances)


def test_fuzzers_reach_the_happy_path():
    """The generators above do produce loadable inputs (a fuzzer that only hits errors proves little)."""
    assert PartGraph.from_dict(DOCS[0]).parts
    good = {
        "images": [{"width": 40, "height": 40}],
        "categories": [{"id": 1, "name": "cylinder_body"}],
        "annotations": [{"category_id": 1, "segmentation": {"counts": [0, 400, 1200]}}],
    }
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "labels.json"
        path.write_text(json.dumps(good))
        masks = read_masks(path)
        assert masks.bodies[0].area == 400 and math.isclose(masks.bodies[0].mask[:, :10].mean(), 1.0)
