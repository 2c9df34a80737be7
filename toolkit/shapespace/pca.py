"""Principal-component shape spaces of corresponding meshes (Hauffen et al. 2012, Protocol 4).

A set of ``n`` meshes with one-to-one vertex correspondence is flattened into an ``n x 3v``
data matrix; its principal components span the shapes' variation. A new shape is the average
object plus weighted components, as in the paper::

    A_j = mean + w_j * lambda_i * P_i                  (scale="eigenvalue", the paper)
    A_j = mean + w_j * sqrt(lambda_i) * P_i            (scale="sd", weights in standard deviations)

and a grid of shapes sums several weighted components (the paper's Figure 6 steps the weights
from +2 to -2 by -0.2 along PC1 and PC2).

Examples
--------
>>> space = fit(meshes)                                  # doctest: +SKIP
>>> figure6 = space.strip(0)                             # doctest: +SKIP
>>> space.save("space.npz"); ShapeSpace.load("space.npz")  # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse

from toolkit.errors import InputError
from toolkit.io.atomic import atomic_path
from toolkit.mesh import Mesh

__all__ = ["FIGURE6_WEIGHTS", "SCALES", "ShapeSpace", "fit"]

SCALES = ("eigenvalue", "sd")
"""The two weight conventions: ``w * lambda * P`` (the paper) and ``w * sqrt(lambda) * P``."""

FIGURE6_WEIGHTS = np.round(np.linspace(2.0, -2.0, 21), 12)
"""The paper's Figure 6 weights: +2 to -2 in steps of -0.2 (21 values, the middle one 0)."""
FIGURE6_WEIGHTS.setflags(write=False)

_FORMAT = "toolkit.shapespace.pca"
_VERSION = 1
# Components whose variance is this small relative to the largest are rounding noise (the
# centring always leaves one such direction for n objects).
_RELATIVE_TOL = 1e-12
_CORRESPONDENCE_HINT = (
    "principal components need meshes with one-to-one vertex correspondence: grow them in a "
    "lineage after the last division generation (see `embryo evolve`, recipe key "
    "division_until)"
)


def _readonly(array: np.ndarray, dtype: Any = np.float64) -> np.ndarray:
    array = np.array(array, dtype=dtype, copy=True)
    array.setflags(write=False)
    return array


def _weights(weights: Sequence[float] | np.ndarray, limit: float, what: str) -> np.ndarray:
    """Validated 1-D float weights, at most ``limit`` of them."""
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be numbers: {exc}") from None
    if w.ndim != 1:
        raise InputError(f"{what} must be a flat sequence of numbers; got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise InputError(f"{what} contain NaN or infinite values: {w.tolist()}")
    if len(w) > limit:
        raise InputError(f"{len(w)} {what} given but the shape space has only {limit} components")
    return w


@dataclass(frozen=True, eq=False)
class ShapeSpace:
    """A principal-component space of corresponding shapes; make one with :func:`fit`.

    Parameters
    ----------
    faces : (m, 3) int64 array
        Triangles shared by every object of the space.
    mean : (v, 3) float64 array
        Average vertex coordinates (the average object).
    mean_normals : (v, 3) float64 array
        Average vertex normals, renormalised to unit length (zero where they cancel).
    components : (k, 3v) float64 array
        Orthonormal principal directions (rows), by decreasing eigenvalue. Each row's entry of
        largest magnitude is positive, so the signs do not depend on the solver.
        ``k = n - 1`` for ``n`` objects in general position (fewer if rank-deficient).
    eigenvalues : (k,) float64 array
        Sample variance (``ddof=1``, as Matlab's ``princomp`` and scikit-learn) along each
        component.
    scale : {"eigenvalue", "sd"}
        What a weight multiplies: ``"eigenvalue"`` gives ``mean + w * lambda * P`` (the paper);
        ``"sd"`` gives ``mean + w * sqrt(lambda) * P``, weights in standard deviations.
    """

    faces: np.ndarray
    mean: np.ndarray
    mean_normals: np.ndarray
    components: np.ndarray
    eigenvalues: np.ndarray
    scale: str = "eigenvalue"

    def __post_init__(self) -> None:
        if self.scale not in SCALES:
            raise InputError(f"unknown shape-space scale {self.scale!r}; expected one of {SCALES}")
        faces = _readonly(self.faces, np.int64)
        mean = _readonly(self.mean)
        normals = _readonly(self.mean_normals)
        components = _readonly(self.components)
        eigenvalues = _readonly(self.eigenvalues)
        v = len(mean)
        if (faces.ndim != 2 or faces.shape[1] != 3 or mean.shape != (v, 3)
                or normals.shape != (v, 3) or components.ndim != 2
                or components.shape[1] != 3 * v or eigenvalues.shape != (len(components),)):
            raise InputError(
                f"inconsistent shape-space arrays: faces {faces.shape}, mean {mean.shape}, "
                f"mean_normals {normals.shape}, components {components.shape}, "
                f"eigenvalues {eigenvalues.shape}"
            )
        if len(eigenvalues) == 0 or not np.all(eigenvalues > 0):
            raise InputError("a shape space needs at least one component of positive variance")
        for name, value in (("faces", faces), ("mean", mean), ("mean_normals", normals),
                            ("components", components), ("eigenvalues", eigenvalues)):
            object.__setattr__(self, name, value)

    # -- properties -------------------------------------------------------------------------

    @property
    def explained_variance_ratio(self) -> np.ndarray:
        """(k,) float64: share of the total variance along each component (sums to 1)."""
        return self.eigenvalues / self.eigenvalues.sum()

    @property
    def unit(self) -> np.ndarray:
        """(k,) float64: length of weight 1 along each component, ``lambda`` or ``sqrt(lambda)``."""
        return self.eigenvalues if self.scale == "eigenvalue" else np.sqrt(self.eigenvalues)

    def __len__(self) -> int:
        """The number of components ``k``."""
        return len(self.eigenvalues)

    # -- shapes -----------------------------------------------------------------------------

    def mean_mesh(self) -> Mesh:
        """The average object (its normals, like any mesh's, come from its own geometry)."""
        return Mesh(self.mean, self.faces)

    def shape(self, weights: Sequence[float] | np.ndarray) -> Mesh:
        """The object ``mean + sum_i weights[i] * unit[i] * components[i]``.

        Parameters
        ----------
        weights : sequence of float
            Weights of the first ``len(weights)`` components, in this space's ``scale``; the
            rest are zero. No weights give the mean object.

        Raises
        ------
        InputError
            If a weight is not finite or there are more weights than components.
        """
        w = _weights(weights, len(self), "weights")
        offset = (w * self.unit[: len(w)]) @ self.components[: len(w)]
        return Mesh(self.mean + offset.reshape(-1, 3), self.faces)

    def project(self, mesh: Mesh) -> np.ndarray:
        """(k,) float64: the weights (in this space's scale) of a corresponding ``mesh``.

        ``shape(project(mesh))`` is ``mesh`` itself when it lies in the space (every training
        object does), otherwise its closest point in the space.
        """
        if len(mesh.vertices) != len(self.mean) or not np.array_equal(mesh.faces, self.faces):
            raise InputError(
                f"{mesh!r} does not correspond to the shape space ({len(self.mean)} vertices, "
                f"{len(self.faces)} faces); {_CORRESPONDENCE_HINT}"
            )
        deviation = (mesh.vertices - self.mean).reshape(-1)
        return np.asarray((self.components @ deviation) / self.unit)

    def _component(self, component: int) -> int:
        if not isinstance(component, int | np.integer) or not 0 <= component < len(self):
            raise InputError(
                f"component {component!r} out of range; expected 0 to {len(self) - 1}"
            )
        return int(component)

    def strip(self, component: int,
              weights: Sequence[float] | np.ndarray | None = None) -> list[Mesh]:
        """Shapes along one component, the paper's Figure 6 row.

        Parameters
        ----------
        component : int
            Component index, 0 for the first (largest variance).
        weights : sequence of float, optional
            Weights along it, in this space's scale; default :data:`FIGURE6_WEIGHTS`
            (+2 to -2 in steps of -0.2: 21 shapes, the middle one the mean).
        """
        c = self._component(component)
        values = _weights(FIGURE6_WEIGHTS if weights is None else weights, np.inf, "weights")
        coefficients = np.zeros((len(values), c + 1))
        coefficients[:, c] = values
        return [self.shape(row) for row in coefficients]

    def soundest(self, component: int, weight: float, steps: int = 12) -> float:
        """The weight nearest ``weight`` on its side of the mean whose shape along
        ``component`` is sound (closed, outward, not crossing itself): see
        :meth:`sound_factor`."""
        c = self._component(component)
        row = np.zeros(c + 1)
        row[c] = weight
        return float(self.sound_factor(row, steps) * weight)

    def sound_factor(self, weights: Sequence[float] | np.ndarray, steps: int = 12) -> float:
        """The largest factor f in [0, 1] found such that the shape of ``f * weights`` is
        sound (closed, outward, not crossing itself): 1 when the shape of ``weights`` is,
        otherwise found by bisection between the mean (taken as sound) and ``weights`` to
        ``2**-steps``."""
        from toolkit.meshcheck import check

        w = _weights(weights, len(self), "weights")

        def sound(factor: float) -> bool:
            return check(self.shape(factor * w)).sound

        if sound(1.0):
            return 1.0
        low, high = 0.0, 1.0  # sound at low * weights, not at high * weights
        for _ in range(steps):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if sound(mid) else (low, mid)
        return low

    def grid(self, components: Sequence[int],
             weights: Sequence[Sequence[float]]) -> list[Any]:
        """A grid of shapes over several components, the paper's ``A_{j,k}``.

        Parameters
        ----------
        components : sequence of int
            Distinct component indices, e.g. ``[0, 1]`` for the paper's PC1 x PC2 grid.
        weights : sequence of sequences of float
            One weight list per component, in this space's scale.

        Returns
        -------
        list
            Nested lists, one level per component: for two components
            ``grid[j][k] = mean + weights[0][j] * P_c0 + weights[1][k] * P_c1`` (scaled),
            a ``list[list[Mesh]]`` with rows along the first component. Three components give
            ``grid[j][k][l]``, and so on.
        """
        chosen = [self._component(c) for c in components]
        if not chosen:
            raise InputError("grid needs at least one component")
        if len(set(chosen)) != len(chosen):
            raise InputError(f"grid components must be distinct; got {chosen}")
        if len(weights) != len(chosen):
            raise InputError(
                f"grid got {len(weights)} weight lists for {len(chosen)} components"
            )
        axes = [_weights(w, np.inf, f"weights of component {c}")
                for c, w in zip(chosen, weights, strict=True)]
        size = max(chosen) + 1

        def build(level: int, prefix: np.ndarray) -> list[Any]:
            out: list[Any] = []
            for value in axes[level]:
                row = prefix.copy()
                row[chosen[level]] = value
                out.append(self.shape(row) if level == len(axes) - 1 else build(level + 1, row))
            return out

        return build(0, np.zeros(size))

    def sample(self, count: int, rng: int | np.random.Generator | np.random.SeedSequence | None,
               distribution: str = "normal", spread: float = 1.0,
               components: int | None = None) -> list[Mesh]:
        """Random shapes from the space.

        Parameters
        ----------
        count : int
            Number of shapes.
        rng : int, numpy Generator or SeedSequence
            Source of randomness (never numpy's global state); the same seed gives the same
            shapes.
        distribution : {"normal", "uniform"}
            Per-component weights: ``"normal"`` with standard deviation ``spread`` standard
            deviations of the training set, ``"uniform"`` within ``±spread`` standard
            deviations. Either is converted to this space's scale.
        spread : float
            Width in standard deviations (positive, finite).
        components : int, optional
            Vary only the first this many components (default all).
        """
        return [self.shape(row) for row in self.sample_weights(count, rng, distribution,
                                                                spread, components)]

    def sample_weights(self, count: int,
                       rng: int | np.random.Generator | np.random.SeedSequence | None,
                       distribution: str = "normal", spread: float = 1.0,
                       components: int | None = None) -> np.ndarray:
        """(count, k) float64: the weights of :meth:`sample`'s shapes (same arguments), in
        this space's scale."""
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
            raise InputError(f"sample count must be a non-negative integer; got {count!r}")
        if distribution not in ("normal", "uniform"):
            raise InputError(
                f"unknown distribution {distribution!r}; expected 'normal' or 'uniform'"
            )
        if not np.isfinite(spread) or spread <= 0:
            raise InputError(f"spread must be positive and finite; got {spread!r}")
        k = len(self) if components is None else int(components)
        if not 1 <= k <= len(self):
            raise InputError(f"components must be 1 to {len(self)}; got {components!r}")
        generator = np.random.default_rng(rng)
        if distribution == "normal":
            sd_units = generator.normal(0.0, spread, size=(int(count), k))
        else:
            sd_units = generator.uniform(-spread, spread, size=(int(count), k))
        # A weight of 1 moves unit[i]; one standard deviation is sqrt(lambda_i).
        return np.asarray(sd_units * np.sqrt(self.eigenvalues[:k]) / self.unit[:k])

    # -- files ------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the space to one ``.npz`` file atomically; returns its path.

        The arrays are stored bit for bit, beside a JSON metadata string (format, version,
        scale), so :meth:`load` gives back an identical space.
        """
        final = Path(path)
        metadata = {"format": _FORMAT, "version": _VERSION, "scale": self.scale,
                    "vertices": len(self.mean), "components": len(self)}
        with atomic_path(final) as tmp, tmp.open("wb") as handle:
            np.savez(handle, faces=self.faces, mean=self.mean, mean_normals=self.mean_normals,
                     components=self.components, eigenvalues=self.eigenvalues,
                     metadata=np.array(json.dumps(metadata, sort_keys=True)))
        return final

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ShapeSpace:
        """Read a space written by :meth:`save`.

        Raises
        ------
        InputError
            If the file is missing, is not a shape-space file, or is corrupt.
        """
        source = Path(path)
        if not source.is_file():
            raise InputError(f"cannot read shape space {source}: no such file")
        try:
            # Our own handle: np.load leaks its file when a truncated archive fails to open.
            with source.open("rb") as handle, np.load(handle, allow_pickle=False) as data:
                metadata = json.loads(str(data["metadata"][()]))
                arrays = {name: np.array(data[name]) for name in
                          ("faces", "mean", "mean_normals", "components", "eigenvalues")}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"cannot read shape space {source}: corrupt or not a shape-space "
                             f"file ({type(exc).__name__}: {exc})") from None
        if not isinstance(metadata, dict) or metadata.get("format") != _FORMAT:
            raise InputError(f"cannot read shape space {source}: not a shape-space file")
        if metadata.get("version") != _VERSION:
            raise InputError(f"cannot read shape space {source}: version "
                             f"{metadata.get('version')!r}, expected {_VERSION}")
        try:
            return cls(scale=str(metadata.get("scale")), **arrays)
        except InputError as exc:
            raise InputError(f"cannot read shape space {source}: {exc}") from None


def _mean_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Average unit vertex normal over objects ``vertices`` (n, v, 3), renormalised.

    The same area-weighted normals as :attr:`Mesh.vertex_normals`, but for all objects at once
    through one sparse vertex-face incidence matrix (the faces are shared), instead of a slow
    ``np.add.at`` per mesh.
    """
    n, v, _ = vertices.shape
    m = len(faces)
    incidence = scipy.sparse.csr_matrix(
        (np.ones(3 * m), (faces.reshape(-1), np.repeat(np.arange(m), 3))), shape=(v, m)
    )
    total = np.zeros((3, v))
    batch = max(1, 500_000 // max(m, 1))  # keeps the (3, m, batch) temporaries in cache
    for start in range(0, n, batch):
        # Objects last: gathering a face's corners then copies whole contiguous rows.
        chunk = np.ascontiguousarray(vertices[start:start + batch].transpose(2, 1, 0))
        p0 = chunk[:, faces[:, 0]]
        e1 = chunk[:, faces[:, 1]] - p0
        e2 = chunk[:, faces[:, 2]] - p0
        acc = np.empty((3, v, chunk.shape[2]))
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            acc[i] = incidence @ (e1[j] * e2[k] - e1[k] * e2[j])
        norm = np.sqrt((acc**2).sum(axis=0))
        total += np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0).sum(axis=2)
    total = total.T
    norm = np.linalg.norm(total, axis=1, keepdims=True)
    return np.divide(total, norm, out=np.zeros_like(total), where=norm > 0)


def _principal_axes(centred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared singular values (descending) and right singular vectors of ``centred`` (n, d).

    For n << d a thin SVD spends its time bidiagonalising; three matrix products do the same
    work several times faster. The n x n Gram matrix gives an orthonormal basis of the row
    space (its eigenvectors, dropping the numerically null ones); one re-orthonormalisation
    removes what squaring the data cost in orthogonality, and an SVD of the small n x k score
    matrix then gives accurate variances and directions (as accurate as a full SVD: the
    scores are computed from the data, not from the squared Gram matrix).
    """
    gram_values, gram_vectors = np.linalg.eigh(centred @ centred.T)
    gram_values, gram_vectors = gram_values[::-1], gram_vectors[:, ::-1]
    keep = gram_values > _RELATIVE_TOL * gram_values[0]
    if gram_values[0] <= 0 or not np.any(keep):
        return np.zeros(0), np.zeros((0, centred.shape[1]))
    basis = (gram_vectors[:, keep].T @ centred) / np.sqrt(gram_values[keep])[:, None]
    overlap_values, overlap_vectors = np.linalg.eigh(basis @ basis.T)
    basis = ((overlap_vectors / np.sqrt(overlap_values)) @ overlap_vectors.T) @ basis
    _, singular, rotation = np.linalg.svd(centred @ basis.T, full_matrices=False)
    return singular**2, rotation @ basis


def procrustes_align(vertices: np.ndarray, tol: float = 1e-12, most: int = 100
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Generalised Procrustes analysis of corresponding point sets (Gower 1975).

    Each set is centred, scaled to unit centroid size and rotated (a proper rotation, no
    reflection) onto the mean of all, until the mean settles; then all are scaled to the
    inputs' mean centroid size, so the aligned sets differ in shape only, in the units of
    the input. The first set's orientation is the frame.

    Parameters
    ----------
    vertices : (n, v, 3) float64
        Corresponding point sets.
    tol : float
        Change of the unit-size mean at which the iteration stops.
    most : int
        Most iterations.

    Returns
    -------
    aligned : (n, v, 3) float64
    sizes : (n,) float64
        Each set's centroid size (root of its summed squared distances from its centroid).
    """
    x = vertices - vertices.mean(axis=1, keepdims=True)
    sizes = np.sqrt(np.einsum("nvk,nvk->n", x, x))
    if not np.all(sizes > 0):
        raise InputError(f"mesh {int(np.argmin(sizes))} has no extent; expected a solid")
    x = x / sizes[:, None, None]
    mean = x[0].copy()
    for _ in range(most):
        for i in range(len(x)):
            u, _, vt = np.linalg.svd(x[i].T @ mean)
            flip = np.sign(np.linalg.det(u @ vt)) or 1.0
            x[i] = x[i] @ (u @ np.diag([1.0, 1.0, flip]) @ vt)
        new = x.mean(axis=0)
        new /= np.sqrt(np.einsum("vk,vk->", new, new))
        settled = np.sqrt(np.einsum("vk,vk->", new - mean, new - mean)) < tol
        mean = new
        if settled:
            break
    return x * sizes.mean(), sizes


def fit(meshes: Sequence[Mesh], scale: str = "eigenvalue", align: bool = False) -> ShapeSpace:
    """The principal-component shape space of corresponding ``meshes``.

    The paper recommends at least 30 objects; fewer are allowed (``n`` objects give at most
    ``n - 1`` components). The components come from the ``n x n`` Gram matrix of the centred
    ``n x 3v`` data and an SVD of the ``n x k`` scores, which costs ``O(n^2 v)`` when ``n`` is
    much smaller than ``3v`` (never forming the ``3v x 3v`` covariance).

    Parameters
    ----------
    meshes : sequence of Mesh
        At least two meshes, all corresponding to the first (same vertex count, identical
        ``faces``).
    scale : {"eigenvalue", "sd"}
        The weight convention of the space, see :class:`ShapeSpace`.
    align : bool
        Align the meshes first by generalised Procrustes analysis
        (:func:`procrustes_align`): then the components are differences of shape, not of
        position, orientation or size (morphometricians' shape space).

    Raises
    ------
    InputError
        For fewer than two meshes, a mesh that does not correspond to the first (with how to
        get corresponding meshes), an unknown scale, or meshes that are all identical.
    """
    if scale not in SCALES:
        raise InputError(f"unknown shape-space scale {scale!r}; expected one of {SCALES}")
    meshes = list(meshes)
    if len(meshes) < 2:
        raise InputError(f"a shape space needs at least 2 corresponding meshes; got {len(meshes)}"
                         " (the paper recommends at least 30)")
    for i, mesh in enumerate(meshes):
        if not isinstance(mesh, Mesh):
            raise InputError(f"mesh {i} is a {type(mesh).__name__}, not a toolkit Mesh")
    first = meshes[0]
    for i, mesh in enumerate(meshes[1:], start=1):
        if not first.corresponds(mesh):
            why = (f"{len(mesh.vertices)} vertices vs {len(first.vertices)}"
                   if len(mesh.vertices) != len(first.vertices) else "different faces")
            raise InputError(f"mesh {i} does not correspond to mesh 0 ({why}); "
                             f"{_CORRESPONDENCE_HINT}")
    vertices = np.stack([mesh.vertices for mesh in meshes])  # (n, v, 3)
    if align:
        vertices = procrustes_align(vertices)[0]
    n = len(meshes)
    data = vertices.reshape(n, -1)
    mean = data.mean(axis=0)
    squares, directions = _principal_axes(data - mean)
    if len(squares) == 0:
        raise InputError(f"the {n} meshes are all identical: there is no shape variation")
    eigenvalues = squares / (n - 1)
    # Again on the accurate variances: the Gram matrix only pre-selected the directions.
    keep = eigenvalues > _RELATIVE_TOL * eigenvalues[0]
    components = directions[keep]
    # Deterministic signs: the largest-magnitude entry of each component is positive.
    pivots = np.abs(components).argmax(axis=1)
    components = components * np.sign(components[np.arange(len(components)), pivots])[:, None]
    return ShapeSpace(faces=first.faces, mean=mean.reshape(-1, 3),
                      mean_normals=_mean_normals(vertices, first.faces),
                      components=components, eigenvalues=eigenvalues[keep], scale=scale)
