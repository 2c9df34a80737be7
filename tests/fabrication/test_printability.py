import json

import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.fabrication.printability import PrintReport, report
from toolkit.fabrication.size import scale_to
from toolkit.mesh import Mesh
from toolkit.meshcheck import check
from toolkit.morphogenesis import seeded


def sphere(radius: float = 10.0, subdivisions: int = 3, centre=(0.0, 0.0, 0.0)) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Mesh(s.vertices + np.asarray(centre), s.faces)


def box(extents) -> Mesh:
    b = trimesh.creation.box(extents=extents)
    return Mesh(b.vertices, b.faces)


def revolved(z: np.ndarray, r: np.ndarray, segments: int = 64) -> Mesh:
    """Closed surface of revolution about the z axis: profile rings plus two poles."""
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    rings = np.stack([r[:, None] * np.cos(phi), r[:, None] * np.sin(phi),
                      np.broadcast_to(z[:, None], (len(z), segments))], axis=2).reshape(-1, 3)
    bottom, top = len(rings), len(rings) + 1
    v = np.vstack([rings, [[0, 0, z[0] - (z[1] - z[0])], [0, 0, z[-1] + (z[-1] - z[-2])]]])
    k = np.arange(segments)
    faces = [np.stack([np.full(segments, bottom), (k + 1) % segments, k], axis=1)]
    for i in range(len(z) - 1):
        a, b = i * segments + k, i * segments + (k + 1) % segments
        faces += [np.stack([a, b, b + segments], axis=1),
                  np.stack([a, b + segments, a + segments], axis=1)]
    last = (len(z) - 1) * segments
    faces.append(np.stack([np.full(segments, top), last + k, last + (k + 1) % segments], axis=1))
    return Mesh(v, np.concatenate(faces))


def hourglass(radius: float = 10.0, neck: float = 3.0, length: float = 20.0) -> Mesh:
    """Two spheres of ``radius`` joined by a cylindrical neck of radius ``neck``."""
    centre = radius + length / 2.0
    z = np.linspace(-centre - radius, centre + radius, 161)[1:-1]
    bulbs = np.sqrt(np.clip(radius**2 - (np.abs(z) - centre) ** 2, 0.0, None))
    r = np.maximum(bulbs, np.where(np.abs(z) <= centre, neck, 0.0))
    return revolved(z, r)


def test_helpers_build_sound_solids():
    for mesh in (hourglass(), sphere(), box((60, 60, 0.3))):
        assert check(mesh).ok or check(mesh).sliver_faces  # the box has thin triangles
        assert check(mesh).closed and mesh.volume > 0


def test_sphere_is_printable_and_its_thinnest_wall_is_its_diameter():
    result = report(sphere(10.0))
    assert result.printable and result.problems() == []
    assert result.watertight and result.consistently_wound and result.positive_volume
    assert result.self_intersections == 0
    assert result.thinnest_mm == pytest.approx(20.0, rel=0.1)
    assert result.volume_mm3 == pytest.approx(4 / 3 * np.pi * 1000, rel=0.02)
    assert result.extent_mm == pytest.approx((20.0, 20.0, 20.0), rel=0.01)
    record = json.loads(json.dumps(result.to_dict()))
    assert record["printable"] and record["problems"] == [] and len(record["extent_mm"]) == 3


def test_flat_box_and_neck_thickness():
    assert report(box((20.0, 10.0, 2.0))).thinnest_mm == pytest.approx(2.0, rel=0.1)
    glass = report(hourglass(10.0, 3.0))
    assert glass.thinnest_mm == pytest.approx(6.0, rel=0.1)  # the neck's diameter
    assert glass.printable
    assert not report(hourglass(10.0, 0.4)).printable  # a 0.8 mm neck breaks


def test_thin_plate_is_not_printable():
    result = report(box((60.0, 60.0, 0.3)))
    assert result.thinnest_mm == pytest.approx(0.3, rel=0.1)
    assert result.watertight and result.positive_volume and not result.printable
    assert result.problems() == [
        "thinnest wall 0.3 mm is below the minimum 1 mm"]
    assert report(box((60.0, 60.0, 0.3)), min_wall_mm=0.2).printable


def test_open_inverted_and_self_intersecting_meshes_are_not_printable():
    ball = sphere(10.0)
    open_ = report(Mesh(ball.vertices, ball.faces[1:]))
    assert not open_.watertight and not open_.printable
    assert any("not watertight" in p for p in open_.problems())
    inverted = report(Mesh(ball.vertices, ball.faces[:, ::-1]))
    assert inverted.watertight and inverted.consistently_wound and not inverted.positive_volume
    assert not inverted.printable
    assert any("not positive" in p for p in inverted.problems())
    assert inverted.thinnest_mm == pytest.approx(20.0, rel=0.1)  # rays still go through
    other = sphere(10.0, centre=(7.0, 1.0, 0.5))
    two = Mesh(np.vstack([ball.vertices, other.vertices]),
               np.vstack([ball.faces, other.faces + len(ball.vertices)]))
    crossing = report(two)
    assert crossing.watertight and crossing.positive_volume and crossing.self_intersections > 0
    assert not crossing.printable
    assert any("self-intersecting" in p for p in crossing.problems())


def test_report_judges_the_float32_mesh_that_stl_stores():
    ball = sphere(10.0)
    # A crack narrower than float32 resolution: open in float64, closed once stored.
    v = np.vstack([ball.vertices, ball.vertices[:1] * (1 + 1e-13)])
    f = np.array(ball.faces)
    uses = np.flatnonzero((f == 0).any(axis=1))[:2]
    f[uses] = np.where(f[uses] == 0, len(v) - 1, f[uses])
    cracked = Mesh(v, f)
    assert not check(cracked).closed
    assert report(cracked).watertight and report(cracked).printable


def test_bad_threshold_is_an_input_error():
    with pytest.raises(InputError, match="minimum wall"):
        report(sphere(), min_wall_mm=-1.0)


@pytest.mark.parametrize("seed", range(20))
def test_grown_embryos_are_printable_at_60_mm(seed):
    mesh = scale_to(seeded(seed, cycles=40).mesh, 60.0)
    result = report(mesh)
    assert isinstance(result, PrintReport)
    assert result.printable, result.problems()
    assert max(result.extent_mm) == pytest.approx(60.0, abs=1e-5)
