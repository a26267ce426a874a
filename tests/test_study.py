"""The study's plan, reading, interval, table, reports and stages (ist/study/, stages/study_tables.py); seconds."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ist import study
from ist.io import read_json, write_json, write_tsv
from ist.params import ParamError, level_name, load_study
from ist.runs import plan as run_plan
from ist.study import plan
from ist.study.inputs import write as write_inputs
from ist.study.studies import FIRST, Study
from tiny_project import save_tiny_diayn

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def params():
    """The first study's own params file (what its units trained with)."""
    return load_study(ROOT / "study" / "params.yaml")


def write_run(root: Path, alpha: str, method: str, family: str, geometry: dict, seed: int, success, returns=None,
              layout: str = "unit", max_steps: int = 500) -> dict:
    """One run's files exactly as stages/transfer.py writes them, below the study layout."""
    level = level_name(family, geometry)
    success = [int(s) for s in success]
    returns = list(returns) if returns is not None else [float(100 * s - 50 + i) for i, s in enumerate(success)]
    unit = root / study.alpha_dir(alpha) / method / (family if layout == "unit" else "")
    run_dir = unit / level / f"seed{seed}"
    write_tsv(run_dir / "episodes.tsv", [{"episode": i + 1, "step": 100 * (i + 1), "return": r, "length": 100,
                                          "success": s} for i, (s, r) in enumerate(zip(success, returns, strict=True))])
    write_tsv(run_dir / "eval.tsv", [{"episode": 1, "return": 1.0, "length": 100, "success": 1}],
              ["episode", "return", "length", "success"])
    row = {"method": method, "family": family, "level": level, "seed": seed, "geometry": geometry,
           "success_rate": sum(success) / len(success), "eval_success_rate": 1.0,
           "mean_return": float(np.mean(returns)), "steps": 100 * len(success), "updates_per_s": 10.0,
           "members": 9, "max_steps": max_steps, "run_seed": 123}
    write_json(run_dir / "summary.json", row)
    unit_summary = unit / "summary.json"
    rows = read_json(unit_summary)["runs"] if unit_summary.exists() else []
    write_json(unit_summary, {"method": method, "runs": rows + [row]})
    return row


HCH = [{"d": 2.2, "h": 0.3}, {"d": 3.2, "h": 0.3}, {"d": 3.2, "h": 0.35}]
FLAGS = {0: [1, 0, 0, 1], 1: [1, 1, 1, 1], 2: [0, 0, 0, 1]}  # per seed: rates 0.5, 1.0, 0.25


def fake_root(root: Path) -> Path:
    """IST and SAC on the HCH levels at alpha auto (3 seeds), IST on one HCH level at 0.5 (2 seeds)."""
    for method in ("ist", "sac"):
        for geom in HCH:
            for seed, flags in FLAGS.items():
                write_run(root, "auto", method, "hch", geom, seed, flags if method == "ist" else [0, 0, 0, 0])
    for seed in (0, 1):
        write_run(root, "0.5", "ist", "hch", HCH[0], seed, [1, 1, 0, 0])
    return root


# ------------------------------------------------------------------------------------------ the interval


def test_bootstrap_identical_flags_give_a_zero_width_interval():
    assert study.bootstrap_ci([np.ones(50)] * 3) == (1.0, 1.0)
    assert study.bootstrap_ci([np.zeros(50)] * 3) == (0.0, 0.0)
    # runs reduced to their rates: the seed-only bootstrap of identical rates has no width
    assert study.bootstrap_ci([0.3, 0.3, 0.3]) == pytest.approx((0.3, 0.3))
    flags = [np.array([1, 0, 1, 0])] * 3
    assert study.bootstrap_ci(flags, resample="seeds") == pytest.approx((0.5, 0.5))
    lo, hi = study.bootstrap_ci(flags)  # the episode level sees that 4 episodes say little
    assert lo < 0.5 < hi


def test_bootstrap_contains_the_mean_and_narrows_with_episodes():
    rng = np.random.default_rng(1)
    runs = [rng.random(150) < p for p in (0.2, 0.35, 0.5)]
    mean = np.mean([r.mean() for r in runs])
    lo, hi = study.bootstrap_ci(runs)
    assert lo < mean < hi and 0 <= lo and hi <= 1
    few = [np.tile([1, 0], 5)] * 3  # rate 0.5, 10 episodes a run
    many = [np.tile([1, 0], 500)] * 3  # rate 0.5, 1000 episodes a run
    w_few = np.subtract(*study.bootstrap_ci(few)[::-1])
    w_many = np.subtract(*study.bootstrap_ci(many)[::-1])
    assert 0 < w_many < w_few / 5


def test_bootstrap_is_deterministic_and_matches_explicit_episode_resampling():
    runs = [np.array([1, 0, 0, 1, 1]), np.array([0, 0, 1]), np.array([1, 1, 1, 1, 0, 1])]
    a = study.bootstrap_ci(runs, seed=7)
    assert a == study.bootstrap_ci(runs, seed=7)
    rng = np.random.default_rng(0)
    longer = [rng.random(150) < p for p in (0.3, 0.4, 0.6)]
    assert study.bootstrap_ci(longer, seed=7, n_boot=30) != study.bootstrap_ci(longer, seed=8, n_boot=30)
    # values that are not 0/1 take the explicit resampling path; on 2 x flags it must agree up to Monte Carlo error
    b = np.array(study.bootstrap_ci([2.0 * r for r in runs], seed=7)) / 2
    assert np.allclose(a, b, atol=0.03)
    assert np.isnan(study.bootstrap_ci([])).all()
    with pytest.raises(ValueError, match="resample"):
        study.bootstrap_ci(runs, resample="episodes")


def test_seed_only_bootstrap_of_three_seeds_is_coarse():
    rates = [0.1, 0.4, 0.9]
    rng = np.random.default_rng(0)
    means = np.array(rates)[rng.integers(0, 3, size=(10_000, 3))].mean(1)
    assert len(np.unique(means.round(12))) == 10  # why the study resamples episodes as well


# ------------------------------------------------------------------------------------------ the plan


def test_difference_interval_on_known_inputs():
    """Against a method that never succeeds, the difference's draws are IST's own: the same interval, seed for seed."""
    ist = [np.array(FLAGS[s]) for s in (0, 1, 2)]
    zero = [np.zeros(7), np.zeros(4)]
    assert study.bootstrap_difference_ci(ist, zero, n_boot=5000, seed=3) == study.bootstrap_ci(ist, n_boot=5000, seed=3)
    # two methods that always (resp. never) succeed: a difference of exactly 1, whatever is drawn
    assert study.bootstrap_difference_ci([np.ones(5)] * 3, zero, n_boot=500) == (1.0, 1.0)
    # a method against itself: the interval is symmetric about 0 up to the draws, and holds 0
    lo, hi = study.bootstrap_difference_ci(ist, ist, n_boot=20000, seed=1)
    assert lo < 0 < hi and abs(lo + hi) < 0.05
    assert all(np.isnan(study.bootstrap_difference_ci(ist, [], n_boot=10)))


def test_differences_table_and_verdicts(tmp_path, params):
    """IST (rates 0.5, 1.0, 0.25 over 3 seeds) against SAC (never succeeds) on each HCH level, at alpha auto."""
    runs = study.load_runs(fake_root(tmp_path))
    diffs = study.differences(runs, n_boot=2000)
    assert tuple(diffs.columns) == study.DIFFERENCE_COLUMNS
    assert len(diffs) == 3 and set(diffs["versus"]) == {"sac"} and set(diffs["alpha"]) == {"auto"}  # 0.5: no SAC
    assert list(diffs["level"]) == [level_name("hch", g) for g in HCH]
    assert np.allclose(diffs["difference"], (0.5 + 1.0 + 0.25) / 3)
    ist0 = [r.success for r in sorted(runs, key=lambda r: r.seed) if r.method == "ist" and r.alpha == "auto"
            and r.level == diffs["level"][0]]
    assert (diffs["ci_low"][0], diffs["ci_high"][0]) == study.bootstrap_ci(ist0, n_boot=2000)
    assert study.verdict(0.1, 0.3) == "IST leads" and study.verdict(-0.3, -0.1) == "IST trails"
    assert study.verdict(-0.1, 0.2) == "cannot tell"
    assert study.verdict(-0.3, -0.1, above="0.5 higher", below="0.5 lower") == "0.5 lower"
    assert study.difference_text(0.123, -0.04, 0.2) == "+12.3 [-4.0, +20.0]"
    md = study.differences_markdown(diffs, study.study_levels(params)).splitlines()
    assert [line.split(" | ")[0] for line in md[3:]] == ["| IST − PST", "| IST − PSS", "| IST − SAC"]
    assert md[5].split(" | ")[1].endswith("IST leads") and md[5].split(" | ")[1].startswith("+58.3 [")
    assert md[3].count(study.MISSING_CELL) == 9


def test_temperature_differences_compare_each_method_with_itself_at_auto(tmp_path, params):
    """The arm (0.5) minus auto, per method and arm level: IST 0.5 - 0.583; SAC always at 0.5, never at auto."""
    root = fake_root(tmp_path)
    for seed in (0, 1):
        write_run(root, "0.5", "sac", "hch", HCH[0], seed, [1, 1, 1, 1])
    runs = study.load_runs(root)
    temps = study.temperature_differences(runs, 0.5, n_boot=2000)
    assert tuple(temps.columns) == study.TEMPERATURE_COLUMNS
    assert list(temps["method"]) == ["ist", "sac"] and set(temps["level"]) == {"hch_d2.2_h0.3"}  # only where both ran
    assert set(temps["alpha"]) == {"0.5"}
    assert np.allclose(temps["difference"], [0.5 - (0.5 + 1.0 + 0.25) / 3, 1.0])
    arm = [r.success for r in sorted(runs, key=lambda r: r.seed) if (r.alpha, r.method) == ("0.5", "ist")]
    auto = [r.success for r in sorted(runs, key=lambda r: r.seed)
            if (r.alpha, r.method, r.level) == ("auto", "ist", "hch_d2.2_h0.3")]
    assert (temps["ci_low"][0], temps["ci_high"][0]) == study.bootstrap_difference_ci(arm, auto, n_boot=2000)
    assert (temps["ci_low"][1], temps["ci_high"][1]) == (1.0, 1.0)  # every episode at 0.5, none at auto
    assert len(study.temperature_differences(runs, "auto")) == 0 and len(study.temperature_differences(runs, 0.7)) == 0
    arm_levels = [lv for lv in study.study_levels(params) if lv.name == "hch_d2.2_h0.3"]
    md = study.temperature_markdown(temps, arm_levels, 0.5).splitlines()
    assert [line.split(" | ")[0] for line in md[3:]] == ["| IST: 0.5 − auto", "| PST: 0.5 − auto",
                                                        "| PSS: 0.5 − auto", "| SAC: 0.5 − auto"]
    assert md[3].endswith(": cannot tell |") and md[3].split(" | ")[1].startswith("-8.3 [")
    assert md[6] == "| SAC: 0.5 − auto | +100.0 [+100.0, +100.0]: 0.5 higher |" and md[4].endswith(study.MISSING_CELL + " |")


def test_success_within_counts_only_successes_inside_the_window(tmp_path):
    runs = study.load_runs(fake_root(tmp_path))  # every episode 100 steps long
    at = study.success_within(runs, 100)
    assert len(at) == 7 and list(at.columns[:4]) == ["method", "family", "level", "alpha"]
    ist = at[(at.method == "ist") & (at.alpha == "auto")]
    assert np.allclose(ist.success_within, (0.5 + 1.0 + 0.25) / 3) and np.allclose(ist.success_rate, 1.75 / 3)
    assert (study.success_within(runs, 99).success_within == 0).all()  # one step short: no success counts
    assert at.iloc[-1].alpha == "0.5" and at.iloc[-1].seeds == 2 and at.iloc[-1].success_within == 0.5
    with pytest.raises(ValueError):
        study.success_within(runs, 0)


def test_units_cover_the_grid_and_the_arm(params):
    us = [u for u in study.units(params) if not u.budget]  # the budget's units: test_study_unit.py
    main = [u for u in us if u.alpha == "auto"]
    arm = [u for u in us if u.alpha == "0.5"]
    assert len(main) == 12 and len(arm) == 4 and len(us) == 16
    assert len({u.name for u in us}) == 16 and len({u.path for u in us}) == 16
    cells = {(u.method, lv.name, s) for u in main for lv in u.levels for s in u.seeds}
    assert len(cells) == 4 * 9 * 3
    assert {(u.method, lv.family) for u in arm for lv in u.levels} == {(m, "hch") for m in study.METHODS}
    assert sum(u.members for u in arm) == 4 * 1 * 3  # the arm: one level (HCH d=2.2 h=0.3), 3 seeds
    assert {lv.name for u in arm for lv in u.levels} == {"hch_d2.2_h0.3"}
    assert all(u.episodes >= 150 and len(u.seeds) >= 3 for u in us)
    pss = next(u for u in us if u.name == "auto-pss-hca")
    assert pss.max_steps == 1000 and pss.path == "alpha-auto/pss/hca" and pss.members == 9
    assert [lv.name for lv in pss.levels] == ["hca_u8", "hca_u13.76", "hca_u19.5"]
    assert pss.shards == 3 and pss.transfer_params["shards"] == 3  # study.by_level: [pss]
    assert {u.method for u in us if u.shards > 1} == set(params["study"]["by_level"])
    with pytest.raises(ParamError, match=r"these params have no study group .*study/params\.yaml"):
        study.units({k: v for k, v in params.items() if k != "study"})
    assert next(u for u in us if u.name == "0.5-sac-hch").transfer_params == {
        "env": "hch", "methods": ["sac"], "seeds": [0, 1, 2], "episodes": 150, "shards": 1, "threads": 1, "alpha": 0.5}


def test_an_arm_unit_trains_its_arm_levels_only(params):
    """The arm's unit trains the transfer stage's plan on its levels alone; the main units on all three."""
    arm = plan.find_unit(params, "0.5-ist-hch")
    up = plan.unit_params(params, arm)
    assert up["envs"]["hch"]["levels"] == [{"d": 2.2, "h": 0.3}] and up["transfer"]["alpha"] == 0.5
    assert [(lv, s) for _, lv, s in run_plan(up)] == [({"d": 2.2, "h": 0.3}, s) for s in (0, 1, 2)]
    main = plan.unit_params(params, plan.find_unit(params, "auto-ist-hch"))
    assert main["envs"] == params["envs"] and len(run_plan(main)) == 9
    # levels of two families: a unit a method and family, each on its own arm levels, in the table's order
    two = study.units(params, arm_levels=["hcu_h0.3", "hch_d3.2_h0.35", "hch_d2.2_h0.3"], methods=["pst"])
    assert [(u.name, [lv.name for lv in u.levels]) for u in two if u.alpha == "0.5"] == [
        ("0.5-pst-hch", ["hch_d2.2_h0.3", "hch_d3.2_h0.35"]), ("0.5-pst-hcu", ["hcu_h0.3"])]
    with pytest.raises(ParamError, match=r"study\.arm_levels: unknown level 'hch_d9'; allowed: hch_d2\.2_h0\.3, "):
        study.units(params, arm_levels=["hch_d9"])


def test_committed_units_were_trained_at_the_params_their_plan_gives_now(params):
    """Every unit in git recorded the transfer params that the current plan gives it (a committed unit stays valid).

    Only the arrangement may differ: ``shards`` (one population of all levels, or one a level, as
    ``study.by_level`` said when the unit ran), since each member trains as a run alone would
    (tests/test_transfer.py::test_runs_trained_as_one_population_match_runs_alone).
    """
    done = sorted(Path(__file__).resolve().parents[1].glob("study/runs/alpha-*/*/*/summary.json"))
    for f in done:
        rec = json.loads(f.read_text())
        unit = plan.find_unit(params, rec["unit"])
        drop = lambda tp: {k: v for k, v in tp.items() if k != "shards"}  # noqa: E731
        assert drop(rec["transfer_params"]) == drop(unit.transfer_params), rec["unit"]
        shards = rec["transfer_params"]["shards"]
        assert shards in (1, len(unit.levels)), rec["unit"]
        assert len(rec["runs"]) == unit.members
        assert {r["members"] for r in rec["runs"]} == {unit.members // shards}, rec["unit"]
        # the study's params file holds what they ran with: the episode cap, the dtype, the threads
        assert {(r["max_steps"], r["dtype"], r["threads"]) for r in rec["runs"]} == {
            (unit.max_steps, params["transfer"]["dtype"], params["study"]["threads"])}, rec["unit"]


def test_a_study_is_its_paths_and_the_first_is_where_it_always_was(tmp_path):
    import dataclasses

    from ist.study.studies import STUDIES, get

    assert (FIRST.name, FIRST.root, FIRST.params, FIRST.runs, FIRST.inputs, FIRST.reports) == (
        "first", Path("study"), Path("study/params.yaml"), Path("study/runs"), Path("study/inputs"),
        Path("reports/study"))
    assert STUDIES["first"] is FIRST and get("first") is FIRST and get(FIRST) is FIRST
    second = Study.at("authors", "study/authors", "reports/study/authors")  # how a second study is laid out
    assert (second.params, second.runs, second.inputs, second.reports) == (
        Path("study/authors/params.yaml"), Path("study/authors/runs"), Path("study/authors/inputs"),
        Path("reports/study/authors"))
    moved = FIRST.under(tmp_path)
    assert (moved.name, moved.runs, moved.reports) == ("first", tmp_path / "study" / "runs", tmp_path / "reports" / "study")
    with pytest.raises(ParamError, match=r"^--study: unknown study 'nope'; allowed: first"):
        get("nope")
    with pytest.raises(dataclasses.FrozenInstanceError):
        FIRST.name = "other"
    assert FIRST.under(ROOT).load_params()["study"]["seeds"] == [0, 1, 2]


def test_estimate_minutes_on_known_numbers(params):
    ist = next(u for u in study.units(params) if u.name == "auto-ist-hch")
    pss = next(u for u in study.units(params) if u.name == "auto-pss-hch")
    # 9 members x (150 + 2 x 5 evaluation episodes) x 500 steps = 720,000 member steps; at 400/s: 30 min
    assert study.estimate_minutes(ist, 400, overhead_minutes=0) == pytest.approx(30.0)
    assert study.estimate_minutes(ist, 400) == pytest.approx(31.0)
    assert study.estimate_minutes(pss, 400, overhead_minutes=0) == pytest.approx(60.0)
    assert all(study.estimate_minutes(u, 372) <= 90 for u in study.units(params) if not u.budget)
    with pytest.raises(ValueError):
        study.estimate_minutes(ist, 0)


def test_a_step_budget_reaches_the_units_params_and_bounds(params):
    """study.steps: every unit trains each run to at most that many env steps (transfer.steps), and its time bound
    counts those instead of every episode at its cap; absent, the units' params are as before the key existed."""
    assert params["study"]["steps"] is None and "steps" not in plan.find_unit(params, "auto-ist-hch").transfer_params
    budgeted = {**params, "study": {**params["study"], "steps": 20_000}}
    ist = plan.find_unit(budgeted, "auto-ist-hch")
    assert ist.transfer_params["steps"] == 20_000 and ist.run_steps == 20_000
    assert plan.unit_params(budgeted, ist)["transfer"]["steps"] == 20_000
    # 9 members x (20,000 + 2 x 5 evaluation episodes x 500 steps) = 225,000 member steps; at 250/s: 15 min
    assert study.estimate_minutes(ist, 250, overhead_minutes=0) == pytest.approx(15.0)
    huge = plan.find_unit({**params, "study": {**params["study"], "steps": 10**9}}, "auto-ist-hch")
    assert huge.run_steps == 150 * 500  # the episodes end it first


def test_format_alpha():
    assert study.format_alpha("auto") == "auto" and study.format_alpha(0.5) == "0.5"
    assert study.format_alpha("0.50") == "0.5" and study.alpha_dir(0.5) == "alpha-0.5"
    with pytest.raises(ValueError):
        study.format_alpha("hot")


# ------------------------------------------------------------------------------------------ reading and the table


def test_load_runs_reads_the_layout(tmp_path):
    root = fake_root(tmp_path / "runs")
    write_run(tmp_path / "flat", "auto", "pst", "hch", HCH[1], 4, [1, 0], layout="flat")  # <method>/<level>/seed<s>
    runs = study.load_runs(root)
    assert len(runs) == 2 * 3 * 3 + 2
    r = next(r for r in runs if r.method == "ist" and r.seed == 2 and r.level == "hch_d3.2_h0.35")
    assert r.alpha == "auto" and r.success.tolist() == FLAGS[2] and r.success_rate == 0.25 and r.max_steps == 500
    flat, = study.load_runs(tmp_path / "flat")
    assert (flat.alpha, flat.method, flat.level, flat.seed) == ("auto", "pst", "hch_d3.2_h0.3", 4)
    assert study.load_runs(tmp_path / "nothing") == []
    # an output being swapped in (pipeline.output_dir) is not read
    shutil.copytree(root / "alpha-0.5" / "ist" / "hch", tmp_path / "copy")
    shutil.move(tmp_path / "copy", root / "alpha-0.5" / "ist" / ".hch.partial")
    assert len(study.load_runs(root)) == len(runs)


def test_load_runs_refuses_a_summary_that_disagrees_with_its_episodes(tmp_path):
    write_run(tmp_path, "auto", "ist", "hch", HCH[0], 0, [1, 0, 0, 0])
    path = tmp_path / "alpha-auto/ist/hch/hch_d2.2_h0.3/seed0/summary.json"
    s = read_json(path)
    s["success_rate"] = 0.9
    write_json(path, s)
    with pytest.raises(ValueError, match="disagrees"):
        study.load_runs(tmp_path)


def test_study_table_rows_and_rates(tmp_path):
    table = study.study_table(study.load_runs(fake_root(tmp_path)), n_boot=2000)
    assert tuple(table.columns) == study.TABLE_COLUMNS
    assert len(table) == 2 * 3 + 1
    assert not table.duplicated(["method", "level", "alpha"]).any()
    assert list(table["alpha"].unique()) == ["auto", "0.5"]  # auto first
    assert list(table["method"][:6]) == ["ist"] * 3 + ["sac"] * 3
    assert list(table["level"][:3]) == ["hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"]
    ist = table[(table.method == "ist") & (table.alpha == "auto")]
    assert np.allclose(ist["success_rate"], (0.5 + 1.0 + 0.25) / 3)  # the mean over seeds of each run's rate
    assert (ist["seeds"] == 3).all() and (ist["episodes"] == 4).all()
    assert ((ist["ci_low"] <= ist["success_rate"]) & (ist["success_rate"] <= ist["ci_high"])).all()
    sac = table[table.method == "sac"]
    assert (sac[["success_rate", "ci_low", "ci_high"]] == 0).all().all()
    arm = table[table.alpha == "0.5"].iloc[0]
    assert (arm.method, arm.level, arm.seeds, arm.success_rate) == ("ist", "hch_d2.2_h0.3", 2, 0.5)
    returns = np.mean([np.mean([100 * s - 50 + i for i, s in enumerate(f)]) for f in FLAGS.values()])
    assert ist["mean_return"].iloc[0] == pytest.approx(returns)
    assert study.study_table([]).columns.tolist() == list(study.TABLE_COLUMNS)
    metrics = study.flat_metrics(table)
    assert metrics["auto.ist.hch_d2.2_h0.3.success_rate"] == pytest.approx(1.75 / 3)
    assert metrics["0.5.ist.hch_d2.2_h0.3.seeds"] == 2 and "auto.sac.hch_d3.2_h0.35.ci_high" in metrics


def test_table_markdown_layout(tmp_path, params):
    runs = study.load_runs(fake_root(tmp_path))
    table = study.study_table(runs, n_boot=2000)
    levels = study.study_levels(params)
    md = study.table_markdown(table, levels).splitlines()
    assert md[0] == "| Environment | HCH | | | HCA | | | HCU | | |"
    assert md[2] == ("| | d=2.2 h=0.3 | d=3.2 h=0.3 | d=3.2 h=0.35 | u=8° | u=13.76° | u=19.5° "
                     "| h=0.25 | h=0.3 | h=0.35 |")
    assert [line.split(" | ")[0] for line in md[3:]] == ["| IST", "| PST", "| PSS", "| SAC"]
    ist = md[3].strip("| ").split(" | ")
    row = table[(table.method == "ist") & (table.alpha == "auto")].iloc[0]
    assert ist[1] == f"{100 * row.success_rate:.1f} [{100 * row.ci_low:.1f}, {100 * row.ci_high:.1f}]"
    assert ist[4] == study.MISSING_CELL and md[4].count(study.MISSING_CELL) == 9  # PST: no runs, nothing typed in
    assert md[6].split(" | ")[1] == "0.0 [0.0, 0.0]"
    beside = study.beside_paper_markdown(table, levels).splitlines()
    assert beside[4].startswith("| *IST, paper* | *93.2* |") and "*—*" in beside[10]  # SAC on HCH h=0.35
    assert len(beside) == 3 + 8
    full = study.study_markdown(table, levels, study.units(params), runs, caps=params["transfer"]["max_steps"],
                                arm_alpha=params["study"]["arm_alpha"], arm_levels=params["study"]["arm_levels"])
    assert "## Temperature fixed at 0.5" in full and "two-level percentile bootstrap" in full
    assert "Units not run yet (13 of 16)" in full and "auto-pst-hch" in full
    assert "0.5-ist-hch (2 of 3 runs)" in full  # the arm: one level x 3 seeds
    assert "auto-sac-hch_d3.2_h0.35 (4 episodes)" in full  # fewer training episodes than the planned 150


def test_paper_table_has_every_cell():
    levels = ["hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35", "hca_u8", "hca_u13.76", "hca_u19.5",
              "hcu_h0.25", "hcu_h0.3", "hcu_h0.35"]
    assert set(study.PAPER_TABLE1) == set(study.METHODS)
    assert all(list(v) == levels for v in study.PAPER_TABLE1.values())
    assert sum(v is None for m in study.PAPER_TABLE1.values() for v in m.values()) == 5
    assert study.paper_cell("ist", "hca_u8") == "100.0" and study.paper_cell("sac", "hcu_h0.3") == "—"


def test_figures_and_frames_skip(tmp_path, params):
    runs = study.load_runs(fake_root(tmp_path / "runs"))
    hch = study.study_levels(params, ["hch"])
    for kind, alpha in (("return", "auto"), ("success", "0.5")):
        png = study.plot_curves(runs, hch, tmp_path / f"{kind}.png", kind=kind, alpha=alpha)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="kind must be one of return, success"):
        study.plot_curves(runs, hch, tmp_path / "x.png", kind="length")
    # the curves one kind draws are the runs' own per-episode values, by method and level, seeds in order
    from ist.study.figures import _by_method_level
    curves = _by_method_level(runs, "auto", "success")
    for r in runs:
        if r.alpha == "auto":
            assert any(np.array_equal(c, r.success) for c in curves[r.method][r.level])
    notes = study.render_ist_frames(runs, params, tmp_path / "frames")
    assert len(notes) == 3 and "policy.pt is missing" in notes[0] and "no IST run" in notes[1]


def test_curves_on_env_steps_take_each_runs_last_finished_episode():
    from ist.study.figures import on_env_steps

    # run a: episodes of 100, 300, 100 steps (ends 100, 400, 500); run b: 50, 50, 400, 100 (ends 50, 100, 500, 600)
    a, b = np.array([0.0, 1.0, 0.5]), np.array([2.0, 3.0, 4.0, 5.0])
    grid, rows = on_env_steps([a, b], [np.cumsum([100, 300, 100]), np.cumsum([50, 50, 400, 100])], points=5)
    assert np.array_equal(grid, [100, 200, 300, 400, 500])  # from the latest first end to the earliest last end
    assert np.array_equal(rows[0], [0.0, 0.0, 0.0, 1.0, 0.5]) and np.array_equal(rows[1], [3.0, 3.0, 3.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="curves for"):
        on_env_steps([a], [])


def test_a_step_budget_draws_the_curves_over_env_steps(tmp_path, params):
    runs = study.load_runs(fake_root(tmp_path / "runs"))
    hch = study.study_levels(params, ["hch"])
    png = study.plot_curves(runs, hch, tmp_path / "steps.png", kind="success", x="steps")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.read_bytes() != study.plot_curves(runs, hch, tmp_path / "ep.png", kind="success").read_bytes()
    with pytest.raises(ValueError, match="x must be episodes or steps"):
        study.plot_curves(runs, hch, tmp_path / "x.png", x="time")


def test_fig8_frames_of_a_tiny_ist_policy(tmp_path, params):
    """Fig. 8 as the stage draws it, on a tiny skill network and an untrained policy (20-step episodes)."""
    import torch

    from ist import transfer
    from ist.distill import SkillNet, save_skill_net
    from ist.io import save_npz
    from ist.sac import SAC, SACConfig

    write_run(tmp_path / "runs", "auto", "ist", "hch", HCH[2], 0, [1, 0], max_steps=20)
    torch.manual_seed(0)
    (tmp_path / "skills").mkdir()
    save_skill_net(tmp_path / "skills" / "skills.pt", SkillNet(17, 3, 6, [16]))
    (tmp_path / "collect").mkdir()
    save_npz(tmp_path / "collect" / "data.npz", states=np.random.default_rng(0).normal(0, 0.2, (200, 17)))
    save_tiny_diayn(tmp_path / "diayn")
    write_inputs(tmp_path / "inputs", skills_dir=tmp_path / "skills", collect_dir=tmp_path / "collect",
                 diayn_dir=tmp_path / "diayn")
    run, = study.load_runs(tmp_path / "runs")
    agent = SAC(21, 4, SACConfig(hidden_sizes=(16,), buffer_size=1, compile=False, device="cpu"))  # IST: 17 + 4, |Z^| + 1
    transfer.save_policy(run.path / "policy.pt", agent, "ist", "hch", HCH[2], 20)
    notes = study.render_ist_frames([run], params, tmp_path / "fig", inputs_dir=tmp_path / "inputs")
    assert notes[0] == "hch_d3.2_h0.35: ist_hch_d3.2_h0.35.png, ist_hch_d3.2_h0.35.gif (seed 0)"
    assert (tmp_path / "fig" / "ist_hch_d3.2_h0.35.png").stat().st_size > 0
    assert (tmp_path / "fig" / "ist_hch_d3.2_h0.35.gif").stat().st_size > 0
    drawn = {x: (tmp_path / "fig" / f"ist_hch_d3.2_h0.35{x}").read_bytes() for x in (".png", ".gif")}
    (tmp_path / "inputs" / "skills.pt").write_bytes(b"other skills")
    assert study.render_ist_frames([run], params, tmp_path / "fig2", inputs_dir=tmp_path / "inputs")[0] == (
        f"hch_d3.2_h0.35: skipped, {tmp_path / 'inputs' / 'skills.pt'} differs from inputs.json's md5")
    # frames drawn before are kept, not redrawn (a replay on another CPU draws another episode)
    (tmp_path / "fig3").mkdir()
    notes = study.render_ist_frames([run], params, tmp_path / "fig3", inputs_dir=tmp_path / "inputs",
                                    keep_dir=tmp_path / "fig")
    assert notes[0] == "hch_d3.2_h0.35: ist_hch_d3.2_h0.35.png, ist_hch_d3.2_h0.35.gif kept (drawn before)"
    assert {x: (tmp_path / "fig3" / f"ist_hch_d3.2_h0.35{x}").read_bytes() for x in (".png", ".gif")} == drawn


# ------------------------------------------------------------------------------------------ the stage


def test_stage_end_to_end(tmp_path):
    fake_root(tmp_path / "study" / "runs")
    shutil.copy(ROOT / "study" / "params.yaml", tmp_path / "study" / "params.yaml")  # the study's own: no params.yaml
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    p = subprocess.run([sys.executable, str(ROOT / "stages" / "study_tables.py"), "--n-boot", "2000"], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "reports" / "study"
    table = pd.read_csv(out / "table.csv", dtype={"alpha": str})
    assert tuple(table.columns) == study.TABLE_COLUMNS and len(table) == 7
    assert set(table["alpha"]) == {"auto", "0.5"}
    md = (out / "table.md").read_text()
    assert "| *IST, paper* |" in md and "Units not run yet" in md and "| IST − SAC | +58.3 [" in md
    diffs = pd.read_csv(out / "differences.csv", dtype={"alpha": str})
    assert tuple(diffs.columns) == study.DIFFERENCE_COLUMNS and len(diffs) == 3
    temps = pd.read_csv(out / "temperature.csv", dtype={"alpha": str})  # IST: the one method at both temperatures
    assert tuple(temps.columns) == study.TEMPERATURE_COLUMNS and list(temps["method"]) == ["ist"]
    assert "| IST: 0.5 − auto | -8.3 [" in md
    metrics = json.loads((out / "metrics.json").read_text())
    assert all(isinstance(v, (int, float)) for v in metrics.values()) and len(metrics) == 7 * 6
    figs = sorted(f.name for f in (out / "figures").iterdir())
    assert figs == sorted([f"{k}_auto_{fam}.png" for k in ("return", "success") for fam in ("hch", "hca", "hcu")]
                          + ["return_0.5_hch.png", "success_0.5_hch.png"])
    assert "Fig. 8 hch_d3.2_h0.35: skipped" in p.stdout
    assert not list((out).glob(".*"))  # no temporary files left


def test_the_walker_study_tables_its_one_family_at_a_step_budget(tmp_path, capsys):
    """The Walker2d study's tables: one family, no temperature arm, bias beside the paper's methods, and runs whose
    episode counts differ (a step budget ends each): every cell's rate is its runs' successes over their episodes."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_study_tables", ROOT / "stages" / "study_tables.py")
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    levels = [{"d": 2.2, "h": 0.1}, {"d": 2.2, "h": 0.2}]
    flags = {0: [0, 0, 0, 0, 0, 1], 1: [0, 1, 1], 2: [0, 0, 0, 0, 0, 0, 0, 0, 1, 1]}  # 6, 3 and 10 episodes
    for method in ("ist", "bias", "sac"):
        for geom in levels:
            for seed, f in flags.items():
                write_run(tmp_path / "runs", "auto", method, "hch", geom, seed, f if method != "sac" else [0] * len(f),
                          max_steps=1000)
    st = Study("walker", tmp_path, ROOT / "study" / "walker2d" / "params.yaml", tmp_path / "runs",
               tmp_path / "inputs", tmp_path / "out")
    stage.main(st, frames=False, n_boot=200)
    table = pd.read_csv(tmp_path / "out" / "table.csv", dtype={"alpha": str})
    assert set(table["method"]) == {"ist", "bias", "sac"} and set(table["level"]) == {"hch_d2.2_h0.1", "hch_d2.2_h0.2"}
    ist = table[(table["method"] == "ist") & (table["level"] == "hch_d2.2_h0.1")].iloc[0]
    assert ist["episodes"] == 3 and ist["success_rate"] == pytest.approx((1 / 6 + 2 / 3 + 2 / 10) / 3, abs=1e-6)  # %.6g
    diffs = pd.read_csv(tmp_path / "out" / "differences.csv", dtype={"alpha": str})
    assert {"bias", "sac"} <= set(diffs["versus"])
    figs = sorted(f.name for f in (tmp_path / "out" / "figures").iterdir())
    assert figs == ["return_auto_hch.png", "success_auto_hch.png"]
    md = (tmp_path / "out" / "table.md").read_text()
    assert md.startswith("# The Walker2d study: sac, bias, ist, pst, pss on its levels")
    assert "120,000 env steps a run" in md and "paper" not in md and "Temperature fixed" not in md
    assert "| IST − bias alone |" in md and "| bias alone | 34.4 [" in md  # bias is a row of its own
    assert "fewer training episodes than planned" not in md  # under a step budget each run has its own count


def test_fig8_frames_on_the_walker2d_study_render_its_body(tmp_path):
    """Fig. 8 of the Walker2d study: its IST policy and skills (both Walker2d's) on its hardest hurdle; a policy
    of the cheetah's is refused by name."""
    import torch

    from ist import transfer
    from ist.bodies import BodyMismatch
    from ist.distill import SkillNet, save_skill_net
    from ist.io import load_torch, save_npz, save_torch
    from ist.sac import SAC, SACConfig

    params = load_study(ROOT / "study" / "walker2d" / "params.yaml")
    geom = {"d": 2.2, "h": 0.2}
    write_run(tmp_path / "runs", "auto", "ist", "hch", geom, 0, [0, 0], max_steps=20)
    torch.manual_seed(0)
    (tmp_path / "skills").mkdir()
    save_skill_net(tmp_path / "skills" / "skills.pt", SkillNet(17, 3, 6, [16]), body="walker2d")
    (tmp_path / "collect").mkdir()
    save_npz(tmp_path / "collect" / "data.npz", states=np.random.default_rng(0).normal(0, 0.2, (200, 17)))
    save_tiny_diayn(tmp_path / "diayn")
    save_torch(tmp_path / "diayn" / "policy.pt", {**load_torch(tmp_path / "diayn" / "policy.pt"), "body": "walker2d"})
    write_inputs(tmp_path / "inputs", skills_dir=tmp_path / "skills", collect_dir=tmp_path / "collect",
                 diayn_dir=tmp_path / "diayn")
    run, = study.load_runs(tmp_path / "runs")
    agent = SAC(21, 4, SACConfig(hidden_sizes=(16,), buffer_size=1, compile=False, device="cpu"))
    transfer.save_policy(run.path / "policy.pt", agent, "ist", "hch", geom, 20, "walker2d")
    notes = study.render_ist_frames([run], params, tmp_path / "fig", inputs_dir=tmp_path / "inputs")
    assert notes == ["hch_d2.2_h0.2: ist_hch_d2.2_h0.2.png, ist_hch_d2.2_h0.2.gif (seed 0)"]
    assert (tmp_path / "fig" / "ist_hch_d2.2_h0.2.gif").stat().st_size > 0
    transfer.save_policy(run.path / "policy.pt", agent, "ist", "hch", geom, 20)  # the cheetah's
    with pytest.raises(BodyMismatch, match="halfcheetah, not walker2d"):
        study.render_ist_frames([run], params, tmp_path / "fig2", inputs_dir=tmp_path / "inputs")


def test_the_walker2d_studys_frames_draw_its_bias_policy_hopping_over_the_hurdle(tmp_path):
    """study.frames names bias on Walker2d: the committed bias run (seed 0, h=0.1, which crosses the line in its
    evaluated episode) is drawn as bias_<level>.png and .gif; a level with no bias run is skipped by name."""
    from ist.study.studies import STUDIES

    walker = STUDIES["walker2d"].under(ROOT)
    params = walker.load_params()
    assert "bias" in params["study"]["frames"] and load_study(ROOT / "study" / "params.yaml")["study"]["frames"] == ["ist"]
    runs = [r for r in study.load_runs(walker.runs) if r.method == "bias" and r.level == "hch_d2.2_h0.1"]
    if not runs:
        pytest.skip("the Walker2d study's bias run at h=0.1 is not committed")
    notes = study.render_policy_frames(runs, params, tmp_path, method="bias", inputs_dir=walker.inputs, which="all")
    assert notes == ["hch_d2.2_h0.1: bias_hch_d2.2_h0.1.png, bias_hch_d2.2_h0.1.gif (seed 0)",
                     "hch_d2.2_h0.2: skipped, no bias alone run at alpha auto"]
    assert (tmp_path / "bias_hch_d2.2_h0.1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "bias_hch_d2.2_h0.1.gif").read_bytes()[:6] == b"GIF89a"


def test_the_stage_keeps_fig8_with_no_frames(tmp_path, capsys):
    """--no-frames: the frames drawn before stay (the figures directory is swapped in whole); the curves are redrawn."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_study_tables", ROOT / "stages" / "study_tables.py")
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    fake_root(tmp_path / "runs")
    figs = tmp_path / "out" / "figures"
    figs.mkdir(parents=True)
    (figs / "ist_hch_d3.2_h0.35.gif").write_bytes(b"drawn with the lock's skills")
    (figs / "return_auto_hch.png").write_bytes(b"old curve")
    st = Study("tiny", tmp_path, ROOT / "study" / "params.yaml", tmp_path / "runs", tmp_path / "inputs",
               tmp_path / "out")
    stage.main(st, frames=False, n_boot=200)
    assert (figs / "ist_hch_d3.2_h0.35.gif").read_bytes() == b"drawn with the lock's skills"
    assert (figs / "return_auto_hch.png").read_bytes() != b"old curve"  # the curves are redrawn
    out = capsys.readouterr().out
    assert "frames: not redrawn (--no-frames); 1 files drawn before kept" in out


def test_skills_alone_holds_each_skill_for_the_whole_episode(tmp_path, params):
    """A skill held alone: the env steps with exactly that skill's action (its mean here) at every step."""
    import copy

    import torch

    from ist import envs, transfer
    from ist.distill import SkillNet, save_skill_net
    from ist.io import save_npz
    from ist.study import skills_alone as sa

    torch.manual_seed(0)
    (tmp_path / "skills").mkdir()
    save_skill_net(tmp_path / "skills" / "skills.pt", SkillNet(17, 3, 6, [16]))
    save_tiny_diayn(tmp_path / "diayn", n_skills=6)
    (tmp_path / "collect").mkdir()
    save_npz(tmp_path / "collect" / "data.npz", states=np.random.default_rng(0).normal(0, 0.2, (200, 17)))
    write_inputs(tmp_path / "inputs", skills_dir=tmp_path / "skills", collect_dir=tmp_path / "collect",
                 diayn_dir=tmp_path / "diayn")
    p = copy.deepcopy(params)
    p["transfer"]["max_steps"] = {"ist": 15, "pst": 15, "pss": 15, "sac": 15}
    rows = sa.skills_alone(p, inputs_dir=tmp_path / "inputs", diayn_dir=tmp_path / "diayn", episodes=2)
    assert len(rows) == (6 + 3) * 9 and set(rows[0]) == set(sa.COLUMNS) | {"geometry"}
    # the independent skill 2 on HCU h=0.3 at its mean, stepped by hand: the same final torso x
    row = next(r for r in rows if r["skills"] == "independent" and r["skill"] == 2 and r["level"] == "hcu_h0.3")
    inputs = transfer.source_state_bound(tmp_path / "collect" / "data.npz", p["transfer"]["input_clip"])
    skills = transfer.load_skills("ist", inputs=inputs, skills_dir=tmp_path / "skills")
    env = envs.make("hcu", max_steps=15, h=0.3)
    obs, _ = env.reset(seed=0)
    for _ in range(15):
        a = skills(envs.skill_observation(obs, p["transfer"]["skill_obs"])[None])["actions"][0, 2]
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    assert row["mean_skill_final_x"] == pytest.approx(float(env.unwrapped.data.qpos[0]), abs=1e-9)
    env.close()
    md = sa.skills_alone_markdown(rows, {}).splitlines()
    assert md[0].startswith("**Primitive skills**") and len([m for m in md if m.startswith("| ")]) == 2 * 1 + 6 + 3


def test_skills_alone_on_the_walker2d_study_plays_its_body_and_its_levels(tmp_path):
    """The Walker2d study's file (body walker2d, the hurdle family only): each skill held alone on its two levels,
    on Walker2d's hurdles (it falls, so an episode ends before the cap), with skills that record that body; the
    cheetah's skills are refused by name."""
    import copy

    import torch

    from ist.bodies import BodyMismatch
    from ist.distill import SkillNet, save_skill_net
    from ist.io import load_torch, save_npz, save_torch
    from ist.study import skills_alone as sa

    torch.manual_seed(0)
    (tmp_path / "skills").mkdir()
    save_skill_net(tmp_path / "skills" / "skills.pt", SkillNet(17, 3, 6, [16]), body="walker2d")
    save_tiny_diayn(tmp_path / "diayn", n_skills=6)
    save_torch(tmp_path / "diayn" / "policy.pt", {**load_torch(tmp_path / "diayn" / "policy.pt"), "body": "walker2d"})
    (tmp_path / "collect").mkdir()
    save_npz(tmp_path / "collect" / "data.npz", states=np.random.default_rng(0).normal(0, 0.2, (200, 17)))
    write_inputs(tmp_path / "inputs", skills_dir=tmp_path / "skills", collect_dir=tmp_path / "collect",
                 diayn_dir=tmp_path / "diayn")
    p = copy.deepcopy(load_study(ROOT / "study" / "walker2d" / "params.yaml"))
    p["transfer"]["max_steps"] = {m: 300 for m in p["transfer"]["max_steps"]}
    rows = sa.skills_alone(p, inputs_dir=tmp_path / "inputs", diayn_dir=tmp_path / "diayn", episodes=1)
    assert len(rows) == (6 + 3) * 2 and {r["level"] for r in rows} == {"hch_d2.2_h0.1", "hch_d2.2_h0.2"}
    assert all(r["success_rate"] == 0.0 for r in rows)  # random skills never walk 2.2 m
    save_skill_net(tmp_path / "inputs" / "skills.pt", SkillNet(17, 3, 6, [16]))  # the cheetah's
    with pytest.raises(BodyMismatch, match="halfcheetah, not walker2d"):
        sa.skills_alone(p, inputs_dir=tmp_path / "inputs", diayn_dir=tmp_path / "diayn", episodes=1)


@pytest.mark.parametrize("page", ["docs/results.md"])  # the README quotes the side-by-side block (test_study_beside)
def test_the_pages_study_block_quotes_the_committed_tables(page, params):
    """Every cell of the study block (ours, not the paper's italics) is the committed table.csv / differences.csv."""
    text = (ROOT / page).read_text()
    block = text[text.index("<!-- study-table -->"):text.index("<!-- /study-table -->")]
    table = pd.read_csv(ROOT / "reports/study/table.csv", dtype={"alpha": str})
    diffs = pd.read_csv(ROOT / "reports/study/differences.csv", dtype={"alpha": str})
    cells = {(r.method, r.level): study.cell_text(r.success_rate, r.ci_low, r.ci_high)
             for r in table[table.alpha == "auto"].itertuples(index=False)}
    dcells = {(r.versus, r.level): f"{study.difference_text(r.difference, r.ci_low, r.ci_high)}: "
              f"{study.verdict(r.ci_low, r.ci_high)}" for r in diffs[diffs.alpha == "auto"].itertuples(index=False)}
    by_label = {(lv.family.upper(), lv.label): lv.name for lv in study.study_levels(params)}
    methods = {label: m for m, label in {"ist": "IST", "pst": "PST", "pss": "PSS", "sac": "SAC"}.items()}
    checked, levels = 0, None
    for line in block.splitlines():
        row = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else None
        if not row or set(line) <= set("|-"):
            continue
        if row[0] in ("HCH", "HCA", "HCU"):  # a family's header: its level labels
            levels = [by_label[row[0], label] for label in row[1:]]
        elif row[0] in methods:
            assert len(row) - 1 == len(levels), line
            for lv, cell in zip(levels, row[1:], strict=True):
                assert cell == cells.get((methods[row[0]], lv), study.MISSING_CELL), (page, row[0], lv)
                checked += 1
        elif row[0].startswith("IST − "):
            for lv, cell in zip(levels, row[1:], strict=True):
                want = dcells.get((methods[row[0][len("IST − "):]], lv), study.MISSING_CELL)
                assert cell.replace("−", "-") == want, (page, row[0], lv)
                checked += 1
    assert checked >= 4 * 3 + 3 * 3  # at least one family's methods and differences
