"""Cell growth, cell movement, and the mechanical relaxation that follows them.

Growth pushes the surface outward where cells expand; movement slides cells along the surface
up (or down) a morphogen gradient; relaxation then lets the tissue settle: a tangential part
evens out cell shapes without changing the form (fixed cells, which cannot divide, return to
their own shapes instead), and a normal part (surface stiffness) keeps the surface smooth.
Displacements are capped at a fraction of the local cell size, so a cell is never pushed
through its neighbours in one step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toolkit.morphogenesis.crossings import uncrossed
from toolkit.morphogenesis.genotype import Growth, Mechanics, Movement
from toolkit.morphogenesis.polarity import body
from toolkit.morphogenesis.tissue import (
    Recent,
    Tissue,
    cell_angles,
    cell_areas,
    cross,
    dots,
    face_cross,
    face_to_vertex,
    norms,
    row_min,
    umbrella_curvature,
    vertex_normals,
)
from toolkit.morphogenesis.topology import Topology

MAX_STEP = 0.3
"""Largest displacement in one step, as a fraction of the mean length of a vertex's edges."""


_SCALES: Recent[np.ndarray] = Recent()


def local_scale(vertices: np.ndarray, topology: Topology) -> np.ndarray:
    """(n,) mean length of the edges at each vertex (read-only; remembered for the last few
    ``vertices`` and ``topology``, as :func:`~toolkit.morphogenesis.tissue.face_cross` is)."""
    known = _SCALES.get(vertices, topology)
    if known is not None:
        return known
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    return _SCALES.put((vertices, topology), kernels.local_scale(
        np.ascontiguousarray(vertices, dtype=np.float64), topology.edges, topology.degree))


def capped(step: np.ndarray, scale: np.ndarray, most: float = MAX_STEP) -> np.ndarray:
    """``step`` with each vertex's displacement shortened to ``most`` times its ``scale``."""
    norm = norms(step)
    limit = most * scale
    factor = np.where(norm > limit, limit / np.maximum(norm, 1e-300), 1.0)
    return step * factor[:, None]


def grow(tissue: Tissue, topology: Topology, genes: Growth, gap: float = 0.0,
         vigour: float = 1.0, frame: RestFrame | None = None) -> Tissue:
    """Push each vertex outward by the growth of the cells around it, times ``vigour``.

    Growth is contact-inhibited: a vertex facing another wall of the embryo closer than
    ``2 * gap`` cell sizes slows down, and stops at ``gap``, as pressed tissue does. With a
    ``frame`` (fixed cells) and :attr:`~toolkit.morphogenesis.genotype.Growth.most` set,
    growth is determinate: a vertex slows once it has moved half that share of the body's
    extent from where it started, and stops growing at all of it, so a swelling reaches its
    full height wherever it grows and no further (relaxation can still carry a thin part,
    such as a stem on a swelling base, somewhat further).
    """
    twice_area_normal = face_cross(tissue.vertices, tissue.faces)
    areas = cell_areas(tissue.vertices, tissue.faces)
    excess = tissue.concentration[:, genes.morphogen] - genes.threshold
    per_cell = genes.basal + genes.rate * excess.clip(0.0)
    speed = face_to_vertex(per_cell, areas, topology.incidence) * vigour
    normal = vertex_normals(twice_area_normal, topology.incidence)
    if frame is not None and genes.most > 0:
        limit = genes.most * frame.extent
        grown = norms(tissue.vertices - frame.start)
        speed = speed * ((limit - grown) / (0.5 * limit)).clip(0.0, 1.0)
    scale = local_scale(tissue.vertices, topology)
    if gap > 0 and speed.max() > 0:
        # Only vertices that really grow can run into a wall.
        moving = np.flatnonzero(speed > 0.1 * speed.max())
        i, dist = wall_ahead(tissue.vertices, normal, 2.0 * gap * scale, moving,
                             float(scale.mean()))
        speed = speed.copy()
        speed[i] *= (dist / (gap * scale[i]) - 1.0).clip(0.0, 1.0)  # 0 at gap, 1 at 2 gaps
    return tissue.with_(vertices=tissue.vertices + capped(normal * speed[:, None], scale))


def surface_gradient(tissue: Tissue, topology: Topology, values: np.ndarray) -> np.ndarray:
    """(n, 3) tangential gradient at each vertex of a per-cell field ``values``."""
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    v = np.ascontiguousarray(tissue.vertices, dtype=np.float64)
    f = np.ascontiguousarray(tissue.faces, dtype=np.int64)
    twice_area_normal = face_cross(v, f)
    incidence = topology.incidence
    return kernels.surface_gradient(
        v, f, twice_area_normal, incidence.indptr, incidence.indices,
        np.ascontiguousarray(vertex_normals(twice_area_normal, incidence)),
        np.ascontiguousarray(values, dtype=np.float64))


def move(tissue: Tissue, topology: Topology, genes: Movement) -> Tissue:
    """Slide cells along the surface up the gradient of the movement morphogen."""
    grad = surface_gradient(tissue, topology, tissue.concentration[:, genes.morphogen])
    step = capped(genes.speed * grad, local_scale(tissue.vertices, topology))
    return tissue.with_(vertices=tissue.vertices + step)


STIFFEST = 0.5
"""Largest share of its excess depth a vertex makes up in one relaxation step. Stiffer would
overshoot: the normal part is an explicit step of the umbrella operator, whose eigenvalues
reach 2, so a step over a half of the excess feeds its own error back larger (a body of
stiff folds (bending 0.5, folds 8) inflated itself seventeenfold in fifteen cycles)."""

DEEPEST = 0.6
"""Largest rest depth of a vertex below its neighbours, in cell sizes (an icosahedron's
vertices lie 0.53 below theirs)."""


@dataclass(frozen=True)
class RestFrame:
    """What a tissue whose cells are fixed was like when growth began: its cell sizes, body
    radius and extent, where each vertex sat among its neighbours, how deep its corners and
    how close its walls were, and where its vertices were.

    A rest depth is a curvature times a squared cell size. While cells divide, that size is
    the cells' own; once they are fixed (no division or death: an ancestor, a lineage's
    children), a cell stretched by growth would deepen its own rest and pull itself out
    further, without end (a gourd's stem tip). Measured against :meth:`scale` instead, the
    size the cell had, grown with the whole body, only the body's growth deepens it.
    """

    scale: np.ndarray
    radius: float
    offset: np.ndarray
    """(n, 2) where each vertex sat, at the start, off the centroid of its neighbours along
    the surface: in its own tangent frame (:func:`tangent_frame`), in cell sizes. An
    ancestor's cells are not all alike (a stem's are narrow, a facet's wide): relaxation
    keeps them as they were, instead of evening them out and wearing the form away."""
    deepest: np.ndarray
    """(n,) largest rest depth of each vertex, in cell sizes: :data:`DEEPEST`, or deeper
    where the ancestor itself is (a diamond's corners, a rock's edges), so that its sharpest
    features are kept too."""
    apart: np.ndarray
    """(n,) how far each vertex was, at the start, from a wall it faces, in cell sizes (``inf``
    beyond the contact gap): contact keeps walls no closer than they were, so a thin shell
    (a mask) is not pushed thicker."""
    start: np.ndarray
    """(n, 3) the vertices at the start."""
    extent: float
    """The body's extent at the start (:func:`toolkit.phylogenesis.features.extent`)."""

    @classmethod
    def of(cls, tissue: Tissue, topology: Topology, contact: float = 0.0) -> RestFrame:
        """The frame of ``tissue`` now; ``contact`` is the gap (cell sizes) contact keeps."""
        v = tissue.vertices
        scale = local_scale(v, topology)
        n = vertex_normals(face_cross(v, tissue.faces), topology.incidence)
        lap = topology.adjacency @ v / topology.degree[:, None] - v
        t1, t2 = tangent_frame(v, n, topology)
        offset = np.stack([dots(lap, t1), dots(lap, t2)],
                          axis=1) / scale[:, None]
        deepest = np.maximum(DEEPEST, np.abs(tissue.rest) * scale)
        apart = np.full(len(v), np.inf)
        if contact > 0:
            i, dist = wall_ahead(v, n, contact * scale, spacing=float(scale.mean()))
            apart[i] = dist / scale[i]
        # The extent the shape measures report (phylogenesis imports morphogenesis: import here).
        from toolkit.phylogenesis.features import extent

        return cls(scale, body(tissue)[1], offset, deepest, apart, v.copy(),
                   extent(tissue.mesh()))

    def now(self, tissue: Tissue) -> np.ndarray:
        """(n,) each vertex's rest cell size, grown with the body since the start."""
        return self.scale * (body(tissue)[1] / self.radius)

    def rest_offset(self, tissue: Tissue, normals: np.ndarray, topology: Topology,
                    scale: np.ndarray) -> np.ndarray:
        """(n, 3) each vertex's rest offset from its neighbours' centroid, in its tangent
        plane now, at its cell size now; less, down to none, where a cell around it is
        thinning toward a sliver (:data:`EVEN_OUT`): there it evens out, as dividing
        tissue does, for growth stretches cells that cannot divide."""
        t1, t2 = tangent_frame(tissue.vertices, normals, topology)
        thinnest = row_min(cell_angles(tissue.vertices, tissue.faces))
        inc = topology.incidence
        at_vertex = np.minimum.reduceat(thinnest[inc.indices], inc.indptr[:-1])
        low, high = EVEN_OUT
        keep = ((at_vertex - low) / (high - low)).clip(0.0, 1.0)
        return (keep * scale)[:, None] * (self.offset[:, :1] * t1 + self.offset[:, 1:] * t2)


EVEN_OUT = (15.0, 25.0)
"""Smallest corner angles (degrees) of the cells around a vertex between which it goes from
evening out (below) to keeping its rest place among its neighbours (above)."""


def tangent_frame(vertices: np.ndarray, normals: np.ndarray, topology: Topology
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) twice: unit tangents at each vertex, the first toward its first neighbour (in
    the adjacency's order), the second across it, so the frame turns with the tissue."""
    first = topology.adjacency.indices[topology.adjacency.indptr[:-1]]
    toward = vertices[first] - vertices
    t1 = toward - dots(toward, normals)[:, None] * normals
    t1 /= norms(t1)[:, None].clip(1e-300)
    return t1, cross(normals, t1)


def relax(tissue: Tissue, topology: Topology, genes: Mechanics,
          iterations: int | None = None, dents: np.ndarray | None = None,
          tangential: bool = True, frame: RestFrame | None = None) -> Tissue:
    """Let the tissue settle: even out cell shapes (tangential) and bend toward the rest shape.

    The normal part is surface stiffness toward the tissue's rest curvature
    (:attr:`Tissue.rest`), not toward a flat sheet: an ancestor keeps its own form, and what
    growth made stays once plasticity has set it. Folds deeper than their rest shape are
    stiffer than bulges (``folds`` times the bending, at most :data:`STIFFEST`): where two
    lobes grow side by side, the fold between them fills in instead of pinching shut.
    Vertices marked in ``dents`` (where cells are dying) keep plain bending: those
    indentations are meant. With ``tangential`` off (plants), cells do not slide past each
    other. With a ``frame`` (fixed cells), rest depths are measured against its cell sizes,
    and cells slide back to where they sat among their neighbours instead of evening out
    (:class:`RestFrame`): an ancestor whose cells do not grow stays as it is.
    """
    v = tissue.vertices
    inv_degree = 1.0 / topology.degree[:, None]
    # Normals and cell sizes change little while the tissue settles; one set serves every step.
    n = vertex_normals(face_cross(v, tissue.faces), topology.incidence)
    scale = local_scale(v, topology)
    # The rest depth scales with the square of the cell size (so it survives division); capped
    # at DEEPEST cell sizes (or an ancestor's own depth), a sharp tip cannot pull itself out
    # without end.
    rest_scale = scale if frame is None else frame.now(tissue)
    deepest = DEEPEST * scale if frame is None else frame.deepest * rest_scale
    rest_depth = -(tissue.rest * rest_scale**2).clip(-deepest, deepest)
    slide = genes.relaxation if tangential else 0.0
    # Fixed cells slide back to where they sat among their neighbours; dividing cells even out.
    rest_offset = 0.0 if frame is None or slide == 0.0 else frame.rest_offset(
        tissue, n, topology, scale)
    stiff, stiff_folds = min(genes.bending, STIFFEST), min(genes.bending * genes.folds, STIFFEST)
    # Each step: the umbrella vector to the neighbours' centroid, its depth along the normal
    # (> 0 where the neighbours lie outside: a fold), the tangential part slid by ``slide``
    # and the depth beyond the rest depth taken back by the stiffness (kernels.relax).
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    adjacency = topology.adjacency
    v = kernels.relax(
        np.ascontiguousarray(v, dtype=np.float64), adjacency.indptr, adjacency.indices,
        inv_degree[:, 0], np.ascontiguousarray(n, dtype=np.float64),
        np.ascontiguousarray(rest_depth, dtype=np.float64),
        np.zeros(len(v), dtype=bool) if dents is None else np.ascontiguousarray(dents),
        float(slide), np.broadcast_to(rest_offset, v.shape).astype(np.float64), float(stiff),
        float(stiff_folds), int(genes.iterations if iterations is None else iterations))
    return tissue.with_(vertices=v)


def set_rest(tissue: Tissue, topology: Topology, plasticity: float, growth: float = 1.0,
             frame: RestFrame | None = None) -> Tissue:
    """Plasticity: the rest curvature moves a fraction ``plasticity`` toward the current one.

    ``growth`` is how much the body's size grew this cycle: the rest shape grows with it
    (a rest curvature fixed while the body grows would bend it outward without end). With a
    ``frame`` (fixed cells), the current curvature is measured against its cell sizes, as
    :func:`relax` measures the rest.

    What the rest moves toward is averaged over each ring, so that it takes up form, not the
    noise of cells. While cells divide, the rest is the embryo's own grown form, and averaging
    it keeps folds from pinching shut. With fixed cells the rest is an ancestor's shape: only
    the change is averaged, since averaging the rest itself would wear away its edges and
    ridges (a cactus lost half its curvature in ten cycles).
    """
    tissue = tissue.with_(rest=tissue.rest / growth)
    if plasticity == 0.0:
        return tissue
    now = umbrella_curvature(tissue.vertices, tissue.faces, topology)
    if frame is None:
        now = 0.5 * (now + topology.adjacency @ now / topology.degree)
        return tissue.with_(rest=tissue.rest + plasticity * (now - tissue.rest))
    now = now * (local_scale(tissue.vertices, topology) / frame.now(tissue)) ** 2
    change = now - tissue.rest
    change = 0.5 * (change + topology.adjacency @ change / topology.degree)
    return tissue.with_(rest=tissue.rest + plasticity * change)


BUCKETS = 2.0
"""Side of the neighbour search's buckets, in mean edge lengths (speed only, not results)."""

CORNER_SLACK = 0.6
"""Most by which a triangle of a wall can come closer than its corners, in cell sizes."""

CLEARANCE = 0.4
"""Largest share of the gap to another wall that a vertex may close in one cycle. Both walls
together close at most 0.8 of it, so two parts of the surface cannot pass through each other
(a point of a triangle moves no further than the furthest of its corners)."""


def within(start: np.ndarray, end: np.ndarray, topology: Topology, faces: np.ndarray,
           k: int = 12, probe: float = 5.0) -> np.ndarray:
    """``end``, with each vertex's move from ``start`` shortened to keep the surface sound.

    First, clearance: a vertex may close :data:`CLEARANCE` of the gap to each nearby wall,
    less the most by which a triangle of that wall can come closer than its corners
    (:data:`CORNER_SLACK` cell sizes). Its walls are the vertices among its ``k`` nearest
    that lie outside its two rings of neighbours, and the facing walls straight ahead of it
    and behind it within ``probe`` cell sizes (:func:`wall_ahead`), all as they stood at
    ``start``; moves along a wall, such as a limb's flanks as the limb extends, are free.
    Moves toward a wall are shortened to respect it, by a factor that varies smoothly over
    the surface (the tightest factor within two rings, averaged over each ring: never more
    than a vertex's own), so a region held back near a wall stays smooth instead of
    crumpling, and no triangle moves further than its tightest corner allows. The walls
    are found on a grid of buckets (:func:`toolkit.morphogenesis.kernels.held_back`),
    exactly as a k-d tree finds them, and only where the move could reach them.

    Then no cell may turn over or fold onto its neighbour: the moves of the corners of any
    cell that turns by more than :data:`TURN` degrees, or of two cells whose fold closes past
    :data:`FOLD` degrees, are halved until none does (and dropped if that does not suffice).
    Last, no cell may cross another (:func:`~toolkit.morphogenesis.crossings.uncrossed`).
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo, not before

    step = end - start
    scale = local_scale(start, topology)
    normals = vertex_normals(face_cross(start, faces), topology.incidence)
    a = topology.adjacency
    factor, near_wall = kernels.held_back(
        np.ascontiguousarray(start, dtype=np.float64), normals,
        np.ascontiguousarray(scale, dtype=np.float64), a.indptr.astype(np.int64),
        a.indices.astype(np.int64), np.ascontiguousarray(step, dtype=np.float64),
        min(k, len(start)), probe, BUCKETS * float(scale.mean()), CLEARANCE, CORNER_SLACK)
    if near_wall:
        for _ in range(2):
            factor = np.minimum(factor, np.minimum.reduceat(factor[a.indices], a.indptr[:-1]))
        factor = a @ factor / topology.degree
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    before = kernels.unit_normals(np.ascontiguousarray(start, dtype=np.float64), faces)
    fold = np.cos(np.radians(FOLD))
    folded_before = kernels.fold_cosines(before, topology.edge_faces) < fold
    for attempt in range(12):
        moved = start + step * factor[:, None]
        after = kernels.unit_normals(moved, faces)
        bad = dots(before, after) < np.cos(np.radians(TURN))
        folds = (kernels.fold_cosines(after, topology.edge_faces) < fold) & ~folded_before
        bad[topology.edge_faces[folds].ravel()] = True
        if not bad.any():
            return uncrossed(start, moved, faces, topology)
        # Hold back the whole neighbourhood, smoothly: holding back single corners would fold
        # the cells around them instead.
        held = np.zeros(len(start))
        held[faces[bad].ravel()] = 1.0
        for _ in range(2):
            held = np.maximum(held, topology.adjacency @ held / topology.degree)
        factor *= 1.0 - (1.0 if attempt >= 8 else 0.5) * held
    return uncrossed(start, start + step * factor[:, None], faces, topology)


TURN = 60.0
"""Most a cell may turn in one cycle, degrees."""

FOLD = 150.0
"""Most the normals of two neighbouring cells may come to differ, degrees (a fold closing
further would bring them face to face)."""


def wall_ahead(vertices: np.ndarray, normals: np.ndarray, reach: np.ndarray,
               among: np.ndarray | None = None, spacing: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the wall of the embryo that each vertex faces, if one is within ``reach``.

    For vertex ``i`` the question is: which vertex is nearest the point ``reach[i]`` ahead of
    ``i`` along its outward normal? Stepping that far off the surface puts every vertex of
    ``i``'s own sheet at least ``reach[i]`` away, so a wall nearer than that is found first. It
    counts when it faces back (normals opposed) and lies ahead; its distance along the normal
    is returned. One nearest-neighbour query per vertex, instead of every pair within reach.

    ``spacing`` (the mean edge length, by default the mean reach) sizes the buckets the
    search uses; it changes how fast the answer comes, not the answer.

    Returns the vertices ``i`` (of ``among``, default all) that face a wall, and its distance.
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo, not before

    idx = np.arange(len(vertices)) if among is None else np.asarray(among, dtype=np.int64)
    if len(idx) == 0:
        return idx, np.zeros(0)
    if spacing is None:
        spacing = float(reach[idx].mean())
    return kernels.wall_ahead(np.ascontiguousarray(vertices, dtype=np.float64),
                              np.ascontiguousarray(normals, dtype=np.float64),
                              np.ascontiguousarray(reach, dtype=np.float64), idx,
                              BUCKETS * spacing)


def keep_apart(tissue: Tissue, topology: Topology, gap: float,
               frame: RestFrame | None = None) -> Tissue:
    """Contact forces: push back walls that face another wall closer than ``gap`` cell sizes
    (or, with a ``frame``, closer than they were at the start, if that is less).

    Each such vertex is pushed back along its own normal by half the missing gap (the other
    wall gets the other half from its own side).
    """
    v = tissue.vertices
    n = vertex_normals(face_cross(v, tissue.faces), topology.incidence)
    scale = local_scale(v, topology)
    want = gap * scale if frame is None else np.minimum(gap, frame.apart) * scale
    i, dist = wall_ahead(v, n, want, spacing=float(scale.mean()))
    if len(i) == 0:
        return tissue
    shift = np.zeros(len(v))
    shift[i] = 0.5 * (want[i] - dist)
    return tissue.with_(vertices=v - n * shift[:, None])
