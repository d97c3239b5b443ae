"""Shared fixtures. The tests are a package (``tests/``, one folder per package of the
project); shared helpers import as ``tests.helpers`` (pytest puts the repository root on
the path for a rootdir package: no edit of ``sys.path``)."""

from __future__ import annotations

import pytest

from autosweep_cad.graph import PartGraph, load_graph
from tests.helpers import ROOT


@pytest.fixture(scope="session")
def mug() -> PartGraph:
    """``samples/mug.json``: a body and its handle (graphs are frozen, so one serves all)."""
    return load_graph(ROOT / "samples" / "mug.json")
