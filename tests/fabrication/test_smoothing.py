import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.fabrication.smoothing import smooth, taubin, umbrella
from toolkit.mesh import Mesh


def noisy_sphere(seed: int = 0, amplitude: float = 0.03) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    rng = np.random.default_rng(seed)
    radial = 1.0 + amplitude * rng.standard_normal(len(s.vertices))
    return Mesh(s.vertices * radial[:, None], s.faces)


def roughness(mesh: Mesh) -> float:
    """Mean distance of a vertex from the mean of its neighbours."""
    return float(np.linalg.norm(umbrella(mesh) @ mesh.vertices, axis=1).mean())


def test_umbrella_rows_sum_to_zero():
    lap = umbrella(noisy_sphere())
    assert np.allclose(np.asarray(lap.sum(axis=1)).ravel(), 0.0)


def test_smoothing_reduces_roughness_and_keeps_the_volume():
    mesh = noisy_sphere()
    out = smooth(mesh, 10, preserve_volume=True)
    assert roughness(out) < 0.3 * roughness(mesh)
    assert out.volume == pytest.approx(mesh.volume, rel=1e-3)
    assert np.array_equal(out.faces, mesh.faces) and out.corresponds(mesh)
    plain = smooth(mesh, 10, preserve_volume=False)
    assert plain.volume != pytest.approx(mesh.volume, rel=1e-3)  # the rescaling did that
    assert np.array_equal(smooth(mesh, 0).vertices, mesh.vertices)


def test_taubin_shrinks_much_less_than_plain_laplacian():
    mesh = noisy_sphere()
    taubin_loss = 1.0 - taubin(mesh, 10).volume / mesh.volume
    laplace_loss = 1.0 - taubin(mesh, 10, lam=0.5, mu=0.0).volume / mesh.volume
    assert laplace_loss > 0.02
    assert abs(taubin_loss) < 0.2 * laplace_loss


def test_bad_parameters_and_volumeless_meshes_are_input_errors():
    mesh = noisy_sphere()
    with pytest.raises(InputError, match="iterations"):
        taubin(mesh, -1)
    with pytest.raises(InputError, match="lambda"):
        taubin(mesh, 1, lam=0.0)
    with pytest.raises(InputError, match="mu"):
        taubin(mesh, 1, mu=0.5)
    inverted = Mesh(mesh.vertices, mesh.faces[:, ::-1])
    with pytest.raises(InputError, match="cannot keep the volume"):
        smooth(inverted, 3)
    assert smooth(inverted, 3, preserve_volume=False).corresponds(inverted)
