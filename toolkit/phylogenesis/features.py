"""Shape features of closed meshes: the quantities a category's distribution is selected on.

Protocol 2.2 of Hauffen et al. (2012) selects the objects of a category "so as to achieve a
given distribution of features" (for instance a bimodal distribution of size). This module
measures those features; :mod:`toolkit.phylogenesis.selection` does the selecting.

Every feature is defined for a closed, outward-wound triangle mesh and is invariant under
rotation and translation. Three carry units (``volume``: length³, ``size`` and ``extent``:
length, ``area``: length²); the others are dimensionless and so also invariant under scaling:

``volume``
    Enclosed volume.
``size``
    Diameter of the sphere of equal volume, ``(6 V / pi)^(1/3)``.
``extent``
    Largest extent of the mesh along its principal axes.
``elongation``
    Ratio of the largest to the middle principal standard deviation (>= 1).
``flatness``
    Ratio of the middle to the smallest principal standard deviation (>= 1).
``area``
    Surface area.
``compactness``
    Sphericity ``pi^(1/3) (6 V)^(2/3) / A``: 1 for a sphere, less for any other shape.
``curvature_mean``, ``curvature_std``, ``curvature_abs``
    Area-weighted mean, standard deviation and mean absolute value of the discrete mean
    curvature at the vertices, times ``size / 2`` (so a sphere gives 1 everywhere). The mean
    curvature is positive where the surface is convex and negative where it is concave.

The principal axes are those of the *solid* (the second moments of the enclosed volume, exact
for a closed mesh by the divergence theorem) rather than of the surface: they do not depend
on how finely the surface is wrinkled, and they give an ellipsoid with semi-axes 3, 1, 1 an
elongation of exactly 3 (the surface's moments would give about 2.57).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh

if TYPE_CHECKING:
    import pandas as pd

FEATURES: tuple[str, ...] = (
    "volume", "size", "extent", "elongation", "flatness", "area", "compactness",
    "curvature_mean", "curvature_std", "curvature_abs",
)
"""Names of the features :func:`measure` returns, in the order of :func:`table`'s columns."""


def measure(mesh: Mesh) -> dict[str, float]:
    """All features of a closed, outward-wound mesh (see the module docstring).

    Parameters
    ----------
    mesh : Mesh
        A closed triangle mesh, counter-clockwise seen from outside.

    Returns
    -------
    dict of str to float
        One value per name in :data:`FEATURES`, in that order.

    Raises
    ------
    InputError
        The mesh has no faces or does not enclose a positive volume (open, or inward-wound).
    """
    if len(mesh.faces) == 0:
        raise InputError("mesh has no faces; cannot measure its features")
    # Mesh.volume's triple products of raw positions cancel badly far from the origin.
    volume = float(_tetrahedra(mesh)[1].sum() / 6.0)
    if not volume > 0:
        raise InputError(f"mesh encloses volume {volume:.6g}; expected a closed, "
                         "outward-wound mesh with positive volume")
    area = mesh.area
    size = equivalent_diameter(volume)
    sds, axes = principal_axes(mesh)
    extent = float(np.ptp(mesh.vertices[np.unique(mesh.faces)] @ axes, axis=0).max())
    curvature, weights = mean_curvature(mesh)
    stats = weighted_stats(curvature * (size / 2.0), weights)
    values = {
        "volume": volume,
        "size": size,
        "extent": extent,
        "elongation": float(sds[0] / sds[1]),
        "flatness": float(sds[1] / sds[2]),
        "area": area,
        "compactness": float(np.pi ** (1 / 3) * (6.0 * volume) ** (2 / 3) / area),
        "curvature_mean": stats[0],
        "curvature_std": stats[1],
        "curvature_abs": stats[2],
    }
    return {name: float(values[name]) for name in FEATURES}


def table(meshes: Sequence[Mesh], ids: Sequence[str]) -> pd.DataFrame:
    """Features of several meshes, one row each.

    Parameters
    ----------
    meshes : sequence of Mesh, length k
        Closed, outward-wound meshes.
    ids : sequence of str, length k
        A distinct identifier for each mesh.

    Returns
    -------
    pandas.DataFrame, shape (k, len(FEATURES))
        Index ``ids`` (named ``"id"``), one float64 column per feature in :data:`FEATURES`
        order.

    Raises
    ------
    InputError
        ``meshes`` and ``ids`` differ in length, an id repeats, or a mesh cannot be measured
        (the message names its id).
    """
    import pandas as pd

    ids = [str(i) for i in ids]
    if len(ids) != len(meshes):
        raise InputError(f"{len(meshes)} meshes but {len(ids)} ids; expected one id per mesh")
    seen: set[str] = set()
    for i in ids:
        if i in seen:
            raise InputError(f"mesh id {i!r} occurs twice; expected distinct ids")
        seen.add(i)
    rows = []
    for mesh_id, mesh in zip(ids, meshes, strict=True):
        try:
            rows.append([measure(mesh)[name] for name in FEATURES])
        except InputError as exc:
            raise InputError(f"mesh {mesh_id!r}: {exc}") from None
    data = np.array(rows, dtype=np.float64).reshape(len(ids), len(FEATURES))
    return pd.DataFrame(data, index=pd.Index(ids, name="id", dtype=object),
                        columns=list(FEATURES))


def equivalent_diameter(volume: float) -> float:
    """Diameter of the sphere whose volume is ``volume``."""
    return float((6.0 * volume / np.pi) ** (1 / 3))


def principal_axes(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Principal standard deviations and axes of the solid a closed mesh encloses.

    The second moments are summed exactly over the signed tetrahedra joining the origin to
    each face (divergence theorem), so the result is that of a uniform solid, whatever the
    triangulation.

    Parameters
    ----------
    mesh : Mesh
        A closed, outward-wound mesh with positive volume.

    Returns
    -------
    sds : (3,) float64 array
        Standard deviations along the principal axes, largest first.
    axes : (3, 3) float64 array
        Unit principal axes as columns, in the order of ``sds``.
    """
    tri, det = _tetrahedra(mesh)
    corner_sum = tri.sum(axis=1)                                      # (m, 3)
    volume = det.sum() / 6.0
    centroid = (det[:, None] * corner_sum).sum(axis=0) / (24.0 * volume)
    # For a tetrahedron (0, a, b, c): integral of x x^T = det/120 (sum p p^T + s s^T).
    second = (np.einsum("m,mki,mkj->ij", det, tri, tri)
              + np.einsum("m,mi,mj->ij", det, corner_sum, corner_sum)) / (120.0 * volume)
    covariance = second - np.outer(centroid, centroid)
    eigenvalues, eigenvectors = np.linalg.eigh(covariance)
    order = np.argsort(eigenvalues)[::-1]
    sds = np.sqrt(np.clip(eigenvalues[order], 0.0, None))
    return sds, eigenvectors[:, order]


def mean_curvature(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Discrete mean curvature at each vertex, with the vertex areas to weight it by.

    The cotangent Laplacian of the positions gives the mean-curvature normal (Meyer, Desbrun,
    Schröder & Barr 2003); its length over the mixed (Voronoi, or barycentric at obtuse
    triangles) vertex area is ``2 |H|``, and its sign against the vertex normal is the sign
    of ``H``: positive where the surface is convex.

    Parameters
    ----------
    mesh : Mesh
        A closed, outward-wound mesh.

    Returns
    -------
    curvature : (n,) float64 array
        Mean curvature ``H`` at each vertex, in inverse length units (``1/r`` on a sphere of
        radius ``r``); 0 at vertices no face uses.
    areas : (n,) float64 array
        Mixed vertex areas; they sum to the surface area.
    """
    tri = mesh.vertices[mesh.faces]                                   # (m, 3, 3)
    # Edge k is the one opposite corner k, from corner k+1 to corner k+2.
    edge = np.roll(tri, -2, axis=1) - np.roll(tri, -1, axis=1)        # (m, 3, 3)
    cot = _corner_cotangents(tri)                                     # (m, 3)
    n = len(mesh.vertices)
    laplacian = np.zeros((n, 3))
    nxt = np.roll(mesh.faces, -1, axis=1)
    far = np.roll(mesh.faces, -2, axis=1)
    # The edge opposite corner k adds cot_k (x_i - x_j) to each of its two ends.
    weighted = cot[..., None] * edge                                  # cot_k (x_far - x_next)
    for axis in range(3):
        laplacian[:, axis] += np.bincount(far.ravel(), weighted[..., axis].ravel(), n)
        laplacian[:, axis] -= np.bincount(nxt.ravel(), weighted[..., axis].ravel(), n)
    areas = _mixed_areas(mesh, tri, cot, edge)
    magnitude = np.linalg.norm(laplacian, axis=1)
    sign = np.sign(np.einsum("ij,ij->i", laplacian, mesh.vertex_normals))
    curvature = np.divide(sign * magnitude, 4.0 * areas, out=np.zeros(n), where=areas > 0)
    return curvature, areas


def weighted_stats(values: np.ndarray, weights: np.ndarray) -> tuple[float, float, float]:
    """Weighted mean, standard deviation and mean absolute value.

    Parameters
    ----------
    values, weights : (n,) float64 arrays
        Values and non-negative weights (not all zero).

    Returns
    -------
    tuple of float
        ``(mean, std, mean of |values|)``.
    """
    total = weights.sum()
    mean = float((weights * values).sum() / total)
    std = float(np.sqrt((weights * (values - mean) ** 2).sum() / total))
    return mean, std, float((weights * np.abs(values)).sum() / total)


def _tetrahedra(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Corners of each face about the vertex mean, (m, 3, 3), and six times the signed volume
    of the tetrahedron each face makes with that point, (m,)."""
    # About a central point, not the origin: moments about a far-away point lose precision to
    # cancellation.
    tri = mesh.vertices[mesh.faces] - mesh.vertices.mean(axis=0)
    det = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    return tri, det


def _corner_cotangents(tri: np.ndarray) -> np.ndarray:
    """(m, 3) cotangent of the angle at each corner of each triangle (0 if degenerate)."""
    to_next = np.roll(tri, -1, axis=1) - tri
    to_far = np.roll(tri, -2, axis=1) - tri
    dot = np.einsum("mki,mki->mk", to_next, to_far)
    cross = np.linalg.norm(np.cross(to_next, to_far), axis=2)
    return np.divide(dot, cross, out=np.zeros_like(dot), where=cross > 0)


def _mixed_areas(mesh: Mesh, tri: np.ndarray, cot: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """(n,) mixed vertex areas of Meyer et al.: Voronoi in non-obtuse triangles, else halves
    and quarters of the triangle, so the areas tile the surface."""
    face_area = mesh.face_areas[:, None]                              # (m, 1)
    length2 = np.einsum("mki,mki->mk", edge, edge)                    # opposite corner k
    # Voronoi share of corner k: the two edges at k, each times the cotangent across from it.
    voronoi = (np.roll(length2, -1, axis=1) * np.roll(cot, -1, axis=1)
               + np.roll(length2, -2, axis=1) * np.roll(cot, -2, axis=1)) / 8.0
    obtuse_corner = cot < 0                                           # (m, 3)
    obtuse_face = obtuse_corner.any(axis=1, keepdims=True)
    share = np.where(obtuse_face, np.where(obtuse_corner, face_area / 2, face_area / 4), voronoi)
    return np.bincount(mesh.faces.ravel(), share.ravel(), len(mesh.vertices))
