"""The authors' study's tables (ist.study.beside): their skills' runs beside the first study's and the paper's.

Synthetic runs in the study layout, with rates known by construction: the table's rows (the grid's,
the reused method's from the other study, the budget's at its own episodes), the differences of both
references, and the markdown's cells.
"""

from __future__ import annotations


import pytest
from test_study import write_run

from ist.params import load_study
from ist.study import beside, flat_metrics, load_runs, study_levels, study_table
from ist.study.studies import STUDIES, Study

HCU = {"h": 0.3}


@pytest.fixture()
def two_studies(tmp_path, monkeypatch):
    """An authors' study (ist_published and bias on HCU h=0.3, and ist_published at 1,000 episodes) and a first
    study whose SAC runs it reuses."""
    first = Study.at("first", tmp_path / "first", tmp_path / "reports" / "first")
    authors = Study.at("authors", tmp_path / "authors", tmp_path / "reports" / "authors")
    monkeypatch.setitem(STUDIES, "first", first)
    for s in range(3):
        write_run(authors.runs, "auto", "ist_published", "hcu", HCU, s, [1, 1, 0, 1])  # 0.75 each seed
        write_run(authors.runs, "auto", "bias", "hcu", HCU, s, [0, 1, 0, 0])  # 0.25
        write_run(authors.runs / "episodes-1000", "auto", "ist_published", "hcu", HCU, s, [1] * 9 + [0])  # 0.9
        write_run(first.runs, "auto", "sac", "hcu", HCU, s, [0, 0, 0, 0])
        write_run(first.runs, "auto", "ist", "hcu", HCU, s, [0, 0, 0, 1])  # the first study's own IST: not reused
    return first, authors


def test_the_table_holds_the_grid_the_reused_method_and_the_budget_rows(two_studies):
    first, authors = two_studies
    params = load_study("study/authors/params.yaml")
    runs, budget = beside.study_runs(authors, params)
    assert sorted({r.method for r in runs}) == ["bias", "ist_published", "sac"]  # sac from the first study only
    assert {r.episodes for r in budget} == {10} and all(r.method == "ist_published" for r in budget)
    tab = beside.table_csv(*beside.tables(runs, budget, n_boot=200))
    rates = {(r.method, r.episodes): round(r.success_rate, 6) for r in tab.itertuples(index=False)}
    assert rates == {("ist_published", 4): 0.75, ("bias", 4): 0.25, ("sac", 4): 0.0, ("ist_published", 10): 0.9}
    assert list(tab.columns) == ["method", "family", "level", "alpha", "seeds", "episodes", "success_rate", "ci_low",
                                 "ci_high", "mean_return"]
    metrics = flat_metrics(tab, by="episodes")
    assert metrics["10.ist_published.hcu_h0.3.success_rate"] == pytest.approx(0.9)
    assert metrics["4.bias.hcu_h0.3.seeds"] == 3


def test_differences_are_each_reference_minus_every_other_method_with_intervals(two_studies):
    _, authors = two_studies
    runs, _ = beside.study_runs(authors, load_study("study/authors/params.yaml"))
    diffs = beside.differences_table(runs, n_boot=500)
    got = {(r.method, r.versus): round(r.difference, 6) for r in diffs.itertuples(index=False)}
    assert got == {("ist_published", "bias"): 0.5, ("ist_published", "sac"): 0.75}  # no ist runs: no ist rows
    row = diffs[(diffs.method == "ist_published") & (diffs.versus == "bias")].iloc[0]
    assert 0.0 < row.ci_low <= 0.5 <= row.ci_high <= 1.0  # every seed 0.75 against 0.25: the interval is above 0


def test_the_markdown_puts_their_skills_beside_ours_and_the_papers(two_studies):
    first, authors = two_studies
    params = load_study("study/authors/params.yaml")
    runs, budget = beside.study_runs(authors, params)
    grid, budget_tab = beside.tables(runs, budget, n_boot=200)
    diffs = beside.differences_table(runs, n_boot=200)
    md = beside.markdown(grid, budget_tab, diffs, study_table(load_runs(first.runs), n_boot=200), study_levels(params),
                         params)
    hcu = md[md.index("| HCU |"):]
    line = lambda label: next(ln for ln in hcu.splitlines() if ln.startswith(f"| {label} |"))  # noqa: E731
    assert line("IST, their published independent skills").split(" | ")[2].startswith("75.0 [")
    assert line("IST, our skills (the first study)").split(" | ")[2].startswith("25.0 [")
    assert line("*IST, paper*").split(" | ")[2] == "*97.4*"
    assert "90.0 [" in line("IST, their published independent skills, 10 episodes (the paper's budget)")
    assert line("ist_published − bias").split(" | ")[2].endswith("leads")
    assert "not run yet" in line("PSS, their primitive skills")


def test_the_readme_quotes_the_side_by_side_block_of_the_committed_tables():
    """The README's block is front_table of reports/study/authors/table.csv and reports/study/table.csv, cell for cell."""
    from pathlib import Path

    text = Path("README.md").read_text()
    block = text[text.index("<!-- authors-front -->\n") + len("<!-- authors-front -->\n"):text.index("<!-- /authors-front -->")]
    assert block == beside.front_from_reports(STUDIES["authors"], STUDIES["first"])
    assert block.count("\n") >= 2 + len(beside.FRONT_ROWS)  # the header and every row
    assert "| IST, our skills | 46.4 |" in block  # the first study's committed IST cell on HCH d=2.2 h=0.3


def test_the_stage_draws_fig7_over_the_budgets_episodes_on_the_levels_it_ran(two_studies, tmp_path, monkeypatch):
    """return_1000ep_<family>.png and success_1000ep_<family>.png: the budget's runs over all their episodes, only
    for a family with a level at the budget (HCU here), beside the grid's success curves."""
    import importlib.util
    import shutil
    from pathlib import Path

    first, authors = two_studies
    shutil.copy(Path(__file__).resolve().parents[1] / "study" / "authors" / "params.yaml", authors.params)
    spec = importlib.util.spec_from_file_location("_study_beside", Path(__file__).resolve().parents[1] / "stages" /
                                                  "study_beside.py")
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    monkeypatch.setattr(stage, "FIRST", first)
    stage.main(authors, n_boot=100)
    figs = sorted(p.name for p in (authors.reports / "figures").iterdir())
    assert "return_1000ep_hcu.png" in figs and "success_1000ep_hcu.png" in figs
    assert not any("1000ep_hch" in f or "1000ep_hca" in f for f in figs)  # no run of those at the budget
