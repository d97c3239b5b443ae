"""Built model -> files: STEP (named, coloured parts), STL, 3MF, GLB and parts.json.

Every writer raises :class:`ExportError` on failure (none returns a status flag).
``write_outputs`` stages the whole set and moves it into the output folder only when
every file is written (see :mod:`autosweep_cad.staging`).

* ``model.step``: one flat assembly, one labelled solid per part, colours as sRGB.
* ``model.stl``: binary, millimetres, every part a closed shell.
* ``model.3mf``: one printable object whose volumes are the named parts, so a slicer
  keeps their relative placement.
* ``model.glb``: one named node per part, for viewers; with a photo and its camera,
  textured from the photo (:mod:`autosweep_cad.files.texture`).
* ``parts.json``: the normalized part graph.
* ``model_build123d.py`` and ``model_cadquery.py``: standalone parametric scripts that
  rebuild the solids (:mod:`autosweep_cad.files.scripts`).
"""

from __future__ import annotations

import io
import struct
import zipfile
from collections.abc import Callable, Iterable, Sequence
from enum import Enum
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from autosweep_cad.errors import ExportError
from autosweep_cad.graph.tube import TriMesh, mesh_part
from autosweep_cad.solids.build import Model
from autosweep_cad.staging import staged_dir

__all__ = ["Format", "mesh_model", "write_3mf", "write_glb", "write_into", "write_outputs", "write_step", "write_stl"]

DEFAULT_GREY = "#B4B4B4"


class Format(str, Enum):
    """Output files ``write_outputs`` can produce."""

    STEP = "step"
    STL = "stl"
    THREEMF = "3mf"
    GLB = "glb"
    GRAPH = "json"
    SCRIPTS = "py"


FILENAMES = {
    Format.STEP: "model.step",
    Format.STL: "model.stl",
    Format.THREEMF: "model.3mf",
    Format.GLB: "model.glb",
    Format.GRAPH: "parts.json",
    Format.SCRIPTS: "model_build123d.py",  # and model_cadquery.py
}


def mesh_model(model: Model) -> list[tuple[str, TriMesh]]:
    """One closed mesh per part, named."""
    return [(bp.name, mesh_part(bp.part)) for bp in model.parts]


def write_step(model: Model, path: Path) -> None:
    from build123d import Unit, export_step

    try:
        ok = export_step(model.compound(), str(path), unit=Unit.MM)
    except Exception as err:  # OCP raises several unrelated types here
        raise ExportError(str(path), f"STEP export failed ({err})") from err
    if not ok or not Path(path).is_file():
        raise ExportError(str(path), "STEP export failed")


def write_stl(meshes: Sequence[tuple[str, TriMesh]], path: Path, *, title: str = "autosweep") -> None:
    """Binary STL of all meshes (one closed shell per part)."""
    tris = np.concatenate([m.vertices[m.faces] for _, m in meshes]).astype(np.float32)
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    record = np.zeros(len(tris), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    record["n"] = normals
    record["v"] = tris
    header = f"{title} binary STL, units mm".encode("ascii", "replace")[:80].ljust(80, b" ")
    try:
        with open(path, "wb") as fh:
            fh.write(header)
            fh.write(struct.pack("<I", len(tris)))
            fh.write(record.tobytes())
    except OSError as err:
        raise ExportError(str(path), f"cannot write STL ({err.strerror})") from err


_CONTENT_TYPES = """<?xml version="1.0" encoding="UTF-8"?>
<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">
 <Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>
 <Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>
</Types>
"""
_RELS = """<?xml version="1.0" encoding="UTF-8"?>
<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">
 <Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>
</Relationships>
"""


_PRUSA_NS = "http://schemas.slic3r.org/3mf/2017/06"
#: One vertex and one triangle of a 3MF mesh, as %-formats (``{part}``: its base material).
_VERTEX = '<vertex x="%.6f" y="%.6f" z="%.6f"/>\n'
_TRIANGLE = '<triangle v1="%d" v2="%d" v3="%d" pid="1" p1="{part}"/>\n'


def write_3mf(
    meshes: Sequence[tuple[str, TriMesh]],
    colors: Sequence[str | None],
    path: Path,
    *,
    title: str,
    objects: Sequence[tuple[str, Sequence[int]]] | None = None,
) -> None:
    """3MF printable objects whose volumes are the named parts.

    Slicers drop separate 3MF objects onto the bed one by one, so parts that must keep
    their placement go into one mesh object: by default every mesh, in one object named
    ``title``. ``objects`` (object name, indices into ``meshes``) splits them into several
    objects instead, for pieces that do not touch and are each to lie on the bed. The
    names survive twice: as the core spec's base materials (one per part, with its
    colour, assigned per triangle; any 3MF reader sees them) and as PrusaSlicer's volume
    table (``Metadata/Slic3r_PE_model.config``), which PrusaSlicer, OrcaSlicer and Bambu
    Studio read as named parts of an object.
    """
    groups = [(title, list(range(len(meshes))))] if objects is None else [(n, list(ks)) for n, ks in objects]
    out = io.StringIO()
    out.write('<?xml version="1.0" encoding="UTF-8"?>\n')
    out.write(
        '<model unit="millimeter" xml:lang="en-US" '
        f'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02" xmlns:slic3rpe="{_PRUSA_NS}">\n'
    )
    out.write('<metadata name="slic3rpe:Version3mf">1</metadata>\n')
    out.write(f'<metadata name="Title">{escape(title)}</metadata>\n')
    out.write('<metadata name="Application">autosweep-cad</metadata>\n<resources>\n<basematerials id="1">\n')
    for (name, _), color in zip(meshes, colors):
        out.write(f'<base name={quoteattr(name)} displaycolor="{(color or DEFAULT_GREY).upper()}FF"/>\n')
    out.write("</basematerials>\n")
    config = ['<?xml version="1.0" encoding="UTF-8"?>\n<config>\n']
    for object_id, (object_name, members) in enumerate(groups, start=2):
        out.write(f'<object id="{object_id}" type="model" name={quoteattr(object_name)}><mesh><vertices>\n')
        for k in members:
            # One %-format over the whole mesh, not an f-string per vertex: the same text, faster.
            v = meshes[k][1].vertices
            out.write(_VERTEX * len(v) % tuple(v.ravel().tolist()))
        out.write("</vertices><triangles>\n")
        config.append(f'<object id="{object_id}" instances_count="1">\n')
        config.append(f'<metadata type="object" key="name" value={quoteattr(object_name)}/>\n')
        vertex_offset = triangle_offset = 0
        for k in members:
            name, mesh = meshes[k]
            triangle = _TRIANGLE.replace("{part}", str(k))
            out.write(triangle * len(mesh.faces) % tuple((mesh.faces + vertex_offset).ravel().tolist()))
            last = triangle_offset + len(mesh.faces) - 1
            config.append(
                f'<volume firstid="{triangle_offset}" lastid="{last}">\n'
                f'<metadata type="volume" key="name" value={quoteattr(name)}/>\n'
                '<metadata type="volume" key="volume_type" value="ModelPart"/>\n</volume>\n'
            )
            vertex_offset += len(mesh.vertices)
            triangle_offset += len(mesh.faces)
        out.write("</triangles></mesh></object>\n")
        config.append("</object>\n")
    out.write("</resources>\n<build>")
    out.writelines(f'<item objectid="{object_id}"/>' for object_id in range(2, 2 + len(groups)))
    out.write("</build>\n</model>\n")
    config.append("</config>\n")
    try:
        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("[Content_Types].xml", _CONTENT_TYPES)
            zf.writestr("_rels/.rels", _RELS)
            zf.writestr("3D/3dmodel.model", out.getvalue())
            zf.writestr("Metadata/Slic3r_PE_model.config", "".join(config))
    except OSError as err:
        raise ExportError(str(path), f"cannot write 3MF ({err.strerror})") from err


def write_glb(
    meshes: Sequence[tuple[str, TriMesh]], colors: Sequence[str | None], path: Path, *, textures=None
) -> None:
    """Binary glTF, one named node per part (trimesh does the glTF encoding).

    ``textures``, one :class:`autosweep_cad.files.texture.PartTexture` per part (or None), gives
    each part texture coordinates into a shared photo.
    """
    import trimesh

    scene = trimesh.Scene()
    photo = None
    if textures is not None:
        from PIL import Image

        # One material for every part, so the GLB holds the photo once. trimesh embeds an
        # image marked JPEG as JPEG and any other as PNG: the texture is a photo, which
        # JPEG suits, and it encodes about ten times faster (PNG took most of the GLB's
        # time in a warm run).
        image = Image.fromarray(textures[0].image)
        image.format = "JPEG"
        photo = trimesh.visual.material.PBRMaterial(
            name="photo", baseColorTexture=image, metallicFactor=0.0, roughnessFactor=0.8
        )
    for k, ((name, mesh), color) in enumerate(zip(meshes, colors)):
        if textures is not None:
            tex = textures[k]
            material = photo
            tm = trimesh.Trimesh(tex.vertices, tex.faces, process=False)
            tm.visual = trimesh.visual.TextureVisuals(uv=tex.uv, material=material)
        else:
            rgb = [int((color or DEFAULT_GREY)[i : i + 2], 16) for i in (1, 3, 5)]
            material = trimesh.visual.material.PBRMaterial(
                name=name, baseColorFactor=[*rgb, 255], metallicFactor=0.0, roughnessFactor=0.6
            )
            tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
            tm.visual = trimesh.visual.TextureVisuals(material=material)
        scene.add_geometry(tm, node_name=name, geom_name=name)
    try:
        Path(path).write_bytes(scene.export(file_type="glb"))
    except OSError as err:
        raise ExportError(str(path), f"cannot write GLB ({err.strerror})") from err


def write_into(
    model: Model, folder: Path, formats: Iterable[Format] = tuple(Format), *, photo: np.ndarray | None = None
) -> list[str]:
    """Write the chosen files into ``folder`` (a staging folder); returns their names.

    ``photo`` : (h, w, 3) uint8, the image the graph's camera saw: ``model.glb`` is then
    textured from it (a graph without a camera keeps the plain colours).
    """
    formats = list(formats)
    meshes = mesh_model(model) if {Format.STL, Format.THREEMF, Format.GLB} & set(formats) else []
    colors = [bp.part.color for bp in model.parts]
    names: list[str] = []
    for fmt in formats:
        target = folder / FILENAMES[fmt]
        if fmt is Format.STEP:
            write_step(model, target)
        elif fmt is Format.STL:
            write_stl(meshes, target, title=model.graph.name)
        elif fmt is Format.THREEMF:
            write_3mf(meshes, colors, target, title=model.graph.name)
        elif fmt is Format.GLB:
            textures = None
            if photo is not None and model.graph.camera is not None:
                from autosweep_cad.files.texture import project_photo

                textures = project_photo(model.graph, meshes, photo)
            write_glb(meshes, colors, target, textures=textures)
        elif fmt is Format.GRAPH:
            target.write_text(model.graph.to_json())
        elif fmt is Format.SCRIPTS:
            from autosweep_cad.files.scripts import write_scripts

            names.extend(write_scripts(model.graph, folder))
            continue
        names.append(FILENAMES[fmt])
    return names


def write_outputs(
    model: Model,
    out_dir: Path,
    formats: Iterable[Format] = tuple(Format),
    *,
    extra: Callable[[Path], list[str]] | None = None,
) -> list[Path]:
    """Write the chosen files into ``out_dir`` atomically; returns their final paths.

    ``extra`` : called with the staging folder after the model's files are written, it
    writes more files into it (the CLI's ``preview.png``) and returns their names; they
    land with the rest, or, when it raises, nothing does.
    """
    with staged_dir(Path(out_dir)) as stage:
        names = write_into(model, stage, formats)
        if extra is not None:
            names.extend(extra(stage))
    return [Path(out_dir) / n for n in names]
