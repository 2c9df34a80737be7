import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import trimesh

from toolkit.mesh import Mesh
from toolkit.morphogenesis import Genotype, Source, Species, morphogens
from toolkit.morphogenesis.tissue import Tissue
from toolkit.morphogenesis.topology import Topology


def _sphere_tissue(subdivisions: int, concentration=None) -> tuple[Tissue, Topology]:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    t = Tissue.from_mesh(Mesh(s.vertices, s.faces), len(Genotype().species))
    if concentration is not None:
        t = t.with_(concentration=concentration(t))
    return t, Topology.of(t.faces, len(t.vertices))


def _areas(t: Tissue) -> np.ndarray:
    return t.mesh().face_areas


def test_diffusion_alone_conserves_the_total_amount_and_spreads_it():
    def spike(t):
        c = np.zeros((len(t.faces), len(Genotype().species)))
        c[0] = 10.0
        return c
    t, topo = _sphere_tissue(3, spike)
    g = Genotype(species=(Species(0.05, 0.01),) * len(Genotype().species), sources=())
    total = (_areas(t) * t.concentration[:, 0]).sum()
    after = morphogens.step(t, topo, g)
    # Decay 0.01 per cycle, backward Euler: the amount shrinks by 1 / (1 + 0.01), up to the
    # solver's tolerance (residual 1e-3 of the right-hand side).
    assert np.isclose((_areas(t) * after.concentration[:, 0]).sum(), total / 1.01, rtol=5e-3)
    assert after.concentration[0, 0] < 10.0 and np.count_nonzero(after.concentration[:, 0] >
                                                                 1e-6) > 10


def test_decay_without_sources_goes_to_zero():
    t, topo = _sphere_tissue(2, lambda t: np.ones((len(t.faces), len(Genotype().species))))
    g = Genotype(sources=())
    for _ in range(60):
        t = morphogens.step(t, topo, g)
    assert t.concentration.max() < 0.01


def test_steady_field_peaks_at_the_source_and_falls_with_distance():
    g = Genotype(sources=(Source(0, (1.0, 0.0, 0.0), 1.0), Source(1, (0.0, 0.0, 1.0), 1.0)))
    t, topo = _sphere_tissue(3)
    for _ in range(80):
        t = morphogens.step(t, topo, g)
    centres = t.mesh().face_centroids
    directions = centres / np.linalg.norm(centres, axis=1, keepdims=True)
    c0 = t.concentration[:, 0]
    assert directions[np.argmax(c0), 0] > np.cos(0.15)  # the peak is at the source
    angle = np.arccos(np.clip(directions[:, 0], -1, 1))
    near, mid, far = c0[angle < 0.3].mean(), c0[(angle > 0.8) & (angle < 1.0)].mean(), c0[
        angle > 2.5].mean()
    assert near > mid > far >= 0
    assert directions[np.argmax(t.concentration[:, 1]), 2] > np.cos(0.15)


def test_field_does_not_depend_on_how_finely_the_tissue_is_divided():
    g = Genotype(sources=(Source(0, (0.0, 0.0, 1.0), 1.0), Source(1, (0.0, 0.0, 1.0), 1.0)))
    peaks = []
    for subdivisions in (3, 4):
        t, topo = _sphere_tissue(subdivisions)
        for _ in range(80):
            t = morphogens.step(t, topo, g)
        centres = t.mesh().face_centroids
        pole = centres[:, 2] > 0.95
        peaks.append((_areas(t)[pole] * t.concentration[pole, 0]).sum() / _areas(t)[pole].sum())
    assert np.isclose(peaks[0], peaks[1], rtol=0.05)


def test_conjugate_gradient_matches_a_direct_solve():
    t, topo = _sphere_tissue(3)
    laplacian, diagonal = morphogens.flux_laplacian(t, topo)
    assert np.allclose(laplacian.diagonal(), diagonal)
    assert np.allclose(laplacian @ np.ones(len(t.faces)), 0.0)  # rows sum to zero
    assert abs(laplacian - laplacian.T).max() < 1e-12  # symmetric
    matrix = laplacian * 0.05 + sp.diags(_areas(t) * 1.1)
    rhs = np.random.default_rng(0).random(len(t.faces))
    x = morphogens.conjugate_gradient(matrix.tocsr(), rhs, np.zeros_like(rhs),
                                      matrix.diagonal(), rtol=1e-12)
    assert np.allclose(x, spla.spsolve(matrix.tocsc(), rhs), rtol=1e-8)


def _reference_step(t: Tissue, topo: Topology, g: Genotype) -> np.ndarray:
    """The diffusion step as NumPy and SciPy computed it before it was compiled."""
    v, f = t.vertices, t.faces
    edge_vec = v[topo.edges[:, 0]] - v[topo.edges[:, 1]]
    centroids = v[f].mean(axis=1)
    gap = centroids[topo.edge_faces[:, 0]] - centroids[topo.edge_faces[:, 1]]
    w = (np.sqrt(np.einsum("ij,ij->i", edge_vec, edge_vec))
         / np.sqrt(np.einsum("ij,ij->i", gap, gap)).clip(1e-9))[topo.face_edges]
    ef = topo.edge_faces[topo.face_edges]
    own = np.arange(len(f))[:, None]
    across = np.where(ef[:, :, 0] == own, ef[:, :, 1], ef[:, :, 0])
    indices = np.concatenate([own, across], axis=1).ravel()
    lap_diag = w.sum(axis=1)
    lap_data = np.concatenate([lap_diag[:, None], -w], axis=1).ravel()
    indptr = np.arange(0, 4 * len(f) + 1, 4)
    tri = v[f]
    twice = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    areas = 0.5 * np.sqrt(np.einsum("ij,ij->i", twice, twice))
    sec = morphogens.secretion(t, g)
    out = np.empty_like(t.concentration)
    for s, species in enumerate(g.species):
        diagonal = species.diffusion * lap_diag + areas * (1.0 + species.decay)
        data = lap_data * species.diffusion
        data[::4] = diagonal
        matrix = sp.csr_matrix((data, indices, indptr), shape=(len(f), len(f)))
        rhs = areas * (t.concentration[:, s] + sec[:, s])
        x = t.concentration[:, s].copy()
        r = rhs - matrix @ x
        stop = 1e-3**2 * np.einsum("i,i->", rhs, rhs)
        z = r * (1.0 / diagonal)
        p = z.copy()
        rz = np.einsum("i,i->", r, z)
        for _ in range(500):
            if np.einsum("i,i->", r, r) <= stop or rz == 0.0:
                break
            q = matrix @ p
            alpha = rz / np.einsum("i,i->", p, q)
            x += alpha * p
            r -= alpha * q
            z = r * (1.0 / diagonal)
            rz_new = np.einsum("i,i->", r, z)
            p = z + (rz_new / rz) * p
            rz = rz_new
        out[:, s] = x
    return out


def test_the_compiled_step_is_numpys_and_scipys_to_the_last_bit():
    # The kernels promise the growth cycle's results as NumPy and SciPy gave them, so that
    # compiling a stage changes no embryo: here on a jittered sphere of 20,480 cells (past
    # the 8,192 elements einsum sums at a time), with fields from earlier steps.
    rng = np.random.default_rng(4)
    t, topo = _sphere_tissue(5)
    t = t.with_(vertices=t.vertices * rng.uniform(0.9, 1.1, (len(t.vertices), 1)),
                concentration=rng.random(t.concentration.shape))
    g = Genotype.random(rng)
    for _ in range(3):
        expected = _reference_step(t, topo, g)
        t = morphogens.step(t, topo, g)
        assert np.array_equal(t.concentration, expected)


def test_the_compiled_dot_product_is_einsums_to_the_last_bit():
    from toolkit.morphogenesis.kernels import _dot

    rng = np.random.default_rng(0)
    for n in [*range(20), 8191, 8192, 8193, 16390, 40001]:
        a = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
        b = rng.normal(size=n)
        assert _dot(a, b) == np.einsum("i,i->", a, b), n
