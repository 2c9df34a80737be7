"""The :class:`Mesh` value object: a triangle mesh as two plain arrays.

Derived quantities (normals, areas, volume, edges) are computed on first use and cached; the
arrays themselves are read-only, so a mesh can be shared freely. Two meshes *correspond* when
their ``faces`` arrays are equal: vertex ``k`` of one is vertex ``k`` of the other, which is what
morphing and principal components need.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from toolkit.errors import InputError

if TYPE_CHECKING:
    import trimesh

    from toolkit.meshcheck import MeshReport


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float64 array
        Vertex positions.
    faces : (m, 3) int64 array
        Vertex indices of each triangle, counter-clockwise seen from outside.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise InputError(f"mesh vertices have shape {vertices.shape}; expected (n, 3)")
        if faces.size == 0:
            faces = faces.reshape(0, 3)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise InputError(f"mesh faces have shape {faces.shape}; expected (m, 3) triangles")
        if not np.issubdtype(faces.dtype, np.integer):
            raise InputError(f"mesh faces have dtype {faces.dtype}; expected integers")
        if not np.all(np.isfinite(vertices)):
            raise InputError("mesh vertices contain NaN or infinite coordinates")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise InputError(
                f"mesh faces index vertex {int(faces.max())} or {int(faces.min())}; "
                f"expected indices in [0, {len(vertices) - 1}]"
            )
        object.__setattr__(self, "vertices", _readonly(vertices))
        object.__setattr__(self, "faces", _readonly(faces.astype(np.int64)))

    # -- derived geometry -------------------------------------------------------------------

    @cached_property
    def _face_cross(self) -> np.ndarray:
        v = self.vertices[self.faces]
        return _readonly(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))

    @cached_property
    def face_areas(self) -> np.ndarray:
        """(m,) float64: area of each triangle."""
        return _readonly(0.5 * np.linalg.norm(self._face_cross, axis=1))

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(m, 3) float64: unit normal of each triangle (zero for a degenerate one)."""
        norm = np.linalg.norm(self._face_cross, axis=1, keepdims=True)
        return _readonly(np.divide(self._face_cross, norm, out=np.zeros_like(self._face_cross),
                                   where=norm > 0))

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """(n, 3) float64: area-weighted unit normal at each vertex."""
        acc = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(acc, self.faces[:, k], self._face_cross)
        norm = np.linalg.norm(acc, axis=1, keepdims=True)
        return _readonly(np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0))

    @cached_property
    def face_centroids(self) -> np.ndarray:
        """(m, 3) float64: centroid of each triangle."""
        return _readonly(self.vertices[self.faces].mean(axis=1))

    @property
    def area(self) -> float:
        """Total surface area."""
        return float(self.face_areas.sum())

    @property
    def volume(self) -> float:
        """Enclosed volume (signed: positive for outward-wound closed meshes)."""
        v = self.vertices[self.faces]
        return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: minimum and maximum corner of the bounding box."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def extents(self) -> np.ndarray:
        """(3,) float64: size of the bounding box along x, y and z."""
        return np.ptp(self.vertices, axis=0)

    # -- topology ---------------------------------------------------------------------------

    @cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) int64: unique undirected edges, each as (low, high) vertex index, sorted."""
        half = np.sort(self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        return _readonly(np.unique(half, axis=0))

    @property
    def euler_characteristic(self) -> int:
        """V - E + F over the vertices that faces use."""
        used = np.unique(self.faces).size
        return int(used - len(self.edges) + len(self.faces))

    @cached_property
    def report(self) -> MeshReport:
        """Whether this is a sound solid: :func:`toolkit.meshcheck.check`, computed once.

        A mesh never changes, so neither does its report; and the report travels with the
        mesh (it is pickled with it), so a mesh checked on the worker that grew it is not
        checked again where it is written.
        """
        from toolkit.meshcheck import examine

        return examine(self)

    def corresponds(self, other: Mesh) -> bool:
        """Whether ``other`` has the same vertex count and the same ``faces`` array."""
        return len(self.vertices) == len(other.vertices) and np.array_equal(
            self.faces, other.faces
        )

    # -- construction -----------------------------------------------------------------------

    def with_vertices(self, vertices: np.ndarray) -> Mesh:
        """A mesh with the same faces and new vertex positions (correspondence kept)."""
        return Mesh(vertices, self.faces)

    def to_trimesh(self) -> trimesh.Trimesh:
        """A :class:`trimesh.Trimesh` with the same arrays (``process=False``: nothing merged)."""
        import trimesh

        return trimesh.Trimesh(
            vertices=np.array(self.vertices), faces=np.array(self.faces), process=False
        )

    def __repr__(self) -> str:
        return f"Mesh(vertices={len(self.vertices)}, faces={len(self.faces)})"


def icosahedron(radius: float = 1.0) -> Mesh:
    """The regular icosahedron with circumradius ``radius``, outward-wound.

    Parameters
    ----------
    radius : float
        Distance from the centre to each of the 12 vertices.
    """
    phi = (1.0 + np.sqrt(5.0)) / 2.0
    v = np.array(
        [[-1, phi, 0], [1, phi, 0], [-1, -phi, 0], [1, -phi, 0],
         [0, -1, phi], [0, 1, phi], [0, -1, -phi], [0, 1, -phi],
         [phi, 0, -1], [phi, 0, 1], [-phi, 0, -1], [-phi, 0, 1]],
        dtype=np.float64,
    )
    v *= radius / np.linalg.norm(v[0])
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
         [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
         [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
         [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.int64,
    )
    return Mesh(v, f)
