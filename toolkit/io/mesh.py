"""Mesh files: OBJ read and written here (exactly, with normals); binary STL written by
:mod:`toolkit.io.stl`; STL, PLY, OFF and GLB read (and PLY, OFF, GLB written) through trimesh
with ``process=False`` so that no vertex is merged or reordered.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.io.atomic import atomic_path, write_text
from toolkit.io.sidecar import write_sidecar
from toolkit.mesh import Mesh

MESH_FORMATS = (".obj", ".stl", ".ply", ".off", ".glb")
"""File extensions the toolkit reads and writes."""


def read_mesh(path: str | os.PathLike[str], triangulate: bool = False) -> Mesh:
    """Read a triangle mesh from OBJ, STL, PLY, OFF or GLB.

    With ``triangulate``, an OBJ's polygons are split into triangle fans (safe for the convex
    faces modellers write); otherwise a face that is not a triangle is an error.

    Raises
    ------
    InputError
        The file is missing, of an unknown format, malformed, or not made of triangles.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise InputError(f"{path}: unsupported mesh format '{suffix}'; expected one of "
                         f"{', '.join(MESH_FORMATS)}")
    if not path.is_file():
        raise InputError(f"mesh file not found: {path}")
    mesh = _read_obj(path, triangulate) if suffix == ".obj" else _read_with_trimesh(path)
    if len(mesh.faces) == 0:
        raise InputError(f"{path}: mesh has no faces; expected a triangle mesh")
    return mesh


def _read_obj(path: Path, triangulate: bool = False) -> Mesh:
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text OBJ file (not UTF-8)") from None
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if parts[0] == "v":
            try:
                vertices.append([float(x) for x in parts[1:4]])
            except ValueError:
                raise InputError(f"{path}: line {number}: bad vertex {line.strip()!r}; "
                                 "expected 'v x y z'") from None
            if len(vertices[-1]) != 3:
                raise InputError(f"{path}: line {number}: vertex has "
                                 f"{len(vertices[-1])} coordinates; expected 3")
        elif parts[0] == "f":
            if len(parts) < 4 or (len(parts) > 4 and not triangulate):
                raise InputError(f"{path}: line {number}: face has {len(parts) - 1} vertices; "
                                 "expected triangles (3)")
            try:
                idx = [int(p.split("/")[0]) for p in parts[1:]]
            except ValueError:
                raise InputError(f"{path}: line {number}: bad face {line.strip()!r}; expected "
                                 "'f i j k' with vertex numbers") from None
            # OBJ numbers vertices from 1; negative numbers count back from the last vertex.
            corners = [i - 1 if i > 0 else len(vertices) + i for i in idx]
            faces += [[corners[0], corners[k], corners[k + 1]] for k in range(1, len(idx) - 1)]
    if not vertices:
        raise InputError(f"{path}: no vertices found; expected an OBJ mesh")
    f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if f.size and (f.min() < 0 or f.max() >= len(vertices)):
        raise InputError(f"{path}: a face refers to a vertex that does not exist (the file "
                         f"has {len(vertices)} vertices)")
    return Mesh(np.array(vertices, dtype=np.float64), f)


def _read_with_trimesh(path: Path) -> Mesh:
    import trimesh

    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many kinds; all mean "could not parse"
        raise InputError(f"{path}: could not read mesh ({exc})") from None
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))))
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))))
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"{path}: faces are not triangles; expected a triangle mesh")
    return Mesh(vertices, faces)


def obj_text(mesh: Mesh, normals: bool = True, comment: str | None = None,
             vertex_normals: np.ndarray | None = None) -> str:
    """The OBJ text of ``mesh``: shortest round-trip floats, so reading it back is exact.

    ``vertex_normals`` replaces the mesh's own (area-weighted) normals, e.g. a morph's
    interpolated ones.
    """
    lines = [f"# {line}" for line in (comment or "").splitlines()]
    lines.append(f"# {len(mesh.vertices)} vertices, {len(mesh.faces)} faces")
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    f = mesh.faces + 1
    if normals:
        source = mesh.vertex_normals if vertex_normals is None else vertex_normals
        n = np.round(source, 6) + 0.0  # + 0.0 turns -0.0 into 0.0
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in n.tolist()]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in f.tolist()]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in f.tolist()]
    return "\n".join(lines) + "\n"


def obj_file(mesh: Mesh, name: str) -> bytes:
    """The bytes :func:`write_mesh` writes for an ``.obj`` named ``name``, with vertex normals.

    ``mesh`` is checked first, as there (:class:`~toolkit.errors.UnsoundOutputError` naming
    ``name``). A function of the mesh alone, so that a build's workers can make its files
    and only the bytes need writing.
    """
    from toolkit.meshcheck import require_sound

    require_sound(mesh, name)
    return obj_text(mesh, comment=OBJ_COMMENT).encode()


OBJ_COMMENT = "written by embryo-toolkit"


def write_mesh(mesh: Mesh, path: str | os.PathLike[str],
               provenance: dict[str, Any] | None = None, normals: bool = True,
               vertex_normals: np.ndarray | None = None, refuse_unsound: bool = True) -> Path:
    """Write ``mesh`` to ``path`` (format from the extension) and its provenance sidecar.

    Every command writes its meshes through here, so this is where the rule "no command writes
    an unsound mesh" (DESIGN.md §5) is kept: an open, inverted or self-intersecting ``mesh``
    raises :class:`~toolkit.errors.UnsoundOutputError` before anything is written.

    Parameters
    ----------
    mesh : Mesh
    path : path-like
        ``.obj`` (with vertex normals unless ``normals=False``), ``.stl``, ``.ply``, ``.off``
        or ``.glb``.
    provenance : dict, optional
        Fields for the JSON sidecar written beside the file; no sidecar when None.
    refuse_unsound : bool
        Check the mesh first (:func:`toolkit.meshcheck.require_sound`). Only a test that
        needs a broken file on purpose turns this off.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise InputError(f"{path}: unsupported mesh format '{suffix}'; expected one of "
                         f"{', '.join(MESH_FORMATS)}")
    if refuse_unsound:
        from toolkit.meshcheck import require_sound

        require_sound(mesh, path.name)
    if suffix == ".obj":
        write_text(path, obj_text(mesh, normals=normals, comment=OBJ_COMMENT,
                                  vertex_normals=vertex_normals))
    elif suffix == ".stl":
        from toolkit.io.stl import write_stl

        write_stl(mesh, path)
    else:
        with atomic_path(path) as tmp:
            mesh.to_trimesh().export(tmp, file_type=suffix[1:])
    if provenance is not None:
        write_sidecar(path, provenance)
    return path
