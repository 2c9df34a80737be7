"""Oriented growth: limbs, plates and pockets grown along the axis of a morphogen's region.

Isotropic growth pushes each cell along its own normal, so a region that grows faster swells
into a dome whose flanks push sideways: round forms (MORPHOGENESIS.md §1). Here a region's
cells share one direction, its *axis*: the concentration-weighted mean normal of the tissue
around a source of the morphogen (the flanks of a protrusion, whose normals cancel around it,
take the axis of its tip). This is the polarity field of the growing-polarised-tissue
framework (Kennaway & Coen 2011), taken from the morphogen itself:

- :func:`elongate` moves the region along its axis, faster where the morphogen is higher:
  the tissue is stretched along the gradient and extends into a limb that keeps its width,
  and a limb grown long enough forks into two branches;
- :func:`flatten` also spreads the region within the plane of its axis and the body axis
  and draws its two faces toward that plane: a plate, fin or wing;
- :func:`invaginate` sinks the region against its axis: a pocket with steep walls.

Each returns a displacement per vertex; the growth cycle adds them to the others and keeps
the whole step clear of the embryo's other walls (:func:`toolkit.morphogenesis.mechanics.clear`).
"""

from __future__ import annotations

import numpy as np

from toolkit.morphogenesis.genotype import Elongation, Flattening, Invagination, Source
from toolkit.morphogenesis.tissue import (
    Recent,
    Tissue,
    cell_areas,
    cross,
    dots,
    face_cross,
    face_to_vertex,
    norms,
    vertex_normals,
)
from toolkit.morphogenesis.topology import Topology


def response(tissue: Tissue, topology: Topology, morphogen: int, threshold: float,
             saturation: float) -> np.ndarray:
    """(n,) each vertex's response to a morphogen, in [0, 1).

    The concentration above ``threshold`` (area-weighted over the vertex's cells) acts by a
    saturating law, ``x / (x + saturation)``: a region well above threshold moves as a whole
    at nearly its full rate, and only its fringe lags behind.
    """
    areas = cell_areas(tissue.vertices, tissue.faces)
    at_vertex = face_to_vertex(tissue.concentration[:, morphogen], areas, topology.incidence)
    above = (at_vertex - threshold).clip(0.0)
    return above / (above + saturation)


def region_axes(tissue: Tissue, topology: Topology, weight: np.ndarray,
                directions: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) unit axis and (n, 3) centre of the region each vertex belongs to.

    A source's region is the tissue within about ``reach`` radians of its direction on the
    ancestor (material directions, so a region travels with its tissue however it grows).
    Its axis is the mean normal, and its centre the mean position, of its tissue weighted
    by ``weight`` (the response to the morphogen) and area; a vertex takes the blend of the regions
    it belongs to, each by its membership and total weight.
    """
    twice_area_normal = face_cross(tissue.vertices, tissue.faces)
    normals = vertex_normals(twice_area_normal, topology.incidence)
    area = _vertex_areas(tissue, topology)
    cosines = tissue.material @ directions.T  # (n, k)
    member = np.exp((cosines - 1.0) / (0.5 * reach**2))
    mass = member * (weight * area)[:, None]  # (n, k)
    total = mass.sum(axis=0)  # (k,)
    axes = mass.T @ normals
    axes /= norms(axes)[:, None].clip(1e-300)
    centres = (mass.T @ tissue.vertices) / total[:, None].clip(1e-300)
    blend = member * total[None, :]
    axis = blend @ axes
    axis /= norms(axis)[:, None].clip(1e-300)
    centre = (blend @ centres) / blend.sum(axis=1, keepdims=True).clip(1e-300)
    return axis, centre


_VERTEX_AREAS: Recent[np.ndarray] = Recent()


def _vertex_areas(tissue: Tissue, topology: Topology) -> np.ndarray:
    """(n,) a third of the area of the cells around each vertex (read-only; remembered for
    the last few tissues, as each oriented process asks for the same one's)."""
    areas = cell_areas(tissue.vertices, tissue.faces)
    known = _VERTEX_AREAS.get(areas, topology.incidence)
    if known is not None:
        return known
    return _VERTEX_AREAS.put((areas, topology.incidence), topology.incidence @ areas / 3.0)


_BODIES: Recent[tuple[np.ndarray, float]] = Recent()


def body(tissue: Tissue) -> tuple[np.ndarray, float]:
    """The embryo's centre (of its volume) and the radius of the sphere of equal volume.

    Remembered for the last few vertex and face arrays (a growth cycle asks four times for
    the body before its moves); the centre is read-only.
    """
    v, f = tissue.vertices, tissue.faces
    known = _BODIES.get(v, f)
    if known is not None:
        return known
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    six_volumes, moment = kernels.six_volumes(np.ascontiguousarray(v, dtype=np.float64),
                                              np.ascontiguousarray(f, dtype=np.int64))
    volume = six_volumes.sum() / 6.0
    centre = moment / (24.0 * volume)
    return _BODIES.put((v, f), (centre, float(np.cbrt(3.0 * volume / (4.0 * np.pi)))))


def _within_span(tissue: Tissue, span: float) -> np.ndarray:
    """(n,) 1 near the body, falling to 0 at ``span`` body radii beyond it: outgrowth that
    reaches its length stops, as organs reach a set size."""
    centre, radius = body(tissue)
    r = norms(tissue.vertices - centre) / radius
    return (1.0 - (r - 1.0) / span).clip(0.0, 1.0)


def _region(tissue: Tissue, topology: Topology, genes: Elongation | Flattening | Invagination,
            sources: tuple[Source, ...]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Response, axis and centre of the regions of ``genes``' morphogen; None if none acts."""
    w = response(tissue, topology, genes.morphogen, genes.threshold, genes.saturation)
    directions = np.array([s.direction for s in sources
                           if s.species == genes.morphogen]).reshape(-1, 3)
    if not w.any() or len(directions) == 0:
        return None
    return (w, *region_axes(tissue, topology, w, directions, genes.reach))


FORK_PLANE = (0.0, 0.0, 1.0)
"""A limb forks in the plane of its axis and this direction (projected off the axis)."""

FORK_RAMP = 0.3
"""Length over which a limb's tip turns from straight to forked, in body radii."""

FORK_MIDLINE = 0.1
"""Half-width of the cleft between two branches, in body radii: tissue this near the limb's
midplane lags behind the branches on either side."""


def elongate(tissue: Tissue, topology: Topology, genes: Elongation,
             sources: tuple[Source, ...]) -> np.ndarray:
    """(n, 3) displacement extending each region along its axis (forked beyond ``fork_at``)."""
    region = _region(tissue, topology, genes, sources)
    if region is None:
        return np.zeros_like(tissue.vertices)
    w, axis, centre = region
    rate = genes.rate * w * _within_span(tissue, genes.span)
    if genes.fork == 0:
        return rate[:, None] * axis
    # Beyond the fork each side of the midplane extends along its own tilted axis; the midline
    # stays behind, so the cleft between the branches deepens as they grow.
    body_centre, radius = body(tissue)
    forked = ((norms(tissue.vertices - body_centre) / radius - 1.0 - genes.fork_at)
              / FORK_RAMP).clip(0.0, 1.0)
    across = _across(axis, np.asarray(FORK_PLANE))
    side = np.tanh(dots(tissue.vertices - centre, across)
                   / (FORK_MIDLINE * radius))
    turn = genes.fork * forked
    direction = np.cos(turn)[:, None] * axis + (np.sin(turn) * side)[:, None] * across
    return (rate * (1.0 - forked * (1.0 - np.abs(side))))[:, None] * direction


def _across(a: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(n, 3) unit vectors perpendicular to the unit axes ``a``, in the plane of each axis and
    ``direction``; where an axis is ``direction`` itself, any perpendicular serves."""
    b = direction[None, :] - (a @ direction)[:, None] * a
    other = np.where(np.abs(a[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]),
                     np.array([[0.0, 1.0, 0.0]]))
    fallback = other - dots(other, a)[:, None] * a
    b = np.where(norms(b)[:, None] > 0.1, b, fallback)
    return b / norms(b)[:, None]


def invaginate(tissue: Tissue, topology: Topology, genes: Invagination,
               sources: tuple[Source, ...]) -> np.ndarray:
    """(n, 3) displacement sinking each region against its axis."""
    region = _region(tissue, topology, genes, sources)
    if region is None:
        return np.zeros_like(tissue.vertices)
    w, axis, _ = region
    centre, radius = body(tissue)
    r = norms(tissue.vertices - centre) / radius
    above_floor = ((r - (1.0 - genes.depth)) / genes.depth).clip(0.0, 1.0)
    return -(genes.rate * w * above_floor)[:, None] * axis


def flatten(tissue: Tissue, topology: Topology, genes: Flattening,
            sources: tuple[Source, ...]) -> np.ndarray:
    """(n, 3) displacement growing each region out as a plate.

    The plate's plane holds the region's axis ``a`` and the body axis projected off it, ``b``;
    its thickness direction is ``t = a x b``.
    """
    region = _region(tissue, topology, genes, sources)
    if region is None:
        return np.zeros_like(tissue.vertices)
    w, a, centre = region
    b = _across(a, np.asarray(genes.axis))
    t = cross(a, b)
    offset = tissue.vertices - centre
    along_b = dots(offset, b)
    across = dots(offset, t)
    half = 0.5 * genes.thickness
    squeeze = genes.squeeze * np.sign(across) * (np.abs(across) - half).clip(0.0)
    acting = (w > 0).astype(np.float64)
    return ((genes.rate * w * _within_span(tissue, genes.span))[:, None] * a
            + (genes.spread * w * np.tanh(along_b / genes.thickness))[:, None] * b
            - (acting * squeeze)[:, None] * t)
