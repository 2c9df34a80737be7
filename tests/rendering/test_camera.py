import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.rendering.camera import normalised, place, rotation
from toolkit.rendering.scene import View


def _box() -> Mesh:
    b = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    return Mesh(b.vertices + 3.0, b.faces)


def _project(unit, placement, width, height):
    h = np.c_[unit, np.ones(len(unit))] @ placement.mvp.T
    return (h[:, :2] / h[:, 3:] + 1.0) / 2.0 * [width, height]


@pytest.mark.parametrize("size", [40.0, 200.0, 450.0])
@pytest.mark.parametrize("view", [View(), View(azimuth=-70, elevation=50, roll=20, fov=60),
                                  View(distance=1.6, fov=90)])
def test_placement_gives_the_exact_extent_and_position(size, view):
    unit = normalised(_box())
    p = place(unit, view, size, (0.3, -0.5), 640, 480)
    px = _project(unit, p, 640, 480)
    assert max(np.ptp(px, axis=0)) == pytest.approx(size, abs=0.01)
    centre = (px.min(axis=0) + px.max(axis=0)) / 2
    assert centre == pytest.approx([(0.3 + 1) * 320, (-0.5 + 1) * 240], abs=0.01)


def test_normalised_mesh_is_centred_with_radius_one():
    unit = normalised(_box())
    assert np.allclose((unit.min(axis=0) + unit.max(axis=0)) / 2, 0)
    assert np.isclose(np.linalg.norm(unit, axis=1).max(), 1.0)


def test_orbit_conventions():
    assert np.allclose(rotation(View(azimuth=0, elevation=0)), np.eye(3))
    # Camera moved toward +x: the object's +x side now faces the camera (+z in view).
    assert np.allclose(rotation(View(azimuth=90, elevation=0)) @ [1, 0, 0], [0, 0, 1])
    # Camera raised: the object's top (+y) tilts toward the camera.
    assert np.allclose(rotation(View(azimuth=0, elevation=90)) @ [0, 1, 0], [0, 0, 1])
    # Roll turns the picture counter-clockwise.
    assert np.allclose(rotation(View(azimuth=0, elevation=0, roll=90)) @ [1, 0, 0], [0, 1, 0])


def test_an_object_too_big_for_the_camera_is_refused():
    with pytest.raises(InputError, match="does not fit in front of a camera"):
        place(normalised(_box()), View(distance=1.1, fov=120), 5000, (0, 0), 512, 512)
    with pytest.raises(InputError, match="no faces"):
        normalised(Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=int)))
