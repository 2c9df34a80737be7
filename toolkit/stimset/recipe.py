"""The recipe of a stimulus set: categories, exemplars, variation, rendering, counterbalancing.

A recipe is TOML; every setting is validated and an unknown one is named by its dotted path.
Paths in it are relative to the recipe file. The demo (``stimuli/recipes/demo.toml``)::

    name = "demo"
    seed = 1
    lineage = "figure3.toml"        # a virtual-phylogenesis recipe (categories K and L)

    [[categories]]
    name = "K"                      # source "lineage": members of the lineage's category K
    exemplars = 30
    train = 20                      # 20 exemplars for training, the other 10 for test

    [[categories]]
    name = "L"
    feature = "size"                # choose the members so that size ...
    target = { kind = "bimodal" }   # ... is bimodal (the paper's Protocol 2.2)

    [rendering]
    views_train = 2                 # images per training exemplar, each its own view
    [rendering.vary]
    azimuth = [0.0, 360.0]          # uniform ranges, drawn per image from its seed

How big an object appears is set in one of three ways:

- by default its largest extent is a fraction of the image, drawn per image from
  ``rendering.vary.fill`` (or an extent in degrees from ``rendering.vary.degrees``), or fixed
  by ``rendering.scene.size.pixels`` or ``degrees``: every object the same size in the image,
  whatever its own size;
- at a world scale, ``rendering.scene.size.pixels_per_unit`` (or ``degrees_per_unit``) per
  unit of mesh coordinates: the object's own size reaches the image;
- per exemplar, from a category's ``image_size`` target (a distribution as ``target`` is, in
  ``rendering.size_unit``, pixels or degrees, every setting of its shape given): every view
  of an exemplar has the same largest extent, and the exemplars of each role take the
  target's quantiles in an order drawn from the seed, so that training and test exemplars
  each follow the target (``stimuli/recipes/bimodal-size.toml``).

How light or dark an object looks, and how deep its shading, can be drawn per exemplar the
same way: a category's ``luminance`` target (the object's mean relative luminance in its
images, 0 to 1) and ``contrast`` target (its RMS contrast, the standard deviation of
luminance over the mean), each a distribution as ``image_size`` is. Every view of an exemplar
is relit to show its values (:mod:`toolkit.stimset.photometry`; the backdrop is left as it
is), and the exemplars of each role take the targets' quantiles (``stimuli/recipes/
luminance.toml``). A camouflaged backdrop is not lit either, so there a luminance target sets
the object (and its distractors, lit alike) lighter or darker than its surround.

A category's ``source`` is one of

``lineage``
    Members of category ``category`` (default: the category's name) of the lineage; with
    ``feature``, members chosen so that the feature follows ``target``, growing more
    candidates when the lineage has too few.
``meshes``
    Closed triangle mesh files: ``paths``, each a file or a glob pattern.
``pca``
    New shapes drawn from the principal-component space of the lineage category
    ``category``: each component's weight normal with ``spread`` standard deviations.
``morph``
    Shapes morphed between the two lineage specimens ``between``, at positions evenly
    spaced over ``t``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from toolkit.errors import InputError
from toolkit.params import Params, choice, number, read_toml
from toolkit.phylogenesis.selection import Target
from toolkit.rendering.scene import TEXTURES, Scene
from toolkit.stimset.counterbalance import Design

SOURCES: tuple[str, ...] = ("lineage", "meshes", "pca", "morph")

PHOTOMETRIC: dict[str, tuple[float, float]] = {"luminance": (0.0, 1.0), "contrast": (0.0, 4.0)}
"""The photometric targets a category may set, with the open range each target's values
must keep within."""

PER_EXEMPLAR: tuple[str, ...] = ("image_size", *PHOTOMETRIC)
"""A category's targets drawn per exemplar (none unless given)."""


class RecipeError(InputError):
    """A stimulus-set recipe that is malformed or names an unknown or bad setting."""


@dataclass(frozen=True)
class _Settings(Params):
    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = RecipeError


def _check_span(name: str, span: tuple[float, float], lo: float, hi: float) -> None:
    a, b = span
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= b <= hi):
        raise RecipeError(f"setting '{name}' = {list(span)!r}; expected [low, high] with "
                          f"{lo} <= low <= high <= {hi}")


@dataclass(frozen=True)
class Source(_Settings):
    """One category of the set and where its exemplars come from (see the module docs)."""

    name: str = "K"
    source: str = choice("lineage", SOURCES, "where the exemplars come from")
    category: str = ""
    paths: tuple[str, ...] = ()
    between: tuple[str, ...] = ()
    t: tuple[float, float] = (0.0, 1.0)
    spread: float = number(1.0, 1e-6, 10.0, "PCA weights' standard deviation, in sds")
    components: int = number(0, 0, 10000, "PCA components varied (0: all)")
    exemplars: int = number(30, 1, 100000, "exemplars in the category")
    train: int = number(20, 0, 100000, "exemplars for training; the rest are for test")
    feature: str = ""
    target: Target = field(default_factory=Target)
    tolerance: float = number(0.15, 0.0, 1.0, "largest KS distance to the target")
    distinct: float = number(0.0, 0.0, 10.0, "least Procrustes distance between exemplars")
    image_size: Target = field(default_factory=Target)
    luminance: Target = field(default_factory=Target)
    contrast: Target = field(default_factory=Target)

    def __post_init__(self) -> None:
        super().__post_init__()
        where = f"category '{self.name}'"
        if not self.name or not self.name.replace("_", "").isalnum():
            raise RecipeError(f"category name {self.name!r}; expected letters, digits or '_'")
        if self.train > self.exemplars:
            raise RecipeError(f"{where}: train = {self.train} exceeds exemplars = "
                              f"{self.exemplars}; expected at most that many")
        if self.source == "meshes" and not self.paths:
            raise RecipeError(f"{where}: source 'meshes' needs 'paths' (mesh files or globs)")
        if self.source == "morph" and len(self.between) != 2:
            raise RecipeError(f"{where}: source 'morph' needs 'between' = two lineage "
                              f"specimen ids; got {list(self.between)!r}")
        if self.feature and self.source != "lineage":
            raise RecipeError(f"{where}: 'feature' selection needs source 'lineage'; got "
                              f"{self.source!r}")
        if self.distinct and (self.source != "lineage" or self.feature):
            raise RecipeError(f"{where}: 'distinct' chooses lineage members by shape; it needs "
                              "source 'lineage' without 'feature'")
        _check_span(f"categories.{self.name}.t", self.t, 0.0, 1.0)
        if self.feature:
            from toolkit.phylogenesis.features import FEATURES

            if self.feature not in FEATURES:
                raise RecipeError(f"{where}: unknown feature {self.feature!r}; expected one "
                                  f"of {', '.join(FEATURES)}")

    def to_dict(self) -> dict[str, Any]:
        """As :meth:`Params.to_dict`, but a per-exemplar target the category does not set is
        left out (its default is "none"; written out, it would read back as a target given
        without its settings)."""
        return {name: value for name, value in super().to_dict().items()
                if name not in PER_EXEMPLAR or getattr(self, name) != Target()}

    @classmethod
    def from_dict(cls, data: Any, where: str = "") -> Source:
        source = super().from_dict(data, where)
        for name in PER_EXEMPLAR:
            target = getattr(source, name)
            # Given but equal to the default (``{ kind = "bimodal" }``): not "no target".
            if name in data and target == Target():
                raise RecipeError(f"category '{source.name}': {name} kind '{target.kind}' "
                                  f"needs {' and '.join(target.unset)}; expected every "
                                  "setting of its shape")
        return source

    @property
    def lineage_category(self) -> str:
        return self.category or self.name

    @property
    def sized(self) -> bool:
        """Whether the category draws its exemplars' image sizes from ``image_size``."""
        return self.image_size != Target()

    @property
    def photometric(self) -> tuple[str, ...]:
        """The photometric measures (``luminance``, ``contrast``) the category targets."""
        return tuple(name for name in PHOTOMETRIC if getattr(self, name) != Target())


@dataclass(frozen=True)
class Vary(_Settings):
    """Per-image distributions: each image draws these uniformly from its own seed."""

    azimuth: tuple[float, float] = (0.0, 360.0)
    elevation: tuple[float, float] = (-15.0, 30.0)
    roll: tuple[float, float] = (0.0, 0.0)
    fill: tuple[float, float] = (0.6, 0.75)
    degrees: tuple[float, float] = (0.0, 0.0)
    texture_seed: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_span("rendering.vary.azimuth", self.azimuth, -360.0, 360.0)
        _check_span("rendering.vary.elevation", self.elevation, -90.0, 90.0)
        _check_span("rendering.vary.roll", self.roll, -360.0, 360.0)
        _check_span("rendering.vary.fill", self.fill, 0.01, 1.0)
        _check_span("rendering.vary.degrees", self.degrees, 0.0, 170.0)


@dataclass(frozen=True)
class Rendering(_Settings):
    """How each exemplar becomes images: the base scene, camouflage, views, variation."""

    scene: Scene = field(default_factory=Scene)
    camouflage: bool = False
    texture: str = choice("leafy", TEXTURES, "camouflage texture")
    distractors: int = number(0, 0, 64, "camouflage distractor objects")
    views_train: int = number(2, 1, 1000, "images per training exemplar")
    views_test: int = number(1, 1, 1000, "images per test exemplar")
    vary: Vary = field(default_factory=Vary)
    size_unit: str = choice("pixels", ("pixels", "degrees"), "unit of categories' image_size")

    def __post_init__(self) -> None:
        super().__post_init__()
        size = self.scene.size
        fixed = [f"rendering.scene.size.{name}" for name in size.given()]
        if fixed and self.vary.degrees[1] > 0:
            raise RecipeError(f"setting 'rendering.vary.degrees' draws each image's extent, but "
                              f"'{fixed[0]}' fixes it; expected one of them")

    def extent_pixels(self, value: float) -> float:
        """An extent in ``size_unit`` as pixels (with the scene's monitor for degrees)."""
        if self.size_unit == "degrees":
            return self.scene.size.monitor.pixels_for_degrees(value)
        return value


@dataclass(frozen=True)
class Continuum(_Settings):
    """Test items along morphs between two categories, for a psychometric function.

    Continuum ``p`` morphs the ``p``-th test exemplar of the first category of ``between``
    into the ``p``-th test exemplar of the second (their meshes must correspond vertex for
    vertex, as a lineage's descendants of one ancestor do), at ``levels`` positions evenly
    spaced from 0 (the first) to 1 (the second). Each morph is a test exemplar of the
    category whose end it is nearer (``levels`` is even, so none lies halfway), with
    ``rendering.views_test`` images, and keeps its morph level in the manifest and in every
    data row (``morph_level``). Morphs are always test items, whatever the counterbalancing.
    With ``views = "shared"`` (the default) every level of a continuum is rendered from the
    same views (viewpoint, size and texture), so that along it only the shape changes; with
    ``"own"`` each morph draws its own, as any other exemplar does.
    """

    between: tuple[str, ...] = ()
    levels: int = number(8, 2, 100, "morph levels from one category to the other")
    pairs: int = number(4, 1, 10000, "continua, each between a test exemplar of each category")
    views: str = choice("shared", ("shared", "own"), "views of a continuum's levels")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.between and len(self.between) != 2:
            raise RecipeError(f"setting 'between' = {list(self.between)!r}; "
                              "expected two category names")
        if self.levels % 2:
            raise RecipeError(f"setting 'levels' = {self.levels}; expected an even "
                              "number, so that no morph lies halfway between the categories")


@dataclass(frozen=True)
class SetRecipe(_Settings):
    """Everything that decides a stimulus set."""

    FILE: ClassVar[str] = "stimulus-set recipe"

    name: str = "stimuli"
    seed: int = number(0, 0, 2**32 - 1, "root seed of the set")
    lineage: str = ""
    categories: tuple[Source, ...] = ()
    rendering: Rendering = field(default_factory=Rendering)
    counterbalance: Design = field(default_factory=Design)
    continuum: Continuum = field(default_factory=Continuum)

    def __post_init__(self) -> None:
        super().__post_init__()
        names = [c.name for c in self.categories]
        if len(names) < 2:
            raise RecipeError(f"recipe has {len(names)} categories; expected at least 2 "
                              "[[categories]] tables")
        if len(set(names)) != len(names):
            raise RecipeError(f"category names {names}; expected each name once")
        needs = [c.name for c in self.categories if c.source != "meshes"]
        if needs and not self.lineage:
            raise RecipeError(f"categories {needs} come from a lineage; expected 'lineage' = "
                              "the path of a virtual-phylogenesis recipe")
        for category in self.categories:
            if category.sized:
                _check_image_size(category, self.rendering)
            _check_photometric(category, self.rendering)
        _check_folds(self)
        _check_continuum(self)


def _check_continuum(recipe: SetRecipe) -> None:
    """Refuse a continuum between categories the recipe lacks or with too few test
    exemplars to pair."""
    between = recipe.continuum.between
    if not between:
        return
    by_name = {c.name: c for c in recipe.categories}
    for name in between:
        if name not in by_name:
            raise RecipeError(f"setting 'continuum.between' names category '{name}'; "
                              f"expected one of {', '.join(by_name)}")
    if between[0] == between[1]:
        raise RecipeError(f"setting 'continuum.between' = {list(between)!r}; expected two "
                          "different categories")
    pairs = recipe.continuum.pairs
    for name in between:
        tests = by_name[name].exemplars - by_name[name].train
        if tests < pairs:
            raise RecipeError(f"setting 'continuum.pairs' = {pairs}, but category '{name}' "
                              f"has {tests} test exemplars; expected at least one per "
                              "continuum")


def _check_folds(recipe: SetRecipe) -> None:
    """Refuse a rotation of roles the set could not serve (the checks assignments make,
    here before anything is built)."""
    folds = recipe.counterbalance.folds
    if not folds:
        return
    views = recipe.rendering
    if views.views_train != views.views_test:
        raise RecipeError(f"setting 'counterbalance.folds' = {folds} rotates the exemplars' "
                          f"roles, so each needs as many images; expected views_train = "
                          f"views_test (got {views.views_train} and {views.views_test})")
    few = [c for c in recipe.categories if c.exemplars < folds]
    if few:
        raise RecipeError(f"category '{few[0].name}' has {few[0].exemplars} exemplars; "
                          f"expected at least one per fold ({folds} folds)")


def _check_image_size(category: Source, rendering: Rendering) -> None:
    """Refuse an ``image_size`` target that leaves a setting to a pool (there is none), that
    another size setting contradicts, or whose sizes would not fit the image."""
    from toolkit.phylogenesis.selection import quantile

    where = f"category '{category.name}': image_size"
    target = category.image_size
    if target.unset:
        raise RecipeError(f"{where} kind '{target.kind}' needs {' and '.join(target.unset)} "
                          f"(in {rendering.size_unit}); expected every setting of its shape")
    size = rendering.scene.size
    scaled = size.given(size.SCALES)
    if scaled or rendering.vary.degrees[1] > 0:
        other = (f"rendering.scene.size.{scaled[0]}" if scaled else "rendering.vary.degrees")
        raise RecipeError(f"{where} sets each exemplar's extent, but '{other}' sets it too; "
                          "expected one of them")
    # The draws are the target's quantiles within each role (build._image_sizes): check the
    # farthest ones, which the smaller role reaches.
    fewest = min(n for n in (category.train, category.exemplars - category.train) if n > 0)
    extremes = quantile(target, [0.5 / fewest, 1.0 - 0.5 / fewest])
    low, high = (rendering.extent_pixels(float(v)) for v in extremes)
    side = min(rendering.scene.width, rendering.scene.height)
    if not (low >= 1.0 and high <= side):
        raise RecipeError(f"{where} reaches {extremes[0]:.4g} to {extremes[1]:.4g} "
                          f"{rendering.size_unit} ({low:.1f} to {high:.1f} px); expected "
                          f"extents from 1 px to the image's smaller side, {side} px")


def _check_photometric(category: Source, rendering: Rendering) -> None:
    """Refuse a ``luminance`` or ``contrast`` target with a setting left to a pool (there is
    none), whose values leave the measure's range, or that the scene's light cannot reach."""
    from toolkit.phylogenesis.selection import quantile

    for name in category.photometric:
        where = f"category '{category.name}': {name}"
        target = getattr(category, name)
        if target.unset:
            raise RecipeError(f"{where} kind '{target.kind}' needs "
                              f"{' and '.join(target.unset)}; expected every setting of its "
                              "shape")
        # The draws are the target's quantiles within each role, as for image sizes; the
        # settings themselves are in the measure's units too (0 to 1, not 0 to 255).
        fewest = min(n for n in (category.train, category.exemplars - category.train) if n > 0)
        drawn = [float(v) for v in quantile(target, [0.5 / fewest, 1.0 - 0.5 / fewest])]
        given = [v for v in (target.low, target.high, target.mean, *target.modes,
                             *target.edges) if not math.isnan(v)]
        low, high = min(drawn + given), max(drawn + given)
        lo, hi = PHOTOMETRIC[name]
        if not lo < low <= high < hi:
            raise RecipeError(f"{where} reaches {low:.4g} to {high:.4g}; expected values "
                              f"between {lo:g} and {hi:g} (exclusive)")
    light = rendering.scene.lighting
    unlit = light.ambient + sum(lamp.intensity for lamp in light.lights) <= 0
    if category.photometric and (unlit or ("contrast" in category.photometric
                                           and not light.lights)):
        raise RecipeError(f"category '{category.name}': {' and '.join(category.photometric)} "
                          "relight the scene, but 'rendering.scene.lighting' has no light"
                          + ("" if unlit else " from a lamp")
                          + "; expected ambient light or a lamp (a lamp for contrast)")


@dataclass(frozen=True)
class RecipeFile:
    """A recipe as read from disk: the settings, the folder its paths are relative to, and
    the raw tables (of it and of its lineage recipe) that the manifest records."""

    recipe: SetRecipe
    base: Path
    record: dict[str, Any]

    def resolve(self, relative: str) -> Path:
        path = Path(relative)
        return path if path.is_absolute() else self.base / path


def read_recipe(path: str | Path, seed: int | None = None) -> RecipeFile:
    """Read and validate a stimulus-set recipe (and its lineage recipe, if any).

    Parameters
    ----------
    path : path-like
        The TOML file.
    seed : int, optional
        Replaces the recipe's seed.
    """
    from dataclasses import replace

    path = Path(path)
    recipe = SetRecipe.from_toml(path)
    raw = read_toml(path, SetRecipe.FILE, RecipeError)
    if seed is not None:
        if not 0 <= seed < 2**32:
            raise RecipeError(f"seed {seed}; expected 0..{2**32 - 1}")
        recipe = replace(recipe, seed=seed)
        raw = {**raw, "seed": seed}
    record: dict[str, Any] = {"file": path.name, "set": raw}
    if recipe.lineage:
        from toolkit.phylogenesis.lineage import Recipe

        lineage_path = Path(recipe.lineage)
        lineage_path = lineage_path if lineage_path.is_absolute() else path.parent / lineage_path
        Recipe.from_toml(lineage_path)  # validate now, before anything is built
        record["lineage"] = read_toml(lineage_path, "lineage recipe")
    return RecipeFile(recipe, path.parent.resolve(), record)
