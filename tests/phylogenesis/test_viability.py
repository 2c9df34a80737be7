"""Unviable children: a child whose growth leaves no sound solid is drawn again, or refused.

Growth rarely leaves an unsound mesh, so these tests inject the verdict: the real check of
every other draw still runs, and what they test is what the lineage does with the verdict.
"""

import json

import numpy as np
import pytest

import toolkit.phylogenesis.lineage as lineage_module
from toolkit.errors import UnsoundOutputError
from toolkit.phylogenesis.lineage import Generation, Recipe, evolve

RECIPE = "seed = 1\ndivision_until = {until}\n[[generations]]\nchildren = 2\ncycles = 3\n"


def _recipe(until: int = 0) -> Recipe:
    return Recipe(seed=1, division_until=until,
                  generations=(Generation(children=2, cycles=3),))


def _failing(monkeypatch, calls_that_fail):
    """Make the viability check fail on the given calls (1-based), and run it otherwise."""
    real = lineage_module._unsound
    calls = []

    def verdict(mesh):
        calls.append(1)
        if calls_that_fail(len(calls)):
            return ["1 self-intersecting face pairs"]
        return real(mesh)

    monkeypatch.setattr(lineage_module, "_unsound", verdict)
    return calls


def test_an_unviable_child_is_drawn_again_and_its_siblings_are_untouched(monkeypatch):
    clean = evolve(_recipe(), jobs=1)
    _failing(monkeypatch, lambda call: call == 1)  # the first draw of G1-0
    redrawn = evolve(_recipe(), jobs=1)
    first, second = redrawn["G1-0"], redrawn["G1-1"]
    assert first.redraws == 1 and first.record()["redraws"] == 1
    assert not np.array_equal(first.mesh.vertices, clean["G1-0"].mesh.vertices)
    assert first.genotype != clean["G1-0"].genotype  # a new mutation, not a regrowth
    assert second.redraws == 0 and "redraws" not in second.record()
    assert np.array_equal(second.mesh.vertices, clean["G1-1"].mesh.vertices)


def test_a_lineage_that_cannot_be_made_sound_is_refused(monkeypatch):
    calls = _failing(monkeypatch, lambda call: True)
    with pytest.raises(UnsoundOutputError, match=r"^G1-0: growing it from G0-0 leaves 1 "
                                                 r"self-intersecting face pairs in each of 5 "):
        evolve(_recipe(), jobs=1)
    assert len(calls) == lineage_module.REDRAWS + 1


def test_an_unviable_trunk_is_drawn_again_or_refused(monkeypatch):
    _failing(monkeypatch, lambda call: call == 1)  # the trunk's first growth with division
    lineage = evolve(_recipe(until=1), jobs=1)
    assert len(lineage.generation(1)) == 2
    _failing(monkeypatch, lambda call: True)
    with pytest.raises(UnsoundOutputError, match=r"^G0-0: its growth with division leaves"):
        evolve(_recipe(until=1), jobs=1)


def test_evolve_exits_1_and_writes_nothing_when_no_draw_is_sound(cli, monkeypatch, tmp_path):
    recipe = tmp_path / "r.toml"
    recipe.write_text(RECIPE.format(until=0))
    _failing(monkeypatch, lambda call: True)
    status, out, err = cli("evolve", str(recipe), "--jobs", "1", "--out", str(tmp_path / "o"))
    assert status == 1 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "G1-0" in err and "self-intersecting" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.toml"]
    monkeypatch.undo()
    status, _, err = cli("evolve", str(recipe), "--jobs", "1", "--out", str(tmp_path / "o"))
    assert status == 0, err
    records = json.loads((tmp_path / "o" / "lineage.json").read_text())["specimens"]
    assert all("redraws" not in r for r in records)


def test_an_unsound_embryo_ancestor_is_refused(monkeypatch):
    from toolkit.phylogenesis.lineage import Ancestor

    recipe = Recipe(ancestor=Ancestor(kind="embryo", seed=3, cycles=5),
                    generations=(Generation(children=1, cycles=2),))
    _failing(monkeypatch, lambda call: True)
    with pytest.raises(UnsoundOutputError, match=r"^ancestor embryo \(seed 3, 5 cycles\): 1 "
                                                 "self-intersecting"):
        evolve(recipe, jobs=1)
