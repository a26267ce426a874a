"""ist/study/compare.py (`ist study compare`): your runs beside the study's cells, over the same first episodes."""

import dataclasses
from pathlib import Path

import pytest
from test_study import HCH, write_run

from ist.io import write_json, write_tsv
from ist.params import ParamError, level_name
from ist.study.bootstrap import bootstrap_difference_ci
from ist.study.compare import cell_comparison, compare_yours, first_episodes, matched_episodes
from ist.study.load import load_runs
from ist.study.studies import FIRST

ROOT = Path(__file__).resolve().parents[1]
STUDY = {0: [0, 0, 1, 1, 1, 1], 1: [0, 1, 1, 1, 1, 1], 2: [0, 0, 0, 1, 1, 1]}  # first 2 episodes: 0, 0.5, 0 a seed


def default_run(root: Path, method: str, geometry: dict, seed: int, success, max_steps: int = 500) -> None:
    """One run as stages/transfer.py writes it: data/transfer/<method>/<level>/seed<s>, no alpha anywhere."""
    run_dir = root / method / level_name("hch", geometry) / f"seed{seed}"
    write_tsv(run_dir / "episodes.tsv", [{"episode": i + 1, "step": 10 * (i + 1), "return": float(s), "length": 10,
                                          "success": s} for i, s in enumerate(success)])
    write_json(run_dir / "summary.json", {"method": method, "family": "hch", "level": level_name("hch", geometry),
                                          "seed": seed, "geometry": geometry, "max_steps": max_steps,
                                          "success_rate": sum(success) / len(success)})


def _study(runs: Path):
    """The first study (its params file and inputs) with its runs at ``runs``."""
    return dataclasses.replace(FIRST.under(ROOT), runs=runs)


def test_load_runs_takes_the_alpha_of_runs_that_name_none(tmp_path):
    default_run(tmp_path, "ist", HCH[0], 0, [1, 0])
    with pytest.raises(ValueError, match="no alpha-<a> directory"):
        load_runs(tmp_path)
    (run,) = load_runs(tmp_path, alpha=0.5)
    assert (run.alpha, run.method, run.level, run.seed, run.success.tolist()) == ("0.5", "ist", "hch_d2.2_h0.3", 0, [1, 0])


def test_cells_are_compared_over_the_first_episodes_both_sides_have(tmp_path):
    study, yours = tmp_path / "study", tmp_path / "yours"
    for seed, flags in STUDY.items():  # overall 4/6, 5/6, 3/6; over the first 2 episodes 0, 0.5, 0
        write_run(study, "auto", "ist", "hch", HCH[0], seed, flags)
    write_run(study, "auto", "pst", "hch", HCH[0], 0, [1, 1, 1, 1, 1, 1])
    default_run(yours, "ist", HCH[0], 0, [1, 1])  # 2 episodes, both successes
    default_run(yours, "ist", HCH[1], 0, [1, 1])  # no study cell
    a, b = matched_episodes(load_runs(yours, alpha="auto"), load_runs(study))
    assert sorted(r.episodes for r in b) == [2, 2, 2] and [r.episodes for r in a] == [2]  # PST and HCH[1]: one side only
    df = cell_comparison(a, b, side="yours")
    assert len(df) == 1
    row = df.iloc[0]
    assert (row.method, row.level, row.alpha, row.seeds, row.study_seeds, row.episodes) == (
        "ist", "hch_d2.2_h0.3", "auto", 1, 3, 2)
    assert row.yours == 1.0 and row.study == pytest.approx(0.5 / 3)  # not the study's 12/18 over all six episodes
    assert row.difference == pytest.approx(1 - 0.5 / 3)
    lo, hi = bootstrap_difference_ci([[1, 1]], [f[:2] for f in STUDY.values()])
    assert (row.ci_low, row.ci_high) == pytest.approx((lo, hi)) and hi == pytest.approx(1.0) and lo > 0


def test_first_episodes_keeps_the_order_and_refuses_none(tmp_path):
    write_run(tmp_path, "auto", "ist", "hch", HCH[0], 0, [0, 1, 1, 0])
    (run,) = load_runs(tmp_path)
    cut = first_episodes(run, 3)
    assert cut.success.tolist() == [0, 1, 1] and cut.returns.tolist() == run.returns[:3].tolist() and cut.episodes == 3
    with pytest.raises(ValueError, match="n must be >= 1"):
        first_episodes(run, 0)


def test_the_command_prints_and_writes_the_comparison_and_names_what_differs(tmp_path, monkeypatch, capsys):
    study, yours = tmp_path / "study", tmp_path / "yours"
    for seed, flags in STUDY.items():
        write_run(study, "auto", "sac", "hch", HCH[0], seed, flags)
    default_run(yours, "sac", HCH[0], 0, [1, 1], max_steps=300)
    default_run(yours, "sac", HCH[2], 0, [0, 0, 0])
    df = compare_yours(yours, _study(study), tmp_path / "cmp.md", ROOT / "params.yaml")
    md = (tmp_path / "cmp.md").read_text()
    assert md == capsys.readouterr().out
    assert "| SAC | hch_d2.2_h0.3 | auto | 100.0 [100.0, 100.0] (1 seed) | 16.7 [" in md and "first 2" in md
    assert ": yours higher |" in md  # 1.0 against 0, 0.5, 0: every draw of the difference is above 0
    assert "not in the study (no cell to compare): sac hch_d3.2_h0.35 (alpha auto)" in md
    assert "sac hch_d2.2_h0.3: 300 against 500" in md and "build of the skills" not in md  # SAC reads no skills
    assert (tmp_path / "cmp.csv").read_text().splitlines()[0].startswith("alpha,method,level,seeds,episodes,yours,")
    assert len(df) == 1


def test_the_command_refuses_no_runs_and_runs_of_no_study_cell(tmp_path):
    with pytest.raises(ParamError, match="no transfer runs below .*run `dvc repro`"):
        compare_yours(tmp_path / "none", _study(tmp_path / "study"), None, ROOT / "params.yaml")
    default_run(tmp_path / "yours", "ist", {"d": 9.0, "h": 0.1}, 0, [1])
    with pytest.raises(ParamError, match=r"is of a study cell \(alpha auto or 0\.5, a Table 1 level\)"):
        compare_yours(tmp_path / "yours", _study(tmp_path / "study"), None, ROOT / "params.yaml")
