"""Fitting a principal-component shape space: this toolkit against scikit-learn's PCA.

Builds 400 corresponding objects of 4,994 vertices (14,982 features): one UV sphere
(``trimesh.creation.uv_sphere(count=[50, 52])``; icospheres jump from 2,562 to 10,242
vertices) pushed out by seeded random smooth bumps. It then times, side by side and taking
turns in one run: :func:`toolkit.shapespace.pca.fit` from the meshes (validation, stacking,
mean, mean normals, principal axes); the toolkit's PCA core alone on the data matrix
(centring and principal axes: what ``PCA.fit`` does); and
``sklearn.decomposition.PCA(...).fit`` on that same matrix with ``svd_solver="full"`` and
``"auto"``. It prints median times, the ratios toolkit / scikit-learn (goal: at most 1, the
toolkit not slower), and checks that both give the same explained variance.

Run: ``.venv/bin/python benchmarks/bench_pca.py [--objects N] [--repeats R]``
(needs scikit-learn: ``.venv/bin/pip install scikit-learn``)
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import trimesh

from toolkit.mesh import Mesh
from toolkit.shapespace.pca import _principal_axes, fit


def bumpy_objects(count: int, seed: int = 0) -> list[Mesh]:
    """``count`` corresponding meshes: a 4,994-vertex sphere with 6 random bumps each."""
    sphere = trimesh.creation.uv_sphere(count=[50, 52])
    base = np.asarray(sphere.vertices, dtype=np.float64)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    meshes = []
    for _ in range(count):
        centres = rng.normal(size=(6, 3))
        centres /= np.linalg.norm(centres, axis=1, keepdims=True)
        heights = rng.uniform(-0.3, 0.3, size=6)
        widths = rng.uniform(0.2, 0.6, size=6)
        d2 = ((base[:, None, :] - centres[None]) ** 2).sum(axis=2)
        radius = 1.0 + (heights * np.exp(-d2 / (2 * widths**2))).sum(axis=1)
        meshes.append(Mesh(base * radius[:, None], faces))
    return meshes


def median_times(calls: dict[str, Callable[[], object]],
                 repeats: int) -> dict[str, tuple[float, object]]:
    """Median wall time and last result of each call, the calls taking turns.

    Taking turns (after one warm-up each) spreads any drift in the machine's speed evenly
    over the contenders instead of charging it to whichever runs last.
    """
    results = {name: call() for name, call in calls.items()}
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            start = time.perf_counter()
            results[name] = call()
            times[name].append(time.perf_counter() - start)
    return {name: (statistics.median(times[name]), results[name]) for name in calls}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=400)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    from sklearn.decomposition import PCA

    meshes = bumpy_objects(args.objects)
    data = np.stack([m.vertices.reshape(-1) for m in meshes])
    print(f"{len(meshes)} objects x {len(meshes[0].vertices)} vertices "
          f"({data.shape[1]} features), {len(meshes[0].faces)} faces each")

    def core() -> np.ndarray:
        # Only what PCA(...).fit does: centre the data matrix and find the axes.
        mean = data.mean(axis=0)
        squares, _ = _principal_axes(data - mean)
        return squares / (len(data) - 1)

    timed = median_times({
        "toolkit fit (from meshes, with mean normals)": lambda: fit(meshes),
        "toolkit PCA core (same data matrix)": core,
        "sklearn PCA(svd_solver='full')": lambda: PCA(svd_solver="full").fit(data),
        "sklearn PCA(svd_solver='auto')": lambda: PCA(svd_solver="auto").fit(data),
    }, args.repeats)
    (fit_s, space), (core_s, _) = (timed.pop(name) for name in list(timed)[:2])
    k = len(space)  # type: ignore[arg-type]
    ratio = space.explained_variance_ratio  # type: ignore[attr-defined]
    print(f"{'toolkit fit (from meshes, with mean normals)':46} {fit_s * 1e3:8.1f} ms   "
          f"{k} components")
    print(f"{'toolkit PCA core (same data matrix)':46} {core_s * 1e3:8.1f} ms")
    for name, (theirs_s, pca) in timed.items():
        reference = pca.explained_variance_ratio_[:k]  # type: ignore[attr-defined]
        agree = np.allclose(ratio, reference, rtol=1e-8, atol=1e-15)
        print(f"{name:46} {theirs_s * 1e3:8.1f} ms   ratio toolkit/sklearn: core "
              f"{core_s / theirs_s:4.2f}, whole fit {fit_s / theirs_s:4.2f} (goal <= 1)   "
              f"explained variance agrees: {agree} "
              f"(max diff {np.abs(ratio - reference).max():.1e})")
        if not agree:
            raise SystemExit("the toolkit and scikit-learn disagree")


if __name__ == "__main__":
    main()
