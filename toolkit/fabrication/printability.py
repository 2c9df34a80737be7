"""Can this mesh be 3-D printed as it is? :func:`report` gives a :class:`PrintReport`.

Everything is judged on the mesh as binary STL will store it: vertices rounded to float32 and
identical ones merged (what :func:`toolkit.io.stl.read_stl` reads back), so that a
crack or crossing created by rounding is found before the file goes to the printer. Topology
and self-intersections come from :mod:`toolkit.meshcheck`; coordinates are taken as mm.

Thinnest wall
-------------
From the centroid of every face a ray is cast inward, along the negative face normal, and the
distance to the nearest other face it hits is that face's local wall thickness (the shape
diameter). Candidate faces for each ray are those whose bounding sphere the ray's line passes
through, found with two matrix products per block of rays; the exact hit is a vectorized
Möller–Trumbore test. The reported ``thinnest_mm`` is the
thinnest wall that two edge-adjacent faces agree on: the minimum over neighbouring face pairs
of the larger of their two thicknesses. A single stray ray (grazing an edge at a crease) cannot
set it, while a real thin wall or neck, which always spans neighbouring faces, does. (A low
percentile of the thicknesses, the other usual choice, misses small necks: the 1st
area-weighted percentile measured 2.7 mm on an hourglass with a 0.8 mm neck.) A thin neck
counts by its diameter through solid material, which is what breaks in
a print. Cost grows as faces squared; a 5,000-face mesh takes well under a second.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.io.stl import float32_round_trip
from toolkit.mesh import Mesh
from toolkit.meshcheck import check

_BLOCK = 128  # rays per block: the (block, faces) candidate matrices stay in cache


@dataclass(frozen=True)
class PrintReport:
    """Whether a mesh is ready for a 3-D printer; lengths in millimetres.

    Attributes
    ----------
    watertight : bool
        Closed (every edge in exactly two faces) and 2-manifold.
    consistently_wound : bool
        Neighbouring faces agree on their orientation.
    positive_volume : bool
        The enclosed volume is positive (faces wound outward).
    self_intersections : int
        Pairs of faces that cross each other.
    volume_mm3, area_mm2 : float
        Enclosed volume and surface area.
    extent_mm : tuple of 3 floats
        Bounding-box size along x, y and z.
    thinnest_mm : float
        Estimated thinnest wall (see the module notes); ``inf`` when no inward ray hit.
    min_wall_mm : float
        The thinnest wall the printer can make (the threshold used).
    printable : bool
        All of the above are fine and ``thinnest_mm >= min_wall_mm``.
    """

    watertight: bool
    consistently_wound: bool
    positive_volume: bool
    self_intersections: int
    volume_mm3: float
    area_mm2: float
    extent_mm: tuple[float, float, float]
    thinnest_mm: float
    min_wall_mm: float
    printable: bool

    def problems(self) -> list[str]:
        """Plain-language list of what stops printing (empty when ``printable``)."""
        out = []
        if not self.watertight:
            out.append("not watertight (open, or edges/vertices shared by separate sheets)")
        if not self.consistently_wound:
            out.append("inconsistently wound faces")
        if not self.positive_volume:
            out.append(f"enclosed volume {self.volume_mm3:.6g} mm3 is not positive "
                       "(faces wound inward, or the mesh is open)")
        if self.self_intersections:
            out.append(f"{self.self_intersections} self-intersecting face pairs")
        if not self.thinnest_mm >= self.min_wall_mm:
            out.append(f"thinnest wall {self.thinnest_mm:.3g} mm is below the minimum "
                       f"{self.min_wall_mm:g} mm")
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (a non-finite thickness becomes None) and the problems."""
        out = asdict(self)
        out["extent_mm"] = list(self.extent_mm)
        out["thinnest_mm"] = self.thinnest_mm if math.isfinite(self.thinnest_mm) else None
        out["problems"] = self.problems()
        return out


def report(mesh: Mesh, min_wall_mm: float = 1.0) -> PrintReport:
    """Judge whether ``mesh`` (in mm) can be printed; see :class:`PrintReport`.

    Parameters
    ----------
    mesh : Mesh
        Coordinates in millimetres (see :func:`toolkit.fabrication.size.scale_to`).
    min_wall_mm : float
        Thinnest wall the printer makes reliably (>= 0).
    """
    min_wall_mm = float(min_wall_mm)
    if not math.isfinite(min_wall_mm) or min_wall_mm < 0:
        raise InputError(f"minimum wall {min_wall_mm} mm; expected a number >= 0")
    stored = float32_round_trip(mesh)
    topo = check(stored)
    volume = stored.volume
    thinnest = thinnest_wall(stored)
    watertight = topo.closed and topo.manifold
    crossings = int(topo.self_intersections or 0)
    printable = (watertight and topo.consistently_wound and volume > 0 and crossings == 0
                 and thinnest >= min_wall_mm)
    ext = stored.extents
    return PrintReport(
        watertight=bool(watertight), consistently_wound=bool(topo.consistently_wound),
        positive_volume=bool(volume > 0), self_intersections=crossings,
        volume_mm3=float(volume), area_mm2=float(stored.area),
        extent_mm=(float(ext[0]), float(ext[1]), float(ext[2])),
        thinnest_mm=float(thinnest), min_wall_mm=min_wall_mm, printable=bool(printable),
    )


def thinnest_wall(mesh: Mesh) -> float:
    """Thinnest wall that two edge-adjacent faces agree on (see the module notes).

    The minimum over neighbouring face pairs ``(f, g)`` of ``max(t_f, t_g)``, where ``t`` is
    :func:`wall_thickness`. Returns ``inf`` when no ray hits (e.g. a single open sheet).
    """
    thick = wall_thickness(mesh)
    if not np.isfinite(thick).any():
        return math.inf
    f = mesh.faces
    half = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key = half[:, 0] * len(mesh.vertices) + half[:, 1]
    order = np.argsort(key, kind="stable")
    same = np.flatnonzero(key[order][1:] == key[order][:-1])
    a, b = order[same] // 3, order[same + 1] // 3
    if len(a) == 0:
        return float(thick.min())
    return float(np.maximum(thick[a], thick[b]).min())


def wall_thickness(mesh: Mesh) -> np.ndarray:
    """(m,) distance from each face centroid, inward along its normal, to the nearest face.

    "Inward" is against the face normal for a mesh of positive volume and along it for an
    inward-wound one, so that rays go through the solid either way. ``inf`` where the ray
    hits nothing.
    """
    tri = mesh.vertices[mesh.faces]
    m = len(tri)
    out = np.full(m, np.inf)
    if m < 2:
        return out
    origin = mesh.face_centroids
    direction = -mesh.face_normals * (1.0 if mesh.volume >= 0 else -1.0)
    reach = np.linalg.norm(tri - origin[:, None], axis=2).max(axis=1)
    scale = float(np.ptp(mesh.vertices, axis=0).max()) or 1.0
    slack = 1e-6 * scale  # outgrows the rounding of the expanded squares below
    # Squared distance of a centroid p from a ray's line is |p - o|^2 - ((p - o).d)^2; both
    # terms, less the candidate's squared reach, come from matrix products of augmented rows.
    reach2 = (reach + slack) ** 2
    p2 = np.einsum("ij,ij->i", origin, origin)
    cand_sq = np.column_stack([origin, p2 - reach2, np.ones(m)])
    ray_sq = np.column_stack([-2.0 * origin, np.ones(m), p2])
    cand_lin = np.column_stack([origin, np.ones(m)])
    ray_lin = np.column_stack([direction, -np.einsum("ij,ij->i", direction, origin)])
    min_t = 1e-7 * float(np.median(reach[reach > 0])) if np.any(reach > 0) else slack
    # einsum rather than @: with only 4-5 columns BLAS gains nothing from its threads, and
    # on a busy machine they made the products 5-10 times slower.
    for start in range(0, m, _BLOCK):
        rows = np.arange(start, min(start + _BLOCK, m))
        gap = np.einsum("ik,jk->ij", ray_sq[rows], cand_sq)  # |p - o|^2 - reach^2
        along = np.einsum("ik,jk->ij", ray_lin[rows], cand_lin)  # (p - o).d
        near = along >= -reach[None, :]
        np.square(along, out=along)
        near &= gap <= along
        near[np.arange(len(rows)), rows] = False  # not the face the ray starts from
        ri, fj = np.nonzero(near)
        t = _ray_hits(origin[rows[ri]], direction[rows[ri]], tri[fj], min_t)
        good = np.isfinite(t)
        best = np.full(len(rows), np.inf)
        np.minimum.at(best, ri[good], t[good])
        out[rows] = best
    return out


def _ray_hits(o: np.ndarray, d: np.ndarray, tri: np.ndarray, min_t: float) -> np.ndarray:
    """Möller–Trumbore: distance along each ray to its triangle (edges included), else inf."""
    a = tri[:, 0]
    e1, e2 = tri[:, 1] - a, tri[:, 2] - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-14 * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    inv = 1.0 / np.where(ok, det, 1.0)
    s = o - a
    u = np.einsum("ij,ij->i", s, h) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    eps = 1e-9  # rays through an edge or corner must not slip between two faces
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > min_t)
    return np.where(hit, t, np.inf)
