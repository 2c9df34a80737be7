import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.meshcheck import check
from toolkit.phylogenesis.selection import Target
from toolkit.shapespace.morph import interpolate, morph, points, region, schedule, series


def _pair() -> tuple[Mesh, Mesh]:
    s = trimesh.creation.icosphere(subdivisions=3)
    v = np.array(s.vertices)
    a = Mesh(v * (1 + 0.4 * np.exp(4 * (v[:, 0] - 1)))[:, None], s.faces)
    b = Mesh(v * (1 + 0.5 * np.exp(4 * (v[:, 1] - 1)))[:, None] * [1.0, 1.2, 0.9], s.faces)
    return a, b


def test_endpoints_reproduce_the_inputs_exactly_and_morphs_stay_closed():
    a, b = _pair()
    assert np.array_equal(morph(a, b, 0.0).vertices, a.vertices)
    assert np.array_equal(morph(a, b, 1.0).vertices, b.vertices)
    for t in np.linspace(0, 1, 9):
        m = morph(a, b, t)
        assert m.corresponds(a) and check(m).ok


def test_morph_is_linear_in_t_and_normals_are_interpolated():
    a, b = _pair()
    mid, normals = interpolate(a, b, 0.5)
    assert np.allclose(mid.vertices, (a.vertices + b.vertices) / 2)
    want = a.vertex_normals + b.vertex_normals
    assert np.allclose(normals, want / np.linalg.norm(want, axis=1, keepdims=True))
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_schedules():
    assert np.allclose(schedule(5), [0, 0.25, 0.5, 0.75, 1])
    ease = schedule(5, "ease-in-out")
    assert ease[0] == 0 and ease[-1] == 1 and ease[1] < 0.25 and ease[3] > 0.75
    assert schedule(3, "ease-in")[1] == pytest.approx(0.25)
    assert schedule(3, lambda u: np.sqrt(u))[1] == pytest.approx(np.sqrt(0.5))
    with pytest.raises(InputError, match="monotonically"):
        schedule(4, lambda u: np.sin(3 * u))
    with pytest.raises(InputError, match="unknown schedule 'bouncy'"):
        schedule(4, "bouncy")
    with pytest.raises(InputError, match="at least 2"):
        schedule(1)


def test_a_region_morphs_alone():
    a, b = _pair()
    w = region(a, a.vertices[np.argmax(a.vertices[:, 1])], radius=0.8)
    m = morph(a, b, w)
    far = w == 0
    assert far.sum() > len(w) / 3 and np.array_equal(m.vertices[far], a.vertices[far])
    full = w == 1
    assert full.any() and np.allclose(m.vertices[full], b.vertices[full])
    assert check(m).ok


def test_points_follow_a_target_distribution():
    t = points(40, Target(kind="bimodal"))
    assert len(t) == 40 and t.min() >= 0 and t.max() <= 1 and np.all(np.diff(t) >= 0)
    middle = np.mean((t > 1 / 3) & (t < 2 / 3))
    assert middle < 0.15  # few morphs halfway, many near the two ends
    assert np.allclose(points(11, Target(kind="uniform")), np.linspace(0.5 / 11, 1 - 0.5 / 11,
                                                                        11))
    assert len(series(*_pair(), t[:3])) == 3


def test_meshes_that_do_not_correspond_are_refused_with_a_way_out():
    a, _ = _pair()
    other = trimesh.creation.icosphere(subdivisions=2)
    with pytest.raises(InputError, match=r"642 and 162 vertices; grow both in one lineage"):
        morph(a, Mesh(other.vertices, other.faces), 0.5)
    flipped = Mesh(a.vertices, a.faces[:, ::-1])
    with pytest.raises(InputError, match="their faces differ"):
        morph(a, flipped, 0.5)
    with pytest.raises(InputError, match="per-vertex weights"):
        morph(a, a, np.ones(5))
