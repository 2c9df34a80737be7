"""The developing tissue: the arrays one growth cycle reads and writes.

A :class:`Tissue` is a frozen bundle of plain arrays. Each process is a function from a tissue
(plus what it needs) to a new tissue, so a cycle reads as a pipeline and nothing is mutated
behind anyone's back.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Generic, TypeVar

import numpy as np
import scipy.sparse as sp

from toolkit.mesh import Mesh
from toolkit.morphogenesis.topology import Topology


@dataclass(frozen=True)
class Tissue:
    """State of a growing embryo.

    Attributes
    ----------
    vertices : (n, 3) float64
        Vertex positions.
    faces : (m, 3) int64
        Cells (triangles), outward-wound.
    material : (n, 3) float64
        Unit direction of each vertex's tissue on the ancestor: where it came from. Sources
        secrete by material direction, so they move with the tissue they belong to.
    concentration : (m, s) float64
        Concentration of each morphogen species in each cell.
    rest : (n,) float64
        Rest curvature of the tissue at each vertex: the depth of the vertex below the centroid
        of its neighbours, over the square of its mean edge length (so that it does not change
        when cells divide). Surface stiffness pulls the tissue toward this shape, not toward a
        flat sheet, so an ancestor keeps its own form; plasticity lets the rest shape follow
        what growth made.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: np.ndarray
    concentration: np.ndarray
    rest: np.ndarray

    @classmethod
    def from_mesh(cls, mesh: Mesh, n_species: int, rest: np.ndarray | None = None) -> Tissue:
        """Fresh tissue on ``mesh``: material directions seen from its centroid, no morphogen.

        ``rest`` is the rest curvature of each vertex; by default ``mesh``'s own shape.
        """
        v = np.array(mesh.vertices)
        centred = v - mesh.vertices.mean(axis=0)
        material = centred / np.linalg.norm(centred, axis=1, keepdims=True).clip(1e-12)
        conc = np.zeros((len(mesh.faces), n_species))
        faces = np.array(mesh.faces)
        if rest is None:
            rest = umbrella_curvature(v, faces, Topology.of(faces, len(v)))
        return cls(v, faces, material, conc, np.array(rest, dtype=np.float64))

    def with_(self, **changes: np.ndarray) -> Tissue:
        return replace(self, **changes)

    def mesh(self) -> Mesh:
        return Mesh(self.vertices, self.faces)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (k, 3) arrays (several times faster than ``np.cross``)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) dot product of each row of two (k, 3) float arrays.

    Exactly what ``np.einsum("ij,ij->i", a, b)`` gives (and what the growth cycle computed
    with it), three times faster: einsum's SIMD loop adds ``x0*y0 + x2*y2`` first (two lanes)
    where both rows' values lie side by side in memory, and left to right from zero where
    they do not; either way its sum starts from zero, which turns a -0.0 into 0.0. Float64
    arrays (the growth cycle's) go to a compiled loop, one pass instead of six."""
    paired = a.strides[1] == a.itemsize and b.strides[1] == b.itemsize
    if a.dtype == np.float64 and b.dtype == np.float64:
        from toolkit.morphogenesis import kernels  # numba loads with the first embryo

        return kernels.row_dots(a, b, paired)
    if paired:
        return ((a[:, 0] * b[:, 0] + a[:, 2] * b[:, 2]) + a[:, 1] * b[:, 1]) + 0.0
    return ((0.0 + a[:, 0] * b[:, 0]) + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2]


def norms(a: np.ndarray) -> np.ndarray:
    """(k,) Euclidean length of each row of a (k, 3) array."""
    return np.sqrt(dots(a, a))


# NumPy reduces along a short last axis ten times slower than it combines three columns;
# the results are the same (``max`` and ``min`` reduce left to right, as these do).

def row_any(a: np.ndarray) -> np.ndarray:
    """(k,) whether any entry of each row of a (k, 3) array is true."""
    return a[:, 0] | a[:, 1] | a[:, 2]


def row_max(a: np.ndarray) -> np.ndarray:
    """(k,) the largest entry of each row of a (k, 3) array."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def row_min(a: np.ndarray) -> np.ndarray:
    """(k,) the smallest entry of each row of a (k, 3) array."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


Result = TypeVar("Result")


class Recent(Generic[Result]):
    """The results of a function for the last few argument arrays, known by identity.

    One growth cycle asks for the same tissue's face cross products, vertex normals, cell
    sizes and body many times over (each process on its own); a tissue's arrays are never
    changed in place (a :class:`Tissue` is replaced, not edited), so the same array objects
    give the same answer. Arrays in results are made read-only, so no caller can change what
    the next one gets.
    """

    def __init__(self, size: int = 4) -> None:
        self._size = size
        self._items: list[tuple[tuple[object, ...], Result]] = []

    def get(self, *arguments: object) -> Result | None:
        """The result remembered for these very objects, or None."""
        for key, result in self._items:
            if all(a is b for a, b in zip(key, arguments, strict=True)):
                return result
        return None

    def put(self, arguments: tuple[object, ...], result: Result) -> Result:
        """Remember ``result`` for ``arguments`` (forgetting the oldest); returns it."""
        for part in result if isinstance(result, tuple) else (result,):
            if isinstance(part, np.ndarray):
                part.flags.writeable = False
        # A new list, not an edit: a thread reading the old one still sees whole entries.
        self._items = [(arguments, result), *self._items[: self._size - 1]]
        return result


_FACE_CROSSES: Recent[np.ndarray] = Recent()
_CELL_AREAS: Recent[np.ndarray] = Recent()
_VERTEX_NORMALS: Recent[np.ndarray] = Recent()


def cell_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) each cell's angle at each corner, degrees."""
    out = np.empty(faces.shape)
    for k in range(3):
        x = vertices[faces[:, (k + 1) % 3]] - vertices[faces[:, k]]
        y = vertices[faces[:, (k + 2) % 3]] - vertices[faces[:, k]]
        cos = dots(x, y) / (norms(x) * norms(y)).clip(1e-300)
        out[:, k] = np.degrees(np.arccos(cos.clip(-1.0, 1.0)))
    return out


def face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3): cross product of each face's two edges (twice the area times the normal).

    Read-only; the last few are remembered by the identity of ``vertices`` and ``faces``,
    which must therefore not be changed in place after the call (a tissue's never are).
    """
    known = _FACE_CROSSES.get(vertices, faces)
    if known is not None:
        return known
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    return _FACE_CROSSES.put((vertices, faces), kernels.face_cross(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.int64)))


def cell_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) area of each cell: half the length of its :func:`face_cross`.

    Read-only, and remembered as :func:`face_cross` is (each oriented process asks for the
    areas of the same tissue).
    """
    known = _CELL_AREAS.get(vertices, faces)
    if known is not None:
        return known
    return _CELL_AREAS.put((vertices, faces), 0.5 * norms(face_cross(vertices, faces)))


def vertex_normals(face_crosses: np.ndarray, incidence: sp.csr_matrix) -> np.ndarray:
    """(n, 3): area-weighted unit vertex normals from face cross products.

    Read-only, and remembered as :func:`face_cross` is.
    """
    known = _VERTEX_NORMALS.get(face_crosses, incidence)
    if known is not None:
        return known
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    return _VERTEX_NORMALS.put((face_crosses, incidence), kernels.vertex_normals(
        np.ascontiguousarray(face_crosses, dtype=np.float64), incidence.indptr,
        incidence.indices))


def face_to_vertex(values: np.ndarray, areas: np.ndarray, incidence: sp.csr_matrix) -> np.ndarray:
    """Area-weighted average of per-face ``values`` over the faces around each vertex."""
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    columns = np.ascontiguousarray(np.reshape(values, (len(values), -1)), dtype=np.float64)
    out = kernels.face_to_vertex(columns, np.ascontiguousarray(areas, dtype=np.float64),
                                 incidence.indptr, incidence.indices)
    return out[:, 0] if np.ndim(values) == 1 else out


def umbrella_curvature(vertices: np.ndarray, faces: np.ndarray, topology: Topology
                       ) -> np.ndarray:
    """(n,) depth of each vertex below its neighbours' centroid, over its squared edge length.

    Positive where the surface is convex (a sphere of radius ``R`` gives about ``1 / (2 R)``
    times the number of edges per unit length, i.e. a value that depends on shape, not on how
    finely the surface is divided).
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    normal = vertex_normals(face_cross(vertices, faces), topology.incidence)
    a = topology.adjacency
    return kernels.umbrella_curvature(
        vertices, a.indptr, a.indices, topology.degree, np.ascontiguousarray(normal),
        kernels.local_scale(vertices, topology.edges, topology.degree))
