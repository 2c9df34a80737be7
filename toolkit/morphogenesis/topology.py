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
        """Connectivity of ``faces``; raises :class:`InputError` unless closed and manifold."""
        m = len(faces)
        half = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        lo = np.minimum(half[:, 0], half[:, 1])
        hi = np.maximum(half[:, 0], half[:, 1])
        keys, inverse, counts = np.unique(lo * n_vertices + hi, return_inverse=True,
                                          return_counts=True)
        if np.any(counts != 2):
            bad = int(np.flatnonzero(counts != 2)[0])
            a, b = divmod(int(keys[bad]), n_vertices)
            raise InputError(f"mesh is not a closed 2-manifold: edge ({a}, {b}) is shared by "
                             f"{int(counts[bad])} faces; expected exactly 2")
        order = np.argsort(inverse, kind="stable").reshape(-1, 2)
        edges = np.stack([keys // n_vertices, keys % n_vertices], axis=1)
        rows = np.concatenate([edges[:, 0], edges[:, 1]])
        cols = np.concatenate([edges[:, 1], edges[:, 0]])
        ones = np.ones(len(rows))
        adjacency = sp.csr_matrix((ones, (rows, cols)), shape=(n_vertices, n_vertices))
        incidence = sp.csr_matrix(
            (np.ones(3 * m), (faces.ravel(), np.repeat(np.arange(m), 3))),
            shape=(n_vertices, m),
        )
        return cls(
            edges=edges,
            face_edges=inverse.reshape(m, 3),
            edge_faces=order // 3,
            edge_slots=order % 3,
            adjacency=adjacency,
            degree=np.asarray(adjacency.sum(axis=1)).ravel(),
            incidence=incidence,
        )
