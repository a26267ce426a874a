"""The study-level reports: bounds at the paper's budget (ist.study.budget) and aggregates (ist.study.aggregate).

Hand-made runs in the study layout (tests/test_study.py's ``write_run``) and small matrices whose
answers are computed by hand: the bounds a run's first episodes allow, the verdicts and their counts,
the interquartile mean, P(X > Y) with ties, the stratified bootstrap, and the stage's files.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import mannwhitneyu
from test_study import write_run

from ist.params import load_study, level_name
from ist.study import aggregate, budget
from ist.study.load import load_runs
from ist.study.plan import Level
from ist.study.studies import STUDIES, Study

ROOT = Path(__file__).resolve().parents[1]
HCU = {"h": 0.3}  # the paper: IST 97.4, PST 97.1, PSS 72.3, SAC '—'
HCH = {"d": 2.2, "h": 0.3}  # the paper: IST 93.2, PST 73.5, PSS 50.1, SAC 80.5
LEVELS = [Level("hch", level_name("hch", HCH), HCH), Level("hcu", level_name("hcu", HCU), HCU)]


# ------------------------------------------------------------------------------------------ bounds


def test_run_bounds_are_the_successes_with_every_later_episode_failed_or_won():
    flags = [1] * 30 + [0] * 120  # 30 successes in 150
    assert budget.run_bounds(flags) == pytest.approx((0.030, 0.880))
    assert budget.run_bounds([1, 0, 1, 1], episodes=10) == pytest.approx((0.3, 0.9))
    full = [1] * 912 + [0] * 88
    assert budget.run_bounds(full) == pytest.approx((0.912, 0.912))  # at the budget already: low = high
    assert budget.run_bounds(full + [1] * 50) == pytest.approx((0.912, 0.912))  # only the first 1,000 count
    with pytest.raises(ValueError, match="episodes"):
        budget.run_bounds(flags, episodes=0)


def test_the_verdict_compares_the_paper_with_the_best_high_and_the_worst_low():
    lows, highs = [0.05, 0.10, 0.20], [0.90, 0.95, 0.93]
    assert budget.reach_verdict(0.974, lows, highs) == "out of reach"
    assert budget.reach_verdict(0.95, lows, highs) == "within reach"  # reaching it exactly is within reach
    assert budget.reach_verdict(0.50, lows, highs) == "within reach"
    assert budget.reach_verdict(0.05, lows, highs) == "within reach"  # the worst seed's low, not the mean's
    assert budget.reach_verdict(0.04, lows, highs) == "passed"
    assert budget.reach_verdict(0.0, [0.0], [0.85]) == "within reach"  # '—' against a run that never succeeded
    # 82 successes in 150 reach 93.2 % exactly, however the two floats round
    low, high = budget.run_bounds([1] * 82 + [0] * 68)
    assert budget.reach_verdict(budget.paper_rate("ist", "hch_d2.2_h0.3"), [low], [high]) == "within reach"
    assert budget.reach_verdict(0.9320001, [low], [high]) == "out of reach"
    assert budget.reach_verdict(0.0819999, [low], [high]) == "passed" and budget.reach_verdict(0.082, [low], [high]) \
        == "within reach"


def test_paper_rate_reads_the_ist_row_for_every_ist_variant_and_dash_as_zero():
    for m in ("ist_published", "bias", "ist"):
        assert budget.paper_rate(m, "hcu_h0.3") == pytest.approx(0.974)
    assert budget.paper_rate("pst", "hch_d2.2_h0.3") == pytest.approx(0.735)
    assert budget.paper_rate("sac", "hcu_h0.3") == 0.0  # the paper's '—'
    assert budget.paper_rate("sac", "hcu_h0.9") is None and budget.paper_rate("other", "hcu_h0.3") is None


@pytest.fixture()
def two_studies(tmp_path, monkeypatch):
    """A first study (ist, sac; sac also at 10 episodes) and an authors' study (ist_published, bias) that reuses
    the first study's SAC, with ist_published also at 10 episodes on HCU h=0.3 (the tests' budget: 10)."""
    first = Study.at("first", tmp_path / "first", tmp_path / "reports" / "first")
    authors = Study.at("authors", tmp_path / "authors", tmp_path / "reports" / "authors")
    monkeypatch.setitem(STUDIES, "first", first)
    monkeypatch.setitem(STUDIES, "authors", authors)
    budget_root = budget.budget_dir(budget.PAPER_EPISODES)
    flags = {0: [1, 1, 0, 1], 1: [0, 0, 0, 1], 2: [0, 0, 0, 0]}  # 3, 1, 0 successes in 4
    for s, f in flags.items():
        for geom in (HCH, HCU):
            fam = "hch" if geom is HCH else "hcu"
            write_run(authors.runs, "auto", "ist_published", fam, geom, s, f)
            write_run(authors.runs, "auto", "bias", fam, geom, s, [0, 0, 0, 0])
            write_run(first.runs, "auto", "sac", fam, geom, s, f[::-1])
            write_run(first.runs, "auto", "ist", fam, geom, s, [1, 1, 1, 1])
        write_run(authors.runs / budget_root, "auto", "ist_published", "hcu", HCU, s, [1] * 8 + [0] * 2)  # 0.8
        write_run(first.runs / budget_root, "auto", "sac", "hch", HCH, s, [1] * 9 + [s == 0])  # 1.0, 0.9, 0.9
        write_run(first.runs, "0.5", "ist", "hch", HCH, s, [0, 0, 0, 0])  # the arm: never read
    return first, authors


def test_level_runs_hold_the_grid_the_budget_and_the_reused_method_at_alpha_auto(two_studies):
    first, authors = two_studies
    runs, full = budget.level_runs(authors, load_study("study/authors/params.yaml"))
    assert sorted({r.method for r in runs}) == ["bias", "ist_published", "sac"]  # the first study's ist: not reused
    assert {(r.method, r.episodes) for r in full} == {("ist_published", 10), ("sac", 10)}
    runs, full = budget.level_runs(first, load_study("study/params.yaml"))
    assert {r.alpha for r in runs} == {"auto"} and len(runs) == 12  # ist and sac, 2 levels x 3 seeds
    assert {(r.method, r.level) for r in full} == {("sac", "hch_d2.2_h0.3")}


def test_budget_differences_against_the_paper_and_between_methods_on_known_runs(tmp_path):
    """At the budget: each method minus the paper's cell (its interval shifted by the paper's rate) and each pair,
    the earlier in METHOD_ORDER minus the later; identical flags on every seed give a zero-width pair interval."""
    for s in range(3):
        write_run(tmp_path, "auto", "bias", "hch", HCH, s, [1] * 9 + [0])  # 0.9 each seed
        write_run(tmp_path, "auto", "ist_published", "hch", HCH, s, [1] * 9 + [0])  # 0.9
        write_run(tmp_path, "auto", "pss", "hch", HCH, s, [1] * 5 + [0] * 5)  # 0.5
    diffs = budget.budget_differences(load_runs(tmp_path), n_boot=400)
    assert tuple(diffs.columns) == budget.BUDGET_DIFFERENCE_COLUMNS
    got = {(r.method, r.versus): round(r.difference, 6) for r in diffs.itertuples(index=False)}
    assert got == {("ist_published", "paper"): round(0.9 - 0.932, 6), ("ist_published", "bias"): 0.0,
                   ("ist_published", "pss"): 0.4, ("bias", "paper"): round(0.9 - 0.932, 6), ("bias", "pss"): 0.4,
                   ("pss", "paper"): round(0.5 - 0.501, 6)}
    paper = diffs[(diffs.method == "bias") & (diffs.versus == "paper")].iloc[0]
    lo, hi = study_bootstrap_ci([r.success for r in load_runs(tmp_path) if r.method == "bias"])
    assert (paper.ci_low, paper.ci_high) == pytest.approx((lo - 0.932, hi - 0.932))
    pss = diffs[(diffs.method == "bias") & (diffs.versus == "pss")].iloc[0]
    assert 0.0 < pss.ci_low <= 0.4 <= pss.ci_high  # 0.9 against 0.5 on every seed: bias higher
    md = budget.budget_differences_markdown(diffs)
    assert "| bias | pss | hch_d2.2_h0.3 | 10 | +40.0 [" in md and md.count("higher") >= 2
    assert "| pss | the paper's cell |" in md and "cannot tell" in md
    assert budget.budget_differences_markdown(diffs.iloc[:0]).startswith("No run at the paper's budget")


def study_bootstrap_ci(runs):
    from ist.study.bootstrap import bootstrap_ci

    return bootstrap_ci(runs, n_boot=400, seed=0)


def test_budget_table_bounds_and_verdicts_on_known_runs(two_studies):
    _, authors = two_studies
    runs, full = budget.level_runs(authors, load_study("study/authors/params.yaml"))
    tab = budget.budget_table(runs, full, LEVELS, episodes=10)
    assert list(tab.columns[:9]) == list(budget.BUDGET_COLUMNS)
    assert list(zip(tab.method, tab.level, strict=True)) == [(m, lv.name) for m in ("ist_published", "bias", "sac")
                                                             for lv in LEVELS]
    row = {(r.method, r.level): r for r in tab.itertuples(index=False)}
    # ist_published on HCH: 3, 1, 0 of 4 -> lows .3 .1 0, highs .9 .7 .6; the paper's 93.2 > the best high .9
    r = row[("ist_published", "hch_d2.2_h0.3")]
    assert (r.paper, r.seeds, r.episodes) == (pytest.approx(0.932), 3, 4)
    assert (r.low, r.high, r.best_high) == pytest.approx((0.4 / 3, 2.2 / 3, 0.9))
    assert r.verdict == "out of reach"
    # on HCU it is read from its 10-episode runs: 0.8 each, low = high
    r = row[("ist_published", "hcu_h0.3")]
    assert (r.low, r.high, r.best_high, r.episodes, r.verdict) == (pytest.approx(0.8), pytest.approx(0.8),
                                                                     pytest.approx(0.8), 10, "out of reach")
    assert row[("bias", "hcu_h0.3")].high == pytest.approx(0.6)  # never succeeds: 6 unseen episodes at most
    # SAC on HCH at the budget: 1.0, 0.9, 0.9 against the paper's 80.5: above the worst low
    r = row[("sac", "hch_d2.2_h0.3")]
    assert (r.low, r.best_high, r.verdict) == (pytest.approx(2.8 / 3), pytest.approx(1.0), "passed")
    # SAC on HCU against the paper's '—' (0 %): lows .3, .1, 0 (its flags reversed): not above the worst low
    assert (row[("sac", "hcu_h0.3")].paper, row[("sac", "hcu_h0.3")].verdict) == (0.0, "within reach")


def test_counts_per_method_and_per_paper_cell():
    tab = pd.DataFrame({"method": ["ist_published", "ist", "ist_published", "ist", "pst", "pst"],
                        "level": ["a", "a", "b", "b", "a", "b"],
                        "verdict": ["out of reach", "within reach", "out of reach", "out of reach", "passed",
                                    "out of reach"]})
    per_method, per_cell = budget.reach_counts(tab)
    assert per_method.set_index("method").loc["ist_published", ["out of reach", "within reach", "cells"]].tolist() \
        == [2, 0, 2]
    assert per_method.set_index("method").loc["pst", ["out of reach", "passed"]].tolist() == [1, 1]
    ist = per_cell.set_index("paper_row").loc["ist"]
    # level a: ist_published out, ist within -> out for some method only; level b: both out
    assert (ist["cells"], ist["out of reach for every method"], ist["out of reach for some method"]) == (2, 1, 2)
    assert ist["methods"] == "ist_published/ist"


def test_budget_markdown_says_which_cells_are_read_at_the_budget_and_counts(two_studies):
    _, authors = two_studies
    runs, full = budget.level_runs(authors, load_study("study/authors/params.yaml"))
    tab = budget.budget_table(runs, full, LEVELS, episodes=10)
    md = budget.budget_markdown(tab, study_name="authors", episodes=4, budget=10)
    assert "read from its runs at the paper's budget" in md and "ist_published hcu_h0.3" in md
    assert "The three seeds of a cell are three draws of a method" in md
    n_out = int((tab.verdict == "out of reach").sum())
    assert f"{n_out} of {len(tab)} method x level cells are out of reach" in md


# ------------------------------------------------------------------------------------------ aggregates


def test_iqm_is_the_mean_of_the_middle_half():
    m = np.array([[0.0, 0.1], [0.2, 0.9], [0.5, 0.5], [1.0, 0.3]])  # sorted: 0 .1 .2 .3 .5 .5 .9 1
    assert aggregate.iqm(m) == pytest.approx((0.2 + 0.3 + 0.5 + 0.5) / 4)  # 0.375; the mean is 0.4375
    squares = (np.arange(27.0) ** 2).reshape(3, 9)  # 27 scores: the 6 lowest and 6 highest are cut
    assert aggregate.iqm(squares) == pytest.approx((2870 - 55) / 15)  # sum of i^2 for i = 6..20, over 15


def test_p_improve_counts_ties_one_half_and_averages_over_levels():
    x = np.array([[1.0, 0.0], [0.5, 0.0]])
    y = np.array([[0.5, 0.0], [0.0, 1.0]])
    # level 1: 1>.5, 1>0, .5=.5 (one half), .5>0 -> 3.5/4; level 2: 0=0 twice (one half each), 0<1 twice -> 1/4
    assert aggregate.p_improve(x, y) == pytest.approx((0.875 + 0.25) / 2)
    assert aggregate.p_improve(x, y) + aggregate.p_improve(y, x) == pytest.approx(1.0)
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 5, size=(3, 4)) / 4, rng.integers(0, 5, size=(4, 4)) / 4  # many ties
    u = np.mean([mannwhitneyu(a[:, j], b[:, j]).statistic / (3 * 4) for j in range(4)])
    assert aggregate.p_improve(a, b) == pytest.approx(u)
    with pytest.raises(ValueError, match="same levels"):
        aggregate.p_improve(x, y[:, :1])


def test_the_stratified_bootstrap_resamples_runs_within_each_level():
    scores = np.array([[0.0, 10.0], [1.0, 20.0], [2.0, 30.0]])
    draws = aggregate.stratified_resample(scores, 2000, np.random.default_rng(0))
    assert draws.shape == (2000, 3, 2)
    assert set(np.unique(draws[:, :, 0])) == {0.0, 1.0, 2.0} and set(np.unique(draws[:, :, 1])) == {10.0, 20.0, 30.0}
    # levels drawn on their own: the run picked at level 1 says nothing of the one at level 2
    assert not np.array_equal(draws[:, :, 1], draws[:, :, 0] * 10 + 10)
    # two runs, one level, 0 and 1: the drawn mean is 0, .5, 1 with chances 1/4, 1/2, 1/4
    means = aggregate.stratified_resample(np.array([[0.0], [1.0]]), 20000, np.random.default_rng(1)).mean(axis=(1, 2))
    assert np.mean(means == 0.5) == pytest.approx(0.5, abs=0.02)
    assert aggregate.iqm_ci(np.array([[0.0], [1.0]]), n_boot=20000) == (0.0, 1.0)


def test_intervals_hold_the_estimate_are_seeded_and_collapse_where_runs_agree():
    rng = np.random.default_rng(5)
    m = rng.uniform(size=(3, 9))
    lo, hi = aggregate.iqm_ci(m, n_boot=4000, seed=0)
    assert lo <= aggregate.iqm(m) <= hi and lo < hi
    assert aggregate.iqm_ci(m, n_boot=4000, seed=0) == (lo, hi)
    assert aggregate.iqm_ci(m, n_boot=4000, seed=1) != (lo, hi)
    same = np.tile(np.linspace(0, 1, 9), (3, 1))  # every run of a level alike: nothing to resample
    assert aggregate.iqm_ci(same, n_boot=500) == pytest.approx((aggregate.iqm(same),) * 2)
    above = same + 2.0
    assert aggregate.p_improve_ci(above, same, n_boot=500) == (1.0, 1.0)
    lo, hi = aggregate.p_improve_ci(m, rng.uniform(size=(3, 9)), n_boot=4000)
    assert 0.0 <= lo < hi <= 1.0


def _runs_of(tmp_path, rates: dict[str, list[list[float]]], drop=()):
    """Runs of each method on LEVELS x seeds 0-2, each with 4 episodes at rate rates[method][seed][level]."""
    for m, by_seed in rates.items():
        for s, row in enumerate(by_seed):
            for lv, rate in zip(LEVELS, row, strict=True):
                if (m, lv.name, s) not in drop:
                    k = round(4 * rate)
                    write_run(tmp_path, "auto", m, lv.family, dict(lv.geometry), s, [1] * k + [0] * (4 - k))
    return load_runs(tmp_path)


def test_score_matrices_are_seeds_by_levels_and_a_missing_run_leaves_the_method_out(tmp_path):
    rates = {"ist": [[0.25, 0.5], [0.75, 1.0], [0.0, 0.5]], "sac": [[0.0, 0.0], [0.25, 0.0], [0.0, 0.0]]}
    runs = _runs_of(tmp_path, rates, drop={("sac", "hcu_h0.3", 1)})
    matrices, skipped = aggregate.score_matrices(runs, ["ist", "sac", "pst"], LEVELS, [0, 1, 2])
    assert list(matrices) == ["ist"] and np.array_equal(matrices["ist"], np.array(rates["ist"]))
    assert skipped == {"sac": "missing runs at hcu_h0.3 (2 of 3 seeds)",
                       "pst": "missing runs at hch_d2.2_h0.3 (0 of 3 seeds), hcu_h0.3 (0 of 3 seeds)"}
    md = aggregate.aggregate_markdown(aggregate.aggregate_table(matrices, ["ist"], n_boot=100), skipped,
                                      study_name="first", seeds=[0, 1, 2], levels=LEVELS, episodes=4, n_boot=100)
    assert "sac: missing runs at hcu_h0.3 (2 of 3 seeds)" in md


def test_aggregate_table_rows_on_known_matrices():
    ist = np.array([[0.2, 0.4], [0.6, 0.8], [0.0, 0.4]])
    pub = np.array([[0.2, 0.9], [0.7, 0.8], [1.0, 0.4]])
    sac = np.zeros((3, 2))
    tab = aggregate.aggregate_table({"ist_published": pub, "ist": ist, "sac": sac}, ["ist_published", "ist"],
                                    n_boot=500)
    assert list(tab.columns) == list(aggregate.AGGREGATE_COLUMNS)
    assert [(r.method, r.versus, r.statistic) for r in tab.itertuples(index=False)] == [
        ("ist_published", "", "iqm"), ("ist", "", "iqm"), ("sac", "", "iqm"),
        ("ist_published", "ist", "p_improve"), ("ist_published", "sac", "p_improve"),
        ("ist", "ist_published", "p_improve"), ("ist", "sac", "p_improve")]
    v = {(r.method, r.versus, r.statistic): r.value for r in tab.itertuples(index=False)}
    # ist's six scores sorted 0 .2 .4 .4 .6 .8: trim_mean cuts int(0.25 * 6) = 1 each end -> (.2+.4+.4+.6)/4
    assert v[("ist", "", "iqm")] == pytest.approx(0.4)
    # ist over sac: level 1 has 2 of 3 ist runs above 0 and one tie -> (6 + 1.5)/9; level 2 all above -> 1
    assert v[("ist", "sac", "p_improve")] == pytest.approx((7.5 / 9 + 1) / 2)
    assert v[("ist_published", "ist", "p_improve")] + v[("ist", "ist_published", "p_improve")] == pytest.approx(1)
    assert all(r.ci_low <= r.value <= r.ci_high for r in tab.itertuples(index=False))


# ------------------------------------------------------------------------------------------ the stage


def test_the_stage_writes_both_reports_with_their_columns(two_studies):
    spec = importlib.util.spec_from_file_location("_study_level", ROOT / "stages" / "study_level.py")
    study_level_stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study_level_stage)
    _, authors = two_studies
    shutil.copy(ROOT / "study" / "authors" / "params.yaml", authors.params)
    study_level_stage.main(authors, n_boot=200)
    bud = pd.read_csv(authors.reports / "budget.csv")
    assert list(bud.columns) == list(budget.BUDGET_COLUMNS)
    assert set(bud["verdict"]) <= set(budget.VERDICTS) and len(bud) == 6  # 3 methods x 2 of the 9 levels
    agg = pd.read_csv(authors.reports / "aggregate.csv", keep_default_na=False)
    assert list(agg.columns) == list(aggregate.AGGREGATE_COLUMNS)
    assert agg.empty  # 2 of the 9 levels only: every method lacks runs and is left out, with a note
    md = (authors.reports / "aggregate.md").read_text()
    assert "ist_published: missing runs at hch_d3.2_h0.3 (0 of 3 seeds)" in md
    assert "out of reach" in (authors.reports / "budget.md").read_text()
