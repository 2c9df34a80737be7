"""Lineages founded by several G1 objects without a common ancestor (the paper's Figure 4)."""

import numpy as np
import pytest
from PIL import Image

from toolkit.io import read_mesh
from toolkit.meshcheck import check
from toolkit.phylogenesis.distribution import select_members
from toolkit.phylogenesis.familytree import family_tree
from toolkit.phylogenesis.lineage import (
    Ancestor,
    Generation,
    Recipe,
    RecipeError,
    evolve,
    load,
    save,
)
from toolkit.phylogenesis.selection import Target

FIGURE4 = "stimuli/recipes/figure4.toml"
SIX = ("gourd", "diamond", "mask", "apple", "rock", "cactus")


@pytest.fixture(scope="module")
def figure4(request):
    return evolve(Recipe.from_toml(request.config.rootpath / FIGURE4), jobs=2)


def test_figure4_g1_is_the_six_ancestors_and_g2_g3_descend_from_the_rock(figure4, request):
    assert figure4.generation(0) == []
    founders = figure4.generation(1)
    assert [s.id for s in founders] == [f"G1-{i}" for i in range(6)]
    assert all(s.parent is None and s.founder == s.id for s in founders)
    folder = request.config.rootpath / "stimuli" / "ancestors"
    for specimen, name in zip(founders, SIX, strict=True):
        committed = read_mesh(folder / f"{name}.obj")
        assert np.array_equal(specimen.mesh.vertices, committed.vertices), name
        assert np.array_equal(specimen.mesh.faces, committed.faces), name
    rock = founders[SIX.index("rock")]
    assert [s.parent for s in figure4.generation(2)] == [rock.id] * 3
    assert {s.parent for s in figure4.generation(3)} == {s.id for s in figure4.generation(2)}
    later = [s for s in figure4.specimens if s.generation > 1]
    assert len(later) == 3 + 9 and all(s.founder == rock.id for s in later)
    # No division in any generation: every descendant corresponds to the rock.
    assert all(np.array_equal(s.mesh.faces, rock.mesh.faces) for s in later)
    assert all(s.genotype is not None and not s.genotype.division.enabled for s in later)
    assert figure4.categories == {"rock": tuple(s.id for s in later)}


def test_figure4_descendants_changed(figure4):
    rock = figure4["G1-4"]
    for s in figure4.specimens:
        if s.generation > 1:
            assert np.abs(s.mesh.vertices - rock.mesh.vertices).max() > 1e-3, s.id


def test_figure4_descendants_are_sound(figure4):
    for s in figure4.specimens:
        if s.generation > 1:
            assert check(s.mesh).ok, (s.id, check(s.mesh).problems())


def test_one_default_generation_keeps_each_ancestor_yet_its_children_differ(request):
    # Figure 4's claim, in corresponding vertices (a vertex's move bounds the Hausdorff
    # distance from above): every child within 5 % of its parent's extent, and two siblings
    # apart by at least 3 % somewhere (a knob that one grew and the other did not).
    from dataclasses import replace

    from toolkit.phylogenesis.features import measure

    recipe = Recipe.from_toml(request.config.rootpath / FIGURE4)
    lineage = evolve(replace(recipe, generations=(Generation(),)), jobs=2)
    for parent in lineage.generation(1):
        extent = measure(parent.mesh)["extent"]
        a, b = lineage.children(parent.id)
        for child in (a, b):
            moved = np.linalg.norm(child.mesh.vertices - parent.mesh.vertices, axis=1).max()
            assert moved <= 0.05 * extent, (parent.id, child.id, moved / extent)
        apart = np.linalg.norm(a.mesh.vertices - b.mesh.vertices, axis=1).max()
        assert apart >= 0.03 * extent, (parent.id, apart / extent)


def test_figure4_lineage_file_and_family_tree(figure4, tmp_path):
    path = save(figure4, tmp_path)
    data, meshes = load(path)
    assert [f["name"] for f in data["recipe"]["founders"]] == list(SIX)
    assert set(meshes) == {s.id for s in figure4.specimens}
    assert Recipe.from_dict(data["recipe"]) == figure4.recipe  # `embryo select` regrows it
    tree = family_tree(figure4, tmp_path / "tree.png", thumbnail=40)
    with Image.open(tree) as image:  # three rows (G1-G3), none left empty for a G0
        height = image.height
    assert height == 16 + 3 * (40 + 40 // 2 + 20) + 40


def _small() -> Recipe:
    return Recipe(seed=3, founders=(Ancestor(kind="icosahedron", name="ico"),
                                    Ancestor(kind="embryo", seed=1, cycles=8)),
                  generations=(Generation(children=2, cycles=2, procreate=("ico",)),
                               Generation(children=2, cycles=2, procreate=("G2-1",))))


def test_procreate_names_founders_by_name_and_specimens_by_id():
    lineage = evolve(_small())
    assert [s.id for s in lineage.generation(1)] == ["G1-0", "G1-1"]
    assert len(lineage["G1-1"].mesh.faces) > 20 * len(lineage["G1-0"].mesh.faces)  # grown
    assert [s.parent for s in lineage.generation(2)] == ["G1-0", "G1-0"]
    assert [s.parent for s in lineage.generation(3)] == ["G2-1", "G2-1"]
    assert lineage.categories == {"ico": ("G2-0", "G2-1", "G3-0", "G3-1")}
    # The plan of each generation is found by its number, G2 first.
    assert lineage.recipe.first_generation == 2
    assert lineage.recipe.plan(3) is lineage.recipe.generations[1]
    with pytest.raises(RecipeError, match="no generation G1"):
        lineage.recipe.plan(1)


def test_more_candidates_follow_the_plan_of_their_generation():
    lineage = evolve(_small())
    chosen = select_members(lineage, "ico", "size", Target(kind="uniform"), 6, tolerance=1.0)
    grown = [s for s in chosen.lineage.specimens if s.id not in {x.id for x in
                                                                  lineage.specimens}]
    assert len(grown) >= 2 and all(s.generation == 3 and s.parent == "G2-1" for s in grown)


def test_bad_founder_recipes_are_refused_by_name(tmp_path):
    ico = Ancestor(kind="icosahedron", name="ico")
    with pytest.raises(RecipeError, match="'ancestor' and 'founders' are both given"):
        Recipe(ancestor=Ancestor(kind="embryo"), founders=(ico,))
    with pytest.raises(RecipeError, match="founder name 'ico' is used twice"):
        Recipe(founders=(ico, ico))
    with pytest.raises(RecipeError, match=r"names 'rok', which is no founder; expected one of "
                                          r"G1-0, ico"):
        Recipe(founders=(ico,), generations=(Generation(procreate=("rok",)),))
    with pytest.raises(RecipeError, match="no specimen of G2 and no founder of one"):
        evolve(Recipe(founders=(ico,), generations=(Generation(children=1, cycles=1),
                                                    Generation(procreate=("G2-7",)))))
    (tmp_path / "r.toml").write_text('[[founders]]\nkind = "icosahedron"\nname = "G1-0"\n')
    with pytest.raises(RecipeError, match=r"r.toml: setting 'founders\[0\].name' = 'G1-0' "
                                          "looks like a specimen id"):
        Recipe.from_toml(tmp_path / "r.toml")
    (tmp_path / "m.toml").write_text('[[founders]]\nkind = "mesh"\npath = "nowhere.obj"\n')
    recipe = Recipe.from_toml(tmp_path / "m.toml")  # paths are relative to the recipe
    assert recipe.founders[0].path == str(tmp_path / "nowhere.obj")


def test_a_generation_can_name_the_genes_that_mutate_in_it():
    ico = Ancestor(kind="icosahedron", name="ico")
    only_sources = ("sources.strength", "sources.direction")
    recipe = Recipe(founders=(ico,), division_until=0, generations=(
        Generation(children=3, cycles=2, mutation=2.0, genes=only_sources),
        Generation(children=1, cycles=2)))
    lineage = evolve(recipe)
    founder = lineage["G1-0"].genotype
    for child in lineage.generation(2):
        # Only the sources moved in G2; G3 mutates the recipe's genes, growth among them.
        assert child.genotype.growth == founder.growth
        assert child.genotype.movement == founder.movement
        assert child.genotype.sources != founder.sources
    assert any(g.genotype.growth != lineage[g.parent].genotype.growth
               for g in lineage.generation(3))
    with pytest.raises(RecipeError, match=r"setting 'genes': unknown gene "
                                          r"'growth\.speed'"):
        Generation(genes=("growth.speed",))
