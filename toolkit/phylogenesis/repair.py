"""Making sure a mesh can found a lineage: a closed, consistently wound triangle surface.

:func:`require_closed` says precisely what is wrong. :func:`repair` fixes what can be fixed
without guessing at the shape: coincident vertices that were never merged (STL files store each
triangle's corners separately), repeated or degenerate faces, inconsistent or inward winding,
and holes bounded by a few edges. A mesh that is still not one closed 2-manifold afterwards is
refused.
"""

from __future__ import annotations

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.meshcheck import check

MAX_HOLE_EDGES = 12
"""Holes with more boundary edges than this are not filled: that would invent shape."""


def require_closed(mesh: Mesh, name: str) -> None:
    """Raise :class:`InputError` unless ``mesh`` is one closed, outward 2-manifold solid.

    Growth cannot untangle a surface that already crosses itself, so that is refused too.
    """
    report = check(mesh)
    problems = [p for p in report.problems() if "sliver" not in p and "Euler" not in p]
    if problems:
        raise InputError(f"{name}: {problems[0]}; expected one closed, consistently wound "
                         "triangle mesh that does not cross itself (repair = true fixes "
                         "duplicate vertices, winding and small holes)")


def repair(mesh: Mesh, name: str) -> tuple[Mesh, list[str]]:
    """Safely repaired copy of ``mesh`` and a list of what was done."""
    import trimesh

    done: list[str] = []
    v, f = np.array(mesh.vertices), np.array(mesh.faces)
    scale = float(np.ptp(v, axis=0).max()) or 1.0
    keys = np.round(v / (scale * 1e-9)).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    if len(first) < len(v):
        done.append(f"merged {len(v) - len(first)} duplicate vertices")
        v, f = v[first], inverse.ravel()[f]
    bad = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    _, unique_faces = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    keep = np.zeros(len(f), dtype=bool)
    keep[unique_faces] = True
    keep &= ~bad
    if not keep.all():
        done.append(f"removed {int((~keep).sum())} degenerate or repeated faces")
        f = f[np.sort(np.flatnonzero(keep))]
    tm = trimesh.Trimesh(v, f, process=False)
    if not tm.is_watertight:
        boundary = trimesh.grouping.group_rows(tm.edges_sorted, require_count=1)
        if 0 < len(boundary) <= MAX_HOLE_EDGES * 4:
            before = len(tm.faces)
            trimesh.repair.fill_holes(tm)
            if len(tm.faces) > before:
                done.append(f"filled holes with {len(tm.faces) - before} faces")
    before_faces = np.array(tm.faces)
    trimesh.repair.fix_winding(tm)
    trimesh.repair.fix_inversion(tm)
    if not np.array_equal(before_faces, tm.faces):
        done.append("made the winding consistent and outward")
    repaired = Mesh(np.array(tm.vertices), np.array(tm.faces))
    used = np.unique(repaired.faces)
    if len(used) < len(repaired.vertices):  # drop vertices no face uses
        remap = np.full(len(repaired.vertices), -1)
        remap[used] = np.arange(len(used))
        repaired = Mesh(repaired.vertices[used], remap[repaired.faces])
    report = check(repaired, self_intersection=False)
    problems = [p for p in report.problems() if "sliver" not in p and "Euler" not in p]
    if problems:
        raise InputError(f"{name}: {problems[0]} even after repair; it cannot be repaired "
                         "safely")
    return repaired, done
