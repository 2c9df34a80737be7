"""Morphogens: secretion by sources, diffusion between neighbouring cells, and decay.

Concentration is an amount per unit area held by each cell. Between two cells that share an
edge of length ``L`` whose centres are ``d`` apart, the flux is ``D * L / d`` times the
difference in concentration (a finite-volume Laplacian on the cell adjacency graph), so the
field does not depend on how finely the tissue is divided. Each cycle is one backward-Euler
step, solved by conjugate gradients from the previous field: stable for any cell size.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from toolkit.morphogenesis.genotype import Genotype
from toolkit.morphogenesis.tissue import Tissue, cell_areas
from toolkit.morphogenesis.topology import Topology


def secretion(tissue: Tissue, genotype: Genotype) -> np.ndarray:
    """(m, s) secretion rate of each species by each cell, per cycle.

    A source secretes from the tissue within about ``width`` radians of its direction on the
    ancestor, strongest at the centre; the rate is scaled by the species' decay so that
    ``strength`` is the steady concentration a lone, non-diffusing cell would reach.
    """
    m = tissue.faces.shape[0]
    rate = np.zeros((m, len(genotype.species)))
    if not genotype.sources:
        return rate
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo

    cell_dirs = kernels.cell_directions(
        np.ascontiguousarray(tissue.material, dtype=np.float64),
        np.ascontiguousarray(tissue.faces, dtype=np.int64))
    directions = np.array([s.direction for s in genotype.sources])
    cosines = cell_dirs @ directions.T
    for k, source in enumerate(genotype.sources):
        decay = genotype.species[source.species].decay
        profile = np.exp((cosines[:, k] - 1.0) / (source.width**2 / 2.0))
        rate[:, source.species] += source.strength * decay * profile
    return rate


def flux_laplacian(tissue: Tissue, topology: Topology) -> tuple[sp.csr_matrix, np.ndarray]:
    """(m, m) symmetric graph Laplacian with weights ``L / d``, and its diagonal.

    ``L`` is a shared edge's length and ``d`` the distance between the centroids of its two
    cells. Each cell of a closed surface has exactly three neighbours, so every row holds
    four entries, the cell itself first, then the cells across its three edges: the matrix is
    written directly in CSR form (:func:`toolkit.morphogenesis.kernels.flux_laplacian`).
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo, not before

    m = len(tissue.faces)
    indices, data, diagonal = kernels.flux_laplacian(
        np.ascontiguousarray(tissue.vertices, dtype=np.float64),
        np.ascontiguousarray(tissue.faces, dtype=np.int64), topology.edges,
        topology.face_edges, topology.edge_faces)
    return sp.csr_matrix((data, indices, np.arange(0, 4 * m + 1, 4, dtype=np.int32)),
                         shape=(m, m)), diagonal


CG_RTOL = 1e-3
"""The diffusion step's conjugate gradients stop when the residual is this share of the
right-hand side."""

CG_MAX_ITER = 500
"""Most conjugate-gradient iterations one species' step may take."""


def step(tissue: Tissue, topology: Topology, genotype: Genotype, dt: float = 1.0) -> Tissue:
    """One cycle of secretion, diffusion and decay for every species.

    Species ``s`` solves ``(A (1 + dt k_s) + dt D_s K) c' = A (c + dt q_s)``, with ``A`` the
    cell areas, ``K`` the flux Laplacian and ``q`` the secretion: symmetric positive definite.
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo, not before

    areas = cell_areas(tissue.vertices, tissue.faces)
    laplacian, laplacian_diagonal = flux_laplacian(tissue, topology)
    out = kernels.diffuse(
        laplacian.indices, laplacian.data, laplacian_diagonal, areas,
        np.ascontiguousarray(tissue.concentration, dtype=np.float64),
        secretion(tissue, genotype), np.array([s.diffusion for s in genotype.species]),
        np.array([s.decay for s in genotype.species]), dt, CG_RTOL**2, CG_MAX_ITER)
    return tissue.with_(concentration=out)


def conjugate_gradient(matrix: sp.csr_matrix, rhs: np.ndarray, x0: np.ndarray,
                       diagonal: np.ndarray, rtol: float = CG_RTOL,
                       max_iter: int = CG_MAX_ITER) -> np.ndarray:
    """Jacobi-preconditioned conjugate gradients from ``x0`` (compiled, deterministic; no
    SciPy version quirks).

    Stops when the residual is ``rtol`` times the right-hand side. The previous cycle's field
    is an excellent first guess, so a few iterations usually suffice.
    """
    from toolkit.morphogenesis import kernels  # numba loads with the first embryo, not before

    matrix = sp.csr_matrix(matrix)
    return kernels.conjugate_gradient(
        matrix.indptr.astype(np.int32), matrix.indices.astype(np.int32),
        np.ascontiguousarray(matrix.data, dtype=np.float64),
        np.ascontiguousarray(rhs, dtype=np.float64), np.ascontiguousarray(x0, dtype=np.float64),
        np.ascontiguousarray(diagonal, dtype=np.float64), rtol**2, max_iter)
