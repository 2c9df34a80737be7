"""Sizing an object for printing: millimetres, as slicers read binary STL."""

from __future__ import annotations

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh


def scale_to(mesh: Mesh, size_mm: float = 60.0) -> Mesh:
    """Scale ``mesh`` uniformly so that its largest bounding-box extent is ``size_mm``.

    The mesh is scaled about its vertex centroid and then translated so that the minimum
    corner of its bounding box is at the origin (all coordinates >= 0, as slicers like). Faces
    are unchanged, so the result corresponds to the input.

    Parameters
    ----------
    mesh : Mesh
    size_mm : float
        Wanted largest extent in millimetres (the paper printed objects about 6 cm wide).

    Raises
    ------
    InputError
        ``size_mm`` is not a positive finite number, or the mesh has zero extent.
    """
    size_mm = float(size_mm)
    if not np.isfinite(size_mm) or size_mm <= 0:
        raise InputError(f"size {size_mm} mm; expected a positive number of millimetres")
    largest = float(mesh.extents.max()) if len(mesh.vertices) else 0.0
    if largest <= 0:
        raise InputError("mesh has zero extent; expected a mesh with some size to scale")
    centroid = mesh.vertices.mean(axis=0)
    v = (mesh.vertices - centroid) * (size_mm / largest)
    return mesh.with_vertices(v - v.min(axis=0))
