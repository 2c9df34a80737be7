"""Where an object lands in the image: view and projection matrices, and exact sizing.

The object is first normalised (centred on its bounding box, radius 1). The camera orbits it
(:class:`~toolkit.rendering.scene.View`): ``azimuth`` 0 looks along -z at the object's +z
side with +y up, positive azimuth moves the camera toward +x, positive elevation raises it.
The object is then scaled so that its largest extent in the image is exactly the requested
number of pixels: the silhouette of a triangle mesh reaches its extremes at vertices, so the
extent is measured on the projected vertices and the scale corrected until it matches.
Matrices are column-vector convention (``clip = M @ p``), float64 here, float32 for GL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.rendering.scene import View


@dataclass(frozen=True)
class Placement:
    """An object's transforms for one image.

    Attributes
    ----------
    model_view : (4, 4) float64
        Normalised object coordinates to view coordinates.
    projection : (4, 4) float64
        View to clip coordinates, including the shift that puts the object at its position.
    pixels_per_unit : float
        Image pixels per unit of normalised object coordinates, at the object's centre.
    """

    model_view: np.ndarray
    projection: np.ndarray
    pixels_per_unit: float

    @property
    def mvp(self) -> np.ndarray:
        return self.projection @ self.model_view

    @property
    def normal_view(self) -> np.ndarray:
        """(3, 3) transform of normals: inverse transpose of the model-view's linear part."""
        return np.linalg.inv(self.model_view[:3, :3]).T


def normalised(mesh: Mesh) -> np.ndarray:
    """(n, 3) vertices centred on the bounding box and scaled to radius 1."""
    return _centred(mesh) / unit_radius(mesh)


def unit_radius(mesh: Mesh) -> float:
    """The radius :func:`normalised` divides by: the farthest vertex from the box's centre."""
    centred = _centred(mesh)
    radius = float(np.sqrt(np.einsum("ij,ij->i", centred, centred).max()))
    if radius <= 0.0:
        raise InputError("mesh has zero size (all vertices coincide); nothing to render")
    return radius


def _centred(mesh: Mesh) -> np.ndarray:
    if len(mesh.faces) == 0:
        raise InputError("mesh has no faces; nothing to render")
    lo, hi = mesh.bounds
    return mesh.vertices - (lo + hi) / 2.0


def projected_extent(unit_vertices: np.ndarray, placement: Placement, width: int,
                     height: int) -> float:
    """Largest extent, pixels, of ``unit_vertices`` in the image ``placement`` makes."""
    clip = np.c_[unit_vertices, np.ones(len(unit_vertices))] @ placement.mvp.T
    px = (clip[:, :2] / clip[:, 3:4] + 1.0) * np.array([width, height]) / 2.0
    return float(np.ptp(px, axis=0).max())


def rotation(view: View) -> np.ndarray:
    """(3, 3) rotation from object to view orientation for a camera orbiting at ``view``."""
    a, e, r = (math.radians(x) for x in (view.azimuth, view.elevation, view.roll))
    turn = np.array([[math.cos(-a), 0, math.sin(-a)], [0, 1, 0],
                     [-math.sin(-a), 0, math.cos(-a)]])
    tilt = np.array([[1, 0, 0], [0, math.cos(e), -math.sin(e)], [0, math.sin(e), math.cos(e)]])
    spin = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    return spin @ tilt @ turn


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL perspective projection."""
    f = 1.0 / math.tan(math.radians(fov_y) / 2.0)
    return np.array([[f / aspect, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]])


def place(unit_vertices: np.ndarray, view: View, size_px: float, position: tuple[float, float],
          width: int, height: int) -> Placement:
    """Transforms that show ``unit_vertices`` with largest extent ``size_px`` at ``position``.

    Parameters
    ----------
    unit_vertices : (n, 3) float64
        Normalised vertices (see :func:`normalised`).
    view : View
    size_px : float
        Largest extent of the object in the image, pixels.
    position : (float, float)
        Where the centre of the object's image goes, in [-1, 1] (0, 0 is the image centre,
        +y is up).
    width, height : int
        Image size, pixels.
    """
    turned = unit_vertices @ rotation(view).T
    focal = _focal(view, height)
    return _placed(turned, view, _fit(turned, view, focal, size_px, width, height), focal,
                   position, width, height)


def place_scaled(unit_vertices: np.ndarray, view: View, pixels_per_unit: float,
                 position: tuple[float, float], width: int, height: int) -> Placement:
    """Transforms that show ``unit_vertices`` at ``pixels_per_unit`` (at the object's centre)
    at ``position``: a fixed world scale, so the image's size follows the object's.

    Parameters are those of :func:`place`, with ``pixels_per_unit`` (image pixels per unit of
    the normalised vertices) in place of ``size_px``.
    """
    focal = _focal(view, height)
    scale = pixels_per_unit * view.distance / focal
    if scale >= 0.95 * view.distance:
        raise InputError(f"object at {pixels_per_unit:.0f} px per unit of radius comes within "
                         f"reach of a camera at distance {view.distance} with field of view "
                         f"{view.fov} deg; expected a smaller world scale, or a larger "
                         "view.distance or view.fov")
    return _placed(unit_vertices @ rotation(view).T, view, scale, focal, position, width,
                   height)


def _focal(view: View, height: int) -> float:
    """Pixels per unit of lateral offset at unit depth."""
    return (height / 2.0) / math.tan(math.radians(view.fov) / 2.0)


def _placed(turned: np.ndarray, view: View, scale: float, focal: float,
            position: tuple[float, float], width: int, height: int) -> Placement:
    """The placement of ``turned`` (vertices in view orientation) scaled by ``scale``."""
    px = _pixels(turned * scale, view.distance, focal, width, height)
    centre = (px.min(axis=0) + px.max(axis=0)) / 2.0
    target = np.array([(position[0] + 1.0) * width / 2.0, (position[1] + 1.0) * height / 2.0])
    shift_ndc = (target - centre) / np.array([width / 2.0, height / 2.0])

    model_view = np.eye(4)
    model_view[:3, :3] = rotation(view) * scale
    model_view[2, 3] = -view.distance
    near = max(view.distance - scale * 1.01, 1e-3 * view.distance)
    far = view.distance + scale * 1.01 + 1.0
    shift = np.eye(4)
    shift[0, 3], shift[1, 3] = shift_ndc
    projection = shift @ perspective(view.fov, width / height, near, far)
    return Placement(model_view, projection, scale * focal / view.distance)


def _extent(turned: np.ndarray, scale: float, view: View, focal: float, width: int,
            height: int) -> float:
    px = _pixels(turned * scale, view.distance, focal, width, height)
    return float(max(np.ptp(px[:, 0]), np.ptp(px[:, 1])))


def _fit(turned: np.ndarray, view: View, focal: float, size_px: float, width: int,
         height: int) -> float:
    """The scale at which the projected extent is ``size_px`` (to a thousandth of a pixel).

    The extent grows monotonically with the scale; proportional correction converges in a
    few steps at ordinary distances, and bisection finishes the job in close-ups, where
    perspective makes the growth strongly non-linear.
    """
    limit = 0.95 * view.distance  # nearer than this, the camera would be inside the object
    if _extent(turned, limit, view, focal, width, height) < size_px:
        raise InputError(f"object of {size_px:.0f} px does not fit in front of a camera at "
                         f"distance {view.distance} with field of view {view.fov} deg; "
                         "increase view.distance or view.fov, or ask for a smaller size")
    scale = min(size_px * view.distance / (2.0 * focal), 0.5 * limit)
    for _ in range(8):
        extent = _extent(turned, scale, view, focal, width, height)
        if abs(extent - size_px) < 1e-3:
            return scale
        scale = min(scale * size_px / extent, 0.5 * (scale + limit))
    lo, hi = 0.0, limit
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _extent(turned, mid, view, focal, width, height) < size_px:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * limit:
            break
    return 0.5 * (lo + hi)


def _pixels(view_points: np.ndarray, distance: float, focal: float, width: int, height: int
            ) -> np.ndarray:
    """Pixel coordinates (x right, y up) of points in view orientation, object at ``distance``."""
    depth = distance - view_points[:, 2]
    x = width / 2.0 + focal * view_points[:, 0] / depth
    y = height / 2.0 + focal * view_points[:, 1] / depth
    return np.stack([x, y], axis=1)
