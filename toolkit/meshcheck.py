"""Is this mesh a sound solid? Topology, winding, triangle quality and self-intersection.

:func:`check` answers the questions that decide whether a mesh can be grown further, rendered
without artefacts and 3-D printed: closed, 2-manifold (at edges and at vertices), consistently
and outwardly wound, genus, degenerate or sliver triangles, and self-intersections.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from toolkit.mesh import Mesh

SLIVER_ANGLE = 10.0
"""Triangles with a smaller angle than this (degrees) count as slivers."""


@dataclass(frozen=True)
class MeshReport:
    """Result of :func:`check`; ``ok`` when the mesh is a sound closed genus-0 solid."""

    faces: int
    vertices: int
    closed: bool
    manifold: bool
    consistently_wound: bool
    outward: bool
    components: int
    euler_characteristic: int
    genus: int | None
    degenerate_faces: int
    sliver_faces: int
    min_angle: float
    self_intersections: int | None

    @property
    def ok(self) -> bool:
        """Closed, manifold, outward-wound, one genus-0 piece, no bad triangles, no crossings."""
        return (self.closed and self.manifold and self.consistently_wound and self.outward
                and self.components == 1 and self.euler_characteristic == 2
                and self.degenerate_faces == 0 and self.sliver_faces == 0
                and self.self_intersections in (0, None))

    @property
    def sound(self) -> bool:
        """A solid that can be written: closed, manifold, outward-wound, no flat or crossing faces.

        Weaker than :attr:`ok`: any genus, any number of pieces and thin triangles are allowed
        (a user's torus or a slender morph is still a solid); what is never allowed is a
        surface with holes, sheets, inverted or crossing faces (DESIGN.md §5). Unknown
        self-intersections (``None``: not searched) do not count as sound.
        """
        return (self.closed and self.manifold and self.consistently_wound and self.outward
                and self.degenerate_faces == 0 and self.self_intersections == 0)

    def unsound(self) -> list[str]:
        """The :meth:`problems` that make the mesh not :attr:`sound` (empty when sound)."""
        if self.self_intersections is None:
            return ["self-intersections not checked"]
        allowed = ("separate pieces", "Euler characteristic", "sliver faces")
        return [p for p in self.problems() if not any(a in p for a in allowed)]

    def problems(self) -> list[str]:
        """Plain-language list of what is wrong (empty when ``ok``)."""
        out = []
        if not self.closed:
            out.append("not closed (some edge is not shared by exactly two faces)")
        if not self.manifold:
            out.append("not a 2-manifold (an edge or vertex is shared by separate sheets)")
        if not self.consistently_wound:
            out.append("inconsistently wound faces")
        elif self.closed and not self.outward:
            out.append("faces wound inward (negative volume)")
        if self.components != 1:
            out.append(f"{self.components} separate pieces")
        if self.euler_characteristic != 2:
            out.append(f"Euler characteristic {self.euler_characteristic}, expected 2")
        if self.degenerate_faces:
            out.append(f"{self.degenerate_faces} degenerate faces")
        if self.sliver_faces:
            out.append(f"{self.sliver_faces} sliver faces (angle < {SLIVER_ANGLE} deg)")
        if self.self_intersections:
            out.append(f"{self.self_intersections} self-intersecting face pairs")
        return out

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "ok": self.ok}


def require_sound(mesh: Mesh, name: str) -> None:
    """Raise :class:`~toolkit.errors.UnsoundOutputError` unless ``mesh`` is sound.

    See :attr:`MeshReport.sound`. The message is one line naming ``name`` and the first
    problem.
    """
    from toolkit.errors import UnsoundOutputError

    problems = check(mesh).unsound()
    if problems:
        raise UnsoundOutputError(f"{name}: {problems[0]}; not written (expected a closed, "
                                 "outward-wound surface that does not cross itself)")


def face_angles(mesh: Mesh) -> np.ndarray:
    """(m, 3) interior angles of each triangle, degrees."""
    v = mesh.vertices[mesh.faces]
    out = np.empty((len(v), 3))
    for i in range(3):
        a = v[:, (i + 1) % 3] - v[:, i]
        b = v[:, (i + 2) % 3] - v[:, i]
        cos = np.einsum("ij,ij->i", a, b) / (
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)).clip(1e-300)
        out[:, i] = np.degrees(np.arccos(cos.clip(-1.0, 1.0)))
    return out


def check(mesh: Mesh, self_intersection: bool = True) -> MeshReport:
    """Check ``mesh``; see :class:`MeshReport`.

    The full check is done once per mesh and kept with it (:attr:`toolkit.mesh.Mesh.report`).

    Parameters
    ----------
    mesh : Mesh
    self_intersection : bool
        Also search for intersecting triangle pairs (the expensive part).
    """
    return mesh.report if self_intersection else examine(mesh, self_intersection=False)


def examine(mesh: Mesh, self_intersection: bool = True) -> MeshReport:
    """:func:`check` computed afresh (not kept); the same parameters."""
    f = mesh.faces
    n, m = len(mesh.vertices), len(f)
    half = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    directed = half[:, 0] * n + half[:, 1]
    undirected = np.minimum(half[:, 0], half[:, 1]) * n + np.maximum(half[:, 0], half[:, 1])
    _, edge_of, edge_count = np.unique(undirected, return_inverse=True, return_counts=True)
    closed = bool(m > 0 and np.all(edge_count == 2))
    _, directed_count = np.unique(directed, return_counts=True)
    reverse = half[:, 1] * n + half[:, 0]
    # Consistent: no half-edge twice, and the two faces of every shared edge traverse it in
    # opposite directions (an open mesh's boundary edges have one face, so no partner).
    shared = edge_count[edge_of] == 2
    wound = bool(m > 0 and np.all(directed_count == 1)
                 and np.all(np.isin(reverse[shared], directed)))
    used = np.unique(f)
    components = int(connected_components(_face_graph(f, undirected), directed=False)[0]) if m \
        else 0
    manifold = closed and _vertex_fans(f, n, undirected) == len(used)
    euler = int(len(used) - len(edge_count) + m)
    genus = (2 * components - euler) // 2 if closed and manifold else None
    angles = face_angles(mesh) if m else np.zeros((0, 3))
    areas = mesh.face_areas
    scale = float(np.median(np.sqrt(areas))) if m else 0.0
    degenerate = int(np.sum(areas <= 1e-12 * max(scale, 1e-300) ** 2)) if m else 0
    min_angle = float(angles.min()) if m else 0.0
    slivers = int(np.sum(angles.min(axis=1) < SLIVER_ANGLE)) if m else 0
    crossings = len(self_intersections(mesh)) if self_intersection and m else None
    return MeshReport(
        faces=m, vertices=n, closed=closed, manifold=bool(manifold),
        consistently_wound=wound, outward=bool(closed and wound and mesh.volume > 0),
        components=components, euler_characteristic=euler, genus=genus,
        degenerate_faces=degenerate, sliver_faces=slivers, min_angle=round(min_angle, 4),
        self_intersections=crossings,
    )


def _face_graph(faces: np.ndarray, undirected: np.ndarray) -> sp.csr_matrix:
    order = np.argsort(undirected, kind="stable")
    keys = undirected[order]
    same = np.flatnonzero(keys[1:] == keys[:-1])
    a, b = order[same] // 3, order[same + 1] // 3
    m = len(faces)
    return sp.csr_matrix((np.ones(len(a)), (a, b)), shape=(m, m))


def _vertex_fans(faces: np.ndarray, n: int, undirected: np.ndarray) -> int:
    """Number of face fans around all vertices: equals the vertex count iff vertex-manifold."""
    m = len(faces)
    corner = np.arange(3 * m).reshape(m, 3)  # corner (f, j) is vertex faces[f, j] in face f
    order = np.argsort(undirected, kind="stable")
    keys = undirected[order]
    same = np.flatnonzero(keys[1:] == keys[:-1])
    h1, h2 = order[same], order[same + 1]  # the two half-edges of one edge
    f1, j1 = np.divmod(h1, 3)
    f2, j2 = np.divmod(h2, 3)
    rows, cols = [], []
    # Half-edge j of face f runs from corner j to corner j+1; the edge's two endpoints are
    # the same vertices in both faces, so join the corners that hold the same vertex.
    for a1 in (0, 1):
        c1 = corner[f1, (j1 + a1) % 3]
        v1 = faces[f1, (j1 + a1) % 3]
        for a2 in (0, 1):
            c2 = corner[f2, (j2 + a2) % 3]
            match = faces[f2, (j2 + a2) % 3] == v1
            rows.append(c1[match])
            cols.append(c2[match])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(3 * m, 3 * m))
    return int(connected_components(graph, directed=False)[0])


def self_intersections(mesh: Mesh, tolerance: float = 1e-9) -> np.ndarray:
    """(k, 2) pairs of faces that cross each other.

    Two triangles that share no vertex intersect when an edge of one passes through the other.
    Triangles that share one vertex intersect when an edge of either, opposite the shared
    vertex, passes through the other. Triangles that share an edge intersect when folded flat
    onto each other (dihedral angle near zero). Contacts of measure zero are not reported:
    exactly coplanar overlaps, and an edge that meets the other triangle exactly on its
    boundary (MeshLab counts both; they do not arise from generic deformation).

    Parameters
    ----------
    mesh : Mesh
    tolerance : float
        Relative slack that keeps touching-but-not-crossing configurations from counting.
    """
    v, f = mesh.vertices, mesh.faces
    if len(f) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tri = v[f]
    centroid = tri.mean(axis=1)
    reach = np.linalg.norm(tri - centroid[:, None], axis=2).max(axis=1)
    pairs = cKDTree(centroid).query_pairs(2.0 * float(reach.max()), output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    overlap = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    i, j = i[overlap], j[overlap]
    shared = (f[i][:, :, None] == f[j][:, None, :])
    n_shared = shared.sum(axis=(1, 2))
    hits = np.zeros(len(i), dtype=bool)

    free = n_shared == 0
    if free.any():
        a, b = i[free], j[free]
        hit = np.zeros(len(a), dtype=bool)
        for k in range(3):
            hit |= _segment_hits(tri[a, k], tri[a, (k + 1) % 3], tri[b], tolerance)
            hit |= _segment_hits(tri[b, k], tri[b, (k + 1) % 3], tri[a], tolerance)
        hits[free] = hit

    one = np.flatnonzero(n_shared == 1)
    if len(one):
        a, b = i[one], j[one]
        sa = np.argmax(shared[one].any(axis=2), axis=1)  # slot of the shared vertex in a
        sb = np.argmax(shared[one].any(axis=1), axis=1)
        r = np.arange(len(one))
        hit = _segment_hits(tri[a, (sa + 1) % 3][r], tri[a, (sa + 2) % 3][r], tri[b], tolerance)
        hit |= _segment_hits(tri[b, (sb + 1) % 3][r], tri[b, (sb + 2) % 3][r], tri[a],
                             tolerance)
        hits[one] = hit

    two = np.flatnonzero(n_shared == 2)
    if len(two):
        na, nb = mesh.face_normals[i[two]], mesh.face_normals[j[two]]
        hits[two] = np.einsum("ij,ij->i", na, nb) < -0.999  # folded onto each other
    return np.stack([i[hits], j[hits]], axis=1)


def _segment_hits(p: np.ndarray, q: np.ndarray, tri: np.ndarray, tol: float) -> np.ndarray:
    """Whether each segment p->q passes through the interior of the matching triangle."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    d = q - p
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > 1e-12 * scale.clip(1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p - a
    u = np.einsum("ij,ij->i", s, h) * inv
    qv = np.cross(s, e1)
    w = np.einsum("ij,ij->i", d, qv) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    return ok & (u > tol) & (w > tol) & (u + w < 1 - tol) & (t > tol) & (t < 1 - tol)
