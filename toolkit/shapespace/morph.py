"""Morphing: smooth shape variation between two corresponding meshes (the paper's Protocol 3).

Corresponding vertices (and their normals) are interpolated. The interpolation point ``t``
runs from 0 (the first mesh) to 1 (the second); a *schedule* spaces the points of a series
(linearly, with easing, or by any monotone function); *weights* per vertex confine the morph
to a region; and the points can be chosen so that a series of morphs follows a target
distribution (Protocol 3.2).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh

SCHEDULES = ("linear", "ease-in", "ease-out", "ease-in-out")
"""Named schedules; any monotone function of [0, 1] onto [0, 1] is accepted as well."""

HOW_TO_CORRESPOND = ("grow both in one lineage after its last division generation (embryo "
                     "evolve with division_until), so that they share every cell")


def require_correspondence(a: Mesh, b: Mesh, what: str = "morphing") -> None:
    """Raise :class:`InputError` unless ``a`` and ``b`` correspond vertex for vertex."""
    if len(a.vertices) != len(b.vertices):
        raise InputError(f"{what} needs corresponding meshes, but they have {len(a.vertices)} "
                         f"and {len(b.vertices)} vertices; {HOW_TO_CORRESPOND}")
    if not np.array_equal(a.faces, b.faces):
        raise InputError(f"{what} needs corresponding meshes, but their faces differ; "
                         f"{HOW_TO_CORRESPOND}")


def interpolate(a: Mesh, b: Mesh, t: float | np.ndarray) -> tuple[Mesh, np.ndarray]:
    """The morph at ``t`` and its interpolated unit vertex normals.

    Parameters
    ----------
    a, b : Mesh
        Corresponding meshes.
    t : float or (n,) array
        Interpolation point (0: ``a``, 1: ``b``), one for all vertices or one per vertex.

    Returns
    -------
    mesh : Mesh
    normals : (n, 3) float64
        ``a``'s and ``b``'s normals interpolated and renormalised (what the paper morphs).
    """
    require_correspondence(a, b)
    w = np.asarray(t, dtype=np.float64)
    if w.ndim == 1 and len(w) != len(a.vertices):
        raise InputError(f"{len(w)} per-vertex weights for {len(a.vertices)} vertices; expected "
                         "one per vertex")
    if not np.all(np.isfinite(w)):
        raise InputError("morph point is not a finite number")
    col = w[:, None] if w.ndim == 1 else w
    if np.all(col == 0.0):
        vertices = np.array(a.vertices)
    elif np.all(col == 1.0):
        vertices = np.array(b.vertices)  # exactly b: no rounding from (1 - t) a + t b
    else:
        vertices = (1.0 - col) * a.vertices + col * b.vertices
    normals = (1.0 - col) * a.vertex_normals + col * b.vertex_normals
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 1e-12, normals / np.maximum(length, 1e-300), a.vertex_normals)
    return Mesh(vertices, a.faces), normals


def morph(a: Mesh, b: Mesh, t: float | np.ndarray) -> Mesh:
    """The morph of corresponding meshes ``a`` and ``b`` at ``t`` (see :func:`interpolate`)."""
    return interpolate(a, b, t)[0]


def schedule(steps: int, kind: str | Callable[[np.ndarray], np.ndarray] = "linear"
             ) -> np.ndarray:
    """(steps,) interpolation points from 0 to 1, spaced by ``kind``.

    Parameters
    ----------
    steps : int
        Number of points, including both ends (at least 2).
    kind : str or callable
        One of :data:`SCHEDULES`, or a function mapping [0, 1] monotonically onto [0, 1]
        (e.g. ``lambda u: u**2``), applied to evenly spaced points.
    """
    if steps < 2:
        raise InputError(f"steps = {steps}; expected at least 2 (both ends)")
    u = np.linspace(0.0, 1.0, steps)
    if callable(kind):
        t = np.asarray(kind(u), dtype=np.float64)
    elif kind == "linear":
        t = u
    elif kind == "ease-in":
        t = u**2
    elif kind == "ease-out":
        t = 1.0 - (1.0 - u) ** 2
    elif kind == "ease-in-out":
        t = u * u * (3.0 - 2.0 * u)
    else:
        raise InputError(f"unknown schedule '{kind}'; expected one of {', '.join(SCHEDULES)} "
                         "or a function")
    if t.shape != u.shape or not np.all(np.isfinite(t)):
        raise InputError("schedule function must return one finite value per point")
    if abs(t[0]) > 1e-9 or abs(t[-1] - 1.0) > 1e-9 or np.any(np.diff(t) < 0):
        raise InputError("schedule must rise monotonically from 0 to 1")
    t[0], t[-1] = 0.0, 1.0
    return t


def points(count: int, target: object) -> np.ndarray:
    """(count,) interpolation points in [0, 1] that follow ``target`` (a selection Target).

    The target is taken over the morph parameter itself, e.g. a bimodal target gives many
    morphs near each end and few in the middle (Protocol 3.2).
    """
    from toolkit.phylogenesis.selection import Target, resolve, target_quantiles

    if not isinstance(target, Target):
        raise InputError("expected a toolkit.phylogenesis.selection.Target")
    if count < 1:
        raise InputError(f"count = {count}; expected at least 1 morph")
    unit = np.array([0.0, 1.0])
    resolved = resolve(target, unit)
    return np.clip(np.sort(target_quantiles(resolved, unit, count)), 0.0, 1.0)


def region(mesh: Mesh, centre: Sequence[float], radius: float, softness: float = 0.5
           ) -> np.ndarray:
    """(n,) per-vertex weights: 1 within ``radius`` of ``centre``, 0 beyond, smooth between.

    ``centre`` is a point in the mesh's coordinates; weights fall from 1 to 0 over the last
    ``softness`` fraction of the radius (a smoothstep), so the morphed region blends in.
    Multiply a morph point by these to morph that region only.
    """
    if not (np.isfinite(radius) and radius > 0) or not 0.0 <= softness <= 1.0:
        raise InputError(f"region radius {radius} and softness {softness}; expected radius > 0 "
                         "and softness in [0, 1]")
    if len(centre) != 3 or not np.all(np.isfinite(centre)):
        raise InputError(f"region centre {list(centre)}; expected three finite coordinates")
    d = np.linalg.norm(mesh.vertices - np.asarray(centre, dtype=np.float64), axis=1)
    inner = radius * (1.0 - softness)
    if softness == 0.0:
        return (d <= radius).astype(np.float64)
    s = np.clip((radius - d) / (radius - inner), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def series(a: Mesh, b: Mesh, t: Sequence[float] | np.ndarray,
           weights: np.ndarray | None = None) -> list[Mesh]:
    """Morphs of ``a`` toward ``b`` at each point of ``t`` (optionally confined by ``weights``)."""
    out = []
    for value in np.asarray(t, dtype=np.float64):
        out.append(morph(a, b, value if weights is None else value * weights))
    return out
