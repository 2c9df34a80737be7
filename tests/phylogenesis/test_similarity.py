"""Shape distances, clustering, category distance and the check against the true genealogy."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.cluster.hierarchy import cophenet, fcluster, linkage
from scipy.linalg import orthogonal_procrustes
from scipy.spatial.distance import squareform
from scipy.spatial.transform import Rotation

from toolkit.errors import InputError
from toolkit.mesh import Mesh, icosahedron
from toolkit.phylogenesis.similarity import (
    category_distance,
    cluster,
    descriptor,
    descriptor_distance,
    distance_matrix,
    genealogy_correlation,
    mean_between,
    mean_within,
    plot_dendrogram,
    procrustes_distance,
    tree_distances,
)


def icosphere(subdivisions: int = 3) -> Mesh:
    sphere = trimesh.creation.icosphere(subdivisions)
    return Mesh(np.array(sphere.vertices), np.array(sphere.faces))


SPHERE = icosphere(3)
NORMALS = SPHERE.vertices / np.linalg.norm(SPHERE.vertices, axis=1, keepdims=True)


def moved(mesh: Mesh, seed: int, scale: float = 1.0) -> Mesh:
    """A rigidly moved (and optionally scaled) copy: random proper rotation and translation."""
    rotation = Rotation.random(random_state=seed).as_matrix()
    shift = np.random.default_rng(seed).normal(size=3) * 5.0
    return mesh.with_vertices(scale * mesh.vertices @ rotation.T + shift)


def bumps(rng: np.random.Generator, amplitude: float, count: int, width: float) -> np.ndarray:
    """(n, 3) smooth random displacement of SPHERE's vertices: Gaussian bumps along the normal."""
    centres = rng.normal(size=(count, 3))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    weights = np.exp(-np.sum((NORMALS[:, None] - centres[None]) ** 2, axis=-1) / (2 * width**2))
    return (weights @ rng.normal(size=count) * amplitude)[:, None] * NORMALS


# -- Procrustes ------------------------------------------------------------------------------


def test_procrustes_is_zero_for_a_rigidly_moved_copy():
    deformed = SPHERE.with_vertices(SPHERE.vertices + bumps(np.random.default_rng(1), 0.2, 5, 0.6))
    for seed in range(3):
        assert procrustes_distance(deformed, moved(deformed, seed)) < 1e-12


def test_procrustes_is_positive_for_deformed_copies_and_symmetric():
    rng = np.random.default_rng(2)
    a = SPHERE.with_vertices(SPHERE.vertices + bumps(rng, 0.05, 10, 0.5))
    b = moved(a.with_vertices(a.vertices + bumps(rng, 0.05, 10, 0.5)), 7)
    d = procrustes_distance(a, b)
    assert d > 0.005
    assert procrustes_distance(b, a) == pytest.approx(d, rel=1e-12)
    # Bigger deformations are farther away.
    c = a.with_vertices(a.vertices + 4 * bumps(np.random.default_rng(3), 0.05, 10, 0.5))
    assert procrustes_distance(a, c) > procrustes_distance(a, a.with_vertices(
        a.vertices + bumps(np.random.default_rng(3), 0.05, 10, 0.5)))


def test_procrustes_finds_the_best_rotation():
    rng = np.random.default_rng(4)
    a = SPHERE.with_vertices(SPHERE.vertices * [1.0, 1.3, 0.8] + bumps(rng, 0.05, 10, 0.5))
    b = moved(a.with_vertices(a.vertices + bumps(rng, 0.05, 10, 0.5)), 11)
    d = procrustes_distance(a, b)
    x = a.vertices - a.vertices.mean(axis=0)
    y = b.vertices - b.vertices.mean(axis=0)
    # SciPy's orthogonal Procrustes (reflections allowed) agrees where the best is a rotation...
    r, _ = orthogonal_procrustes(x, y)
    assert np.linalg.det(r) > 0
    assert d == pytest.approx(np.sqrt(np.mean(np.sum((x @ r - y) ** 2, axis=1))), rel=1e-9)
    # ...and no random rotation does better.
    for rotation in Rotation.random(200, random_state=5).as_matrix():
        assert np.sqrt(np.mean(np.sum((x @ rotation.T - y) ** 2, axis=1))) >= d


def test_procrustes_never_reflects():
    chiral = SPHERE.with_vertices(SPHERE.vertices * [1.0, 1.5, 0.7]
                                  + bumps(np.random.default_rng(6), 0.3, 4, 0.5))
    mirror = chiral.with_vertices(chiral.vertices * [-1.0, 1.0, 1.0])
    assert procrustes_distance(chiral, mirror) > 0.01


def test_procrustes_scale_option():
    a = SPHERE.with_vertices(SPHERE.vertices + bumps(np.random.default_rng(8), 0.1, 6, 0.5))
    big = moved(a, 3, scale=2.0)
    assert procrustes_distance(a, big, scale=True) < 1e-12
    # Without scaling, a copy twice the size about the centroid is one RMS radius away.
    x = a.vertices - a.vertices.mean(axis=0)
    radius = np.sqrt(np.mean(np.sum(x**2, axis=1)))
    assert procrustes_distance(a, big) == pytest.approx(radius, rel=1e-9)
    # Scaled distances are in units of the RMS radius, so scaling both meshes leaves them.
    b = a.with_vertices(a.vertices + bumps(np.random.default_rng(9), 0.1, 6, 0.5))
    assert procrustes_distance(moved(a, 1, 3.0), moved(b, 2, 3.0), scale=True) == pytest.approx(
        procrustes_distance(a, b, scale=True), rel=1e-9)


def test_procrustes_rejects_meshes_that_do_not_correspond():
    with pytest.raises(InputError, match="expected meshes with the same faces"):
        procrustes_distance(SPHERE, icosphere(2))
    flipped = Mesh(SPHERE.vertices, SPHERE.faces[:, ::-1])
    with pytest.raises(InputError, match="different faces"):
        procrustes_distance(SPHERE, flipped)
    point = SPHERE.with_vertices(np.zeros_like(SPHERE.vertices))
    with pytest.raises(InputError, match="one point"):
        procrustes_distance(SPHERE, point, scale=True)


# -- D2 descriptor ---------------------------------------------------------------------------


def test_descriptor_is_a_normalised_histogram():
    d = descriptor(SPHERE, bins=24)
    assert d.shape == (24,) and d.dtype == np.float64
    assert np.all(d >= 0) and d.sum() == pytest.approx(1.0)
    # A sphere's chord-length density rises linearly up to the diameter, 1.5 mean chords
    # (2 / (4/3)); only sampling error in the mean lets a few spill past 1.5.
    centres = (np.arange(24) + 0.5) * 3.0 / 24
    assert d[centres > 1.65].sum() == 0 and d[centres > 1.5].sum() < 0.02
    assert np.argmax(d) == np.flatnonzero(centres < 1.5)[-1]


def test_descriptor_is_deterministic_and_uses_no_global_state():
    # The legacy global generator is read on purpose: descriptor() must leave it alone.
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    assert np.array_equal(descriptor(SPHERE), descriptor(SPHERE, rng=0))
    assert np.array_equal(descriptor(SPHERE, rng=5), descriptor(SPHERE, rng=5))
    assert not np.array_equal(descriptor(SPHERE, rng=5), descriptor(SPHERE, rng=6))
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    assert np.array_equal(descriptor(SPHERE, rng=g1), descriptor(SPHERE, rng=g2))
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002


def test_descriptor_is_invariant_and_discriminating():
    ellipsoid = SPHERE.with_vertices(SPHERE.vertices * [1.0, 1.0, 3.0])
    box = Mesh(np.array(trimesh.creation.box().vertices), np.array(trimesh.creation.box().faces))
    shapes = {"sphere": SPHERE, "ellipsoid": ellipsoid, "box": box}
    # Same seed: a moved, scaled copy draws the same points, so only rounding differs.
    for mesh in shapes.values():
        assert descriptor_distance(descriptor(mesh), descriptor(moved(mesh, 1, 2.5))) < 0.01
    # Other seeds: what is left is sampling noise, well below the distance between shapes.
    noise = [descriptor_distance(descriptor(mesh, rng=0), descriptor(moved(mesh, s, 0.3), rng=s))
             for mesh in shapes.values() for s in (1, 2, 3)]
    assert max(noise) < 0.15  # about 0.08 on average with the default 4096 point pairs
    names = list(shapes)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            between = descriptor_distance(descriptor(shapes[a]), descriptor(shapes[b]))
            assert between > 0.2 and between > 2.5 * np.mean(noise)


def test_descriptor_errors():
    with pytest.raises(InputError, match="expected two"):
        descriptor_distance(np.zeros(3), np.zeros(4))
    with pytest.raises(InputError, match="no surface area"):
        descriptor(SPHERE.with_vertices(np.zeros_like(SPHERE.vertices)))
    with pytest.raises(InputError, match=">= 1"):
        descriptor(SPHERE, samples=0)


# -- distance matrices -----------------------------------------------------------------------


def test_distance_matrix_auto_uses_procrustes_for_corresponding_meshes():
    rng = np.random.default_rng(10)
    meshes = [moved(SPHERE.with_vertices(SPHERE.vertices + bumps(rng, 0.1, 8, 0.5)), s)
              for s in range(5)]
    d = distance_matrix(meshes)
    assert d.shape == (5, 5)
    assert np.array_equal(d, d.T) and np.all(np.diag(d) == 0)
    for i in range(5):
        for j in range(5):
            if i != j:
                assert d[i, j] == pytest.approx(procrustes_distance(meshes[i], meshes[j]),
                                                rel=1e-12)
    assert np.array_equal(d, distance_matrix(meshes, "procrustes"))
    assert np.allclose(distance_matrix(meshes, scale=True)[0, 1],
                       procrustes_distance(meshes[0], meshes[1], scale=True))
    assert not np.allclose(d, distance_matrix(meshes, "descriptor"))


def test_distance_matrix_auto_uses_descriptors_otherwise():
    meshes = [SPHERE, icosphere(2), icosahedron(), moved(SPHERE, 4, 2.0)]
    d = distance_matrix(meshes, rng=7)
    assert np.array_equal(d, distance_matrix(meshes, "descriptor", rng=7))
    assert np.array_equal(d, d.T) and np.all(np.diag(d) == 0)
    expected = descriptor_distance(descriptor(meshes[1], rng=7), descriptor(meshes[2], rng=7))
    assert d[1, 2] == pytest.approx(expected)
    # Same seed for every mesh: the moved copy of the sphere is almost exactly the sphere.
    assert d[0, 3] < 0.01 < d[0, 2]
    with pytest.raises(InputError, match="meshes 0 and 1 do not correspond"):
        distance_matrix(meshes, "procrustes")
    with pytest.raises(InputError, match="expected one of"):
        distance_matrix(meshes, "hausdorff")


# -- categories and clustering ---------------------------------------------------------------


def categories() -> tuple[list[Mesh], list[int], list[int]]:
    """Two base shapes (different low-frequency bumps) with 10 small random variants each."""
    x, y, z = NORMALS.T
    bases = [SPHERE.vertices * (1 + 0.25 * (x**2 - y**2))[:, None],
             SPHERE.vertices * (1 + 0.25 * z * x)[:, None]]
    rng = np.random.default_rng(12)
    meshes = [moved(SPHERE.with_vertices(base + bumps(rng, 0.02, 30, 0.3)), seed=100 + 10 * c + i)
              for c, base in enumerate(bases) for i in range(10)]
    return meshes, list(range(10)), list(range(10, 20))


def test_clustering_separates_two_categories():
    meshes, a, b = categories()
    d = distance_matrix(meshes)
    z = cluster(d)
    assert z.shape == (19, 4)
    labels = fcluster(z, 2, criterion="maxclust")
    assert len(set(labels[a])) == 1 and len(set(labels[b])) == 1 and labels[0] != labels[10]
    between = category_distance(z, a, b)
    assert between == pytest.approx(z[-1, 2])  # the two categories meet at the root
    assert between > 2 * max(category_distance(z, a, a), category_distance(z, b, b))
    assert mean_within(d, a) < mean_between(d, a, b) / 2
    assert mean_within(d, b) < mean_between(d, a, b) / 2
    # A shuffled split is not a category: its members merge only at the root.
    assert category_distance(z, [0, 10, 1, 11], [0, 10, 1, 11]) == pytest.approx(between)


def test_category_distance_on_a_known_dendrogram():
    points = np.array([[0.0], [1.0], [5.0], [6.0], [20.0]])
    z = cluster(np.abs(points - points.T), "single")
    assert category_distance(z, [0], [1]) == pytest.approx(1.0)
    assert category_distance(z, [2], [3]) == pytest.approx(1.0)
    assert category_distance(z, [0, 1], [2, 3]) == pytest.approx(4.0)
    assert category_distance(z, [1], [3]) == pytest.approx(4.0)
    assert category_distance(z, [0], [4]) == pytest.approx(14.0)
    assert category_distance(z, [2], [2]) == 0.0
    with pytest.raises(InputError, match=r"expected indices in \[0, 4\]"):
        category_distance(z, [0], [5])
    with pytest.raises(InputError, match="non-empty"):
        category_distance(z, [], [1])


def test_category_distance_is_the_largest_cophenetic_distance():
    rng = np.random.default_rng(13)
    points = rng.normal(size=(25, 4))
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    z = cluster(d, "average")
    assert np.allclose(z, linkage(squareform(d, checks=False), "average"))
    coph = squareform(cophenet(z))
    for _ in range(20):
        a = rng.choice(25, size=rng.integers(1, 6), replace=False)
        b = rng.choice(25, size=rng.integers(1, 6), replace=False)
        union = np.union1d(a, b)
        assert category_distance(z, a, b) == pytest.approx(coph[np.ix_(union, union)].max())


def test_means_over_pairs():
    d = np.array([[0.0, 1.0, 4.0, 5.0],
                  [1.0, 0.0, 6.0, 7.0],
                  [4.0, 6.0, 0.0, 2.0],
                  [5.0, 7.0, 2.0, 0.0]])
    assert mean_within(d, [0, 1]) == pytest.approx(1.0)
    assert mean_within(d, [0, 1, 2]) == pytest.approx((1 + 4 + 6) / 3)
    assert mean_between(d, [0, 1], [2, 3]) == pytest.approx((4 + 5 + 6 + 7) / 4)
    with pytest.raises(InputError, match="at least two"):
        mean_within(d, [2])


def test_cluster_rejects_bad_matrices():
    with pytest.raises(InputError, match="symmetric"):
        cluster(np.array([[0.0, 1.0], [2.0, 0.0]]))
    with pytest.raises(InputError, match="k >= 2"):
        cluster(np.zeros((1, 1)))
    with pytest.raises(InputError, match="NaN"):
        cluster(np.array([[0.0, np.nan], [np.nan, 0.0]]))
    with pytest.raises(InputError, match="linkage method"):
        cluster(np.array([[0.0, 1.0], [1.0, 0.0]]), "upgma")


# -- the true genealogy ----------------------------------------------------------------------


def test_tree_distances_on_a_known_tree():
    #      0          5
    #     / \         |
    #    1   2        6
    #   / \
    #  3   4          (roots 0 and 5 are joined through a virtual root: 2 edges apart)
    parents = [None, 0, 0, 1, 1, None, 5]
    expected = np.array([
        [0, 1, 1, 2, 2, 2, 3],
        [1, 0, 2, 1, 1, 3, 4],
        [1, 2, 0, 3, 3, 3, 4],
        [2, 1, 3, 0, 2, 4, 5],
        [2, 1, 3, 2, 0, 4, 5],
        [2, 3, 3, 4, 4, 0, 1],
        [3, 4, 4, 5, 5, 1, 0],
    ])
    assert np.array_equal(tree_distances(parents), expected)
    # The order of specimens does not matter (children may come before their parents).
    order = [3, 6, 0, 4, 2, 5, 1]
    where = {old: new for new, old in enumerate(order)}
    shuffled = [None if parents[old] is None else where[parents[old]] for old in order]
    assert np.array_equal(tree_distances(shuffled), expected[np.ix_(order, order)])


@pytest.mark.parametrize(
    ("parents", "message"),
    [([None, 2, 1], "cycle"), ([None, 3], r"expected None \(a root\)"), ([0], "another"),
     ([None, 0.5], "another")],
)
def test_tree_distances_rejects_bad_trees(parents, message):
    with pytest.raises(InputError, match=message):
        tree_distances(parents)


def lineage(seed: int, generations: int = 5) -> tuple[list[int | None], list[Mesh]]:
    """A binary family tree: every child is its parent plus a small random displacement field."""
    rng = np.random.default_rng(seed)
    parents: list[int | None] = [None]
    vertices = [SPHERE.vertices]
    for _ in range(generations):
        for p in [i for i in range(len(parents)) if i not in parents]:
            for _child in range(2):
                parents.append(p)
                vertices.append(vertices[p] + bumps(rng, 0.02, 60, 0.25))
    return parents, [SPHERE.with_vertices(v) for v in vertices]


def test_clustering_recovers_the_genealogy():
    parents, meshes = lineage(14)
    # The last generation: the specimens an experiment shows.
    leaves = [i for i in range(len(parents)) if i not in parents]
    assert len(leaves) == 32
    tree = tree_distances(parents)[np.ix_(leaves, leaves)]
    z = cluster(distance_matrix([meshes[i] for i in leaves]))
    assert genealogy_correlation(z, tree) > 0.7
    perm = np.random.default_rng(15).permutation(len(leaves))
    assert abs(genealogy_correlation(z, tree[np.ix_(perm, perm)])) < 0.3


def test_genealogy_correlation_errors():
    z = cluster(np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 2.0], [2.0, 2.0, 0.0]]))
    with pytest.raises(InputError, match=r"expected \(3, 3\)"):
        genealogy_correlation(z, tree_distances([None, 0]))
    with pytest.raises(InputError, match="all equal"):
        genealogy_correlation(z, 1 - np.eye(3, dtype=int))


# -- picture ---------------------------------------------------------------------------------


def test_plot_dendrogram_writes_a_png(tmp_path):
    meshes, a, b = categories()
    z = cluster(distance_matrix(meshes))
    labels = [f"K{i}" for i in a] + [f"L{i - 10}" for i in b]
    names = ["K"] * 10 + ["L"] * 10
    out = plot_dendrogram(z, labels, names, tmp_path / "tree.png", title="two categories")
    assert out == tmp_path / "tree.png"
    with Image.open(out) as image:
        assert image.format == "PNG" and image.width > 600 and image.height > 400
        pixels = np.asarray(image.convert("RGB")).reshape(-1, 3).astype(int)
    # The category colours (tab10 blue and orange) are really drawn.
    assert np.any(np.all(np.abs(pixels - [31, 119, 180]) < 10, axis=1))
    assert np.any(np.all(np.abs(pixels - [255, 127, 14]) < 10, axis=1))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tree.png"]  # no partial file left
    with pytest.raises(InputError, match="one of each per leaf"):
        plot_dendrogram(z, labels[:-1], names, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()
