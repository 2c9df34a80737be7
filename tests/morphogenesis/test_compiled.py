"""The compiled stages of the growth cycle give what their NumPy code gave, to the last bit,
so that compiling a stage changes no embryo (diffusion's and clearance's are held to theirs
in test_morphogens and test_clearance)."""

import numpy as np
import pytest
import trimesh

from toolkit.morphogenesis.tissue import cross, norms
from toolkit.morphogenesis.topology import Topology


@pytest.fixture(scope="module")
def sphere() -> tuple[np.ndarray, np.ndarray, Topology]:
    """An icosphere of 5,120 cells: its vertices, faces and topology. Each test jitters it
    from smooth to crumpled (cells folded over among them)."""
    ico = trimesh.creation.icosphere(subdivisions=4)
    vertices = np.asarray(ico.vertices, dtype=np.float64)
    faces = np.asarray(ico.faces, dtype=np.int64)
    return vertices, faces, Topology.of(faces, len(vertices))


def _reference_face_to_vertex(values, areas, incidence):
    """tissue.face_to_vertex, as it computed it with SciPy."""
    weights = incidence @ areas
    weighted = incidence @ (values * (areas if values.ndim == 1 else areas[:, None]))
    return weighted / (weights if values.ndim == 1 else weights[:, None])


def _reference_swap_geometry(v: np.ndarray, f: np.ndarray, topology: Topology
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals, Delaunay excess and normals' cosine, as ``division._swap`` computed them
    in NumPy."""
    corners = v[f]
    twice_area_normal = cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    double_area = np.sqrt(np.einsum("ij,ij->i", twice_area_normal,
                                    twice_area_normal)).clip(1e-300)
    cot = np.stack([np.einsum("ij,ij->i", corners[:, (k + 1) % 3] - corners[:, k],
                              corners[:, (k + 2) % 3] - corners[:, k]) for k in range(3)],
                   axis=1) / double_area[:, None]
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    sa, sb = topology.edge_slots[:, 0], topology.edge_slots[:, 1]
    excess = -(cot[fa, (sa + 2) % 3] + cot[fb, (sb + 2) % 3])
    unit_normal = twice_area_normal / double_area[:, None]
    return unit_normal, excess, np.einsum("ij,ij->i", unit_normal[fa], unit_normal[fb])


def test_the_compiled_swap_geometry_is_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import swap_geometry

    rng = np.random.default_rng(5)
    start, faces, topology = sphere
    # From smooth to crumpled, with cells folded over and nearly flat ones among them.
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start + rng.normal(scale=sigma, size=start.shape)
        got = swap_geometry(v, faces, topology.edge_faces, topology.edge_slots)
        for ours, numpys in zip(got, _reference_swap_geometry(v, faces, topology), strict=True):
            assert np.array_equal(ours, numpys), sigma


def test_the_compiled_smallest_angles_are_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import smallest_angle_cosines

    rng = np.random.default_rng(6)
    start, faces, _ = sphere
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start + rng.normal(scale=sigma, size=start.shape)
        # As division.extrude_squeezed computed it in NumPy.
        sides = np.stack([norms(v[faces[:, (k + 1) % 3]] - v[faces[:, (k + 2) % 3]])
                          for k in range(3)], axis=1)
        shortest = sides.min(axis=1)
        others = np.sort(sides, axis=1)[:, 1:]
        expected = (others[:, 0] ** 2 + others[:, 1] ** 2 - shortest**2) / (
            2 * others[:, 0] * others[:, 1]).clip(1e-300)
        assert np.array_equal(smallest_angle_cosines(v, faces), expected), sigma


def _reference_terminal_edges(wanted: np.ndarray, edge_len: np.ndarray, topology: Topology
                              ) -> np.ndarray:
    """The edges division.divide bisected, as its NumPy code found them: edges ranked by
    (length, id), and the longest-edge paths walked a step at a time until they settle."""
    rank = np.empty(len(edge_len), dtype=np.int64)
    rank[np.lexsort((np.arange(len(edge_len)), edge_len))] = np.arange(len(edge_len))
    slot = np.argmax(rank[topology.face_edges], axis=1)
    longest = topology.face_edges[np.arange(len(slot)), slot]
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    terminal = (longest[fa] == np.arange(len(fa))) & (longest[fb] == np.arange(len(fb)))
    candidates = wanted.copy()
    while True:
        e = longest[candidates]
        across = np.where(fa[e] == np.flatnonzero(candidates), fb[e], fa[e])
        grown = candidates.copy()
        grown[across[~terminal[e]]] = True
        if np.array_equal(grown, candidates):
            break
        candidates = grown
    return np.unique(longest[candidates][terminal[longest[candidates]]])


def test_the_compiled_terminal_edges_are_numpys(sphere):
    from toolkit.morphogenesis.kernels import terminal_edges

    rng = np.random.default_rng(7)
    start, faces, topology = sphere
    e = topology.edges
    # A regular sphere first: edges of equal length everywhere, the tie-break decides.
    for sigma in (0.0, 1e-3, 0.05):
        v = start + rng.normal(scale=sigma, size=start.shape)
        edge_len = norms(v[e[:, 0]] - v[e[:, 1]])
        for share in (0.0, 0.01, 0.3, 1.0):
            wanted = rng.random(len(faces)) < share
            found = terminal_edges(wanted, edge_len, topology.face_edges, topology.edge_faces)
            expected = _reference_terminal_edges(wanted, edge_len, topology)
            assert np.array_equal(found, expected), (sigma, share)
            assert share == 0.0 or len(found) > 0


def test_the_compiled_face_crosses_and_cell_sizes_are_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import face_cross, local_scale

    rng = np.random.default_rng(8)
    start, faces, topology = sphere
    e = topology.edges
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start * 10.0 ** rng.uniform(-3, 3) + rng.normal(
            scale=sigma, size=start.shape)
        a = v[faces[:, 0]]
        assert np.array_equal(face_cross(v, faces),
                              cross(v[faces[:, 1]] - a, v[faces[:, 2]] - a)), sigma
        length = norms(v[e[:, 0]] - v[e[:, 1]])
        expected = (np.bincount(e[:, 0], length, len(v))
                    + np.bincount(e[:, 1], length, len(v))) / topology.degree
        assert np.array_equal(local_scale(v, e, topology.degree), expected), sigma


def test_the_compiled_relaxation_is_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import relax
    from toolkit.morphogenesis.tissue import face_cross, vertex_normals

    rng = np.random.default_rng(9)
    start, faces, topology = sphere
    adjacency, n = topology.adjacency, len(start)
    inv_degree = 1.0 / topology.degree[:, None]
    for sigma, slide, offset in ((0.0, 0.3, 0.0), (0.02, 0.0, 0.0), (0.1, 0.5, 1e-3)):
        v = start + rng.normal(scale=sigma, size=start.shape)
        normals = vertex_normals(face_cross(v, faces), topology.incidence)
        rest_depth = rng.normal(scale=0.01, size=n)
        dents = rng.random(n) < 0.2
        rest_offset = offset * rng.normal(size=v.shape) if offset else 0.0
        # As mechanics.relax stepped in NumPy.
        expected = v
        for _ in range(4):
            lap = adjacency @ expected * inv_degree - expected
            depth = np.einsum("ij,ij->i", lap, normals)
            excess = depth - rest_depth
            stiffness = np.where((excess > 0) & ~dents, 0.4, 0.2)
            expected = (expected + slide * (lap - depth[:, None] * normals - rest_offset)
                        + (stiffness * excess)[:, None] * normals)
        got = relax(v, adjacency.indptr, adjacency.indices, inv_degree[:, 0], normals,
                    rest_depth, dents, slide, np.broadcast_to(rest_offset, v.shape).copy(),
                    0.2, 0.4, 4)
        assert np.array_equal(got, expected), (sigma, slide, offset)


def test_the_compiled_unit_normals_and_fold_cosines_are_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import fold_cosines, unit_normals

    rng = np.random.default_rng(10)
    start, faces, topology = sphere
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start + rng.normal(scale=sigma, size=start.shape)
        v[faces[0]] = v[faces[0, 0]]  # a cell of no area: its normal stays zero
        a = v[faces[:, 0]]
        n = cross(v[faces[:, 1]] - a, v[faces[:, 2]] - a)
        expected = n / norms(n)[:, None].clip(1e-300)  # as mechanics.within did in NumPy
        assert np.array_equal(unit_normals(v, faces), expected), sigma
        assert np.array_equal(fold_cosines(expected, topology.edge_faces),
                              np.einsum("ij,ij->i", expected[fa], expected[fb])), sigma


def test_the_compiled_umbrella_curvature_is_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.tissue import face_cross, umbrella_curvature, vertex_normals

    rng = np.random.default_rng(11)
    start, faces, topology = sphere
    e, n = topology.edges, len(start)
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start + rng.normal(scale=sigma, size=start.shape)
        # As tissue.umbrella_curvature computed it in NumPy.
        lap = topology.adjacency @ v / topology.degree[:, None] - v
        normal = vertex_normals(face_cross(v, faces), topology.incidence)
        length = norms(v[e[:, 0]] - v[e[:, 1]])
        scale = (np.bincount(e[:, 0], length, n) + np.bincount(e[:, 1], length, n)
                 ) / topology.degree
        expected = -np.einsum("ij,ij->i", lap, normal) / scale.clip(1e-300) ** 2
        assert np.array_equal(umbrella_curvature(v, faces, topology), expected), sigma


def test_the_compiled_surface_gradient_is_numpys_to_the_last_bit(sphere):
    from toolkit.mesh import Mesh
    from toolkit.morphogenesis.mechanics import surface_gradient
    from toolkit.morphogenesis.tissue import Tissue, face_cross, vertex_normals

    face_to_vertex = _reference_face_to_vertex

    rng = np.random.default_rng(12)
    start, faces, topology = sphere
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start + rng.normal(scale=sigma, size=start.shape)
        values = rng.normal(size=len(faces)) * 10.0 ** rng.uniform(-3, 3)
        # As mechanics.surface_gradient computed it in NumPy.
        twice_area_normal = face_cross(v, faces)
        double_area = norms(twice_area_normal)
        normal = twice_area_normal / double_area[:, None].clip(1e-300)
        at_vertex = face_to_vertex(values, 0.5 * double_area, topology.incidence)
        grad = np.zeros_like(twice_area_normal)
        for i in range(3):
            e = v[faces[:, (i + 2) % 3]] - v[faces[:, (i + 1) % 3]]
            grad += at_vertex[faces[:, i], None] * cross(normal, e)
        grad /= double_area[:, None].clip(1e-300)
        g = face_to_vertex(grad, 0.5 * double_area, topology.incidence)
        n = vertex_normals(twice_area_normal, topology.incidence)
        expected = g - np.einsum("ij,ij->i", g, n)[:, None] * n
        tissue = Tissue.from_mesh(Mesh(v, faces), 1)
        assert np.array_equal(surface_gradient(tissue, topology, values), expected), sigma


def test_the_compiled_face_to_vertex_average_is_scipys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.tissue import face_to_vertex

    rng = np.random.default_rng(13)
    start, faces, topology = sphere
    incidence = topology.incidence
    for shape in ((len(faces),), (len(faces), 1), (len(faces), 3)):
        values = rng.normal(size=shape) * 10.0 ** rng.uniform(-6, 6, shape)
        areas = rng.uniform(1e-3, 1.0, len(faces))
        got = face_to_vertex(values, areas, incidence)
        assert got.shape == (len(start), *shape[1:])
        assert np.array_equal(got, _reference_face_to_vertex(values, areas, incidence)), shape


def test_the_compiled_vertex_normals_are_scipys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.tissue import face_cross, vertex_normals

    rng = np.random.default_rng(14)
    start, faces, topology = sphere
    incidence = topology.incidence
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = start + rng.normal(scale=sigma, size=start.shape)
        crosses = face_cross(v, faces)
        acc = incidence @ crosses  # as tissue.vertex_normals did with SciPy
        expected = acc / norms(acc)[:, None].clip(1e-300)
        assert np.array_equal(vertex_normals(crosses, incidence), expected), sigma


def test_the_compiled_cell_directions_are_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import cell_directions

    rng = np.random.default_rng(15)
    start, faces, _ = sphere
    for spread in (1e-3, 0.3, 3.0):
        material = start + rng.normal(scale=spread, size=start.shape)
        material /= norms(material)[:, None]
        material[faces[0]] = [[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 0]]  # corners that cancel
        # As morphogens.secretion computed it in NumPy.
        expected = material[faces].sum(axis=1)
        expected /= norms(expected)[:, None].clip(1e-12)
        assert np.array_equal(cell_directions(material, faces), expected), spread


def test_the_compiled_volumes_and_moment_are_numpys_to_the_last_bit(sphere):
    from toolkit.morphogenesis.kernels import six_volumes

    rng = np.random.default_rng(16)
    start, faces, _ = sphere
    for sigma, shift in ((0.0, 0.0), (1e-3, 5.0), (0.3, -2.0)):
        v = start + shift + rng.normal(scale=sigma, size=start.shape)
        # As polarity.body computed them in NumPy.
        a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
        six = np.einsum("ij,ij->i", a, np.cross(b, c))
        volumes, moment = six_volumes(v, faces)
        assert np.array_equal(volumes, six), sigma
        assert np.array_equal(moment, (six[:, None] * (a + b + c)).sum(axis=0)), sigma


def test_known_cells_are_those_whose_sorted_corner_keys_numpy_finds(sphere):
    from toolkit.morphogenesis.kernels import known_cells

    rng = np.random.default_rng(8)
    _, faces, _ = sphere
    n = int(faces.max()) + 1
    # Old cells in every corner order, cells with a corner swapped for another vertex,
    # cells with a repeated corner, and cells made of three random vertices.
    turned = rng.permuted(faces, axis=1)
    swapped = faces.copy()
    swapped[:, rng.integers(0, 3)] = rng.integers(0, n, len(faces))
    repeated = faces.copy()
    repeated[:, 1] = repeated[:, 0]
    cells = np.concatenate([turned, swapped, repeated, rng.integers(0, n, (500, 3))])

    def keys(f):
        s = np.sort(f, axis=1).astype(np.int64)
        return (s[:, 0] * n + s[:, 1]) * n + s[:, 2]

    got = known_cells(faces, n, cells)
    assert np.array_equal(got, np.isin(keys(cells), keys(faces)))
    assert got[:len(faces)].all() and not got[2 * len(faces):3 * len(faces)].any()


def test_row_wise_dots_and_reductions_are_numpys_to_the_last_bit():
    from toolkit.morphogenesis.tissue import dots, norms, row_any, row_max, row_min

    rng = np.random.default_rng(9)
    base = rng.normal(size=(3001, 6)) * 10.0 ** rng.integers(-5, 5, (3001, 1))
    base[rng.random(base.shape) < 0.2] = 0.0
    base[rng.random(base.shape) < 0.1] = -0.0
    other = rng.normal(size=(3001, 6))
    other[rng.random(other.shape) < 0.3] = -0.0
    # Rows side by side in memory and not, on either side: einsum sums them differently.
    for a, b in ((base[:, :3], other[:, 3:]), (base[:, ::2], other[:, :3]),
                 (base[:, :3], other[:, 1::2]), (np.asfortranarray(base[:, :3]), other[::1, :3]),
                 (base[::3, 3:], other[::3, :3])):
        ours, numpys = dots(a, b), np.einsum("ij,ij->i", a, b)
        assert np.array_equal(ours, numpys)
        assert np.array_equal(np.signbit(ours), np.signbit(numpys))
        assert np.array_equal(norms(a), np.sqrt(np.einsum("ij,ij->i", a, a)))
        assert np.array_equal(row_max(a), a.max(axis=1))
        assert np.array_equal(row_min(a), a.min(axis=1))
        assert np.array_equal(row_any(a > 1.0), (a > 1.0).any(axis=1))
