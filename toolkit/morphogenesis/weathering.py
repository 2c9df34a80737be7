"""Weathering: erosion and sedimentation, the non-biological shape change of mineral lineages.

The paper names as its first limitation that VM and VP simulate only biological processes,
while "rocks may change in shape due to geological processes such as erosion or
sedimentation"; this module is that process, for a rock (or any ancestor) that weathers
instead of growing. One call of :func:`weather` is one cycle:

- **Erosion**: the surface retreats along its inward normal at
  ``(retreat + erosion * (H+ / <|H|>) ** curvature) / durability``, where ``H`` is the mean
  curvature (positive where convex) and ``<|H|>`` its area-weighted mean over the surface, so
  the rates are lengths per cycle at the object's typical curvature, whatever its size. Edges
  and corners (large ``H``) wear fastest, flat faces and hollows (``H <= 0``) slowest: the
  *spheroidal weathering* by which a block becomes a round boulder.
- **Sedimentation**: in hollows (``H < 0``) material is deposited, moving the surface outward
  at ``sedimentation * (H- / <|H|>) ** curvature``: dents, cracks and crevices fill in.
- **Durability**: the rock need not be equally hard everywhere. With ``durability > 0`` a
  smooth random field ``z`` (unit standard deviation, patches ``grain`` radians across on the
  tissue's material sphere, so the pattern moves with the rock) divides the erosion rate by
  ``exp(durability * z)``: hard patches stand out as knobs, soft ones wear into pits, and two
  rocks under the same genes weather differently.

With ``curvature = 1`` erosion and sedimentation together are a mean-curvature flow, the
classic model of a weathering surface. The curvature-driven part is taken semi-implicitly
(Desbrun, Meyer, Schroeder & Barr 1999: each vertex moves toward where its neighbours will be,
by the share of its depth below them that gives the wanted rate, at most ``MAX_RATE``), so it
smooths and never overshoots, however fine the roughness; the tangential part of that pull
keeps cells evenly spread. The mesh stays sound by construction: no step exceeds ``MAX_STEP``
of the local cell size; a wall closes at most ``CLOSING`` of its distance to the wall it moves
toward, and stops ``THINNEST`` cell sizes short of it (a stem wears thin, not through); and a
step that would fold a cell over or make it a sliver is shortened. Cells keep their
connectivity (no cell is added or removed), so a weathered rock corresponds vertex for vertex
to the one it came from.

Sources (see ``MORPHOGENESIS.md`` section 6): mesh weathering with curvature-dependent erosion
speed, fast where H is high and slow where H <= 0 (scitepress 2019, paper 75664); Jones et al.
(BYU), spheroidal weathering fastest at large +H and cavernous weathering at large -H, with
durability and colluvium deposition, a cube becoming a sphere; the suggested explicit form
``x <- x - dt (a + b max(H, 0)) n / durability`` for erosion and ``x <- x + dt s max(-H, 0) n``
for sediment, with H from the cotangent Laplacian. Cavernous weathering (retreat at large
``-H`` where the wall is thick) and Bloore's collision-frequency PDE (its form unconfirmed) are
not modelled.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from toolkit.morphogenesis.crossings import uncrossed
from toolkit.morphogenesis.genotype import Weathering
from toolkit.morphogenesis.tissue import Tissue, dots, face_cross, norms, vertex_normals
from toolkit.morphogenesis.topology import Topology

MAX_STEP = 0.2
"""Largest displacement in one cycle, as a fraction of the mean length of a vertex's edges."""

MAX_RATE = 1.0
"""Largest share of its depth below its neighbours that a vertex is moved in one cycle. The
semi-implicit step is stable at any share, but above about 1 the tips of thin parts (a stem,
a cactus arm) wear so fast that their cells fold into each other."""

CLOSING = 0.25
"""Largest fraction of the distance to a facing wall that one step may close."""

THINNEST = 1.0
"""Thinnest a part may wear down to, in cell sizes (no wall moves closer to the one behind)."""

SHARPEST = 12.0
"""No step may make a cell's smallest angle smaller than this (degrees) and than it was."""

SPREAD = 0.5
"""Tangential relaxation per cycle: the share of the pull toward the neighbours' centroid, in
the tangent plane, that keeps cells evenly spread while the surface retreats."""

BUMPS = 64
"""Random bumps summed into the durability field."""


def weather(tissue: Tissue, topology: Topology, genes: Weathering, rng: Any = None) -> Tissue:
    """One cycle of erosion and sedimentation; returns the new tissue (the input is unchanged).

    Parameters
    ----------
    tissue : Tissue
        The rock: a closed, outward-wound surface.
    topology : Topology
        Its connectivity (unchanged by weathering).
    genes : Weathering
        Rates; nothing moves when ``genes.enabled`` is false.
    rng : int, numpy.random.SeedSequence, numpy.random.Generator or None
        Draws the durability pattern (used only when ``genes.durability > 0``). Give the same
        seed (or a fresh generator from the same seed) every cycle to keep one pattern for a
        whole development; the pattern lives on the tissue's material directions, so it moves
        with the rock.

    Returns
    -------
    Tissue
        ``tissue`` with its vertices moved; faces, material and morphogens as they were.
    """
    if not genes.enabled:
        return tissue
    v = tissue.vertices
    twice_area_normal = face_cross(v, tissue.faces)
    normal = vertex_normals(twice_area_normal, topology.incidence)
    h, area = mean_curvature(v, tissue.faces, topology)
    typical = float((area * np.abs(h)).sum() / area.sum())
    if typical <= 0:
        return tissue
    # Relative curvature, raised to the gene's power (0 ** 0 is 1, hence the masks).
    convex = (h.clip(0.0) / typical) ** genes.curvature * (h > 0)
    concave = ((-h).clip(0.0) / typical) ** genes.curvature * (h < 0)
    hardness = np.ones(len(v)) if genes.durability == 0 else np.exp(
        genes.durability * durability_field(tissue.material, genes.grain, rng))
    # The pull toward the neighbours' centroid: its normal part is the vertex's depth below
    # them (> 0 where convex), its tangential part what would even out the cells around it.
    pull = topology.adjacency @ v / topology.degree[:, None] - v
    depth = -dots(pull, normal)
    wear = genes.erosion * convex / hardness * (depth > 0)
    fill = genes.sedimentation * concave * (depth < 0)
    # Curvature-driven wear and fill move a vertex toward its neighbours' centroid by the
    # share ``rate`` of its depth that gives the wanted normal step. Taken semi-implicitly
    # (toward where the neighbours will be), the step never overshoots, however fast the
    # rate or fine the roughness: the finest bumps flatten, they do not flip over.
    rate = ((wear + fill) / np.abs(depth).clip(1e-300)).clip(0.0, MAX_RATE)
    step = _implicit_step(v, topology, rate) - v
    scale = local_scale(v, topology)
    speed = dots(step, normal) - genes.retreat / hardness
    speed = speed.clip(-MAX_STEP * scale, MAX_STEP * scale)
    speed = _within_clearance(v, normal, speed, scale)
    # Normal steps crowd cells together where a corner wears away (their normals converge):
    # the tangential part of the pull toward the neighbours' centroid (at least SPREAD of it)
    # spreads them out again without changing the form.
    tangential = step - dots(step, normal)[:, None] * normal
    spread = (SPREAD - rate).clip(0.0)
    tangential += spread[:, None] * (pull + depth[:, None] * normal)
    tangential = _capped(tangential, MAX_STEP * scale)
    step = normal * speed[:, None] + tangential
    moved = _unfolded(v, step, tissue.faces, twice_area_normal)
    return tissue.with_(vertices=uncrossed(v, moved, tissue.faces, topology))


def _implicit_step(v: np.ndarray, topology: Topology, rate: np.ndarray) -> np.ndarray:
    """Positions ``x`` with ``x = v + rate * (centroid of x's neighbours - x)``: one backward
    Euler step of umbrella smoothing at per-vertex rates (Desbrun, Meyer, Schroeder & Barr
    1999), stable for any rate."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    moving = rate > 0
    if not moving.any():
        return v
    n = len(v)
    mean = sp.diags(1.0 / topology.degree) @ topology.adjacency      # neighbours' centroid
    system = sp.identity(n, format="csr") + sp.diags(rate) @ (sp.identity(n) - mean)
    return splu(sp.csc_matrix(system)).solve(np.ascontiguousarray(v))


def _capped(step: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """``step`` with each row shortened to at most ``limit``."""
    length = norms(step)
    return step * np.minimum(1.0, limit / length.clip(1e-300))[:, None]


def mean_curvature(vertices: np.ndarray, faces: np.ndarray, topology: Topology
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(n,) mean curvature at each vertex (positive where convex; ``1/r`` on a sphere of radius
    ``r``) from the cotangent Laplacian, and (n,) mixed vertex areas (they tile the surface).

    ``H = -(L x) . n / (2 A)`` with ``L x = sum_j (cot a_ij + cot b_ij) / 2 (x_j - x_i)``, ``A``
    the mixed area (Voronoi, or a half or quarter of an obtuse triangle; Meyer, Desbrun,
    Schroeder & Barr 2003) and ``n`` the area-weighted vertex normal.
    """
    n = len(vertices)
    tri = vertices[faces]
    laplacian = np.zeros((n, 3))
    twice_area_normal = face_cross(vertices, faces)
    double_area = norms(twice_area_normal).clip(1e-300)
    cot = np.empty((len(faces), 3))
    length2 = np.empty((len(faces), 3))
    for k in range(3):
        i, j = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]   # the edge opposite corner k
        a, b = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cot[:, k] = dots(a, b) / double_area
        edge = tri[:, (k + 2) % 3] - tri[:, (k + 1) % 3]
        length2[:, k] = dots(edge, edge)
        pull = 0.5 * cot[:, k, None] * edge
        for axis in range(3):
            laplacian[:, axis] += np.bincount(i, pull[:, axis], n)
            laplacian[:, axis] -= np.bincount(j, pull[:, axis], n)
    # Voronoi share of corner k: the two edges at k, each times the cotangent across from it.
    voronoi = (np.roll(length2, -1, axis=1) * np.roll(cot, -1, axis=1)
               + np.roll(length2, -2, axis=1) * np.roll(cot, -2, axis=1)) / 8.0
    face_area = 0.5 * double_area[:, None]
    obtuse = cot < 0
    share = np.where(obtuse.any(axis=1, keepdims=True),
                     np.where(obtuse, face_area / 2.0, face_area / 4.0), voronoi)
    area = np.bincount(faces.ravel(), share.ravel(), n)
    normal = vertex_normals(twice_area_normal, topology.incidence)
    h = -dots(laplacian, normal) / (2.0 * area.clip(1e-300))
    return h, area


def durability_field(material: np.ndarray, grain: float, rng: Any = None) -> np.ndarray:
    """(n,) smooth random field of unit standard deviation over the vertices' material
    directions: a sum of :data:`BUMPS` Gaussian bumps ``grain`` radians wide, of random
    centre and signed weight, drawn from ``rng``."""
    rng = np.random.default_rng(rng)
    centres = rng.normal(size=(BUMPS, 3))
    centres /= norms(centres)[:, None]
    weights = rng.normal(size=BUMPS)
    cosine = (material @ centres.T).clip(-1.0, 1.0)
    field = np.exp(-(np.arccos(cosine) / grain) ** 2) @ weights
    spread = float(field.std())
    return (field - field.mean()) / spread if spread > 0 else np.zeros(len(material))


def local_scale(vertices: np.ndarray, topology: Topology) -> np.ndarray:
    """(n,) mean length of the edges at each vertex."""
    e = topology.edges
    length = norms(vertices[e[:, 0]] - vertices[e[:, 1]])
    n = len(vertices)
    return (np.bincount(e[:, 0], length, n) + np.bincount(e[:, 1], length, n)) \
        / topology.degree


def _within_clearance(v: np.ndarray, normal: np.ndarray, speed: np.ndarray, scale: np.ndarray
                      ) -> np.ndarray:
    """``speed`` limited so no vertex closes more than :data:`CLOSING` of the gap to a wall it
    moves toward: deposition toward the opposite wall of a crevice, erosion toward the far
    side of a thin plate.

    For vertex ``i`` moving along ``d = sign(speed) n``, the wall is found as the vertex
    nearest the point a few cell sizes ahead along ``d``; it counts when it faces back and
    lies ahead (as in the growth mechanics' contact handling).
    """
    moving = np.flatnonzero(speed != 0)
    if len(moving) == 0:
        return speed
    direction = normal[moving] * np.sign(speed[moving])[:, None]
    reach = 4.0 * scale[moving]
    _, j = cKDTree(v).query(v[moving] + direction * reach[:, None], k=1)
    along = dots(v[j] - v[moving], direction)
    facing = dots(direction, normal[j] * np.sign(speed[moving])[:, None])
    wall = (facing < -0.3) & (along > 0) & (along < reach)
    out = speed.copy()
    i = moving[wall]
    room = (along[wall] - THINNEST * scale[i]).clip(0.0)
    out[i] = np.sign(speed[i]) * np.minimum(np.abs(speed[i]), CLOSING * room)
    return out


def _smallest_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) cosine of the smallest corner angle of each face (larger: a sharper corner)."""
    tri = vertices[faces]
    out = np.full(len(faces), -1.0)
    for k in range(3):
        a, b = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cos = dots(a, b) / (norms(a) * norms(b)).clip(1e-300)
        out = np.maximum(out, cos)
    return out


def _unfolded(v: np.ndarray, step: np.ndarray, faces: np.ndarray, before: np.ndarray,
              tries: int = 4) -> np.ndarray:
    """``v + step``, with the steps of the vertices of a cell halved (``tries`` times, then
    dropped) while it would turn by more than 60 degrees, or its smallest angle would fall
    below :data:`SHARPEST` and below what it was: weathering wears a surface down, it never
    folds a cell over or squeezes it into a sliver."""
    step = step.copy()
    floor = np.cos(np.radians(SHARPEST))
    sharp_before = _smallest_angles(v, faces)
    attempt = 0
    while True:  # ends: every round stills more vertices, and a still cell is as it was
        moved = v + step
        after = face_cross(moved, faces)
        sharp = _smallest_angles(moved, faces)
        bad = (dots(before, after) < 0.5 * norms(before) * norms(after)) | (
            (sharp > floor) & (sharp > sharp_before))
        if not bad.any():
            return moved
        step[np.unique(faces[bad])] *= 0.5 if attempt < tries else 0.0
        attempt += 1
