"""Principal-component shape spaces: the paper's Protocol 4 against scikit-learn's PCA."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.shapespace.pca import FIGURE6_WEIGHTS, ShapeSpace, fit

N_OBJECTS = 40


def bumpy_spheres(count: int, seed: int = 0, subdivisions: int = 3) -> list[Mesh]:
    """Corresponding meshes: one icosphere, each copy pushed out by random smooth bumps."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    base = np.asarray(sphere.vertices, dtype=np.float64)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    meshes = []
    for _ in range(count):
        centres = rng.normal(size=(4, 3))
        centres /= np.linalg.norm(centres, axis=1, keepdims=True)
        heights = rng.uniform(-0.3, 0.3, size=4)
        widths = rng.uniform(0.2, 0.6, size=4)
        d2 = ((base[:, None, :] - centres[None]) ** 2).sum(axis=2)
        radius = 1.0 + (heights * np.exp(-d2 / (2 * widths**2))).sum(axis=1)
        meshes.append(Mesh(base * radius[:, None], faces))
    return meshes


@pytest.fixture(scope="module")
def meshes() -> list[Mesh]:
    return bumpy_spheres(N_OBJECTS)


@pytest.fixture(scope="module")
def space(meshes: list[Mesh]) -> ShapeSpace:
    return fit(meshes)


@pytest.fixture(scope="module")
def sd_space(meshes: list[Mesh]) -> ShapeSpace:
    return fit(meshes, scale="sd")


def data_matrix(meshes: list[Mesh]) -> np.ndarray:
    return np.stack([m.vertices.reshape(-1) for m in meshes])


# -- the components -------------------------------------------------------------------------


def test_n_objects_give_n_minus_one_components(space: ShapeSpace, meshes: list[Mesh]) -> None:
    assert space.components.shape == (N_OBJECTS - 1, 3 * len(meshes[0].vertices))
    assert space.eigenvalues.shape == (N_OBJECTS - 1,)
    assert len(fit(meshes[:5])) == 4
    assert len(fit(meshes[:2])) == 1


def test_rank_deficient_set_drops_zero_components(meshes: list[Mesh]) -> None:
    # Repeating objects adds no new directions: still 4 components for 5 distinct shapes.
    assert len(fit(meshes[:5] * 3)) == 4


def test_eigenvalues_decrease_and_explained_variance_sums_to_one(space: ShapeSpace) -> None:
    assert np.all(np.diff(space.eigenvalues) <= 0)
    assert np.all(space.eigenvalues > 0)
    assert space.explained_variance_ratio.sum() == pytest.approx(1.0, abs=1e-12)


def test_components_orthonormal(space: ShapeSpace) -> None:
    gram = space.components @ space.components.T
    np.testing.assert_allclose(gram, np.eye(len(space)), atol=1e-10)


def test_sign_convention_largest_entry_positive(space: ShapeSpace) -> None:
    c = space.components
    assert np.all(c[np.arange(len(c)), np.abs(c).argmax(axis=1)] > 0)


def test_eigenvalues_are_sample_variances_of_projections(space: ShapeSpace,
                                                         meshes: list[Mesh]) -> None:
    scores = (data_matrix(meshes) - space.mean.reshape(-1)) @ space.components.T
    np.testing.assert_allclose(scores.var(axis=0, ddof=1), space.eigenvalues, rtol=1e-9)


def test_mean_and_mean_normals(space: ShapeSpace, meshes: list[Mesh]) -> None:
    np.testing.assert_allclose(space.mean, np.mean([m.vertices for m in meshes], axis=0),
                               atol=1e-12)
    normals = np.mean([m.vertex_normals for m in meshes], axis=0)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    np.testing.assert_allclose(space.mean_normals, normals, atol=1e-12)
    mean = space.mean_mesh()
    np.testing.assert_array_equal(mean.vertices, space.mean)
    np.testing.assert_array_equal(mean.faces, meshes[0].faces)


def test_matches_scikit_learn_up_to_sign(space: ShapeSpace, meshes: list[Mesh]) -> None:
    decomposition = pytest.importorskip("sklearn.decomposition")
    reference = decomposition.PCA(svd_solver="full").fit(data_matrix(meshes))
    k = len(space)
    np.testing.assert_allclose(space.eigenvalues, reference.explained_variance_[:k], rtol=1e-9)
    np.testing.assert_allclose(space.explained_variance_ratio,
                               reference.explained_variance_ratio_[:k], rtol=1e-9)
    np.testing.assert_allclose(space.mean.reshape(-1), reference.mean_, atol=1e-12)
    signs = np.sign(np.sum(space.components * reference.components_[:k], axis=1))
    np.testing.assert_allclose(space.components, signs[:, None] * reference.components_[:k],
                               atol=1e-8)


# -- shapes ---------------------------------------------------------------------------------


@pytest.mark.parametrize("scale", ["eigenvalue", "sd"])
def test_training_objects_reconstructed_exactly(meshes: list[Mesh], scale: str) -> None:
    space = fit(meshes, scale=scale)
    for mesh in meshes[:: 7]:
        weights = space.project(mesh)
        assert weights.shape == (len(space),)
        rebuilt = space.shape(weights)
        np.testing.assert_allclose(rebuilt.vertices, mesh.vertices, atol=1e-9, rtol=0)
        np.testing.assert_array_equal(rebuilt.faces, mesh.faces)


def test_eigenvalue_and_sd_scales_follow_the_documented_relation(
        space: ShapeSpace, sd_space: ShapeSpace) -> None:
    lam = space.eigenvalues
    paper = space.shape([0.0, 1.5])
    in_sd = sd_space.shape([0.0, 1.5])
    p1 = space.components[1].reshape(-1, 3)
    # The paper: A = mean + w * lambda * P; in standard deviations: A = mean + w * sqrt(lambda) P.
    np.testing.assert_allclose(paper.vertices, space.mean + 1.5 * lam[1] * p1, atol=1e-12)
    np.testing.assert_allclose(in_sd.vertices, space.mean + 1.5 * np.sqrt(lam[1]) * p1,
                               atol=1e-12)
    assert not np.allclose(paper.vertices, in_sd.vertices)
    # The same shape, one weight converted into the other.
    np.testing.assert_allclose(sd_space.shape([1.5 * np.sqrt(lam[0])]).vertices,
                               space.shape([1.5]).vertices, atol=1e-12)
    np.testing.assert_allclose(space.project(paper)[1], 1.5, atol=1e-9)
    np.testing.assert_allclose(sd_space.project(paper)[1], 1.5 * np.sqrt(lam[1]), atol=1e-9)


def test_shape_normals_come_from_the_mesh(space: ShapeSpace) -> None:
    mesh = space.shape([1.0, -1.0, 0.5])
    reference = mesh.to_trimesh().vertex_normals
    assert np.mean(np.sum(mesh.vertex_normals * reference, axis=1)) > 0.999
    np.testing.assert_array_equal(space.shape([]).vertices, space.mean)


def test_strip_is_figure_6(space: ShapeSpace) -> None:
    strip = space.strip(0)
    assert len(strip) == 21
    np.testing.assert_allclose(FIGURE6_WEIGHTS, np.arange(2.0, -2.0 - 1e-9, -0.2), atol=1e-12)
    weights = np.array([space.project(m) for m in strip])
    np.testing.assert_allclose(weights[:, 0], FIGURE6_WEIGHTS, atol=1e-9)
    np.testing.assert_allclose(weights[:, 1:], 0.0, atol=1e-9)
    np.testing.assert_array_equal(strip[10].vertices, space.mean)
    custom = space.strip(2, weights=[1.0, -1.0])
    np.testing.assert_allclose([space.project(m)[2] for m in custom], [1.0, -1.0], atol=1e-9)


def test_grid_shapes(space: ShapeSpace) -> None:
    rows, cols = [2.0, 0.0, -2.0], [1.0, 0.5, -0.5, -1.0]
    grid = space.grid([0, 1], [rows, cols])
    assert len(grid) == 3 and all(len(row) == 4 for row in grid)
    for j, row in enumerate(grid):
        for k, mesh in enumerate(row):
            w = space.project(mesh)
            np.testing.assert_allclose(w[:2], [rows[j], cols[k]], atol=1e-9)
            np.testing.assert_allclose(w[2:], 0.0, atol=1e-9)
    # Components in the other order, and three of them nest one level deeper.
    swapped = space.grid([1, 0], [cols, rows])
    np.testing.assert_allclose(swapped[2][1].vertices, grid[1][2].vertices, atol=1e-12)
    cube = space.grid([0, 1, 4], [[1.0], [0.0, 1.0], [-1.0, 0.0, 1.0]])
    assert isinstance(cube[0][1][2], Mesh)
    np.testing.assert_allclose(space.project(cube[0][1][2])[[0, 1, 4]], [1.0, 1.0, 1.0],
                               atol=1e-9)


# -- sampling -------------------------------------------------------------------------------


def test_sample_is_deterministic_with_a_seed(space: ShapeSpace) -> None:
    a = space.sample(5, rng=3)
    b = space.sample(5, rng=np.random.default_rng(3))
    c = space.sample(5, rng=4)
    assert len(a) == 5
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.vertices, y.vertices)
    assert not np.allclose(a[0].vertices, c[0].vertices)


def test_sample_leaves_global_random_state_alone(space: ShapeSpace) -> None:
    state = np.random.get_state()  # noqa: NPY002
    space.sample(3, rng=1)
    after = np.random.get_state()  # noqa: NPY002
    assert state[0] == after[0] and np.array_equal(state[1], after[1])


@pytest.mark.parametrize("scale", ["eigenvalue", "sd"])
def test_sample_spread_in_standard_deviations(meshes: list[Mesh], scale: str) -> None:
    space = fit(meshes, scale=scale)
    sd = np.sqrt(space.eigenvalues[:3])
    count = 2000
    normal = np.array([space.project(m) for m in
                       space.sample(count, rng=0, spread=0.5, components=3)])
    np.testing.assert_allclose(normal[:, 3:], 0.0, atol=1e-9)
    in_sd = normal[:, :3] * space.unit[:3] / sd  # weights back in standard deviations
    # 5 standard errors of a standard deviation estimate: sd / sqrt(2 N).
    np.testing.assert_allclose(in_sd.std(axis=0), 0.5, atol=5 * 0.5 / np.sqrt(2 * count))
    np.testing.assert_allclose(in_sd.mean(axis=0), 0.0, atol=5 * 0.5 / np.sqrt(count))
    uniform = np.array([space.project(m) for m in
                        space.sample(count, rng=0, distribution="uniform", spread=2.0,
                                     components=3)])
    in_sd = uniform[:, :3] * space.unit[:3] / sd
    assert np.all(np.abs(in_sd) <= 2.0 + 1e-9)
    assert np.all(np.abs(in_sd).max(axis=0) > 1.9)
    np.testing.assert_allclose(in_sd.std(axis=0), 2.0 / np.sqrt(3), rtol=0.08)


# -- files ----------------------------------------------------------------------------------


@pytest.mark.parametrize("scale", ["eigenvalue", "sd"])
def test_save_load_round_trip_exact(meshes: list[Mesh], tmp_path: Path, scale: str) -> None:
    space = fit(meshes, scale=scale)
    path = space.save(tmp_path / "space.npz")
    assert path == tmp_path / "space.npz"
    assert [p.name for p in tmp_path.iterdir()] == ["space.npz"]  # no temporary left behind
    loaded = ShapeSpace.load(path)
    assert loaded.scale == scale
    for name in ("faces", "mean", "mean_normals", "components", "eigenvalues"):
        original, copy = getattr(space, name), getattr(loaded, name)
        assert copy.dtype == original.dtype
        np.testing.assert_array_equal(copy, original)
    np.testing.assert_array_equal(loaded.shape([1.0, -2.0]).vertices,
                                  space.shape([1.0, -2.0]).vertices)


def test_arrays_are_read_only(space: ShapeSpace) -> None:
    with pytest.raises(ValueError):
        space.components[0, 0] = 1.0


# -- bad input ------------------------------------------------------------------------------


def test_non_corresponding_meshes_explain_how_to_get_corresponding_ones(
        meshes: list[Mesh]) -> None:
    other = bumpy_spheres(1, seed=9, subdivisions=2)[0]
    with pytest.raises(InputError, match=r"mesh 3 does not correspond to mesh 0 \(162 vert"):
        fit([*meshes[:3], other])
    shuffled = Mesh(meshes[1].vertices, meshes[1].faces[::-1])
    with pytest.raises(InputError, match=r"mesh 1 does not correspond.*division_until"):
        fit([meshes[0], shuffled])
    space = fit(meshes[:4])
    with pytest.raises(InputError, match="does not correspond"):
        space.project(other)


@pytest.mark.parametrize("count", [0, 1])
def test_too_few_meshes(meshes: list[Mesh], count: int) -> None:
    with pytest.raises(InputError, match="at least 2"):
        fit(meshes[:count])


def test_identical_meshes_and_unknown_scale(meshes: list[Mesh]) -> None:
    with pytest.raises(InputError, match="identical"):
        fit([meshes[0], meshes[0]])
    with pytest.raises(InputError, match="scale"):
        fit(meshes[:3], scale="variance")


@pytest.mark.parametrize("weights", [[np.nan], [1.0, np.inf], [[1.0, 2.0]], ["a"]])
def test_bad_weights(space: ShapeSpace, weights: list) -> None:
    with pytest.raises(InputError):
        space.shape(weights)


def test_too_many_weights(space: ShapeSpace) -> None:
    space.shape(np.ones(len(space)))
    with pytest.raises(InputError, match="only 39 components"):
        space.shape(np.ones(len(space) + 1))


def test_bad_components_and_sampling_arguments(space: ShapeSpace) -> None:
    with pytest.raises(InputError, match="out of range"):
        space.strip(len(space))
    with pytest.raises(InputError, match="NaN"):
        space.strip(0, weights=[np.nan])
    with pytest.raises(InputError, match="distinct"):
        space.grid([0, 0], [[1.0], [1.0]])
    with pytest.raises(InputError, match="weight lists"):
        space.grid([0, 1], [[1.0]])
    with pytest.raises(InputError, match="distribution"):
        space.sample(2, rng=0, distribution="cauchy")
    with pytest.raises(InputError, match="spread"):
        space.sample(2, rng=0, spread=float("nan"))
    with pytest.raises(InputError, match="components"):
        space.sample(2, rng=0, components=len(space) + 1)


def test_missing_and_corrupt_files(space: ShapeSpace, tmp_path: Path) -> None:
    missing = tmp_path / "nothing.npz"
    with pytest.raises(InputError, match=r"nothing\.npz"):
        ShapeSpace.load(missing)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(InputError, match=r"garbage\.npz"):
        ShapeSpace.load(garbage)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(space.save(tmp_path / "whole.npz").read_bytes()[:5000])
    with pytest.raises(InputError, match=r"truncated\.npz"):
        ShapeSpace.load(truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, mean=np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"foreign\.npz"):
        ShapeSpace.load(foreign)
    with pytest.raises(InputError, match="does not exist"):
        space.save(tmp_path / "no-folder" / "space.npz")


# -- generalised Procrustes alignment (issue 15) -------------------------------------------


def _posed(meshes: list[Mesh], seed: int) -> list[Mesh]:
    """``meshes``, each moved, turned and resized at random (pose and size, not shape)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    out = []
    for m in meshes:
        turn = Rotation.random(random_state=rng).as_matrix()
        size = rng.uniform(0.5, 2.0)
        out.append(Mesh(size * m.vertices @ turn.T + rng.normal(scale=3.0, size=3), m.faces))
    return out


def test_alignment_undoes_pose_and_size_exactly() -> None:
    from toolkit.shapespace.pca import procrustes_align

    shape = bumpy_spheres(1)[0]
    copies = _posed([shape] * 6, seed=1)
    aligned, sizes = procrustes_align(np.stack([m.vertices for m in copies]))
    assert np.allclose(aligned, aligned[0], atol=1e-9)
    centred = shape.vertices - shape.vertices.mean(axis=0)
    unit = np.sqrt((centred**2).sum())
    assert np.allclose(np.sort(sizes), np.sort([np.sqrt(((m.vertices - m.vertices.mean(0))**2)
                                                        .sum()) for m in copies]))
    # The aligned set is the shape itself, turned: same distances between all its points.
    assert np.allclose(np.linalg.norm(aligned[0][0] - aligned[0][1:], axis=1),
                       np.linalg.norm(centred[0] - centred[1:], axis=1) * sizes.mean() / unit)
    with pytest.raises(InputError, match="mesh 1 has no extent"):
        procrustes_align(np.stack([shape.vertices, np.zeros_like(shape.vertices)]))


def test_an_aligned_space_sees_shape_not_pose_or_size(meshes: list[Mesh]) -> None:
    posed = _posed(meshes, seed=2)
    plain, aligned = fit(posed), fit(posed, align=True)
    shapes = fit(meshes, align=True)
    # Unaligned, pose and size swamp the shape differences; aligned, the space is that of
    # the shapes themselves (the same variances, to the precision of the alignment).
    assert plain.eigenvalues[0] > 100 * shapes.eigenvalues[0]
    assert np.allclose(aligned.explained_variance_ratio[:5],
                       shapes.explained_variance_ratio[:5], atol=0.02)
