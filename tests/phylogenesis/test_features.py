"""Shape features against shapes whose values are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.phylogenesis.features import (
    FEATURES,
    LOBE_PROMINENCE,
    mean_curvature,
    measure,
    oriented_box,
    peak_prominences,
    principal_axes,
    table,
)

DIMENSIONLESS = ("elongation", "flatness", "compactness", "curvature_mean", "curvature_std",
                 "curvature_abs", "convexity", "obb_elongation", "lobes")

OBB_TOLERANCE = 0.01
"""The oriented box is minimal only to within its direction search (0.1 rad groups)."""


def _mesh(tm: trimesh.Trimesh) -> Mesh:
    return Mesh(tm.vertices, tm.faces)


def _sphere(radius: float = 1.0) -> Mesh:
    return _mesh(trimesh.creation.icosphere(subdivisions=4, radius=radius))


def _scaled(mesh: Mesh, factor: np.ndarray | float) -> Mesh:
    return mesh.with_vertices(mesh.vertices * factor)


def test_feature_names_and_order():
    assert FEATURES == ("volume", "size", "extent", "elongation", "flatness", "area",
                        "compactness", "curvature_mean", "curvature_std", "curvature_abs",
                        "convexity", "obb_elongation", "lobes")
    assert tuple(measure(_sphere())) == FEATURES


def test_unit_sphere_is_round_compact_and_evenly_curved():
    f = measure(_sphere())
    assert f["volume"] == pytest.approx(4 / 3 * np.pi, rel=0.01)
    assert f["area"] == pytest.approx(4 * np.pi, rel=0.01)
    assert f["size"] == pytest.approx(2.0, rel=0.01)
    assert f["extent"] == pytest.approx(2.0, rel=0.01)
    assert f["compactness"] == pytest.approx(1.0, abs=0.002)
    assert f["elongation"] == pytest.approx(1.0, abs=1e-6)
    assert f["flatness"] == pytest.approx(1.0, abs=1e-6)
    assert f["curvature_mean"] == pytest.approx(1.0, abs=0.005)
    assert f["curvature_abs"] == pytest.approx(f["curvature_mean"])
    assert f["curvature_std"] < 1e-3


def test_sphere_curvature_is_one_over_radius_at_every_vertex():
    curvature, areas = mean_curvature(_sphere(2.5))
    assert np.allclose(curvature, 1 / 2.5, rtol=0.005)
    assert areas.sum() == pytest.approx(_sphere(2.5).area)  # mixed areas tile the surface


def test_obtuse_triangles_share_their_area_by_halves_and_quarters():
    right = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    assert mean_curvature(right)[1] == pytest.approx([0.25, 0.125, 0.125])  # Voronoi
    obtuse = Mesh(np.array([[0, 0, 0], [4, 0, 0], [2, 0.5, 0]]), np.array([[0, 1, 2]]))
    assert mean_curvature(obtuse)[1] == pytest.approx([0.25, 0.25, 0.5])    # area 1


def test_prolate_ellipsoid_is_three_times_longer_than_wide():
    f = measure(_scaled(_sphere(), np.array([3.0, 1.0, 1.0])))
    assert f["elongation"] == pytest.approx(3.0, rel=0.01)
    assert f["flatness"] == pytest.approx(1.0, abs=1e-6)
    assert f["extent"] == pytest.approx(6.0, rel=0.01)
    assert f["volume"] == pytest.approx(4 / 3 * np.pi * 3, rel=0.01)
    assert f["compactness"] < 0.9
    # Flanks curve less than the size-matched sphere, tips much more: a spread of curvature.
    assert f["curvature_std"] > 0.2


def test_oblate_ellipsoid_is_flat_not_elongated():
    f = measure(_scaled(_sphere(), np.array([2.0, 2.0, 0.5])))
    assert f["elongation"] == pytest.approx(1.0, abs=1e-3)
    assert f["flatness"] == pytest.approx(4.0, rel=0.01)


def test_box_has_exact_volume_area_and_principal_extent():
    f = measure(_mesh(trimesh.creation.box(extents=(4.0, 2.0, 1.0))))
    assert f["volume"] == pytest.approx(8.0)
    assert f["area"] == pytest.approx(28.0)
    assert f["extent"] == pytest.approx(4.0)
    # Solid box: variance along a side of length L is L^2 / 12, so the ratios are 2 and 2.
    assert f["elongation"] == pytest.approx(2.0)
    assert f["flatness"] == pytest.approx(2.0)
    assert f["size"] == pytest.approx((6 * 8 / np.pi) ** (1 / 3))
    assert f["compactness"] == pytest.approx(np.pi ** (1 / 3) * 48 ** (2 / 3) / 28)
    assert f["curvature_mean"] > 0  # convex everywhere
    assert f["curvature_abs"] == pytest.approx(f["curvature_mean"])
    sds, axes = principal_axes(_mesh(trimesh.creation.box(extents=(4.0, 2.0, 1.0))))
    assert sds == pytest.approx(np.array([4.0, 2.0, 1.0]) / np.sqrt(12.0))
    assert np.abs(axes) == pytest.approx(np.eye(3), abs=1e-12)


def test_torus_mean_curvature_and_its_concave_inside():
    # Mean curvature of a torus, area-averaged, is exactly 1 / (2 r) whatever R; with R < 2 r
    # the inner equator is saddle-shaped with negative mean curvature.
    r = 0.6
    tm = trimesh.creation.torus(major_radius=1.0, minor_radius=r, major_sections=96,
                                minor_sections=48)
    f = measure(_mesh(tm))
    assert f["curvature_mean"] / (f["size"] / 2) == pytest.approx(1 / (2 * r), rel=0.01)
    assert f["curvature_abs"] > f["curvature_mean"] * 1.01
    # Area-weighted spread of H, from H(theta) and dA = r (R + r cos theta) dtheta dphi.
    def h(t: float) -> float:
        return (1.0 + 2 * r * np.cos(t)) / (2 * r * (1.0 + r * np.cos(t)))

    def weight(t: float) -> float:
        return r * (1.0 + r * np.cos(t))

    area = quad(weight, 0, 2 * np.pi)[0]
    mean = quad(lambda t: h(t) * weight(t), 0, 2 * np.pi)[0] / area
    var = quad(lambda t: (h(t) - mean) ** 2 * weight(t), 0, 2 * np.pi)[0] / area
    assert f["curvature_std"] / (f["size"] / 2) == pytest.approx(np.sqrt(var), rel=0.03)
    mean_abs = quad(lambda t: abs(h(t)) * weight(t), 0, 2 * np.pi, limit=200)[0] / area
    assert f["curvature_abs"] / (f["size"] / 2) == pytest.approx(mean_abs, rel=0.01)
    curvature, _ = mean_curvature(_mesh(tm))
    inner = np.hypot(tm.vertices[:, 0], tm.vertices[:, 1]) < 1.0 - 0.95 * r
    assert inner.any() and np.all(curvature[inner] < 0)
    assert np.all(curvature[~inner & (np.hypot(tm.vertices[:, 0], tm.vertices[:, 1]) > 1.0)]
                  > 0)


def test_scaling_scales_the_dimensional_features_only():
    base = _scaled(_sphere(), np.array([2.0, 1.2, 0.7]))
    a, b = measure(base), measure(_scaled(base, 2.0))
    assert b["volume"] == pytest.approx(8 * a["volume"])
    assert b["area"] == pytest.approx(4 * a["area"])
    assert b["size"] == pytest.approx(2 * a["size"])
    assert b["extent"] == pytest.approx(2 * a["extent"])
    for name in DIMENSIONLESS:
        assert b[name] == pytest.approx(a[name], rel=1e-9, abs=1e-12), name


def test_rotation_and_translation_change_nothing():
    base = _scaled(_sphere(), np.array([2.0, 1.2, 0.7]))
    turn = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_matrix()
    moved = base.with_vertices(base.vertices @ turn.T + np.array([10.0, -4.0, 7.0]))
    a, b = measure(base), measure(moved)
    for name in FEATURES:
        rel = OBB_TOLERANCE if name == "obb_elongation" else 1e-7
        assert b[name] == pytest.approx(a[name], rel=rel, abs=1e-9), name
    assert a["extent"] == pytest.approx(4.0, rel=0.01)


def test_features_stay_precise_far_from_the_origin():
    base = _scaled(_sphere(), np.array([2.0, 1.2, 0.7]))
    far = base.with_vertices(base.vertices + np.array([3e5, -2e5, 1e5]))
    a, b = measure(base), measure(far)
    for name in FEATURES:
        assert b[name] == pytest.approx(a[name], rel=1e-6, abs=1e-6), name


def test_table_rows_index_and_columns():
    meshes = [_sphere(), _scaled(_sphere(), 2.0), _mesh(trimesh.creation.box())]
    df = table(meshes, ["a", "b", "c"])
    assert df.shape == (3, len(FEATURES))
    assert list(df.columns) == list(FEATURES)
    assert list(df.index) == ["a", "b", "c"] and df.index.name == "id"
    assert all(dtype == np.float64 for dtype in df.dtypes)
    assert df.loc["b", "size"] == pytest.approx(2 * df.loc["a", "size"])
    assert df.loc["c"].to_dict() == pytest.approx(measure(meshes[2]))
    assert table([], []).shape == (0, len(FEATURES))


def test_table_rejects_mismatched_or_repeated_ids():
    with pytest.raises(InputError, match="2 meshes but 1 ids"):
        table([_sphere(), _sphere()], ["a"])
    with pytest.raises(InputError, match="'a' occurs twice"):
        table([_sphere(), _sphere()], ["a", "a"])
    with pytest.raises(InputError, match=r"^mesh 'b': mesh has no faces"):
        table([_sphere(), Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64))], ["a", "b"])


def test_bad_meshes_get_one_line_errors():
    with pytest.raises(InputError, match="no faces") as info:
        measure(Mesh(np.zeros((4, 3)), np.zeros((0, 3), dtype=np.int64)))
    assert "\n" not in str(info.value)
    inward = Mesh(_sphere().vertices, _sphere().faces[:, ::-1])
    with pytest.raises(InputError, match="outward-wound"):
        measure(inward)


# Convexity, oriented-box elongation and lobes, on shapes whose values are known.

def _radial(directions: np.ndarray, amplitude: float | np.ndarray = 2.0, power: float = 20.0,
            base: float = 1.0) -> Mesh:
    """A closed star-shaped solid: the unit sphere pushed out to ``base + amplitude`` along
    each direction, with arms whose angular half-width at half height is ``acos(0.5 **
    (1 / power))`` (15 degrees for power 20)."""
    sphere = _sphere()
    u = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    arms = np.clip(u @ np.asarray(directions, dtype=np.float64).T, 0.0, None) ** power
    radius = base + (arms * amplitude).sum(axis=1)
    return sphere.with_vertices(u * radius[:, None])


def _star(arms: int = 5) -> Mesh:
    angle = 2 * np.pi * np.arange(arms) / arms
    return _radial(np.column_stack([np.cos(angle), np.sin(angle), np.zeros(arms)]))


def _voxels(cells: list[tuple[int, int, int]]) -> Mesh:
    """The closed surface of a union of unit cubes (face-connected, no edge-only contacts)."""
    filled = set(cells)
    corners: dict[tuple[int, int, int], int] = {}
    faces = []
    for cell in cells:
        for a in range(3):
            b, c = (a + 1) % 3, (a + 2) % 3  # e_b x e_c = e_a
            for sign in (1, -1):
                step = [0, 0, 0]
                step[a] = sign
                if tuple(np.add(cell, step)) in filled:
                    continue
                quad = []
                for db, dc in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = list(cell)
                    p[a] += 1 if sign > 0 else 0
                    p[b] += db
                    p[c] += dc
                    quad.append(corners.setdefault(tuple(p), len(corners)))
                if sign < 0:
                    quad.reverse()
                faces += [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]]
    vertices = np.array(sorted(corners, key=corners.__getitem__), dtype=np.float64)
    return Mesh(vertices, np.array(faces, dtype=np.int64))


def test_sphere_is_convex_boxed_by_a_cube_and_has_no_lobes():
    f = measure(_sphere())
    assert f["convexity"] == pytest.approx(1.0, abs=1e-9)
    assert f["obb_elongation"] == pytest.approx(1.0, abs=OBB_TOLERANCE)
    assert f["lobes"] == 0


def test_prolate_ellipsoid_has_a_three_to_one_box_and_two_lobes():
    f = measure(_scaled(_sphere(), np.array([3.0, 1.0, 1.0])))
    assert f["convexity"] == pytest.approx(1.0, abs=1e-9)
    assert f["obb_elongation"] == pytest.approx(3.0, rel=OBB_TOLERANCE)
    assert f["lobes"] == 2
    turned = Rotation.from_euler("xyz", [0.4, 0.9, -0.2]).as_matrix()
    sides = oriented_box(_scaled(_sphere(), np.array([3.0, 2.0, 1.0])).vertices @ turned.T)
    assert sides == pytest.approx([6.0, 4.0, 2.0], rel=OBB_TOLERANCE)


def test_five_armed_star_has_five_lobes_and_is_far_from_convex():
    f = measure(_star(5))
    assert f["lobes"] == 5
    assert f["convexity"] < 0.6
    assert f["compactness"] < 0.7
    # Arms of radius 3 in a plane, 72 degrees apart, on a unit core: the box is the star's
    # outline in the plane (about 5.9 by 5.6) over the core's thickness (about 2).
    assert 2.5 < f["obb_elongation"] < 3.1


def test_six_armed_cross_has_six_lobes_but_a_cubic_box():
    f = measure(_radial(np.vstack([np.eye(3), -np.eye(3)])))
    assert f["lobes"] == 6
    assert f["obb_elongation"] == pytest.approx(1.0, abs=0.1)
    assert f["convexity"] < 0.4


def test_cube_is_convex_and_its_box_is_itself():
    cube = _mesh(trimesh.creation.box(extents=(2.0, 2.0, 2.0)))
    turn = Rotation.from_euler("xyz", [0.3, -1.1, 2.0]).as_matrix()
    for mesh in (cube, cube.with_vertices(cube.vertices @ turn.T)):
        f = measure(mesh)
        assert f["convexity"] == pytest.approx(1.0, abs=1e-12)
        assert f["obb_elongation"] == pytest.approx(1.0, abs=1e-6)
    assert oriented_box(cube.vertices) == pytest.approx([2.0, 2.0, 2.0])


def test_l_of_three_cubes_fills_six_sevenths_of_its_hull():
    ell = _voxels([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    f = measure(ell)
    assert f["volume"] == pytest.approx(3.0)
    # The hull is the L's outline with its notch cut straight (area 3.5), one unit deep.
    assert f["convexity"] == pytest.approx(3.0 / 3.5, abs=1e-12)
    assert f["obb_elongation"] == pytest.approx(2.0, rel=1e-6)  # a 2 x 2 x 1 box


def _dumbbell(neck: float = 0.3) -> Mesh:
    """Two unit balls centred at x = -2 and 2, joined by a neck of radius ``neck``: the unit
    sphere stretched along x to [-3, 3] and each circle of latitude scaled to the profile."""
    sphere = _sphere()
    x, rest = sphere.vertices[:, 0], sphere.vertices[:, 1:]
    along = 3.0 * x
    ball = np.sqrt(np.clip(1.0 - (np.abs(along) - 2.0) ** 2, 0.0, None))
    profile = np.where(np.abs(along) < 2.0, np.maximum(ball, neck), ball)
    circle = np.sqrt(np.clip(1.0 - x ** 2, 1e-300, None))
    return sphere.with_vertices(np.column_stack([along, rest * (profile / circle)[:, None]]))


def test_dumbbell_is_clearly_not_convex_and_has_two_lobes():
    f = measure(_dumbbell())
    # Its hull is about a capsule: a unit ball plus a cylinder of radius 1 and length 4.
    hull = 4 / 3 * np.pi + 4 * np.pi
    assert f["convexity"] == pytest.approx(f["volume"] / hull, rel=0.02)
    assert f["convexity"] < 0.6
    assert f["lobes"] == 2
    assert f["obb_elongation"] == pytest.approx(3.0, rel=OBB_TOLERANCE)


def test_prominence_is_the_drop_to_a_higher_peak():
    # Arms of heights 2 and 0.5 above a unit core: each arm's prominence is its height,
    # the highest's its drop to the lowest vertex (the core, at 1).
    directions = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    mesh = _radial(directions, amplitude=np.array([2.0, 1.0, 0.5]))
    radius = np.linalg.norm(mesh.vertices, axis=1)
    peaks, prominence = peak_prominences(radius, mesh.faces)
    tall = prominence > 0.01
    assert np.sort(prominence[tall]) == pytest.approx([0.5, 1.0, 2.0], abs=0.01)
    tips = mesh.vertices[peaks[tall]] / radius[peaks[tall], None]
    assert tips[np.argsort(-prominence[tall])] == pytest.approx(directions, abs=0.05)
    assert list(peaks) == sorted(peaks, key=lambda p: -radius[p])  # highest first
    # A lobe must stand LOBE_PROMINENCE equivalent radii (here about 0.14) above its valley.
    f = measure(mesh)
    assert LOBE_PROMINENCE * f["size"] / 2 < 0.5 and f["lobes"] == 3
    low = measure(_radial(directions, amplitude=np.array([2.0, 1.0, 0.1])))
    assert LOBE_PROMINENCE * low["size"] / 2 > 0.1 and low["lobes"] == 2


def test_prominence_ignores_unused_vertices_and_plateaus():
    sphere = _sphere()
    spare = Mesh(np.vstack([sphere.vertices, [[10.0, 0, 0]]]), sphere.faces)
    peaks, prominence = peak_prominences(np.linalg.norm(spare.vertices, axis=1), spare.faces)
    assert len(spare.vertices) - 1 not in peaks
    assert prominence.max() < 1e-9  # the sphere: all peaks are flat
    flat = peak_prominences(np.ones(len(sphere.vertices)), sphere.faces)
    assert 0 in flat[0] and np.all(flat[1] == 0.0)  # ties go by index; none stands out
    assert measure(spare)["lobes"] == 0
