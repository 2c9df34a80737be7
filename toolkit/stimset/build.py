"""Building a stimulus set from its recipe: deterministic, resumable, on any executor.

A build has three stages, each resumable:

1. *Exemplars*: the lineage is evolved (and members selected to reach a feature
   distribution), PCA or morph shapes are made, or mesh files are read; every exemplar gets a
   role (training or test) from the set's seed, and its mesh is written to ``meshes/``.
2. *Images*: one task per exemplar renders all of its images, each with the viewpoint, size
   and texture seed drawn from ``SeedSequence(seed, spawn_key=(3, category, exemplar,
   view))`` (a continuum's levels, sharing their views, from ``spawn_key=(6, continuum,
   view))``; the values of an ``image_size``, ``luminance`` or ``contrast`` target from
   ``spawn_key=(k, category, role)`` with k 5, 7 and 8, a luminance or contrast reached by
   relighting each view, :mod:`toolkit.stimset.photometry`), and measures them and the
   exemplar's mesh (:mod:`toolkit.stimset.measures`). Tasks run on
   the executor; their PNG bytes come back here and are written as they arrive, each task's
   hashes and measures recorded in ``.build/done/``.
3. *Manifest*: contact sheets per category and the set's report page
   (:mod:`toolkit.stimset.report`), then ``manifest.json``, written last: a folder with a
   manifest is a complete set. ``.build/`` is then removed.

A build killed at any point leaves only complete files (every write is atomic) and perhaps
unfinished ``.part`` files, which the next run removes and no manifest lists. Run again, it
keeps each finished stage and task whose files still hash as recorded and redoes the rest,
so it ends byte-identical to an uninterrupted build (and finishes removing ``.build/``). A
folder holding another set (a different recipe or seed) is refused. Every exemplar is made
before the first file is written, so a recipe refused in stage 1 (a glob matching nothing,
an open mesh, too few members, an unknown specimen) leaves the folder as it was. A build
holds an operating-system lock on its folder: a second build into it is refused in one line.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import asdict, dataclass, replace
from glob import glob
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.stimset.executors import Executor
from toolkit.stimset.manifest import (
    MANIFEST,
    ROLES,
    Exemplar,
    Stimulus,
    StimulusSet,
    load_set,
    verify,
    write_manifest,
)
from toolkit.stimset.recipe import PER_EXEMPLAR, RecipeError, RecipeFile, SetRecipe, Source

STATE = ".build"
"""The folder of an unfinished build's state, inside the set's folder."""

# Spawn keys under the set's seed: one stream per purpose, so no draw shifts another.
_ROLES, _VIEWS, _PCA, _SIZES, _CONTINUUM_VIEWS, _LUMINANCE, _CONTRAST = 2, 3, 4, 5, 6, 7, 8
_TARGETS = dict(zip(PER_EXEMPLAR, (_SIZES, _LUMINANCE, _CONTRAST), strict=True))
"""The per-exemplar targets a category may set, with the spawn key of each one's draws."""


class BuildError(InputError):
    """A build that cannot go on: a folder holding another set, or another build in it."""


@dataclass(frozen=True)
class ExemplarTask:
    """Render every image of one exemplar (sent to a worker)."""

    exemplar: str
    vertices: np.ndarray
    faces: np.ndarray
    stimuli: tuple[tuple[str, dict[str, Any], dict[str, Any] | None], ...]
    """(stimulus id, scene as a dict with absolute image paths, the clean scene of a
    camouflaged one or ``None``), in order."""
    photometry: tuple[tuple[str, float], ...] = ()
    """The ``luminance`` and ``contrast`` every image of it is to be lit to show."""


@dataclass(frozen=True)
class Rendered:
    """What a worker sends back for one exemplar."""

    images: list[tuple[str, bytes, bytes]]
    """(stimulus id, image PNG, mask PNG) for each image."""
    clean: dict[str, bytes]
    """Per stimulus id of a camouflaged image, the PNG of its clean render."""
    measures: dict[str, dict[str, Any]]
    """Per stimulus id, what its image shows (:func:`toolkit.stimset.measures.image_measures`)."""
    features: dict[str, float]
    """The exemplar's mesh features (:func:`toolkit.phylogenesis.features.measure`)."""
    lighting: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    """Per stimulus id of a relit image, the lighting it was rendered with."""


def render_exemplar(task: ExemplarTask) -> Rendered:
    """Every image of ``task``, measured, and its mesh's features (runs on a worker)."""
    from toolkit.phylogenesis.features import measure
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Scene
    from toolkit.stimset.measures import image_measures
    from toolkit.stimset.photometry import fit_lighting

    mesh = Mesh(task.vertices, task.faces)
    images, measures, clean, lighting = [], {}, {}, {}
    for stimulus_id, record, clean_record in task.stimuli:
        scene = Scene.from_dict(record)
        if task.photometry:
            scene, _ = fit_lighting(mesh, scene, **dict(task.photometry))
            lighting[stimulus_id] = scene.lighting.to_dict()
        rendering = render(mesh, scene)
        images.append((stimulus_id, rendering.png(), rendering.mask_png()))
        measures[stimulus_id] = image_measures(rendering.image, rendering.coverage,
                                               scene.size.monitor)
        if clean_record is not None:
            plain = replace(Scene.from_dict(clean_record), lighting=scene.lighting)
            clean[stimulus_id] = render(mesh, plain).png()
    return Rendered(images=images, clean=clean, measures=measures, features=measure(mesh),
                    lighting=lighting)


def build(source: RecipeFile, out: str | Path, executor: Executor, observer: bool = False
          ) -> StimulusSet:
    """Build (or finish building) the stimulus set ``source`` describes into ``out``.

    Parameters
    ----------
    source : RecipeFile
        From :func:`toolkit.stimset.recipe.read_recipe`.
    out : path-like
        The set's folder: new, empty, an unfinished build of the same recipe, or a finished
        one (then it is only verified, and rebuilt where files changed).
    executor : Local or Dask
        Where the tasks run (:mod:`toolkit.stimset.executors`).
    observer : bool
        Show on the set's page the fragment ideal observer's expected accuracy on the test
        images (:func:`toolkit.inference.study.expected_accuracy`; it selects fragments from
        the training images, about a minute for a hundred 512-pixel images).

    Returns
    -------
    StimulusSet
    """
    from toolkit.io import folder_out
    from toolkit.io.lock import locked

    recipe = source.recipe
    out = folder_out(out)
    identity = {"name": recipe.name, "seed": recipe.seed, "recipe": source.record}
    made = [p for p in (out, *out.parents) if not p.exists()]
    out.mkdir(parents=True, exist_ok=True)  # a lock needs a folder to hold
    try:
        with locked(out, "a build of a stimulus set", timeout=0, error=BuildError):
            return _build(source, out, identity, executor, fresh=bool(made),
                          observer=observer)
    except BaseException:
        for folder in made:  # a refused new build leaves no folder behind
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
        raise


def _build(source: RecipeFile, out: Path, identity: dict[str, Any], executor: Executor,
           fresh: bool, observer: bool = False) -> StimulusSet:
    """The build itself, under the folder's lock."""
    from toolkit.io import remove_parts

    recipe = source.recipe
    finished = _check(out, identity, fresh)
    if finished is not None:
        shutil.rmtree(out / STATE, ignore_errors=True)  # a build killed while cleaning up
        return finished
    remove_parts(out)  # unfinished writes of a killed build: never part of the set
    exemplars, meshes, extra = _exemplars(source, out, identity, executor)
    targets = _targets(recipe, exemplars)
    exemplars = [replace(e, targets=targets.get(e.id, {})) for e in exemplars]
    stimuli, tasks = _plan(source, exemplars, meshes)
    measures, features, lighting = _render(out, tasks, executor)
    stimuli = [replace(s, measures=measures[s.id],
                       scene={**s.scene, "lighting": lighting[s.id]} if s.id in lighting
                       else s.scene) for s in stimuli]
    exemplars = [replace(e, features=features[e.id]) for e in exemplars]
    names = [c.name for c in recipe.categories]
    extra += _sheets(out, recipe.name, names, exemplars, stimuli)
    observed = _observer(out, recipe.name, recipe.seed, source.record, names, exemplars,
                         stimuli) if observer else None
    extra += _report(out, recipe.name, source.record, names, exemplars, stimuli, meshes,
                     observed)
    stimset = write_manifest(out, recipe.name, recipe.seed, source.record, names, exemplars,
                             stimuli, extra)
    shutil.rmtree(out / STATE)
    return stimset


# -- the folder -----------------------------------------------------------------------------


def _normal(record: Any) -> Any:
    """``record`` as JSON reads it back (tuples become lists), for comparing."""
    return json.loads(json.dumps(record))


def _check(out: Path, identity: dict[str, Any], fresh: bool) -> StimulusSet | None:
    """Refuse a folder holding something else (writing nothing); the finished set when it
    is already complete and intact."""
    from toolkit.io import is_part, read_json

    state = out / STATE / "identity.json"
    wanted = _normal(identity)
    if (out / MANIFEST).is_file():
        stimset = load_set(out)
        found = {"name": stimset.name, "seed": stimset.seed, "recipe": stimset.recipe}
        if _normal(found) != wanted:
            raise BuildError(f"{out} holds a different stimulus set ('{stimset.name}', seed "
                             f"{stimset.seed}); expected an empty folder or one built from "
                             "this recipe and seed")
        if not verify(stimset):
            return stimset
        # Files changed since it was built: rebuild them (a build is deterministic).
        (out / MANIFEST).unlink()
        return None
    if state.is_file():
        if _normal(read_json(state, "build state", error=BuildError)) != wanted:
            raise BuildError(f"{out} holds an unfinished build of a different recipe or seed; "
                             "expected the same recipe and seed (to finish it), or an empty "
                             "folder (remove this one to start again)")
        return None
    if not fresh and any(not is_part(p) and p.name != STATE for p in out.iterdir()):
        raise BuildError(f"{out} is not empty and holds no stimulus set; expected an empty "
                         "or new folder")
    return None


def _claim(out: Path, identity: dict[str, Any]) -> None:
    """Make ``out`` this build's folder: its sub-folders and the build's identity."""
    from toolkit.io import write_text

    for sub in ("meshes", "images", "masks", "sheets", f"{STATE}/done"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    state = out / STATE / "identity.json"
    if not state.is_file():
        write_text(state, json.dumps(identity, indent=1) + "\n")


def _intact(out: Path, hashes: dict[str, str]) -> bool:
    from toolkit.io import sha256_of

    return all((out / rel).is_file() and sha256_of(out / rel) == sha for rel, sha in
               hashes.items())


# -- stage 1: exemplars ---------------------------------------------------------------------


def _exemplars(source: RecipeFile, out: Path, identity: dict[str, Any], executor: Executor
               ) -> tuple[list[Exemplar], dict[str, Mesh], list[str]]:
    """Every exemplar, its mesh, and the lineage's files (recorded in the manifest).

    All are made in memory first; only then is the folder claimed and are they written.
    """
    from toolkit.io import is_part, read_mesh, sha256_of, write_bytes, write_text

    state = out / STATE / "exemplars.json"
    if state.is_file():
        done = json.loads(state.read_text(encoding="utf-8"))
        if _intact(out, done["sha256"]):
            kept = [Exemplar(**e) for e in done["exemplars"]]
            return kept, {e.id: read_mesh(out / e.mesh) for e in kept}, done["extra"]
    recipe = source.recipe
    lineage = None
    if any(c.source != "meshes" for c in recipe.categories):
        from toolkit.phylogenesis.lineage import Recipe, evolve

        lineage = evolve(Recipe.from_toml(source.resolve(recipe.lineage)),
                         mapper=executor.map)
    exemplars: list[Exemplar] = []
    meshes: dict[str, Mesh] = {}
    for ci, category in enumerate(recipe.categories):
        made, lineage = _category_meshes(source, ci, category, lineage, executor)
        order = np.random.default_rng(
            np.random.SeedSequence(recipe.seed, spawn_key=(_ROLES, ci))).permutation(len(made))
        training = set(order[:category.train].tolist())
        digits = max(2, len(str(len(made) - 1)))
        for i, (mesh, origin) in enumerate(made):
            exemplar_id = f"{category.name}-{i:0{digits}d}"
            exemplars.append(Exemplar(exemplar_id, category.name,
                                      "train" if i in training else "test",
                                      f"meshes/{exemplar_id}.obj", origin))
            meshes[exemplar_id] = mesh
    for exemplar, mesh in _continuum(recipe, exemplars, meshes):
        exemplars.append(exemplar)
        meshes[exemplar.id] = mesh
    # Checked and encoded on the workers (a lineage's meshes were checked where they grew).
    files = executor.map(_encoded, [(meshes[e.id], Path(e.mesh).name) for e in exemplars],
                         "mesh files")
    _claim(out, identity)
    for e, data in zip(exemplars, files, strict=True):
        write_bytes(out / e.mesh, data)
    extra: list[str] = []
    if lineage is not None:
        from toolkit.phylogenesis.familytree import family_tree
        from toolkit.phylogenesis.lineage import save

        # An exemplar's mesh is its specimen's: the lineage names that file, not a copy.
        written: dict[str, str] = {}
        for e in exemplars:
            if "specimen" in e.origin:
                written.setdefault(e.origin["specimen"], f"../{e.mesh}")
        save(lineage, out / "lineage", written)
        family_tree(lineage, out / "lineage" / "family-tree.png", title=recipe.name)
        extra = sorted(p.relative_to(out).as_posix() for p in (out / "lineage").rglob("*")
                       if p.is_file() and not is_part(p))
    hashes = {e.mesh: sha256_of(out / e.mesh) for e in exemplars}
    hashes.update({rel: sha256_of(out / rel) for rel in extra})
    write_text(state, json.dumps({"exemplars": [asdict(e) for e in exemplars],
                                  "sha256": hashes, "extra": extra}, indent=1) + "\n")
    return exemplars, meshes, extra


def _category_meshes(source: RecipeFile, ci: int, category: Source, lineage: Any,
                     executor: Executor) -> tuple[list[tuple[Mesh, dict[str, Any]]], Any]:
    """The meshes of one category with where each came from (and the lineage, which
    selection may have grown)."""
    n = category.exemplars
    where = f"category '{category.name}'"
    if category.source == "meshes":
        return _mesh_files(source, category), lineage
    if category.source == "morph":
        from toolkit.shapespace.morph import interpolate

        a, b = (_specimen(lineage, s, where).mesh for s in category.between)
        positions = np.linspace(*category.t, n) if n > 1 else np.array([category.t[0]])
        made = []
        for t in positions.tolist():
            mesh, _ = interpolate(a, b, t)
            made.append((mesh, {"morph": list(category.between), "t": t}))
        return made, lineage
    name = category.lineage_category
    if name not in lineage.categories:
        raise RecipeError(f"{where}: the lineage has no category '{name}'; expected one of "
                          f"{', '.join(lineage.categories)}")
    if category.source == "pca":
        from toolkit.shapespace.pca import fit

        members = lineage.categories[name]
        space = fit([lineage[m].mesh for m in members])
        rng = np.random.SeedSequence(source.recipe.seed, spawn_key=(_PCA, ci))
        shapes = space.sample(n, rng, spread=category.spread,
                              components=category.components or None)
        return [(mesh, {"pca": name, "members": len(members), "sample": i,
                        "spread": category.spread})
                for i, mesh in enumerate(shapes)], lineage
    if category.feature:
        from toolkit.phylogenesis.distribution import select_members

        chosen = select_members(lineage, name, category.feature, category.target, n,
                                tolerance=category.tolerance, mapper=executor.map)
        if not chosen.selection.ok(category.tolerance):
            from toolkit.errors import ShortfallError
            from toolkit.phylogenesis.selection import quantile, resolve

            reach = quantile(resolve(category.target, chosen.values), [0.01, 0.99])
            raise ShortfallError(
                f"{where}: no {n} members reach the {category.target.kind} target for "
                f"'{category.feature}': KS distance {chosen.selection.distance:.3f} (expected "
                f"at most {category.tolerance}) after growing {chosen.grown} more, the pool "
                f"spanning {chosen.values.min():.4g} to {chosen.values.max():.4g} and the "
                f"target {reach[0]:.4g} to {reach[1]:.4g} (its 1st to 99th percentiles)")
        lineage, members = chosen.lineage, chosen.members
    else:
        pool = sorted(lineage.categories[name],
                      key=lambda m: (-lineage[m].generation, int(m.split("-")[1])))
        if len(pool) < n:
            raise RecipeError(f"{where}: the lineage's category '{name}' has {len(pool)} "
                              f"members; expected at least exemplars = {n} (grow more "
                              "children, or select by a feature to grow more candidates)")
        members = pool[:n]
        if category.distinct:
            from toolkit.errors import ShortfallError
            from toolkit.phylogenesis.distribution import distinct_members

            spaced = distinct_members(lineage, name, n, category.distinct, pool=pool,
                                      mapper=executor.map)
            if len(spaced.members) < n:
                raise ShortfallError(
                    f"{where}: only {len(spaced.members)} of {spaced.considered} members "
                    f"(after growing {spaced.grown} more) are at least {category.distinct} "
                    f"apart (Procrustes); expected exemplars = {n} (lower 'distinct', or "
                    "let the lineage's descendants mutate more)")
            lineage, members = spaced.lineage, list(spaced.members)
    return [(lineage[m].mesh, {"specimen": m, "generation": lineage[m].generation,
                               "lineage": "lineage/lineage.json"})
            for m in members], lineage


def _continuum(recipe: SetRecipe, exemplars: list[Exemplar], meshes: dict[str, Mesh]
               ) -> list[tuple[Exemplar, Mesh]]:
    """The morphs of the recipe's continuum (:class:`~toolkit.stimset.recipe.Continuum`),
    each a test exemplar of the category whose end it is nearer, every mesh checked sound."""
    from toolkit.meshcheck import check
    from toolkit.shapespace.morph import interpolate

    settings = recipe.continuum
    if not settings.between:
        return []
    first, second = settings.between
    ends = [[e for e in exemplars if e.category == c and e.role == "test"]
            for c in settings.between]
    levels = [j / (settings.levels - 1) for j in range(settings.levels)]  # 3/5 is 0.6
    made = []
    for p in range(settings.pairs):
        a, b = ends[0][p], ends[1][p]
        where = f"continuum {p} ({a.id} to {b.id})"
        for j, t in enumerate(levels):
            try:
                mesh, _ = interpolate(meshes[a.id], meshes[b.id], t)
            except InputError as exc:
                raise RecipeError(f"{where}: {exc}") from None
            problems = check(mesh).unsound()
            if problems:
                raise RecipeError(f"{where} at morph level {t:.3g}: {problems[0]}; expected "
                                  "every morph to be a sound mesh (choose other exemplars, "
                                  "or fewer levels)")
            exemplar_id = f"{first}{second}-{p:02d}-{j:02d}"
            made.append((Exemplar(exemplar_id, first if t < 0.5 else second, "test",
                                  f"meshes/{exemplar_id}.obj",
                                  {"morph": [a.id, b.id], "t": t, "continuum": p}), mesh))
    return made


def _specimen(lineage: Any, specimen_id: str, where: str) -> Any:
    try:
        return lineage[specimen_id]
    except (KeyError, InputError):
        raise RecipeError(f"{where}: specimen '{specimen_id}' is not in the lineage; expected "
                          "an id such as G3-0") from None


def _mesh_files(source: RecipeFile, category: Source) -> list[tuple[Mesh, dict[str, Any]]]:
    from toolkit.io import read_mesh, sha256_of
    from toolkit.meshcheck import check

    paths: list[Path] = []
    for pattern in category.paths:
        full = source.resolve(pattern)
        if any(ch in pattern for ch in "*?["):
            matched = sorted(Path(p) for p in glob(str(full)))
            if not matched:
                raise RecipeError(f"category '{category.name}': no mesh file matches {full}")
            paths += matched
        elif not full.is_file():
            raise RecipeError(f"category '{category.name}': mesh file not found: {full}")
        else:
            paths.append(full)
    if len(paths) < category.exemplars:
        raise RecipeError(f"category '{category.name}': {len(paths)} mesh files; expected at "
                          f"least exemplars = {category.exemplars}")
    made = []
    for path in paths[:category.exemplars]:
        mesh = read_mesh(path)
        problems = check(mesh).unsound()
        if problems:
            raise RecipeError(f"{path}: {problems[0]}; expected a closed, outward-wound "
                              "triangle mesh that does not cross itself")
        made.append((mesh, {"file": path.name, "sha256": sha256_of(path)}))
    return made


# -- stage 2: images ------------------------------------------------------------------------


def _plan(source: RecipeFile, exemplars: list[Exemplar], meshes: dict[str, Mesh]
          ) -> tuple[list[Stimulus], list[ExemplarTask]]:
    """Every stimulus with its scene (drawn from its own seed), and the tasks to render them."""
    from toolkit.rendering.scene import Scene, camouflage

    recipe = source.recipe
    rendering, vary = recipe.rendering, recipe.rendering.vary
    base = rendering.scene
    index = {c.name: ci for ci, c in enumerate(recipe.categories)}
    counters: dict[str, int] = {}
    stimuli: list[Stimulus] = []
    tasks: list[ExemplarTask] = []
    for exemplar in exemplars:
        ci = index[exemplar.category]
        ei = counters[exemplar.category] = counters.get(exemplar.category, -1) + 1
        views = rendering.views_train if exemplar.role == "train" else rendering.views_test
        jobs = []
        continuum = exemplar.origin.get("continuum")  # only a morph of a continuum has one
        for vi in range(views):
            key = [recipe.seed, _VIEWS, ci, ei, vi]
            if continuum is not None and recipe.continuum.views == "shared":
                key = [recipe.seed, _CONTINUUM_VIEWS, int(continuum), vi]
            rng = np.random.default_rng(np.random.SeedSequence(key[0], spawn_key=key[1:]))
            view = replace(base.view, azimuth=rng.uniform(*vary.azimuth),
                           elevation=rng.uniform(*vary.elevation),
                           roll=rng.uniform(*vary.roll))
            fill, degrees = rng.uniform(*vary.fill), rng.uniform(*vary.degrees)
            size = replace(base.size, fill=fill,
                           degrees=degrees if vary.degrees[1] > 0 else base.size.degrees)
            if "image_size" in exemplar.targets:
                extent = exemplar.targets["image_size"]
                size = replace(base.size, pixels=extent, degrees=0.0)
                if rendering.size_unit == "degrees":
                    size = replace(base.size, pixels=0.0, degrees=extent)
            texture_seed = int(rng.integers(2**32)) if vary.texture_seed else base.material.seed
            scene: Scene = replace(base, view=view, size=size,
                                   material=replace(base.material, seed=texture_seed),
                                   background=replace(base.background, seed=texture_seed))
            stimulus_id = f"{exemplar.id}-v{vi}"
            clean, clean_path = None, ""
            if rendering.camouflage:
                # The same view, size and place without camouflage, for fragments to be cut
                # from and measured on (an observer who has found the object).
                clean, clean_path = _with_paths(scene.to_dict(), source), \
                    f"clean/{stimulus_id}.png"
                scene = camouflage(scene, rendering.texture, texture_seed,
                                   base.material.tile, rendering.distractors)
            stimuli.append(Stimulus(stimulus_id, exemplar.id, exemplar.category, exemplar.role,
                                    f"images/{stimulus_id}.png", f"masks/{stimulus_id}.png",
                                    key, scene.to_dict(), clean=clean_path))
            jobs.append((stimulus_id, _with_paths(scene.to_dict(), source), clean))
        mesh = meshes[exemplar.id]
        photometry = tuple((k, v) for k, v in exemplar.targets.items() if k != "image_size")
        tasks.append(ExemplarTask(exemplar.id, mesh.vertices, mesh.faces, tuple(jobs),
                                  photometry))
    return stimuli, tasks


def _targets(recipe: SetRecipe, exemplars: list[Exemplar]) -> dict[str, dict[str, float]]:
    """Per exemplar, the values its category's per-exemplar targets (``image_size``,
    ``luminance``, ``contrast``) give it.

    For each target, the exemplars of each role take its quantiles at ``(i + 0.5) / n`` in
    an order drawn from the set's seed, so that training and test exemplars each follow the
    target as closely as ``n`` values can (a Kolmogorov-Smirnov distance of ``1 / 2n``).
    Morphs keep the scene's own size and light.
    """
    from toolkit.phylogenesis.selection import Target, quantile

    out: dict[str, dict[str, float]] = {}
    for ci, category in enumerate(recipe.categories):
        for name, key in _TARGETS.items():
            target = getattr(category, name)
            if target == Target():
                continue
            for ri, role in enumerate(ROLES):
                ids = [e.id for e in exemplars if e.category == category.name
                       and e.role == role and e.morph_level is None]
                if not ids:
                    continue
                values = quantile(target, (np.arange(len(ids)) + 0.5) / len(ids))
                order = np.random.default_rng(np.random.SeedSequence(
                    recipe.seed, spawn_key=(key, ci, ri))).permutation(len(ids))
                for exemplar_id, value in zip(ids, values[order].tolist(), strict=True):
                    out.setdefault(exemplar_id, {})[name] = value
    return out


def _encoded(job: tuple[Mesh, str]) -> bytes:
    """:func:`toolkit.io.mesh.obj_file` of one (mesh, file name) pair (a worker's task)."""
    from toolkit.io.mesh import obj_file

    return obj_file(*job)


def _with_paths(scene: dict[str, Any], source: RecipeFile) -> dict[str, Any]:
    """``scene`` with its image textures' paths made absolute (relative to the recipe)."""
    for part in ("material", "background"):
        if scene[part]["image"]:
            scene[part] = {**scene[part], "image": str(source.resolve(scene[part]["image"]))}
    return scene


def _render(out: Path, tasks: list[ExemplarTask], executor: Executor
            ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, float]],
                       dict[str, dict[str, Any]]]:
    """Render every task not already done; the measures of every image, the features of
    every exemplar and the lighting of every relit image (kept, with the files' hashes, in
    each task's record)."""
    from toolkit.io import write_bytes, write_text

    def record(task: ExemplarTask) -> Path:
        return out / STATE / "done" / f"{task.exemplar}.json"

    def finished(task: ExemplarTask) -> dict[str, Any] | None:
        path = record(task)
        if not path.is_file():
            return None
        done = json.loads(path.read_text(encoding="utf-8"))
        return done if "sha256" in done and _intact(out, done["sha256"]) else None

    measures: dict[str, dict[str, Any]] = {}
    features: dict[str, dict[str, float]] = {}
    lighting: dict[str, dict[str, Any]] = {}
    pending = []
    for task in tasks:
        done = finished(task)
        if done is None:
            pending.append(task)
        else:
            measures.update(done["measures"])
            features[task.exemplar] = done["features"]
            lighting.update(done.get("lighting", {}))
    results = executor.imap(render_exemplar, pending, "rendering")
    for task, rendered in zip(pending, results, strict=True):
        hashes = {}
        for stimulus_id, png, mask in rendered.images:
            files = [("images", png), ("masks", mask)]
            if stimulus_id in rendered.clean:
                (out / "clean").mkdir(exist_ok=True)
                files.append(("clean", rendered.clean[stimulus_id]))
            for folder, data in files:
                relative = f"{folder}/{stimulus_id}.png"
                write_bytes(out / relative, data)
                hashes[relative] = _sha256(data)
        write_text(record(task), json.dumps({"sha256": hashes, "measures": rendered.measures,
                                             "features": rendered.features,
                                             "lighting": rendered.lighting}, indent=1) + "\n")
        measures.update(rendered.measures)
        features[task.exemplar] = rendered.features
        lighting.update(rendered.lighting)
    return measures, features, lighting


def _sha256(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


# -- stage 3: contact sheets ----------------------------------------------------------------


def _sheets(out: Path, name: str, categories: list[str], exemplars: list[Exemplar],
            stimuli: list[Stimulus]) -> list[str]:
    """One contact sheet per category: the first image of each exemplar, labelled (and in a
    camouflaged set a second, ``<category>-clean.png``, of the clean renders, where a
    person can see the objects)."""
    import io

    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import write_bytes

    first: dict[str, Stimulus] = {}
    for s in stimuli:
        first.setdefault(s.exemplar, s)
    written = []
    kinds = [("", "image")] + ([("-clean", "clean")] if stimuli and stimuli[0].clean else [])
    for category in categories:
        members = [e for e in exemplars if e.category == category]
        for suffix, field in kinds:
            pictures = []
            for e in members:
                with Image.open(out / getattr(first[e.id], field)) as image:
                    pictures.append(image.convert("RGB").resize((160, 160),
                                                                Image.Resampling.LANCZOS))
            shown = " without camouflage" if suffix else ""
            sheet = contact_sheet(pictures, [f"{e.id} {e.role}" for e in members],
                                  title=f"{name}: category {category} ({len(members)} "
                                        f"exemplars){shown}")
            buffer = io.BytesIO()
            sheet.save(buffer, format="PNG", compress_level=6)
            relative = f"sheets/{category}{suffix}.png"
            write_bytes(out / relative, buffer.getvalue())
            written.append(relative)
    return written


def _observer(out: Path, name: str, seed: int, recipe: dict[str, Any], categories: list[str],
              exemplars: list[Exemplar], stimuli: list[Stimulus]) -> dict[str, Any] | None:
    """The fragment ideal observer's expected accuracy on the set as built so far (its images
    written, its manifest not yet); ``None`` for a set without training or test images."""
    from toolkit import __version__
    from toolkit.inference.study import expected_accuracy
    from toolkit.io import sha256_of

    if not {s.role for s in stimuli} >= set(ROLES):
        return None
    files = {p: sha256_of(out / p) for s in stimuli for p in s.files}
    return expected_accuracy(StimulusSet(out, name, seed, __version__, recipe, tuple(categories),
                                         tuple(exemplars), tuple(stimuli), files, sha256=""))


def _report(out: Path, name: str, recipe: dict[str, Any], categories: list[str],
            exemplars: list[Exemplar], stimuli: list[Stimulus], meshes: dict[str, Mesh],
            observer: dict[str, Any] | None = None) -> list[str]:
    """The set's report page (``report/``); its files, relative to the set."""
    from toolkit.io import is_part
    from toolkit.stimset.report import REPORT, write_set_report

    write_set_report(out / REPORT, out, name, recipe, categories, exemplars, stimuli, meshes,
                     observer)
    return sorted(p.relative_to(out).as_posix() for p in (out / REPORT).rglob("*")
                  if p.is_file() and not is_part(p))
