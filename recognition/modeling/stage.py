"""Photo + part masks -> part graph: the AutoSweep modeling stage (paper §5), end to end.

1. :mod:`recognition.modeling.labelling` pairs profiles with bodies.
2. :mod:`recognition.modeling.profile_fit` fits each profile's 3D circle or rectangle.
3. :mod:`recognition.modeling.axis` finds each body's axis (straight, or a pruned skeleton).
4. :mod:`recognition.modeling.sweep` fits the per-frame sizes along it.
5. Profile-less bodies (handles) are lifted onto their parent's axis plane; elongated
   ones with nothing to attach to are modeled as seen from the side.

The focal length, when not given, comes from the boxes' outlines and the round bodies'
far rims (on given masks), else a rectangle's vanishing points where they are finite,
and is otherwise a typical camera's
(:func:`~recognition.modeling.focal.estimate_focal` says why). The result is placed in
the part graph's world frame: Z along the first body's outward profile normal (up for an
object seen from above its top), base on the XY plane, scaled so the largest dimension
is ``size_mm``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from autosweep_cad.errors import BadInputError, NothingFoundError
from autosweep_cad.graph import (
    PartGraph,
)
from autosweep_cad.graph.camera import Intrinsics
from recognition.masks import Instance, MaskSet
from recognition.modeling.assembly import part_names, place_by_contact, to_graph
from recognition.modeling.attachments import (
    NEAR_SHARE,
    Gaps,
    fit_handle,
    fit_leg,
    legs_on_common_ground,
    spouts_from_openings,
)
from recognition.modeling.body import fit_body
from recognition.modeling.fit_cache import FitCache
from recognition.modeling.fitted import FIT_FAILURES, Fitted
from recognition.modeling.focal import FOV_RANGE_DEG, estimate_focal
from recognition.modeling.labelling import label_instances
from recognition.modeling.options import ModelingOptions
from recognition.modeling.relations import coaxial_clusters, legs_relations, snap_coaxial
from recognition.modeling.side_view import fit_box_side, fit_side_view

__all__ = [
    "DEFAULT_SIZE_MM",
    "FOV_RANGE_DEG",
    "FittedParts",
    "ModelingResult",
    "NothingFoundError",
    "fit_parts",
    "graph_from_fit",
    "model_from_masks",
]


DEFAULT_SIZE_MM = 100.0


#: Masks are fitted at this resolution (long side, pixels) at most; the 3D result is the
#: same at any resolution, and a 1000-px mask costs 4x a 500-px one for no better fit.
WORK_PX = 512


def _failure(err: Exception) -> str:
    """A fit failure in words: our own errors say what went wrong; others name their type."""
    return str(err) if isinstance(err, BadInputError) else f"the fit failed ({type(err).__name__}: {err})"


@dataclass(frozen=True)
class ModelingResult:
    graph: PartGraph
    focal_px: float
    #: Where the focal length came from: "estimated", "given", or "EXIF" (set by the run).
    focal_from: str
    warnings: tuple[str, ...]
    seconds: dict = field(default_factory=dict)
    #: Part name -> the masks it was modeled from: its body's, and its profile's if any.
    sources: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def focal_estimated(self) -> bool:
        return self.focal_from == "estimated"


def fit_all(
    masks: MaskSet,
    labels,
    k: Intrinsics,
    warnings: list[str],
    curved: dict[str, float] | None = None,
    options: ModelingOptions = ModelingOptions(),
    *,
    edges: np.ndarray | None = None,
    cache: FitCache | None = None,
    ends: Mapping[str, tuple[float, float]] | None = None,
) -> tuple[list[Fitted], list[list[str]]]:
    """Every body fitted in the camera frame: those with a profile first, then the
    profile-less ones (hung from a parent, or seen from the side), then placed at one
    depth; and the sets of bodies on one axis (snapped onto it). ``edges``: the photo's
    edge map at the masks' resolution, which the straight bodies swept from a profile are
    also sized to (:func:`~recognition.modeling.body.fit_body`). ``cache``: per-body fits kept from
    earlier calls (:class:`~recognition.modeling.fit_cache.FitCache`). ``ends``: body mask
    name -> the pixel (x, y) at the masks' resolution where its axis ends in the image,
    which a straight body's length follows from (:func:`fit_body`)."""
    curved = curved or {}
    ends = ends or {}
    edges_key = FitCache.edges_digest(edges) if cache is not None else None
    fitted: dict[str, Fitted] = {}
    unions: dict[str, np.ndarray] = {}
    everything = masks.union()
    for body in masks.bodies:
        profs = labels.profiles_of[body.name]
        if not profs:
            continue
        # One the caller forced onto it first, then its own kind (labelling lets the other
        # kind cap a body only at a cost).
        prof = max(profs, key=lambda p: (p.name in labels.forced, p.cls.is_cylinder == body.cls.is_cylinder, p.area))
        if len(profs) > 1:
            how = "the one assigned to it" if prof.name in labels.forced else "the largest of its kind"
            warnings.append(f"{body.name}: {len(profs)} profiles; modeled from {how} ({prof.name})")
        union = unions[body.name] = body.mask | prof.mask
        # The other parts' pixels: one in front (a mug's handle) hides this body's
        # outline behind it, and the sections are measured across it.
        occluders = _around(everything & ~union, union) if options.occlusion else None
        try:
            p_curved, end = curved.get(body.name), ends.get(body.name)

            def fit(body=body, prof=prof, union=union, p_curved=p_curved, end=end, occ=occluders) -> Fitted:
                return fit_body(body, prof, union, k, p_curved, options, edges=edges, end=end, occluders=occ)

            if cache is None:
                fitted[body.name] = fit()
            else:
                key = cache.key(body, prof, k, p_curved, options, edges_key, end=end, occluders=occluders)
                fitted[body.name] = cache.fitted(key, fit)
            fitted[body.name].profile_mask = prof.name
        except FIT_FAILURES as err:  # a degenerate profile: model the body without it
            warnings.append(f"{_failure(err)}; {body.name} modeled as a profile-less part")
    if options.spout_openings:
        spouts_from_openings(fitted, {p.name: p for p in masks.profiles}, unions, k, masks.height)
    _fit_profileless(masks, labels, k, warnings, curved, options, fitted)
    legs_on_common_ground(fitted, k)
    for name, f in fitted.items():
        unions.setdefault(name, f.body.mask)
    pairs = (
        place_by_contact(fitted, unions, k, masks.height, coaxial=options.coaxial) if options.contact_placement else []
    )
    clusters = coaxial_clusters(fitted, pairs, k) if options.coaxial else []
    for cluster in clusters:
        snap_coaxial(fitted, cluster)
    return list(fitted.values()), clusters


#: Other parts' pixels count as a body's occluders within this many pixels of its box.
OCCLUDER_PAD_PX = 8


def _around(pixels: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``pixels`` within ``mask``'s bounding box grown by :data:`OCCLUDER_PAD_PX`, none
    elsewhere. A run across the body that goes on across another part can come back onto
    the body only inside its box, so parts elsewhere change nothing, and the studio's
    cached fit of the body stays valid when they are edited."""
    ys, xs = np.nonzero(mask)
    out = np.zeros_like(pixels)
    if len(ys):
        pad = OCCLUDER_PAD_PX
        y0, y1 = max(0, ys.min() - pad), ys.max() + pad + 1
        x0, x1 = max(0, xs.min() - pad), xs.max() + pad + 1
        out[y0:y1, x0:x1] = pixels[y0:y1, x0:x1]
    return out


def _fit_profileless(
    masks: MaskSet,
    labels,
    k: Intrinsics,
    warnings: list[str],
    curved: dict[str, float],
    options: ModelingOptions,
    fitted: dict[str, Fitted],
) -> None:
    """The bodies without a profile, into ``fitted``: labelled attachments first, then the
    nearest to what is fitted (a part reached only through another, a lamp's shade over
    its stem, waits for that one and can then hang from it)."""
    pending = [b for b in masks.bodies if b.name not in fitted]
    reach = Gaps()
    while pending:
        body = min(pending, key=lambda b: (labels.parent_of.get(b.name) is None, reach.nearest(b, fitted)[1]))
        pending.remove(body)
        parent = labels.parent_of.get(body.name)
        if parent is None:
            name, gap = reach.nearest(body, fitted)
            near = gap <= NEAR_SHARE * masks.height
            parent = name if near or (name is not None and _handle_of(body, fitted[name], gap)) else None
        if parent is None or parent not in fitted:
            try:
                side, how = _fit_alone(body, k, curved, options)
            except FIT_FAILURES as err:
                warnings.append(f"{body.name}: no visible profile and {_failure(err)}; skipped")
                continue
            if side is None:
                warnings.append(
                    f"{body.name}: no profile and no body within {NEAR_SHARE:.0%} of the image height; skipped"
                )
            else:
                warnings.append(f"{body.name}: no visible profile; modeled as {how}")
                fitted[body.name] = side
            continue
        try:
            h = _fit_attached(body, parent, fitted, k, options)
        except FIT_FAILURES as err:
            warnings.append(f"{body.name}: {_failure(err)}; skipped")
            continue
        if h is None:
            warnings.append(f"{body.name}: too small to find an axis; skipped")
            continue
        fitted[body.name] = h


#: A small profile-less body is a handle of the fitted body nearest it when the gap
#: between them is under this share of that body's size (the square root of its mask's
#: area): a network's handle mask often stops short of the body where the arms are thin.
HANDLE_REACH = 0.25
#: ... and when its mask is at most this share of that body's.
HANDLE_AREA_SHARE = 0.5


def _handle_of(body: Instance, parent: Fitted, gap: float) -> bool:
    """Whether ``body``, ``gap`` pixels from ``parent``, is small and close enough to hang
    from it although the 3% rule leaves it alone."""
    area = float(parent.body.area)
    return body.area <= HANDLE_AREA_SHARE * area and gap <= HANDLE_REACH * area**0.5


def _fit_alone(
    body: Instance, k: Intrinsics, curved: dict[str, float], options: ModelingOptions
) -> tuple[Fitted | None, str]:
    """A profile-less body with nothing to hang from, and how it was modeled."""
    if body.cls.is_cylinder:
        return fit_side_view(body, k, options=options), "seen from the side (round sections)"
    # A bar the classifier calls bent is swept along its skeleton; a straight one (or no
    # classifier's word) is a box whose top is seen edge-on.
    bent = curved.get(body.name, 0.0) > 0.5
    side, how = (
        (fit_side_view(body, k, square=True, options=options), "a bent bar seen from the side (square sections)")
        if bent
        else (None, "")
    )
    if side is None:
        side, how = fit_box_side(body, k), "a box with its top edge-on"
    return side, how


def _fit_attached(
    body: Instance, parent: str, fitted: dict[str, Fitted], k: Intrinsics, options: ModelingOptions
) -> Fitted | None:
    """A profile-less body hung from ``parent``: a leg on its end face, else a part on
    another fitted part's axis line, else a handle."""
    h = fit_leg(body, fitted[parent], k, options=options) if options.legs else None
    # On another fitted part's axis line, it carries that axis on, touching it or not (a
    # shade over its base, the stem between hidden or in pieces).
    for other in sorted(fitted, key=lambda n: -fitted[n].body.area):
        if h is None and other != parent and options.legs:
            h = fit_leg(body, fitted[other], k, coaxial_only=True, options=options)
    return h or fit_handle(body, fitted[parent], k)


def downsample(masks: MaskSet, px: int) -> tuple[MaskSet, float]:
    scale = px / max(masks.width, masks.height)
    if scale >= 1:
        return masks, 1.0
    from PIL import Image

    w, h = max(8, round(masks.width * scale)), max(8, round(masks.height * scale))
    inst = tuple(
        Instance(
            i.cls,
            i.number,
            np.asarray(Image.fromarray(i.mask.astype(np.uint8) * 255).resize((w, h), Image.Resampling.BILINEAR)) >= 128,
            i.source,
        )
        for i in masks.instances
    )
    inst = tuple(i for i in inst if i.mask.any())
    return MaskSet(w, h, inst, masks.warnings), w / masks.width


def _edge_map(edges, width: int, height: int) -> np.ndarray:
    """``edges`` checked: a map (h, w) of edge strengths, or (h, w, 2) of image gradients,
    of finite numbers with the masks' aspect ratio, as float32 (strengths clipped to
    [0, 1])."""
    e = np.asarray(edges)
    gradient = e.ndim == 3 and e.shape[2] == 2
    if not (e.ndim == 2 or gradient) or min(e.shape) < 1 or not (np.issubdtype(e.dtype, np.number) or e.dtype == bool):
        raise BadInputError(
            "edges", f"must be an (h, w) or (h, w, 2) numeric map (got shape {e.shape}, dtype {e.dtype})"
        )
    if abs(e.shape[0] / e.shape[1] - height / width) > 0.01 * height / width:
        raise BadInputError("edges", f"is {e.shape[1]}x{e.shape[0]}, not the masks' aspect ratio ({width}x{height})")
    e = e.astype(np.float32)
    if not np.isfinite(e).all():
        raise BadInputError("edges", "has values that are not finite")
    return e if gradient else np.clip(e, 0.0, 1.0)


def _far_ends(ends: Mapping[str, tuple[float, float]] | None, masks: MaskSet) -> dict[str, tuple[float, float]]:
    """``ends`` checked: each a body mask's name and a finite pixel (x, y) on the masks."""
    bodies = {b.name for b in masks.bodies}
    out: dict[str, tuple[float, float]] = {}
    for name, px in (ends or {}).items():
        if name not in bodies:
            raise BadInputError(f"ends[{name!r}]", "names no body mask of these masks")
        try:
            x, y = (float(v) for v in px)
        except (TypeError, ValueError):
            raise BadInputError(f"ends[{name!r}]", f"must be an x, y pixel pair (got {px!r})") from None
        if not (0 <= x <= masks.width and 0 <= y <= masks.height):
            raise BadInputError(f"ends[{name!r}]", f"({x:g}, {y:g}) is off the {masks.width}x{masks.height} masks")
        out[name] = (x, y)
    return out


def _resized(edges: np.ndarray, width: int, height: int) -> np.ndarray:
    """The edge map at ``width`` x ``height`` (area-averaged when shrinking)."""
    if edges.shape[:2] == (height, width):
        return edges
    import cv2

    shrink = edges.shape[1] > width
    return cv2.resize(edges, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


@dataclass(frozen=True)
class FittedParts:
    """The modeling stage up to its part graph: every part fitted in the camera frame.

    The half of the stage that needs no CAD kernel (masks, numpy, the classifier); the
    graph itself is checked against the kernel's sweep (:func:`graph_from_fit`). A cold
    ``autosweep run`` fits in a worker process while the CLI imports the kernel."""

    fitted: tuple
    focal_px: float  # at the masks' full resolution
    width: int
    height: int
    estimated: bool
    warnings: tuple[str, ...]
    seconds: dict
    options: ModelingOptions = ModelingOptions()
    #: Sets of bodies (mask names) whose axes were snapped onto one line.
    coaxial: tuple[tuple[str, ...], ...] = ()
    #: Sets of legs (body mask names) made parallel, and those put on one floor
    #: (:func:`~recognition.modeling.relations.legs_relations`).
    parallel: tuple[tuple[str, ...], ...] = ()
    same_floor: tuple[tuple[str, ...], ...] = ()


def fit_parts(
    masks: MaskSet,
    *,
    focal_px: float | None = None,
    classifier=None,
    options: ModelingOptions = ModelingOptions(),
    assign: Mapping[str, str] | None = None,
    edges: np.ndarray | None = None,
    cache: FitCache | None = None,
    ends: Mapping[str, tuple[float, float]] | None = None,
) -> FittedParts:
    """Labelling, classification, focal length and the fit of every part (see
    :func:`model_from_masks`). ``assign``: profile mask name -> body mask name, pairs that
    override the labelling (:func:`~recognition.modeling.labelling.label_instances`; the
    studio's "this profile belongs to that body"); None or empty: the labelling decides.
    ``edges``: the photo's edge map, at the masks' resolution or any scale of it: (h, w)
    edge strengths in [0, 1], or (h, w, 2) image gradients whose component across the
    outline counts (:func:`autosweep_cad.pipeline.run.photo_edges`, for masks a network
    predicted); each frame of a straight body swept from its round profile is then sized
    to the edges near the mask's boundary as well as to the mask
    (:func:`~recognition.modeling.sweep.edge_runs`).
    None: the masks alone. ``cache``: a :class:`~recognition.modeling.fit_cache.FitCache`
    whose per-body fits are used where a body's inputs are unchanged (the studio's
    corrections); None: every body is fitted. ``ends``: body mask name -> the pixel
    (x, y) of the masks where that body's axis ends in the image, as the 3-Sweep axis
    stroke's snapped end gives it (:attr:`~recognition.modeling.strokes.StrokeMasks.far_end`);
    a straight body's length then follows from its fitted axis line and that pixel
    instead of from its mask's outline (:func:`~recognition.modeling.body.fit_body`)."""
    t0 = time.perf_counter()
    full_w, full_h = masks.width, masks.height
    edge_map = None if edges is None else _edge_map(edges, full_w, full_h)
    far_ends = _far_ends(ends, masks)
    masks, work_scale = downsample(masks, WORK_PX)
    far_ends = {name: (x * work_scale, y * work_scale) for name, (x, y) in far_ends.items()}
    if edge_map is not None:
        edge_map = _resized(edge_map, masks.width, masks.height)
    warnings = list(masks.warnings)
    labels = label_instances(masks, assign=assign)
    for p in labels.unassigned:
        warnings.append(f"{p.source}: no body within 3% of the image height; profile skipped")
    t1 = time.perf_counter()
    cx, cy = masks.width / 2, masks.height / 2
    estimated = focal_px is None
    curved = None if classifier is None else _p_curved(classifier, masks)
    t_classify = time.perf_counter()
    f = _working_focal(masks, labels, focal_px, work_scale, curved, options)
    t2 = time.perf_counter()
    fitted, coaxial = fit_all(
        masks,
        labels,
        Intrinsics.square(f, masks.width, masks.height, cx, cy),
        warnings,
        curved,
        options,
        edges=edge_map,
        cache=cache,
        ends=far_ends,
    )
    if not fitted:
        raise NothingFoundError("masks", "no part could be modeled (no body has a visible profile or an axis to sweep)")
    by_body = {f.body.name: f for f in fitted}
    legs = legs_relations(by_body, coaxial) if options.leg_relations else []
    fitted = list(by_body.values())
    t3 = time.perf_counter()
    seconds = {"labelling": t1 - t0, "classify": t_classify - t1, "focal": t2 - t_classify, "fit": t3 - t2}
    # The camera-frame geometry is the same at full resolution; only the intrinsics scale.
    return FittedParts(
        tuple(fitted),
        f / work_scale,
        full_w,
        full_h,
        estimated,
        tuple(warnings),
        seconds,
        options,
        tuple(tuple(c) for c in coaxial),
        tuple(s.parallel for s in legs),
        tuple(s.floor for s in legs if s.floor),
    )


def _working_focal(masks: MaskSet, labels, focal_px, work_scale: float, curved, options: ModelingOptions) -> float:
    """The focal length at the masks' working resolution: the one given, scaled to it,
    else estimated (:func:`~recognition.modeling.focal.estimate_focal`)."""
    if focal_px is not None:
        return float(focal_px) * work_scale
    return estimate_focal(
        masks, labels, masks.width / 2, masks.height / 2, curved, options.rim_focal, options.box_focal
    )


def _p_curved(classifier, masks: MaskSet) -> dict[str, float]:
    """The trajectory classifier's probability that each body's axis is curved."""
    profiles = masks.union(masks.profiles)
    return {b.name: classifier.p_curved(b.mask, profiles) for b in masks.bodies}


def graph_from_fit(fit: FittedParts, *, size_mm: float = DEFAULT_SIZE_MM, name: str = "model") -> ModelingResult:
    """The fitted parts as a validated part graph, each sweep checked by the kernel."""
    t0 = time.perf_counter()
    warnings = list(fit.warnings)
    k = Intrinsics.square(fit.focal_px, fit.width, fit.height)
    graph = to_graph(
        list(fit.fitted),
        k,
        fit.width,
        fit.height,
        size_mm,
        name,
        warnings,
        review=fit.options.review,
        coaxial=fit.coaxial,
        parallel=fit.parallel,
        same_floor=fit.same_floor,
    )
    seconds = {**fit.seconds, "graph": time.perf_counter() - t0}
    names_of = part_names(list(fit.fitted))
    sources: dict[str, tuple[str, ...]] = {
        names_of[f.body.name]: (f.body.name,) if f.profile_mask is None else (f.body.name, f.profile_mask)
        for f in fit.fitted
        if names_of[f.body.name] in graph.names
    }
    focal_from = "estimated" if fit.estimated else "given"
    return ModelingResult(graph, fit.focal_px, focal_from, tuple(warnings), seconds, sources)


def model_from_masks(
    masks: MaskSet,
    *,
    focal_px: float | None = None,
    size_mm: float = DEFAULT_SIZE_MM,
    name: str = "model",
    classifier=None,
    options: ModelingOptions = ModelingOptions(),
    edges: np.ndarray | None = None,
    ends: Mapping[str, tuple[float, float]] | None = None,
) -> ModelingResult:
    """The modeling stage: validated masks in, a validated part graph out.

    ``classifier``: the straight/curved trajectory classifier
    (:class:`recognition.vision.trajectory_class.TrajectoryClassifier`, or anything with its
    ``p_curved(body, profiles)``); None leaves the choice to the geometry. ``options``
    turns sub-steps off (:class:`recognition.modeling.options.ModelingOptions`).
    ``edges``: the photo's edge map, which the sizes are also fitted to (:func:`fit_parts`).
    ``ends``: body mask name -> where its axis ends in the image (:func:`fit_parts`).
    """
    fit = fit_parts(masks, focal_px=focal_px, classifier=classifier, options=options, edges=edges, ends=ends)
    return graph_from_fit(fit, size_mm=size_mm, name=name)
