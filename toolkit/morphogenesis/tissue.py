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


def face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3): cross product of each face's two edges (twice the area times the normal)."""
    a = vertices[faces[:, 0]]
    return np.cross(vertices[faces[:, 1]] - a, vertices[faces[:, 2]] - a)


def vertex_normals(cross: np.ndarray, incidence: sp.csr_matrix) -> np.ndarray:
    """(n, 3): area-weighted unit vertex normals from face cross products."""
    acc = incidence @ cross
    return acc / np.linalg.norm(acc, axis=1, keepdims=True).clip(1e-300)


def face_to_vertex(values: np.ndarray, areas: np.ndarray, incidence: sp.csr_matrix) -> np.ndarray:
    """Area-weighted average of per-face ``values`` over the faces around each vertex."""
    weights = incidence @ areas
    weighted = incidence @ (values * (areas if values.ndim == 1 else areas[:, None]))
    return weighted / (weights if values.ndim == 1 else weights[:, None])
