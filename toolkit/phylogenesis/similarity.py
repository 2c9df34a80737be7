"""Category similarity: shape distances, hierarchical clustering and the true genealogy.

Protocol step 2.4 of Hauffen et al. (2012) measures how similar two categories are by the
vertical ("evolutionary") distance at which hierarchical clustering merges them. Here that is::

    meshes --distance_matrix--> (k, k) distances --cluster--> linkage --category_distance--> height

Two shape distances are offered. Specimens that correspond vertex for vertex (descendants
grown without cell division share one ``faces`` array) are compared by the Procrustes distance:
the RMS vertex distance after the best translation and rotation (and, optionally, size).
Specimens that do not correspond are compared by the D2 shape distribution (Osada et al. 2002,
ACM Trans. Graph. 21(4)): the histogram of distances between random pairs of surface points.

Because the lineage is known, the dendrogram can also be checked against the real family tree
(:func:`tree_distances`, :func:`genealogy_correlation`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh

if TYPE_CHECKING:
    from matplotlib.figure import Figure

LINKAGE_METHODS = ("single", "complete", "average", "weighted", "centroid", "median", "ward")
DISTANCE_METHODS = ("auto", "procrustes", "descriptor")

# D2 distances are divided by their mean, so one fixed range puts every histogram on the same
# bins. Compact shapes stay below 2 and a thin rod reaches 3; the rare longer ratios (a long
# spike on a blob) are counted in the last bin, so the histogram still sums to 1.
_D2_RANGE = 3.0


# -- Procrustes ------------------------------------------------------------------------------


def _centred(vertices: np.ndarray, scale: bool) -> np.ndarray:
    """(n, 3) vertices moved to their centroid and, if ``scale``, to unit RMS radius."""
    if len(vertices) == 0:
        raise InputError("mesh has no vertices; expected at least one for a Procrustes distance")
    x = vertices - vertices.mean(axis=0)
    if scale:
        size = np.sqrt(np.mean(np.einsum("ij,ij->i", x, x)))
        if size == 0.0:
            raise InputError("mesh has all its vertices at one point; expected a mesh with a "
                             "size to normalise (or scale=False)")
        x = x / size
    return x


def _rotated_rms(x: np.ndarray, y: np.ndarray) -> float:
    """RMS distance between centred (n, 3) point sets after the best proper rotation of ``x``.

    Kabsch: with H = xᵀy = U S Vᵀ, the rotation is R = V D Uᵀ, where D flips the last axis when
    needed so that det R = +1 (a mirror image is a different shape, not a moved copy).
    """
    u, _, vt = np.linalg.svd(x.T @ y)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    # The residual is formed explicitly, not as |x|² + |y|² - 2 tr(S D): that shortcut loses
    # half the digits by cancellation, so a moved copy would come out at ~1e-8 instead of ~0.
    residual = x @ r.T - y
    return float(np.sqrt(np.mean(np.einsum("ij,ij->i", residual, residual))))


def _require_correspondence(a: Mesh, b: Mesh, what: str) -> None:
    if not a.corresponds(b):
        raise InputError(
            f"{what} do not correspond ({len(a.vertices)} vs {len(b.vertices)} vertices, "
            f"{'same' if np.array_equal(a.faces, b.faces) else 'different'} faces); expected "
            "meshes with the same faces array for a Procrustes distance (use the descriptor "
            "method for meshes that do not correspond)"
        )


def procrustes_distance(a: Mesh, b: Mesh, scale: bool = False) -> float:
    """RMS distance between corresponding vertices after the best rigid alignment.

    Parameters
    ----------
    a, b : Mesh
        Meshes that correspond vertex for vertex (``a.corresponds(b)``), n vertices each.
    scale : bool
        Also normalise each mesh to unit RMS radius about its centroid, so that size does not
        count; the distance is then in units of that radius.

    Returns
    -------
    float
        ``sqrt(mean_k |R a_k + t - s b_k|²)`` minimised over translations t and proper
        rotations R (no reflection); symmetric, and zero for a rigidly moved copy.

    Raises
    ------
    InputError
        If the meshes do not correspond, or (``scale=True``) a mesh has no size.
    """
    _require_correspondence(a, b, "meshes")
    return _rotated_rms(_centred(a.vertices, scale), _centred(b.vertices, scale))


# -- D2 shape distribution -------------------------------------------------------------------


def _surface_points(mesh: Mesh, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) points uniform on the surface: triangles by area, then uniform barycentric."""
    cumulative = np.cumsum(mesh.face_areas)
    if len(cumulative) == 0 or cumulative[-1] <= 0.0:
        raise InputError(f"{mesh!r} has no surface area; expected a mesh with triangles")
    faces = np.searchsorted(cumulative, rng.random(count) * cumulative[-1], side="right")
    # Guard the float edge case where u * total rounds up to the total itself.
    faces = np.minimum(faces, len(cumulative) - 1)
    r1 = np.sqrt(rng.random((count, 1)))
    r2 = rng.random((count, 1))
    v = mesh.vertices[mesh.faces[faces]]
    return (1.0 - r1) * v[:, 0] + r1 * (1.0 - r2) * v[:, 1] + r1 * r2 * v[:, 2]


def descriptor(mesh: Mesh, rng: Any = None, samples: int = 4096, bins: int = 32) -> np.ndarray:
    """The D2 shape distribution of ``mesh``: a histogram of random surface-point distances.

    Invariant to translation and rotation (distances), and to size (each distance is divided by
    their mean). Needs no correspondence, so it compares any two meshes.

    Parameters
    ----------
    mesh : Mesh
        Any triangle mesh with positive area.
    rng : None, int, SeedSequence or Generator
        Anything :func:`numpy.random.default_rng` accepts; ``None`` means seed 0, so the same
        mesh always gives the same descriptor. Global random state is never used.
    samples : int
        Number of random point pairs.
    bins : int
        Histogram bins over distance / mean distance in [0, 3] (larger ratios in the last).

    Returns
    -------
    (bins,) float64 array
        Non-negative, summing to 1.
    """
    if samples < 1 or bins < 1:
        raise InputError(f"descriptor samples={samples}, bins={bins}; expected both >= 1")
    generator = np.random.default_rng(0 if rng is None else rng)
    p = _surface_points(mesh, samples, generator)
    q = _surface_points(mesh, samples, generator)
    d = np.linalg.norm(p - q, axis=1)
    mean = d.mean()
    if mean == 0.0:
        raise InputError(f"{mesh!r} has all its surface at one point; expected a mesh with a size")
    counts, _ = np.histogram(np.minimum(d / mean, _D2_RANGE), bins=bins, range=(0.0, _D2_RANGE))
    return counts / samples


def descriptor_distance(a: np.ndarray, b: np.ndarray) -> float:
    """L1 distance between two descriptors: 0 for equal, 2 for disjoint distributions.

    Parameters
    ----------
    a, b : (bins,) float64 arrays
        Descriptors from :func:`descriptor` with the same ``bins``.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise InputError(f"descriptors have shapes {a.shape} and {b.shape}; expected two "
                         "(bins,) arrays of the same length")
    return float(np.abs(a - b).sum())


def _shared_seed(rng: Any) -> Any:
    """A seed every mesh can reuse: a Generator (or None) is drawn from once, others kept."""
    if rng is None or isinstance(rng, (np.random.Generator, np.random.BitGenerator)):
        return int(np.random.default_rng(rng).integers(2**63))
    return rng


# -- distance matrices -----------------------------------------------------------------------


def _procrustes_matrix(meshes: Sequence[Mesh], scale: bool) -> np.ndarray:
    for i, mesh in enumerate(meshes[1:], start=1):
        _require_correspondence(meshes[0], mesh, f"meshes 0 and {i}")
    centred = [_centred(m.vertices, scale) for m in meshes]
    k = len(meshes)
    out = np.zeros((k, k))
    # A plain loop over pairs: each costs two (n, 3) products, ~0.1 ms at n = 5000, and it
    # keeps every entry identical to procrustes_distance(a, b).
    for i in range(k):
        for j in range(i + 1, k):
            out[i, j] = out[j, i] = _rotated_rms(centred[i], centred[j])
    return out


def _descriptor_matrix(meshes: Sequence[Mesh], rng: Any, samples: int, bins: int) -> np.ndarray:
    from scipy.spatial.distance import cdist

    # Every mesh is sampled from the same stream (common random numbers): similar meshes then
    # draw similar points, so sampling noise partly cancels in their distance, and each entry
    # equals descriptor_distance(descriptor(a, seed), descriptor(b, seed)).
    seed = _shared_seed(rng)
    d = np.stack([descriptor(m, seed, samples, bins) for m in meshes])
    out = cdist(d, d, metric="cityblock")
    np.fill_diagonal(out, 0.0)
    return out


def distance_matrix(meshes: Sequence[Mesh], method: str = "auto", scale: bool = False,
                    rng: Any = 0, *, samples: int = 4096, bins: int = 32) -> np.ndarray:
    """Pairwise shape distances between ``meshes``.

    Parameters
    ----------
    meshes : sequence of k Mesh
        The specimens.
    method : {"auto", "procrustes", "descriptor"}
        ``procrustes``: :func:`procrustes_distance` (every mesh must correspond to the others);
        ``descriptor``: L1 distance between D2 descriptors (:func:`descriptor`); ``auto``:
        procrustes when all meshes share one faces array, descriptor otherwise.
    scale : bool
        Procrustes only: normalise size (descriptors are always size invariant).
    rng : None, int, SeedSequence or Generator
        Descriptor only: seed of the surface sampling; every mesh reuses the same seed.
    samples, bins : int
        Descriptor only: see :func:`descriptor`.

    Returns
    -------
    (k, k) float64 array
        Symmetric, non-negative, zero on the diagonal.
    """
    if method not in DISTANCE_METHODS:
        raise InputError(f"distance method {method!r}; expected one of {DISTANCE_METHODS}")
    meshes = list(meshes)
    if not meshes:
        return np.zeros((0, 0))
    if method == "auto":
        same = all(meshes[0].corresponds(m) for m in meshes[1:])
        method = "procrustes" if same else "descriptor"
    if method == "procrustes":
        return _procrustes_matrix(meshes, scale)
    return _descriptor_matrix(meshes, rng, samples, bins)


# -- clustering ------------------------------------------------------------------------------


def _square(distances: np.ndarray) -> np.ndarray:
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1] or d.shape[0] < 2:
        raise InputError(f"distance matrix has shape {d.shape}; expected (k, k) with k >= 2")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise InputError("distance matrix has negative, NaN or infinite entries; expected "
                         "finite distances >= 0")
    scale = max(float(np.abs(d).max()), 1.0)
    if not np.allclose(d, d.T, rtol=0.0, atol=1e-9 * scale) or np.any(np.diag(d) != 0):
        raise InputError("distance matrix is not symmetric with a zero diagonal; expected "
                         "d[i, j] == d[j, i] and d[i, i] == 0")
    return d


def cluster(distances: np.ndarray, method: str = "average") -> np.ndarray:
    """Agglomerative hierarchical clustering of a square distance matrix.

    Parameters
    ----------
    distances : (k, k) float64 array
        Symmetric, zero diagonal, k >= 2 (e.g. from :func:`distance_matrix`).
    method : str
        A :func:`scipy.cluster.hierarchy.linkage` method; ``average`` is UPGMA, the usual
        phylogenetic choice (and R's ``hclust(method="average")``).

    Returns
    -------
    (k - 1, 4) float64 array
        The SciPy linkage matrix: merged clusters, merge height, size of the new cluster.
    """
    from scipy.cluster.hierarchy import linkage
    from scipy.spatial.distance import squareform

    if method not in LINKAGE_METHODS:
        raise InputError(f"linkage method {method!r}; expected one of {LINKAGE_METHODS}")
    d = _square(distances)
    # Averaging the two triangles removes the last-bit asymmetry squareform would reject.
    condensed = squareform(0.5 * (d + d.T), checks=False)
    return linkage(condensed, method=method)


def _leaves(linkage: np.ndarray) -> int:
    from scipy.cluster.hierarchy import is_valid_linkage

    z = np.asarray(linkage, dtype=np.float64)
    if not is_valid_linkage(z):
        raise InputError(f"linkage has shape {z.shape}; expected a SciPy linkage matrix "
                         "(k - 1, 4), e.g. from cluster()")
    return len(z) + 1


def _members(indices: Sequence[int], k: int, what: str) -> np.ndarray:
    idx = np.asarray(list(indices))
    if idx.size == 0 or idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
        raise InputError(f"{what} is {list(indices)!r}; expected a non-empty list of indices")
    if idx.min() < 0 or idx.max() >= k:
        bad = int(idx.max()) if idx.max() >= k else int(idx.min())
        raise InputError(f"{what} holds index {bad}; expected indices in [0, {k - 1}]")
    return idx


def category_distance(linkage: np.ndarray, members_a: Sequence[int],
                      members_b: Sequence[int]) -> float:
    """The dendrogram height at which two categories merge.

    Parameters
    ----------
    linkage : (k - 1, 4) float64 array
        From :func:`cluster`.
    members_a, members_b : sequence of int
        Leaf indices of the two categories.

    Returns
    -------
    float
        Height of the lowest node whose cluster holds every member of both categories (0 when
        that is a single leaf). For the monotone methods (all but centroid and median) this is
        the largest cophenetic distance between two members of a ∪ b.
    """
    z = np.asarray(linkage, dtype=np.float64)
    k = _leaves(z)
    wanted = np.zeros(k, dtype=bool)
    wanted[_members(members_a, k, "members_a")] = True
    wanted[_members(members_b, k, "members_b")] = True
    total = int(wanted.sum())
    if total == 1:
        return 0.0
    # Clusters are numbered in merge order, so the first merge that gathers all members is the
    # lowest common node; counting members per cluster finds it in one pass.
    count = np.concatenate([wanted.astype(np.int64), np.zeros(k - 1, dtype=np.int64)])
    for r, (left, right, height, _) in enumerate(z):
        count[k + r] = count[int(left)] + count[int(right)]
        if count[k + r] == total:
            return float(height)
    raise AssertionError("a valid linkage's root holds every leaf")  # pragma: no cover


def mean_between(distances: np.ndarray, a: Sequence[int], b: Sequence[int]) -> float:
    """Mean distance over pairs (i, j), i in ``a``, j in ``b``, i != j.

    Parameters
    ----------
    distances : (k, k) float64 array
    a, b : sequence of int
        Indices of two categories (normally disjoint).
    """
    d = _square(distances)
    ia = _members(a, len(d), "a")
    ib = _members(b, len(d), "b")
    pairs = ia[:, None] != ib[None, :]
    if not pairs.any():
        raise InputError("categories a and b are the same single specimen; expected a pair")
    return float(d[np.ix_(ia, ib)][pairs].mean())


def mean_within(distances: np.ndarray, a: Sequence[int]) -> float:
    """Mean distance over pairs of different members of ``a`` (the diagonal excluded).

    Parameters
    ----------
    distances : (k, k) float64 array
    a : sequence of int
        Indices of one category, at least two distinct.
    """
    d = _square(distances)
    ia = np.unique(_members(a, len(d), "a"))
    if len(ia) < 2:
        raise InputError(f"category {list(a)!r} has one member; expected at least two")
    block = d[np.ix_(ia, ia)]
    return float(block[~np.eye(len(ia), dtype=bool)].mean())


# -- the true genealogy ----------------------------------------------------------------------


def _depths_and_ancestors(parents: Sequence[int | None]) -> tuple[np.ndarray, np.ndarray]:
    """Depth of each specimen and the (k, k) matrix ``A[i, j]``: j is i or an ancestor of i."""
    k = len(parents)
    for i, p in enumerate(parents):
        if p is not None and (isinstance(p, bool) or not isinstance(p, (int, np.integer))
                              or not 0 <= p < k or p == i):
            raise InputError(f"parents[{i}] is {p!r}; expected None (a root) or the index of "
                             f"another specimen in [0, {k - 1}]")
    ancestors = np.zeros((k, k), dtype=bool)
    depth = np.full(k, -1, dtype=np.int64)
    for i in range(k):
        chain = [i]
        # Walk up until a root or an already-known specimen; longer than k means a cycle.
        while depth[chain[-1]] < 0 and parents[chain[-1]] is not None:
            chain.append(int(parents[chain[-1]]))  # type: ignore[arg-type]
            if len(chain) > k + 1:
                raise InputError(f"parents form a cycle through specimen {i}; expected a forest")
        top = chain[-1]
        if depth[top] < 0:  # a root
            depth[top] = 0
            ancestors[top, top] = True
        for child in reversed(chain[:-1]):
            parent = int(parents[child])  # type: ignore[arg-type]
            depth[child] = depth[parent] + 1
            ancestors[child] = ancestors[parent]
            ancestors[child, child] = True
    return depth, ancestors


def tree_distances(parents: Sequence[int | None]) -> np.ndarray:
    """Path lengths between specimens in their family tree.

    Parameters
    ----------
    parents : sequence of k (int or None)
        ``parents[i]``: index of specimen i's parent, or None for a root (a founder).

    Returns
    -------
    (k, k) int64 array
        Number of parent-child edges between i and j; specimens of different trees are joined
        through a virtual common root above the roots: ``depth_i + depth_j + 2``.
    """
    depth, ancestors = _depths_and_ancestors(parents)
    a = ancestors.astype(np.int64)
    # Shared ancestors (self included) number depth(lca) + 1 in one tree and 0 across trees,
    # so one formula covers both: d_i + d_j - 2 depth(lca), or d_i + d_j + 2 via the virtual root.
    common = a @ a.T
    return depth[:, None] + depth[None, :] - 2 * common + 2


def genealogy_correlation(linkage: np.ndarray, tree: np.ndarray) -> float:
    """Cophenetic correlation between the dendrogram and the true tree distances.

    Parameters
    ----------
    linkage : (k - 1, 4) float64 array
        From :func:`cluster`, leaves in the same order as ``tree``.
    tree : (k, k) array
        From :func:`tree_distances`.

    Returns
    -------
    float
        Pearson correlation, over all pairs, of merge heights with tree path lengths: near 1
        when the clustering recovers the genealogy, near 0 when it does not.
    """
    from scipy.cluster.hierarchy import cophenet
    from scipy.spatial.distance import squareform

    k = _leaves(linkage)
    t = np.asarray(tree, dtype=np.float64)
    if t.shape != (k, k):
        raise InputError(f"tree distances have shape {t.shape}; expected ({k}, {k}) to match "
                         "the linkage's leaves")
    condensed = squareform(_square(t), checks=False)
    heights = cophenet(np.asarray(linkage, dtype=np.float64))
    # Pearson's r is undefined for a constant side; say so rather than return NaN with a warning.
    if np.ptp(condensed) == 0 or np.ptp(heights) == 0:
        raise InputError("tree distances or dendrogram heights are all equal; expected both to "
                         "vary for a correlation")
    c, _ = cophenet(np.asarray(linkage, dtype=np.float64), condensed)
    return float(c)


# -- picture ---------------------------------------------------------------------------------


def plot_dendrogram(linkage: np.ndarray, labels: Sequence[str], categories: Sequence[str],
                    path: str | os.PathLike[str], title: str = "") -> Path:
    """Draw the dendrogram to a PNG (atomically), leaves coloured by category; ``path``.

    See :func:`dendrogram_figure` for the parameters.
    """
    from toolkit.io.atomic import atomic_path

    fig = dendrogram_figure(linkage, labels, categories, title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return Path(path)


def dendrogram_figure(linkage: np.ndarray, labels: Sequence[str], categories: Sequence[str],
                      title: str = "") -> Figure:
    """The dendrogram as a matplotlib Figure (on its own Agg canvas), leaves coloured by
    category.

    Parameters
    ----------
    linkage : (k - 1, 4) float64 array
        From :func:`cluster`.
    labels : sequence of k str
        Leaf names; printed under the leaves when there are at most 80.
    categories : sequence of k str
        Category of each leaf: sets the colour of its label and of its cell in the strip of
        category colours under the leaves.
    title : str
        Figure title.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    from scipy.cluster.hierarchy import dendrogram

    z = np.asarray(linkage, dtype=np.float64)
    k = _leaves(z)
    if len(labels) != k or len(categories) != k:
        raise InputError(f"{len(labels)} labels and {len(categories)} categories for {k} "
                         "leaves; expected one of each per leaf")
    names = list(dict.fromkeys(categories))
    palette = _palette(len(names))
    colour = {name: palette[i] for i, name in enumerate(names)}

    show_labels = k <= 80
    font = 8 if k <= 30 else 6
    # A figure object of its own with an Agg canvas: no pyplot, so no global backend switch
    # that would close a user's open figures.
    fig = Figure(figsize=(min(max(6.0, 0.16 * k + 2.0), 16.0), 5.0), dpi=150)
    FigureCanvasAgg(fig)
    ax, strip = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [24, 1],
                                                              "hspace": 0.0})
    tree = dendrogram(z, ax=ax, no_labels=True, link_color_func=lambda _: "0.3")
    order = tree["leaves"]
    # A category strip under the leaves keeps categories readable when labels are left out.
    strip.imshow([[colour[categories[i]] for i in order]], extent=(0, 10 * k, 0, 1),
                 aspect="auto", interpolation="nearest")
    strip.set_yticks([])
    x = 5.0 + 10.0 * np.arange(k)
    if show_labels:
        strip.set_xticks(x, [labels[i] for i in order], rotation=90, fontsize=font)
        for text, leaf in zip(strip.get_xticklabels(), order, strict=True):
            text.set_color(colour[categories[leaf]])
    else:
        strip.set_xticks([])
    strip.set_xlim(0, 10 * k)
    ax.tick_params(axis="x", bottom=False)
    ax.set_ylabel("shape distance")
    ax.set_ylim(bottom=0.0)
    for side in ("top", "right", "bottom"):
        ax.spines[side].set_visible(False)
    if title:
        ax.set_title(title)
    ax.legend(handles=[Patch(color=colour[n], label=n) for n in names], title="category",
              fontsize=7, title_fontsize=7, loc="upper right", frameon=False,
              ncol=max(1, len(names) // 8 + 1))
    fig.tight_layout()
    return fig


def _palette(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` distinct colours: tab10 while it lasts, then evenly spaced hues."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["hsv"](i / n) for i in range(n)]
