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
``convexity``
    Volume over the volume of the convex hull: 1 for a convex solid, less the more of the
    hull is empty (an L of three unit cubes gives 6/7, a dumbbell much less).
``obb_elongation``
    Longest over shortest side of the minimum-volume oriented bounding box (>= 1): 1 for a
    cube, 3 for an ellipsoid with semi-axes 3, 1, 1. Unlike ``elongation`` it sees thin
    limbs, which add little to the moments but stretch the box. The box is found as
    :func:`trimesh.bounds.oriented_bounds` finds it, over face normals of the hull grouped
    to 0.1 rad (see :func:`oriented_box`), so it is minimal to within about a percent, and
    rotating the mesh can change the value by as much.
``lobes``
    The number of prominent lobes: local maxima of the distance from the solid's centroid
    over the mesh's edge graph whose topographic prominence is at least
    :data:`LOBE_PROMINENCE` times the radius of the sphere of equal volume (``size / 2``).
    A maximum's prominence is how far the radius must drop, along the surface, before a
    higher maximum can be reached; the highest maximum's is its drop to the lowest vertex.
    A sphere has 0 lobes, a 3:1:1 ellipsoid 2 (its tips), a five-armed star 5; a finely
    meshed cube has 8 (its corners stand 0.26 equivalent radii above its edges). The edges
    must be short next to the lobes: on a coarse mesh an edge can jump across a valley.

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
    import trimesh

FEATURES: tuple[str, ...] = (
    "volume", "size", "extent", "elongation", "flatness", "area", "compactness",
    "curvature_mean", "curvature_std", "curvature_abs", "convexity", "obb_elongation", "lobes",
)
"""Names of the features :func:`measure` returns, in the order of :func:`table`'s columns."""

LOBE_PROMINENCE = 0.1
"""Least prominence of a lobe, as a fraction of the equivalent-sphere radius (``size / 2``):
bumps lower than this are surface texture, not lobes."""

OBB_FINE_POINTS = 1000
"""Hull vertices above which :func:`oriented_box` searches directions on a subsample first."""


def measure(mesh: Mesh) -> dict[str, float]:
    """All features of a closed, outward-wound mesh (see the module docstring).

    Parameters
    ----------
    mesh : Mesh
        A closed triangle mesh, counter-clockwise seen from outside.

    Returns
    -------
    dict of str to float
        One value per name in :data:`FEATURES`, in that order (``lobes`` is a whole number).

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
    used = np.unique(mesh.faces)
    extent = _extent(mesh, axes)
    curvature, weights = mean_curvature(mesh)
    stats = weighted_stats(curvature * (size / 2.0), weights)
    centred = mesh.vertices[used] - mesh.vertices[used].mean(axis=0)
    hull_volume, hull = _hull(centred)
    box = _box(hull)
    radius = np.linalg.norm(mesh.vertices - solid_centroid(mesh), axis=1)
    prominence = peak_prominences(radius, mesh.faces)[1]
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
        "convexity": volume / hull_volume,
        "obb_elongation": float(box[0] / box[2]),
        "lobes": float(np.count_nonzero(prominence >= LOBE_PROMINENCE * size / 2.0)),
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


def extent(mesh: Mesh) -> float:
    """The longest span of a closed mesh along its principal axes (:func:`principal_axes`),
    as :func:`measure` reports it."""
    return _extent(mesh, principal_axes(mesh)[1])


def _extent(mesh: Mesh, axes: np.ndarray) -> float:
    used = np.unique(mesh.faces)
    return float(np.ptp(mesh.vertices[used] @ axes, axis=0).max())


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


def solid_centroid(mesh: Mesh) -> np.ndarray:
    """(3,) centroid of the solid a closed, outward-wound mesh encloses."""
    tri, det = _tetrahedra(mesh)
    relative = (det[:, None] * tri.sum(axis=1)).sum(axis=0) / (4.0 * det.sum())
    return np.asarray(mesh.vertices.mean(axis=0) + relative)


def oriented_box(points: np.ndarray) -> np.ndarray:
    """Sides of the minimum-volume oriented bounding box of ``points``, longest first.

    The search is :func:`trimesh.bounds.oriented_bounds`: one box per direction among the
    normals of the convex hull's faces (grouped to 0.1 rad), each the minimum-area rectangle
    around the hull projected along that direction. Its cost grows with the hull: above
    :data:`OBB_FINE_POINTS` hull vertices the directions are searched on the hull of an
    evenly strided subsample, and the box is then fitted to the whole hull along each axis
    of the best subsample box (the least volume wins).

    Parameters
    ----------
    points : (k, 3) float64 array
        Points spanning three dimensions, best centred near the origin.

    Returns
    -------
    (3,) float64 array
        Side lengths, in decreasing order.

    Raises
    ------
    InputError
        The points do not span three dimensions.
    """
    return _box(_hull(np.asarray(points, dtype=np.float64))[1])


class _Hulled:
    """What :func:`trimesh.bounds.oriented_bounds` asks of a mesh: its convex hull (so it
    does not take the hull again, with repairs, on every call)."""

    def __init__(self, hull: trimesh.Trimesh) -> None:
        self.convex_hull = hull


def _box(hull: trimesh.Trimesh) -> np.ndarray:
    """Sides, longest first, of the oriented box of a hull from :func:`_hull`."""
    import trimesh

    vertices = hull.vertices
    if len(vertices) <= OBB_FINE_POINTS:
        return np.sort(trimesh.bounds.oriented_bounds(_Hulled(hull))[1])[::-1]
    stride = int(np.ceil(len(vertices) / OBB_FINE_POINTS))
    coarse = _hull(np.asarray(vertices)[::stride])[1]
    to_origin, _ = trimesh.bounds.oriented_bounds(_Hulled(coarse))
    best = None
    for axis in to_origin[:3, :3]:  # rows: the coarse box's axes in the points' frame
        extents = trimesh.bounds.oriented_bounds(_Hulled(hull), normal=axis)[1]
        if best is None or np.prod(extents) < np.prod(best):
            best = extents
    return np.sort(np.asarray(best))[::-1]


def peak_prominences(values: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local maxima of a vertex function over a mesh's edge graph, and their prominences.

    A sweep from the highest value to the lowest joins each vertex to the regions of its
    higher neighbours (union-find on the graph's maximum spanning tree, whose edges weigh
    the lower of their ends). When two regions meet, the one with the lower peak ends there:
    that peak's prominence is its height above the meeting value. A region that never meets
    a higher one (the global maximum, one per connected piece) has as prominence its peak's
    height above the lowest value. Vertices no face uses are ignored.

    Parameters
    ----------
    values : (n,) float64 array
        A value per vertex (e.g. the distance from the centroid).
    faces : (m, 3) int array
        Triangles over the ``n`` vertices.

    Returns
    -------
    peaks : (p,) int64 array
        Vertex indices of the local maxima (ties broken by index), highest first.
    prominence : (p,) float64 array
        The prominence of each peak, >= 0.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import minimum_spanning_tree

    values = np.asarray(values, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    used = np.flatnonzero(np.bincount(faces.ravel(), minlength=len(values)))
    if len(used) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    order = used[np.argsort(-values[used], kind="stable")]       # high to low
    rank = np.full(len(values), -1, dtype=np.int64)
    rank[order] = np.arange(len(order))
    k = len(order)
    pairs = rank[faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)]
    keys = np.sort(pairs.min(axis=1) * k + pairs.max(axis=1))
    keys = keys[np.append(True, keys[1:] != keys[:-1])]    # each edge once
    edges = np.column_stack(np.divmod(keys, k))            # (higher end, lower end), in ranks
    edges = edges[edges[:, 0] != edges[:, 1]]
    # An edge joins the sweep when its lower end does; weights must be positive.
    graph = coo_matrix((edges[:, 1] + 1.0, (edges[:, 0], edges[:, 1])), shape=(k, k))
    tree = minimum_spanning_tree(graph).tocoo()
    sweep = np.argsort(tree.data, kind="stable")
    levels = (tree.data[sweep] - 1.0).astype(np.int64).tolist()   # rank of the lower end
    ranked = values[order]
    parent = list(range(k))   # in ranks; a region's root is its peak, its smallest rank
    death = np.full(k, np.nan)
    for a, b, level in zip(tree.row[sweep].tolist(), tree.col[sweep].tolist(), levels,
                           strict=True):
        ra = a
        while parent[ra] != ra:
            parent[ra] = parent[parent[ra]]
            ra = parent[ra]
        rb = b
        while parent[rb] != rb:
            parent[rb] = parent[parent[rb]]
            rb = parent[rb]
        elder, younger = (ra, rb) if ra < rb else (rb, ra)
        death[younger] = ranked[level]
        parent[younger] = elder
    alive = np.isnan(death)
    death[alive] = ranked[-1]
    prominence = ranked - death
    # Local maxima: vertices with no higher neighbour. Others die on arrival, at 0.
    has_higher = np.zeros(k, dtype=bool)
    has_higher[edges[:, 1]] = True
    peaks = np.flatnonzero(~has_higher)
    return order[peaks], prominence[peaks]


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


def _hull(points: np.ndarray) -> tuple[float, trimesh.Trimesh]:
    """Volume of the convex hull of (k, 3) points, and the hull as a trimesh.Trimesh."""
    import trimesh
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except QhullError as exc:
        first = (str(exc).strip().splitlines() or ["QhullError"])[0]
        raise InputError(f"cannot take the convex hull of the mesh ({first}); expected a "
                         "solid spanning three dimensions") from None
    remap = np.zeros(len(points), dtype=np.int64)
    remap[hull.vertices] = np.arange(len(hull.vertices))
    faces = remap[hull.simplices]
    corners = points[hull.simplices]
    # Qhull's triangles face either way; oriented_bounds needs them outward.
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inward = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    faces[inward] = faces[inward][:, ::-1]
    mesh = trimesh.Trimesh(points[hull.vertices], faces, process=False)
    return float(hull.volume), mesh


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
