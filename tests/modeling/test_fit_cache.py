"""The per-body fit cache (recognition.modeling.fit_cache): a fit from the cache is the
fit the stage makes without it, a changed mask is fitted anew, and what the cache holds
cannot be changed through what it hands out."""

from __future__ import annotations

import dataclasses

import numpy as np

from recognition.masks import Instance, MaskClass, MaskSet, read_masks
from recognition.modeling.fit_cache import FitCache
from recognition.modeling.stage import fit_parts, graph_from_fit
from tests.helpers import ROOT

MUG_MASKS = ROOT / "samples" / "mug_masks"
FOCAL = 600.0


def _masks() -> MaskSet:
    return read_masks(MUG_MASKS)


def _same_fits(a, b) -> None:
    assert [f.body.name for f in a.fitted] == [f.body.name for f in b.fitted]
    for x, y in zip(a.fitted, b.fitted):
        for name in ("centres", "tangents", "sizes"):
            np.testing.assert_array_equal(getattr(x.swept, name), getattr(y.swept, name))
        np.testing.assert_array_equal(x.ref, y.ref)
        assert (x.kind, x.straight, x.parent, x.profile_mask) == (y.kind, y.straight, y.parent, y.profile_mask)


def _without(masks: MaskSet, name: str) -> MaskSet:
    return MaskSet(masks.width, masks.height, tuple(i for i in masks.instances if i.name != name), masks.warnings)


def test_a_cached_fit_is_the_fit_without_the_cache():
    masks, cache = _masks(), FitCache()
    plain = fit_parts(masks, focal_px=FOCAL)
    first = fit_parts(masks, focal_px=FOCAL, cache=cache)
    again = fit_parts(masks, focal_px=FOCAL, cache=cache)
    assert (cache.misses, cache.hits) == (1, 1)  # the body with its rim; the handle has no profile
    _same_fits(plain, first)
    _same_fits(plain, again)
    assert graph_from_fit(again).graph == graph_from_fit(plain).graph


def _with_far_part(masks: MaskSet) -> MaskSet:
    """The mug and a small body in the photo's corner, far from the mug's box."""
    far = np.zeros((masks.height, masks.width), dtype=bool)
    far[4:40, 4:24] = True
    extra = Instance(MaskClass.CYLINDER_BODY, 9, far, "far")
    return MaskSet(masks.width, masks.height, (*masks.instances, extra), masks.warnings)


def test_deleting_a_part_away_from_the_body_keeps_the_bodys_fit_and_the_result():
    masks, cache = _with_far_part(_masks()), FitCache()
    fit_parts(masks, focal_px=FOCAL, cache=cache)
    fewer = _without(masks, "cylinder_body_9")
    got = fit_parts(fewer, focal_px=FOCAL, cache=cache)
    assert cache.hits == 1
    _same_fits(fit_parts(fewer, focal_px=FOCAL), got)


def test_deleting_the_handle_fits_the_body_anew():
    """The handle lies against the body and may hide its outline (the body's sections are
    measured across it), so the body's fit depends on it."""
    masks, cache = _masks(), FitCache()
    whole = fit_parts(masks, focal_px=FOCAL, cache=cache)
    handle = next(f.body.name for f in whole.fitted if f.profile_mask is None)
    fewer = _without(masks, handle)
    got = fit_parts(fewer, focal_px=FOCAL, cache=cache)
    assert (cache.misses, cache.hits) == (2, 0)
    _same_fits(fit_parts(fewer, focal_px=FOCAL), got)


def test_a_changed_mask_or_camera_is_fitted_anew():
    masks, cache = _masks(), FitCache()
    fit = fit_parts(masks, focal_px=FOCAL, cache=cache)
    name = next(f.body.name for f in fit.fitted if f.profile_mask is not None)  # the mug's body
    body = next(i for i in masks.bodies if i.name == name)
    grown = body.mask.copy()
    ys, xs = np.nonzero(grown)
    grown[ys.min() - 4 : ys.min(), xs.min() : xs.max()] = True  # a few rows more on top
    changed = MaskSet(
        masks.width,
        masks.height,
        tuple(dataclasses.replace(i, mask=grown) if i is body else i for i in masks.instances),
        masks.warnings,
    )
    fit_parts(changed, focal_px=FOCAL, cache=cache)
    fit_parts(masks, focal_px=FOCAL * 1.1, cache=cache)
    assert (cache.misses, cache.hits) == (3, 0)
    fit_parts(masks, focal_px=FOCAL, cache=cache)
    assert cache.hits == 1


def test_what_the_cache_hands_out_is_a_copy():
    masks, cache = _masks(), FitCache()
    first = fit_parts(masks, focal_px=FOCAL, cache=cache)
    for f in first.fitted:
        f.swept.sizes[:] = 0.0  # the stage's later steps change fits in place
        f.parent = "nothing"
    _same_fits(fit_parts(masks, focal_px=FOCAL), fit_parts(masks, focal_px=FOCAL, cache=cache))


def test_the_cache_keeps_only_its_size():
    masks, cache = _masks(), FitCache(size=2)
    for f in (500.0, 550.0, 600.0):
        fit_parts(masks, focal_px=f, cache=cache)
    fit_parts(masks, focal_px=500.0, cache=cache)  # the oldest was dropped
    assert (cache.misses, cache.hits) == (4, 0)


def test_a_bodys_far_end_is_part_of_its_key():
    # The mug's body (cylinder_body_1) with and without a far end given: fitted anew, and
    # the cached fit with the end is the fit with it (its length follows from the end).
    masks, cache = _masks(), FitCache()
    plain = fit_parts(masks, focal_px=FOCAL, cache=cache)
    body = next(f for f in plain.fitted if f.body.name == "cylinder_body_1")
    far = body.swept.centres[-1] + 0.2 * (body.swept.centres[-1] - body.swept.centres[0])
    end = tuple(float(v) for v in (FOCAL * far[:2] / far[2] + [masks.width / 2, masks.height / 2]))
    misses = cache.misses
    with_end = fit_parts(masks, focal_px=FOCAL, cache=cache, ends={"cylinder_body_1": end})
    assert cache.misses == misses + 1  # only the body whose end was given is fitted anew
    _same_fits(with_end, fit_parts(masks, focal_px=FOCAL, ends={"cylinder_body_1": end}))
    length = [
        float(np.linalg.norm(f.swept.centres[-1] - f.swept.centres[0]))
        for fit in (plain, with_end)
        for f in fit.fitted
        if f.body.name == "cylinder_body_1"
    ]
    assert length[1] > 1.1 * length[0]  # the end given 20 % further along the axis
    _same_fits(fit_parts(masks, focal_px=FOCAL, cache=cache), plain)
