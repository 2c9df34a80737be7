"""Do Figure 4's ancestors keep their identity? The numbers, from a script anyone can rerun.

Usage: ``.venv/bin/python scripts/figure4_numbers.py [--recipe PATH] [--jobs N]``

Two measurements, both on the committed ancestors (``stimuli/ancestors/``):

1. *One default generation* from each of the six: ``stimuli/recipes/figure4.toml``'s founders,
   every one procreating once with the default :class:`~toolkit.phylogenesis.lineage.Generation`
   (2 children, 10 cycles, mutation strength 1, no division).
2. The Figure-4 recipe itself: G2 (the rock's children) and G3 (theirs).

For each child against its parent: the symmetric Hausdorff distance between their surfaces
over the parent's ``extent`` (largest extent along its principal axes; the goal is at most
5 %), and its ``curvature_std`` (:mod:`toolkit.phylogenesis.features`) over the parent's (the
goal is at least 70 %). For each pair of siblings: their Hausdorff distance and the mean
distance between corresponding vertices, both over the parent's extent (siblings should
differ visibly), and how alike they look: the structural similarity (SSIM) of their renders
and the overlap (IoU) of their silhouettes from three views, beside what turning the parent
by 10 degrees does to its own. Prints one table per measurement and a last line saying how
many children met both goals; exit status 0 either way (this reports, it does not judge).
Each child's row also gives its sphericity (the feature ``compactness``) and convexity
beside its parent's.

``--recipe`` measures another lineage recipe's own lineage the same way (measurement 2
alone): ``stimuli/recipes/weathered-rock.toml``, the mineral lineage, for instance.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from toolkit.mesh import Mesh
from toolkit.phylogenesis.features import measure
from toolkit.phylogenesis.lineage import Generation, Lineage, Recipe, evolve

RECIPE = Path(__file__).resolve().parent.parent / "stimuli" / "recipes" / "figure4.toml"
HAUSDORFF_GOAL = 0.05
"""Largest Hausdorff distance to the parent, as a fraction of the parent's extent."""
CURVATURE_GOAL = 0.70
"""Smallest curvature standard deviation kept, as a fraction of the parent's."""


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                         ) -> np.ndarray:
    """(k, 3): the point of triangle (a[i], b[i], c[i]) nearest p[i] (Ericson 2005, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denominator = va + vb + vc
    safe = np.where(np.abs(denominator) > 0, denominator, 1.0)
    v, w = vb / safe, vc / safe
    out = a + v[:, None] * ab + w[:, None] * ac                     # inside the face
    region = np.zeros(len(p), dtype=np.int64)

    def where(mask: np.ndarray, point: np.ndarray) -> None:
        fresh = mask & (region == 0)
        out[fresh] = point[fresh]
        region[fresh] = 1

    def ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
        return (num / np.where(den != 0, den, 1.0))[:, None]

    where((d1 <= 0) & (d2 <= 0), a)                                  # vertex regions
    where((d3 >= 0) & (d4 <= d3), b)
    where((d6 >= 0) & (d5 <= d6), c)
    where((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ratio(d1, d1 - d3) * ab)   # edge regions
    where((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ratio(d2, d2 - d6) * ac)
    where((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
          b + ratio(d4 - d3, (d4 - d3) + (d5 - d6)) * (c - b))
    return out


def distance_to_surface(points: np.ndarray, mesh: Mesh) -> np.ndarray:
    """(k,) exact distance from each point to the surface of ``mesh``.

    The nearest surface point is no farther than the nearest vertex, so only triangles whose
    centroid lies within that distance plus the triangle's reach need testing.
    """
    tri = mesh.vertices[mesh.faces]
    centroid = tri.mean(axis=1)
    reach = float(np.linalg.norm(tri - centroid[:, None], axis=2).max())
    bound, _ = cKDTree(mesh.vertices).query(points)
    candidates = cKDTree(centroid).query_ball_point(points, bound + reach + 1e-12)
    point_index = np.repeat(np.arange(len(points)), [len(c) for c in candidates])
    face_index = np.concatenate([np.asarray(c, dtype=np.int64) for c in candidates])
    nearest = closest_on_triangles(points[point_index], tri[face_index, 0], tri[face_index, 1],
                                   tri[face_index, 2])
    d = np.linalg.norm(points[point_index] - nearest, axis=1)
    out = np.full(len(points), np.inf)
    np.minimum.at(out, point_index, d)
    return out


def surface_samples(mesh: Mesh) -> np.ndarray:
    """Vertices, edge midpoints and face centroids: where the Hausdorff distance is sought."""
    tri = mesh.vertices[mesh.faces]
    midpoints = 0.5 * (tri + np.roll(tri, -1, axis=1)).reshape(-1, 3)
    return np.vstack([mesh.vertices, midpoints, tri.mean(axis=1)])


def hausdorff(a: Mesh, b: Mesh) -> float:
    """Symmetric Hausdorff distance between the surfaces of ``a`` and ``b``."""
    return float(max(distance_to_surface(surface_samples(a), b).max(),
                     distance_to_surface(surface_samples(b), a).max()))


def report(lineage: Lineage, names: dict[str, str], title: str) -> tuple[int, int]:
    """Print the child-parent and sibling table of every specimen with a parent; returns
    (children meeting both goals, children)."""
    print(f"\n{title}")
    print(f"{'child':>8} {'parent':>14}  {'Hausdorff/extent':>16}  {'curvature std kept':>18}"
          f"  {'sphericity':>16}  {'convexity':>16}")
    features = {s.id: measure(s.mesh) for s in lineage.specimens}
    seen = {s.id: renders(s.mesh) for s in lineage.specimens}  # each rendered once
    met = total = 0
    parents = [s for s in lineage.specimens if lineage.children(s.id)]
    for parent in parents:
        extent = features[parent.id]["extent"]
        label = f"{parent.id} {names.get(parent.id, '')}".strip()
        for child in lineage.children(parent.id):
            h = hausdorff(child.mesh, parent.mesh) / extent
            kept = features[child.id]["curvature_std"] / features[parent.id]["curvature_std"]
            ok = h <= HAUSDORFF_GOAL and kept >= CURVATURE_GOAL
            met += ok
            total += 1
            shape = "  ".join(f"{features[child.id][k]:.2f} (parent {features[parent.id][k]:.2f})"
                              for k in ("compactness", "convexity"))
            print(f"{child.id:>8} {label:>14}  {100 * h:15.1f}%  {100 * kept:17.0f}%  {shape}"
                  f"  {'meets both goals' if ok else 'misses'}")
        turned = looks(seen[parent.id], renders(parent.mesh, turn=TURN))
        print(f"{'':>8} {label} against itself turned {TURN:.0f} deg: SSIM "
              f"{turned['ssim']:.3f}, silhouette IoU {turned['silhouette_iou']:.3f}")
        for x, y in combinations(lineage.children(parent.id), 2):
            h = hausdorff(x.mesh, y.mesh) / extent
            mean = float(np.linalg.norm(x.mesh.vertices - y.mesh.vertices, axis=1).mean())
            alike = looks(seen[x.id], seen[y.id])
            print(f"{'':>8} siblings {x.id} and {y.id}: Hausdorff {100 * h:.1f}%, mean "
                  f"vertex distance {100 * mean / extent:.1f}% of the parent's extent; SSIM "
                  f"{alike['ssim']:.3f}, silhouette IoU {alike['silhouette_iou']:.3f}")
    return met, total


VIEWS = (30.0, 150.0, 270.0)
"""Azimuths (degrees, elevation 15) from which siblings are rendered and compared."""
TURN = 10.0
"""A yardstick for the image measures: how much a parent's renders change when it turns
this far (degrees about the vertical)."""


def renders(mesh: Mesh, turn: float = 0.0) -> list[np.ndarray]:
    """RGBA renders of ``mesh`` at 256 px on a transparent backdrop, one per view."""
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Background, Scene, View

    scene = Scene(width=256, height=256, background=Background(kind="transparent"))
    return [render(mesh, replace(scene, view=View(azimuth=a + turn))).image for a in VIEWS]


def looks(a: list[np.ndarray], b: list[np.ndarray]) -> dict[str, float]:
    """Mean SSIM and silhouette IoU of two lists of renders, view for view."""
    from toolkit.stimset.measures import image_similarity

    pairs = [image_similarity(x, y) for x, y in zip(a, b, strict=True)]
    return {k: float(np.mean([p[k] for p in pairs])) for k in ("ssim", "silhouette_iou")}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, default=RECIPE,
                        help="a lineage recipe whose own lineage to measure (default: Figure "
                             "4's, with one default generation from each of its ancestors)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes")
    args = parser.parse_args(argv)
    if args.recipe.resolve() != RECIPE:
        met, total = report(evolve(Recipe.from_toml(args.recipe), jobs=args.jobs), {},
                            f"The recipe {args.recipe.name}")
        print(f"\ngoals: Hausdorff <= {100 * HAUSDORFF_GOAL:.0f}% of the parent's extent and "
              f"curvature std >= {100 * CURVATURE_GOAL:.0f}% of the parent's; met by "
              f"{met}/{total} children")
        return 0
    figure4 = Recipe.from_toml(RECIPE)
    names = {f"G1-{i}": f.name for i, f in enumerate(figure4.founders)}
    one = replace(figure4, generations=(Generation(),))
    met_one, total_one = report(evolve(one, jobs=args.jobs), names,
                                "One default generation from each ancestor (Generation(): "
                                f"{Generation().children} children, {Generation().cycles} "
                                "cycles, mutation 1)")
    met_fig, total_fig = report(evolve(figure4, jobs=args.jobs), names,
                                f"The Figure-4 recipe ({RECIPE.name}): G2 from the rock, G3 "
                                "from G2")
    print(f"\ngoals: Hausdorff <= {100 * HAUSDORFF_GOAL:.0f}% of the parent's extent and "
          f"curvature std >= {100 * CURVATURE_GOAL:.0f}% of the parent's; met by "
          f"{met_one}/{total_one} children of one default generation, {met_fig}/{total_fig} "
          "in the Figure-4 lineage")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
