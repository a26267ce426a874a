"""ist.study.reach (`ist study reach`): how far the study's final policies get."""

from pathlib import Path

import pytest

from ist import envs
from ist.params import ParamError
from ist.study import reach
from ist.study.load import load_runs
from ist.study.studies import FIRST

ROOT = Path(__file__).resolve().parents[1]
STUDY = FIRST.under(ROOT)
RUNS = STUDY.runs


def load():
    """The study's params (its own file: what its runs trained at)."""
    return STUDY.load_params()


def _run(method: str, level: str, seed: int):
    runs = [r for r in load_runs(RUNS) if (r.alpha, r.method, r.level, r.seed) == ("auto", method, level, seed)]
    if not runs:
        pytest.skip(f"study run {method} {level} seed {seed} is not committed")
    return runs[0]


def test_obstacle_is_where_the_envs_put_it():
    assert reach.obstacle("hch", {"d": 2.2, "h": 0.3}) == (pytest.approx(0.9), "x > 2.2")
    assert reach.obstacle("hch", {"d": 3.2, "h": 0.3})[0] == pytest.approx(1.4)
    assert reach.obstacle("hca", {"u": 8.0})[0] == envs.RAMP_FOOT_X
    assert reach.obstacle("hca", {"u": 8.0})[1] == f"rise ≥ 1, about x {envs.ramp_success_x(8.0):.1f}"
    assert 12.5 < envs.ramp_success_x(8.0) < 13.5  # 5 m to the foot, then 1.13 m up at tan 8 deg
    assert reach.obstacle("hcu", {"h": 0.25}) == (1.0, "x > 6")
    with pytest.raises(ValueError, match="family must be one of"):
        reach.obstacle("hc", {})


def test_a_final_policy_that_succeeds_rises_past_the_success_line():
    """PSS's seed 2 on HCA u=13.76 deg: its final policy succeeded in every evaluation episode."""
    run = _run("pss", "hca_u13.76", 2)
    assert run.eval_success_rate == 1.0
    row = reach.policy_reach(run, load(), inputs_dir=STUDY.inputs)
    assert row["success"] is True
    assert row["max_rise"] >= envs.HCA_SUCCESS_RISE  # the env's own rule, read from the simulated state
    assert row["steps"] < run.max_steps  # success ends the episode
    assert row["max_x"] > envs.RAMP_FOOT_X
    assert 0.0 <= row["flipped"] < 1.0  # it succeeded, so it was upright at the end
    assert reach.policy_reach(run, load(), inputs_dir=STUDY.inputs) == row  # seeded: the same episode twice


def test_a_final_policy_that_fails_runs_to_its_cap_short_of_the_line():
    run = _run("sac", "hcu_h0.25", 0)
    row = reach.policy_reach(run, load(), inputs_dir=STUDY.inputs)
    assert row["success"] is False
    assert row["steps"] == run.max_steps == 500
    assert row["final_x"] <= row["max_x"] <= envs.HCU_SUCCESS_X
    assert set(row) == set(reach.COLUMNS)


def test_reach_markdown_means_over_seeds_and_counts_successes():
    base = {"alpha": "auto", "family": "hcu", "level": "hcu_h0.25", "obstacle_x": 1.0, "goal": "x > 6",
            "final_x": 0.0, "steps": 500}
    rows = [{**base, "method": "ist", "seed": 0, "max_x": 1.0, "max_rise": 0.25, "success": False, "flipped": 0.0},
            {**base, "method": "ist", "seed": 1, "max_x": 3.0, "max_rise": 0.75, "success": True, "flipped": 0.0},
            {**base, "method": "sac", "seed": 0, "max_x": 0.4, "max_rise": 0.1, "success": False, "flipped": 0.9},
            {**base, "method": "bias", "seed": 0, "max_x": 1.5, "max_rise": 0.2, "success": True, "flipped": 0.0}]
    md = reach.reach_markdown(rows, {"hcu_h0.25": "HCU h=0.25"})
    assert "| HCU h=0.25 (obstacle at x 1.0; x > 6) |" in md
    assert "| IST | 2.0 m (0.50 m), 1/2 |" in md
    assert "| SAC | 0.4 m (0.10 m), 0/1, flipped 90 % |" in md
    assert "| bias alone | 1.5 m (0.20 m), 1/1 |" in md  # the tables' label, not the method's name


def test_the_command_refuses_an_unknown_family_before_any_work(tmp_path):
    import dataclasses

    study = dataclasses.replace(STUDY, reports=tmp_path)
    with pytest.raises(ParamError, match="--families: unknown hcx; allowed: hch, hca, hcu"):
        reach.write_reach(study, ["hcu", "hcx"])
    assert not (tmp_path / "reach.csv").exists()


def test_a_policy_past_the_line_without_success_was_flipped():
    """SAC's seed 0 on HCH d=2.2: its final policy runs far past the line, somersaulting (REFERENCE.md)."""
    run = _run("sac", "hch_d2.2_h0.3", 0)
    row = reach.policy_reach(run, load(), inputs_dir=STUDY.inputs)
    assert row["max_x"] > 2.2 and row["success"] is False
    assert row["flipped"] > 0.5  # upright past x = 2.2 would have been a success


def test_the_rollout_runs_at_its_runs_thread_count_whatever_the_callers():
    """PST's seed 2 on HCU h=0.25 trained at 1 thread; at 2 threads its matmuls round otherwise and, on a
    2-core EPYC, its episode stops at 1.3 m instead of crossing the line: the row must not depend on that."""
    import torch

    from ist.executor import torch_threads

    run = _run("pst", "hcu_h0.25", 2)
    assert run.threads == run.summary["threads"] == 1
    rows = []
    for n in (1, 2):
        with torch_threads(n):
            rows.append(reach.policy_reach(run, load(), inputs_dir=STUDY.inputs))
            assert torch.get_num_threads() == n  # the caller's count is restored
    assert rows[0] == rows[1]


def test_a_walker_policy_is_played_on_walker2d_and_refused_on_the_cheetah():
    """The Walker2d study's SAC, seed 0 on h=0.1 (its final policy passed 5 of 5 evaluation episodes): played on
    its own body it crosses the line, its rise measured from Walker2d's 1.25 m start; the cheetah's params name
    the body that does not match."""
    from ist.bodies import BodyMismatch
    from ist.study.studies import STUDIES

    walker = STUDIES["walker2d"].under(ROOT)
    runs = [r for r in load_runs(walker.runs) if (r.method, r.level, r.seed) == ("sac", "hch_d2.2_h0.1", 0)]
    if not runs:
        pytest.skip("the Walker2d study's sac run is not committed")
    params = walker.load_params()
    row = reach.policy_reach(runs[0], params, inputs_dir=walker.inputs)
    assert row["success"] is True and row["max_x"] > 2.2 and row["steps"] < 1000
    assert -1.25 < row["max_rise"] < 0.5  # above the start, not the 1.25 m height itself
    with pytest.raises(BodyMismatch, match="walker2d"):
        reach.policy_reach(runs[0], {**params, "body": "halfcheetah"}, inputs_dir=walker.inputs)
