import json

import numpy as np
import pytest
import trimesh

from conftest import pymeshlab_self_intersecting_faces
from toolkit.errors import InputError
from toolkit.io import write_mesh
from toolkit.mesh import Mesh
from toolkit.meshcheck import check
from toolkit.phylogenesis.lineage import (
    Ancestor,
    Category,
    Generation,
    Recipe,
    RecipeError,
    evolve,
    load,
    save,
)
from toolkit.phylogenesis.similarity import distance_matrix, mean_between, mean_within

FIGURE3 = "stimuli/recipes/figure3.toml"


@pytest.fixture(scope="module")
def figure3(request):
    path = request.config.rootpath / FIGURE3
    return evolve(Recipe.from_toml(path), jobs=2)


def test_figure3_recipe_builds_two_categories_of_at_least_30(figure3):
    assert set(figure3.categories) == {"K", "L"}
    assert all(len(m) >= 30 for m in figure3.categories.values())
    assert [len(figure3.generation(g)) for g in range(4)] == [1, 2, 12, 60]
    founders = figure3.generation(1)
    for name, founder in zip("KL", founders, strict=True):
        assert all(figure3[m].founder == founder.id for m in figure3.categories[name])


def test_every_specimen_after_the_last_division_generation_corresponds(figure3):
    later = [s for s in figure3.specimens if s.generation > 1]
    reference = later[0].mesh.faces
    assert all(np.array_equal(s.mesh.faces, reference) for s in later)
    assert len(figure3.generation(1)[0].mesh.faces) > 20 * len(figure3.generation(0)[0]
                                                               .mesh.faces)
    assert all(s.genotype is not None and not s.genotype.division.enabled for s in later)


def test_children_inherit_and_differ(figure3):
    child = figure3.generation(3)[0]
    parent = figure3[child.parent]
    sibling = next(s for s in figure3.children(parent.id) if s.id != child.id)
    assert child.genotype != parent.genotype and child.genotype != sibling.genotype
    d_parent = np.sqrt(((child.mesh.vertices - parent.mesh.vertices) ** 2).sum(1).mean())
    other = figure3.generation(3)[-1]
    d_other = np.sqrt(((child.mesh.vertices - other.mesh.vertices) ** 2).sum(1).mean())
    assert d_parent < d_other  # a child is more like its parent than like a distant cousin


def test_within_category_distances_are_smaller_than_between(figure3):
    ids = [m for members in figure3.categories.values() for m in members]
    meshes = [figure3[i].mesh for i in ids]
    d = distance_matrix(meshes, method="procrustes")
    k = list(range(len(figure3.categories["K"])))
    ell = list(range(len(k), len(ids)))
    assert mean_within(d, k) < mean_between(d, k, ell)
    assert mean_within(d, ell) < mean_between(d, k, ell)


def test_every_category_member_differs_from_its_nearest_relative(figure3):
    # The bar for visible within-category variation: each member's nearest relative
    # in its category at least 0.05 away (RMS vertex distance after rigid alignment), on
    # average. The recipe met it at 0.015 before its mutation and growth were raised.
    for name, members in figure3.categories.items():
        d = distance_matrix([figure3[m].mesh for m in members], method="procrustes")
        np.fill_diagonal(d, np.inf)
        assert d.min(axis=1).mean() >= 0.05, name
        assert np.percentile(d.min(axis=1), 10) > 0.02, name  # no near-twins either


def test_all_specimens_are_sound_solids(figure3):
    # Also the ones grown without division, which cannot rearrange or extrude cells.
    for s in figure3.specimens[1:]:
        report = check(s.mesh)
        assert report.ok, (s.id, report.problems())
        assert pymeshlab_self_intersecting_faces(s.mesh) == 0, s.id


def test_same_recipe_and_seed_give_identical_files(tmp_path, request):
    recipe = Recipe(seed=4, generations=(Generation(children=2, cycles=20, mutation=4.0,
                                                    differentiate=5),
                                         Generation(children=2, cycles=5)))
    a = save(evolve(recipe, jobs=1), tmp_path / "a")
    b = save(evolve(recipe, jobs=2), tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()
    for mesh in (tmp_path / "a" / "meshes").iterdir():
        assert mesh.read_bytes() == (tmp_path / "b" / "meshes" / mesh.name).read_bytes()
    other = save(evolve(Recipe(seed=5, generations=recipe.generations), jobs=1), tmp_path / "c")
    assert other.read_bytes() != a.read_bytes()


def test_lineage_file_holds_tree_genotypes_categories_and_hashes(tmp_path):
    recipe = Recipe(seed=1, generations=(Generation(children=2, cycles=15, differentiate=3),
                                         Generation(children=2, cycles=3)))
    lineage = evolve(recipe)
    save(lineage, tmp_path)
    data, meshes = load(tmp_path / "lineage.json")
    assert len(data["specimens"]) == 7 and set(meshes) == {s.id for s in lineage.specimens}
    record = {r["id"]: r for r in data["specimens"]}["G2-3"]
    assert record["parent"] == "G1-1" and record["founder"] == "G1-1"
    assert record["genotype"]["division"]["enabled"] is False
    assert data["categories"] == {"K": ["G2-0", "G2-1"], "L": ["G2-2", "G2-3"]}
    assert data["recipe"]["seed"] == 1
    # A changed mesh is caught by its hash.
    path = tmp_path / "meshes" / "G2-0.obj"
    path.write_text(path.read_text().replace("v ", "v  ", 1))
    with pytest.raises(InputError, match=r"sha256 .* does not match the lineage file"):
        load(tmp_path)


def _rock(tmp_path, subdivisions=3) -> Mesh:
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(0)
    v = np.array(sphere.vertices)
    bumps = rng.normal(size=(6, 3))
    bumps /= np.linalg.norm(bumps, axis=1, keepdims=True)
    v *= (1 + 0.25 * np.exp(3 * (v @ bumps.T - 1)).sum(axis=1))[:, None]
    return Mesh(v * [1.3, 0.8, 1.0], sphere.faces)


def test_any_closed_mesh_can_found_a_lineage(tmp_path):
    path = write_mesh(_rock(tmp_path), tmp_path / "rock.obj")
    recipe = Recipe(ancestor=Ancestor(kind="mesh", path=str(path)), division_until=0,
                    generations=(Generation(children=3, cycles=10, mutation=3.0),
                                 Generation(children=2, cycles=10)))
    lineage = evolve(recipe)
    rock = lineage.generation(0)[0]
    assert lineage[lineage.specimens[0].id].genotype is not None
    assert all(np.array_equal(s.mesh.faces, rock.mesh.faces) for s in lineage.specimens)
    assert all(check(s.mesh).ok for s in lineage.specimens[1:])
    moved = [np.abs(s.mesh.vertices - rock.mesh.vertices).max() for s in lineage.specimens[1:]]
    assert min(moved) > 1e-3  # every descendant changed shape


def test_an_open_mesh_is_refused_clearly_and_a_split_stl_is_repaired(tmp_path):
    rock = _rock(tmp_path)
    open_path = write_mesh(Mesh(rock.vertices, rock.faces[40:]), tmp_path / "open.obj",
                           refuse_unsound=False)
    recipe = Recipe(ancestor=Ancestor(kind="mesh", path=str(open_path)),
                    generations=(Generation(children=1, cycles=2),))
    with pytest.raises(InputError, match=r"open.obj: not closed .*expected one closed"):
        evolve(recipe)
    with pytest.raises(InputError, match="cannot be repaired safely"):
        evolve(Recipe(ancestor=Ancestor(kind="mesh", path=str(open_path), repair=True),
                      generations=recipe.generations))
    stl = write_mesh(rock, tmp_path / "rock.stl")  # STL keeps each corner apart
    split = Recipe(ancestor=Ancestor(kind="mesh", path=str(stl)),
                   generations=(Generation(children=1, cycles=2),))
    with pytest.raises(InputError, match=r"rock\.stl: not closed"):
        evolve(split)
    repaired = evolve(Recipe(ancestor=Ancestor(kind="mesh", path=str(stl), repair=True),
                             division_until=0, generations=split.generations))
    assert len(repaired.specimens[0].mesh.vertices) == len(rock.vertices)


def test_parents_chosen_by_a_feature():
    recipe = Recipe(seed=2, generations=(
        Generation(children=2, cycles=15, differentiate=4, mutation=4.0),
        Generation(children=3, cycles=3),
        Generation(children=2, cycles=2, parents=1, choose="feature", feature="volume")))
    lineage = evolve(recipe)
    parents = {s.parent for s in lineage.generation(3)}
    for founder in lineage.generation(1):  # in each lineage, the largest G2 procreates
        mine = [s for s in lineage.generation(2) if s.founder == founder.id]
        assert max(mine, key=lambda s: s.mesh.volume).id in parents
    assert len(parents) == 2


def test_named_categories_and_bad_recipes(tmp_path):
    recipe = Recipe(seed=1, generations=(Generation(children=2, cycles=10, differentiate=2),
                                         Generation(children=2, cycles=2)),
                    categories=(Category(name="A", founder="G1-0", include_founder=True),
                                Category(name="B", members=("G2-2", "G2-3"))))
    lineage = evolve(recipe)
    assert lineage.categories == {"A": ("G1-0", "G2-0", "G2-1"), "B": ("G2-2", "G2-3")}
    bad = Recipe(generations=recipe.generations, categories=(Category(name="X",
                                                                      founder="G9-9"),))
    with pytest.raises(RecipeError, match="founder 'G9-9' is not in the lineage"):
        evolve(bad)
    (tmp_path / "r.toml").write_text("seed = 1\n[[generations]]\nchildren = 2\nkids = 3\n")
    with pytest.raises(RecipeError, match=r"r.toml: unknown setting 'generations\[0\].kids'"):
        Recipe.from_toml(tmp_path / "r.toml")
    (tmp_path / "m.toml").write_text('[ancestor]\nkind = "mesh"\n')
    with pytest.raises(RecipeError, match="needs the path of a closed triangle mesh"):
        Recipe.from_toml(tmp_path / "m.toml")
    json.dumps(recipe.to_dict())


def test_committed_recipes_parse_and_their_ancestors_are_sound(request):
    from toolkit.io import read_mesh
    from toolkit.params import read_toml

    folder = request.config.rootpath / "stimuli" / "recipes"
    recipes = sorted(folder.glob("*.toml"))
    assert len(recipes) >= 2
    for path in recipes:
        if "lineage" in read_toml(path, "recipe"):  # a stimulus-set recipe: tests/stimset
            continue
        recipe = Recipe.from_toml(path)
        if recipe.ancestor.kind == "mesh":
            assert check(read_mesh(recipe.ancestor.path)).ok, path


def test_polygon_meshes_are_refused_unless_repaired(tmp_path):
    box = trimesh.creation.box()
    quads = [f"v {x!r} {y!r} {z!r}" for x, y, z in box.vertices.tolist()]
    # The box's triangles pair up into its six square faces.
    order = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    quads += ["f " + " ".join(str(i + 1) for i in q) for q in order]
    path = tmp_path / "cube.obj"
    path.write_text("\n".join(quads) + "\n")
    steps = (Generation(children=1, cycles=2),)
    with pytest.raises(InputError, match="face has 4 vertices; expected triangles"):
        evolve(Recipe(ancestor=Ancestor(kind="mesh", path=str(path)), generations=steps))
    lineage = evolve(Recipe(ancestor=Ancestor(kind="mesh", path=str(path), repair=True),
                            division_until=0, generations=steps))
    assert len(lineage.specimens[0].mesh.faces) == 12
