"""Procedural objects, each expressed as a part graph so the ground truth is exact.

Every family is a function ``(rng) -> list[Part]`` registered in :data:`FAMILIES` with
the evaluation group its scores are reported under (``straight_cylinder``,
``curved_cylinder``, ``cuboid``, ``mug``, ``stacked``, ``composite``). Objects stand on
the XY plane (z >= 0), millimetres, like every part graph. Ranges are wide on purpose:
from 1 cm pill bottles to 60 cm fridges, thin pipes to squat bowls, straight and bent
axes, strong tapers, so that the network and the modeling stage see more variety than
the samples and real photos show.

A drawn object whose sweep would self-intersect is drawn again (see :func:`draw_object`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autosweep_cad.errors import PartGraphError
from autosweep_cad.graph import (
    Circle,
    CurveKind,
    Part,
    PartGraph,
    PartKind,
    Rectangle,
    Trajectory,
    TrajectoryPlane,
)

__all__ = ["FAMILIES", "GROUPS", "Family", "draw_object"]

Rng = np.random.Generator


@dataclass(frozen=True)
class Family:
    name: str
    group: str
    make: Callable[[Rng], list[Part]]


# ----------------------------------------------------------------------------- helpers


def _frame(phi: float) -> tuple[np.ndarray, TrajectoryPlane]:
    """Horizontal direction ``d`` at azimuth ``phi`` and the vertical plane through it."""
    d = np.array([math.cos(phi), math.sin(phi), 0.0])
    normal = (float(-math.sin(phi)), float(math.cos(phi)), 0.0)
    return d, TrajectoryPlane((0.0, 0.0, 0.0), normal)


def _pts(d: np.ndarray, ab: list[tuple[float, float]], origin=(0.0, 0.0)) -> tuple[tuple[float, float, float], ...]:
    """Points ``origin + a d + b z`` for each (a, b) in the plane of ``d`` and Z."""
    ox, oy = origin
    return tuple((float(ox + a * d[0]), float(oy + a * d[1]), float(b)) for a, b in ab)


def _shift_plane(plane: TrajectoryPlane, origin: tuple[float, float]) -> TrajectoryPlane:
    return TrajectoryPlane((float(origin[0]), float(origin[1]), 0.0), plane.normal)


def _smooth_law(rng: Rng, frames: int, lo: float, hi: float, bumps: int) -> tuple[float, ...]:
    """A smooth positive scale law: a few random control values, cubic through them."""
    from scipy.interpolate import CubicSpline

    ctrl = rng.uniform(lo, hi, size=bumps + 2)
    x = np.linspace(0, 1, len(ctrl))
    law = CubicSpline(x, ctrl, bc_type="natural")(np.linspace(0, 1, frames))
    law = np.clip(law, 0.25 * lo, None)
    return tuple(float(v) for v in law / law.max())


def _taper(rng: Rng, frames: int, end: float) -> tuple[float, ...]:
    return tuple(float(v) for v in np.linspace(1.0, end, frames))


def _cyl(name, r, d_or_plane, pts, scales, curve=CurveKind.LINE, parent=None) -> Part:
    return Part(
        name, PartKind.CYLINDER, Circle(float(r)), Trajectory(curve, d_or_plane, pts), tuple(scales), parent=parent
    )


def _box(name, w, h, plane, pts, scales, curve=CurveKind.LINE, angle=0.0, parent=None) -> Part:
    return Part(
        name,
        PartKind.CUBOID,
        Rectangle(float(w), float(h), float(angle)),
        Trajectory(curve, plane, pts),
        tuple(scales),
        parent=parent,
    )


def _upright(name, rng, r, h, scales, z0=0.0, origin=(0.0, 0.0), parent=None) -> Part:
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    return _cyl(name, r, _shift_plane(plane, origin), _pts(d, [(0, z0), (0, z0 + h)], origin), scales, parent=parent)


# ----------------------------------------------------------------------------- straight cylinders


def bottle(rng: Rng) -> list[Part]:
    r, h = rng.uniform(15, 55), rng.uniform(90, 320)
    n = int(rng.integers(24, 60))
    neck = rng.uniform(0.25, 0.5)
    s = np.linspace(0, 1, n)
    shoulder = rng.uniform(0.55, 0.8)
    law = np.where(
        s < shoulder,
        1.0,
        neck + (1 - neck) * 0.5 * (1 + np.cos(np.pi * np.clip((s - shoulder) / (0.95 - shoulder), 0, 1))),
    )
    return [_upright("body_0", rng, r, h, law)]


def vase(rng: Rng) -> list[Part]:
    r, h = rng.uniform(25, 90), rng.uniform(80, 400)
    return [
        _upright("body_0", rng, r, h, _smooth_law(rng, int(rng.integers(20, 50)), 0.45, 1.0, int(rng.integers(1, 4))))
    ]


def cup(rng: Rng) -> list[Part]:
    r, h = rng.uniform(25, 55), rng.uniform(50, 140)
    return [_upright("body_0", rng, r, h, _taper(rng, 2, rng.uniform(1.1, 1.5)))]


def can(rng: Rng) -> list[Part]:
    r = rng.uniform(8, 60)
    return [_upright("body_0", rng, r, r * rng.uniform(0.6, 5.0), (1.0, 1.0))]


def lying_pipe(rng: Rng) -> list[Part]:
    r, length = rng.uniform(5, 40), rng.uniform(80, 500)
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    # Horizontal axis: the trajectory plane is the vertical plane through d.
    return [_cyl("body_0", r, plane, _pts(d, [(-length / 2, r), (length / 2, r)]), (1.0, 1.0))]


# ----------------------------------------------------------------------------- curved cylinders


def horn(rng: Rng) -> list[Part]:
    r = rng.uniform(12, 45)
    h = rng.uniform(4, 8) * r
    bend = rng.uniform(0.4, 1.3) * h
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    ab = [(0, 0), (0.05 * bend, 0.45 * h), (0.35 * bend, 0.85 * h), (bend, h)]
    return [
        _cyl(
            "body_0",
            r,
            plane,
            _pts(d, ab),
            _taper(rng, int(rng.integers(10, 40)), rng.uniform(0.15, 0.5)),
            CurveKind.SPLINE,
        )
    ]


def bent_pipe(rng: Rng) -> list[Part]:
    r = rng.uniform(5, 25)
    rad = rng.uniform(4, 10) * r
    sweep = rng.uniform(60, 180)
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    ab = []
    for i in range(7):
        a = math.radians(sweep) * i / 6
        ab.append((rad * (1 - math.cos(a)), rad * math.sin(a)))
    return [_cyl("body_0", r, plane, _pts(d, ab), (1.0, 1.0), CurveKind.SPLINE)]


def spout(rng: Rng) -> list[Part]:
    r = rng.uniform(8, 20)
    h = rng.uniform(6, 12) * r
    reach = rng.uniform(0.5, 1.1) * h
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    ab = [(0, 0), (0, 0.55 * h), (0.15 * reach, 0.9 * h), (0.55 * reach, h), (reach, 0.8 * h)]
    base = _upright("base_0", rng, r * rng.uniform(1.6, 2.4), r * rng.uniform(0.8, 1.6), _taper(rng, 2, 0.85))
    tube = _cyl(
        "spout_0", r, plane, _pts(d, ab), _taper(rng, 16, rng.uniform(0.5, 0.9)), CurveKind.SPLINE, parent="base_0"
    )
    return [base, tube]


# ----------------------------------------------------------------------------- cuboids


def _upright_box(name, rng, w, h, length, z0=0.0, origin=(0.0, 0.0), scales=(1.0, 1.0), parent=None) -> Part:
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    return _box(
        name, w, h, _shift_plane(plane, origin), _pts(d, [(0, z0), (0, z0 + length)], origin), scales, parent=parent
    )


def box(rng: Rng) -> list[Part]:
    return [_upright_box("box_0", rng, rng.uniform(30, 300), rng.uniform(30, 300), rng.uniform(20, 300))]


def book(rng: Rng) -> list[Part]:
    w, h = rng.uniform(100, 220), rng.uniform(140, 300)
    if rng.random() < 0.5:  # lying flat
        return [_upright_box("book_0", rng, w, h, rng.uniform(8, 60))]
    return [_upright_box("book_0", rng, rng.uniform(8, 60), w, h)]


def fridge(rng: Rng) -> list[Part]:
    w = rng.uniform(300, 700)
    return [_upright_box("box_0", rng, w, w * rng.uniform(0.8, 1.2), w * rng.uniform(1.5, 3.2))]


def tapered_block(rng: Rng) -> list[Part]:
    s = rng.uniform(30, 200)
    return [
        _upright_box(
            "box_0",
            rng,
            s,
            s * rng.uniform(0.5, 1.5),
            s * rng.uniform(0.5, 3),
            scales=_taper(rng, 2, rng.uniform(0.4, 0.9)),
        )
    ]


def bent_bar(rng: Rng) -> list[Part]:
    w = rng.uniform(8, 40)
    h = w * rng.uniform(0.3, 1.5)
    length = rng.uniform(8, 20) * w
    d, plane = _frame(rng.uniform(0, 2 * math.pi))
    bend = rng.uniform(0.3, 1.0) * length
    ab = [(0, 0), (0, 0.5 * length), (0.3 * bend, 0.85 * length), (bend, length)]
    return [_box("bar_0", w, h, plane, _pts(d, ab), (1.0, 1.0), CurveKind.SPLINE, angle=rng.choice([0.0, 90.0]))]


# ----------------------------------------------------------------------------- composites


def mug(rng: Rng) -> list[Part]:
    r, h = rng.uniform(28, 55), rng.uniform(60, 130)
    phi = rng.uniform(0, 2 * math.pi)
    d, plane = _frame(phi)
    body = _cyl("body_0", r, plane, _pts(d, [(0, 0), (0, h)]), _taper(rng, 2, rng.uniform(0.9, 1.15)))
    rh = rng.uniform(0.07, 0.14) * r
    top, bot = h * rng.uniform(0.7, 0.85), h * rng.uniform(0.15, 0.3)
    out = rng.uniform(0.35, 0.7) * (top - bot)
    inset = r * 0.85
    ab = [
        (inset, top),
        (r + 0.6 * out, top + 0.05 * h),
        (r + out, 0.5 * (top + bot)),
        (r + 0.6 * out, bot - 0.03 * h),
        (inset, bot),
    ]
    handle = _cyl("handle_0", rh, plane, _pts(d, ab), (1.0, 1.0), CurveKind.SPLINE, parent="body_0")
    return [body, handle]


def lamp(rng: Rng) -> list[Part]:
    rb = rng.uniform(40, 110)
    hb = rng.uniform(0.1, 0.35) * rb
    stem_h = rng.uniform(1.2, 3.0) * rb
    rs = rng.uniform(0.06, 0.15) * rb
    shade_r = rng.uniform(0.9, 1.6) * rb
    shade_h = rng.uniform(0.6, 1.2) * shade_r
    z1 = hb + stem_h
    return [
        _upright("base_0", rng, rb, hb, _taper(rng, 2, rng.uniform(0.6, 1.0))),
        _upright("stem_0", rng, rs, stem_h + 0.1 * shade_h, (1.0, 1.0), z0=hb * 0.9, parent="base_0"),
        _upright("shade_0", rng, shade_r, shade_h, _taper(rng, 2, rng.uniform(0.45, 0.8)), z0=z1, parent="stem_0"),
    ]


def stacked(rng: Rng) -> list[Part]:
    parts: list[Part] = []
    z = 0.0
    size = rng.uniform(40, 150)
    for i in range(int(rng.integers(2, 4))):
        h = size * rng.uniform(0.3, 1.2)
        parent = parts[-1].name if parts else None
        if rng.random() < 0.6:
            parts.append(
                _upright(f"body_{i}", rng, size / 2, h, _taper(rng, 2, rng.uniform(0.7, 1.1)), z0=z, parent=parent)
            )
        else:
            parts.append(_upright_box(f"box_{i}", rng, size, size * rng.uniform(0.6, 1.0), h, z0=z, parent=parent))
        z += h
        size *= rng.uniform(0.45, 0.9)
    return parts


def table(rng: Rng) -> list[Part]:
    w, depth = rng.uniform(300, 900), rng.uniform(250, 700)
    leg_h = rng.uniform(250, 700)
    top_t = rng.uniform(15, 45)
    phi = rng.uniform(0, 2 * math.pi)
    d, plane = _frame(phi)
    e = np.array([-d[1], d[0], 0.0])
    top = _box("top_0", w, depth, plane, _pts(d, [(0, leg_h), (0, leg_h + top_t)]), (1.0, 1.0))
    parts = [top]
    round_legs = rng.random() < 0.5
    lr = rng.uniform(12, 30)
    for i, (sa, sb) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)]):
        at = 0.42 * w * sa * d + 0.42 * depth * sb * e
        origin = (float(at[0]), float(at[1]))
        if round_legs:
            parts.append(
                _upright(
                    f"leg_{i}",
                    rng,
                    lr,
                    leg_h + 1.0,
                    _taper(rng, 2, rng.uniform(0.7, 1.0)),
                    origin=origin,
                    parent="top_0",
                )
            )
        else:
            parts.append(_upright_box(f"leg_{i}", rng, 2 * lr, 2 * lr, leg_h + 1.0, origin=origin, parent="top_0"))
    return parts


def teapot(rng: Rng) -> list[Part]:
    r = rng.uniform(50, 100)
    h = r * rng.uniform(0.9, 1.5)
    phi = rng.uniform(0, 2 * math.pi)
    d, plane = _frame(phi)
    body = _cyl("body_0", r, plane, _pts(d, [(0, 0), (0, h)]), _smooth_law(rng, 24, 0.6, 1.0, 2))
    rs = r * rng.uniform(0.13, 0.2)
    spout_ab = [(0.5 * r, 0.3 * h), (1.1 * r, 0.45 * h), (1.45 * r, 0.75 * h), (1.75 * r, 0.98 * h)]
    spout_ = _cyl(
        "spout_0",
        rs,
        plane,
        _pts(d, spout_ab),
        _taper(rng, 8, rng.uniform(0.5, 0.8)),
        CurveKind.SPLINE,
        parent="body_0",
    )
    rh = r * rng.uniform(0.06, 0.1)
    handle_ab = [
        (-0.7 * r, 0.8 * h),
        (-1.35 * r, 0.85 * h),
        (-1.5 * r, 0.5 * h),
        (-1.3 * r, 0.25 * h),
        (-0.7 * r, 0.2 * h),
    ]
    handle = _cyl("handle_0", rh, plane, _pts(d, handle_ab), (1.0, 1.0), CurveKind.SPLINE, parent="body_0")
    knob = _upright(
        "knob_0",
        rng,
        r * rng.uniform(0.12, 0.25),
        r * rng.uniform(0.1, 0.25),
        _taper(rng, 2, 0.6),
        z0=h - 1.0,
        parent="body_0",
    )
    return [body, spout_, handle, knob]


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in [
        Family("bottle", "straight_cylinder", bottle),
        Family("vase", "straight_cylinder", vase),
        Family("cup", "straight_cylinder", cup),
        Family("can", "straight_cylinder", can),
        Family("lying_pipe", "straight_cylinder", lying_pipe),
        Family("horn", "curved_cylinder", horn),
        Family("bent_pipe", "curved_cylinder", bent_pipe),
        Family("tap", "curved_cylinder", spout),
        Family("box", "cuboid", box),
        Family("book", "cuboid", book),
        Family("fridge", "cuboid", fridge),
        Family("tapered_block", "cuboid", tapered_block),
        Family("bent_bar", "cuboid", bent_bar),
        Family("mug", "mug", mug),
        Family("lamp", "stacked", lamp),
        Family("stacked", "stacked", stacked),
        Family("table", "composite", table),
        Family("teapot", "composite", teapot),
    ]
}
GROUPS = sorted({f.group for f in FAMILIES.values()})


def draw_object(rng: Rng, family: str, *, tries: int = 20) -> PartGraph:
    """Draw one valid object of ``family`` (validated and sweep-checked)."""
    from autosweep_cad.graph.axis import check_sweep

    fam = FAMILIES[family]
    last: Exception | None = None
    for _ in range(tries):
        try:
            graph = PartGraph(parts=tuple(fam.make(rng)), name=family).validated()
            for part in graph.parts:
                check_sweep(part)
            return graph
        except PartGraphError as err:  # a rare self-intersecting draw: draw again
            last = err
    raise RuntimeError(f"family {family!r} produced no valid object in {tries} draws: {last}")
