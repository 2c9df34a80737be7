"""Keeping the surface from crossing itself: an exact test, and moves held back until it holds.

The clearance that :func:`~toolkit.morphogenesis.mechanics.within` keeps from other walls
makes crossings rare, but it is a bound from nearby vertices, not a proof: two sheets pressed
together, a rock weathering, or a collapse in a crowded fold can still put one triangle
through another. So every step that changes the surface ends here: the triangles it changed
are tested exactly against every triangle near them (:func:`crossing_pairs`, the same
definition :func:`toolkit.meshcheck.self_intersections` audits by), and a move that would
cross is held back, region by region, until none does (:func:`uncrossed`). A surface that
starts free of crossings therefore stays free of them, whatever the genes: by construction,
not by luck.
"""

from __future__ import annotations

import numpy as np

from toolkit.morphogenesis.tissue import dots, face_cross, row_any
from toolkit.morphogenesis.topology import Topology

ATTEMPTS = 8
"""How many times :func:`uncrossed` holds back the moves around crossings before it gives
up the step's moves entirely."""


def crossing_pairs(vertices: np.ndarray, faces: np.ndarray,
                   changed: np.ndarray | None = None, topology: Topology | None = None
                   ) -> np.ndarray:
    """(k, 2) pairs of faces that cross each other, at least one of each pair in ``changed``.

    The test is :func:`toolkit.meshcheck.self_intersections`'s: two triangles sharing no
    vertex cross when an edge of one passes through the other, two sharing a vertex when an
    edge opposite it does, two sharing an edge when folded flat onto each other. Candidates
    are the pairs whose bounding boxes overlap, found on a grid of buckets.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    changed : (m,) bool, optional
        Faces that moved or are new; pairs of two unchanged faces are not tested (they were
        tested before). All faces when omitted.
    topology : Topology, optional
        The faces' connectivity, the proof that they are closed and consistently wound. With
        it, cells that meet at a vertex whose fan is the graph of a function over a plane are
        not tested against each other: such cells cannot cross (see
        ``kernels._graph_fans``), and on a smooth surface they are most of the pairs.
    """
    m = len(faces)
    if changed is None:
        changed = np.ones(m, dtype=bool)
    if m < 2 or not changed.any():
        return np.zeros((0, 2), dtype=np.int64)
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo, not before

    return kernels.crossing_pairs(np.ascontiguousarray(vertices, dtype=np.float64),
                                  np.ascontiguousarray(faces, dtype=np.int64),
                                  np.ascontiguousarray(changed, dtype=np.bool_),
                                  topology is not None)


def uncrossed(start: np.ndarray, end: np.ndarray, faces: np.ndarray, topology: Topology
              ) -> np.ndarray:
    """``end``, with the moves from ``start`` held back wherever they would cross the surface
    or turn a cell over.

    A cell that turns over (its normal reverses) is how a surface passes through itself
    between two crossing-free states: a thin plate whose two sheets trade places in one
    step. The moves of such cells, of the cells of each crossing, and of their two rings of
    neighbours are halved, smoothly over the surface (holding single corners back would fold
    the cells around them), then stopped, until none is left; if that takes more than
    :data:`ATTEMPTS` rounds the step is not taken at all. Only crossings that ``start`` did
    not have count, so with a sound ``start`` the result is sound.
    """
    step = end - start
    moves = row_any(step != 0.0)
    moving = np.flatnonzero(moves)
    if len(moving) == 0:
        return end
    changed = row_any(moves[faces])
    normals = face_cross(start, faces)
    before: set[tuple[int, int]] | None = None
    factor = np.ones(len(start))
    moved = end
    pairs = crossing_pairs(moved, faces, changed, topology)
    for attempt in range(ATTEMPTS + 1):
        turned = np.flatnonzero(dots(normals, face_cross(moved, faces)) <= 0)
        if len(pairs) and before is None:
            before = {tuple(p) for p in crossing_pairs(start, faces, changed,
                                                           topology).tolist()}
        new = [p for p in pairs.tolist() if tuple(p) not in (before or ())]
        if not new and not len(turned):
            # The last resort: a body that would pass through its own centre in one step
            # (all of it drawn inward, past half its width) turns no cell over.
            if _volume(moved, faces) > 0 or not _volume(start, faces) > 0:
                return moved
            break
        if attempt == ATTEMPTS:
            break
        held = np.zeros(len(start))
        held[faces[np.concatenate([np.ravel(new), turned]).astype(np.int64)].ravel()] = 1.0
        for _ in range(2):
            held = np.maximum(held, topology.adjacency @ held / topology.degree)
        factor *= 1.0 - (1.0 if attempt >= ATTEMPTS // 2 else 0.5) * held
        moved = start + step * factor[:, None]
        # Only the cells around the held moves moved again: the pairs of two others stand.
        again = np.zeros(len(start), dtype=bool)
        again[moving[held[moving] > 0]] = True
        retest = row_any(again[faces])
        kept = pairs[~(retest[pairs[:, 0]] | retest[pairs[:, 1]])]
        pairs = np.concatenate([kept, crossing_pairs(moved, faces, retest, topology)])
    return start.copy()


def _volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    six_volumes, _ = kernels.six_volumes(np.ascontiguousarray(vertices, dtype=np.float64),
                                         np.ascontiguousarray(faces, dtype=np.int64))
    return float(six_volumes.sum()) / 6.0
