"""A stimulus set's own page: what each category looks like and whether its targets were met.

:func:`write_set_report` writes ``report/index.html`` into a set (``embryo build`` does so
before the manifest, so the page is one of the set's hashed files; ``embryo report SET``
writes it again elsewhere) with

- the contact sheet of each category;
- the image sizes each category reached, measured from the masks, against its
  ``image_size`` target where it has one, with Sarle's bimodality coefficient;
- where a category targets them, the object luminance and contrast its images show,
  against the ``luminance`` and ``contrast`` targets;
- the mesh feature each category was selected on (or its size), against its target and
  the lineage pool it was selected from (before and after selection);
- the exemplars' shape-distance matrix and dendrogram (:mod:`toolkit.phylogenesis.similarity`);
- tables of every image's measures and every exemplar's features (also as CSV);
- the fragment ideal observer's expected accuracy on the test images
  (:func:`toolkit.inference.study.expected_accuracy`), unless ``embryo build --no-observer``
  or ``embryo report --no-observer`` leaves it out.

The page is :func:`toolkit.inference.report.write_report`'s: self-contained apart from its
PNGs, no network, no JavaScript.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.stimset.manifest import Exemplar, Stimulus

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from toolkit.mesh import Mesh
    from toolkit.phylogenesis.selection import Target

REPORT = "report"
"""The report's folder inside a set."""


def write_set_report(folder: str | Path, root: Path, name: str, recipe: dict[str, Any],
                     categories: Sequence[str], exemplars: Sequence[Exemplar],
                     stimuli: Sequence[Stimulus], meshes: dict[str, Mesh],
                     observer: dict[str, Any] | None = None) -> Path:
    """Write the set's report page into ``folder``; the ``index.html`` written.

    Parameters
    ----------
    folder : path-like
        Where the page and its figures go.
    root : Path
        The set's folder (its contact sheets are read from ``sheets/``).
    name, recipe, categories, exemplars, stimuli
        The set's records (see :class:`~toolkit.stimset.manifest.StimulusSet`), with every
        stimulus measured and every exemplar's features.
    meshes : dict of str to Mesh
        Each exemplar's mesh, by id (for the shape distances).
    observer : dict, optional
        The fragment ideal observer's expected accuracy
        (:func:`toolkit.inference.study.expected_accuracy`), shown when given.
    """
    import pandas as pd

    from toolkit.inference.report import write_report
    from toolkit.phylogenesis.similarity import cluster, dendrogram_figure, distance_matrix
    from toolkit.stimset.measures import measure_spread

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tables = _categories_recipe(recipe)
    figures: dict[str, Any] = {}
    captions: dict[str, str] = {}
    for category in categories:
        sheet = root / "sheets" / f"{category}.png"
        if sheet.is_file():
            figures[f"contact sheet {category}"] = sheet
            captions[f"contact sheet {category}"] = (
                f"Category {category}: the first image of each exemplar.")
        clean = root / "sheets" / f"{category}-clean.png"
        if clean.is_file():
            figures[f"contact sheet {category} without camouflage"] = clean
            captions[f"contact sheet {category} without camouflage"] = (
                f"Category {category}: the clean render of each exemplar's first view.")
    unit = recipe.get("set", {}).get("rendering", {}).get("size_unit", "pixels")
    figures["image sizes"] = _plot_image_sizes(categories, stimuli, tables, unit)
    captions["image sizes"] = (
        "Largest extent of the object in each image, measured from its mask, per category; "
        "the dashed line is the category's image_size target (where it has one).")
    for measure in ("luminance", "contrast"):
        if any(measure in tables.get(c, {}) for c in categories):
            title = f"object {measure}"
            figures[title] = _plot_photometric(categories, stimuli, tables, measure)
            what = "mean relative luminance" if measure == "luminance" else "RMS contrast"
            captions[title] = (
                f"The object's {what} in each image, measured from its pixels, per "
                "category; the dashed line is "
                f"the category's {measure} target (where it has one), which each image was "
                "relit to show.")
    figures["mesh features"] = _plot_mesh_features(categories, exemplars, tables,
                                                   _pools(root, categories, tables))
    captions["mesh features"] = (
        "Each category's exemplars (blue outline) on the feature it was selected on (its size "
        "when it was not selected), against the lineage category they were selected from "
        "(grey); the dashed line is the selection target resolved against that pool.")
    ids = [e.id for e in exemplars]
    distances = distance_matrix([meshes[i] for i in ids])
    figures["shape distances"] = _plot_matrix(distances, [e.category for e in exemplars])
    captions["shape distances"] = (
        "Shape distance between every two exemplars (Procrustes where the meshes correspond "
        "vertex for vertex, the D2 shape distribution otherwise), ordered by category.")
    if len(ids) >= 2:
        figures["dendrogram"] = dendrogram_figure(
            cluster(distances), ids, [e.category for e in exemplars],
            title=f"{name}: exemplars clustered by shape (UPGMA)")
        captions["dendrogram"] = "Exemplars clustered by shape distance (average linkage)."

    rows = []
    for category in categories:
        shown = [s for s in stimuli if s.category == category]
        row: dict[str, Any] = {"category": category,
                               "exemplars": sum(e.category == category for e in exemplars),
                               "images": len(shown),
                               "target": tables.get(category, {}).get("image_size_kind", "")}
        d = measure_spread(shown)
        if d is not None:
            row.update({"size_px mean": d["mean"], "size_px CV": d["cv"],
                        "bimodality": d["bimodality"], "modes ratio": d["modes_ratio"]})
        rows.append(row)
    images = pd.DataFrame([{"stimulus": s.id, "exemplar": s.exemplar, "category": s.category,
                            "role": s.role, **s.measures} for s in stimuli])
    features = pd.DataFrame([{"exemplar": e.id, "category": e.category, "role": e.role,
                              **e.features, **{f"target {k}": v for k, v in e.targets.items()}}
                             for e in exemplars])
    notes = [f"Stimulus set '{name}': {len(exemplars)} exemplars, {len(stimuli)} images in "
             f"{len(categories)} categories. Image sizes are sqrt(mask area) and largest "
             "extent in pixels; a bimodality coefficient above 5/9 suggests two modes, and "
             "the modes ratio is that of the medians of the two groups the sizes split into.",
             _observer_note(observer)]
    csvs = {"categories": pd.DataFrame(rows), "images": images, "exemplars": features}
    if observer is not None:
        csvs["ideal observer"] = pd.DataFrame(
            [{"test images": "all", "accuracy": observer["accuracy"],
              "accuracy (exact p(F|C))": observer["accuracy_exact"]}]
            + [{"test images": c, "accuracy": a} for c, a in observer["per_category"].items()])
    return write_report(folder, csvs, figures, title=f"Stimulus set {name}", notes=notes,
                        captions={**captions,
                                  "categories": "Per category: image size reached",
                                  "images": "Every image, measured from its pixels",
                                  "exemplars": "Every exemplar's mesh features",
                                  "ideal observer": "The fragment ideal observer on the "
                                                    "novel test exemplars"})


def _observer_note(observer: dict[str, Any] | None) -> str:
    if observer is None:
        return ("`embryo report SET --out DIR` adds the fragment ideal observer's expected "
                "accuracy; a study's own is in the analysis report (`embryo fragments "
                "select`, then `embryo analyze`).")
    return (f"The fragment ideal observer, with {observer['fragments']} fragments "
            f"({observer['mi_bits']:.2f} bits together) from every training image, labels "
            f"{observer['accuracy']:.3f} of the {observer['test_images']} test images (novel "
            f"exemplars) correctly with one pseudo-count in p(F|C) and "
            f"{observer['accuracy_exact']:.3f} with exact fractions; chance is "
            f"{observer['chance']:.3f}. A participant sees fewer images than it does.")


def _categories_recipe(recipe: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each category's recipe table by name, with its image-size kind for the summary."""
    out = {}
    for table in recipe.get("set", {}).get("categories", []):
        entry = dict(table)
        if "image_size" in entry:
            entry["image_size_kind"] = entry["image_size"].get("kind", "bimodal")
        out[str(entry.get("name", ""))] = entry
    return out


def _target(table: dict[str, Any] | None, key: str) -> Target | None:
    """The fully given target ``key`` of a category's recipe table, if any."""
    from toolkit.phylogenesis.selection import Target

    if not table or key not in table:
        return None
    target = Target.from_dict(table[key])
    return None if target.unset else target


def _panels(count: int) -> tuple[Figure, list[Any]]:
    from toolkit.inference.report import new_figure

    columns = min(count, 3)
    rows = math.ceil(count / columns)
    fig = new_figure((3.2 * columns + 0.4, 2.6 * rows + 0.3))
    axes = fig.subplots(rows, columns, squeeze=False).ravel().tolist()
    for ax in axes[count:]:
        ax.set_visible(False)
    return fig, axes[:count]


def _histogram(ax: Any, values: np.ndarray, target: Target | None, label: str,
               pool: np.ndarray | None = None) -> None:
    """A histogram of ``values`` (grey; a blue outline over the ``pool`` they were selected
    from, in grey, when given) with the ``target``'s density dashed."""
    from toolkit.phylogenesis.selection import density, quantile

    both = values if pool is None else np.concatenate([pool, values])
    lo, hi = float(both.min()), float(both.max())
    if target is not None:
        ends = quantile(target, [0.001, 0.999])
        lo, hi = min(lo, float(ends[0])), max(hi, float(ends[1]))
    if not hi > lo:
        lo, hi = lo - 0.5, hi + 0.5
    edges = np.linspace(lo, hi, 21).tolist()
    if pool is None:
        ax.hist(values, bins=edges, density=True, color="0.7")
    else:
        ax.hist(pool, bins=edges, density=True, color="0.8")
        ax.hist(values, bins=edges, density=True, histtype="step", color="tab:blue", lw=1.8)
    if target is not None:
        x = np.linspace(lo, hi, 400)
        ax.plot(x, density(target, x), "--", color="tab:red", lw=1.5)
    _axis(ax, label)


def _axis(ax: Any, label: str) -> None:
    """A panel's x axis: its label and at most five ticks (feature ranges can be narrow)."""
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel(label, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_yticks([])


def _plot_image_sizes(categories: Sequence[str], stimuli: Sequence[Stimulus],
                      tables: dict[str, dict[str, Any]], unit_name: str) -> Figure:
    # The measure in the unit the targets are given in.
    key, unit = ("extent_deg", "degrees") if unit_name == "degrees" else ("extent_px", "px")
    fig, axes = _panels(len(categories))
    for ax, category in zip(axes, categories, strict=True):
        extents = np.array([s.measures[key] for s in stimuli
                            if s.category == category and s.measures.get(key)])
        if len(extents) == 0:
            ax.set_title(f"{category}: no object visible", fontsize=9)
            continue
        _histogram(ax, extents, _target(tables.get(category), "image_size"),
                   f"largest extent in the image, {unit}")
        ax.set_title(f"{category} (n = {len(extents)} images)", fontsize=9)
    return fig


def _plot_photometric(categories: Sequence[str], stimuli: Sequence[Stimulus],
                      tables: dict[str, dict[str, Any]], measure: str) -> Figure:
    fig, axes = _panels(len(categories))
    for ax, category in zip(axes, categories, strict=True):
        values = np.array([s.measures[f"object_{measure}"] for s in stimuli
                           if s.category == category
                           and s.measures.get(f"object_{measure}") is not None])
        if len(values) == 0:
            ax.set_title(f"{category}: no object visible", fontsize=9)
            continue
        _histogram(ax, values, _target(tables.get(category), measure), f"object {measure}")
        ax.set_title(f"{category} (n = {len(values)} images)", fontsize=9)
    return fig


def _pools(root: Path, categories: Sequence[str], tables: dict[str, dict[str, Any]]
           ) -> dict[str, np.ndarray]:
    """The selection feature's values over the lineage pool of each category selected on
    one (the set's ``lineage/`` holds every candidate, grown ones included)."""
    from toolkit.phylogenesis.features import measure

    lineage = root / "lineage" / "lineage.json"
    selected = [c for c in categories if tables.get(c, {}).get("feature")]
    if not selected or not lineage.is_file():
        return {}
    from toolkit.io import read_json, read_mesh

    data = read_json(lineage, "lineage file")
    where = {r["id"]: lineage.parent / r["mesh"] for r in data["specimens"]}
    pools = {}
    for category in selected:
        table = tables[category]
        members = data["categories"].get(table.get("category") or category, [])
        pools[category] = np.array([measure(read_mesh(where[m]))[table["feature"]]
                                    for m in members])
    return pools


def _plot_mesh_features(categories: Sequence[str], exemplars: Sequence[Exemplar],
                        tables: dict[str, dict[str, Any]], pools: dict[str, np.ndarray]
                        ) -> Figure:
    from toolkit.phylogenesis.selection import Target, resolve

    fig, axes = _panels(len(categories))
    for ax, category in zip(axes, categories, strict=True):
        table = tables.get(category, {})
        feature = table.get("feature") or "size"
        values = np.array([e.features[feature] for e in exemplars
                           if e.category == category and feature in e.features])
        if len(values) == 0:
            continue
        pool = pools.get(category)
        if pool is None or len(pool) == 0:
            _histogram(ax, values, None, f"mesh {feature}")
        else:
            target = resolve(Target.from_dict(table.get("target", {})), pool)
            _histogram(ax, values, target, f"mesh {feature}", pool)
        shown = f", pool {len(pool)}" if pool is not None else ""
        ax.set_title(f"{category} (n = {len(values)} exemplars{shown})", fontsize=9)
    return fig


def _plot_matrix(distances: np.ndarray, labels: Sequence[str]) -> Figure:
    from toolkit.inference.report import new_figure

    fig = new_figure((4.6, 4.0))
    ax = fig.add_subplot()
    image = ax.imshow(distances, cmap="viridis", interpolation="nearest")
    fig.colorbar(image, ax=ax, shrink=0.8, label="shape distance")
    starts = [i for i, c in enumerate(labels) if i == 0 or labels[i - 1] != c]
    middles = [(a + b - 1) / 2 for a, b in zip(starts, [*starts[1:], len(labels)], strict=True)]
    ax.set_xticks(middles, [labels[i] for i in starts], fontsize=8)
    ax.set_yticks(middles, [labels[i] for i in starts], fontsize=8)
    for i in starts[1:]:
        ax.axhline(i - 0.5, color="white", lw=0.8)
        ax.axvline(i - 0.5, color="white", lw=0.8)
    return fig
