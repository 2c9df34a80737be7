"""Connectivity of a closed triangle mesh, computed once per growth cycle.

Cells are triangles; two cells are neighbours when they share an edge. Everything the
processes need about who touches whom lives here as plain index arrays and sparse matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from toolkit.errors import InputError


@dataclass(frozen=True)
class Topology:
    """Edges and adjacencies of a closed 2-manifold triangle mesh.

    Attributes
    ----------
    edges : (e, 2) int64
        Unique undirected edges as (low, high) vertex indices.
    face_edges : (m, 3) int64
        Edge id of each face's half-edge ``faces[f, j] -> faces[f, (j + 1) % 3]``.
    edge_faces : (e, 2) int64
        The two faces that share each edge.
    edge_slots : (e, 2) int64
        Position ``j`` of the edge within each of those two faces.
    adjacency : (n, n) sparse CSR
        Vertex adjacency (1 where an edge joins two vertices).
    degree : (n,) float64
        Number of neighbours of each vertex.
    incidence : (n, m) sparse CSR
        Vertex-face incidence (1 where a face uses a vertex).
    """

    edges: np.ndarray
    face_edges: np.ndarray
    edge_faces: np.ndarray
    edge_slots: np.ndarray
    adjacency: sp.csr_matrix
    degree: np.ndarray
    incidence: sp.csr_matrix

    @classmethod
    def of(cls, faces: np.ndarray, n_vertices: int) -> Topology:
        """Connectivity of ``faces``.

        Raises :class:`InputError` unless the mesh is closed, 2-manifold at its edges and
        consistently wound: then every edge is one half-edge from low to high vertex in one
        face and one from high to low in the other.
        """
        from toolkit.morphogenesis import kernels  # numba loads with the first embryo

        faces = np.ascontiguousarray(faces, dtype=np.int64)
        m = len(faces)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise InputError(f"faces have shape {faces.shape}; expected (m, 3)")
        # The compiled kernel indexes by these without checking: check them here.
        if m and (faces.min() < 0 or faces.max() >= n_vertices):
            bad = int(faces.min()) if faces.min() < 0 else int(faces.max())
            raise InputError(f"a face uses vertex {bad}; expected indices in "
                             f"[0, {n_vertices})")
        # In a valid mesh each edge is one half-edge from low to high vertex and one back;
        # sorting both lists of keys pairs them up (see kernels.topology).
        sound, edges, edge_of, halves, adj_indptr, adj_indices, inc_indptr, inc_indices = (
            kernels.topology(faces, int(n_vertices)))
        if not sound:
            raise InputError(_why_not_manifold(faces, n_vertices))
        adjacency = sp.csr_matrix((np.ones(len(adj_indices)), adj_indices, adj_indptr),
                                  shape=(n_vertices, n_vertices))
        incidence = sp.csr_matrix((np.ones(3 * m), inc_indices, inc_indptr),
                                  shape=(n_vertices, m))
        degree = np.diff(adj_indptr).astype(np.float64)
        return cls(edges=edges, face_edges=edge_of, edge_faces=halves // 3,
                   edge_slots=halves % 3, adjacency=adjacency, degree=degree,
                   incidence=incidence)


def _why_not_manifold(faces: np.ndarray, n_vertices: int) -> str:
    half = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    directed, count = np.unique(half[:, 0] * n_vertices + half[:, 1], return_counts=True)
    if np.any(count > 1):
        a, b = divmod(int(directed[np.argmax(count > 1)]), n_vertices)
        return (f"mesh is not consistently wound or not 2-manifold: edge ({a}, {b}) is used "
                f"in the same direction by {int(count.max())} faces; expected once")
    reverse = half[:, 1] * n_vertices + half[:, 0]
    missing = ~np.isin(reverse, directed)
    a, b = (int(x) for x in half[np.argmax(missing)])
    return (f"mesh is not closed: edge ({a}, {b}) belongs to one face only; expected every "
            "edge to be shared by exactly two faces")
