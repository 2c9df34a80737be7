"""The analysis report: CSV tables, PNG figures and one ``index.html`` linking them.

:func:`write_report` takes the tidy DataFrames of :mod:`toolkit.inference.behaviour` (or any
others) and figures, and writes a folder that opens in any browser with no network and no
JavaScript: the page is self-contained apart from its PNGs, every link is relative, and every
file is written atomically with ``index.html`` last (a folder with an index is complete).

The figures are built on matplotlib's Agg canvas directly, never through pyplot, so they touch
no global state and need no display; matplotlib is imported only when a figure is made.
"""

from __future__ import annotations

import html
import io
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.errors import InputError
from toolkit.inference.informativeness import plot_fragments
from toolkit.io.atomic import write_bytes, write_text

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "new_figure",
    "plot_agreement",
    "plot_confusion",
    "plot_fragments",
    "plot_item_effects",
    "plot_learning_curves",
    "plot_psychometric",
    "plot_recovery",
    "plot_response_times",
    "save_figure",
    "write_report",
]

DPI = 110
_PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
HTML_ROWS = 60
"""Rows of a table shown in the page; the CSV always has all of them."""


def new_figure(size: tuple[float, float]) -> Figure:
    """A matplotlib Figure on an Agg canvas (no pyplot, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_png(fig: Figure) -> bytes:
    """PNG bytes of a figure (no time stamp or software tag, so reruns give equal bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically."""
    return write_bytes(path, figure_png(fig))


# --------------------------------------------------------------------------- figures


def _categories(trials: pd.DataFrame) -> list[str]:
    cats = [c[len("posterior_"):] for c in trials.columns if str(c).startswith("posterior_")]
    if len(cats) < 2:
        raise InputError("trial table has no posterior_<category> columns; expected the "
                         "trials table of behaviour.analyze")
    return cats


def _interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    from toolkit.inference.behaviour import proportion_ci

    return proportion_ci(successes, n, level)


def plot_psychometric(trials: pd.DataFrame, beta: float, lapse: float,
                      category: str | None = None, bins: int = 10) -> Figure:
    """p(human chooses a category) against the model's posterior for it, binned, with the
    fitted softmax-with-lapse curve: one panel (the first category's) for two categories,
    one panel per category for more (or the one ``category`` asked for).

    Parameters
    ----------
    trials : pandas.DataFrame
        :attr:`Analysis.trials`: ``posterior_<c>``, ``choice``, ``responded``.
    beta, lapse : float
        The fitted link (e.g. the pooled row of :attr:`Analysis.subjects`).
    category : str, optional
        Only this category's panel.
    bins : int
        Equal-width bins of the posterior on [0, 1]; each shows the proportion with its
        Clopper-Pearson 95% interval.
    """
    cats = _categories(trials)
    if category is not None and category not in cats:
        raise InputError(f"unknown category {category!r}; expected one of {', '.join(cats)}")
    shown = [category] if category is not None else cats[:1] if len(cats) == 2 else cats
    done = trials[trials["responded"].astype(bool)] if "responded" in trials else trials
    columns = min(len(shown), 3)
    rows = -(-len(shown) // columns)
    fig = new_figure((4.6 * columns + 0.6, 3.9 * rows))
    axes = fig.subplots(rows, columns, squeeze=False).ravel().tolist()
    for ax in axes[len(shown):]:
        ax.set_visible(False)
    for ax, name in zip(axes, shown, strict=False):
        _psychometric_panel(ax, done, cats, name, beta, lapse, bins)
    return fig


def _psychometric_panel(ax: Any, done: pd.DataFrame, cats: list[str], category: str,
                        beta: float, lapse: float, bins: int) -> None:
    from toolkit.inference.behaviour import choice_probabilities

    x = done[f"posterior_{category}"].to_numpy(dtype=float)
    chose = (done["choice"].astype(str).to_numpy() == category)
    edges = np.linspace(0, 1, bins + 1)
    which = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    for b in range(bins):
        sel = which == b
        n = int(sel.sum())
        if not n:
            continue
        k = int(chose[sel].sum())
        lo, hi = _interval(k, n)
        mid = float(x[sel].mean())
        ax.errorbar(mid, k / n, yerr=[[k / n - lo], [hi - k / n]], fmt="o", color="black",
                    ms=3 + 4 * min(1.0, n / max(1, len(x)) * bins), capsize=2)
    if len(cats) == 2:
        # Two categories: the curve is exact, p = lapse/2 + (1-lapse) logistic(beta logit(x)).
        grid = np.linspace(1e-4, 1 - 1e-4, 200)
        logp = np.log(np.column_stack([grid, 1 - grid]))
        curve = choice_probabilities(logp, beta, lapse)[:, 0]
        ax.plot(grid, curve, color="tab:blue", label=f"fit: beta {beta:.2f}, lapse {lapse:.3f}")
    else:
        # More categories: the prediction depends on the others too; show its mean in each
        # bin that holds trials, at the trials' mean posterior.
        with np.errstate(divide="ignore"):  # a posterior of 0 is log 0 = -inf, as it should
            logp = np.log(done[[f"posterior_{c}" for c in cats]].to_numpy(float).clip(0, 1))
        pred = choice_probabilities(logp, beta, lapse)[:, cats.index(category)]
        held = [b for b in range(bins) if (which == b).any()]
        ax.plot([float(x[which == b].mean()) for b in held],
                [float(pred[which == b].mean()) for b in held], "-", color="tab:blue",
                label=f"fit (bin means): beta {beta:.2f}, lapse {lapse:.3f}")
    ax.plot([0, 1], [0, 1], ":", color="gray", lw=0.8, label="probability matching")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel(f"model posterior p({category} | F)")
    ax.set_ylabel(f"p(participant chooses {category})")
    ax.legend(fontsize=7, loc="upper left")


def plot_agreement(subjects: pd.DataFrame) -> Figure:
    """Per-subject choice agreement with its interval, the pooled value, and model accuracy.

    Parameters
    ----------
    subjects : pandas.DataFrame
        :attr:`Analysis.subjects` (``agreement``, ``agreement_lo``, ``agreement_hi``,
        ``model_accuracy``, ``human_accuracy``, ``level``).
    """
    for col in ("participant", "agreement", "agreement_lo", "agreement_hi"):
        if col not in subjects.columns:
            raise InputError(f"subject table lacks column {col!r}; expected the subjects table "
                             "of behaviour.analyze")
    level = subjects["level"] if "level" in subjects else np.full(len(subjects), "subject")
    subs = subjects[np.asarray(level) == "subject"]
    pooled = subjects[np.asarray(level) == "pooled"]
    fig = new_figure((max(4.0, 0.22 * len(subs) + 2.0), 3.8))
    ax = fig.add_subplot()
    pos = np.arange(len(subs))
    a = subs["agreement"].to_numpy(float)
    ax.errorbar(pos, a, yerr=[a - subs["agreement_lo"].to_numpy(float),
                              subs["agreement_hi"].to_numpy(float) - a],
                fmt="o", color="black", ms=4, capsize=2, label="agreement (95% CI)")
    if "model_accuracy" in subs:
        ax.plot(pos, subs["model_accuracy"].to_numpy(float), "x", color="tab:orange",
                label="model accuracy")
    if "human_accuracy" in subs:
        ax.plot(pos, subs["human_accuracy"].to_numpy(float), "+", color="tab:green",
                label="participant accuracy")
    if len(pooled):
        p = float(pooled["agreement"].iloc[0])
        ax.axhline(p, color="tab:blue", lw=1, label=f"pooled agreement {p:.3f}")
    ax.set_xticks(pos, subs["participant"].astype(str).tolist(), rotation=90, fontsize=7)
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("fraction of test trials")
    ax.set_xlabel("participant")
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_item_effects(items: pd.DataFrame) -> Figure:
    """Each test exemplar's accuracy across participants with its interval, hardest first,
    coloured by category, with the model's accuracy on it.

    Parameters
    ----------
    items : pandas.DataFrame
        The items table of :func:`~toolkit.inference.behaviour.item_effects`.
    """
    for col in ("exemplar", "category", "human_accuracy", "human_accuracy_lo",
                "human_accuracy_hi", "model_accuracy"):
        if col not in items.columns:
            raise InputError(f"items table lacks column {col!r}; expected the items table of "
                             "behaviour.item_effects")
    fig = new_figure((max(4.5, 0.16 * len(items) + 2.0), 3.8))
    ax = fig.add_subplot()
    colours = dict(zip(sorted(set(items["category"])), _PALETTE * 4, strict=False))
    pos = np.arange(len(items))
    a = items["human_accuracy"].to_numpy(float)
    for category, colour in colours.items():
        sel = (items["category"] == category).to_numpy()
        ax.errorbar(pos[sel], a[sel], yerr=[a[sel] - items["human_accuracy_lo"].to_numpy(float)[
            sel], items["human_accuracy_hi"].to_numpy(float)[sel] - a[sel]], fmt="o",
            color=colour, ms=3, capsize=1.5, lw=0.8, label=f"{category}: participants (95% CI)")
    ax.plot(pos, items["model_accuracy"].to_numpy(float), "x", color="black", ms=3,
            label="model")
    ax.set_xticks(pos, items["exemplar"].astype(str).tolist(), rotation=90, fontsize=6)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("proportion correct")
    ax.set_xlabel("test exemplar (hardest first)")
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_confusion(confusion: pd.DataFrame) -> Figure:
    """The participants' and the model's confusion matrices side by side: the proportion of
    each category's test trials answered with each category.

    Parameters
    ----------
    confusion : pandas.DataFrame
        From :func:`~toolkit.inference.behaviour.confusion`.
    """
    for col in ("observer", "category", "chosen", "proportion", "count"):
        if col not in confusion.columns:
            raise InputError(f"confusion table lacks column {col!r}; expected the table of "
                             "behaviour.confusion")
    cats = sorted(set(confusion["category"].astype(str)))
    k = len(cats)
    fig = new_figure((2.0 + 2.2 * k, 0.9 + 1.0 * k))
    for ax, who in zip(fig.subplots(1, 2), ("participants", "model"), strict=True):
        table = confusion[confusion["observer"] == who].pivot(
            index="category", columns="chosen", values="proportion").reindex(
            index=cats, columns=cats)
        counts = confusion[confusion["observer"] == who].pivot(
            index="category", columns="chosen", values="count").reindex(
            index=cats, columns=cats)
        ax.imshow(table.to_numpy(float), vmin=0, vmax=1, cmap="Blues")
        for i in range(k):
            for j in range(k):
                p = float(table.iloc[i, j])
                ax.text(j, i, f"{p:.2f}\n({int(counts.iloc[i, j])})", ha="center",
                        va="center", fontsize=7, color="white" if p > 0.6 else "black")
        ax.set_xticks(range(k), cats, fontsize=8)
        ax.set_yticks(range(k), cats, fontsize=8)
        ax.set_xlabel("chosen", fontsize=8)
        ax.set_ylabel("true category", fontsize=8)
        ax.set_title(who, fontsize=9)
    return fig


def plot_response_times(trials: pd.DataFrame, fits: pd.DataFrame) -> Figure:
    """Response time against the model's posterior entropy: every answered test trial with
    the mean log RT per bin of entropy and the pooled fit (left), and each participant's
    slope with its interval (right).

    Parameters
    ----------
    trials : pandas.DataFrame
        :attr:`Analysis.trials` (``rt``, ``responded``, ``posterior_<c>``).
    fits : pandas.DataFrame
        From :func:`~toolkit.inference.behaviour.rt_uncertainty`.
    """
    import pandas as pd

    from toolkit.inference.behaviour import posterior_entropy

    cats = _categories(trials)
    entropy = posterior_entropy(trials)
    rt = pd.to_numeric(trials["rt"], errors="coerce").to_numpy(float)
    ok = trials["responded"].astype(bool).to_numpy() & (rt > 0)
    fig = new_figure((9.0, 3.8))
    left, right = fig.subplots(1, 2)
    left.scatter(entropy[ok], rt[ok], s=6, color="0.6", label="test trials")
    edges = np.linspace(0, math.log2(len(cats)), 9)
    which = np.clip(np.digitize(entropy[ok], edges) - 1, 0, len(edges) - 2)
    held = [b for b in range(len(edges) - 1) if (which == b).any()]
    left.plot([float(entropy[ok][which == b].mean()) for b in held],
              [float(np.exp(np.log(rt[ok][which == b]).mean())) for b in held], "o-",
              color="black", ms=4, label="geometric mean per bin")
    pooled = fits[fits["level"] == "pooled"]
    if len(pooled) and np.isfinite(pooled["slope"].iloc[0]):
        x = np.linspace(0, math.log2(len(cats)), 50)
        y = np.log(rt[ok])
        centre = float(y.mean() - pooled["slope"].iloc[0] * entropy[ok].mean())
        left.plot(x, np.exp(centre + pooled["slope"].iloc[0] * x), color="tab:blue",
                  label=f"pooled fit: {pooled['slope'].iloc[0]:.2f} log s per bit")
    from matplotlib.ticker import FormatStrFormatter

    left.set_yscale("log")
    for axis in (left.yaxis.set_major_formatter, left.yaxis.set_minor_formatter):
        axis(FormatStrFormatter("%.2g"))  # seconds, not powers of ten
    left.set_xlabel("entropy of the model's posterior, bits")
    left.set_ylabel("response time, s")
    left.legend(fontsize=7, loc="upper left")
    subs = fits[fits["level"] == "subject"]
    pos = np.arange(len(subs))
    slope = subs["slope"].to_numpy(float)
    right.errorbar(pos, slope, yerr=[slope - subs["slope_lo"].to_numpy(float),
                                     subs["slope_hi"].to_numpy(float) - slope],
                   fmt="o", color="black", ms=4, capsize=2)
    right.axhline(0, color="gray", lw=0.8, ls=":")
    right.set_xticks(pos, subs["participant"].astype(str).tolist(), rotation=90, fontsize=7)
    right.set_ylabel("slope, log s per bit (95% CI)")
    right.set_xlabel("participant")
    return fig


def plot_recovery(subjects: pd.DataFrame) -> Figure:
    """Simulated observers' own beta and lapse against the fitted ones, with the fits'
    profile-likelihood intervals (an unbounded upper end drawn to the panel's edge).

    Parameters
    ----------
    subjects : pandas.DataFrame
        Rows of :attr:`Analysis.subjects` with ``true_beta`` and ``true_lapse`` beside
        ``beta``, ``beta_lo``, ``beta_hi``, ``lapse``, ``lapse_lo``, ``lapse_hi``.
    """
    for col in ("true_beta", "true_lapse", "beta", "beta_lo", "beta_hi", "lapse", "lapse_lo",
                "lapse_hi"):
        if col not in subjects.columns:
            raise InputError(f"subject table lacks column {col!r}; expected the subjects table "
                             "of the analysis with the simulated observers' own values")
    fig = new_figure((8.4, 3.8))
    for ax, name in zip(fig.subplots(1, 2), ("beta", "lapse"), strict=True):
        true = subjects[f"true_{name}"].to_numpy(float)
        fitted = subjects[name].to_numpy(float)
        lo, hi = subjects[f"{name}_lo"].to_numpy(float), subjects[f"{name}_hi"].to_numpy(float)
        finite = np.concatenate([true, fitted, lo, hi[np.isfinite(hi)]])
        top = 1.15 * float(np.nanmax(finite)) if np.isfinite(finite).any() else 1.0
        bottom = 0.0
        if name == "beta":  # beta spans decades: a log axis, its lower end below the least
            positive = finite[np.isfinite(finite) & (finite > 0)]
            bottom = float(positive.min()) / 1.5 if positive.size else 0.1
            ax.set_xscale("log")
            ax.set_yscale("log")
        hi = np.where(np.isfinite(hi), hi, top)
        fitted, lo = np.maximum(fitted, bottom), np.maximum(lo, bottom)
        ax.errorbar(true, fitted, yerr=[fitted - lo, hi - fitted], fmt="o", color="black",
                    ms=4, capsize=2, label="fitted (95% interval; open ends to the edge)")
        ax.plot([bottom, top], [bottom, top], ":", color="gray", lw=0.8,
                label="recovered exactly")
        ax.set_xlim(bottom, top)
        ax.set_ylim(bottom, top)
        ax.set_xlabel(f"the observer's own {name}")
        ax.set_ylabel(f"fitted {name}")
        ax.legend(fontsize=7, loc="upper left")
    return fig


CLEAR_MARGIN = 2.0
"""Held-out log-likelihood lead under which the model comparison names no clear best."""


def plot_model_comparison(models: pd.DataFrame) -> Figure:
    """Each participant's cross-validated log-likelihood per model, relative to the
    fragment ideal observer (above 0: that model predicts the held-out choices better); a
    model that calls a held-out choice impossible (-inf) is drawn hatched to the edge.

    Parameters
    ----------
    models : pandas.DataFrame
        The table of :func:`~toolkit.inference.models.compare_models`.
    """
    from matplotlib.patches import Patch

    from toolkit.inference.models import MODELS

    columns = [f"cv_loglik_{m}" for m in MODELS]
    missing = [c for c in ("participant", "best", *columns) if c not in models.columns]
    if missing:
        raise InputError(f"model table lacks column {missing[0]!r}; expected the table of "
                         "compare_models")
    shown = [m for m in MODELS if models[f"cv_loglik_{m}"].notna().any()]
    if not shown:
        raise InputError("model table has no cross-validated log-likelihood; expected at "
                         "least one participant with a test response per fold")
    fig = new_figure((max(5.0, 0.5 * len(models) + 2.5), 3.6))
    ax = fig.subplots()
    x = np.arange(len(models))
    width = 0.8 / len(shown)
    base = models["cv_loglik_fragments"].to_numpy(float)
    with np.errstate(invalid="ignore"):  # both -inf: neither model could, no bar
        gaps = {m: models[f"cv_loglik_{m}"].to_numpy(float) - base for m in shown}
    finite = np.concatenate([g[np.isfinite(g)] for g in gaps.values()])
    edge = 1.15 * max(float(np.abs(finite).max()) if finite.size else 0.0, 5.0)
    handles = []
    for i, (model, gap) in enumerate(gaps.items()):
        where = x + (i - (len(shown) - 1) / 2) * width
        bars = ax.bar(where, np.clip(np.nan_to_num(gap), -edge, edge), width)
        handles.append(Patch(facecolor=bars.patches[0].get_facecolor(), label=model))
        # A model that called a held-out choice impossible (or whose rival did) is drawn
        # hatched to the panel's edge: its gap is infinite.
        for bar, g in zip(bars, gap, strict=True):
            if np.isinf(g):
                bar.set_hatch("//")
    ax.set_ylim(-1.05 * edge, 1.05 * edge)
    ax.axhline(0, color="black", lw=0.8)
    # Under 2 log-likelihood units (odds of e^2 ~ 7:1) the best model is not told apart.
    best = [b if m >= CLEAR_MARGIN else "no clear best"
            for b, m in zip(models["best"], models["margin"].fillna(0.0), strict=True)]
    ax.set_xticks(x, [f"{p}\n({b})" for p, b in zip(models["participant"], best,
                                                    strict=True)], fontsize=7)
    ax.set_ylabel("held-out log-likelihood\nminus the fragment observer's")
    infinite = any(np.isinf(g).any() for g in gaps.values())
    ax.set_xlabel("participant (best model, if it leads by 2 or more)"
                  + ("\nhatched: one of the two calls a held-out choice impossible"
                     if infinite else ""))
    ax.legend(handles=handles, fontsize=7, ncol=len(shown), loc="lower center",
              bbox_to_anchor=(0.5, 1.0), frameon=False)
    return fig


def plot_pooling(subjects: pd.DataFrame) -> Figure:
    """Each participant's beta and lapse fitted alone (maximum likelihood, profile interval)
    beside the partially pooled estimate (posterior median under the fitted population,
    credible interval), and a simulated participant's own values where the table has them
    (``true_beta``, ``true_lapse``); an unbounded end drawn to the panel's edge.

    Parameters
    ----------
    subjects : pandas.DataFrame
        Subject rows with ``beta``, ``beta_lo``, ``beta_hi``, ``lapse``, ``lapse_lo``,
        ``lapse_hi`` and the same with ``_pooled`` (e.g. ``beta_pooled_lo``).
    """
    names = [f"{n}{s}" for n in ("beta", "lapse") for s in ("", "_lo", "_hi", "_pooled",
                                                           "_pooled_lo", "_pooled_hi")]
    missing = [c for c in ("participant", *names) if c not in subjects.columns]
    if missing:
        raise InputError(f"subject table lacks column {missing[0]!r}; expected fits alone "
                         "and partially pooled")
    fig = new_figure((8.4, max(2.8, 0.32 * len(subjects) + 1.4)))
    y = np.arange(len(subjects))
    for ax, name in zip(fig.subplots(1, 2, sharey=True), ("beta", "lapse"), strict=True):
        cols = {k: subjects[f"{name}{k}"].to_numpy(float)
                for k in ("", "_lo", "_hi", "_pooled", "_pooled_lo", "_pooled_hi")}
        true = (subjects[f"true_{name}"].to_numpy(float) if f"true_{name}" in subjects
                else np.full(len(subjects), np.nan))
        finite = np.concatenate([v[np.isfinite(v)] for v in (*cols.values(), true)])
        top = 1.3 * float(finite.max()) if finite.size else 1.0
        if name == "beta":
            positive = finite[finite > 0]
            ax.set_xscale("log")
            ax.set_xlim(float(positive.min()) / 1.5 if positive.size else 0.01, top)
        else:
            ax.set_xlim(0.0, min(top, 0.55))
        for shift, key, colour, label in ((-0.15, "", "tab:gray", "alone"),
                                          (0.15, "_pooled", "black", "partially pooled")):
            mid = cols[key]
            lo = np.minimum(cols[f"{key}_lo"], mid)
            hi = np.where(np.isfinite(cols[f"{key}_hi"]), cols[f"{key}_hi"], top)
            ax.errorbar(mid, y + shift, xerr=[mid - lo, np.maximum(hi - mid, 0)], fmt="o",
                        ms=3, color=colour, capsize=2, label=label)
        if np.isfinite(true).any():
            ax.scatter(true, y, marker="x", s=18,
                       color="tab:red", zorder=3, label="simulated participant's own")
        ax.set_xlabel(name)
    fig.axes[0].invert_yaxis()  # the first participant at the top; the axes share y
    fig.axes[0].set_yticks(y, subjects["participant"].astype(str), fontsize=7)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="outside upper center", ncol=len(labels),
               frameon=False)
    return fig


def plot_continuum(fits: pd.DataFrame, curves: pd.DataFrame, ends: Sequence[str]) -> Figure:
    """Choices along the morph continuum: the pooled proportions with psignifit's fit and
    the model's curve, and every participant's threshold beside the model's.

    Parameters
    ----------
    fits, curves : pandas.DataFrame
        The tables of :func:`~toolkit.inference.psychometric.continuum`.
    ends : (str, str)
        The continuum's first and second categories.
    """
    from toolkit.inference.psychometric import psychometric_curve

    fig = new_figure((9.0, 3.8))
    left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.4, 1.0]})
    pooled = curves[curves["participant"] == "pooled"]
    fit = fits[fits["participant"] == "pooled"].iloc[0]
    x = np.linspace(0, 1, 201)
    left.scatter(pooled["morph_level"], pooled["chose_second"],
                 s=8 + 60 * pooled["trials"] / pooled["trials"].max(), color="black",
                 zorder=3, label="participants (pooled; area: trials)")
    left.plot(x, psychometric_curve(fit, x), color="black",
              label=f"psignifit: threshold {fit['threshold']:.2f} "
                    f"[{fit['threshold_lo']:.2f}, {fit['threshold_hi']:.2f}]")
    left.plot(pooled["morph_level"], pooled["model_second"], "--", color="tab:blue",
              label=f"model (fitted link): threshold {fit['model_threshold']:.2f}")
    left.set_ylim(-0.02, 1.02)
    left.set_xlabel(f"morph level (0: {ends[0]}, 1: {ends[1]})")
    left.set_ylabel(f"p(choose {ends[1]})")
    left.legend(fontsize=7, loc="lower right")  # a rising curve leaves that corner empty
    subjects = fits[fits["level"] == "subject"]
    y = np.arange(len(subjects))
    mid = subjects["threshold"].to_numpy(float)
    right.errorbar(mid, y, xerr=[mid - subjects["threshold_lo"].to_numpy(float),
                                 subjects["threshold_hi"].to_numpy(float) - mid],
                   fmt="o", ms=4, color="black", capsize=2, label="psignifit (95% CI)")
    right.scatter(subjects["model_threshold"], y, marker="x", color="tab:blue",
                  label="model", zorder=3)
    right.set_yticks(y, subjects["participant"].astype(str), fontsize=7)
    right.invert_yaxis()
    right.set_xlim(-0.05, 1.05)
    right.set_xlabel("threshold (morph level at p = 1/2)")
    right.legend(fontsize=7, loc="lower right")
    return fig


def plot_learning_curves(learning: pd.DataFrame, block_size: int | None = None) -> Figure:
    """Accuracy by block of training trials: the ideal learner against the humans.

    Parameters
    ----------
    learning : pandas.DataFrame
        :attr:`Analysis.learning` (``participant``, ``position``, ``human_correct``,
        ``model_expected_correct``, ``responded``; ``block`` when present).
    block_size : int, optional
        Group trials by position in blocks of this many; default: the ``block`` column if
        present, else blocks of 20 trials.

    The human line is the pooled proportion correct per block with its 95% Clopper-Pearson
    interval; the ideal learner's line is its expected accuracy (ties counted as chance).
    """
    for col in ("position", "human_correct", "model_expected_correct"):
        if col not in learning.columns:
            raise InputError(f"learning table lacks column {col!r}; expected the learning table "
                             "of behaviour.analyze")
    if block_size is None and "block" in learning.columns:
        block = learning["block"].to_numpy()
        label = "block"
    else:
        size = 20 if block_size is None else block_size
        if size < 1:
            raise InputError(f"block_size = {size!r}; expected at least 1")
        block = learning["position"].to_numpy() // size
        label = f"block of {size} training trials"
    keys = sorted(set(block.tolist()))
    responded = (learning["responded"].to_numpy(bool) if "responded" in learning
                 else np.ones(len(learning), bool))
    human, hlo, hhi, model = [], [], [], []
    for k in keys:
        sel = block == k
        hs = sel & responded
        n, x = int(hs.sum()), int(learning["human_correct"].to_numpy()[hs].sum())
        lo, hi = _interval(x, n)
        human.append(x / n if n else math.nan)
        hlo.append(lo)
        hhi.append(hi)
        model.append(float(learning["model_expected_correct"].to_numpy(float)[sel].mean()))
    pos = np.arange(len(keys))
    fig = new_figure((5.4, 3.8))
    ax = fig.add_subplot()
    ax.fill_between(pos, hlo, hhi, color="tab:green", alpha=0.2, lw=0)
    ax.plot(pos, human, "o-", color="tab:green", ms=3, label="participants (95% CI)")
    ax.plot(pos, model, "s--", color="tab:blue", ms=3, label="ideal learner (earlier trials)")
    ax.set_xticks(pos, [str(k) for k in keys], fontsize=7)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel(label)
    ax.set_ylabel("proportion correct")
    ax.legend(fontsize=7, loc="lower right")
    return fig


# --------------------------------------------------------------------------- the page


_SLUG = re.compile(r"[^A-Za-z0-9_.-]+")

_STYLE = """body{font-family:sans-serif;margin:2em;max-width:1200px;color:#222}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0 1.5em}
th,td{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f0f0f0}
img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0 2em}
.note{color:#666;font-size:12px}.table{overflow-x:auto;max-width:100%}"""


def _slug(name: str, used: set[str]) -> str:
    slug = _SLUG.sub("-", str(name)).strip("-.") or "item"
    if slug in used:
        raise InputError(f"two report items are both named {slug!r} as files; expected "
                         "distinct names")
    used.add(slug)
    return slug


def _png_bytes(name: str, figure: Any) -> bytes:
    if isinstance(figure, (bytes, bytearray)):
        data = bytes(figure)
    elif isinstance(figure, (str, os.PathLike)):
        path = Path(figure)
        if not path.is_file():
            raise InputError(f"figure {name!r}: file not found: {path}")
        data = path.read_bytes()
    elif hasattr(figure, "savefig"):
        data = figure_png(figure)
    else:
        raise InputError(f"figure {name!r} is {type(figure).__name__}; expected a matplotlib "
                         "Figure, PNG bytes or a PNG file")
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        raise InputError(f"figure {name!r} is not PNG data")
    return data


def write_report(folder: str | os.PathLike[str], tables: Mapping[str, pd.DataFrame],
                 figures: Mapping[str, Any] | None = None, *, title: str = "Analysis report",
                 notes: Sequence[str] = (), captions: Mapping[str, str] | None = None) -> Path:
    """Write ``<name>.csv`` per table, ``<name>.png`` per figure and ``index.html``.

    Parameters
    ----------
    folder : path-like
        Created if missing.
    tables : mapping of name -> pandas.DataFrame
        Each written whole as CSV and shown in the page (the first :data:`HTML_ROWS` rows).
    figures : mapping of name -> matplotlib Figure, PNG bytes or PNG file path
    title : str
    notes : sequence of str
        Paragraphs shown under the title (method notes, seeds, versions).
    captions : mapping of name -> str
        A caption for a table or figure.

    Returns
    -------
    pathlib.Path
        The ``index.html`` written.
    """
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    captions = dict(captions or {})
    used: set[str] = {"index"}
    parts = [f"<h1>{html.escape(title)}</h1>"]
    parts += [f"<p>{html.escape(n)}</p>" for n in notes]
    figure_items = list((figures or {}).items())
    if figure_items:
        parts.append("<h2>Figures</h2>")
    for name, fig in figure_items:
        slug = _slug(name, used)
        file = f"{slug}.png"
        write_bytes(root / file, _png_bytes(name, fig))
        cap = html.escape(captions.get(name, name))
        parts.append(f'<figure><img src="{html.escape(file)}" alt="{html.escape(name)}">'
                     f"<figcaption>{cap}</figcaption></figure>")
    if tables:
        parts.append("<h2>Tables</h2>")
    for name, df in tables.items():
        if not hasattr(df, "to_csv"):
            raise InputError(f"table {name!r} is {type(df).__name__}; expected a DataFrame")
        slug = _slug(name, used)
        file = f"{slug}.csv"
        write_text(root / file, df.to_csv(index=False, lineterminator="\n"))
        shown = df.head(HTML_ROWS)
        more = (f" (first {HTML_ROWS} of {len(df)} rows)" if len(df) > HTML_ROWS else "")
        parts.append(f"<h3>{html.escape(captions.get(name, name))}</h3>"
                     f'<p class="note"><a href="{html.escape(file)}">{html.escape(file)}</a>'
                     f"{more}</p>")
        # A wide table scrolls in its own box rather than running off the page.
        parts.append('<div class="table">' + shown.to_html(
            index=False, float_format=lambda v: f"{v:.4g}", na_rep="", border=0,
            escape=True) + "</div>")
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")
    return write_text(root / "index.html", page)
