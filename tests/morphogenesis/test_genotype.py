import json
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toolkit.morphogenesis import Death, Genotype, GenotypeError, Growth, Source, Species


def test_default_genotype_round_trips_through_json_exactly():
    g = Genotype()
    text = g.to_json()
    assert Genotype.from_json(text) == g
    assert Genotype.from_json(text).to_json() == text


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_genotypes_round_trip(seed):
    g = Genotype.random(seed)
    assert Genotype.from_json(g.to_json()) == g


def test_random_varies_only_source_locations_and_strengths():
    base = Genotype()
    a, b = Genotype.random(1), Genotype.random(2)
    assert a != b
    for f in fields(Genotype):
        if f.name != "sources":
            assert getattr(a, f.name) == getattr(base, f.name)
    for sa, sb, s0 in zip(a.sources, b.sources, base.sources, strict=True):
        assert sa.species == s0.species and sa.width == s0.width
        assert sa.direction != sb.direction and sa.strength != sb.strength
        assert np.isclose(np.linalg.norm(sa.direction), 1.0)


def test_random_is_reproducible_and_touches_no_global_state():
    # The legacy global generator is read here on purpose, to show nothing draws from it.
    np.random.seed(0)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    assert Genotype.random(5) == Genotype.random(np.random.default_rng(5))
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_unknown_gene_is_named():
    data = Genotype().to_dict()
    data["growth"]["speed"] = 1.0
    with pytest.raises(GenotypeError, match=r"unknown gene 'growth.speed'; expected one of"):
        Genotype.from_dict(data)
    data = Genotype().to_dict()
    data["colour"] = "red"
    with pytest.raises(GenotypeError, match=r"unknown gene 'colour'"):
        Genotype.from_dict(data)


def test_out_of_range_value_is_named_with_its_range():
    data = Genotype().to_dict()
    data["sources"][2]["strength"] = 9.0
    with pytest.raises(GenotypeError, match=r"gene 'sources\[2\].strength' = 9.0 is out of "
                                            r"range; expected a value in \[0.0, 4.0\]"):
        Genotype.from_dict(data)


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("growth", "rate"), "fast", "expected a number"),
        (("division", "enabled"), 1, "expected true or false"),
        (("movement", "morphogen"), 1.5, "expected an integer"),
        (("death",), [1, 2], "expected a table of genes"),
        (("sources",), {"a": 1}, "expected a list"),
    ],
)
def test_wrong_types_are_rejected(path, value, message):
    data = Genotype().to_dict()
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    with pytest.raises(GenotypeError, match=message):
        Genotype.from_dict(data)


def test_malformed_json_names_the_file_and_position():
    with pytest.raises(GenotypeError, match=r"g.json: not valid JSON \(.* line 1 column"):
        Genotype.from_json("{not json", "g.json")


def test_processes_must_name_existing_species():
    with pytest.raises(GenotypeError, match="names a missing species"):
        Genotype(growth=Growth(morphogen=5))
    with pytest.raises(GenotypeError, match="at least 2"):
        Genotype(species=(Species(),), sources=())


def test_source_direction_must_be_nonzero_and_is_normalized():
    assert Source(direction=(0.0, 0.0, 2.0)).direction == (0.0, 0.0, 1.0)
    with pytest.raises(GenotypeError, match="non-zero 3-vector"):
        Source(direction=(0.0, 0.0, 0.0))


def test_genotype_is_frozen_and_hashable():
    g = Genotype()
    with pytest.raises(AttributeError):
        g.growth = Growth()  # type: ignore[misc]
    assert hash(g) == hash(Genotype())
    assert g.with_(death=Death(enabled=True)).death.enabled


def test_every_numeric_gene_documents_its_range():
    def walk(cls):
        for f in fields(cls):
            if f.type in ("float", "int"):
                assert "range" in f.metadata and f.metadata["doc"], f"{cls.__name__}.{f.name}"
    for group in (Genotype().division, Genotype().growth, Genotype().movement,
                  Genotype().death, Genotype().mechanics, Species(), Source()):
        walk(type(group))
    json.dumps(Genotype().to_dict())
