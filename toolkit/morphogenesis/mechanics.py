"""Cell growth, cell movement, and the mechanical relaxation that follows them.

Growth pushes the surface outward where cells expand; movement slides cells along the surface
up (or down) a morphogen gradient; relaxation then lets the tissue settle: a tangential part
evens out cell shapes without changing the form, and a normal part (surface stiffness) keeps
the surface smooth. Displacements are capped at a fraction of the local cell size, so a cell
is never pushed through its neighbours in one step.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from toolkit.morphogenesis.genotype import Growth, Mechanics, Movement
from toolkit.morphogenesis.tissue import (
    Tissue,
    cross,
    face_cross,
    face_to_vertex,
    norms,
    vertex_normals,
)
from toolkit.morphogenesis.topology import Topology

MAX_STEP = 0.3
"""Largest displacement in one step, as a fraction of the mean length of a vertex's edges."""


def local_scale(vertices: np.ndarray, topology: Topology) -> np.ndarray:
    """(n,) mean length of the edges at each vertex."""
    e = topology.edges
    length = norms(vertices[e[:, 0]] - vertices[e[:, 1]])
    total = np.bincount(e[:, 0], length, len(vertices)) + np.bincount(e[:, 1], length,
                                                                       len(vertices))
    return total / topology.degree


def _capped(step: np.ndarray, scale: np.ndarray) -> np.ndarray:
    norm = norms(step)
    limit = MAX_STEP * scale
    factor = np.where(norm > limit, limit / np.maximum(norm, 1e-300), 1.0)
    return step * factor[:, None]


def grow(tissue: Tissue, topology: Topology, genes: Growth, gap: float = 0.0) -> Tissue:
    """Push each vertex outward by the growth of the cells around it.

    Growth is contact-inhibited: a vertex facing another wall of the embryo closer than
    ``2 * gap`` cell sizes slows down, and stops at ``gap``, as pressed tissue does.
    """
    twice_area_normal = face_cross(tissue.vertices, tissue.faces)
    areas = 0.5 * norms(twice_area_normal)
    excess = tissue.concentration[:, genes.morphogen] - genes.threshold
    per_cell = genes.basal + genes.rate * excess.clip(0.0)
    speed = face_to_vertex(per_cell, areas, topology.incidence)
    normal = vertex_normals(twice_area_normal, topology.incidence)
    scale = local_scale(tissue.vertices, topology)
    if gap > 0 and speed.max() > 0:
        # Only vertices that really grow can run into a wall.
        moving = np.flatnonzero(speed > 0.1 * speed.max())
        i, dist = wall_ahead(tissue.vertices, normal, 2.0 * gap * scale, moving)
        speed = speed.copy()
        speed[i] *= (dist / (gap * scale[i]) - 1.0).clip(0.0, 1.0)  # 0 at gap, 1 at 2 gaps
    return tissue.with_(vertices=tissue.vertices + _capped(normal * speed[:, None], scale))


def surface_gradient(tissue: Tissue, topology: Topology, values: np.ndarray) -> np.ndarray:
    """(n, 3) tangential gradient at each vertex of a per-cell field ``values``."""
    v, f = tissue.vertices, tissue.faces
    twice_area_normal = face_cross(v, f)
    double_area = norms(twice_area_normal)
    normal = twice_area_normal / double_area[:, None].clip(1e-300)
    at_vertex = face_to_vertex(values, 0.5 * double_area, topology.incidence)
    # Linear interpolation over each triangle: grad = sum_i u_i (n x e_i) / (2A), where e_i is
    # the edge opposite corner i, oriented counter-clockwise.
    grad = np.zeros_like(twice_area_normal)
    for i in range(3):
        e = v[f[:, (i + 2) % 3]] - v[f[:, (i + 1) % 3]]
        grad += at_vertex[f[:, i], None] * cross(normal, e)
    grad /= double_area[:, None].clip(1e-300)
    g = face_to_vertex(grad, 0.5 * double_area, topology.incidence)
    n = vertex_normals(twice_area_normal, topology.incidence)
    return g - np.einsum("ij,ij->i", g, n)[:, None] * n


def move(tissue: Tissue, topology: Topology, genes: Movement) -> Tissue:
    """Slide cells along the surface up the gradient of the movement morphogen."""
    grad = surface_gradient(tissue, topology, tissue.concentration[:, genes.morphogen])
    step = _capped(genes.speed * grad, local_scale(tissue.vertices, topology))
    return tissue.with_(vertices=tissue.vertices + step)


def relax(tissue: Tissue, topology: Topology, genes: Mechanics,
          iterations: int | None = None, dents: np.ndarray | None = None) -> Tissue:
    """Let the tissue settle: even out cell shapes (tangential) and smooth the surface.

    Concave folds are stiffer than convex bulges (``folds`` times the bending): where two
    lobes grow side by side, the fold between them fills in instead of pinching shut, while
    the lobes themselves keep their shape. Vertices marked in ``dents`` (where cells are dying)
    keep plain bending: those indentations are meant.
    """
    v = tissue.vertices
    inv_degree = 1.0 / topology.degree[:, None]
    # Normals change little while the tissue settles; one set serves every step.
    n = vertex_normals(face_cross(v, tissue.faces), topology.incidence)
    for _ in range(genes.iterations if iterations is None else iterations):
        lap = topology.adjacency @ v * inv_degree - v
        depth = np.einsum("ij,ij->i", lap, n)  # > 0 where the neighbours lie outside: a fold
        normal_part = depth[:, None] * n
        fold = depth > 0 if dents is None else (depth > 0) & ~dents
        stiffness = np.where(fold, genes.bending * genes.folds, genes.bending)
        v = v + genes.relaxation * (lap - normal_part) + stiffness[:, None] * normal_part
    return tissue.with_(vertices=v)


def wall_ahead(vertices: np.ndarray, normals: np.ndarray, reach: np.ndarray,
               among: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the wall of the embryo that each vertex faces, if one is within ``reach``.

    For vertex ``i`` the question is: which vertex is nearest the point ``reach[i]`` ahead of
    ``i`` along its outward normal? Stepping that far off the surface puts every vertex of
    ``i``'s own sheet at least ``reach[i]`` away, so a wall nearer than that is found first. It
    counts when it faces back (normals opposed) and lies ahead; its distance along the normal
    is returned. One nearest-neighbour query per vertex, instead of every pair within reach.

    Returns the vertices ``i`` (of ``among``, default all) that face a wall, and its distance.
    """
    idx = np.arange(len(vertices)) if among is None else among
    ahead = vertices[idx] + normals[idx] * reach[idx, None]
    tree = cKDTree(vertices, balanced_tree=False, compact_nodes=False)
    _, j = tree.query(ahead, k=1)
    d = vertices[j] - vertices[idx]
    along = np.einsum("ij,ij->i", d, normals[idx])
    hit = (np.einsum("ij,ij->i", normals[idx], normals[j]) < -0.3) & (along > 0) & (
        along < reach[idx])
    return idx[hit], along[hit]


def keep_apart(tissue: Tissue, topology: Topology, gap: float) -> Tissue:
    """Contact forces: push back walls that face another wall closer than ``gap`` cell sizes.

    Each such vertex is pushed back along its own normal by half the missing gap (the other
    wall gets the other half from its own side).
    """
    v = tissue.vertices
    n = vertex_normals(face_cross(v, tissue.faces), topology.incidence)
    want = gap * local_scale(v, topology)
    i, dist = wall_ahead(v, n, want)
    if len(i) == 0:
        return tissue
    shift = np.zeros(len(v))
    shift[i] = 0.5 * (want[i] - dist)
    return tissue.with_(vertices=v - n * shift[:, None])
