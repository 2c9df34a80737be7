"""Lineages: family trees of specimens grown by virtual phylogenesis, and their categories.

An ancestor (the icosahedron, a grown embryo, or any closed triangle mesh) founds generation
G1 by procreating; in each later generation, selected specimens procreate again. A child
inherits its parent's mesh (and the tissue's material directions) and a mutated copy of its
parent's genotype, and grows further.

Instead of one ancestor, a recipe may list several ``founders`` that together *are* G1, with no
common ancestor (the paper's Figure 4: a gourd, a diamond, a face mask, an apple, a rock and a
cactus); then the recipe's first generation is G2, and ``procreate`` says which of them have
children.

Cell division (and cell death, which also changes the cells) happens only in generations up to
``division_until``, and there it is shared by siblings: the parent first develops with
division under its own genotype (the trunk), then each child mutates and grows on from the
trunk without dividing. So siblings always correspond, and with one ancestor every specimen
after ``division_until`` corresponds to every other vertex for vertex (the paper's Figure 3:
icosahedron -> G1 with division, G2 and G3 without; its Figure 6 takes principal components
over members of two categories at once). By default the descendants of each G1 founder form a
category (K and L in Figure 3).

Every specimen's randomness comes from ``SeedSequence(seed, spawn_key=(generation, index))``,
so a lineage is the same whatever the number of worker processes.

A child whose growth leaves no sound solid (its surface crosses itself) is not viable: its
mutation and growth are drawn again from ``spawn_key=(generation, index, attempt)``, up to
:data:`REDRAWS` times, and the specimen records how many draws it took (``redraws``). Only a
lineage that cannot be made sound that way is refused
(:class:`~toolkit.errors.UnsoundOutputError`), so no lineage is saved with an unsound mesh.
"""

from __future__ import annotations

import json
import re
import string
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from toolkit.errors import InputError, UnsoundOutputError
from toolkit.mesh import Mesh, icosahedron
from toolkit.morphogenesis import DEFAULT_CYCLES, Genotype, grow
from toolkit.parallel import Mapper
from toolkit.params import Params, choice, number
from toolkit.phylogenesis.mutation import Mutation, mutate


class RecipeError(InputError):
    """A recipe that is malformed, names an unknown setting, or holds a value out of range."""


@dataclass(frozen=True)
class _Settings(Params):
    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = RecipeError


SPECIMEN_ID = re.compile(r"G\d+-\d+")
"""How specimens are named: ``G<generation>-<index>``."""


@dataclass(frozen=True)
class Ancestor(_Settings):
    """Where the lineage starts (the ancestor, or one of several founders).

    ``icosahedron``; ``embryo`` (grown from ``seed`` for ``cycles``); or ``mesh``: the closed
    triangle mesh in ``path`` (relative to the recipe), with ``repair`` to fix what can be fixed
    safely (polygons split into triangles, duplicate vertices, inconsistent winding, small
    holes). A founder may have a ``name`` (``"rock"``) that ``procreate`` and the default
    category names use.
    """

    kind: str = choice("icosahedron", ("icosahedron", "embryo", "mesh"), "ancestor kind")
    name: str = ""
    path: str = ""
    repair: bool = False
    seed: int = number(0, 0, 2**32 - 1, "seed of an embryo ancestor")
    cycles: int = number(DEFAULT_CYCLES, 0, 400, "growth cycles of an embryo ancestor")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.kind == "mesh" and not self.path:
            raise RecipeError("setting 'ancestor.path' is empty; an ancestor of kind 'mesh' "
                              "needs the path of a closed triangle mesh")
        if SPECIMEN_ID.fullmatch(self.name):
            raise RecipeError(f"setting 'name' = {self.name!r} looks like a specimen id; "
                              "expected a word such as 'rock'")


@dataclass(frozen=True)
class Generation(_Settings):
    """One generation: who procreates, how many children each has, how long they grow.

    ``parents`` of each founder's lineage procreate (0: all of them), chosen at ``random`` or
    by ``feature`` (``prefer`` its ``high`` or ``low`` values). ``procreate`` first narrows the
    candidates: each entry names a specimen of the previous generation by its id (``G2-1``),
    or a whole lineage by its founder's id or name (``G1-4``, ``rock``); empty: everyone.
    ``genes`` names the genes that mutate in this generation, as :attr:`Mutation.genes` does
    (empty: the recipe's); founders that differ only in their sources differ in body plan,
    while their descendants also vary in growth.
    """

    children: int = number(2, 1, 1000, "children per parent")
    mutation: float = number(1.0, 0.0, 20.0, "mutation strength, times the recipe's")
    parents: int = number(0, 0, 100000, "parents per lineage (0: every specimen)")
    choose: str = choice("random", ("random", "feature"), "how parents are chosen")
    feature: str = "size"
    prefer: str = choice("high", ("high", "low"), "which feature values are chosen")
    cycles: int = number(10, 0, 400, "growth cycles (in a division generation: of the trunk)")
    differentiate: int = number(10, 0, 400, "cycles each child grows alone after a shared "
                                            "trunk (division generations)")
    procreate: tuple[str, ...] = ()
    genes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.genes:
            try:
                Mutation(genes=self.genes)
            except InputError as error:
                raise RecipeError(f"setting 'genes': {error}") from None


@dataclass(frozen=True)
class Category(_Settings):
    """A named set of specimens: the descendants of ``founder`` (and ``members`` named)."""

    name: str = "K"
    founder: str = ""
    members: tuple[str, ...] = ()
    include_founder: bool = False


@dataclass(frozen=True)
class Recipe(_Settings):
    """Everything that decides a lineage.

    It starts from one ``ancestor`` (G0), whose children are G1 and found its lineages; or
    from ``founders``, which are G1 themselves (``G1-0``, ``G1-1``, ... in order) and need not
    share an ancestor; then ``generations[0]`` describes G2. Either way ``generations[i]``
    describes generation ``first_generation + i`` (:meth:`plan`).
    """

    seed: int = number(0, 0, 2**32 - 1, "root seed")
    ancestor: Ancestor = Ancestor()
    founders: tuple[Ancestor, ...] = ()
    genotype: Genotype = field(default_factory=Genotype)
    generations: tuple[Generation, ...] = (
        Generation(children=2, cycles=DEFAULT_CYCLES, mutation=6.0),
        Generation(children=6), Generation(children=5))
    division_until: int = number(1, 0, 1000, "last generation in which cells divide")
    mutation: Mutation = field(default_factory=Mutation)
    categories: tuple[Category, ...] = ()

    FILE: ClassVar[str] = "recipe"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.founders:
            return
        if self.ancestor != Ancestor():
            raise RecipeError("settings 'ancestor' and 'founders' are both given; expected one "
                              "ancestor or several founders (who are G1)")
        names = [f.name for f in self.founders if f.name]
        for name in names:
            if names.count(name) > 1:
                raise RecipeError(f"founder name {name!r} is used twice; expected distinct "
                                  "names")
        first = self.generations[0].procreate if self.generations else ()
        known = set(names) | {f"G1-{i}" for i in range(len(self.founders))}
        for entry in first:
            if entry not in known:
                raise RecipeError(f"setting 'generations[0].procreate' names {entry!r}, which "
                                  "is no founder; expected one of "
                                  f"{', '.join(sorted(known, key=_natural))}")

    @property
    def first_generation(self) -> int:
        """The generation ``generations[0]`` describes: 2 with founders (who are G1), else 1."""
        return 2 if self.founders else 1

    def plan(self, generation: int) -> Generation:
        """The settings of ``generation`` (G1, G2, ...)."""
        index = generation - self.first_generation
        if not 0 <= index < len(self.generations):
            raise RecipeError(f"the recipe describes no generation G{generation}")
        return self.generations[index]

    @classmethod
    def from_toml(cls, path: str | Path) -> Recipe:
        """Read a recipe; errors name the file and the setting. A relative ancestor (or
        founder) path is taken relative to the recipe file."""
        recipe = super().from_toml(path)
        folder = Path(path).parent

        def resolved(ancestor: Ancestor) -> Ancestor:
            if ancestor.kind != "mesh" or Path(ancestor.path).is_absolute():
                return ancestor
            return replace(ancestor, path=str((folder / ancestor.path).resolve()))

        return replace(recipe, ancestor=resolved(recipe.ancestor),
                       founders=tuple(resolved(f) for f in recipe.founders))


@dataclass(frozen=True)
class Specimen:
    """One member of a lineage.

    ``genotype`` is None for a mesh-file ancestor, which has none.
    """

    id: str
    generation: int
    parent: str | None
    founder: str | None
    mesh: Mesh
    material: np.ndarray = field(repr=False)
    genotype: Genotype | None
    redraws: int = 0  # unviable draws (unsound growth) before this one

    def record(self) -> dict[str, Any]:
        out = {"id": self.id, "generation": self.generation, "parent": self.parent,
               "founder": self.founder, "cells": len(self.mesh.faces),
               "vertices": len(self.mesh.vertices),
               "genotype": self.genotype.to_dict() if self.genotype else None}
        if self.redraws:
            out["redraws"] = self.redraws
        return out


@dataclass(frozen=True)
class Lineage:
    """A family tree of specimens and the categories drawn from it."""

    recipe: Recipe
    specimens: tuple[Specimen, ...]
    categories: dict[str, tuple[str, ...]]

    def __getitem__(self, specimen_id: str) -> Specimen:
        for s in self.specimens:
            if s.id == specimen_id:
                return s
        raise KeyError(specimen_id)

    def generation(self, g: int) -> list[Specimen]:
        return [s for s in self.specimens if s.generation == g]

    def children(self, specimen_id: str) -> list[Specimen]:
        return [s for s in self.specimens if s.parent == specimen_id]


def _natural(specimen_id: str) -> tuple[int, int, int, str]:
    """Sort key: ids in generation and index order, names after them alphabetically."""
    if SPECIMEN_ID.fullmatch(specimen_id):
        g, i = (int(x) for x in specimen_id[1:].split("-"))
        return 0, g, i, ""
    return 1, 0, 0, specimen_id


def _name(index: int) -> str:
    """Category names as in the paper's Figure 3: K, L, M, ... then C26, C27, ..."""
    letters = string.ascii_uppercase[10:]
    return letters[index] if index < len(letters) else f"C{index}"


def load_ancestor(ancestor: Ancestor, genotype: Genotype) -> tuple[Mesh, np.ndarray | None,
                                                                  Genotype | None]:
    """The ancestor's mesh, its material directions (None: from its centroid) and genotype."""
    if ancestor.kind == "icosahedron":
        return icosahedron(), None, genotype
    if ancestor.kind == "embryo":
        from toolkit.morphogenesis import seeded

        embryo = seeded(ancestor.seed, cycles=ancestor.cycles, genotype=genotype)
        problems = _unsound(embryo.mesh)
        if problems:
            raise UnsoundOutputError(f"ancestor embryo (seed {ancestor.seed}, "
                                     f"{ancestor.cycles} cycles): {problems[0]}; expected a "
                                     "sound solid (another seed, or fewer cycles)")
        return embryo.mesh, embryo.material, embryo.genotype
    from toolkit.io import read_mesh
    from toolkit.phylogenesis.repair import repair, require_closed

    mesh = read_mesh(ancestor.path, triangulate=ancestor.repair)
    if ancestor.repair:
        mesh, _ = repair(mesh, ancestor.path)
    require_closed(mesh, ancestor.path)
    return mesh, None, genotype


@dataclass(frozen=True)
class Trunk:
    """A parent's shared development, with division, before its children diverge."""

    parent: Specimen
    cycles: int
    seed: int
    generation: int
    index: int
    switches: Genotype  # whose division and death switches the trunk follows


def develop_trunk(trunk: Trunk) -> tuple[Mesh, np.ndarray]:
    """Grow a parent further with division (module level, for worker processes)."""
    parent = trunk.parent
    genotype = parent.genotype or trunk.switches
    # A parent grown without division (a later generation) divides again if the recipe says so.
    genotype = replace(genotype, division=replace(genotype.division,
                                                  enabled=trunk.switches.division.enabled),
                       death=replace(genotype.death, enabled=trunk.switches.death.enabled))
    for attempt in range(REDRAWS + 1):
        key = (trunk.generation, 2**30, trunk.index) + ((attempt,) if attempt else ())
        sequence = np.random.SeedSequence(trunk.seed, spawn_key=key)
        embryo = grow(genotype, cycles=trunk.cycles, rng=np.random.default_rng(sequence),
                      start=parent.mesh, material=parent.material)
        problems = _unsound(embryo.mesh)
        if not problems:
            return embryo.mesh, embryo.material
    raise UnsoundOutputError(f"{parent.id}: its growth with division leaves {problems[0]} in "
                             f"each of {REDRAWS + 1} draws; expected a sound solid (fewer "
                             "cycles, or gentler growth genes)")


REDRAWS = 4
"""How many times an unviable child (or trunk) is drawn again before the lineage is refused."""


def _unsound(mesh: Mesh) -> list[str]:
    from toolkit.meshcheck import check

    return check(mesh).unsound()


@dataclass(frozen=True)
class Birth:
    """What a worker needs to grow one child."""

    id: str
    generation: int
    parent: str
    founder: str | None
    mesh: Mesh
    material: np.ndarray
    genotype: Genotype
    cycles: int
    seed: int
    index: int
    mutation: Mutation


def give_birth(birth: Birth) -> Specimen:
    """Mutate and grow one child without division (module level, for worker processes)."""
    for attempt in range(REDRAWS + 1):
        key = (birth.generation, birth.index) + ((attempt,) if attempt else ())
        mutation_seq, growth_seq = np.random.SeedSequence(birth.seed, spawn_key=key).spawn(2)
        genotype = mutate(birth.genotype, birth.mutation, np.random.default_rng(mutation_seq))
        # Death changes the cells too: neither happens here, so siblings keep corresponding.
        still = replace(genotype, division=replace(genotype.division, enabled=False),
                        death=replace(genotype.death, enabled=False))
        embryo = grow(still, cycles=birth.cycles, rng=np.random.default_rng(growth_seq),
                      start=birth.mesh, material=birth.material)
        problems = _unsound(embryo.mesh)
        if not problems:
            return Specimen(birth.id, birth.generation, birth.parent, birth.founder,
                            embryo.mesh, embryo.material, still, redraws=attempt)
    raise UnsoundOutputError(f"{birth.id}: growing it from {birth.parent} leaves {problems[0]} "
                             f"in each of {REDRAWS + 1} draws of its mutation; expected a sound "
                             "solid (fewer cycles, a smaller mutation, or gentler growth genes)")


def evolve(recipe: Recipe, jobs: int | None = 1, mapper: Mapper | None = None) -> Lineage:
    """Grow the lineage that ``recipe`` describes.

    Parameters
    ----------
    recipe : Recipe
    jobs : int, optional
        Worker processes for each generation's children (1: this process).
    mapper : callable, optional
        ``mapper(fn, items, label) -> list``, e.g. a build executor's ``map``; replaces
        ``jobs`` local processes.
    """
    from toolkit.parallel import mapper_for

    run = mapper or mapper_for(jobs)

    if recipe.founders:
        loaded = run(_load, [(f, recipe.genotype) for f in recipe.founders], "G1 founders")
        current = [Specimen(f"G1-{i}", 1, None, f"G1-{i}", mesh,
                            material if material is not None else _material(mesh), genotype)
                   for i, (mesh, material, genotype) in enumerate(loaded)]
    else:
        mesh, material, genotype = load_ancestor(recipe.ancestor, recipe.genotype)
        current = [Specimen("G0-0", 0, None, None, mesh,
                            material if material is not None else _material(mesh), genotype)]
    specimens = list(current)
    for g, plan in enumerate(recipe.generations, start=recipe.first_generation):
        parents = _choose_parents(current, plan, recipe, g)
        divide = g <= recipe.division_until
        if divide:
            trunks = run(develop_trunk, [Trunk(p, plan.cycles, recipe.seed, g, i,
                                               recipe.genotype)
                                         for i, p in enumerate(parents)], f"G{g} trunks")
        else:
            trunks = [(p.mesh, p.material) for p in parents]
        mutation = scaled(recipe.mutation, plan.mutation)
        if plan.genes:
            mutation = replace(mutation, genes=plan.genes)
        births: list[Birth] = []
        for parent, (start, start_material) in zip(parents, trunks, strict=True):
            for _ in range(plan.children):
                index = len(births)
                births.append(Birth(
                    id=f"G{g}-{index}", generation=g, parent=parent.id,
                    founder=parent.founder if g > 1 else f"G1-{index}", mesh=start,
                    material=start_material, genotype=parent.genotype or recipe.genotype,
                    cycles=plan.differentiate if divide else plan.cycles, seed=recipe.seed,
                    index=index, mutation=mutation))
        current = run(give_birth, births, f"G{g}")
        specimens.extend(current)
    categories = _categories(recipe, specimens)
    return Lineage(recipe, tuple(specimens), categories)


def scaled(mutation: Mutation, factor: float) -> Mutation:
    """``mutation`` with every strength (and the turn of sources) times ``factor``."""
    if factor == 1.0:
        return mutation
    from toolkit.phylogenesis.mutation import GeneRate

    def clip(x: float, hi: float) -> float:
        return min(x * factor, hi)

    return replace(mutation, strength=clip(mutation.strength, 2.0),
                   turn=clip(mutation.turn, 3.2),
                   rates=tuple(GeneRate(r.gene, clip(r.strength, 2.0)) for r in mutation.rates))


def _load(job: tuple[Ancestor, Genotype]) -> tuple[Mesh, np.ndarray | None, Genotype | None]:
    """:func:`load_ancestor` of one (founder, genotype) pair (module level, for workers)."""
    return load_ancestor(*job)


def _material(mesh: Mesh) -> np.ndarray:
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    return centred / np.linalg.norm(centred, axis=1, keepdims=True).clip(1e-12)


def _choose_parents(current: list[Specimen], plan: Generation, recipe: Recipe, g: int
                    ) -> list[Specimen]:
    """The specimens of the last generation that procreate, lineage by lineage."""
    if plan.procreate:
        current = _named(current, plan.procreate, recipe, g)
    if plan.parents == 0:
        return current
    rng = np.random.default_rng(np.random.SeedSequence(recipe.seed, spawn_key=(g, 2**31)))
    by_lineage: dict[str | None, list[Specimen]] = {}
    for s in current:
        by_lineage.setdefault(s.founder, []).append(s)
    chosen: list[Specimen] = []
    for members in by_lineage.values():
        k = min(plan.parents, len(members))
        if plan.choose == "random":
            picks = sorted(rng.choice(len(members), size=k, replace=False).tolist())
        else:
            from toolkit.phylogenesis.features import measure

            values = np.array([measure(s.mesh)[plan.feature] for s in members])
            order = np.argsort(-values if plan.prefer == "high" else values, kind="stable")
            picks = sorted(order[:k].tolist())
        chosen.extend(members[i] for i in picks)
    return chosen


def _named(current: list[Specimen], entries: tuple[str, ...], recipe: Recipe, g: int
           ) -> list[Specimen]:
    """The specimens of ``current`` that ``entries`` name: by id, or by founder id or name."""
    founder_id = {f.name: f"G1-{i}" for i, f in enumerate(recipe.founders) if f.name}
    chosen = set()
    for entry in entries:
        wanted = founder_id.get(entry, entry)
        hits = {s.id for s in current if wanted in (s.id, s.founder)}
        if not hits:
            raise RecipeError(f"generation G{g}: procreate names {entry!r}, which is no "
                              f"specimen of G{g - 1} and no founder of one")
        chosen |= hits
    return [s for s in current if s.id in chosen]


def _categories(recipe: Recipe, specimens: list[Specimen]) -> dict[str, tuple[str, ...]]:
    ids = {s.id for s in specimens}
    if not recipe.categories:
        founders = [s for s in specimens if s.generation == 1]
        descendants = {f.id: tuple(s.id for s in specimens if s.founder == f.id
                                   and s.generation > 1) for f in founders}
        if not recipe.founders:
            return {_name(i): descendants[f.id] for i, f in enumerate(founders)}
        # Founders: a category for each one that has descendants, by its name if it has one.
        return {recipe.founders[i].name or _name(i): descendants[f.id]
                for i, f in enumerate(founders) if descendants[f.id]}
    out = {}
    for cat in recipe.categories:
        members = list(cat.members)
        if cat.founder:
            if cat.founder not in ids:
                raise RecipeError(f"category '{cat.name}': founder '{cat.founder}' is not in "
                                  "the lineage")
            members += [s.id for s in specimens if _descends(s, cat.founder, specimens)]
            if cat.include_founder:
                members.insert(0, cat.founder)
        unknown = [m for m in members if m not in ids]
        if unknown:
            raise RecipeError(f"category '{cat.name}': specimen '{unknown[0]}' is not in the "
                              "lineage")
        out[cat.name] = tuple(dict.fromkeys(members))
    return out


def _descends(s: Specimen, ancestor_id: str, specimens: list[Specimen]) -> bool:
    parents = {x.id: x.parent for x in specimens}
    p = s.parent
    while p is not None:
        if p == ancestor_id:
            return True
        p = parents[p]
    return False


# -- files ----------------------------------------------------------------------------------


def save(lineage: Lineage, folder: str | Path, written: Mapping[str, str] | None = None
         ) -> Path:
    """Write ``folder/lineage.json`` and ``folder/meshes/<id>.obj``; returns the JSON path.

    The JSON holds the recipe, the tree (parents, generations, founders), every genotype,
    the categories and, for each mesh file, its path (relative to ``folder``) and sha256.
    Meshes are written first and the JSON last, so a complete ``lineage.json`` means a
    complete lineage. The meshes are not checked again: :func:`evolve` vouched for each when
    it was grown or loaded (checking 75 specimens costs about 6 s).

    Parameters
    ----------
    lineage : Lineage
    folder : path-like
    written : mapping of specimen id to path, optional
        Specimens whose meshes are already written (a stimulus set's exemplars, in its
        ``meshes/``), each path relative to ``folder``: the JSON names that file instead of a
        second copy.
    """
    from toolkit import __version__
    from toolkit.io import sha256_of, write_mesh, write_text

    folder = Path(folder)
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    written = dict(written or {})
    records = []
    for s in lineage.specimens:
        relative = written.get(s.id, f"meshes/{s.id}.obj")
        if s.id in written:
            path = folder / relative
        else:
            path = write_mesh(s.mesh, folder / relative, refuse_unsound=False)
        records.append({**s.record(), "mesh": relative, "sha256": sha256_of(path)})
    data = {"toolkit": "embryo-toolkit", "version": __version__,
            "recipe": lineage.recipe.to_dict(), "specimens": records,
            "categories": {k: list(v) for k, v in lineage.categories.items()}}
    return write_text(folder / "lineage.json", json.dumps(data, indent=2, sort_keys=True) + "\n")


def load(path: str | Path) -> tuple[dict[str, Any], dict[str, Mesh]]:
    """Read a lineage file and its meshes (checking each mesh's sha256).

    Returns the parsed JSON and the meshes by specimen id.
    """
    from toolkit.io import read_mesh, sha256_of

    path = Path(path)
    if path.is_dir():
        path = path / "lineage.json"
    if not path.is_file():
        raise InputError(f"lineage file not found: {path}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        records = data["specimens"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a lineage file ({exc})") from None
    meshes = {}
    for r in records:
        mesh_path = path.parent / r["mesh"]
        if not mesh_path.is_file():
            raise InputError(f"{path}: mesh file {r['mesh']} of specimen {r['id']} is missing")
        digest = sha256_of(mesh_path)
        if digest != r["sha256"]:
            raise InputError(f"{mesh_path}: sha256 {digest[:12]}... does not match the lineage "
                             f"file ({r['sha256'][:12]}...); the mesh was changed")
        meshes[r["id"]] = read_mesh(mesh_path)
    return data, meshes

