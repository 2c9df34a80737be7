"""Beyond the default length of growth: a property test over drawn genotypes.

The goal (issue 14) is that every embryo is a closed, consistently wound, genus-0 solid with
no slivers and no self-intersections, by construction. Not yet reached: at 60 cycles a drawn
genotype can still end with a sliver or two, and at 120 cycles two of two drawn genotypes
self-intersected. What holds, and is asserted here over 24 genotypes at 60 cycles (about
four minutes): an unsound embryo is the exception, and ``embryo grow`` refuses it with exit
status 1 and writes nothing.
"""

import tempfile
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toolkit.cli.main import main
from toolkit.meshcheck import check
from toolkit.morphogenesis import Genotype, Source, seeded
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


def test_every_genotype_grows_sound_or_is_refused_at_60_cycles():
    """Either the embryo is sound, or ``embryo grow`` refuses it (exit 1, nothing written)."""
    unsound = []

    @settings(max_examples=24, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(genotypes(), st.integers(0, 2**16))
    def grows(genotype, seed):
        embryo = seeded(seed, genotype=genotype, cycles=60)  # what `embryo grow` grows
        report = check(embryo.mesh)
        if report.ok:
            return
        unsound.append(report.problems())
        with tempfile.TemporaryDirectory() as folder:
            gene_file = Path(folder) / "g.json"
            gene_file.write_text(genotype.to_json(), encoding="utf-8")
            out = Path(folder) / "e.obj"
            status = main(["grow", "--genotype", str(gene_file), "--seed", str(seed),
                           "--cycles", "60", "--out", str(out)])
            assert status == 1 and not out.exists() and not out.with_suffix(".json").exists()

    grows()
    # Most drawn genotypes are sound already; the rest are refused, never written.
    assert len(unsound) <= 3, unsound
