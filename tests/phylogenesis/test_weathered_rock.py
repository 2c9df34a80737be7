"""A mineral lineage: the committed rock weathers into a related family (the paper's first
named limitation: rocks change by erosion and sedimentation, not by growth)."""

from dataclasses import replace

import numpy as np
import pytest

from toolkit.meshcheck import check
from toolkit.phylogenesis.features import measure
from toolkit.phylogenesis.lineage import Recipe, evolve

RECIPE = "stimuli/recipes/weathered-rock.toml"


@pytest.fixture(scope="module")
def weathered(request):
    recipe = Recipe.from_toml(request.config.rootpath / RECIPE)
    # The recipe's genes and first generation, three sisters only (CI time).
    return recipe, evolve(replace(recipe, generations=(
        replace(recipe.generations[0], children=3),)), jobs=2)


def test_the_recipe_weathers_and_nothing_grows(weathered):
    recipe, _ = weathered
    genes = recipe.genotype
    assert genes.weathering.enabled and genes.weathering.durability > 0
    assert not any(g.enabled for g in (genes.growth, genes.movement, genes.elongation,
                                       genes.flattening, genes.invagination))
    assert recipe.division_until == 0


def test_the_rock_wears_rounder_yet_its_sisters_stay_related_and_differ(weathered):
    _, lineage = weathered
    rock, children = lineage.specimens[0], lineage.children(lineage.specimens[0].id)
    before = measure(rock.mesh)
    for child in children:
        assert check(child.mesh).ok
        assert np.array_equal(child.mesh.faces, rock.mesh.faces)  # vertex for vertex
        after = measure(child.mesh)
        # Edges worn: rounder and less curved, yet far from a ball (the rock is 0.68).
        assert before["compactness"] + 0.04 < after["compactness"] < 0.85
        assert after["curvature_std"] < before["curvature_std"]
        # Still the same stone: every vertex within a tenth of the rock's extent.
        moved = np.linalg.norm(child.mesh.vertices - rock.mesh.vertices, axis=1)
        assert moved.max() < 0.1 * before["extent"]
    # Each sister's own hard and soft patches: they wear differently.
    a, b, c = (s.mesh.vertices for s in children)
    assert min(np.abs(a - b).max(), np.abs(a - c).max(), np.abs(b - c).max()) > 1e-3

