"""Parameter objects written back as TOML read back equal."""

from __future__ import annotations

import math

import pytest

from toolkit.experiment.config import Config
from toolkit.params import toml_text, tomllib  # tomllib, or tomli on Python 3.10
from toolkit.stimset.recipe import Source


def test_a_config_round_trips_through_toml():
    config = Config()
    text = toml_text(config.to_dict())
    assert Config.from_dict(tomllib.loads(text)) == config
    assert "[text]" in text and "[simulate]" in text


def test_strings_with_quotes_newlines_and_unicode_survive():
    data = {"a": 'say "hi"\nthen \\ go', "b": "café ✓", "c": [1, 2.5, True], "d": {"e": {}}}
    assert tomllib.loads(toml_text(data)) == data


def test_nested_tables_and_special_floats():
    data = {"x": 1, "t": {"u": {"v": math.inf}, "w": [0.1, -2.0]}}
    back = tomllib.loads(toml_text(data))
    assert back["t"]["u"]["v"] == math.inf and back["t"]["w"] == [0.1, -2.0]


def test_what_has_no_toml_form_is_refused():
    with pytest.raises(TypeError, match="c: NoneType"):
        toml_text({"c": None})


def test_a_recipe_section_round_trips():
    source = Source(name="K", exemplars=10, train=6)
    assert Source.from_dict(tomllib.loads(toml_text(source.to_dict()))) == source
    lit = Source.from_dict({"name": "K", "luminance": {"kind": "normal", "mean": 0.2,
                                                       "sd": 0.02}})
    assert "contrast" not in lit.to_dict() and lit.to_dict()["luminance"]["mean"] == 0.2
    assert Source.from_dict(tomllib.loads(toml_text(lit.to_dict()))) == lit


def test_a_lineage_recipe_with_its_arrays_of_tables_round_trips(request):
    from toolkit.phylogenesis.lineage import Recipe

    recipe = Recipe.from_toml(request.config.rootpath / "stimuli/recipes/figure3.toml")
    text = toml_text(recipe.to_dict())
    assert text.count("[[generations]]") == 3
    assert Recipe.from_dict(tomllib.loads(text)) == recipe
    nested = {"g": [{"a": 1, "t": {"b": 2}}, {"a": 3, "t": {"b": 4}}]}
    assert tomllib.loads(toml_text(nested)) == nested
