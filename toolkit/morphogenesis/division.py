"""Morphogen-mediated cell division by conforming longest-edge bisection.

A cell divides when its longest edge exceeds a division size that morphogen lowers. It splits
across that edge, and so does the neighbour on the other side, so the mesh stays conforming
(no hanging vertices), closed and consistently wound. Following Rivara's longest-edge
propagation path, an edge is split only when it is the longest edge of *both* its cells; a
cell whose longest edge is not its neighbour's longest asks that neighbour to divide first.
Bisecting longest edges keeps angles bounded on a flat sheet; on a growing, curving surface
the cells around a division also rearrange: a pair of neighbours whose shared edge is not
Delaunay (the angles facing it sum to more than 180 degrees) swaps that edge for the other
diagonal. A cell squeezed into a sliver (an angle under ``SQUEEZED`` degrees, as happens where two
lobes press together) is extruded from the sheet by collapsing its shortest edge.
Rearrangement and extrusion happen only where division does, so with division off the
connectivity never changes.
"""

from __future__ import annotations

import numpy as np

from toolkit.morphogenesis.genotype import Division
from toolkit.morphogenesis.tissue import (
    Tissue,
    cell_angles,
    cross,
    dots,
    face_cross,
    norms,
    row_max,
    row_min,
    vertex_normals,
)
from toolkit.morphogenesis.topology import Topology


def division_size(concentration: np.ndarray, genes: Division, rng: np.random.Generator
                  ) -> np.ndarray:
    """(m,) longest-edge length above which each cell divides this cycle."""
    jitter = 1.0 + genes.jitter * rng.uniform(-1.0, 1.0, size=len(concentration))
    size = genes.cell_size * jitter / (1.0 + genes.sensitivity * concentration.clip(0.0))
    return np.maximum(size, genes.min_cell_size)


MATURING = 0.1
"""Share of the cell budget (:attr:`Division.most_cells`) over which growth slows to a stop."""


def vigour(cells: int, genes: Division) -> float:
    """How much of its full growth an embryo of ``cells`` cells still makes: 1 until the last
    :data:`MATURING` of its cell budget, 0 at it (a grown embryo stops growing, so it can
    develop for any number of cycles). 1 when cells do not divide: then their number does
    not change."""
    if not genes.enabled:
        return 1.0
    room = (genes.most_cells - cells) / (MATURING * genes.most_cells)
    return float(min(max(room, 0.0), 1.0))


def divide(tissue: Tissue, topology: Topology, genes: Division, rng: np.random.Generator
           ) -> tuple[Tissue, Topology]:
    """Divide every cell larger than its division size and let neighbours rearrange.

    Cells are divided along terminal longest edges, the longest first where the cell budget
    (:attr:`Division.most_cells`) has no room for all, and pairs of cells rearrange where that
    makes them more Delaunay, in one batch on disjoint cells (a cell not handled this cycle
    is handled the next). ``topology`` is that of ``tissue``; returns the new tissue and its
    topology.
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    # Drawn every cycle, budget or not, so that the jitter of later cycles stays as it was.
    size = division_size(tissue.concentration[:, genes.morphogen], genes, rng)
    room = max((int(genes.most_cells) - len(tissue.faces)) // 2, 0)  # a split adds two cells
    if room == 0:  # a full embryo: no cell divides, only neighbours rearrange
        split = np.zeros(0, dtype=np.int64)
    else:
        edge_len = norms(tissue.vertices[topology.edges[:, 0]]
                         - tissue.vertices[topology.edges[:, 1]])
        wanted = row_max(edge_len[topology.face_edges]) > size
        split = kernels.terminal_edges(wanted, edge_len, topology.face_edges,
                                       topology.edge_faces)
        if len(split) > room:
            split = np.sort(split[np.lexsort((split, -edge_len[split]))][:room])
    busy = np.zeros(len(tissue.faces), dtype=bool)
    busy[topology.edge_faces[split].ravel()] = True
    tissue, flipped = rearrange(tissue, topology, busy)
    if len(split) == 0 and flipped == 0:
        return tissue, topology
    tissue = _bisect(tissue, topology, split)
    return tissue, Topology.of(tissue.faces, len(tissue.vertices))


SQUEEZED = 12.0
"""Cells with an angle smaller than this (degrees) are extruded."""

FLATTENED = 120.0
"""A sliver with an angle larger than this (degrees) is a flattened cell, not a thin one:
its longest edge is swapped for the other diagonal instead (:func:`tidy`)."""

TIDY_ROUNDS = 6
"""Rounds of extrusion, swaps and sliding :func:`tidy` makes at most."""


def extrude_squeezed(tissue: Tissue, topology: Topology) -> tuple[Tissue, Topology]:
    """Extrude the cells squeezed into slivers; returns the tissue and its topology."""
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    cos_min = kernels.smallest_angle_cosines(
        np.ascontiguousarray(tissue.vertices, dtype=np.float64),
        np.ascontiguousarray(tissue.faces, dtype=np.int64))
    squeezed = np.flatnonzero(cos_min > np.cos(np.radians(SQUEEZED)))
    if len(squeezed) == 0:
        return tissue, topology
    order = squeezed[np.lexsort((squeezed, -cos_min[squeezed]))]
    from toolkit.morphogenesis.collapse import collapse_cells

    return _merged_corners(collapse_cells(tissue, order))


def _merged_corners(tissue: Tissue) -> tuple[Tissue, Topology]:
    """``tissue`` after collapses, with every vertex of only three cells merged into one cell
    (a sliver there cannot be collapsed), and its topology."""
    from toolkit.morphogenesis.collapse import remove_corners

    topology = Topology.of(tissue.faces, len(tissue.vertices))
    corners = np.flatnonzero(topology.degree == 3)
    if len(corners):
        tissue = remove_corners(tissue, corners)
        topology = Topology.of(tissue.faces, len(tissue.vertices))
    return tissue, topology


def tidy(tissue: Tissue, topology: Topology, divides: bool = True, last: bool = True
         ) -> tuple[Tissue, Topology]:
    """Rid the grown surface of slivers, for as long as that makes progress.

    Squeezed cells are extruded; a cell flattened into a sliver (an angle over
    :data:`FLATTENED` degrees, as cells get where they cannot slide, in plants) swaps its
    longest edge with its neighbour's other diagonal, crease or not; and the corners of any
    sliver left slide along the surface toward their neighbours' centroid (moves held back
    where they would cross a wall). Stops when no cell has an angle under :data:`SQUEEZED`
    degrees, or after :data:`TIDY_ROUNDS` rounds. A sliver-free tissue comes back as it was.
    Where cells do not divide (``divides`` false) the connectivity stays as it is: the corners
    only slide. Where they do, a sliver still left is collapsed by any edge that can go
    (:func:`_last_resort`) and the rounds run again (``last`` false: without that step).
    """
    from toolkit.morphogenesis.crossings import uncrossed

    for _ in range(TIDY_ROUNDS):
        if divides:
            tissue, topology = extrude_squeezed(tissue, topology)
        angles = cell_angles(tissue.vertices, tissue.faces)
        slivers = row_min(angles) < SQUEEZED
        if not slivers.any():
            break
        flattened = np.flatnonzero(slivers & (row_max(angles) > FLATTENED) & divides)
        if len(flattened):
            longest = topology.face_edges[flattened,
                                          (np.argmax(angles[flattened], axis=1) + 1) % 3]
            only = np.zeros(len(topology.edges), dtype=bool)
            only[longest] = True
            tissue, swapped = rearrange(tissue, topology, only=only)
            if swapped:
                topology = Topology.of(tissue.faces, len(tissue.vertices))
                slivers = row_min(cell_angles(tissue.vertices, tissue.faces)) < SQUEEZED
        corners = np.zeros(len(tissue.vertices))
        corners[tissue.faces[slivers].ravel()] = 1.0
        near = (topology.adjacency @ corners + corners) > 0  # and their neighbours
        v = tissue.vertices
        n = vertex_normals(face_cross(v, tissue.faces), topology.incidence)
        pull = topology.adjacency @ v / topology.degree[:, None] - v
        slide = pull - dots(pull, n)[:, None] * n
        moved = v + 0.5 * slide * near[:, None]
        tissue = tissue.with_(vertices=uncrossed(v, moved, tissue.faces, topology))
    if divides and last:
        before = len(tissue.faces)
        tissue, topology = _last_resort(tissue, topology)
        if len(tissue.faces) != before:
            tissue, topology = tidy(tissue, topology, last=False)
    return tissue, topology


def _last_resort(tissue: Tissue, topology: Topology) -> tuple[Tissue, Topology]:
    """Collapse any sliver (:data:`~toolkit.meshcheck.SLIVER_ANGLE`) that :func:`tidy`'s
    rounds left by whichever of its edges can go, shortest first: a flattened cell pressed
    into a crease against another wall can neither swap nor slide, and losing its shortest
    edge may put it through that wall. :func:`tidy` then tidies what the collapse left."""
    from toolkit.meshcheck import SLIVER_ANGLE
    from toolkit.morphogenesis.collapse import collapse_cells

    cells = len(tissue.faces)
    for edge in range(3):
        angles = row_min(cell_angles(tissue.vertices, tissue.faces))
        left = np.flatnonzero(angles < SLIVER_ANGLE)
        if len(left) == 0:
            break
        tissue = collapse_cells(tissue, left[np.lexsort((left, angles[left]))], edge)
    if len(tissue.faces) == cells:
        return tissue, topology
    return _merged_corners(tissue)


FLAT = 0.9
"""Two cells rearrange only if their normals agree at least this well (cosine), so that the
swap changes the tissue's connectivity but not its form."""


def rearrange(tissue: Tissue, topology: Topology, busy: np.ndarray | None = None,
              only: np.ndarray | None = None) -> tuple[Tissue, int]:
    """Swap every non-Delaunay shared edge of two nearly coplanar cells (one batch).

    The swapped edges share no cell, and no cell marked ``busy``; a swap whose new cells
    would cross another cell (two sheets pressed together) is not made. With ``only`` (an
    (e,) bool mask) just those edges are swapped if non-Delaunay, coplanar or not. Returns
    the new tissue and how many edges were swapped.
    """
    from toolkit.morphogenesis.crossings import crossing_pairs

    busy = np.zeros(len(tissue.faces), dtype=bool) if busy is None else busy.copy()
    while True:
        new, swapped = _swap(tissue, topology, busy, only)
        if len(swapped) == 0:
            return tissue, 0
        changed = np.zeros(len(tissue.faces), dtype=bool)
        changed[swapped] = True
        crossed = crossing_pairs(new.vertices, new.faces, changed).ravel()
        if len(crossed) == 0:
            return new, len(swapped) // 2
        busy[crossed[changed[crossed]]] = True


def _swap(tissue: Tissue, topology: Topology, busy: np.ndarray, only: np.ndarray | None
          ) -> tuple[Tissue, np.ndarray]:
    """The swaps of :func:`rearrange`, crossings not considered; returns the tissue and the
    cells that changed."""
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    v, f = tissue.vertices, tissue.faces
    # Delaunay test: the two angles facing an edge sum past 180 degrees exactly when their
    # cotangents ((x . y) / |x cross y|, with |x cross y| twice the cell's area) sum below
    # zero: ``excess`` is minus that sum.
    unit_normal, excess, cos_dihedral = kernels.swap_geometry(
        np.ascontiguousarray(v, dtype=np.float64), np.ascontiguousarray(f, dtype=np.int64),
        topology.edge_faces, topology.edge_slots)
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    sa, sb = topology.edge_slots[:, 0], topology.edge_slots[:, 1]
    ok = (excess > 1e-9) & (cos_dihedral > FLAT if only is None else only)
    ok &= ~busy[fa] & ~busy[fb]
    e = np.flatnonzero(ok)
    a, b = f[fa[e], sa[e]], f[fa[e], (sa[e] + 1) % 3]
    c, d = f[fa[e], (sa[e] + 2) % 3], f[fb[e], (sb[e] + 2) % 3]
    n = len(v)
    new_key = np.minimum(c, d) * n + np.maximum(c, d)
    old_keys = topology.edges[:, 0] * n + topology.edges[:, 1]  # sorted, by construction
    at = np.searchsorted(old_keys, new_key).clip(max=len(old_keys) - 1)
    keep = (old_keys[at] != new_key) & (c != d)
    keep &= (topology.degree[a] > 3) & (topology.degree[b] > 3)
    # The new cells (a, d, c) and (d, b, c) must face the same way as the old pair.
    facing = unit_normal[fa[e]] + unit_normal[fb[e]]
    for p, q, r in ((a, d, c), (d, b, c)):
        keep &= dots(cross(v[q] - v[p], v[r] - v[p]), facing) > 0
    pick = _independent(e, keep, excess, topology)
    # Two swaps must not create the same edge (possible around a vertex of degree 4).
    _, first = np.unique(new_key[pick], return_index=True)
    k = np.flatnonzero(pick)[np.sort(first)]
    if len(k) == 0:
        return tissue, np.zeros(0, dtype=np.int64)
    faces = f.copy()
    faces[fa[e[k]]] = np.stack([a[k], d[k], c[k]], axis=1)
    faces[fb[e[k]]] = np.stack([d[k], b[k], c[k]], axis=1)
    conc = tissue.concentration.copy()
    mixed = 0.5 * (conc[fa[e[k]]] + conc[fb[e[k]]])
    conc[fa[e[k]]] = mixed
    conc[fb[e[k]]] = mixed
    return (tissue.with_(faces=faces, concentration=conc),
            np.concatenate([fa[e[k]], fb[e[k]]]))


def _independent(edges: np.ndarray, wanted: np.ndarray, priority: np.ndarray,
                 topology: Topology) -> np.ndarray:
    """Mask over ``edges``: wanted edges that beat every other wanted edge of both cells."""
    chosen = edges[wanted]
    if len(chosen) == 0:
        return wanted
    rank = np.full(len(priority), -1, dtype=np.int64)
    rank[chosen[np.lexsort((chosen, priority[chosen]))]] = np.arange(len(chosen))
    best = row_max(rank[topology.face_edges])
    fa, fb = topology.edge_faces[edges, 0], topology.edge_faces[edges, 1]
    return wanted & (best[fa] == rank[edges]) & (best[fb] == rank[edges])


def _bisect(tissue: Tissue, topology: Topology, split: np.ndarray) -> Tissue:
    """Bisect each edge in ``split`` (no two share a cell) and both cells beside it.

    The cells beside the split edges must still be as ``topology`` describes them.
    """
    v, f, mat = tissue.vertices, tissue.faces, tissue.material
    n, k = len(v), len(split)
    a, b = topology.edges[split, 0], topology.edges[split, 1]
    new_vertices = np.concatenate([v, 0.5 * (v[a] + v[b])])
    mid = mat[a] + mat[b]
    new_material = np.concatenate([mat, mid / norms(mid)[:, None]])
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
    rest = np.concatenate([tissue.rest, 0.5 * (tissue.rest[a] + tissue.rest[b])])
    return Tissue(new_vertices, faces, new_material, conc, rest)
