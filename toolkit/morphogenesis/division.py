"""Morphogen-mediated cell division by conforming longest-edge bisection.

A cell divides when its longest edge exceeds a division size that morphogen lowers. It splits
across that edge, and so does the neighbour on the other side, so the mesh stays conforming
(no hanging vertices), closed and consistently wound. Following Rivara's longest-edge
propagation path, an edge is split only when it is the longest edge of *both* its cells; a
cell whose longest edge is not its neighbour's longest asks that neighbour to divide first.
Bisecting longest edges keeps angles bounded on a flat sheet; on a growing, curving surface
the cells around a division also rearrange: a pair of neighbours whose shared edge is not
Delaunay (the angles facing it sum to more than 180 degrees) swaps that edge for the other
diagonal. Rearrangement happens only where division does, so with division off the
connectivity never changes.
"""

from __future__ import annotations

import numpy as np

from toolkit.morphogenesis.genotype import Division
from toolkit.morphogenesis.tissue import Tissue
from toolkit.morphogenesis.topology import Topology


def division_size(concentration: np.ndarray, genes: Division, rng: np.random.Generator
                  ) -> np.ndarray:
    """(m,) longest-edge length above which each cell divides this cycle."""
    jitter = 1.0 + genes.jitter * rng.uniform(-1.0, 1.0, size=len(concentration))
    size = genes.cell_size * jitter / (1.0 + genes.sensitivity * concentration.clip(0.0))
    return np.maximum(size, genes.min_cell_size)


def divide(tissue: Tissue, topology: Topology, genes: Division, rng: np.random.Generator,
           rounds: int = 1) -> tuple[Tissue, Topology]:
    """Divide every cell that is larger than its division size (up to ``rounds`` times).

    ``topology`` is that of ``tissue``; returns the new tissue and its topology.
    """
    size = division_size(tissue.concentration[:, genes.morphogen], genes, rng)
    for _ in range(rounds):
        edge_len = np.linalg.norm(tissue.vertices[topology.edges[:, 0]]
                                  - tissue.vertices[topology.edges[:, 1]], axis=1)
        wanted = edge_len[topology.face_edges].max(axis=1) > size
        if not wanted.any():
            break
        split = _terminal_edges(wanted, edge_len, topology)
        tissue, size = _bisect(tissue, topology, split, size)
        topology = Topology.of(tissue.faces, len(tissue.vertices))
    tissue, flipped = rearrange(tissue, topology)
    if flipped:
        topology = Topology.of(tissue.faces, len(tissue.vertices))
    return tissue, topology


FLAT = 0.9
"""Two cells rearrange only if their normals agree at least this well (cosine), so that the
swap changes the tissue's connectivity but not its form."""


def rearrange(tissue: Tissue, topology: Topology) -> tuple[Tissue, int]:
    """Swap every non-Delaunay shared edge of two nearly coplanar cells (one batch).

    The swapped edges share no cell. Returns the new tissue and how many edges were swapped.
    """
    v, f = tissue.vertices, tissue.faces
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    sa, sb = topology.edge_slots[:, 0], topology.edge_slots[:, 1]
    a, b = f[fa, sa], f[fa, (sa + 1) % 3]
    c, d = f[fa, (sa + 2) % 3], f[fb, (sb + 2) % 3]
    excess = _angle(v, c, a, b) + _angle(v, d, b, a) - np.pi
    cross_a = np.cross(v[b] - v[a], v[c] - v[a])
    cross_b = np.cross(v[a] - v[b], v[d] - v[b])
    na = cross_a / np.linalg.norm(cross_a, axis=1, keepdims=True).clip(1e-300)
    nb = cross_b / np.linalg.norm(cross_b, axis=1, keepdims=True).clip(1e-300)
    n = len(v)
    candidate = (excess > 1e-6) & (np.einsum("ij,ij->i", na, nb) > FLAT)
    candidate &= (topology.degree[a] > 3) & (topology.degree[b] > 3) & (c != d)
    new_key = np.minimum(c, d) * n + np.maximum(c, d)
    old_key = topology.edges[:, 0] * n + topology.edges[:, 1]
    candidate &= ~np.isin(new_key, old_key)
    # The new cells (a, d, c) and (d, b, c) must face the same way as the old pair.
    mean_n = na + nb
    for p, q, r in ((a, d, c), (d, b, c)):
        candidate &= np.einsum("ij,ij->i", np.cross(v[q] - v[p], v[r] - v[p]), mean_n) > 0
    chosen = _independent(np.flatnonzero(candidate), excess, topology)
    if len(chosen):
        _, first = np.unique(new_key[chosen], return_index=True)
        chosen = chosen[np.sort(first)]
    if len(chosen) == 0:
        return tissue, 0
    faces = f.copy()
    e = chosen
    faces[fa[e]] = np.stack([a[e], d[e], c[e]], axis=1)
    faces[fb[e]] = np.stack([d[e], b[e], c[e]], axis=1)
    conc = tissue.concentration.copy()
    mixed = 0.5 * (conc[fa[e]] + conc[fb[e]])
    conc[fa[e]] = mixed
    conc[fb[e]] = mixed
    return tissue.with_(faces=faces, concentration=conc), len(e)


def _angle(v: np.ndarray, apex: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    x, y = v[p] - v[apex], v[q] - v[apex]
    cos = np.einsum("ij,ij->i", x, y) / (
        np.linalg.norm(x, axis=1) * np.linalg.norm(y, axis=1)).clip(1e-300)
    return np.arccos(cos.clip(-1.0, 1.0))


def _independent(edges: np.ndarray, priority: np.ndarray, topology: Topology) -> np.ndarray:
    """The candidate edges that beat every other candidate edge of both their cells."""
    if len(edges) == 0:
        return edges
    rank = np.full(len(priority), -1, dtype=np.int64)
    order = edges[np.lexsort((edges, priority[edges]))]
    rank[order] = np.arange(len(order))
    best = rank[topology.face_edges].max(axis=1)
    fa, fb = topology.edge_faces[edges, 0], topology.edge_faces[edges, 1]
    return edges[(best[fa] == rank[edges]) & (best[fb] == rank[edges])]


def _terminal_edges(wanted: np.ndarray, edge_len: np.ndarray, topology: Topology
                    ) -> np.ndarray:
    """Edges to bisect: terminal edges of the longest-edge paths of the wanted cells."""
    # Rank edges by length with the edge id as tie-break, so both cells of an edge agree on
    # which of their edges is the longest even in a perfectly regular mesh.
    rank = np.empty(len(edge_len), dtype=np.int64)
    rank[np.lexsort((np.arange(len(edge_len)), edge_len))] = np.arange(len(edge_len))
    slot = np.argmax(rank[topology.face_edges], axis=1)
    longest = topology.face_edges[np.arange(len(slot)), slot]
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    terminal = (longest[fa] == np.arange(len(fa))) & (longest[fb] == np.arange(len(fb)))
    candidates = wanted.copy()
    # Walk the longest-edge propagation paths: the cell across a non-terminal longest edge
    # must divide first. Paths are short (a handful of cells), so this settles quickly.
    while True:
        e = longest[candidates]
        across = np.where(fa[e] == np.flatnonzero(candidates), fb[e], fa[e])
        grown = candidates.copy()
        grown[across[~terminal[e]]] = True
        if np.array_equal(grown, candidates):
            break
        candidates = grown
    return np.unique(longest[candidates][terminal[longest[candidates]]])


def _bisect(tissue: Tissue, topology: Topology, split: np.ndarray, size: np.ndarray
            ) -> tuple[Tissue, np.ndarray]:
    """Bisect each edge in ``split`` (no two share a cell) and both cells beside it."""
    v, f, mat = tissue.vertices, tissue.faces, tissue.material
    n, k = len(v), len(split)
    a, b = topology.edges[split, 0], topology.edges[split, 1]
    new_vertices = np.concatenate([v, 0.5 * (v[a] + v[b])])
    mid = mat[a] + mat[b]
    new_material = np.concatenate([mat, mid / np.linalg.norm(mid, axis=1, keepdims=True)])
    # Each split edge appears as one half-edge in each of its two cells. A cell (p, q, r) with
    # the split half-edge p->q at slot j becomes (p, m, r) and gains (m, q, r).
    cells = topology.edge_faces[split].ravel()
    slots = topology.edge_slots[split].ravel()
    m_idx = np.repeat(n + np.arange(k), 2)
    p = f[cells, slots]
    q = f[cells, (slots + 1) % 3]
    r = f[cells, (slots + 2) % 3]
    faces = f.copy()
    faces[cells] = np.stack([p, m_idx, r], axis=1)
    faces = np.concatenate([faces, np.stack([m_idx, q, r], axis=1)])
    conc = np.concatenate([tissue.concentration, tissue.concentration[cells]])
    new_size = np.concatenate([size, size[cells]])
    return Tissue(new_vertices, faces, new_material, conc), new_size
