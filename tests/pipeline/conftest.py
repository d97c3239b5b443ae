"""Fixtures of the pipeline's tests."""

from __future__ import annotations

import pytest

from tests.helpers import ROOT


@pytest.fixture(scope="session")
def mug_studio(tmp_path_factory):
    """A studio session on the sample mug from its true masks (no network), saving into a
    fresh folder. Shared by the studio's tests: each test that corrects the model undoes
    its corrections, so the session is back at its first version after it."""
    from autosweep_cad.pipeline.studio.session import Session

    session = Session.open_photo(
        ROOT / "samples" / "mug.jpg", tmp_path_factory.mktemp("studio") / "out", masks=ROOT / "samples" / "mug_masks"
    )
    yield session
    session.close()


@pytest.fixture
def studio(mug_studio):
    """The shared studio session, back at its first version after the test (every
    correction undone)."""
    first = mug_studio.current
    yield mug_studio
    while mug_studio.can_undo:
        mug_studio.undo()
    assert mug_studio.current is first
