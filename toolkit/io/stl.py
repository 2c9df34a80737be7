"""Binary STL: :func:`write_stl`, :func:`stl_bytes`, :func:`read_stl`.

Binary STL stores every triangle on its own: a float32 normal, three float32 corners and a
uint16 attribute, after an 80-byte header and a uint32 triangle count. It has no shared
vertices and no units; printers and slicers take the numbers as millimetres.

Writing is done with numpy here rather than through trimesh so that the bytes are fully ours:
deterministic (no time stamp, fixed header) and atomic. Reading merges corners with identical
float32 coordinates into one vertex, so the result is an indexed :class:`~toolkit.mesh.Mesh`
whose topology can be checked. ASCII STL is not supported (it is detected and refused with an
:class:`~toolkit.errors.InputError`): every file this toolkit writes is binary.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from toolkit.errors import InputError
from toolkit.io.atomic import atomic_path
from toolkit.mesh import Mesh

HEADER_BYTES = 80
RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
"""One binary STL triangle record: 50 bytes, little-endian."""


def _header(name: str) -> bytes:
    text = name.encode("ascii", errors="replace")
    # Readers sniff "solid" at the start for ASCII STL; never begin a binary header with it.
    if text[:5].lower() == b"solid":
        text = b"binary " + text
    return text[:HEADER_BYTES].ljust(HEADER_BYTES, b" ")


def stl_bytes(mesh: Mesh, name: str = "embryo-toolkit") -> bytes:
    """The binary STL bytes of ``mesh`` (see :func:`write_stl`)."""
    records = np.zeros(len(mesh.faces), dtype=RECORD)
    records["normal"] = mesh.face_normals
    records["corners"] = mesh.vertices[mesh.faces]
    count = np.array([len(mesh.faces)], dtype="<u4").tobytes()
    return _header(name) + count + records.tobytes()


def write_stl(mesh: Mesh, path: str | os.PathLike[str], name: str = "embryo-toolkit") -> Path:
    """Write ``mesh`` to ``path`` as binary STL, atomically.

    The same mesh and name always give the same bytes: the header is ``name`` (ASCII, padded
    with spaces to 80 bytes, never starting with ``solid``), normals are the unit face normals
    (zero for degenerate triangles), and attributes are 0.

    Parameters
    ----------
    mesh : Mesh
        Coordinates are taken as millimetres (see :func:`scale_to`) and rounded to float32.
    path : path-like
    name : str
        Text for the 80-byte header.

    Returns
    -------
    Path
        ``path``.
    """
    data = stl_bytes(mesh, name)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def indexed(corners: np.ndarray) -> Mesh:
    """An indexed mesh from (m, 3, 3) triangle corners, merging identical float32 points.

    Vertices are numbered in order of first appearance (corner by corner, triangle by
    triangle), so the result does not depend on how the corners' coordinates sort.
    """
    flat = np.ascontiguousarray(np.asarray(corners, dtype=np.float32).reshape(-1, 3))
    # Merge on the bit patterns, after turning -0.0 into 0.0: "identical coordinates".
    flat = flat + np.float32(0.0)
    keys = flat.view(np.dtype((np.void, 12))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    vertices = flat[first[order]].astype(np.float64)
    return Mesh(vertices, rank[inverse.ravel()].reshape(-1, 3))


def float32_round_trip(mesh: Mesh) -> Mesh:
    """``mesh`` as binary STL stores it and :func:`read_stl` reads it back (no file)."""
    return indexed(mesh.vertices[mesh.faces])


def read_stl(path: str | os.PathLike[str]) -> Mesh:
    """Read a binary STL file into an indexed mesh (see :func:`indexed`).

    Raises
    ------
    InputError
        The file is missing, ASCII STL, truncated or too long for its triangle count, has no
        triangles, or has non-finite coordinates.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"STL file not found: {path}")
    data = path.read_bytes()
    size = len(data)
    if size < HEADER_BYTES + 4:
        if data.lstrip()[:5].lower() == b"solid":
            raise InputError(f"{path}: ASCII STL is not supported; expected binary STL")
        raise InputError(f"{path}: file has {size} bytes; expected at least 84 (80-byte header "
                         "and triangle count) for binary STL")
    count = int(np.frombuffer(data, dtype="<u4", count=1, offset=HEADER_BYTES)[0])
    expected = HEADER_BYTES + 4 + RECORD.itemsize * count
    if size != expected:
        # Binary files may start with "solid" too; only call it ASCII when sizes disagree.
        if data.lstrip()[:5].lower() == b"solid" and b"facet" in data[:4096]:
            raise InputError(f"{path}: ASCII STL is not supported; expected binary STL")
        raise InputError(f"{path}: file has {size} bytes; expected 84 + 50 x {count} = "
                         f"{expected} for {count} triangles")
    if count == 0:
        raise InputError(f"{path}: STL has no triangles; expected a triangle mesh")
    records = np.frombuffer(data, dtype=RECORD, count=count, offset=HEADER_BYTES + 4)
    corners = records["corners"]
    if not np.all(np.isfinite(corners)):
        raise InputError(f"{path}: STL has NaN or infinite coordinates; expected finite numbers")
    return indexed(corners)
