"""Aggregates over the nine levels, the field's way (Agarwal et al., NeurIPS 2021): IQM and P(X > Y).

A run's score is its success rate over its training episodes; a method's scores are a runs x levels
matrix (its seeds x the study's levels). Over numpy and scipy, as rliable computes them:

* the interquartile mean (:func:`iqm`): the 25 % trimmed mean of the flattened matrix
  (``scipy.stats.trim_mean(x, 0.25)``: of 27 scores the 6 lowest and 6 highest are cut);
* the probability of improvement (:func:`p_improve`): per level, the share of (x-run, y-run)
  pairs with x > y, a tie counting one half (the Mann-Whitney U over m * n), averaged over levels;
* their 95 % intervals: a stratified percentile bootstrap (:func:`stratified_resample`), each
  level's runs drawn with replacement from that level's runs (for P(X > Y), X's and Y's on their own),
  ``n_boot`` draws from a generator seeded with ``seed``.

A method that lacks a run of one of the study's seeds at one of its levels has no matrix: it is left
out of the aggregates, and the reason is returned (and printed in ``aggregate.md``), never filled in.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.stats import trim_mean

from ist.markdown import markdown_table
from ist.study.load import Run
from ist.study.plan import Level

#: ``aggregate.csv``'s columns, in this order.
AGGREGATE_COLUMNS = ("method", "versus", "statistic", "value", "ci_low", "ci_high")
#: Bootstrap draws (rliable's default) and the interval's level.
N_BOOT = 50_000
CI_LEVEL = 0.95
TRIM = 0.25


def score_matrices(runs: Iterable[Run], methods: Sequence[str], levels: Sequence[Level],
                   seeds: Sequence[int]) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Each method's runs x levels matrix of success rates (rows in ``seeds``' order, columns in ``levels``').

    Returns the matrices and, for each method left out, why: the levels where a seed's run is missing.
    Runs of other seeds, methods or levels are not read.
    """
    rate = {(r.method, r.level, r.seed): r.success_rate for r in runs}
    matrices, skipped = {}, {}
    for m in methods:
        short = [f"{lv.name} ({sum((m, lv.name, s) in rate for s in seeds)} of {len(seeds)} seeds)"
                 for lv in levels if any((m, lv.name, s) not in rate for s in seeds)]
        if short:
            skipped[m] = "missing runs at " + ", ".join(short)
        else:
            matrices[m] = np.array([[rate[(m, lv.name, s)] for lv in levels] for s in seeds], dtype=float)
    return matrices, skipped


def iqm(scores: np.ndarray) -> float:
    """The interquartile mean of a runs x levels matrix: the 25 % trimmed mean of all its scores."""
    return float(trim_mean(np.asarray(scores, dtype=float).ravel(), TRIM))


def p_improve(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y): per level (column), the share of (x-run, y-run) pairs with x > y, ties one half; mean over levels."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"two runs x levels matrices over the same levels, got shapes {x.shape} and {y.shape}")
    return float(_p_improve_batch(x[None], y[None])[0])


def _p_improve_batch(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`p_improve` of each of a batch of matrix pairs, ``x`` (B, m, L) and ``y`` (B, n, L)."""
    a, b = x[:, :, None, :], y[:, None, :, :]
    per_level = (a > b).mean(axis=(1, 2)) + 0.5 * (a == b).mean(axis=(1, 2))
    return per_level.mean(axis=1)


def stratified_resample(scores: np.ndarray, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``n_boot`` stratified bootstrap draws of a runs x levels matrix: (n_boot, runs, levels).

    Each draw takes, for each level on its own, as many runs as the matrix has, with replacement, from
    that level's runs.
    """
    scores = np.asarray(scores, dtype=float)
    n_runs, n_levels = scores.shape
    idx = rng.integers(0, n_runs, size=(n_boot, n_runs, n_levels))
    return np.take_along_axis(np.broadcast_to(scores, (n_boot, n_runs, n_levels)), idx, axis=1)


def _interval(stats: np.ndarray, level: float) -> tuple[float, float]:
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(stats, [tail, 100 - tail])
    return float(lo), float(hi)


def iqm_ci(scores: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0,
           level: float = CI_LEVEL) -> tuple[float, float]:
    """The percentile interval of :func:`iqm` over ``n_boot`` stratified bootstrap draws (generator seeded)."""
    draws = stratified_resample(scores, n_boot, np.random.default_rng(seed))
    return _interval(trim_mean(draws.reshape(n_boot, -1), TRIM, axis=1), level)


def p_improve_ci(x: np.ndarray, y: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0,
                 level: float = CI_LEVEL) -> tuple[float, float]:
    """The percentile interval of :func:`p_improve`, X's and Y's runs drawn on their own within each level."""
    rng = np.random.default_rng(seed)
    return _interval(_p_improve_batch(stratified_resample(x, n_boot, rng), stratified_resample(y, n_boot, rng)), level)


def aggregate_table(matrices: Mapping[str, np.ndarray], references: Sequence[str], *, n_boot: int = N_BOOT,
                    seed: int = 0, level: float = CI_LEVEL) -> pd.DataFrame:
    """``aggregate.csv``: each method's IQM (``versus`` empty), then P(ref > other) for each reference in
    ``matrices`` against every other method; intervals from ``n_boot`` draws, each row's generator seeded
    with ``seed``. Rows in ``matrices``' order."""
    rows = []
    for m, x in matrices.items():
        lo, hi = iqm_ci(x, n_boot=n_boot, seed=seed, level=level)
        rows.append({"method": m, "versus": "", "statistic": "iqm", "value": iqm(x), "ci_low": lo, "ci_high": hi})
    for ref in (r for r in references if r in matrices):
        x = matrices[ref]
        for other, y in matrices.items():
            if other != ref:
                lo, hi = p_improve_ci(x, y, n_boot=n_boot, seed=seed, level=level)
                rows.append({"method": ref, "versus": other, "statistic": "p_improve", "value": p_improve(x, y),
                             "ci_low": lo, "ci_high": hi})
    return pd.DataFrame(rows, columns=list(AGGREGATE_COLUMNS))


def aggregate_markdown(table: pd.DataFrame, skipped: Mapping[str, str], *, study_name: str, seeds: Sequence[int],
                       levels: Sequence[Level], episodes: int, n_boot: int, seed: int = 0) -> str:
    """``aggregate.md``: the IQMs and P(X > Y) with intervals, how they are computed, and any method left out."""
    def cell(r) -> str:
        return f"{r.value:.3f} [{r.ci_low:.3f}, {r.ci_high:.3f}]"

    iqms = table[table["statistic"] == "iqm"]
    probs = table[table["statistic"] == "p_improve"]
    n = len(seeds) * len(levels)
    parts = [
        f"# {study_name}: aggregates over the {len(levels)} levels",
        "",
        f"A run's score is its success rate over its {episodes} training episodes (the grid's runs, alpha auto); "
        f"a method's scores are {len(seeds)} seeds x {len(levels)} levels = {n} runs. IQM: the interquartile mean, "
        f"the 25 % trimmed mean of the {n} scores (Agarwal et al., NeurIPS 2021; `scipy.stats.trim_mean(x, 0.25)`, "
        f"as rliable's `aggregate_iqm`). P(X > Y): per level, the share of (X-run, Y-run) pairs with X's score above "
        f"Y's, a tie counting one half, averaged over the levels. In brackets the 95 % stratified percentile "
        f"bootstrap interval: {n_boot:,} draws (generator seed {seed}), each level's runs drawn with replacement "
        f"within that level (for P(X > Y), X's and Y's on their own). Scores are fractions in [0, 1].",
        "",
        markdown_table(["method", "IQM [95 % interval]"], [[r.method, cell(r)] for r in iqms.itertuples(index=False)]),
    ]
    if len(probs):
        parts += [markdown_table(["X", "Y", "P(X > Y) [95 % interval]"],
                                 [[r.method, r.versus, cell(r)] for r in probs.itertuples(index=False)])]
    if skipped:
        parts += ["Left out (a method lacking a run at one of the levels has no runs x levels matrix): "
                  + "; ".join(f"{m}: {why}" for m, why in skipped.items()) + ".", ""]
    return "\n".join(parts)
