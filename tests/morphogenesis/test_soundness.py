"""Sound beyond the default length of growth: a property test over drawn genotypes.

Every embryo must be a closed, consistently wound, genus-0 solid with no slivers and no
self-intersections, by construction (the mechanics keep every move clear of other walls and
let no cell turn over). Here: 24 genotypes at 60 cycles, about four minutes. Not yet reached,
and so not asserted (issue 14): 120 cycles (two of two drawn genotypes self-intersected) and
genes over their whole ranges; ``embryo grow`` refuses such a mesh with exit status 1.
"""

from dataclasses import fields, replace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toolkit.meshcheck import check
from toolkit.morphogenesis import Genotype, Source, grow
from toolkit.morphogenesis.genotype import STRENGTHS

# Every source's direction, its strength over the range Genotype.random draws and its width
# within half to one and a half of the default, and the genes named here over their whole
# ranges. Over the whole range of every gene soundness is not yet reached (issue 14): sources
# of strength 4 grow 200,000 cells in 60 cycles and self-intersect.
VARIED: dict[str, tuple[str, ...]] = {
    "mechanics": ("plasticity",),
}


def _range(group: object, name: str) -> tuple[float, float]:
    field = next(f for f in fields(group) if f.name == name)  # type: ignore[arg-type]
    return field.metadata["range"]


@st.composite
def genotypes(draw: st.DrawFn) -> Genotype:
    base = Genotype()
    sources = []
    for s in base.sources:
        direction = draw(st.tuples(*[st.floats(-1, 1)] * 3).filter(
            lambda d: np.linalg.norm(d) > 0.1))
        strength = draw(st.floats(*STRENGTHS))
        width = draw(st.floats(0.5 * s.width, 1.5 * s.width))
        sources.append(Source(s.species, direction, strength, width))
    changes = {}
    for group, names in VARIED.items():
        genes = getattr(base, group)
        values = {}
        for name in names:
            lo, hi = _range(genes, name)
            values[name] = draw(st.floats(lo, hi))
        changes[group] = replace(genes, **values)
    return base.with_(sources=tuple(sources), **changes)


def _assert_sound(genotype: Genotype, cycles: int, seed: int) -> None:
    embryo = grow(genotype, cycles=cycles, rng=seed)
    report = check(embryo.mesh)
    assert report.ok, (report.problems(), genotype.to_json())


@settings(max_examples=24, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(genotypes(), st.integers(0, 2**16))
def test_every_genotype_grows_sound_at_60_cycles(genotype, seed):
    _assert_sound(genotype, 60, seed)
