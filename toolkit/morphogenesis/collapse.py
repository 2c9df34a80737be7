"""Removing cells from a closed surface without opening it: edge collapse.

Used by programmed cell death (dying cells) and by division's tissue upkeep (cells squeezed
thin are extruded, as crowded epithelial cells are).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from toolkit.morphogenesis.tissue import Tissue, norms, row_any


def collapse_cells(tissue: Tissue, cells: np.ndarray, edge: int = 0) -> Tissue:
    """Remove each of ``cells`` (in order) by collapsing its shortest edge (``edge`` 1: its
    middle one, 2: its longest) into its midpoint (or, where that would turn a surrounding
    cell over, into one of its ends).

    The collapse also removes the neighbour across that edge. It is made only when it keeps
    the mesh a closed 2-manifold (the link condition: the two end vertices share exactly the
    two neighbours opposite the edge), turns no surrounding cell over, and puts no cell
    through another (a collapse in a tight fold can); otherwise the cell is left as it is.
    """
    return _uncrossed(tissue, np.asarray(cells), lambda t, c: _collapse_cells(t, c, edge))


def _uncrossed(tissue: Tissue, items: np.ndarray,
               change: Callable[[Tissue, np.ndarray], tuple[Tissue, np.ndarray]],
               corners: bool = False) -> Tissue:
    """``change(tissue, items)``, leaving out the items beside any crossing it makes, until
    it makes none.

    ``change`` returns the new tissue and, for each of its vertices, the old vertex it was.
    The items are cells, or with ``corners`` vertices; one is left out when it, or with
    ``corners`` one of its cells, has a corner that a crossing cell has.
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo
    from toolkit.morphogenesis.crossings import crossing_pairs

    faces = tissue.faces
    old_cells = np.ascontiguousarray(faces, dtype=np.int64)
    while len(items):
        new, was = change(tissue, items)
        moved = row_any(new.vertices != tissue.vertices[was])
        # A cell changed if a corner moved or its corners are not an old cell's.
        changed = row_any(moved[new.faces])
        changed |= ~kernels.known_cells(old_cells, len(tissue.vertices),
                                        np.ascontiguousarray(was[new.faces], dtype=np.int64))
        pairs = crossing_pairs(new.vertices, new.faces, changed)
        if len(pairs) == 0:
            return new
        near = np.zeros(len(tissue.vertices), dtype=bool)
        near[was[new.faces[pairs.ravel()]].ravel()] = True
        beside = row_any(near[faces])
        items = (items[~np.isin(items, faces[beside])] if corners
                 else items[~beside[items]])
    return tissue


class VertexFaces:
    """The cells around each vertex of ``faces`` (n vertices), each a set made when first
    asked for and then kept up to date by the caller.

    A few collapses touch a few hundred vertices of a surface of tens of thousands: making
    every vertex's set up front (a Python loop over all cells) cost more than the collapses.
    """

    def __init__(self, faces: np.ndarray, n: int) -> None:
        from toolkit.morphogenesis import kernels  # numba loads with the first embryo

        self._first, self._cells = kernels.vertex_cells(
            np.ascontiguousarray(faces, dtype=np.int64), n)
        self._sets: dict[int, set[int]] = {}

    def initial(self, x: int) -> np.ndarray:
        """The cells around vertex ``x`` in ``faces`` as given, ascending."""
        return self._cells[self._first[x]:self._first[x + 1]]

    def __getitem__(self, x: int) -> set[int]:
        x = int(x)
        known = self._sets.get(x)
        if known is None:
            known = set(self.initial(x).tolist())
            self._sets[x] = known
        return known

    def __setitem__(self, x: int, cells: set[int]) -> None:
        self._sets[int(x)] = cells


def _collapse_cells(tissue: Tissue, cells: np.ndarray, edge: int = 0
                    ) -> tuple[Tissue, np.ndarray]:
    """The collapses of :func:`collapse_cells`, crossings not considered; returns the
    tissue and the old index of each of its vertices."""
    v = tissue.vertices.copy()
    mat = tissue.material.copy()
    rest = tissue.rest.copy()
    faces = tissue.faces.copy()
    alive = np.ones(len(faces), dtype=bool)
    vertex_faces = VertexFaces(faces, len(v))
    for cell in cells:
        if not alive[cell]:
            continue
        tri = faces[cell]
        lengths = [np.linalg.norm(v[tri[j]] - v[tri[(j + 1) % 3]]) for j in range(3)]
        j = int(np.argsort(lengths, kind="stable")[edge])  # 0: the first shortest
        a, b = int(tri[j]), int(tri[(j + 1) % 3])
        to = _collapse_point(a, b, v, faces, vertex_faces)
        if to is not None:
            _collapse(a, b, to, v, mat, rest, faces, alive, vertex_faces)
    used = np.flatnonzero(np.bincount(faces[alive].ravel(), minlength=len(v)))  # ascending
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    mat_used = mat[used]
    mat_used /= norms(mat_used)[:, None]
    return Tissue(v[used], remap[faces[alive]], mat_used, tissue.concentration[alive],
                  rest[used]), used


def _neighbours(x: int, faces: np.ndarray, vertex_faces: VertexFaces) -> set[int]:
    return {int(y) for fi in vertex_faces[x] for y in faces[fi]} - {x}


def _collapse_point(a: int, b: int, v: np.ndarray, faces: np.ndarray,
                    vertex_faces: VertexFaces) -> np.ndarray | None:
    """Where edge (a, b) can collapse to: its midpoint, else end a, else end b, the first
    that turns no surrounding cell by 60 degrees or more (at the rim of a thin sheet only an
    end may do); None if none does or the collapse would change the surface's topology."""
    shared = vertex_faces[a] & vertex_faces[b]
    if len(shared) != 2:
        return None
    opposite = {int(y) for fi in shared for y in faces[fi]} - {a, b}
    na, nb = _neighbours(a, faces, vertex_faces), _neighbours(b, faces, vertex_faces)
    if na & nb != opposite:  # the link condition: otherwise the collapse pinches the surface
        return None
    if any(len(_neighbours(c, faces, vertex_faces)) <= 3 for c in opposite):
        return None
    around = list((vertex_faces[a] | vertex_faces[b]) - shared)
    for point in (0.5 * (v[a] + v[b]), v[a], v[b]):
        if all(_turns_little(faces[fi], a, b, point, v) for fi in around):
            return point.copy()
    return None


def _turns_little(tri: np.ndarray, a: int, b: int, point: np.ndarray, v: np.ndarray) -> bool:
    """Whether cell ``tri`` turns by less than 60 degrees when a and b move to ``point``."""
    before = np.cross(v[tri[1]] - v[tri[0]], v[tri[2]] - v[tri[0]])
    p = [point if x in (a, b) else v[x] for x in tri]
    after = np.cross(p[1] - p[0], p[2] - p[0])
    return bool(np.dot(before, after) > 0.5 * np.linalg.norm(before) * np.linalg.norm(after))


def _collapse(a: int, b: int, point: np.ndarray, v: np.ndarray, mat: np.ndarray,
              rest: np.ndarray, faces: np.ndarray, alive: np.ndarray,
              vertex_faces: VertexFaces) -> None:
    shared = vertex_faces[a] & vertex_faces[b]
    v[a] = point
    rest[a] = 0.5 * (rest[a] + rest[b])
    mat[a] = mat[a] + mat[b]
    for fi in shared:
        alive[fi] = False
        for x in faces[fi]:
            vertex_faces[x].discard(fi)
    for fi in vertex_faces[b]:
        faces[fi][faces[fi] == b] = a
        vertex_faces[a].add(fi)
    vertex_faces[b] = set()


def remove_corners(tissue: Tissue, corners: np.ndarray) -> Tissue:
    """Remove vertices of degree 3, each with its three cells, leaving one cell in their place.

    Such a vertex is the apex of a low pyramid on three neighbours that are already joined to
    each other; an edge collapse cannot take it (it would leave a neighbour with too few
    cells), but the three cells can merge into the triangle of the three neighbours. Made
    only when that triangle faces the way the three cells did and crosses no other cell; no
    two removed vertices may share a cell.
    """
    return _uncrossed(tissue, np.asarray(corners), _remove_corners, corners=True)


def _remove_corners(tissue: Tissue, corners: np.ndarray) -> tuple[Tissue, np.ndarray]:
    """The removals of :func:`remove_corners`, crossings not considered; returns the
    tissue and the old index of each of its vertices."""

    faces = tissue.faces
    v = tissue.vertices
    alive = np.ones(len(faces), dtype=bool)
    gone = np.zeros(len(v), dtype=bool)
    new_faces, new_conc = [], []
    cells = VertexFaces(faces, len(v))
    for x in corners:
        around = cells.initial(x)
        if len(around) != 3 or not alive[around].all() or gone[faces[around]].any():
            continue
        # Each cell (x, p, q), rotated to start at x, gives the ring edge p -> q.
        ring = {}
        for fi in around:
            tri = faces[fi]
            k = int(np.flatnonzero(tri == x)[0])
            ring[int(tri[(k + 1) % 3])] = int(tri[(k + 2) % 3])
        a = next(iter(ring))
        b = ring[a]
        c = ring.get(b)
        if c is None or ring.get(c) != a:
            continue
        old = np.cross(v[faces[around, 1]] - v[faces[around, 0]],
                       v[faces[around, 2]] - v[faces[around, 0]]).sum(axis=0)
        new = np.cross(v[b] - v[a], v[c] - v[a])
        if float(np.dot(old, new)) <= 0.0:
            continue
        alive[around] = False
        gone[x] = True
        gone[[a, b, c]] = False
        new_faces.append((a, b, c))
        new_conc.append(tissue.concentration[around].mean(axis=0))
    if not new_faces:
        return tissue, np.arange(len(v))
    all_faces = np.concatenate([faces[alive], np.array(new_faces, dtype=faces.dtype)])
    conc = np.concatenate([tissue.concentration[alive], np.array(new_conc)])
    keep = np.flatnonzero(~gone)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    return Tissue(v[keep], remap[all_faces], tissue.material[keep], conc,
                  tissue.rest[keep]), keep
