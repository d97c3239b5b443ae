"""Instance labelling (paper §5.1): which profile caps which body.

Each profile picks one body by minimizing ``E = sum_p E_u(p, b_p) + lambda sum E_b``:

* unary ``E_u = alpha E1 + (1 - alpha) E2``; ``E1`` is the closest distance between the
  profile and the body over ``D`` = 3% of the image height, or ``C`` = 1000 beyond ``D``;
  ``E2 = exp(-phi^2 / 2 sigma^2)`` with ``phi`` the share of the profile's pixels inside the
  body's oriented bounding box; alpha = sigma = 0.3 (the paper's values);
* pairwise ``E_b = C`` when two overlapping profiles pick the same body;
* a profile of the other kind (a cuboid profile on a cylinder body) costs
  :data:`KIND_COST` more: a network tells a small cap's kind less surely than its body's,
  so a body with no cap of its own kind takes the other kind's, and is modeled as its
  body's kind says.

Small problems are solved exactly by enumeration, larger ones by ICM from the best
unary labels (an MRF solver, as in the paper). Bodies with no profile (a mug's handle)
attach to the nearest other body; ones farther than ``D`` stay unattached (reported).

A caller may force pairs (``assign``, the studio's "this profile belongs to that body"):
a forced profile caps its body whatever it would cost, and the other profiles are
labelled around it as above. Without ``assign`` the labelling is the paper's.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from autosweep_cad.errors import BadInputError
from recognition.masks import Instance, MaskSet

__all__ = ["ALPHA", "FAR_COST", "NEAR_FRACTION", "SIGMA", "Labelling", "label_instances"]

ALPHA = 0.3
SIGMA = 0.3
NEAR_FRACTION = 0.03
FAR_COST = 1000.0
PAIR_WEIGHT = 1.0
EXACT_LIMIT = 50_000  # label combinations enumerated exactly
#: Extra unary cost of a profile of the other kind than its body's: more than any
#: same-kind profile within reach costs (at most 1), far less than one out of reach.
KIND_COST = 1.0


@dataclass(frozen=True)
class Labelling:
    """``profiles_of[body name]`` lists its profiles; ``parent_of[body name]`` the body a
    profile-less body attaches to (or None); ``unassigned`` profiles that fit no body;
    ``forced`` the profiles whose body the caller chose (``assign``)."""

    profiles_of: dict[str, list[Instance]]
    parent_of: dict[str, str | None]
    unassigned: list[Instance]
    energy: float
    forced: frozenset[str] = field(default_factory=frozenset)


def _distance_maps(bodies: list[Instance]) -> list[np.ndarray]:
    from scipy.ndimage import distance_transform_edt

    return [distance_transform_edt(~b.mask) for b in bodies]


def _in_obb_share(profile: np.ndarray, body: np.ndarray) -> float:
    ys, xs = np.nonzero(body)
    pts = np.column_stack([xs, ys]).astype(float)
    mean = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - mean, full_matrices=False)
    proj = (pts - mean) @ vt.T
    lo, hi = proj.min(axis=0) - 1.0, proj.max(axis=0) + 1.0
    py, px = np.nonzero(profile)
    q = (np.column_stack([px, py]) - mean) @ vt.T
    inside = np.all((q >= lo) & (q <= hi), axis=1)
    return float(inside.mean())


def _overlaps(profiles: list[Instance]) -> np.ndarray:
    """(n, n) bool: which profile masks share a pixel."""
    overlap = np.zeros((len(profiles), len(profiles)), dtype=bool)
    for i, j in itertools.combinations(range(len(profiles)), 2):
        overlap[i, j] = overlap[j, i] = bool((profiles[i].mask & profiles[j].mask).any())
    return overlap


def _unary(
    profiles: list[Instance], bodies: list[Instance], dist: list[np.ndarray], overlap: np.ndarray, near: float
) -> np.ndarray:
    """(profiles, bodies) cost of each profile capping each body (FAR_COST: it cannot).

    Profiles of the cylinder kind cap cylinder bodies, cuboid ones cuboid bodies, and
    the other kind only at a cost, and never where a profile of the body's kind lies on
    it (the network called one cap both: the spare must not cap a neighbour)."""
    unary = np.full((len(profiles), len(bodies)), FAR_COST)
    for i, p in enumerate(profiles):
        rivalled = any(overlap[i, q] and profiles[q].cls.is_cylinder != p.cls.is_cylinder for q in range(len(profiles)))
        for j, b in enumerate(bodies):
            d = float(dist[j][p.mask].min())
            if d > near or (rivalled and p.cls.is_cylinder != b.cls.is_cylinder):
                continue
            phi = _in_obb_share(p.mask, b.mask)
            e2 = math.exp(-(phi**2) / (2 * SIGMA**2))
            unary[i, j] = (
                ALPHA * d / near + (1 - ALPHA) * e2 + (0.0 if p.cls.is_cylinder == b.cls.is_cylinder else KIND_COST)
            )
    return unary


def _energy(labels: tuple[int, ...], unary: np.ndarray, overlap: np.ndarray) -> float:
    """The MRF energy: unary costs, plus a far cost for two overlapping profiles on one body."""
    e = sum(unary[i, b] for i, b in enumerate(labels))
    for i, j in itertools.combinations(range(len(labels)), 2):
        if overlap[i, j] and labels[i] == labels[j]:
            e += PAIR_WEIGHT * FAR_COST
    return float(e)


def _minimize(unary: np.ndarray, overlap: np.ndarray) -> tuple[int, ...]:
    """The body of each profile with the least energy: exhaustive when small, else ICM."""
    n_prof, n_body = unary.shape
    if not n_prof:
        return ()
    if n_body**n_prof <= EXACT_LIMIT:
        return min(itertools.product(range(n_body), repeat=n_prof), key=lambda lab: _energy(lab, unary, overlap))
    labels = list(np.argmin(unary, axis=1))
    for _ in range(20):
        changed = False
        for i in range(n_prof):
            costs = [_energy(tuple(labels[:i] + [b] + labels[i + 1 :]), unary, overlap) for b in range(n_body)]
            b = int(np.argmin(costs))
            if b != labels[i]:
                labels[i], changed = b, True
        if not changed:
            break
    return tuple(labels)


def _parents(
    bodies: list[Instance], profiles_of: dict[str, list[Instance]], dist: list[np.ndarray], near: float
) -> dict[str, str | None]:
    """Profile-less bodies attach to the nearest other body within ``near`` pixels."""
    parent_of: dict[str, str | None] = {b.name: None for b in bodies}
    for j, b in enumerate(bodies):
        if profiles_of[b.name]:
            continue
        gaps = [(float(dist[k][b.mask].min()), bodies[k].name) for k in range(len(bodies)) if k != j]
        if gaps:
            gap, name = min(gaps)
            if gap <= near:
                parent_of[b.name] = name
    return parent_of


def _forced(profiles: list[Instance], bodies: list[Instance], assign: Mapping[str, str]) -> dict[int, int]:
    """``assign`` (profile name -> body name) as indices, each name checked."""
    p_index = {p.name: i for i, p in enumerate(profiles)}
    b_index = {b.name: j for j, b in enumerate(bodies)}
    out = {}
    for prof, body in assign.items():
        if prof not in p_index:
            raise BadInputError(f"profile {prof}", f"no such profile mask (profiles: {', '.join(p_index) or 'none'})")
        if body not in b_index:
            raise BadInputError(f"body {body}", f"no such body mask (bodies: {', '.join(b_index) or 'none'})")
        out[p_index[prof]] = b_index[body]
    return out


def label_instances(masks: MaskSet, *, assign: Mapping[str, str] | None = None) -> Labelling:
    """Which profile caps which body (see the module docstring). ``assign``: profile mask
    name -> body mask name, pairs forced whatever they cost (BadInputError naming a name
    that is not a profile, or a body, of ``masks``)."""
    bodies, profiles = masks.bodies, masks.profiles
    forced = _forced(profiles, bodies, assign) if assign else {}
    if not bodies:  # nothing to cap (the segmenter found profiles alone)
        return Labelling({}, {}, list(profiles), 0.0)
    near = NEAR_FRACTION * masks.height
    dist = _distance_maps(bodies)
    overlap = _overlaps(profiles)
    unary = _unary(profiles, bodies, dist, overlap, near)
    for i, j in forced.items():  # any other body costs more than every unforced choice
        unary[i] = math.inf
        unary[i, j] = 0.0
    best = _minimize(unary, overlap)
    profiles_of: dict[str, list[Instance]] = {b.name: [] for b in bodies}
    unassigned = []
    for i, b in enumerate(best):
        if unary[i, b] >= FAR_COST:
            unassigned.append(profiles[i])
        else:
            profiles_of[bodies[b].name].append(profiles[i])
    parent_of = _parents(bodies, profiles_of, dist, near)
    energy = _energy(best, unary, overlap) if profiles else 0.0
    return Labelling(profiles_of, parent_of, unassigned, energy, frozenset(profiles[i].name for i in forced))
