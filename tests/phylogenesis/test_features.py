"""Shape features against shapes whose values are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.phylogenesis.features import FEATURES, mean_curvature, measure, principal_axes, table

DIMENSIONLESS = ("elongation", "flatness", "compactness", "curvature_mean", "curvature_std",
                 "curvature_abs")


def _mesh(tm: trimesh.Trimesh) -> Mesh:
    return Mesh(tm.vertices, tm.faces)


def _sphere(radius: float = 1.0) -> Mesh:
    return _mesh(trimesh.creation.icosphere(subdivisions=4, radius=radius))


def _scaled(mesh: Mesh, factor: np.ndarray | float) -> Mesh:
    return mesh.with_vertices(mesh.vertices * factor)


def test_feature_names_and_order():
    assert FEATURES == ("volume", "size", "extent", "elongation", "flatness", "area",
                        "compactness", "curvature_mean", "curvature_std", "curvature_abs")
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
        assert b[name] == pytest.approx(a[name], rel=1e-7, abs=1e-9), name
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
