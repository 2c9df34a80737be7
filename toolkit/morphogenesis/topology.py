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
        m = len(faces)
        tail = faces.ravel()
        head = faces[:, [1, 2, 0]].ravel()
        forward = np.flatnonzero(tail < head)
        backward = np.flatnonzero(tail > head)
        keys = tail[forward] * n_vertices + head[forward]
        back_keys = head[backward] * n_vertices + tail[backward]
        # In a valid mesh both key lists hold every edge once, so sorting both pairs them up.
        # Keys are distinct, so the (unstable) quicksort order is still deterministic.
        order = np.argsort(keys)
        back_order = np.argsort(back_keys)
        keys = keys[order]
        if (len(forward) != len(backward) or np.any(keys[1:] == keys[:-1])
                or not np.array_equal(keys, back_keys[back_order])):
            raise InputError(_why_not_manifold(faces, n_vertices))
        match = np.empty(len(keys), dtype=np.int64)
        match[back_order] = np.arange(len(keys))
        edge_of = np.empty(3 * m, dtype=np.int64)
        edge_of[forward[order]] = np.arange(len(keys))
        edge_of[backward] = match
        halves = np.stack([forward[order], np.empty_like(order)], axis=1)
        halves[match, 1] = backward
        edges = np.stack([keys // n_vertices, keys % n_vertices], axis=1)
        rows = np.concatenate([edges[:, 0], edges[:, 1]])
        cols = np.concatenate([edges[:, 1], edges[:, 0]])
        adjacency = sp.csr_matrix((np.ones(len(rows)), (rows, cols)),
                                  shape=(n_vertices, n_vertices))
        incidence = sp.csr_matrix((np.ones(3 * m), (tail, np.repeat(np.arange(m), 3))),
                                  shape=(n_vertices, m))
        degree = np.bincount(rows, minlength=n_vertices).astype(np.float64)
        return cls(edges=edges, face_edges=edge_of.reshape(m, 3), edge_faces=halves // 3,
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
