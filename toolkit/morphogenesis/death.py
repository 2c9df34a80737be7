"""Programmed cell death: targeted indentations that never open a hole.

Cells whose death-morphogen concentration passes the threshold are doomed. Each cycle the
tissue around them is drawn inward (so a dent forms where they die), and a fraction of them is
removed by collapsing the cell's shortest edge into its midpoint, which takes the cell and its
neighbour across that edge with it (see :mod:`toolkit.morphogenesis.collapse`).
"""

from __future__ import annotations

import numpy as np

from toolkit.morphogenesis.collapse import collapse_cells
from toolkit.morphogenesis.genotype import Death
from toolkit.morphogenesis.mechanics import capped, local_scale
from toolkit.morphogenesis.tissue import (
    Tissue,
    cell_areas,
    face_cross,
    face_to_vertex,
    vertex_normals,
)
from toolkit.morphogenesis.topology import Topology

FEWEST_CELLS = 20
"""Death never takes an embryo below the twenty cells of the icosahedron it grew from."""


def doom(concentration: np.ndarray, genes: Death) -> np.ndarray:
    """(m,) how far past the threshold each cell is, in [0, 1] (0: not doomed)."""
    c = concentration[:, genes.morphogen]
    return np.clip(c / max(genes.threshold, 1e-12) - 1.0, 0.0, 1.0) * (c > genes.threshold)


def dying_vertices(tissue: Tissue, topology: Topology, genes: Death) -> np.ndarray:
    """(n,) bool: vertices of doomed cells, whose indentation relaxation should not undo."""
    doomed = doom(tissue.concentration, genes) > 0
    return np.asarray(topology.incidence @ doomed.astype(np.float64) > 0)


def pull(tissue: Tissue, topology: Topology, genes: Death) -> np.ndarray:
    """(n, 3) the inward pull on the doomed region this cycle (a move of the growth cycle,
    kept clear of other walls with the others)."""
    fate = doom(tissue.concentration, genes)
    twice_area_normal = face_cross(tissue.vertices, tissue.faces)
    areas = cell_areas(tissue.vertices, tissue.faces)
    depth = face_to_vertex(genes.depth * fate, areas, topology.incidence)
    step = -vertex_normals(twice_area_normal, topology.incidence) * depth[:, None]
    return capped(step, local_scale(tissue.vertices, topology))


def die(tissue: Tissue, topology: Topology, genes: Death) -> tuple[Tissue, Topology]:
    """Remove some doomed cells; returns tissue and topology."""
    fate = doom(tissue.concentration, genes)
    if not fate.any():
        return tissue, topology
    doomed = np.flatnonzero(fate > 0)
    n_remove = int(np.ceil(genes.rate * len(doomed))) if genes.rate > 0 else 0
    n_remove = min(n_remove, max(len(tissue.faces) - FEWEST_CELLS, 0) // 2)  # two per collapse
    if n_remove == 0:
        return tissue, topology
    order = doomed[np.lexsort((doomed, -fate[doomed]))][:n_remove]
    tissue = collapse_cells(tissue, order)
    return tissue, Topology.of(tissue.faces, len(tissue.vertices))


