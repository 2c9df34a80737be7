"""scripts/figure4_numbers.py measures what it says: exact Hausdorff distances."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import trimesh

from toolkit.mesh import Mesh

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def numbers():
    spec = importlib.util.spec_from_file_location("figure4_numbers",
                                                  ROOT / "scripts" / "figure4_numbers.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_closest_points_on_triangles_are_exact(numbers):
    rng = np.random.default_rng(0)
    p, a, b, c = (rng.normal(size=(300, 3)) for _ in range(4))
    q = numbers.closest_on_triangles(p, a, b, c)
    u, v = np.meshgrid(np.linspace(0, 1, 121), np.linspace(0, 1, 121))
    inside = u + v <= 1
    u, v = u[inside], v[inside]
    for i in range(len(p)):
        dense = a[i] + u[:, None] * (b[i] - a[i]) + v[:, None] * (c[i] - a[i])
        best = np.linalg.norm(dense - p[i], axis=1).min()
        found = np.linalg.norm(q[i] - p[i])
        assert found <= best + 1e-12 and found >= best - 0.02  # never worse than sampling


def test_hausdorff_of_known_pairs(numbers):
    box = trimesh.creation.box().subdivide().subdivide()
    cube = Mesh(box.vertices, box.faces)
    assert numbers.hausdorff(cube, cube) == pytest.approx(0.0, abs=1e-12)
    moved = Mesh(np.asarray(box.vertices) + np.array([0.1, 0.0, 0.0]), box.faces)
    assert numbers.hausdorff(cube, moved) == pytest.approx(0.1, abs=1e-12)
    sphere = trimesh.creation.icosphere(subdivisions=4)
    small = Mesh(sphere.vertices, sphere.faces)
    big = Mesh(sphere.vertices * 1.1, sphere.faces)
    assert numbers.hausdorff(small, big) == pytest.approx(0.1, abs=1e-3)
    # A spike on one vertex: the distance is the spike's height, not a vertex-to-vertex one.
    v = np.array(sphere.vertices)
    v[0] *= 1.3
    assert numbers.hausdorff(small, Mesh(v, sphere.faces)) == pytest.approx(0.3, abs=1e-9)
