"""The HTML report: CSVs, PNGs and an index.html whose every link resolves, offline."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from toolkit.errors import InputError
from toolkit.inference.bayes import likelihoods, posteriors
from toolkit.inference.behaviour import analyze, choice_probabilities, confusion
from toolkit.inference.fragments import Fragment
from toolkit.inference.informativeness import Selection
from toolkit.inference.report import (
    plot_agreement,
    plot_confusion,
    plot_fragments,
    plot_learning_curves,
    plot_model_comparison,
    plot_psychometric,
    write_report,
)


def small_study(categories=("K", "L"), seed=0):
    rng = np.random.default_rng(seed)
    n_img, k = 120, 3
    category = np.array(categories)[np.arange(n_img) % len(categories)]
    p = rng.uniform(0.15, 0.85, (len(categories), k))
    feats = rng.random((n_img, k)) < p[np.arange(n_img) % len(categories)]
    shas = [f"{i:064x}" for i in range(n_img)]
    frames = []
    for s in range(3):
        shown = rng.integers(0, n_img, 120)
        truth = category[shown]
        lik = likelihoods(feats[shown[:60]], truth[:60], category_order=categories)
        prob = choice_probabilities(posteriors(lik, "flat", feats[shown]).log_normalised,
                                    2.0, 0.05)
        pick = (rng.random((120, 1)) > np.cumsum(prob, axis=1)).sum(axis=1)
        frames.append(pd.DataFrame({
            "participant": f"s{s}", "phase": ["train"] * 60 + ["test"] * 60,
            "block": np.arange(120) // 30, "trial": np.arange(120), "category": truth,
            "choice": np.array(categories)[np.minimum(pick, len(categories) - 1)],
            "image_sha256": [shas[i] for i in shown]}))
    return pd.concat(frames, ignore_index=True), dict(zip(shas, feats, strict=True))


@pytest.mark.parametrize("categories", [("K", "L"), ("A", "B", "C")])
def test_report_links_resolve_and_nothing_is_fetched(tmp_path, categories):
    table, feats = small_study(categories)
    result = analyze(table, feats, rng=0)
    pooled = result.subjects.iloc[-1]
    rng = np.random.default_rng(1)
    image = rng.random((40, 40)).astype(np.float32)
    sel = Selection((Fragment.cut(image, (3, 4), 8, "e0"),), (0.6,), (0.3,))
    figures = {
        "psychometric": plot_psychometric(result.trials, pooled["beta"], pooled["lapse"]),
        "agreement": plot_agreement(result.subjects),
        "learning curves": plot_learning_curves(result.learning),
        "fragments": plot_fragments(sel, {"e0": image}),
        "confusion": plot_confusion(confusion(result.trials)),
    }
    # a panel per category beyond two
    assert len(figures["psychometric"].axes) == (1 if len(categories) == 2 else 3)
    index = write_report(tmp_path / "report", {"subjects": result.subjects,
                                               "trials": result.trials},
                         figures, title="Study <1>", notes=["seed 0"],
                         captions={"subjects": "One row per subject"})
    assert index.name == "index.html"
    page = index.read_text()
    assert "<script" not in page.lower() and "http://" not in page and "https://" not in page
    assert "Study &lt;1&gt;" in page and "One row per subject" in page
    links = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert sorted(links) == sorted(["psychometric.png", "agreement.png", "learning-curves.png",
                                    "fragments.png", "confusion.png", "subjects.csv",
                                    "trials.csv"])
    for link in links:
        path = tmp_path / "report" / link
        assert path.is_file()
        if link.endswith(".png"):
            assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    back = pd.read_csv(tmp_path / "report" / "subjects.csv")
    assert back["participant"].tolist() == result.subjects["participant"].tolist()
    np.testing.assert_allclose(back["agreement"], result.subjects["agreement"])
    assert "(first 60 of 180 rows)" in page
    assert not [p for p in (tmp_path / "report").iterdir() if p.name.endswith(".part")]


def test_report_errors(tmp_path):
    with pytest.raises(InputError, match="both named"):
        write_report(tmp_path, {"a b": pd.DataFrame(), "a-b": pd.DataFrame()})
    with pytest.raises(InputError, match="not PNG data"):
        write_report(tmp_path, {}, {"x": b"GIF89a"})
    with pytest.raises(InputError, match="file not found"):
        write_report(tmp_path, {}, {"x": tmp_path / "none.png"})
    with pytest.raises(InputError, match="posterior_"):
        plot_psychometric(pd.DataFrame({"choice": ["K"]}), 1.0, 0.0)
    assert not (tmp_path / "index.html").exists()  # nothing half-written looks complete


def test_a_model_that_calls_a_choice_impossible_is_drawn_hatched_at_the_edge():
    inf = -np.inf
    models = pd.DataFrame({"participant": ["P1", "P2", "P3"],
                           "cv_loglik_fragments": [-20.0, inf, inf],
                           "cv_loglik_prototype": [-25.0, -30.0, inf],
                           "cv_loglik_exemplar": [inf, -28.0, inf],
                           "cv_loglik_template": [-80.0, -90.0, -70.0],
                           "best": ["fragments", "exemplar", "template"],
                           "margin": [5.0, 2.0, np.inf]})
    ax = plot_model_comparison(models).axes[0]  # no warning (the suite makes them errors)
    edge = ax.get_ylim()[1] / 1.05
    # P1's exemplar at the floor; P2's and P3's finite rivals of an impossible fragment
    # observer at the ceiling; where both are impossible the bar has no height.
    heights = sorted(b.get_height() for b in ax.patches if b.get_hatch())
    assert heights[:1] == [-edge] and heights[1:] == [edge] * 4
    finite = [b.get_height() for b in ax.patches if not b.get_hatch()]
    assert sorted(finite) == [-60.0, -5.0, 0, 0, 0, 0, 0]  # nan (both impossible) drawn as 0
    assert edge == pytest.approx(1.15 * 60)
    with pytest.raises(InputError, match="no cross-validated log-likelihood"):
        plot_model_comparison(models.assign(**{c: np.nan for c in models.columns
                                               if c.startswith("cv_")}))


def test_confusion_counts_each_categorys_answers():
    trials = pd.DataFrame({"category": ["A", "A", "A", "B", "B", "C"],
                           "choice": ["A", "B", "", "B", "B", "A"],
                           "model_choice": ["A", "A", "A", "C", "B", "C"],
                           "responded": [True, True, False, True, True, True]})
    table = confusion(trials).set_index(["observer", "category", "chosen"])
    assert table.loc[("participants", "A", "A"), "count"] == 1  # the unanswered trial: out
    assert table.loc[("participants", "A", "B"), "proportion"] == 0.5
    assert table.loc[("model", "A", "A"), "proportion"] == 1.0
    assert table.loc[("model", "B", "C"), "count"] == 1
    assert table.loc[("participants", "C", "A"), "proportion"] == 1.0
    assert len(table) == 2 * 3 * 3


def test_a_page_wider_than_the_window_is_caught_in_chromium(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    wide = pd.DataFrame({f"column {i}": [1.0] for i in range(80)})
    write_report(tmp_path / "ok", {"wide": wide})
    check = [sys.executable, str(Path(__file__).parents[2] / "scripts" / "check_report.py")]
    done = subprocess.run([*check, str(tmp_path / "ok" / "index.html")], capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stderr  # the wide table scrolls in its own box
    page = (tmp_path / "ok" / "index.html").read_text()
    (tmp_path / "ok" / "index.html").write_text(page.replace('<div class="table">', "<div>"))
    done = subprocess.run([*check, str(tmp_path / "ok" / "index.html")], capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 1 and "runs off it" in done.stderr
