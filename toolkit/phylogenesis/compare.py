"""How similar are the categories of a lineage? Clustering checked against the genealogy.

The paper's Protocol 2.4: the distance between two categories is the height at which they
merge in a hierarchical clustering of their members. Because the true family tree is known
here, the clustering can also be scored against it (cophenetic correlation with the tree
distances between specimens).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.mesh import Mesh
from toolkit.phylogenesis import similarity


def compare(ids: Sequence[str], meshes: Mapping[str, Mesh], parents: Mapping[str, str | None],
            categories: Mapping[str, Sequence[str]], method: str = "auto",
            linkage_method: str = "average", dendrogram: str | Path | None = None,
            title: str = "") -> dict[str, Any]:
    """Cluster the members of ``categories`` and report how far apart the categories are.

    Parameters
    ----------
    ids : sequence of str
        Every specimen of the lineage (for the genealogy).
    meshes : mapping of id to Mesh
    parents : mapping of id to parent id (None for a root)
    categories : mapping of name to member ids
    method : str
        Shape distance: ``procrustes`` (corresponding meshes), ``descriptor``, or ``auto``.
    dendrogram : path, optional
        Where to draw the dendrogram (PNG).

    Returns
    -------
    dict
        JSON-ready: the method, the members clustered, each category's mean within-category
        distance and merge height, each pair's mean between-category distance and merge
        height, and the cophenetic correlation with the family tree.
    """
    members = list(dict.fromkeys(m for name in categories for m in categories[name]))
    label = {m: name for name in categories for m in categories[name]}
    shapes = [meshes[m] for m in members]
    if method == "auto":
        method = "procrustes" if all(s.corresponds(shapes[0]) for s in shapes) else \
            "descriptor"
    distances = similarity.distance_matrix(shapes, method=method)
    linkage = similarity.cluster(distances, method=linkage_method)
    where = {m: i for i, m in enumerate(members)}
    index = {name: [where[m] for m in categories[name]] for name in categories}
    report: dict[str, Any] = {"method": method, "linkage": linkage_method,
                              "members": len(members), "categories": {}, "pairs": {}}
    for name, idx in index.items():
        report["categories"][name] = {
            "size": len(idx),
            "mean_within": _round(similarity.mean_within(distances, idx)) if len(idx) > 1
            else 0.0,
            "merge_height": _round(similarity.category_distance(linkage, idx, idx)),
        }
    for a, b in combinations(index, 2):
        report["pairs"][f"{a}-{b}"] = {
            "mean_between": _round(similarity.mean_between(distances, index[a], index[b])),
            "merge_height": _round(similarity.category_distance(linkage, index[a], index[b])),
        }
    position = {s: i for i, s in enumerate(ids)}
    parent_index: list[int | None] = []
    for s in ids:
        parent = parents[s]
        parent_index.append(None if parent is None else position[parent])
    tree = similarity.tree_distances(parent_index)
    sub = np.array([position[m] for m in members])
    report["genealogy_correlation"] = _round(similarity.genealogy_correlation(
        linkage, tree[np.ix_(sub, sub)]))
    if dendrogram is not None:
        similarity.plot_dendrogram(linkage, members, [label[m] for m in members], dendrogram,
                                   title=title)
    return report


def _round(x: float) -> float:
    return round(float(x), 6)
