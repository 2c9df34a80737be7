"""Make the six ancestors of the paper's Figure 4: gourd, diamond, mask, apple, rock, cactus.

Usage: ``.venv/bin/python scripts/make_ancestors.py [OUT_FOLDER]`` (default
``stimuli/ancestors``) writes ``gourd.obj``, ``diamond.obj``, ``mask.obj``, ``apple.obj``,
``rock.obj`` and ``cactus.obj``, each checked with :func:`toolkit.meshcheck.check` first.

Every shape is procedural and deterministic (fixed seeds), so a rerun writes byte-identical
files. All but the diamond are implicit solids (signed-distance-like functions, negative
inside) sampled on a grid and contoured by marching cubes; the diamond is the exact polytope
of its facet planes. Either surface is then remeshed isotropically (MeshLab's explicit
remeshing, with reprojection onto the surface and sharp creases kept), so the triangles, which
growth treats as cells, are of nearly even size and shape: a few thousand per object. Each
object is centred on its bounding box, stands with +y up (the renderer's vertical), faces +z
(the default view's side) and fits a box whose largest side is 2 (about the size of the unit
icosahedron an embryo starts from).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import numpy as np
from scipy import ndimage

from toolkit.io import write_mesh
from toolkit.mesh import Mesh
from toolkit.meshcheck import check

Field = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""An implicit solid: f(x, y, z) < 0 inside, > 0 outside, roughly a distance near 0."""

NAMES = ("gourd", "diamond", "mask", "apple", "rock", "cactus")
"""The ancestors, in the order of the paper's Figure 4 (left to right)."""

SIDE = 2.0
"""Largest side of each ancestor's bounding box."""


# -- implicit-solid toolkit ------------------------------------------------------------------


def smooth_union(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (Quilez): the union of two solids with a fillet of size k."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def smooth_subtract(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Solid ``a`` with solid ``b`` carved out of it, with a fillet of size k."""
    return -smooth_union(-a, b, k)


def capsule(x: np.ndarray, y: np.ndarray, z: np.ndarray, p: tuple[float, float, float],
            q: tuple[float, float, float], r: float) -> np.ndarray:
    """Distance to the segment p-q, minus r."""
    px, py, pz = p
    dx, dy, dz = q[0] - px, q[1] - py, q[2] - pz
    t = np.clip(((x - px) * dx + (y - py) * dy + (z - pz) * dz) / (dx * dx + dy * dy + dz * dz),
                0.0, 1.0)
    return np.sqrt((x - px - t * dx) ** 2 + (y - py - t * dy) ** 2 + (z - pz - t * dz) ** 2) - r


def tube(x: np.ndarray, y: np.ndarray, z: np.ndarray, points: np.ndarray, r: float
         ) -> np.ndarray:
    """Union of capsules along a polyline: a round tube of radius r."""
    return np.min([capsule(x, y, z, tuple(a), tuple(b), r)
                   for a, b in pairwise(points)], axis=0)


def noise(shape: tuple[int, int, int], scale: float, rng: np.random.Generator) -> np.ndarray:
    """A smooth random field on the grid: white noise blurred over ``scale`` samples, unit sd."""
    field = ndimage.gaussian_filter(rng.normal(size=shape), scale, mode="wrap")
    return field / field.std()


# -- from a field or a polytope to an even triangle mesh --------------------------------------


def contour(field: np.ndarray, lo: np.ndarray, step: float) -> Mesh:
    """The zero level set of ``field`` (sampled at ``lo + step * index``), outward-wound."""
    from skimage.measure import marching_cubes

    padded = np.pad(field, 1, constant_values=float(field.max()))
    vertices, faces, _, _ = marching_cubes(padded, 0.0, spacing=(step, step, step))
    mesh = largest_piece(Mesh(vertices + lo - step, faces.astype(np.int64)))
    if mesh.volume < 0:
        mesh = Mesh(mesh.vertices, mesh.faces[:, ::-1])
    return mesh


def largest_piece(mesh: Mesh) -> Mesh:
    """The connected piece of ``mesh`` with the most faces (crumbs of the contour dropped)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    f = mesh.faces
    n = len(mesh.vertices)
    incidence = sp.csr_matrix((np.ones(f.size), (f.ravel(), np.repeat(np.arange(len(f)), 3))),
                              shape=(n, len(f)))
    _, label = connected_components(incidence @ incidence.T, directed=False)
    keep = label == np.argmax(np.bincount(label[f[:, 0]]))
    return Mesh(mesh.vertices, f[keep[f[:, 0]]])


def remesh(mesh: Mesh, faces: int, feature_angle: float = 180.0, iterations: int = 12) -> Mesh:
    """Isotropic remeshing to about ``faces`` triangles of even size, keeping creases sharper
    than ``feature_angle`` degrees."""
    import pymeshlab

    area = mesh.area
    edge = float(np.sqrt(4.0 * area / (np.sqrt(3.0) * faces)))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.array(mesh.vertices),
                               face_matrix=np.array(mesh.faces, dtype=np.int32)))
    ms.meshing_isotropic_explicit_remeshing(iterations=iterations,
                                            targetlen=pymeshlab.PureValue(edge),
                                            featuredeg=feature_angle,
                                            maxsurfdist=pymeshlab.PureValue(edge / 4))
    out = ms.current_mesh()
    return Mesh(out.vertex_matrix().astype(np.float64), out.face_matrix().astype(np.int64))


def faceted(normals: np.ndarray, offsets: np.ndarray, edge: float) -> Mesh:
    """The convex polytope ``normals @ x <= offsets``, each facet triangulated flat and evenly.

    Every polytope edge is divided into equal parts of about ``edge`` (shared by the two facets
    that meet there, so the mesh is closed); each facet is filled with a triangular lattice of
    that spacing, relaxed, and Delaunay-triangulated in its own plane, so facets stay exactly
    flat and the edges between them sharp. Facets must have no corner much sharper than 30
    degrees and no side much shorter than ``edge``, or their triangles become slivers.
    """
    from scipy.spatial import Delaunay, HalfspaceIntersection

    corners = HalfspaceIntersection(np.hstack([normals, -offsets[:, None]]),
                                    np.zeros(3)).intersections
    corners = np.unique(np.round(corners, 9), axis=0)
    points: list[np.ndarray] = [corners]
    count = len(corners)
    on_edge: dict[tuple[int, int], np.ndarray] = {}

    def edge_points(i: int, j: int) -> np.ndarray:
        """Indices of the points dividing corner i -> corner j, in that order."""
        nonlocal count
        key = (min(i, j), max(i, j))
        if key not in on_edge:
            a, b = corners[key[0]], corners[key[1]]
            parts = max(1, round(float(np.linalg.norm(b - a)) / edge))
            t = np.arange(1, parts) / parts
            points.append(a + t[:, None] * (b - a))
            on_edge[key] = np.arange(count, count + len(t))
            count += len(t)
        return on_edge[key] if i < j else on_edge[key][::-1]

    faces = []
    for n, d in zip(normals, offsets, strict=True):
        on = np.flatnonzero(np.abs(corners @ n - d) < 1e-7)
        if len(on) < 3:
            continue                      # this plane does not touch the polytope in a facet
        centre = corners[on].mean(axis=0)
        e1 = corners[on[0]] - centre
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        polygon = on[np.argsort(np.arctan2((corners[on] - centre) @ e2,
                                           (corners[on] - centre) @ e1))]  # counter-clockwise
        ring_parts, bulge_parts = [], []
        for a, b in zip(polygon, np.roll(polygon, -1), strict=True):
            inner = edge_points(int(a), int(b))
            ring_parts.append(np.concatenate([[a], inner]))
            t = np.arange(len(inner) + 1) / (len(inner) + 1)
            bulge_parts.append(t * (1.0 - t))
        ring = np.concatenate(ring_parts).astype(np.int64)
        everything = np.concatenate(points)
        boundary = np.stack([(everything[ring] - centre) @ e1,
                             (everything[ring] - centre) @ e2], axis=1)
        # Points on one straight side are collinear; Delaunay gets them bulged out a hair, so
        # no triangle joins three of them (the positions used are the true ones).
        starts = np.cumsum([0] + [len(r) for r in ring_parts[:-1]])
        outward = np.zeros_like(boundary)
        for start, part in zip(starts, bulge_parts, strict=True):
            chord = boundary[(start + len(part)) % len(boundary)] - boundary[start]
            out = np.array([chord[1], -chord[0]]) / np.linalg.norm(chord)
            outward[start:start + len(part)] = 1e-3 * edge * part[:, None] * out
        sides = np.roll(boundary[starts], -1, axis=0) - boundary[starts]
        side_normals = np.stack([sides[:, 1], -sides[:, 0]], axis=1)
        side_normals /= np.linalg.norm(side_normals, axis=1, keepdims=True)
        lo, hi = boundary.min(axis=0), boundary.max(axis=0)
        rows = np.arange(lo[1], hi[1] + edge, edge * np.sqrt(3.0) / 2.0)
        lattice = np.concatenate([np.stack(np.broadcast_arrays(
            np.arange(lo[0] + (r % 2) * edge / 2, hi[0] + edge, edge), y), axis=1)
            for r, y in enumerate(rows)])
        depth = np.einsum("kij,ij->ki", lattice[:, None, :] - boundary[starts][None],
                          side_normals)
        interior = lattice[np.all(depth < -0.55 * edge, axis=1)]
        flat = np.vstack([boundary, interior])
        nb = len(boundary)

        def triangles(xy: np.ndarray, nb: int = nb, outward: np.ndarray = outward
                      ) -> np.ndarray:
            bulged = xy.copy()
            bulged[:nb] += outward
            return Delaunay(bulged).simplices

        for _ in range(10 if len(interior) else 0):  # relax the interior toward evenness
            tri = triangles(flat)
            total, degree = np.zeros_like(flat), np.zeros(len(flat))
            for u, v in ((0, 1), (1, 2), (2, 0)):
                np.add.at(total, tri[:, u], flat[tri[:, v]])
                np.add.at(total, tri[:, v], flat[tri[:, u]])
                np.add.at(degree, tri[:, u], 1.0)
                np.add.at(degree, tri[:, v], 1.0)
            flat[nb:] = total[nb:] / degree[nb:, None]
        tri = triangles(flat)
        points.append(centre + flat[nb:, :1] * e1 + flat[nb:, 1:] * e2)
        index = np.concatenate([ring, np.arange(count, count + len(interior))])
        count += len(interior)
        tri = index[tri]
        everything = np.concatenate(points)
        a = everything[tri]
        backward = np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]) @ n < 0
        faces.append(np.where(backward[:, None], tri[:, ::-1], tri))
    return Mesh(np.concatenate(points), np.concatenate(faces))


def relaxed(mesh: Mesh, steps: int = 5, rate: float = 0.5) -> Mesh:
    """Tangential relaxation: each vertex moves toward the centroid of its neighbours within
    its tangent plane, evening out the triangles the remeshing left skewed."""
    from toolkit.morphogenesis.topology import Topology

    topology = Topology.of(mesh.faces, len(mesh.vertices))
    v = np.array(mesh.vertices)
    for _ in range(steps):
        n = Mesh(v, mesh.faces).vertex_normals
        pull = topology.adjacency @ v / topology.degree[:, None] - v
        v = v + rate * (pull - np.einsum("ij,ij->i", pull, n)[:, None] * n)
    return Mesh(v, mesh.faces)


def normalised(mesh: Mesh) -> Mesh:
    """Centred on its bounding box, largest side :data:`SIDE`; unused vertices dropped."""
    used, faces = np.unique(mesh.faces, return_inverse=True)
    v = mesh.vertices[used]
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = (v - 0.5 * (lo + hi)) * (SIDE / float((hi - lo).max()))
    return Mesh(np.round(v, 12) + 0.0, faces.reshape(-1, 3).astype(np.int64))


def implicit(f: Field, lo: tuple[float, float, float], hi: tuple[float, float, float],
             step: float, faces: int, feature_angle: float = 180.0) -> Mesh:
    """Sample ``f`` over the box ``lo``-``hi`` every ``step``, contour it and remesh it."""
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    axes = [np.arange(a, b + step / 2, step) for a, b in zip(lo_a, hi_a, strict=True)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    return normalised(relaxed(remesh(contour(f(x, y, z), lo_a, step), faces,
                                    feature_angle)))


# -- the six ----------------------------------------------------------------------------------


def gourd() -> Mesh:
    """A bottle gourd: a big lower bulb, a narrow neck, a smaller upper bulb, a curved stem."""
    def f(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        lower = np.sqrt(x ** 2 + ((y + 0.42) / 0.95) ** 2 + z ** 2) - 0.62
        upper = np.sqrt((x - 0.06) ** 2 + (y - 0.42) ** 2 + z ** 2) - 0.36
        neck = capsule(x, y, z, (0.0, -0.1, 0.0), (0.05, 0.5, 0.0), 0.17)
        body = smooth_union(smooth_union(lower, neck, 0.25), upper, 0.2)
        arc = np.linspace(0.0, 1.0, 8)
        stem = np.stack([0.08 + 0.16 * arc ** 2, 0.68 + 0.26 * arc, 0.03 * arc], axis=1)
        return smooth_union(body, tube(x, y, z, stem, 0.055), 0.06)

    return implicit(f, (-0.75, -1.15, -0.75), (0.75, 1.05, 0.75), 0.015, 4000)


def apple() -> Mesh:
    """An apple: wider at the shoulders, a deep stem cavity with a stem, a calyx dimple."""
    def f(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        widen = 1.0 + 0.1 * y - 0.06 * y ** 2
        body = np.sqrt((x / widen) ** 2 + (y / 0.88) ** 2 + (z / widen) ** 2) - 1.0
        body = body * 0.9
        lobes = 0.015 * np.cos(5 * np.arctan2(z, x)) * np.clip(-y, 0.0, 1.0)
        body = body + lobes
        cavity = np.sqrt(x ** 2 + (y - 0.98) ** 2 + z ** 2) - 0.34
        body = smooth_subtract(body, cavity, 0.22)
        calyx = np.sqrt(x ** 2 + (y + 0.93) ** 2 + z ** 2) - 0.2
        body = smooth_subtract(body, calyx, 0.14)
        arc = np.linspace(0.0, 1.0, 6)
        stem = np.stack([0.1 * arc ** 2, 0.55 + 0.5 * arc, 0.02 * arc], axis=1)
        return smooth_union(body, tube(x, y, z, stem, 0.045), 0.05)

    return implicit(f, (-1.15, -1.0, -1.15), (1.15, 1.15, 1.15), 0.018, 4500)


def mask() -> Mesh:
    """A face mask: a curved shell of even thickness with brow ridges, a nose, eye sockets,
    cheekbones, lips and a chin, closed all round (no eye holes, so genus 0)."""
    def relief(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        def bump(cx: float, cy: float, sx: float, sy: float) -> np.ndarray:
            return np.exp(-((x - cx) / sx) ** 2 - ((y - cy) / sy) ** 2)

        def sigmoid(t: np.ndarray) -> np.ndarray:
            return 0.5 + 0.5 * np.tanh(t)

        wrap = -0.55 * x ** 2 - 0.12 * y ** 2           # the mask curves round the face
        brow = 0.07 * (bump(-0.28, 0.3, 0.2, 0.08) + bump(0.28, 0.3, 0.2, 0.08))
        eyes = -0.07 * (bump(-0.28, 0.12, 0.14, 0.09) + bump(0.28, 0.12, 0.14, 0.09))
        down = np.clip((0.3 - y) / 0.52, 0.0, 1.0)    # 0 at the bridge, 1 at the tip
        nose = 0.17 * (0.3 + 0.7 * down) * sigmoid((0.3 - y) / 0.06) * sigmoid(
            (y + 0.24) / 0.035) * np.exp(-(x / (0.045 + 0.045 * down)) ** 2)
        wings = 0.05 * (bump(-0.075, -0.21, 0.05, 0.04) + bump(0.075, -0.21, 0.05, 0.04))
        cheeks = 0.04 * (bump(-0.33, -0.15, 0.15, 0.12) + bump(0.33, -0.15, 0.15, 0.12))
        lips = 0.04 * bump(0.0, -0.44, 0.15, 0.05) + 0.035 * bump(0.0, -0.56, 0.13, 0.05)
        mouth = -0.025 * bump(0.0, -0.5, 0.13, 0.03)
        chin = 0.04 * bump(0.0, -0.78, 0.15, 0.08)
        return wrap + brow + eyes + nose + wings + cheeks + lips + mouth + chin

    def f(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        # Thickness measured across the relief, not along z, so steep sides stay thick.
        h = 1e-3
        slope_x = (relief(x + h, y) - relief(x - h, y)) / (2 * h)
        slope_y = (relief(x, y + h) - relief(x, y - h)) / (2 * h)
        shell = np.abs(z - relief(x, y)) / np.sqrt(1.0 + slope_x ** 2 + slope_y ** 2) - 0.07
        # Outline: an egg, wider at the brow than at the chin.
        half_width = 0.62 + 0.08 * np.clip(y, -1.0, 1.0)
        outline = np.sqrt((x / half_width) ** 2 + (y / 0.95) ** 2) - 1.0
        return -smooth_union(-shell, -outline * 0.6, 0.04)

    return implicit(f, (-0.8, -1.05, -0.75), (0.8, 1.05, 0.35), 0.0125, 5000)


def rock(seed: int = 6) -> Mesh:
    """A jagged stone: angular chunks (random polytopes) grown together, rough, cracked."""
    rng = np.random.default_rng(seed)
    lo, hi, step = np.array([-1.15, -0.75, -0.85]), np.array([1.15, 0.75, 0.85]), 0.0125
    grid = np.meshgrid(*[np.arange(a, b + step / 2, step) for a, b in zip(lo, hi, strict=True)],
                       indexing="ij")
    p = np.stack(grid, axis=-1)
    body = np.full(p.shape[:3], 1.0)
    chunks = [((-0.35, 0.0, 0.0), (0.7, 0.42, 0.6)), ((0.45, 0.05, 0.1), (0.55, 0.36, 0.5)),
              ((0.1, 0.22, -0.2), (0.5, 0.3, 0.45))]
    for centre, axes in chunks:
        normals = rng.normal(size=(14, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        offsets = np.sqrt(((normals * axes) ** 2).sum(axis=1)) * rng.uniform(0.85, 1.0, 14)
        body = smooth_union(body, np.max((p - centre) @ normals.T - offsets, axis=-1), 0.04)
    body = body + 0.03 * noise(body.shape, 5.0, rng)
    for _ in range(3):
        # A crack: a thin lens-shaped slot, centred on the surface and across it.
        on = np.argwhere(np.abs(body) < step)
        at = p[tuple(on[rng.integers(len(on))])]
        across = np.cross(at, rng.normal(size=3))
        across /= np.linalg.norm(across)
        along = np.cross(across, at / np.linalg.norm(at))
        d = p - at
        lens = np.sqrt((d @ along / 0.45) ** 2 + (d @ across / 0.05) ** 2
                       + (d @ (at / np.linalg.norm(at)) / 0.25) ** 2) - 1.0
        body = np.maximum(body, -lens * 0.05)
    return normalised(relaxed(remesh(contour(body, lo, step), 4000)))


def diamond() -> Mesh:
    """A round brilliant: table, crown (8 bezel, 8 star, 16 upper-girdle facets) and pavilion
    (8 main, 16 lower-girdle facets) to a point: 57 flat facets meeting at sharp edges."""
    planes = [((0.0, 0.0, 1.0), 0.36)]   # the table (z up here; stood upright at the end)

    def facet(azimuth: float, tilt: float, r: float, h: float) -> None:
        """The facet whose normal is tilted ``tilt`` from +z toward ``azimuth`` (degrees)
        and that passes through the point at radius ``r``, height ``h`` on that azimuth."""
        a, t = np.radians(azimuth), np.radians(tilt)
        n = np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
        planes.append((tuple(n), float(n @ [r * np.cos(a), r * np.sin(a), h])))

    for k in range(8):
        facet(45.0 * k, 40.0, 1.0, 0.03)                  # bezel
        facet(45.0 * k + 22.5, 18.0, 0.8, 0.26)           # star
        facet(45.0 * k, 180.0 - 41.0, 1.0, -0.07)         # pavilion main
    for k in range(16):
        facet(22.5 * k + 11.25, 46.0, 1.0, 0.06)          # upper girdle
        facet(22.5 * k + 11.25, 180.0 - 56.0, 1.0, -0.04)  # lower girdle
    normals = np.array([n for n, _ in planes])
    offsets = np.array([d for _, d in planes])
    mesh = faceted(normals, offsets, edge=0.06)
    upright = mesh.vertices[:, [0, 2, 1]] * [1.0, 1.0, -1.0]   # z up -> y up, handedness kept
    return normalised(Mesh(upright, mesh.faces))


def cactus() -> Mesh:
    """A saguaro: a ribbed column with two ribbed arms that bend upward."""
    def ribbed(x: np.ndarray, y: np.ndarray, z: np.ndarray, points: np.ndarray, r: float,
               ribs: int, depth: float) -> np.ndarray:
        # Round tube, then grooves by the angle about the tube's local axis (the arms bend in
        # the x-y plane, so z is across every segment and the angle is continuous).
        best = np.full(x.shape, np.inf)
        angle = np.zeros(x.shape)
        for a, b in pairwise(points):
            d = capsule(x, y, z, tuple(a), tuple(b), r)
            axis = (b - a) / np.linalg.norm(b - a)
            side = np.array([axis[1], -axis[0], 0.0])
            t = np.clip((x - a[0]) * axis[0] + (y - a[1]) * axis[1], 0.0,
                        float(np.linalg.norm(b - a)))
            u = (x - a[0] - t * axis[0]) * side[0] + (y - a[1] - t * axis[1]) * side[1]
            phi = np.arctan2(z, u)
            closer = d < best
            best = np.where(closer, d, best)
            angle = np.where(closer, phi, angle)
        return best + depth * (0.5 - 0.5 * np.cos(ribs * angle)) ** 0.7

    def arm(x0: float, y0: float, reach: float, top: float) -> np.ndarray:
        s = np.linspace(0.0, 1.0, 9)
        bend = np.stack([x0 + reach * np.sin(0.5 * np.pi * s), y0 + 0.3 * (1 - np.cos(
            0.5 * np.pi * s)), np.zeros_like(s)], axis=1)
        up = np.array([[x0 + reach, y0 + 0.3 + top, 0.0]])
        return np.vstack([bend, up])

    def f(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        trunk = ribbed(x, y, z, np.array([[0.0, -1.0, 0.0], [0.0, 0.78, 0.0]]), 0.2, 10, 0.035)
        left = ribbed(x, y, z, arm(-0.02, -0.2, -0.42, 0.4), 0.14, 8, 0.028)
        right = ribbed(x, y, z, arm(0.02, 0.05, 0.38, 0.28), 0.13, 8, 0.026)
        body = smooth_union(smooth_union(trunk, left, 0.08), right, 0.08)
        return smooth_subtract(body, y + 1.0, 0.03)   # cut flat at the ground

    return implicit(f, (-0.75, -1.05, -0.3), (0.65, 1.05, 0.3), 0.01, 6000)


BUILDERS: dict[str, Callable[[], Mesh]] = {
    "gourd": gourd, "diamond": diamond, "mask": mask, "apple": apple, "rock": rock,
    "cactus": cactus,
}


def make(name: str) -> Mesh:
    """Build one ancestor and check it: a sound closed genus-0 solid, or ``RuntimeError``."""
    mesh = BUILDERS[name]()
    report = check(mesh)
    if not report.ok:
        raise RuntimeError(f"{name}: {'; '.join(report.problems())}")
    return mesh


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent.parent / "stimuli" \
        / "ancestors"
    out.mkdir(parents=True, exist_ok=True)
    for name in NAMES:
        mesh = make(name)
        write_mesh(mesh, out / f"{name}.obj")
        print(f"{out / name}.obj: {len(mesh.faces)} faces")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
