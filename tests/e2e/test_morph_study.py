"""A morph-continuum study end to end: a set whose test images lie along morphs from K into
L, simulated participants in PsychoPy, and psignifit's psychometric functions in the report."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from conftest import run_embryo
from toolkit.experiment.datafile import find

LINEAGE = """\
seed = 5
division_until = 1
[ancestor]
kind = "icosahedron"
[[generations]]
children = 2
cycles = 12
differentiate = 4
mutation = 6.0
[[generations]]
children = 6
cycles = 2
"""

RECIPE = """\
name = "morph-small"
seed = 3
lineage = "lineage.toml"
[[categories]]
name = "K"
exemplars = 6
train = 4
[[categories]]
name = "L"
exemplars = 6
train = 4
[rendering]
views_train = 2
views_test = 1
[rendering.scene]
width = 160
height = 160
[continuum]
between = ["K", "L"]
levels = 6
pairs = 2
[counterbalance]
blocks = 2
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    base = tmp_path_factory.mktemp("morph")
    (base / "lineage.toml").write_text(LINEAGE)
    (base / "morph.toml").write_text(RECIPE)
    out = base / "out"
    result = run_embryo("demo", "--out", str(out), "--recipe", str(base / "morph.toml"),
                        "--participants", "2", "--parallel", "2")
    assert result.returncode == 0, result.stderr
    return out, result.stderr


def test_every_data_row_says_where_on_the_continuum_it_lies(study):
    out, _ = study
    manifest = json.loads((out / "stimuli" / "manifest.json").read_text())
    level = {e["id"]: e["origin"].get("t") for e in manifest["exemplars"]}
    of = {s["id"]: s["exemplar"] for s in manifest["stimuli"]}
    sidecar = find(out / "data", "P01", 1)
    assert sidecar is not None
    rows = pd.read_csv(sidecar.with_suffix(".csv"), keep_default_na=False)
    on = rows[rows["stimulus"].map(lambda s: level[of[s]] is not None)]
    assert len(on) == 2 * 6  # every morph image once, in the test phase
    assert set(on["phase"]) == {"test"}
    assert [float(v) for v in on["morph_level"]] == [level[of[s]] for s in on["stimulus"]]
    assert set(rows.loc[~rows.index.isin(on.index), "morph_level"]) == {""}


def test_the_report_fits_psychometric_functions_with_psignifit(study):
    out, stderr = study
    fits = pd.read_csv(out / "report" / "psychometric.csv")
    assert fits["participant"].tolist() == ["P01", "P02", "pooled"]
    for name in ("threshold", "width", "guess", "lapse"):
        assert ((fits[f"{name}_lo"] <= fits[name]) & (fits[name] <= fits[f"{name}_hi"])).all()
    assert (fits.loc[:1, "eta"] == 0).all()  # one observer's trials are binomial
    curves = pd.read_csv(out / "report" / "continuum.csv")
    assert sorted(set(curves["morph_level"].round(6))) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert curves["model_second"].between(0, 1).all()
    page = (out / "report" / "index.html").read_text()
    assert 'src="morph-continuum.png"' in page
    assert "Warning" not in stderr  # psignifit is told the continuum's range
