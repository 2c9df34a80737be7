"""Compiled kernels for the hottest loops of the growth cycle (numba, cached on disk).

Nearest-neighbour queries on a uniform grid of buckets, for the walls that a move must keep
clear of (:func:`held_back`, :func:`wall_ahead`):

- the ``k`` nearest vertices of a vertex, among those its step could reach: only the buckets
  within that reach are searched, and only walls the step could close on count;
- the vertex nearest a point probed ahead of a vertex, which matters only if it faces that
  vertex: a coarser grid keeps, per bucket, a cone holding its vertices' normals, and a probe
  with no bucket in reach whose cone could face it is answered at once (most are: a smooth
  sheet does not face itself). The others search exactly.

:func:`held_back` takes the vertices in bucket order, numbered by their slot in the grid, so
that the queries of neighbouring vertices read neighbouring memory.

They return what :class:`scipy.spatial.cKDTree` and NumPy returned before them: distances
are computed as cKDTree computes them (``sqrt(dx*dx + dy*dy + dz*dz)``, left to right), dot
products of 3-vectors as ``np.einsum("ij,ij->i")`` does (``(x0*y0 + x2*y2) + x1*y1``), so
the growth cycle's results are the same to the last bit. The one freedom is which of two
vertices at exactly the same distance wins: the lower index here (cKDTree: whichever its tree
visits first); exact ties do not arise in a jittered mesh, and the k nearest are used as a
set.

The connectivity of a mesh (:func:`topology`, for
:meth:`toolkit.morphogenesis.topology.Topology.of`) is integer work: counting sorts instead
of NumPy's sorts and SciPy's sparse constructors, with the same arrays as the result.

The exact crossing test (:func:`crossing_pairs`) pairs cells whose boxes share a bucket and
skips those that meet at a vertex whose fan is the graph of a function over a plane
(:func:`_graph_fans`): such cells cannot cross, and they are most of the pairs.

The cycle's per-cell and per-vertex passes (face cross products and normals, area-weighted
averages, cell sizes, curvature, the settling steps, the tangential gradient, the swap and
sliver tests, the body's volume) are compiled too, each computing what its NumPy code
computed, in the same order of operations, so that no embryo changed when it was compiled
(``tests/morphogenesis/test_compiled.py`` holds each to its NumPy version bit for bit).

The morphogens' diffusion step (:func:`flux_laplacian`, :func:`conjugate_gradient`) sums
as NumPy and SciPy summed it: a row of three left to right, a sparse row in stored order,
and a long dot product as ``np.einsum`` does on NumPy's baseline SIMD (:func:`_dot`), so
its fields, too, are the same to the last bit (``tests/morphogenesis/test_morphogens.py``
holds it to a NumPy and SciPy version of the step).

Helpers that take arrays and run once per vertex, probe or candidate are inlined where they
are called (``inline="always"``): a compiled call with array arguments counts references to
each array and reloads its shape every time, which cost :func:`vertex_normals` 40 % of its
time and :func:`wall_ahead` a third.

Every kernel takes NumPy's error model (``error_model="numpy"``): a division by zero gives
``inf`` or ``nan``, as the NumPy code did, instead of raising, so a division compiles to one
instruction without a test of its divisor (:func:`held_back` 6 % faster).

Compiled on first use in a process and cached on disk beside this file (``__pycache__``), so
a later process loads them instead of compiling (``benchmarks/bench_grow.py`` reports both).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Relative slack on every "nothing unvisited can be nearer" test: a bucket's bounds and a
# vertex's computed distance are each a rounding or two away from exact, and missing a vertex
# would change the result, while visiting one bucket too many costs nothing.
_SLACK = 1e-9


@njit(cache=True, error_model="numpy")
def build_grid(points: np.ndarray, size: float, most_buckets: int
               ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray]:
    """Bucket ``points`` on a uniform grid of cubes of side ``size`` (grown if the box would
    need more than ``most_buckets``).

    Returns the grid's lower corner (3,), its shape (3,) int64, the cube side, the first
    sorted slot of each bucket (b + 1,), the point index of each sorted slot (n,), and the
    points in sorted order (n, 3).
    """
    n = points.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = points[0, a]
        hi[a] = points[0, a]
    for i in range(1, n):
        for a in range(3):
            x = points[i, a]
            if x < lo[a]:
                lo[a] = x
            elif x > hi[a]:
                hi[a] = x
    widest = max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])
    h = size if size > 0.0 else max(widest, 1e-300)
    # Counted in floats: a tiny side over a wide box would overflow an integer count.
    while ((hi[0] - lo[0]) / h + 1.0) * ((hi[1] - lo[1]) / h + 1.0) * (
            (hi[2] - lo[2]) / h + 1.0) > most_buckets:
        h *= 1.25
    shape = np.empty(3, dtype=np.int64)
    total = 1
    for a in range(3):
        shape[a] = int((hi[a] - lo[a]) / h) + 1
        total *= shape[a]
    bucket = np.empty(n, dtype=np.int64)
    for i in range(n):
        c0 = min(int((points[i, 0] - lo[0]) / h), shape[0] - 1)
        c1 = min(int((points[i, 1] - lo[1]) / h), shape[1] - 1)
        c2 = min(int((points[i, 2] - lo[2]) / h), shape[2] - 1)
        bucket[i] = (c0 * shape[1] + c1) * shape[2] + c2
    start = np.zeros(total + 1, dtype=np.int64)
    for i in range(n):
        start[bucket[i] + 1] += 1
    for b in range(total):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[bucket[i]]] = i
        fill[bucket[i]] += 1
    sorted_points = np.empty((n, 3))
    for s in range(n):
        for a in range(3):
            sorted_points[s, a] = points[order[s], a]
    return lo, shape, h, start, order, sorted_points


@njit(cache=True, error_model="numpy", inline="always")
def _insert(d2: float, j: int, key: np.ndarray, best_d2: np.ndarray, best_j: np.ndarray,
            count: int) -> int:
    """Insert (d2, j) into the ascending list of the ``count`` best (ties: lower ``key[j]``
    first), keeping at most ``len(best_d2)``; returns the new count."""
    k = best_d2.shape[0]
    if count == k and (d2 > best_d2[k - 1]
                       or (d2 == best_d2[k - 1] and key[j] > key[best_j[k - 1]])):
        return count
    pos = count if count < k else k - 1
    while pos > 0 and (best_d2[pos - 1] > d2
                       or (best_d2[pos - 1] == d2 and key[best_j[pos - 1]] > key[j])):
        best_d2[pos] = best_d2[pos - 1]
        best_j[pos] = best_j[pos - 1]
        pos -= 1
    best_d2[pos] = d2
    best_j[pos] = j
    return count + 1 if count < k else count


@njit(cache=True, error_model="numpy")
def _box(q: float, bound: float, lo: float, h: float, n: int) -> tuple[int, int]:
    """First and last bucket along one axis that the interval ``q +- bound`` meets."""
    return (max(int(np.floor((q - bound - lo) / h)), 0),
            min(int(np.floor((q + bound - lo) / h)), n - 1))


@njit(cache=True, error_model="numpy")
def _gap(q: float, b: int, lo: float, h: float) -> float:
    """Distance along one axis from ``q`` to bucket ``b``'s slab (0 inside it)."""
    return max(lo + b * h - q, q - (lo + (b + 1) * h), 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _nearest_within(q0: float, q1: float, q2: float, radius: float, lo: np.ndarray,
                    shape: np.ndarray, h: float, start: np.ndarray, order: np.ndarray,
                    sorted_points: np.ndarray, key: np.ndarray, skip: np.ndarray, stamp: int,
                    best_d2: np.ndarray, best_j: np.ndarray, count: int) -> int:
    """Insert into the ``count`` best so far (ascending ``best_d2``, ties: lower ``key``) every
    point within ``radius`` of ``q`` (and perhaps a few just beyond, within rounding) whose
    ``skip`` is not ``stamp`` (those are in already), keeping the ``len(best_d2)`` nearest;
    returns how many there are. With the best full, no point beyond the furthest of them is
    looked for. Every point within ``radius`` is a candidate, so each one found is among the
    nearest of all points exactly when it is among these."""
    k = best_d2.shape[0]
    if count == k:
        radius = min(radius, np.sqrt(best_d2[k - 1]))
    bound = radius * (1.0 + _SLACK) + _SLACK * h
    bound_d2 = bound * bound
    l0, h0 = _box(q0, bound, lo[0], h, shape[0])
    l1, h1 = _box(q1, bound, lo[1], h, shape[1])
    l2, h2 = _box(q2, bound, lo[2], h, shape[2])
    for b0 in range(l0, h0 + 1):
        g0 = _gap(q0, b0, lo[0], h)
        for b1 in range(l1, h1 + 1):
            g1 = _gap(q1, b1, lo[1], h)
            g01 = g0 * g0 + g1 * g1
            if g01 > bound_d2:
                continue
            row = (b0 * shape[1] + b1) * shape[2]
            # The row's buckets l2..h2 hold consecutive slots: one run, not a loop per bucket
            # (a point beyond the bound is passed over by its distance).
            for s in range(start[row + l2], start[row + h2 + 1]):
                d0 = sorted_points[s, 0] - q0
                d1 = sorted_points[s, 1] - q1
                d2 = sorted_points[s, 2] - q2
                dd = d0 * d0 + d1 * d1 + d2 * d2
                if dd <= bound_d2 and (count < k or dd <= best_d2[k - 1]):
                    j = order[s]
                    if skip[j] != stamp:
                        count = _insert(dd, j, key, best_d2, best_j, count)
    return count


@njit(cache=True, error_model="numpy", inline="always")
def _nearest(q0: float, q1: float, q2: float, first: int, first_d2: float, lo: np.ndarray,
             shape: np.ndarray, h: float, start: np.ndarray, order: np.ndarray,
             sorted_points: np.ndarray, key: np.ndarray) -> int:
    """The point nearest ``q`` (ties: lower ``key``), given one point ``first`` at squared
    distance ``first_d2``:
    only the buckets within that distance are searched, those next to ``q`` first (a point
    found there shrinks the search; the answer does not depend on the order)."""
    c0 = min(max(int(np.floor((q0 - lo[0]) / h)), 0), shape[0] - 1)
    c1 = min(max(int(np.floor((q1 - lo[1]) / h)), 0), shape[1] - 1)
    c2 = min(max(int(np.floor((q2 - lo[2]) / h)), 0), shape[2] - 1)
    best_j, best_d2 = _nearest_in(q0, q1, q2, max(c0 - 1, 0), min(c0 + 1, shape[0] - 1),
                                  max(c1 - 1, 0), min(c1 + 1, shape[1] - 1), max(c2 - 1, 0),
                                  min(c2 + 1, shape[2] - 1), first, first_d2, lo, shape, h,
                                  start, order, sorted_points, key)
    bound = np.sqrt(best_d2) * (1.0 + _SLACK) + _SLACK * h
    l0, h0 = _box(q0, bound, lo[0], h, shape[0])
    l1, h1 = _box(q1, bound, lo[1], h, shape[1])
    l2, h2 = _box(q2, bound, lo[2], h, shape[2])
    return _nearest_in(q0, q1, q2, l0, h0, l1, h1, l2, h2, best_j, best_d2, lo, shape, h,
                       start, order, sorted_points, key)[0]


@njit(cache=True, error_model="numpy", inline="always")
def _nearest_in(q0: float, q1: float, q2: float, l0: int, h0: int, l1: int, h1: int, l2: int,
                h2: int, best_j: int, best_d2: float, lo: np.ndarray, shape: np.ndarray,
                h: float, start: np.ndarray, order: np.ndarray, sorted_points: np.ndarray,
                key: np.ndarray) -> tuple[int, float]:
    """The nearest of ``best_j`` (at squared distance ``best_d2``) and the points of buckets
    ``l0..h0`` by ``l1..h1`` by ``l2..h2`` (ties: the lower ``key``), and its squared distance;
    buckets no nearer than the best so far are skipped."""
    slack_d2 = _SLACK * h * h
    for b0 in range(l0, h0 + 1):
        g0 = _gap(q0, b0, lo[0], h)
        for b1 in range(l1, h1 + 1):
            g1 = _gap(q1, b1, lo[1], h)
            g01 = g0 * g0 + g1 * g1
            if g01 > best_d2 * (1.0 + _SLACK) + slack_d2:
                continue
            row = (b0 * shape[1] + b1) * shape[2]
            for s in range(start[row + l2], start[row + h2 + 1]):  # one run, as above
                d0 = sorted_points[s, 0] - q0
                d1 = sorted_points[s, 1] - q1
                d2 = sorted_points[s, 2] - q2
                dd = d0 * d0 + d1 * d1 + d2 * d2
                if dd <= best_d2:
                    j = order[s]
                    if dd < best_d2 or key[j] < key[best_j]:
                        best_d2 = dd
                        best_j = j
    return best_j, best_d2


FACING = -0.3
"""Two vertices face each other when the cosine between their normals is below this."""


@njit(cache=True, error_model="numpy")
def _unit_or_zero(normals: np.ndarray) -> bool:
    """Whether every normal is of unit length (or zero): the cone test below relies on it."""
    for i in range(normals.shape[0]):
        nn = normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2
        if nn != 0.0 and abs(nn - 1.0) > 1e-9:
            return False
    return True


@njit(cache=True, error_model="numpy")
def build_cones(normals: np.ndarray, start: np.ndarray, order: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """For each bucket, a cone holding the normals of its vertices: its axis (b, 3) and the
    cosine (b,) that a vertex's normal must fall below against the axis for some vertex of the
    bucket to face it (``2.0``: any might, as in an empty or a folded bucket)."""
    b = start.shape[0] - 1
    axis = np.zeros((b, 3))
    below = np.full(b, 2.0)
    facing_angle = np.arccos(FACING)
    for c in range(b):
        if start[c + 1] == start[c]:
            continue
        u0, u1, u2 = _row_sum(normals, start, order, c)
        length = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if length < 1e-6:
            continue
        u0 /= length
        u1 /= length
        u2 /= length
        widest = 1.0
        for s in range(start[c], start[c + 1]):
            j = order[s]
            widest = min(widest, normals[j, 0] * u0 + normals[j, 1] * u1 + normals[j, 2] * u2)
        # A normal within angle w of the axis faces n only if n is more than
        # (facing angle - w) from the axis; 1e-6 radians of slack for rounding.
        room = facing_angle - np.arccos(max(min(widest, 1.0), -1.0)) - 1e-6
        if room <= 0.0:
            continue
        axis[c, 0] = u0
        axis[c, 1] = u1
        axis[c, 2] = u2
        below[c] = np.cos(room)
    return axis, below


@njit(cache=True, error_model="numpy", inline="always")
def _may_face(q0: float, q1: float, q2: float, bound: float, n0: float, n1: float, n2: float,
              vertices: np.ndarray, normals: np.ndarray, lo: np.ndarray, shape: np.ndarray,
              h: float, start: np.ndarray, order: np.ndarray, sorted_points: np.ndarray,
              axis: np.ndarray, below: np.ndarray) -> bool:
    """Whether any vertex within ``bound`` of ``q`` faces the normal ``n`` (conservatively:
    a true answer may be wrong, a false one never is). Most probes find none: their
    nearest vertex cannot be a facing wall, and the exact search is not needed."""
    l0, h0 = _box(q0, bound, lo[0], h, shape[0])
    l1, h1 = _box(q1, bound, lo[1], h, shape[1])
    l2, h2 = _box(q2, bound, lo[2], h, shape[2])
    bound_d2 = bound * bound
    for b0 in range(l0, h0 + 1):
        g0 = _gap(q0, b0, lo[0], h)
        for b1 in range(l1, h1 + 1):
            g1 = _gap(q1, b1, lo[1], h)
            g01 = g0 * g0 + g1 * g1
            if g01 > bound_d2:
                continue
            row = (b0 * shape[1] + b1) * shape[2]
            for b2 in range(l2, h2 + 1):
                g2 = _gap(q2, b2, lo[2], h)
                if g01 + g2 * g2 > bound_d2:
                    continue
                c = row + b2
                if start[c + 1] == start[c]:
                    continue
                if axis[c, 0] * n0 + axis[c, 1] * n1 + axis[c, 2] * n2 >= below[c]:
                    continue
                for s in range(start[c], start[c + 1]):
                    d0 = sorted_points[s, 0] - q0
                    d1 = sorted_points[s, 1] - q1
                    d2 = sorted_points[s, 2] - q2
                    if d0 * d0 + d1 * d1 + d2 * d2 > bound_d2:
                        continue
                    j = order[s]
                    if (n0 * normals[j, 0] + n2 * normals[j, 2]) + n1 * normals[j, 1] < (
                            FACING + 1e-9):
                        return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _ahead(vertices: np.ndarray, normals: np.ndarray, i: int, sign: float, reach: float,
           grid: tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray],
           coarse: tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray],
           axis: np.ndarray, below: np.ndarray, screen: bool, key: np.ndarray) -> float:
    """Distance along ``sign`` times its normal from vertex ``i`` to the facing wall that the
    vertex nearest the point ``reach`` ahead belongs to; ``inf`` if there is none.

    With ``screen``, the coarse grid's normal cones first rule out (most) probes whose ball
    holds no facing vertex. Of two vertices equally near the probe, the lower ``key`` is
    nearest."""
    s0 = sign * normals[i, 0]
    s1 = sign * normals[i, 1]
    s2 = sign * normals[i, 2]
    v0, v1, v2 = vertices[i, 0], vertices[i, 1], vertices[i, 2]
    q0 = v0 + s0 * reach
    q1 = v1 + s1 * reach
    q2 = v2 + s2 * reach
    e0, e1, e2 = v0 - q0, v1 - q1, v2 - q2
    first_d2 = e0 * e0 + e1 * e1 + e2 * e2
    lo, shape, h, start, order, sorted_points = grid
    if screen:
        c_lo, c_shape, c_h, c_start, c_order, c_points = coarse
        bound = np.sqrt(first_d2) * (1.0 + _SLACK) + _SLACK * h
        if not _may_face(q0, q1, q2, bound, normals[i, 0], normals[i, 1], normals[i, 2],
                         vertices, normals, c_lo, c_shape, c_h, c_start, c_order, c_points,
                         axis, below):
            return np.inf
    j = _nearest(q0, q1, q2, i, first_d2, lo, shape, h, start, order, sorted_points, key)
    # einsum's order for three terms: (x0*y0 + x2*y2) + x1*y1.
    along = ((vertices[j, 0] - v0) * s0 + (vertices[j, 2] - v2) * s2) + (
        vertices[j, 1] - v1) * s1
    facing = (s0 * (sign * normals[j, 0]) + s2 * (sign * normals[j, 2])) + s1 * (
        sign * normals[j, 1])
    if facing < FACING and along > 0 and along < reach:
        return along
    return np.inf


@njit(cache=True, error_model="numpy")
def _screen(vertices: np.ndarray, normals: np.ndarray, size: float
            ) -> tuple[tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray],
                       np.ndarray, np.ndarray, bool]:
    """The coarse grid (buckets of side ``size``) and normal cones that screen probes."""
    coarse = build_grid(vertices, size, vertices.shape[0] + 64)
    axis, below = build_cones(normals, coarse[3], coarse[4])
    return coarse, axis, below, _unit_or_zero(normals)


@njit(cache=True, error_model="numpy")
def wall_ahead(vertices: np.ndarray, normals: np.ndarray, reach: np.ndarray,
               among: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """For each vertex ``i`` of ``among``: the vertex nearest the point ``reach[i]`` along
    ``normals[i]``, if it is a facing wall ahead (see
    :func:`toolkit.morphogenesis.mechanics.wall_ahead`). Returns the vertices that face a wall
    and the wall's distance along the normal. ``size`` is the side of the search's buckets."""
    grid = build_grid(vertices, size, 4 * vertices.shape[0] + 64)
    m = among.shape[0]
    mean_reach = 0.0
    for t in range(m):
        mean_reach += reach[among[t]] / m
    coarse, axis, below, screen = _screen(vertices, normals, max(size, mean_reach))
    hit = np.empty(m, dtype=np.int64)
    along = np.empty(m)
    count = 0
    key = np.arange(vertices.shape[0])
    for t in range(m):
        i = among[t]
        x = _ahead(vertices, normals, i, 1.0, reach[i], grid, coarse, axis, below, screen,
                   key)
        if x < np.inf:
            hit[count] = i
            along[count] = x
            count += 1
    return hit[:count], along[:count]


RINGS = 2.0
"""Reach (in cell sizes) of a step's search beyond which a vertex's two rings of neighbours
bound the search for its nearest better than the step does (speed only, not results)."""


@njit(cache=True, error_model="numpy", inline="always")
def _two_rings(i: int, vertices: np.ndarray, adj_indptr: np.ndarray, adj_indices: np.ndarray,
               key: np.ndarray, mark: np.ndarray, best_d2: np.ndarray, best_j: np.ndarray
               ) -> int:
    """Mark vertex ``i`` and its two rings of neighbours with ``i`` in ``mark``, and insert
    each into the (empty) best list ``best_d2``, ``best_j`` (ties: lower ``key``; no room:
    none); returns its count."""
    count = 0
    v0, v1, v2 = vertices[i, 0], vertices[i, 1], vertices[i, 2]
    for r in range(-1, adj_indptr[i + 1] - adj_indptr[i]):
        a = i if r < 0 else adj_indices[adj_indptr[i] + r]
        for t in range(-1, adj_indptr[a + 1] - adj_indptr[a]):
            b = a if t < 0 else adj_indices[adj_indptr[a] + t]
            if mark[b] != i:
                mark[b] = i
                if best_d2.shape[0]:
                    e0 = vertices[b, 0] - v0
                    e1 = vertices[b, 1] - v1
                    e2 = vertices[b, 2] - v2
                    count = _insert(e0 * e0 + e1 * e1 + e2 * e2, b, key, best_d2, best_j,
                                    count)
    return count


_ROOM = 1.0 + 1e-9
"""Rounding room of :func:`held_back`'s bounds: a computed ``toward`` is at most this share
over the step's computed length, and a computed limit this share under the exact one."""


@njit(cache=True, error_model="numpy")
def _binding(move: float, share: float, slack: float) -> float:
    """How near a wall must be (a little further, for rounding) for a move of ``move`` toward
    it to close more than its limit, ``share`` of the gap less ``slack``: no further wall can
    hold it back."""
    return (move * _ROOM / share + slack) * _ROOM


@njit(cache=True, error_model="numpy")
def held_back(vertices: np.ndarray, normals: np.ndarray, scale: np.ndarray,
              adj_indptr: np.ndarray, adj_indices: np.ndarray, step: np.ndarray, k: int,
              probe: float, size: float, share: float, corner_slack: float
              ) -> tuple[np.ndarray, bool]:
    """The share (n,) of its ``step`` that each vertex may take toward the nearby walls it
    would close on too far, and whether any would (see
    :func:`toolkit.morphogenesis.mechanics.within`).

    A vertex's walls are those of its ``k`` nearest vertices (ties: lower index) that lie
    outside its two rings of neighbours, and the walls it faces ahead along its normal and
    behind it, within ``probe`` times its ``scale``. It may move toward each by ``share`` of
    the gap less ``corner_slack`` times its scale; a step that goes further toward one is
    shortened to that (the tightest wall sets the share, 1 where none binds).

    Only walls that the step could close on are looked for: one further than the whole step
    allows, or one behind the step, cannot bind. So the search for the nearest is bounded by
    the step's length, and only the probe the step goes toward is made (the probe of a step
    into the surface cannot find a wall close enough if no vertex near enough faces it). The
    shares are those that every wall, looked for in full, would give, to the last bit.
    """
    n = vertices.shape[0]
    lo, shape, h, start, order, sorted_points = build_grid(vertices, size, 4 * n + 64)
    mean_scale = 0.0
    for i in range(n):
        mean_scale += scale[i] / n
    # The vertices taken in bucket order and numbered by slot, so that the data of
    # neighbouring vertices lie together in memory; ``order`` still breaks ties.
    by_slot = (lo, shape, h, start, np.arange(n), sorted_points)
    adj_by_slot = _renumbered(adj_indptr, adj_indices, order)
    shares, held = _shares(sorted_points, normals[order], scale[order], adj_by_slot[0],
                           adj_by_slot[1], step[order], k, probe, size, share, corner_slack,
                           mean_scale, by_slot, order)
    factor = np.empty(n)
    factor[order] = shares
    return factor, held


@njit(cache=True, error_model="numpy")
def _renumbered(indptr: np.ndarray, indices: np.ndarray, order: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The CSR adjacency ``indptr``, ``indices`` of the vertices ``order[0]``, ``order[1]``,
    ... numbered 0, 1, ...: row ``t`` holds vertex ``order[t]``'s neighbours, in its order,
    each by its new number."""
    n = order.shape[0]
    number = np.empty(n, dtype=np.int64)
    for t in range(n):
        number[order[t]] = t
    new_indptr = np.empty(n + 1, dtype=np.int64)
    new_indptr[0] = 0
    for t in range(n):
        v = order[t]
        new_indptr[t + 1] = new_indptr[t] + indptr[v + 1] - indptr[v]
    new_indices = np.empty(new_indptr[n], dtype=np.int64)
    for t in range(n):
        v = order[t]
        for e in range(indptr[v], indptr[v + 1]):
            new_indices[new_indptr[t] + e - indptr[v]] = number[indices[e]]
    return new_indptr, new_indices


@njit(cache=True, error_model="numpy")
def _shares(vertices: np.ndarray, normals: np.ndarray, scale: np.ndarray,
            adj_indptr: np.ndarray, adj_indices: np.ndarray, step: np.ndarray, k: int,
            probe: float, size: float, share: float, corner_slack: float, mean_scale: float,
            grid: tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray],
            key: np.ndarray) -> tuple[np.ndarray, bool]:
    """:func:`held_back`'s shares, for vertices numbered in the order of ``grid``'s buckets
    (its slots: ``vertices`` are its sorted points), ties going to the lower ``key``."""
    n = vertices.shape[0]
    lo, shape, h, start, order, sorted_points = grid
    coarse, axis, below, screen = _screen(vertices, normals, max(size, probe * mean_scale))
    c_lo, c_shape, c_h, c_start, c_order, c_points = coarse
    factor = np.ones(n)
    held = False
    mark = np.full(n, -1, dtype=np.int64)
    best_d2 = np.empty(k)
    best_j = np.empty(k, dtype=np.int64)
    # In bucket order: neighbouring queries read the same buckets.
    for i in range(n):
        s0, s1, s2 = step[i, 0], step[i, 1], step[i, 2]
        length = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if not length > 0.0:
            continue  # no move (or not a number: no toward exceeds a limit)
        v0, v1, v2 = vertices[i, 0], vertices[i, 1], vertices[i, 2]
        slack = corner_slack * scale[i]
        reach = _binding(length, share, slack)
        # The vertex and its two rings of neighbours are its own sheet, not a wall. For a
        # long step they are the first candidates (usually more than k of them), and bound
        # the search better than the step does.
        count = 0
        rings = reach > RINGS * scale[i]
        if rings:
            count = _two_rings(i, vertices, adj_indptr, adj_indices, key, mark, best_d2,
                               best_j)
        count = _nearest_within(v0, v1, v2, reach, lo, shape, h, start, order, sorted_points,
                                key, mark, i, best_d2, best_j, count)
        if count > 1:  # the vertex itself is always one
            if not rings:
                _two_rings(i, vertices, adj_indptr, adj_indices, key, mark, best_d2[:0],
                           best_j[:0])
            for slot in range(count):
                j = best_j[slot]
                if mark[j] == i:
                    continue
                dist = np.sqrt(best_d2[slot])
                d0 = (vertices[j, 0] - v0) / max(dist, 1e-300)
                d1 = (vertices[j, 1] - v1) / max(dist, 1e-300)
                d2 = (vertices[j, 2] - v2) / max(dist, 1e-300)
                toward = (d0 * s0 + d2 * s2) + d1 * s1  # as np.einsum sums three terms
                limit = share * max(dist - slack, 0.0)
                if toward > limit:
                    factor[i] = min(factor[i], limit / toward)
                    held = True
        far = probe * scale[i]
        for side in range(2):
            sign = 1.0 if side == 0 else -1.0
            n0, n1, n2 = sign * normals[i, 0], sign * normals[i, 1], sign * normals[i, 2]
            toward = (n0 * s0 + n2 * s2) + n1 * s1
            if not toward > 0.0:
                continue  # moving away from whatever lies this side
            if screen:
                # A wall found this side binds only if nearer than this along the normal;
                # the vertex nearest the probe lies within ``far`` of it, so a wall that near
                # lies within sqrt(2 far near) of the vertex: if none there faces it, none
                # binds.
                near = _binding(toward, share, slack)
                if near < 0.5 * far and not _may_face(
                        v0, v1, v2, np.sqrt(2.0 * far * near) * _ROOM, normals[i, 0],
                        normals[i, 1], normals[i, 2], vertices, normals, c_lo, c_shape, c_h,
                        c_start, c_order, c_points, axis, below):
                    continue
            gap = _ahead(vertices, normals, i, sign, far, grid, coarse, axis, below, screen,
                         key)
            limit = share * max(gap - slack, 0.0)
            if toward > limit:
                factor[i] = min(factor[i], limit / toward)
                held = True
    return factor, held


@njit(cache=True, error_model="numpy")
def _by_rows(rows: np.ndarray, cols: np.ndarray, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``indptr`` and ``indices`` (int32) of entries ``(rows[t], cols[t])``, each row's
    entries in the order given (a stable counting sort)."""
    indptr = np.zeros(n_rows + 1, dtype=np.int32)
    for r in rows:
        indptr[r + 1] += 1
    for r in range(n_rows):
        indptr[r + 1] += indptr[r]
    fill = indptr[:-1].copy()
    indices = np.empty(rows.shape[0], dtype=np.int32)
    for t in range(rows.shape[0]):
        r = rows[t]
        indices[fill[r]] = cols[t]
        fill[r] += 1
    return indptr, indices


@njit(cache=True, error_model="numpy")
def vertex_cells(faces: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``indptr`` (n + 1,) and ``indices`` (int32) of the cells around each of ``n``
    vertices, ascending."""
    return _by_rows(faces.ravel(), np.arange(faces.size) // 3, n)


@njit(cache=True, error_model="numpy")
def _sorted3(a: int, b: int, c: int) -> tuple[int, int, int]:
    """``a``, ``b``, ``c`` in ascending order."""
    if a > b:
        a, b = b, a
    if b > c:
        b, c = c, b
    if a > b:
        a, b = b, a
    return a, b, c


@njit(cache=True, error_model="numpy")
def known_cells(faces: np.ndarray, n: int, cells: np.ndarray) -> np.ndarray:
    """(k,) bool: whether the corners of each of ``cells`` (k, 3) are those of one of
    ``faces`` (m, 3), as sets of vertices (below ``n``). The cells around each vertex are
    looked through, not the sorted keys of every face."""
    indptr, around = vertex_cells(faces, n)
    known = np.zeros(cells.shape[0], dtype=np.bool_)
    for t in range(cells.shape[0]):
        a, b, c = _sorted3(cells[t, 0], cells[t, 1], cells[t, 2])
        for s in range(indptr[a], indptr[a + 1]):
            f = around[s]
            if _sorted3(faces[f, 0], faces[f, 1], faces[f, 2]) == (a, b, c):
                known[t] = True
                break
    return known


@njit(cache=True, error_model="numpy")
def _key_order(low: np.ndarray, high: np.ndarray, n: int) -> np.ndarray:
    """``np.argsort(low * n + high)`` for distinct pairs (``low < n``): a counting sort by
    ``low``, then each low's few entries sorted by ``high`` in place."""
    start = np.zeros(n + 1, dtype=np.int64)
    for v in low:
        start[v + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    fill = start[:-1].copy()
    order = np.empty(low.shape[0], dtype=np.int64)
    for t in range(low.shape[0]):
        v = low[t]
        order[fill[v]] = t
        fill[v] += 1
    for v in range(n):
        for a in range(start[v] + 1, start[v + 1]):
            t = order[a]
            b = a
            while b > start[v] and high[order[b - 1]] > high[t]:
                order[b] = order[b - 1]
                b -= 1
            order[b] = t
    return order


@njit(cache=True, error_model="numpy")
def topology(faces: np.ndarray, n: int) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray]:
    """The connectivity of :meth:`toolkit.morphogenesis.topology.Topology.of`, as its NumPy
    code computed it: whether the mesh is closed, 2-manifold at its edges and consistently
    wound; the edges (e, 2), each face's edge per slot (m, 3), each edge's two half-edges
    (e, 2: face * 3 + slot), and the CSR structure of the vertex adjacency (indices sorted
    within each row) and of the vertex-face incidence (faces in order)."""
    m = faces.shape[0]
    # Half-edge h = 3 * face + slot runs from faces[face, slot] to the next corner.
    forward = np.empty(3 * m, dtype=np.int64)
    f_low = np.empty(3 * m, dtype=np.int64)
    f_high = np.empty(3 * m, dtype=np.int64)
    backward = np.empty(3 * m, dtype=np.int64)
    b_low = np.empty(3 * m, dtype=np.int64)
    b_high = np.empty(3 * m, dtype=np.int64)
    n_forward = 0
    n_backward = 0
    for f in range(m):
        for j in range(3):
            tail = faces[f, j]
            head = faces[f, 2 if j == 1 else (1 if j == 0 else 0)]
            if tail < head:
                forward[n_forward] = 3 * f + j
                f_low[n_forward] = tail
                f_high[n_forward] = head
                n_forward += 1
            elif tail > head:
                backward[n_backward] = 3 * f + j
                b_low[n_backward] = head
                b_high[n_backward] = tail
                n_backward += 1
    e = n_forward
    empty = np.empty((0, 2), dtype=np.int64)
    nothing = np.empty(0, dtype=np.int32)
    if n_forward != n_backward:
        return False, empty, np.empty((0, 3), dtype=np.int64), empty, nothing, nothing, \
            nothing, nothing
    # Keys are distinct in a valid mesh, so any sort gives NumPy's order.
    order = _key_order(f_low[:e], f_high[:e], n)
    back_order = _key_order(b_low[:e], b_high[:e], n)
    for t in range(e):
        a = order[t]
        b = back_order[t]
        if f_low[a] != b_low[b] or f_high[a] != b_high[b]:
            return False, empty, np.empty((0, 3), dtype=np.int64), empty, nothing, nothing, \
                nothing, nothing
        if t > 0 and f_low[a] == f_low[order[t - 1]] and f_high[a] == f_high[order[t - 1]]:
            return False, empty, np.empty((0, 3), dtype=np.int64), empty, nothing, nothing, \
                nothing, nothing
    edges = np.empty((e, 2), dtype=np.int64)
    halves = np.empty((e, 2), dtype=np.int64)
    edge_of = np.empty((m, 3), dtype=np.int64)
    flat_edge_of = edge_of.ravel()
    for t in range(e):
        a = order[t]
        edges[t, 0] = f_low[a]
        edges[t, 1] = f_high[a]
        halves[t, 0] = forward[a]
        flat_edge_of[forward[a]] = t
        h = backward[back_order[t]]
        halves[t, 1] = h
        flat_edge_of[h] = t
    # Each row's neighbours ascending: those below it (the edges whose high end it is, in
    # edge order: lows ascending), then those above it (highs ascending).
    rows = np.empty(2 * e, dtype=np.int64)
    cols = np.empty(2 * e, dtype=np.int64)
    for t in range(e):
        rows[t] = edges[t, 1]
        cols[t] = edges[t, 0]
        rows[e + t] = edges[t, 0]
        cols[e + t] = edges[t, 1]
    adj_indptr, adj_indices = _by_rows(rows, cols, n)
    inc_indptr, inc_indices = vertex_cells(faces, n)
    return True, edges, edge_of, halves, adj_indptr, adj_indices, inc_indptr, inc_indices


# -- crossings (toolkit.morphogenesis.crossings) ---------------------------------------------

CROSSING_TOLERANCE = 1e-9
"""Relative slack of the segment-through-triangle test, as in :mod:`toolkit.meshcheck`."""

FOLDED = -0.999
"""Two cells that share an edge cross when their normals' cosine is below this (folded flat
onto each other), as in :mod:`toolkit.meshcheck`."""


FEW_CHANGED = 8
"""With fewer than one changed face in this many, :func:`crossing_pairs` buckets the changed
faces and passes every face over them (:func:`_query_pairs`), instead of bucketing every
face and testing the pairs that share a bucket (:func:`_bucket_pairs`): the same pairs,
without a grid of the whole surface for a handful of swapped or collapsed cells."""


FAN_LEAN = 0.25
"""A vertex's fan is a graph (:func:`_graph_fans`) only if every cell's normal has at least
this cosine with the fan's axis (leans less than 75.5 degrees from it)."""

FAN_THINNEST = 1e-6
"""... and every cell's corner at the vertex has a squared sine at least this (an angle of
at least 0.06 degrees), so that no sign below is a rounding error."""


@njit(cache=True, error_model="numpy")
def crossing_pairs(v: np.ndarray, f: np.ndarray, changed: np.ndarray, closed: bool
                   ) -> np.ndarray:
    """(k, 2) pairs of faces (low, high) that cross, at least one of each ``changed``; see
    :func:`toolkit.morphogenesis.crossings.crossing_pairs`. The pairs come in no particular
    order. ``closed``: the faces are closed, 2-manifold at their edges and consistently
    wound, so a pair that shares a vertex whose fan is a graph need not be tested."""
    m = f.shape[0]
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    for t in range(m):
        for a in range(3):
            x0, x1, x2 = v[f[t, 0], a], v[f[t, 1], a], v[f[t, 2], a]
            lo[t, a] = min(x0, x1, x2)
            hi[t, a] = max(x0, x1, x2)
    chosen = np.flatnonzero(changed)
    if FEW_CHANGED * chosen.shape[0] < m:
        # Too few pairs to test for the fans of the whole surface to pay.
        return _query_pairs(v, f, lo, hi, chosen, changed)
    fans = _graph_fans(v, f) if closed else np.zeros(v.shape[0], dtype=np.bool_)
    return _bucket_pairs(v, f, lo, hi, changed, fans)


@njit(cache=True, error_model="numpy")
def _graph_fans(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(n,) bool: vertices whose fan of cells is the graph of a function over a plane, so
    that no two of its cells cross (``f`` closed, 2-manifold at its edges, consistently
    wound).

    The plane is the one across the fan's axis (the sum of its cells' normals). Every cell
    must face along the axis (:data:`FAN_LEAN`) and not be a needle at the vertex
    (:data:`FAN_THINNEST`): then each cell, seen along the axis, is a wedge turning the
    same way about the vertex. The wedges of a closed fan turn a whole number of times
    around it; once (counted as the wedges that pass a half-line across the axis from one
    side to the other), and they cover the plane once, side by side. Two cells that share
    only the vertex then lie over wedges that meet only there, and two that share an edge
    lean apart by less than 151 degrees: neither can cross (the fold of
    :data:`FOLDED` is 177 degrees).
    """
    n = v.shape[0]
    m = f.shape[0]
    normal = np.empty((m, 3))
    axis = np.zeros((n, 3))
    for t in range(m):
        n0, n1, n2 = _twice_area_normal(v, f[t])
        normal[t, 0] = n0
        normal[t, 1] = n1
        normal[t, 2] = n2
        for j in range(3):
            c = f[t, j]
            axis[c, 0] += n0
            axis[c, 1] += n1
            axis[c, 2] += n2
    # A direction across each axis: the axis crossed with the coordinate axis it leans
    # least along (never parallel to it).
    across = np.empty((n, 3))
    for c in range(n):
        a0, a1, a2 = axis[c, 0], axis[c, 1], axis[c, 2]
        if abs(a0) <= abs(a1) and abs(a0) <= abs(a2):
            across[c, 0], across[c, 1], across[c, 2] = 0.0, a2, -a1
        elif abs(a1) <= abs(a2):
            across[c, 0], across[c, 1], across[c, 2] = -a2, 0.0, a0
        else:
            across[c, 0], across[c, 1], across[c, 2] = a1, -a0, 0.0
    leaning = np.zeros(n, dtype=np.bool_)
    turns = np.zeros(n, dtype=np.int64)
    for t in range(m):
        n0, n1, n2 = normal[t, 0], normal[t, 1], normal[t, 2]
        nn = n0 * n0 + n1 * n1 + n2 * n2
        for j in range(3):
            c = f[t, j]
            p = f[t, (j + 1) % 3]
            q = f[t, (j + 2) % 3]
            a0, a1, a2 = axis[c, 0], axis[c, 1], axis[c, 2]
            lean = n0 * a0 + n1 * a1 + n2 * a2
            x0, x1, x2 = v[p, 0] - v[c, 0], v[p, 1] - v[c, 1], v[p, 2] - v[c, 2]
            y0, y1, y2 = v[q, 0] - v[c, 0], v[q, 1] - v[c, 1], v[q, 2] - v[c, 2]
            if not (lean > 0.0
                    and lean * lean > FAN_LEAN * FAN_LEAN * nn * (a0 * a0 + a1 * a1 + a2 * a2)
                    and nn > FAN_THINNEST * (x0 * x0 + x1 * x1 + x2 * x2)
                    * (y0 * y0 + y1 * y1 + y2 * y2)):
                leaning[c] = True
                continue
            # Seen along the axis, the wedge from spoke p to spoke q turns about c the way
            # the axis points, by less than half a turn: it passes the half-line from the
            # side where ``across`` is negative to the side where it is not, or it does not.
            w0, w1, w2 = across[c, 0], across[c, 1], across[c, 2]
            if x0 * w0 + x1 * w1 + x2 * w2 < 0.0 <= y0 * w0 + y1 * w1 + y2 * w2:
                turns[c] += 1
    fans = np.empty(n, dtype=np.bool_)
    for c in range(n):
        fans[c] = turns[c] == 1 and not leaning[c]
    return fans


@njit(cache=True, error_model="numpy")
def _face_grid(lo: np.ndarray, hi: np.ndarray, faces: np.ndarray, most: int
               ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, np.ndarray,
                          np.ndarray]:
    """A grid of buckets about as wide as the mean box of ``faces`` (boxes ``lo``, ``hi``),
    wider if it would take more than ``most`` buckets, each face in every bucket its box
    meets. Returns the grid's
    corners (3,) and (3,), the bucket side, its shape (3,), the first slot of each bucket
    (b + 1,), the face in each slot, in the order of ``faces`` within each bucket, and the
    bucket of each face's low corner (k, 3) along each axis."""
    g_lo = np.empty(3)
    g_hi = np.empty(3)
    for a in range(3):
        g_lo[a] = lo[faces[0], a]
        g_hi[a] = hi[faces[0], a]
    mean_side = 0.0
    for t in faces:
        mean_side += (hi[t, 0] - lo[t, 0]) + (hi[t, 1] - lo[t, 1]) + (hi[t, 2] - lo[t, 2])
        for a in range(3):
            g_lo[a] = min(g_lo[a], lo[t, a])
            g_hi[a] = max(g_hi[a], hi[t, a])
    h = max(mean_side / (3.0 * faces.shape[0]), 1e-300)
    while ((g_hi[0] - g_lo[0]) / h + 1.0) * ((g_hi[1] - g_lo[1]) / h + 1.0) * (
            (g_hi[2] - g_lo[2]) / h + 1.0) > most:
        h *= 1.25
    shape = np.empty(3, dtype=np.int64)
    for a in range(3):
        shape[a] = int((g_hi[a] - g_lo[a]) / h) + 1
    total = shape[0] * shape[1] * shape[2]
    # Count, then fill.
    first = np.empty((faces.shape[0], 3), dtype=np.int32)
    last = np.empty((faces.shape[0], 3), dtype=np.int32)
    per = 1.0 / h
    for r in range(faces.shape[0]):
        for a in range(3):
            first[r, a] = _cell(lo[faces[r], a], g_lo[a], per, shape[a])
            last[r, a] = _cell(hi[faces[r], a], g_lo[a], per, shape[a])
    start = np.zeros(total + 1, dtype=np.int32)
    _spread(faces, first, last, shape, start[1:], np.empty(0, dtype=np.int32))
    for b in range(total):
        start[b + 1] += start[b]
    slots = np.empty(start[total], dtype=np.int32)
    _spread(faces, first, last, shape, start[:-1].copy(), slots)
    return g_lo, g_hi, h, shape, start, slots, first


@njit(cache=True, error_model="numpy")
def _bucket_pairs(v: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  changed: np.ndarray, fans: np.ndarray) -> np.ndarray:
    """The crossing pairs of :func:`crossing_pairs` (boxes ``lo``, ``hi`` of every face),
    with every face bucketed: each pair of faces in a bucket, at least one ``changed``, is
    tested there if it is the pair's home (the bucket holding the low corner of their
    overlap: a pair in several buckets is tested in that one only), and not at all if the
    two meet at a vertex of ``fans``.

    Both faces of a pair in a bucket reach it, so the bucket is the pair's home, the one of
    the higher of their low corners along each axis, exactly when along each axis one of
    them starts in it: a mask of the axes a face starts along rules out the pairs whose home
    is another. A bucket is wider than most faces (the grid's buckets fill the body's box,
    not its surface), and most pairs in it lie apart: sorted by their low corners along the
    axis the bucket's faces spread along most, each face meets only those that start
    before it ends (a sweep), and the rest are never read. Of the pairs a sweep meets, most
    are neighbouring cells meeting in a fan; the fan test is one more term of the sweep's
    sum, so only the few pairs left are read again, and the buckets can be larger (one per
    face: fewer faces lie in several).
    """
    _, _, _, shape, start, slots, first = _face_grid(lo, hi, np.arange(f.shape[0]),
                                                   f.shape[0] + 64)
    # Each face's corners, those not in ``fans`` replaced by a number no corner has: two
    # faces meet in a fan exactly when a corner of one equals one of these of the other.
    fan_corners = np.empty((f.shape[0], 3), dtype=np.int64)
    for r in range(f.shape[0]):
        for j in range(3):
            fan_corners[r, j] = f[r, j] if fans[f[r, j]] else -1 - j
    found = np.empty((16, 2), dtype=np.int64)
    count = 0
    most = 0
    for b in range(start.shape[0] - 1):
        most = max(most, start[b + 1] - start[b])
    faces = np.empty(most, dtype=np.int64)  # the bucket's, in sweep order
    keys = np.empty(most)
    starts = np.empty(most, dtype=np.int64)
    near = np.empty(most, dtype=np.int64)  # the faces a face is tested against
    # What the sweep reads of each face of the bucket, in sweep order and side by side.
    box = np.empty((most, 4))
    marks = np.empty((most, 4), dtype=np.int64)  # changed, then the three fan corners
    for b in range(start.shape[0] - 1):
        if start[b + 1] - start[b] < 2:
            continue
        bucket = slots[start[b]:start[b + 1]]
        axis = _spread_axis(lo, bucket)
        home = (b // (shape[1] * shape[2]), (b // shape[2]) % shape[1], b % shape[2])
        _sweep_order(lo, first, bucket, axis, home, faces, keys, starts)
        size = bucket.shape[0]
        x = (axis + 1) % 3
        y = (axis + 2) % 3
        for u in range(size):
            r = faces[u]
            box[u, 0], box[u, 1], box[u, 2], box[u, 3] = lo[r, x], hi[r, x], lo[r, y], hi[r, y]
            marks[u, 0] = changed[r]
            marks[u, 1], marks[u, 2], marks[u, 3] = (fan_corners[r, 0], fan_corners[r, 1],
                                                     fan_corners[r, 2])
        for s in range(size - 1):
            q = faces[s]
            end = hi[q, axis]
            q_lo_x, q_hi_x, q_lo_y, q_hi_y = box[s, 0], box[s, 1], box[s, 2], box[s, 3]
            c0, c1, c2 = f[q, 0], f[q, 1], f[q, 2]
            # The faces that start before q's box ends, kept if the pair is at home here,
            # has a changed face, overlaps along the other two axes and does not meet in a
            # fan (such cells cannot cross): one sum of all the tests, not a branch per test
            # (which way each goes cannot be foretold).
            kept = 0
            for u in range(s + 1, size):
                if keys[u] > end:
                    break  # this face and all after it start beyond q's box
                a0, a1, a2 = marks[u, 1], marks[u, 2], marks[u, 3]
                apart = ((a0 != c0) & (a0 != c1) & (a0 != c2) & (a1 != c0) & (a1 != c1)
                         & (a1 != c2) & (a2 != c0) & (a2 != c1) & (a2 != c2))
                near[kept] = faces[u]
                kept += (((starts[s] | starts[u]) == 7) & ((marks[s, 0] | marks[u, 0]) != 0)
                         & (max(q_lo_x, box[u, 0]) <= min(q_hi_x, box[u, 1]))
                         & (max(q_lo_y, box[u, 2]) <= min(q_hi_y, box[u, 3])) & apart)
            for t in range(kept):
                r = near[t]
                if _cross(v, f, min(q, r), max(q, r)):
                    found, count = _found(found, count, q, r)
    return found[:count].copy()


@njit(cache=True, error_model="numpy")
def _spread_axis(lo: np.ndarray, faces: np.ndarray) -> int:
    """The axis along which the low corners of ``faces`` spread most."""
    widest = -1.0
    best = 0
    for a in range(3):
        least = lo[faces[0], a]
        greatest = least
        for r in faces:
            least = min(least, lo[r, a])
            greatest = max(greatest, lo[r, a])
        if greatest - least > widest:
            widest = greatest - least
            best = a
    return best


@njit(cache=True, error_model="numpy")
def _sweep_order(lo: np.ndarray, first: np.ndarray, bucket: np.ndarray, axis: int,
                 home: tuple[int, int, int], faces: np.ndarray, keys: np.ndarray,
                 starts: np.ndarray) -> None:
    """Put the faces of ``bucket`` (grid cell ``home``; ``first``: each face's first bucket
    along each axis) into ``faces`` in order of their low corners along ``axis`` (ties: as
    in ``bucket``), with those corners in ``keys`` and, in ``starts``, the mask of the axes
    along which each starts in this bucket.

    Buckets hold a few faces each: an insertion sort is quickest."""
    for s in range(bucket.shape[0]):
        r = bucket[s]
        key = lo[r, axis]
        mask = ((first[r, 0] == home[0]) | ((first[r, 1] == home[1]) << 1)
                | ((first[r, 2] == home[2]) << 2))
        t = s
        while t > 0 and keys[t - 1] > key:
            faces[t] = faces[t - 1]
            keys[t] = keys[t - 1]
            starts[t] = starts[t - 1]
            t -= 1
        faces[t] = r
        keys[t] = key
        starts[t] = mask


@njit(cache=True, error_model="numpy")
def _query_pairs(v: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 bucketed: np.ndarray, changed: np.ndarray) -> np.ndarray:
    """The crossing pairs of :func:`crossing_pairs` (boxes ``lo``, ``hi`` of every face) for
    a few ``changed`` faces, ``bucketed``: they go into the grid, and every face is tested
    against those in the buckets its box meets, in the pair's home bucket only. Two changed
    faces are tested once, from the lower.

    The home, the bucket of the higher of the two low corners along each axis, is the one
    where one of the two starts (as in :func:`_bucket_pairs`): both reach it, and the bucket
    of a corner grows with the corner."""
    if bucketed.shape[0] == 0:
        return np.empty((0, 2), dtype=np.int64)
    # As many buckets as for every face: a few faces spread over the body still get buckets
    # about their own size, so each face meets only the changed faces near it.
    g_lo, g_hi, h, shape, start, slots, first = _face_grid(lo, hi, bucketed,
                                                           4 * f.shape[0] + 64)
    per = 1.0 / h
    position = np.empty(f.shape[0], dtype=np.int64)  # in ``bucketed`` (and ``first``)
    for t in range(bucketed.shape[0]):
        position[bucketed[t]] = t
    met = np.full(bucketed.shape[0], -1, dtype=np.int64)  # the last run each was met in
    run = 0
    found = np.empty((16, 2), dtype=np.int64)
    count = 0
    for q in range(f.shape[0]):
        if (hi[q, 0] < g_lo[0] or lo[q, 0] > g_hi[0] or hi[q, 1] < g_lo[1]
                or lo[q, 1] > g_hi[1] or hi[q, 2] < g_lo[2] or lo[q, 2] > g_hi[2]):
            continue  # beside every bucketed face
        f0 = _cell(max(lo[q, 0], g_lo[0]), g_lo[0], per, shape[0])
        f1 = _cell(max(lo[q, 1], g_lo[1]), g_lo[1], per, shape[1])
        f2 = _cell(max(lo[q, 2], g_lo[2]), g_lo[2], per, shape[2])
        last2 = _cell(min(hi[q, 2], g_hi[2]), g_lo[2], per, shape[2])
        for b0 in range(f0, _cell(min(hi[q, 0], g_hi[0]), g_lo[0], per, shape[0]) + 1):
            for b1 in range(f1, _cell(min(hi[q, 1], g_hi[1]), g_lo[1], per, shape[1]) + 1):
                # The row's buckets f2..last2 hold consecutive slots: one run. A face first
                # met in it is met in its home along the last axis (the first of its buckets
                # there, or f2), and passed over in the rest.
                row = (b0 * shape[1] + b1) * shape[2]
                run += 1
                for s in range(start[row + f2], start[row + last2 + 1]):
                    r = slots[s]
                    if r == q or (changed[q] and q > r):
                        continue  # each pair once (every bucketed face is changed)
                    t = position[r]
                    if met[t] == run:
                        continue
                    met[t] = run
                    if ((b0 == f0 or b0 == first[t, 0]) and (b1 == f1 or b1 == first[t, 1])
                            and _overlap(lo, hi, q, r) and _cross(v, f, q, r)):
                        found, count = _found(found, count, q, r)
    return found[:count].copy()


@njit(cache=True, error_model="numpy", inline="always")
def _overlap(lo: np.ndarray, hi: np.ndarray, q: int, r: int) -> bool:
    """Whether the boxes of faces ``q`` and ``r`` overlap."""
    return (max(lo[q, 0], lo[r, 0]) <= min(hi[q, 0], hi[r, 0])
            and max(lo[q, 1], lo[r, 1]) <= min(hi[q, 1], hi[r, 1])
            and max(lo[q, 2], lo[r, 2]) <= min(hi[q, 2], hi[r, 2]))


@njit(cache=True, error_model="numpy")
def _found(found: np.ndarray, count: int, q: int, r: int) -> tuple[np.ndarray, int]:
    """``found`` (room grown if full) with the pair (low, high) of ``q`` and ``r`` added at
    ``count``, and the new count."""
    if count == found.shape[0]:
        grown = np.empty((2 * count, 2), dtype=np.int64)
        grown[:count] = found
        found = grown
    found[count, 0] = min(q, r)
    found[count, 1] = max(q, r)
    return found, count + 1


@njit(cache=True, error_model="numpy")
def _spread(faces: np.ndarray, first: np.ndarray, last: np.ndarray, shape: np.ndarray,
            at: np.ndarray, slots: np.ndarray) -> None:
    """Each of ``faces`` into every bucket from its ``first`` to its ``last`` along each
    axis (a grid of ``shape``): counted into ``at`` when ``slots`` is empty, else put into
    ``slots`` at ``at`` (each bucket's next free slot, moved on)."""
    for r in range(faces.shape[0]):
        for b0 in range(first[r, 0], last[r, 0] + 1):
            for b1 in range(first[r, 1], last[r, 1] + 1):
                for b2 in range(first[r, 2], last[r, 2] + 1):
                    b = (b0 * shape[1] + b1) * shape[2] + b2
                    if slots.shape[0]:
                        slots[at[b]] = faces[r]
                    at[b] += 1


@njit(cache=True, error_model="numpy")
def _cell(x: float, lo: float, per: float, n: int) -> int:
    """The bucket along one axis holding ``x`` (at least ``lo``), the last for any beyond;
    ``per``: buckets per unit length."""
    return min(int((x - lo) * per), n - 1)


@njit(cache=True, error_model="numpy")
def _cross(v: np.ndarray, f: np.ndarray, t: int, u: int) -> bool:
    """Whether faces ``t`` and ``u`` cross (see :func:`crossing_pairs`)."""
    shared = 0
    st = -1  # slot in t of a shared vertex
    su = -1
    for i in range(3):
        for j in range(3):
            if f[t, i] == f[u, j]:
                shared += 1
                st = i
                su = j
    if shared == 0:
        for k in range(3):
            if _segment_hits(v, f[t, k], f[t, (k + 1) % 3], f[u]):
                return True
            if _segment_hits(v, f[u, k], f[u, (k + 1) % 3], f[t]):
                return True
        return False
    if shared == 1:
        return (_segment_hits(v, f[t, (st + 1) % 3], f[t, (st + 2) % 3], f[u])
                or _segment_hits(v, f[u, (su + 1) % 3], f[u, (su + 2) % 3], f[t]))
    if shared == 2:
        return _normal_cosine(v, f[t], f[u]) < FOLDED
    return False


@njit(cache=True, error_model="numpy")
def _normal_cosine(v: np.ndarray, s: np.ndarray, t: np.ndarray) -> float:
    """Cosine of the angle between the normals of triangles ``s`` and ``t`` (vertex ids)."""
    n0, n1, n2 = _twice_area_normal(v, s)
    m0, m1, m2 = _twice_area_normal(v, t)
    ln = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    lm = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    if ln == 0.0 or lm == 0.0:
        return 0.0
    return (n0 * m0 + n1 * m1 + n2 * m2) / (ln * lm)


@njit(cache=True, error_model="numpy")
def _twice_area_normal(v: np.ndarray, t: np.ndarray) -> tuple[float, float, float]:
    a, b, c = t[0], t[1], t[2]
    x0, x1, x2 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
    y0, y1, y2 = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
    return x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0


@njit(cache=True, error_model="numpy")
def _segment_hits(v: np.ndarray, p: int, q: int, t: np.ndarray) -> bool:
    """Whether the segment from vertex ``p`` to ``q`` passes through the interior of the
    triangle ``t`` (vertex ids), by Moller and Trumbore's test."""
    a, b, c = t[0], t[1], t[2]
    d0, d1, d2 = v[q, 0] - v[p, 0], v[q, 1] - v[p, 1], v[q, 2] - v[p, 2]
    e0, e1, e2 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
    g0, g1, g2 = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
    h0, h1, h2 = d1 * g2 - d2 * g1, d2 * g0 - d0 * g2, d0 * g1 - d1 * g0  # d x g
    det = e0 * h0 + e1 * h1 + e2 * h2
    if det == 0.0:
        return False
    inv = 1.0 / det
    s0, s1, s2 = v[p, 0] - v[a, 0], v[p, 1] - v[a, 1], v[p, 2] - v[a, 2]
    uu = (s0 * h0 + s1 * h1 + s2 * h2) * inv
    tol = CROSSING_TOLERANCE
    if not uu > tol:
        return False
    k0, k1, k2 = s1 * e2 - s2 * e1, s2 * e0 - s0 * e2, s0 * e1 - s1 * e0  # s x e
    w = (d0 * k0 + d1 * k1 + d2 * k2) * inv
    tt = (g0 * k0 + g1 * k1 + g2 * k2) * inv
    if not (w > tol and uu + w < 1.0 - tol and tt > tol and tt < 1.0 - tol):
        return False
    # Only now the (costlier) test that the segment is not parallel to the triangle's plane:
    # the answer is the same in either order, and most pairs have failed by here.
    scale = (np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) * np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
             * np.sqrt(d0 * d0 + d1 * d1 + d2 * d2))
    return abs(det) > 1e-12 * max(scale, 1e-300)


# -- cells and edges (toolkit.morphogenesis.tissue, .mechanics) ------------------------------


@njit(cache=True, error_model="numpy")
def row_dots(a: np.ndarray, b: np.ndarray, paired: bool) -> np.ndarray:
    """(k,) the dot products of the rows of two (k, 3) arrays in the order of
    :func:`toolkit.morphogenesis.tissue.dots` (``paired``: both rows lie side by side in
    memory, and einsum adds ``x0*y0 + x2*y2`` first; else left to right from zero)."""
    out = np.empty(a.shape[0])
    if paired:
        for i in range(a.shape[0]):
            out[i] = ((a[i, 0] * b[i, 0] + a[i, 2] * b[i, 2]) + a[i, 1] * b[i, 1]) + 0.0
    else:
        for i in range(a.shape[0]):
            out[i] = ((0.0 + a[i, 0] * b[i, 0]) + a[i, 1] * b[i, 1]) + a[i, 2] * b[i, 2]
    return out


@njit(cache=True, error_model="numpy")
def face_cross(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m, 3) cross product of each face's edges from its first corner, as
    :func:`toolkit.morphogenesis.tissue.face_cross` computed it in NumPy."""
    m = f.shape[0]
    out = np.empty((m, 3))
    for t in range(m):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        x0, x1, x2 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
        y0, y1, y2 = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
        out[t, 0] = x1 * y2 - x2 * y1
        out[t, 1] = x2 * y0 - x0 * y2
        out[t, 2] = x0 * y1 - x1 * y0
    return out


@njit(cache=True, error_model="numpy")
def _put_unit(out: np.ndarray, t: int, d0: float, d1: float, d2: float, floor: float
              ) -> None:
    """Row ``t`` of ``out``: (d0, d1, d2) over its length (at least ``floor``), as NumPy's
    ``d / norms(d)[:, None].clip(floor)`` gives it."""
    length = max(np.sqrt(_dot3(d0, d1, d2, d0, d1, d2)), floor)
    out[t, 0] = d0 / length
    out[t, 1] = d1 / length
    out[t, 2] = d2 / length


@njit(cache=True, error_model="numpy", inline="always")
def _row_sum(x: np.ndarray, indptr: np.ndarray, indices: np.ndarray, i: int
             ) -> tuple[float, float, float]:
    """The rows of the (k, 3) ``x`` that row ``i`` of a CSR pattern names, summed in stored
    order from zero: SciPy's product of a 0/1 sparse matrix with ``x``, for that row."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for jj in range(indptr[i], indptr[i + 1]):
        j = indices[jj]
        s0 += x[j, 0]
        s1 += x[j, 1]
        s2 += x[j, 2]
    return s0, s1, s2


@njit(cache=True, error_model="numpy")
def unit_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m, 3) each face's unit normal (zero's stays zero), as
    :func:`toolkit.morphogenesis.mechanics.within` computed it in NumPy."""
    out = face_cross(v, f)
    for t in range(f.shape[0]):
        _put_unit(out, t, out[t, 0], out[t, 1], out[t, 2], 1e-300)
    return out


@njit(cache=True, error_model="numpy")
def fold_cosines(unit: np.ndarray, edge_faces: np.ndarray) -> np.ndarray:
    """(e,) cosine between the ``unit`` normals of each edge's two faces (as ``np.einsum``
    sums it)."""
    out = np.empty(edge_faces.shape[0])
    for e in range(edge_faces.shape[0]):
        a, b = edge_faces[e, 0], edge_faces[e, 1]
        out[e] = _dot3(unit[a, 0], unit[a, 1], unit[a, 2], unit[b, 0], unit[b, 1], unit[b, 2])
    return out


@njit(cache=True, error_model="numpy")
def vertex_normals(face_crosses: np.ndarray, inc_indptr: np.ndarray, inc_indices: np.ndarray
                   ) -> np.ndarray:
    """(n, 3) area-weighted unit vertex normals, as
    :func:`toolkit.morphogenesis.tissue.vertex_normals` computed them with SciPy: each
    vertex's face cross products summed in the incidence's stored order."""
    n = inc_indptr.shape[0] - 1
    out = np.empty((n, 3))
    for i in range(n):
        s0, s1, s2 = _row_sum(face_crosses, inc_indptr, inc_indices, i)
        _put_unit(out, i, s0, s1, s2, 1e-300)
    return out


@njit(cache=True, error_model="numpy")
def face_to_vertex(values: np.ndarray, areas: np.ndarray, inc_indptr: np.ndarray,
                   inc_indices: np.ndarray) -> np.ndarray:
    """(n, k) the area-weighted average of the per-face ``values`` (m, k) over each vertex's
    faces, as :func:`toolkit.morphogenesis.tissue.face_to_vertex` computed it with SciPy:
    both sums in the incidence's stored order, each value times its area first."""
    n = inc_indptr.shape[0] - 1
    k = values.shape[1]
    out = np.empty((n, k))
    for i in range(n):
        weight = 0.0
        for jj in range(inc_indptr[i], inc_indptr[i + 1]):
            weight += areas[inc_indices[jj]]
        for c in range(k):
            total = 0.0
            for jj in range(inc_indptr[i], inc_indptr[i + 1]):
                t = inc_indices[jj]
                total += values[t, c] * areas[t]
            out[i, c] = total / weight
    return out


@njit(cache=True, error_model="numpy")
def local_scale(v: np.ndarray, edges: np.ndarray, degree: np.ndarray) -> np.ndarray:
    """(n,) mean length of the edges at each vertex, as
    :func:`toolkit.morphogenesis.mechanics.local_scale` computed it in NumPy: the lengths
    summed over the edges whose low end the vertex is, in edge order, plus those summed
    over the edges whose high end it is, over its degree."""
    n = v.shape[0]
    low = np.zeros(n)
    high = np.zeros(n)
    for e in range(edges.shape[0]):
        length = _length(v, edges[e, 0], edges[e, 1])
        low[edges[e, 0]] += length
        high[edges[e, 1]] += length
    out = np.empty(n)
    for i in range(n):
        out[i] = (low[i] + high[i]) / degree[i]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _length(v: np.ndarray, p: int, q: int) -> float:
    """|v[p] - v[q]| as :func:`toolkit.morphogenesis.tissue.norms` computes it."""
    d0, d1, d2 = v[p, 0] - v[q, 0], v[p, 1] - v[q, 1], v[p, 2] - v[q, 2]
    return np.sqrt(_dot3(d0, d1, d2, d0, d1, d2))


@njit(cache=True, error_model="numpy")
def relax(v: np.ndarray, adj_indptr: np.ndarray, adj_indices: np.ndarray,
          inv_degree: np.ndarray, normals: np.ndarray, rest_depth: np.ndarray,
          dents: np.ndarray, slide: float, rest_offset: np.ndarray, stiff: float,
          stiff_folds: float, iterations: int) -> np.ndarray:
    """The vertices after ``iterations`` steps of
    :func:`toolkit.morphogenesis.mechanics.relax`, as its NumPy code computed them: the
    neighbours' sum in stored order (SciPy's sparse product), dot products as ``np.einsum``,
    and each step's update term by term from the left."""
    n = v.shape[0]
    v = v.copy()
    after = np.empty_like(v)
    for _ in range(iterations):
        for i in range(n):
            s0, s1, s2 = _row_sum(v, adj_indptr, adj_indices, i)
            w = inv_degree[i]
            l0 = s0 * w - v[i, 0]
            l1 = s1 * w - v[i, 1]
            l2 = s2 * w - v[i, 2]
            n0, n1, n2 = normals[i, 0], normals[i, 1], normals[i, 2]
            depth = _dot3(l0, l1, l2, n0, n1, n2)
            excess = depth - rest_depth[i]
            push = (stiff_folds if excess > 0 and not dents[i] else stiff) * excess
            after[i, 0] = (v[i, 0] + slide * ((l0 - depth * n0) - rest_offset[i, 0])
                           ) + push * n0
            after[i, 1] = (v[i, 1] + slide * ((l1 - depth * n1) - rest_offset[i, 1])
                           ) + push * n1
            after[i, 2] = (v[i, 2] + slide * ((l2 - depth * n2) - rest_offset[i, 2])
                           ) + push * n2
        v, after = after, v
    return v


@njit(cache=True, error_model="numpy")
def umbrella_curvature(v: np.ndarray, adj_indptr: np.ndarray, adj_indices: np.ndarray,
                       degree: np.ndarray, normals: np.ndarray, scale: np.ndarray
                       ) -> np.ndarray:
    """(n,) each vertex's depth below its neighbours' centroid over its squared cell size
    ``scale``, as :func:`toolkit.morphogenesis.tissue.umbrella_curvature` computed it in
    NumPy (the neighbours summed in SciPy's stored order, over the degree)."""
    n = v.shape[0]
    out = np.empty(n)
    for i in range(n):
        s0, s1, s2 = _row_sum(v, adj_indptr, adj_indices, i)
        d = degree[i]
        depth = _dot3(s0 / d - v[i, 0], s1 / d - v[i, 1], s2 / d - v[i, 2],
                      normals[i, 0], normals[i, 1], normals[i, 2])
        size = max(scale[i], 1e-300)
        out[i] = -depth / (size * size)
    return out


@njit(cache=True, error_model="numpy")
def surface_gradient(v: np.ndarray, f: np.ndarray, face_crosses: np.ndarray,
                     inc_indptr: np.ndarray, inc_indices: np.ndarray, normals: np.ndarray,
                     values: np.ndarray) -> np.ndarray:
    """(n, 3) the tangential gradient of the per-cell ``values`` at each vertex, as
    :func:`toolkit.morphogenesis.mechanics.surface_gradient` computed it in NumPy: averages
    over a vertex's cells summed in the incidence's stored order (SciPy's sparse product),
    each cell's gradient summed over its corners in turn."""
    m = f.shape[0]
    n = v.shape[0]
    double_area = np.empty(m)
    for t in range(m):
        c0, c1, c2 = face_crosses[t, 0], face_crosses[t, 1], face_crosses[t, 2]
        double_area[t] = np.sqrt(_dot3(c0, c1, c2, c0, c1, c2))
    areas = 0.5 * double_area
    at_vertex = face_to_vertex(values.reshape((m, 1)), areas, inc_indptr, inc_indices)[:, 0]
    # Linear interpolation over each cell: grad = sum_i u_i (n x e_i) / (2A), where e_i is
    # the edge opposite corner i, oriented counter-clockwise.
    grad = np.zeros((m, 3))
    for t in range(m):
        size = max(double_area[t], 1e-300)
        n0 = face_crosses[t, 0] / size
        n1 = face_crosses[t, 1] / size
        n2 = face_crosses[t, 2] / size
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for i in range(3):
            p, q = f[t, (i + 1) % 3], f[t, (i + 2) % 3]
            e0, e1, e2 = v[q, 0] - v[p, 0], v[q, 1] - v[p, 1], v[q, 2] - v[p, 2]
            u = at_vertex[f[t, i]]
            g0 += u * (n1 * e2 - n2 * e1)
            g1 += u * (n2 * e0 - n0 * e2)
            g2 += u * (n0 * e1 - n1 * e0)
        grad[t, 0] = g0 / size
        grad[t, 1] = g1 / size
        grad[t, 2] = g2 / size
    out = face_to_vertex(grad, areas, inc_indptr, inc_indices)
    for i in range(n):
        along = _dot3(out[i, 0], out[i, 1], out[i, 2], normals[i, 0], normals[i, 1],
                      normals[i, 2])
        out[i, 0] -= along * normals[i, 0]
        out[i, 1] -= along * normals[i, 1]
        out[i, 2] -= along * normals[i, 2]
    return out


@njit(cache=True, error_model="numpy")
def six_volumes(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,) six times the signed volume of each face's tetrahedron with the origin,
    ``a . (b x c)``, and (3,) the sum over faces of that times ``a + b + c`` (in face order),
    as :func:`toolkit.morphogenesis.polarity.body` computed them in NumPy."""
    m = f.shape[0]
    out = np.empty(m)
    moment = np.zeros(3)
    for t in range(m):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        x0 = v[b, 1] * v[c, 2] - v[b, 2] * v[c, 1]
        x1 = v[b, 2] * v[c, 0] - v[b, 0] * v[c, 2]
        x2 = v[b, 0] * v[c, 1] - v[b, 1] * v[c, 0]
        six = _dot3(v[a, 0], v[a, 1], v[a, 2], x0, x1, x2)
        out[t] = six
        for k in range(3):
            term = six * ((v[a, k] + v[b, k]) + v[c, k])
            # NumPy's sum starts from the first term, not from zero (which turns -0.0 to 0.0).
            moment[k] = term if t == 0 else moment[k] + term
    return out, moment


@njit(cache=True, error_model="numpy")
def cell_directions(material: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m, 3) each cell's unit material direction, the sum of its corners' (first two
    first, as NumPy's sum over them adds) over its length (at least 1e-12), as
    :func:`toolkit.morphogenesis.morphogens.secretion` computed it."""
    m = f.shape[0]
    out = np.empty((m, 3))
    for t in range(m):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        d0 = (material[a, 0] + material[b, 0]) + material[c, 0]
        d1 = (material[a, 1] + material[b, 1]) + material[c, 1]
        d2 = (material[a, 2] + material[b, 2]) + material[c, 2]
        _put_unit(out, t, d0, d1, d2, 1e-12)
    return out


# -- rearrangement (toolkit.morphogenesis.division) ------------------------------------------


@njit(cache=True, error_model="numpy")
def swap_geometry(v: np.ndarray, f: np.ndarray, edge_faces: np.ndarray,
                  edge_slots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each cell's unit normal (m, 3), and each edge's Delaunay excess and its two cells'
    normals' cosine (e,), for :func:`toolkit.morphogenesis.division._swap`, as its NumPy code
    computed them (cross products as :func:`toolkit.morphogenesis.tissue.cross`, dot
    products as ``np.einsum``)."""
    m = f.shape[0]
    unit = np.empty((m, 3))
    cot = np.empty((m, 3))
    for t in range(m):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        x0, x1, x2 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
        y0, y1, y2 = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
        n0 = x1 * y2 - x2 * y1
        n1 = x2 * y0 - x0 * y2
        n2 = x0 * y1 - x1 * y0
        double_area = max(np.sqrt(_dot3(n0, n1, n2, n0, n1, n2)), 1e-300)
        unit[t, 0] = n0 / double_area
        unit[t, 1] = n1 / double_area
        unit[t, 2] = n2 / double_area
        for k in range(3):
            p, q, r = f[t, k], f[t, (k + 1) % 3], f[t, (k + 2) % 3]
            cot[t, k] = _dot3(v[q, 0] - v[p, 0], v[q, 1] - v[p, 1], v[q, 2] - v[p, 2],
                              v[r, 0] - v[p, 0], v[r, 1] - v[p, 1], v[r, 2] - v[p, 2]
                              ) / double_area
    e = edge_faces.shape[0]
    excess = np.empty(e)
    cosine = np.empty(e)
    for i in range(e):
        fa, fb = edge_faces[i, 0], edge_faces[i, 1]
        # The corners facing the edge: the one after it in each cell.
        excess[i] = -(cot[fa, (edge_slots[i, 0] + 2) % 3] + cot[fb, (edge_slots[i, 1] + 2) % 3])
        cosine[i] = _dot3(unit[fa, 0], unit[fa, 1], unit[fa, 2],
                          unit[fb, 0], unit[fb, 1], unit[fb, 2])
    return unit, excess, cosine


@njit(cache=True, error_model="numpy")
def terminal_edges(wanted: np.ndarray, edge_len: np.ndarray, face_edges: np.ndarray,
                   edge_faces: np.ndarray) -> np.ndarray:
    """The edges to bisect (ascending) for the ``wanted`` cells: the terminal edges of their
    longest-edge paths (for :func:`toolkit.morphogenesis.division.divide`).

    A cell's longest edge is the one of greatest (length, edge id), so the two cells of an
    edge agree on it even in a perfectly regular mesh; an edge is terminal when it is the
    longest of both its cells. The cell across a wanted cell's longest edge, if that edge is
    not terminal, must divide first: it is wanted too, and so on along the path (the closure
    of that rule, whatever order it is followed in)."""
    m = face_edges.shape[0]
    longest = np.empty(m, dtype=np.int64)
    for t in range(m):
        best = face_edges[t, 0]
        for j in range(1, 3):
            e = face_edges[t, j]
            if edge_len[e] > edge_len[best] or (edge_len[e] == edge_len[best] and e > best):
                best = e
        longest[t] = best
    n_edges = edge_faces.shape[0]
    terminal = np.empty(n_edges, dtype=np.bool_)
    for e in range(n_edges):
        terminal[e] = longest[edge_faces[e, 0]] == e and longest[edge_faces[e, 1]] == e
    candidate = wanted.copy()
    path = np.flatnonzero(wanted)
    chosen = np.zeros(n_edges, dtype=np.bool_)
    while path.shape[0]:
        further = np.empty(path.shape[0], dtype=np.int64)
        count = 0
        for t in path:
            e = longest[t]
            if terminal[e]:
                chosen[e] = True
                continue
            across = edge_faces[e, 1] if edge_faces[e, 0] == t else edge_faces[e, 0]
            if not candidate[across]:
                candidate[across] = True
                further[count] = across
                count += 1
        path = further[:count]
    return np.flatnonzero(chosen)


@njit(cache=True, error_model="numpy")
def smallest_angle_cosines(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m,) cosine of each cell's smallest angle, by the law of cosines on its sides, for
    :func:`toolkit.morphogenesis.division.extrude_squeezed`, as its NumPy code computed it
    (side lengths as :func:`toolkit.morphogenesis.tissue.norms`)."""
    m = f.shape[0]
    out = np.empty(m)
    for t in range(m):
        a, b, c = f[t, 0], f[t, 1], f[t, 2]
        # Side k is opposite corner k.
        s0 = _length(v, b, c)
        s1 = _length(v, c, a)
        s2 = _length(v, a, b)
        shortest = min(s0, s1, s2)
        # The other two, shorter first (np.sort's order; equal sides are interchangeable).
        if s0 <= s1 and s0 <= s2:
            o0, o1 = min(s1, s2), max(s1, s2)
        elif s1 <= s2:
            o0, o1 = min(s0, s2), max(s0, s2)
        else:
            o0, o1 = min(s0, s1), max(s0, s1)
        out[t] = (o0 * o0 + o1 * o1 - shortest * shortest) / max(2.0 * o0 * o1, 1e-300)
    return out


# -- morphogens (toolkit.morphogenesis.morphogens) -------------------------------------------


@njit(cache=True, error_model="numpy")
def _dot3(x0: float, x1: float, x2: float, y0: float, y1: float, y2: float) -> float:
    """``np.einsum("ij,ij->i")``'s dot product of two 3-vectors."""
    return (x0 * y0 + x2 * y2) + x1 * y1


EINSUM_BUFFER = 8192
"""Elements NumPy's einsum hands its inner loop at a time (its iterator's buffer size)."""


@njit(cache=True, error_model="numpy")
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """``np.einsum("i,i->", a, b)`` to the last bit: einsum hands NumPy's SIMD kernel
    (:func:`_chunk_dot`) :data:`EINSUM_BUFFER` elements at a time and adds each chunk's sum
    to the total."""
    total = 0.0
    for first in range(0, a.shape[0], EINSUM_BUFFER):
        last = min(first + EINSUM_BUFFER, a.shape[0])
        total = _chunk_dot(a[first:last], b[first:last]) + total
    return total


@njit(cache=True, error_model="numpy", inline="always")
def _chunk_dot(a: np.ndarray, b: np.ndarray) -> float:
    """``a . b`` as NumPy's baseline SIMD kernel sums it: two lanes (even and odd elements),
    blocks of eight added from the last pair down, then the rest pair by pair, then the lanes
    (:func:`_advance` sums two products in this order at once: change both or neither).

    The blocks are read as rows of an (blocks, 8) view: indexed by a loop counter and a
    constant, each row compiles to paired (SIMD) products and sums, the same operations in
    the same order, in half the time of indexing the flat array."""
    n = a.shape[0]
    blocks = n // 8
    rows_a = a[:8 * blocks].reshape((blocks, 8))
    rows_b = b[:8 * blocks].reshape((blocks, 8))
    even = 0.0
    odd = 0.0
    for k in range(blocks):
        t0 = rows_a[k, 6] * rows_b[k, 6] + even
        t1 = rows_a[k, 7] * rows_b[k, 7] + odd
        t0 = rows_a[k, 4] * rows_b[k, 4] + t0
        t1 = rows_a[k, 5] * rows_b[k, 5] + t1
        t0 = rows_a[k, 2] * rows_b[k, 2] + t0
        t1 = rows_a[k, 3] * rows_b[k, 3] + t1
        even = rows_a[k, 0] * rows_b[k, 0] + t0
        odd = rows_a[k, 1] * rows_b[k, 1] + t1
    i = 8 * blocks
    while i < n:
        even = a[i] * b[i] + even
        if i + 1 < n:
            odd = a[i + 1] * b[i + 1] + odd
        i += 2
    return even + odd


@njit(cache=True, error_model="numpy")
def flux_laplacian(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray,
                   face_edges: np.ndarray, edge_faces: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CSR ``indices`` (4 m) and ``data`` (4 m) of
    :func:`toolkit.morphogenesis.morphogens.flux_laplacian`, four entries per row (the cell
    itself, then the cells across its three edges), and its diagonal (m,)."""
    m = faces.shape[0]
    e = edges.shape[0]
    centroids = np.empty((m, 3))
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            centroids[f, k] = ((vertices[a, k] + vertices[b, k]) + vertices[c, k]) / 3.0
    weight = np.empty(e)
    for t in range(e):
        p, q = edges[t, 0], edges[t, 1]
        x0 = vertices[p, 0] - vertices[q, 0]
        x1 = vertices[p, 1] - vertices[q, 1]
        x2 = vertices[p, 2] - vertices[q, 2]
        f, g = edge_faces[t, 0], edge_faces[t, 1]
        y0 = centroids[f, 0] - centroids[g, 0]
        y1 = centroids[f, 1] - centroids[g, 1]
        y2 = centroids[f, 2] - centroids[g, 2]
        weight[t] = np.sqrt(_dot3(x0, x1, x2, x0, x1, x2)) / max(
            np.sqrt(_dot3(y0, y1, y2, y0, y1, y2)), 1e-9)
    indices = np.empty(4 * m, dtype=np.int32)
    data = np.empty(4 * m)
    diagonal = np.empty(m)
    for f in range(m):
        indices[4 * f] = f
        for k in range(3):
            t = face_edges[f, k]
            indices[4 * f + k + 1] = edge_faces[t, 1] if edge_faces[t, 0] == f else \
                edge_faces[t, 0]
            data[4 * f + k + 1] = -weight[t]
        # NumPy's sum of a row of three: left to right.
        diagonal[f] = (weight[face_edges[f, 0]] + weight[face_edges[f, 1]]) + weight[
            face_edges[f, 2]]
        data[4 * f] = diagonal[f]
    return indices, data, diagonal


@njit(cache=True, error_model="numpy")
def _matvec(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, x: np.ndarray,
            out: np.ndarray, four: bool) -> None:
    """``out = A @ x`` for a CSR matrix, each row summed in stored order from zero, as
    SciPy's product sums it. With ``four``, every row holds four entries (the flux
    Laplacian's), and the loop over them is unrolled (the same sums, in half the time)."""
    if four:
        for i in range(indptr.shape[0] - 1):
            s = 4 * i
            total = 0.0
            total += data[s] * x[indices[s]]
            total += data[s + 1] * x[indices[s + 1]]
            total += data[s + 2] * x[indices[s + 2]]
            total += data[s + 3] * x[indices[s + 3]]
            out[i] = total
        return
    for i in range(indptr.shape[0] - 1):
        total = 0.0
        for s in range(indptr[i], indptr[i + 1]):
            total += data[s] * x[indices[s]]
        out[i] = total


@njit(cache=True, error_model="numpy")
def _rows_of_four(indptr: np.ndarray) -> bool:
    """Whether every row of a CSR matrix holds exactly four entries."""
    return bool(np.all(np.diff(indptr) == 4))


@njit(cache=True, error_model="numpy")
def _advance(x: np.ndarray, r: np.ndarray, z: np.ndarray, p: np.ndarray, q: np.ndarray,
             inv_diag: np.ndarray, alpha: float) -> tuple[float, float]:
    """One conjugate-gradient update, ``x += alpha p``, ``r -= alpha q``, ``z = r / diag``,
    and the new ``r . z`` and ``r . r`` as :func:`_dot` sums them: a chunk of
    :data:`EINSUM_BUFFER` at a time, both sums in one pass (each is a chain of dependent
    additions; side by side, each runs while the other waits)."""
    m = x.shape[0]
    rz = 0.0
    rr = 0.0
    for first in range(0, m, EINSUM_BUFFER):
        last = min(first + EINSUM_BUFFER, m)
        # Views: a loop from a variable start compiles to scalar code, three times slower.
        xs, rs, zs = x[first:last], r[first:last], z[first:last]
        ps, qs, ds = p[first:last], q[first:last], inv_diag[first:last]
        for i in range(xs.shape[0]):
            xs[i] += alpha * ps[i]
            rs[i] -= alpha * qs[i]
            zs[i] = rs[i] * ds[i]
        n = xs.shape[0]
        blocks = n // 8
        rows_r = rs[:8 * blocks].reshape((blocks, 8))
        rows_z = zs[:8 * blocks].reshape((blocks, 8))
        e_rz = 0.0
        o_rz = 0.0
        e_rr = 0.0
        o_rr = 0.0
        # _chunk_dot's order, for both sums side by side; written out, since through a
        # shared helper the compiler no longer sees that three of its four arrays are one.
        for k in range(blocks):
            t0 = rows_r[k, 6] * rows_z[k, 6] + e_rz
            t1 = rows_r[k, 7] * rows_z[k, 7] + o_rz
            u0 = rows_r[k, 6] * rows_r[k, 6] + e_rr
            u1 = rows_r[k, 7] * rows_r[k, 7] + o_rr
            t0 = rows_r[k, 4] * rows_z[k, 4] + t0
            t1 = rows_r[k, 5] * rows_z[k, 5] + t1
            u0 = rows_r[k, 4] * rows_r[k, 4] + u0
            u1 = rows_r[k, 5] * rows_r[k, 5] + u1
            t0 = rows_r[k, 2] * rows_z[k, 2] + t0
            t1 = rows_r[k, 3] * rows_z[k, 3] + t1
            u0 = rows_r[k, 2] * rows_r[k, 2] + u0
            u1 = rows_r[k, 3] * rows_r[k, 3] + u1
            e_rz = rows_r[k, 0] * rows_z[k, 0] + t0
            o_rz = rows_r[k, 1] * rows_z[k, 1] + t1
            e_rr = rows_r[k, 0] * rows_r[k, 0] + u0
            o_rr = rows_r[k, 1] * rows_r[k, 1] + u1
        i = 8 * blocks
        while i < n:
            e_rz = rs[i] * zs[i] + e_rz
            e_rr = rs[i] * rs[i] + e_rr
            if i + 1 < n:
                o_rz = rs[i + 1] * zs[i + 1] + o_rz
                o_rr = rs[i + 1] * rs[i + 1] + o_rr
            i += 2
        rz = (e_rz + o_rz) + rz
        rr = (e_rr + o_rr) + rr
    return rz, rr


@njit(cache=True, error_model="numpy")
def conjugate_gradient(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray,
                       rhs: np.ndarray, x0: np.ndarray, diagonal: np.ndarray,
                       stop_factor: float, max_iter: int) -> np.ndarray:
    """Jacobi-preconditioned conjugate gradients on a CSR matrix, from ``x0``; stops once
    ``r . r <= stop_factor * rhs . rhs`` (see
    :func:`toolkit.morphogenesis.morphogens.conjugate_gradient`)."""
    m = rhs.shape[0]
    four = _rows_of_four(indptr)
    x = x0.copy()
    q = np.empty(m)
    _matvec(indptr, indices, data, x, q, four)
    r = np.empty(m)
    for i in range(m):
        r[i] = rhs[i] - q[i]
    stop = stop_factor * _dot(rhs, rhs)
    inv_diag = np.empty(m)
    z = np.empty(m)
    for i in range(m):
        inv_diag[i] = 1.0 / diagonal[i]
        z[i] = r[i] * inv_diag[i]
    p = z.copy()
    rz = _dot(r, z)
    rr = _dot(r, r)
    for _ in range(max_iter):
        if rr <= stop or rz == 0.0:
            break
        _matvec(indptr, indices, data, p, q, four)
        alpha = rz / _dot(p, q)
        rz_new, rr = _advance(x, r, z, p, q, inv_diag, alpha)
        beta = rz_new / rz
        for i in range(m):
            p[i] = z[i] + beta * p[i]
        rz = rz_new
    return x


@njit(cache=True, error_model="numpy")
def diffuse(indices: np.ndarray, data: np.ndarray, laplacian_diagonal: np.ndarray,
            areas: np.ndarray, concentration: np.ndarray, secretion: np.ndarray,
            diffusion: np.ndarray, decay: np.ndarray, dt: float, stop_factor: float,
            max_iter: int) -> np.ndarray:
    """(m, s): one backward-Euler step of every species (see
    :func:`toolkit.morphogenesis.morphogens.step`), on the flux Laplacian of
    :func:`flux_laplacian`, each solved by :func:`conjugate_gradient` from its field."""
    m, species = concentration.shape
    indptr = np.arange(0, 4 * m + 1, 4).astype(np.int32)
    out = np.empty((m, species))
    scaled = np.empty(4 * m)
    diagonal = np.empty(m)
    rhs = np.empty(m)
    x0 = np.empty(m)
    for s in range(species):
        spread = dt * diffusion[s]
        kept = 1.0 + dt * decay[s]
        for i in range(4 * m):
            scaled[i] = data[i] * spread
        for i in range(m):
            diagonal[i] = spread * laplacian_diagonal[i] + areas[i] * kept
            scaled[4 * i] = diagonal[i]
            rhs[i] = areas[i] * (concentration[i, s] + dt * secretion[i, s])
            x0[i] = concentration[i, s]
        out[:, s] = conjugate_gradient(indptr, indices, scaled, rhs, x0, diagonal,
                                       stop_factor, max_iter)
    return out
