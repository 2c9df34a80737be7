"""The developing tissue: the arrays one growth cycle reads and writes.

A :class:`Tissue` is a frozen bundle of plain arrays. Each process is a function from a tissue
(plus what it needs) to a new tissue, so a cycle reads as a pipeline and nothing is mutated
behind anyone's back.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from toolkit.mesh import Mesh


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
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: np.ndarray
    concentration: np.ndarray

    @classmethod
    def from_mesh(cls, mesh: Mesh, n_species: int) -> Tissue:
        """Fresh tissue on ``mesh``: material directions seen from its centroid, no morphogen."""
        v = np.array(mesh.vertices)
        centred = v - mesh.vertices.mean(axis=0)
        material = centred / np.linalg.norm(centred, axis=1, keepdims=True).clip(1e-12)
        conc = np.zeros((len(mesh.faces), n_species))
        return cls(v, np.array(mesh.faces), material, conc)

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


def norms(a: np.ndarray) -> np.ndarray:
    """(k,) Euclidean length of each row of a (k, 3) array."""
    return np.sqrt(np.einsum("ij,ij->i", a, a))


def face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3): cross product of each face's two edges (twice the area times the normal)."""
    a = vertices[faces[:, 0]]
    return cross(vertices[faces[:, 1]] - a, vertices[faces[:, 2]] - a)


def vertex_normals(face_crosses: np.ndarray, incidence: sp.csr_matrix) -> np.ndarray:
    """(n, 3): area-weighted unit vertex normals from face cross products."""
    acc = incidence @ face_crosses
    return acc / norms(acc)[:, None].clip(1e-300)


def face_to_vertex(values: np.ndarray, areas: np.ndarray, incidence: sp.csr_matrix) -> np.ndarray:
    """Area-weighted average of per-face ``values`` over the faces around each vertex."""
    weights = incidence @ areas
    weighted = incidence @ (values * (areas if values.ndim == 1 else areas[:, None]))
    return weighted / (weights if values.ndim == 1 else weights[:, None])
