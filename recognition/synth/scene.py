"""One synthetic scene: an object drawn from a family, placed in a randomized room,
seen by a randomized camera, rendered with exact ground truth.

:func:`make_scene` draws every random choice from one seed (so a scene is a pure function
of ``(seed, size, families)``); :func:`render_scene` turns it into pixels and ground
truth. The domain randomization aims at real photos: diffuse, glossy and metallic
finishes; uniform, noisy, banded, striped, checkered and printed-label textures; a key
light with shadow-mapped (contact) shadows plus fill light; a table and sometimes a wall;
procedural backgrounds; distractor blobs that are not parts, some in front of the object;
vertical FoV 25-70 degrees and elevations that show the profile; blur, sensor noise,
exposure and white-balance jitter (JPEG artifacts come from saving); and a line-drawing
("sketch") style. ``busy`` scenes add close-ups the frame cuts and a second object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from autosweep_cad.graph import Camera, PartGraph, PartKind
from autosweep_cad.graph.camera import Intrinsics, world_to_camera
from autosweep_cad.graph.tube import Region, mesh_part
from recognition.raster import Raster, rasterize
from recognition.synth.families import FAMILIES, draw_object
from recognition.synth.shading import Light, linear_to_srgb, pixel_normals, shade
from recognition.synth.textures import PartTexture, background, draw_part_texture, random_color, value_noise

__all__ = ["SUPERSAMPLE", "Scene", "SceneRender", "Surface", "instance_masks", "make_scene", "render_scene"]

#: Antialiasing: the photo may be rendered at this factor and averaged down. 1 by
#: default: at 2 every per-pixel stage costs 4x, and blur + JPEG randomization already
#: soften edges as real photos do (``autosweep synth --supersample 2`` for figures).
SUPERSAMPLE = 1
SHADOW_MAP_PX = 320
SKETCH_PROBABILITY = 0.12
#: ``busy`` scenes: the share framed as close-ups, their fill (the object's bounding
#: sphere over the half field of view; over 1 the frame cuts it), and the share with a
#: second object.
BUSY_CLOSE_UP = 0.4
BUSY_FILL = (1.0, 2.0)
BUSY_SECOND = 0.45
#: Surface kinds (the ``kind`` of a :class:`Surface`).
PART, PLANE, WALL, DISTRACTOR = "part", "plane", "wall", "distractor"


@dataclass(frozen=True)
class Surface:
    """What one group of triangles is made of."""

    kind: str
    part: int  # index into graph.parts, or -1
    texture: PartTexture
    specular: float
    shininess: float
    metallic: float


@dataclass(frozen=True)
class Scene:
    """Geometry in world coordinates (mm) plus every rendering choice.

    ``owner`` : (m,) surface index per face; ``region`` : (m,) :class:`Region` or -1;
    ``coords`` : (n, 3) per-vertex (s, cos a, sin a) of parts (zeros elsewhere).
    """

    seed: int
    family: str
    style: str
    graph: PartGraph
    vertices: np.ndarray
    faces: np.ndarray
    owner: np.ndarray
    region: np.ndarray
    coords: np.ndarray
    surfaces: tuple[Surface, ...]
    lights: tuple[Light, ...]  # directions in the world frame
    ambient: float
    post: dict = field(default_factory=dict)
    view: dict = field(default_factory=dict)
    #: Images the photographic style renders with (not written): ``backdrop`` (H, W, 3)
    #: linear RGB behind everything, ``environment`` a photo metals reflect.
    photos: dict = field(default_factory=dict)

    @property
    def camera(self) -> Camera:
        assert self.graph.camera is not None
        return self.graph.camera


@dataclass(frozen=True)
class SceneRender:
    """``image`` (H, W, 3) uint8 sRGB; ground truth at the same size: ``part`` (H, W)
    part index or -1, ``region`` (H, W) Region or -1, ``depth`` (H, W) camera z mm or 0,
    ``edges`` (H, W) bool."""

    image: np.ndarray
    part: np.ndarray
    region: np.ndarray
    depth: np.ndarray
    edges: np.ndarray


# ----------------------------------------------------------------------------- composing


def _finish(rng: np.random.Generator) -> tuple[float, float, float]:
    r = rng.random()
    if r < 0.5:  # diffuse
        return float(rng.uniform(0.0, 0.12)), float(rng.uniform(5, 20)), 0.0
    if r < 0.8:  # glossy
        return float(rng.uniform(0.3, 0.9)), float(rng.uniform(40, 250)), 0.0
    return float(rng.uniform(0.6, 1.0)), float(rng.uniform(30, 150)), float(rng.uniform(0.6, 1.0))  # metallic


def _blob(rng: np.random.Generator, radius: float, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    v = np.asarray(sphere.vertices, dtype=float)
    bump = value_noise(v * rng.uniform(0.8, 2.0) + rng.uniform(0, 100, 3), int(rng.integers(1 << 30)), octaves=2)
    v = v * (1 + rng.uniform(0.0, 0.5) * (bump - 0.5))[:, None]
    v = v * radius * rng.uniform(0.7, 1.3, size=3)
    return v + centre, np.asarray(sphere.faces, dtype=np.int64)


def _quad(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return corners, np.array([[0, 1, 2], [0, 2, 3]])


def _beside(
    rng: np.random.Generator, names: tuple[str, ...], family: str, centre: np.ndarray, radius: float, azimuth: float
) -> PartGraph:
    """A second object on the table, turned at random, its bounding sphere clear of the
    first's, to one side of it, from abreast to half behind, as the camera (at ``azimuth``) sees it."""
    from autosweep_cad.graph.transform import placed

    other = family if rng.random() < 0.5 else str(rng.choice(names))
    graph = draw_object(rng, other)
    verts = np.concatenate([mesh_part(p).vertices for p in graph.parts])
    mid = 0.5 * (verts.min(0) + verts.max(0))
    reach = float(np.linalg.norm(verts[:, :2] - mid[:2], axis=1).max())  # on the table
    turn = rng.uniform(0, 2 * math.pi)
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    ang = azimuth + math.pi + rng.choice([-1, 1]) * math.radians(rng.uniform(30, 110))
    dd = (radius + reach) * rng.uniform(1.02, 1.4)
    at = np.array([centre[0] + dd * math.cos(ang), centre[1] + dd * math.sin(ang), 0.0])
    offset = at - rot @ np.array([mid[0], mid[1], 0.0])
    return placed(graph, rot, offset, prefix="other_")


@dataclass
class _SceneMesh:
    """The scene's triangles, group by group as they are added: vertices, faces (indices
    into the concatenated vertices), owning surface per face, regions and coordinates."""

    verts: list = field(default_factory=list)
    faces: list = field(default_factory=list)
    owner: list = field(default_factory=list)
    region: list = field(default_factory=list)
    coords: list = field(default_factory=list)
    surfaces: list = field(default_factory=list)
    offset: int = 0

    def add(self, v, f, surface, reg=None, crd=None):
        """Append one group of triangles made of ``surface``."""
        self.verts.append(v)
        self.faces.append(f + self.offset)
        self.owner.append(np.full(len(f), len(self.surfaces)))
        self.region.append(np.full(len(f), -1, dtype=np.int8) if reg is None else reg.astype(np.int8))
        self.coords.append(np.zeros((len(v), 3)) if crd is None else crd)
        self.surfaces.append(surface)
        self.offset += len(v)

    def arrays(self) -> dict:
        """The :class:`Scene` fields this mesh holds, its groups concatenated."""
        return {
            "vertices": np.concatenate(self.verts),
            "faces": np.concatenate(self.faces),
            "owner": np.concatenate(self.owner),
            "region": np.concatenate(self.region),
            "coords": np.concatenate(self.coords),
            "surfaces": tuple(self.surfaces),
        }


def _add_parts(rng: np.random.Generator, graph: PartGraph, mesh: _SceneMesh) -> None:
    """The object's parts, each with a texture and finish (often one for all)."""
    shared = rng.random() < 0.6  # composites often share one material
    tex0, fin0 = draw_part_texture(rng, int(rng.integers(1 << 30))), _finish(rng)
    for i, part in enumerate(graph.parts):
        m = mesh_part(part)
        tex, fin = (
            (tex0, fin0) if (shared or i == 0) else (draw_part_texture(rng, int(rng.integers(1 << 30))), _finish(rng))
        )
        mesh.add(m.vertices, m.faces, Surface(PART, i, tex, *fin), m.regions, m.coords)


def _draw_camera(
    rng: np.random.Generator,
    extra: np.random.Generator,
    busy: bool,
    centre: np.ndarray,
    radius: float,
    size: int,
    fill: float | None = None,
) -> tuple[Camera, float, dict]:
    """The camera (its azimuth in radians, and the view's drawn parameters): the bounding
    sphere fills a random share of the field of view (or ``fill``, drawn by the caller);
    ``busy`` may frame a close-up."""
    vfov = float(rng.uniform(25, 70))
    elevation = float(rng.uniform(8, 60))
    azimuth = float(rng.uniform(0, 360))
    drawn = float(rng.uniform(0.5, 0.9))  # drawn even when given: the stream stays the same
    fill = drawn if fill is None else fill
    if busy and extra.random() < BUSY_CLOSE_UP:
        fill = float(extra.uniform(*BUSY_FILL))
    dist = radius / math.sin(math.radians(vfov / 2) * fill)
    target = centre + rng.uniform(-0.12, 0.12, 3) * radius
    if fill > 1 and (busy or drawn != fill):  # a close-up is rarely centred: the frame cuts one side
        target = target + extra.uniform(-0.35, 0.35, 3) * radius
    e, a = math.radians(elevation), math.radians(azimuth)
    eye = target + dist * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    camera = Camera.look_at(
        (float(eye[0]), float(eye[1]), float(eye[2])),
        (float(target[0]), float(target[1]), float(target[2])),
        width=size,
        height=size,
        vfov_deg=vfov,
    )
    return camera, a, {"vfov_deg": vfov, "elevation_deg": elevation, "azimuth_deg": azimuth, "fill": fill}


def _add_second(
    extra: np.random.Generator,
    names: tuple[str, ...],
    family: str,
    centre: np.ndarray,
    radius: float,
    azimuth: float,
    graph: PartGraph,
    mesh: _SceneMesh,
) -> PartGraph:
    """A second object beside or behind the first (never between it and the camera),
    annotated like the first: real photos hold several objects, often alike."""
    second = _beside(extra, names, family, centre, radius, azimuth)
    for i, part in enumerate(second.parts):
        m = mesh_part(part)
        mesh.add(
            m.vertices,
            m.faces,
            Surface(
                PART, len(graph.parts) + i, draw_part_texture(extra, int(extra.integers(1 << 30))), *_finish(extra)
            ),
            m.regions,
            m.coords,
        )
    return replace(graph, parts=graph.parts + second.parts)


def _add_room(rng: np.random.Generator, mesh: _SceneMesh, centre: np.ndarray, radius: float, a: float) -> None:
    """A table (a large quad under the object) and, half the time, a wall behind it as
    the camera at azimuth ``a`` sees it."""
    big = 40 * radius
    # Frequencies per 200 mm tile: coarse enough not to alias at 256 px.
    plane_tex = PartTexture(
        str(rng.choice(["uniform", "noise", "noise", "checker"])),
        random_color(rng),
        random_color(rng),
        float(rng.uniform(0.5, 3)),
        int(rng.integers(1 << 30)),
    )
    c = np.array([[-big, -big, 0], [big, -big, 0], [big, big, 0], [-big, big, 0]], dtype=float) + [
        centre[0],
        centre[1],
        0,
    ]
    mesh.add(*_quad(c), Surface(PLANE, -1, plane_tex, float(rng.uniform(0, 0.3)), float(rng.uniform(5, 60)), 0.0))
    if rng.random() < 0.5:  # a wall behind the object
        back = -np.array([math.cos(a), math.sin(a), 0.0])
        side = np.array([-back[1], back[0], 0.0])
        at = centre + back * radius * rng.uniform(1.5, 5.0)
        at[2] = 0
        wc = np.array([at - side * big, at + side * big, at + side * big + [0, 0, big], at - side * big + [0, 0, big]])
        wall_tex = PartTexture(
            str(rng.choice(["uniform", "noise", "bands"])),
            random_color(rng),
            random_color(rng),
            float(rng.uniform(1, 6)),
            int(rng.integers(1 << 30)),
        )
        mesh.add(*_quad(wc), Surface(WALL, -1, wall_tex, 0.05, 10.0, 0.0))


def _add_distractors(
    rng: np.random.Generator, mesh: _SceneMesh, centre: np.ndarray, radius: float, a: float, clutter: bool
) -> None:
    """Up to four blobs on the table that are not parts; the first may stand in front of
    the object (towards the camera at azimuth ``a``), partly hiding it."""
    for k in range(int(rng.integers(0, 5)) if clutter else 0):
        rd = radius * rng.uniform(0.12, 0.5)
        if k == 0 and rng.random() < 0.35:  # in front of the object, partly hiding it
            ang = a + math.radians(rng.uniform(-25, 25))
            dd = radius + rd * rng.uniform(1.0, 1.6)
        else:
            ang = rng.uniform(0, 2 * math.pi)
            dd = radius + rd * rng.uniform(1.1, 3.0)
        pos = np.array([centre[0] + dd * math.cos(ang), centre[1] + dd * math.sin(ang), rd * 0.8])
        bv, bf = _blob(rng, rd, pos)
        mesh.add(bv, bf, Surface(DISTRACTOR, -1, draw_part_texture(rng, int(rng.integers(1 << 30))), *_finish(rng)))


def _draw_lights(rng: np.random.Generator) -> list[Light]:
    """A tinted key light from above, then up to two dimmer fill lights."""
    key_az, key_el = rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(25, 80))
    key = -np.array([math.cos(key_el) * math.cos(key_az), math.cos(key_el) * math.sin(key_az), math.sin(key_el)])
    tint = 1 + rng.uniform(-0.12, 0.12, 3)
    lights = [Light(tuple(key), tuple(tint), float(rng.uniform(0.6, 1.2)))]
    for _ in range(int(rng.integers(0, 3))):
        fa, fe = rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(5, 70))
        d = -np.array([math.cos(fe) * math.cos(fa), math.cos(fe) * math.sin(fa), math.sin(fe)])
        lights.append(Light(tuple(d), tuple(1 + rng.uniform(-0.1, 0.1, 3)), float(rng.uniform(0.1, 0.5))))
    return lights


def _draw_post(rng: np.random.Generator) -> dict:
    """The camera effects and drawing style applied after rendering (see :func:`_post`)."""
    return {
        "blur": 0.0 if rng.random() < 0.5 else float(rng.uniform(0.3, 1.2)),
        "noise": float(rng.uniform(0.0, 0.03)),
        "exposure": float(rng.uniform(0.8, 1.25)),
        "white_balance": [float(x) for x in 1 + rng.uniform(-0.08, 0.08, 3)],
        "jpeg_quality": int(rng.integers(40, 96)),
        "background_seed": int(rng.integers(1 << 30)),
        "line_gray": float(rng.uniform(0.0, 0.35)),
        "line_px": float(rng.uniform(0.8, 2.0)),
    }


def make_scene(
    seed: int, size: int = 256, families: tuple[str, ...] | None = None, *, clutter: bool = True, busy: bool = False
) -> Scene:
    """Draw one scene; everything random comes from ``seed``.

    ``clutter=False`` leaves out the distractor objects (clean sets, figures, checks).
    ``busy=True`` frames scenes as real photos often are (see :data:`BUSY_CLOSE_UP`); its
    choices come from a second stream, so a scene without it is the same as before.
    """
    # The draws from ``rng`` (and ``extra``) happen in this order; a scene is its seed's.
    rng = np.random.default_rng(seed)
    extra = np.random.default_rng([seed, 1])
    names = tuple(families) if families else tuple(FAMILIES)
    family = str(rng.choice(names))
    graph = draw_object(rng, family)
    style = "sketch" if rng.random() < SKETCH_PROBABILITY else "photo"

    mesh = _SceneMesh()
    _add_parts(rng, graph, mesh)
    obj = np.concatenate(mesh.verts)
    lo, hi = obj.min(axis=0), obj.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(hi - lo) / 2)

    camera, a, view = _draw_camera(rng, extra, busy, centre, radius, size)
    graph = replace(graph, camera=camera)
    if busy and extra.random() < BUSY_SECOND:
        graph = _add_second(extra, names, family, centre, radius, a, graph, mesh)
    graph = replace(
        graph, parts=tuple(replace(p, color=_hex(mesh.surfaces[i].texture.base)) for i, p in enumerate(graph.parts))
    )

    if style == "photo":
        _add_room(rng, mesh, centre, radius, a)
        _add_distractors(rng, mesh, centre, radius, a, clutter)

    lights = _draw_lights(rng)
    post = _draw_post(rng)
    return Scene(
        seed=seed,
        family=family,
        style=style,
        graph=graph,
        **mesh.arrays(),
        lights=tuple(lights),
        ambient=float(rng.uniform(0.1, 0.35)),
        post=post,
        view=view,
    )


def _hex(linear_rgb: np.ndarray) -> str:
    srgb = linear_to_srgb(np.asarray(linear_rgb, dtype=float))
    return "#" + "".join(f"{int(round(c * 255)):02X}" for c in srgb)


# ----------------------------------------------------------------------------- rendering


def _intrinsics(camera: Camera) -> Intrinsics:
    return Intrinsics.of(camera)


def _rays(k: Intrinsics) -> np.ndarray:
    jj, ii = np.meshgrid(np.arange(k.width) + 0.5, np.arange(k.height) + 0.5)
    return np.stack([(jj - k.cx) / k.fx, (ii - k.cy) / k.fy, np.ones_like(jj)], -1)


def _shadow(scene: Scene, world_pts: np.ndarray, light: Light) -> np.ndarray:
    """Share of ``light`` reaching each point (p,), from a shadow map of the casters."""
    casters = np.isin(np.array([s.kind for s in scene.surfaces]), [PART, DISTRACTOR])[scene.owner]
    f = scene.faces[casters]
    if not len(f):  # an empty photo with nothing on the table casts no shadow
        return np.ones(len(world_pts))
    used = np.unique(f)
    v = scene.vertices[used]
    remap = np.full(len(scene.vertices), -1)
    remap[used] = np.arange(len(used))
    f = remap[f]
    z = np.asarray(light.direction, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    basis = np.stack([x, y, z], axis=1)
    c = 0.5 * (v.min(axis=0) + v.max(axis=0))
    r = float(np.linalg.norm(v - c, axis=1).max()) * 1.05
    n = SHADOW_MAP_PX
    scale = n / (2 * r)
    k = Intrinsics(n, n, scale, scale, n / 2, n / 2)
    lv = (v - c) @ basis + [0, 0, 2 * r]
    smap = rasterize(lv, f, k, orthographic=True).depth
    q = (world_pts - c) @ basis + [0, 0, 2 * r]
    texel = 2 * r / n
    bias = 2.5 * texel
    lit = np.zeros(len(q))
    taps = [(-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0)]
    for dx, dy in taps:
        col = np.floor(q[:, 0] * scale + n / 2 + dx * 0.75).astype(int)
        row = np.floor(q[:, 1] * scale + n / 2 + dy * 0.75).astype(int)
        inside = (col >= 0) & (col < n) & (row >= 0) & (row < n)
        occluder = np.full(len(q), np.inf)
        occluder[inside] = smap[row[inside], col[inside]]
        lit += (q[:, 2] <= occluder + bias).astype(float)
    return lit / len(taps)


def _labels_and_edges(scene: Scene, r: Raster, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Part index map, region map and edge map of a raster (``normals`` : (H, W, 3))."""
    hit = r.hit
    kind_is_part = np.array([s.kind == PART for s in scene.surfaces])
    part_of_surface = np.array([s.part for s in scene.surfaces])
    owner = np.where(hit, scene.owner[np.maximum(r.face, 0)], -1)
    is_part = hit & kind_is_part[np.maximum(owner, 0)]
    part = np.where(is_part, part_of_surface[np.maximum(owner, 0)], -1)
    region = np.where(is_part, scene.region[np.maximum(r.face, 0)], -1)
    depth = np.where(hit, r.depth, 0.0)
    label = np.where(is_part, part * 4 + region, -1)
    edges = np.zeros(part.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(1, None), slice(None, -1)
        la, lb = label[tuple(a)], label[tuple(b)]
        either = (la >= 0) | (lb >= 0)
        jump = np.abs(depth[tuple(a)] - depth[tuple(b)]) > 0.02 * np.maximum(depth[tuple(a)], depth[tuple(b)])
        crease = np.einsum("ijk,ijk->ij", normals[tuple(a)], normals[tuple(b)]) < math.cos(math.radians(30))
        e = either & ((la != lb) | jump | crease)
        edges[tuple(a)] |= e
        edges[tuple(b)] |= e
    return part, region, edges


def render_scene(scene: Scene, supersample: int = SUPERSAMPLE) -> SceneRender:
    """Pixels and ground truth of a scene at the camera's resolution."""
    cam = scene.camera
    rot = np.asarray(cam.world_from_camera)[:3, :3]
    vc = world_to_camera(scene.vertices, cam.world_from_camera)
    k = _intrinsics(cam)

    # Ground truth: one sample per pixel centre, the exact definition of a mask pixel.
    gt = rasterize(vc, scene.faces, k)
    gt_normals = pixel_normals(gt, vc, scene.faces)
    part, region, edges = _labels_and_edges(scene, gt, gt_normals)
    depth = np.where(part >= 0, gt.depth, 0.0).astype(np.float32)

    ks = k.scaled(supersample)
    if supersample == 1:
        r, normals = gt, gt_normals
    else:
        r = rasterize(vc, scene.faces, ks)
        normals = pixel_normals(r, vc, scene.faces)
    if scene.style == "sketch":
        img = _sketch(scene, r, normals, ks, supersample)
    else:
        img = _photo(scene, r, normals, ks, rot)
    h, w = k.height, k.width
    if supersample > 1:
        img = img.reshape(h, supersample, w, supersample, 3).mean(axis=(1, 3))
    img = _post(scene, img)
    return SceneRender(img, part.astype(np.int16), region.astype(np.int8), depth, edges)


def _photo(scene: Scene, r: Raster, normals: np.ndarray, k: Intrinsics, rot: np.ndarray) -> np.ndarray:
    hit = r.hit
    rays = _rays(k)
    img = _background(scene, k)
    if not hit.any():
        return img
    f = r.face[hit]
    b = r.bary[hit]
    cam_pts = rays[hit] * r.depth[hit][:, None]
    world = cam_pts @ rot.T + np.asarray(scene.camera.world_from_camera)[:3, 3]
    normals = normals[hit]
    view = -cam_pts / np.linalg.norm(cam_pts, axis=1, keepdims=True)
    crd = np.einsum("pk,pkj->pj", b, scene.coords[scene.faces[f]])
    s_along, ang = crd[:, 0], np.arctan2(crd[:, 2], crd[:, 1])
    owner = scene.owner[f]
    n = len(f)
    albedo = np.zeros((n, 3))
    spec, shin, metal = np.zeros(n), np.ones(n), np.zeros(n)
    for i, surf in enumerate(scene.surfaces):
        sel = owner == i
        if not sel.any():
            continue
        if surf.kind == PART:
            albedo[sel] = surf.texture.albedo(s_along[sel], ang[sel], world[sel])
        else:
            # Not swept: planar texture coordinates from the world position (200 mm tiles).
            u, v = (
                (world[sel, 2], world[sel, 0] + world[sel, 1]) if surf.kind == WALL else (world[sel, 0], world[sel, 1])
            )
            albedo[sel] = surf.texture.albedo(u / 200.0, v / 200.0 * math.pi, world[sel])
        spec[sel], shin[sel], metal[sel] = surf.specular, surf.shininess, surf.metallic
    shadow = np.ones((n, len(scene.lights)))
    shadow[:, 0] = _shadow(scene, world, scene.lights[0])
    lights_cam = [Light(tuple(np.asarray(li.direction) @ rot), li.color, li.intensity) for li in scene.lights]
    img[hit] = shade(normals, view, albedo, spec, shin, metal, lights_cam, ambient=scene.ambient, shadow=shadow)
    if "environment" in scene.photos:
        img[hit] += _reflection(scene.photos["environment"], normals, view, albedo, metal)
    return img


def _background(scene: Scene, k: Intrinsics) -> np.ndarray:
    """What no surface covers: the photographic style's backdrop, else a procedural room."""
    if "backdrop" not in scene.photos:
        return background(np.random.default_rng(scene.post["background_seed"]), k.width, k.height)
    img = scene.photos["backdrop"]
    if img.shape[:2] != (k.height, k.width):  # supersampled
        img = np.repeat(np.repeat(img, k.height // img.shape[0], 0), k.width // img.shape[1], 1)
    return np.array(img, dtype=float)


def _reflection(env: np.ndarray, normals, view, albedo, metal) -> np.ndarray:
    """Metal mirrors its surroundings: the environment photo looked up along the
    reflected ray (an equirectangular map around the camera), tinted by the albedo."""
    r = 2 * np.einsum("pj,pj->p", normals, view)[:, None] * normals - view
    u = (np.arctan2(r[:, 0], -r[:, 2]) / (2 * math.pi) + 0.5) % 1.0
    v = np.arccos(np.clip(r[:, 1], -1, 1)) / math.pi
    h, w = env.shape[:2]
    px = env[np.clip((v * (h - 1)).astype(int), 0, h - 1), np.clip((u * (w - 1)).astype(int), 0, w - 1)]
    return (0.8 * metal)[:, None] * albedo * px


def _sketch(scene: Scene, r: Raster, normals: np.ndarray, k: Intrinsics, supersample: int) -> np.ndarray:
    from scipy.ndimage import binary_dilation

    _, _, edges = _labels_and_edges(scene, r, normals)
    px = scene.post["line_px"] * supersample
    if px > 1.5:
        edges = binary_dilation(edges, iterations=int(round(px / 2)))
    rng = np.random.default_rng(scene.post["background_seed"])
    paper = np.array([0.95, 0.93, 0.88]) * rng.uniform(0.85, 1.0)
    yy, xx = np.mgrid[0 : k.height, 0 : k.width]
    grain = value_noise(np.column_stack([xx.ravel(), yy.ravel()]) / 3.0, int(rng.integers(1 << 30)), octaves=1)
    img = np.broadcast_to(paper, (k.height, k.width, 3)) * (0.95 + 0.05 * grain.reshape(k.height, k.width, 1))
    ink = scene.post["line_gray"]
    return np.where(edges[..., None], ink, img)


def _post(scene: Scene, img: np.ndarray) -> np.ndarray:
    """Camera effects on linear RGB (H, W, 3) -> sRGB uint8 (JPEG comes on saving)."""
    from scipy.ndimage import gaussian_filter

    p = scene.post
    img = img * p["exposure"] * np.asarray(p["white_balance"])
    if p.get("vignette", 0) > 0:  # light falls off towards the corners
        h, w = img.shape[:2]
        yy, xx = np.mgrid[0:h, 0:w]
        rr = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.5 * (w * w + h * h) / 2)
        img = img * (1 - p["vignette"] * rr)[..., None]
    if p.get("resample", 1.0) > 1.0:  # a small photo, enlarged
        img = _low_resolution(img, p["resample"])
    if p["blur"] > 0:
        img = gaussian_filter(img, sigma=(p["blur"], p["blur"], 0))
    out = linear_to_srgb(img)
    if p["noise"] > 0:
        out = out + np.random.default_rng(scene.seed).normal(0, p["noise"], out.shape)
    return np.round(np.clip(out, 0, 1) * 255).astype(np.uint8)


def _low_resolution(img: np.ndarray, factor: float) -> np.ndarray:
    from PIL import Image

    h, w = img.shape[:2]
    small = (max(8, round(w / factor)), max(8, round(h / factor)))
    out = []
    for c in range(3):
        ch = Image.fromarray(img[..., c].astype(np.float32)).resize(small, Image.Resampling.BILINEAR)
        out.append(np.asarray(ch.resize((w, h), Image.Resampling.BICUBIC)))
    return np.stack(out, -1)


def instance_masks(scene: Scene, rendered: SceneRender, rng: np.random.Generator, min_pixels: int) -> list[dict]:
    """Instances in the mask-directory convention, numbered per class in shuffled order.

    A body mask is every visible pixel of its part (its visible profile included); a
    profile mask is the visible pixels of one end cap. Instances with fewer than
    ``min_pixels`` visible pixels are left out (and listed as hidden in scene.json).
    """
    found = []
    for i, p in enumerate(scene.graph.parts):
        kind = "cylinder" if p.kind is PartKind.CYLINDER else "cuboid"
        body = rendered.part == i
        found.append({"class": f"{kind}_body", "part": p.name, "cap": None, "mask": body})
        for cap, reg in (("start", Region.START_CAP), ("end", Region.END_CAP)):
            found.append(
                {"class": f"{kind}_profile", "part": p.name, "cap": cap, "mask": body & (rendered.region == reg)}
            )
    for inst in found:
        inst["pixels"] = int(inst["mask"].sum())
    visible = [x for x in found if x["pixels"] >= min_pixels]
    for cls in ("cylinder_body", "cylinder_profile", "cuboid_body", "cuboid_profile"):
        members = [x for x in visible if x["class"] == cls]
        for number, idx in enumerate(rng.permutation(len(members))):
            members[idx]["file"] = f"{cls}_{number}.png"
    return found
