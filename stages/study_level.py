"""Stage level of a study's dvc.yaml: each run against the paper's budget, and aggregates over the nine levels.

Reads the study's grid runs and its runs at the paper's 1,000 episodes (``<runs>/episodes-1000/``), both
at alpha auto and with the reused methods' (``study.reuse``), at its params file, and writes into its
reports (reports/study/ for the first study, reports/study/authors/ for the authors')
  budget.csv, budget.md        per method x level, the lowest and highest success rate over 1,000 episodes its
                               runs allow, and the verdict against the paper's cell (ist/study/budget.py)
  budget_differences.csv       at 1,000 episodes, each method minus the paper's cell and minus each other method,
                               with 95 % intervals (budget.md shows them too)
  aggregate.csv, aggregate.md  per method the IQM of its 27 runs' scores, and P(X > Y) of ist_published and ist
                               over every other method, with stratified-bootstrap intervals (ist/study/aggregate.py)

    python stages/study_level.py [--study first] [--n-boot 50000]
"""

from __future__ import annotations

import argparse
import sys

from ist import pipeline
from ist.io import write_text
from ist.study import aggregate, budget
from ist.study.plan import study_levels
from ist.study.studies import Study, get

REFERENCES = ("ist_published", "ist")  # P(X > Y): each of these over every other method


def main(st: Study, n_boot: int = aggregate.N_BOOT) -> None:
    params = st.load_params()
    levels, seeds, episodes = study_levels(params), params["study"]["seeds"], params["study"]["episodes"]
    runs, budget_runs = budget.level_runs(st, params)

    bounds = budget.budget_table(runs, budget_runs, levels)
    write_text(st.reports / "budget.csv", bounds[list(budget.BUDGET_COLUMNS)].to_csv(index=False, float_format="%.6g"))
    diff_draws = min(n_boot, 10_000)  # the tables' bootstrap size: each pair is two resampled populations
    diffs = budget.budget_differences(budget_runs, n_boot=diff_draws)
    write_text(st.reports / "budget_differences.csv", diffs.to_csv(index=False, float_format="%.6g"))
    md_budget = budget.budget_markdown(bounds, study_name=st.name, episodes=episodes) + "\n\n" + "\n".join([
        "## At the paper's budget: each method against the paper's cell and the others", "",
        "The runs of 1,000 training episodes (`episodes-1000/` below the runs), each method's rate minus the paper's "
        "cell (its interval is the method's own, shifted: the paper gives none) and minus each other method's, with "
        "the 95 % interval of the same two-level bootstrap (each method's seeds and episodes resampled on their own; "
        f"{diff_draws:,} draws).", "", budget.budget_differences_markdown(diffs), ""])
    write_text(st.reports / "budget.md", md_budget)

    methods = [*params["study"]["methods"], *params["study"].get("reuse", {})]
    matrices, skipped = aggregate.score_matrices(runs, methods, levels, seeds)
    agg = aggregate.aggregate_table(matrices, REFERENCES, n_boot=n_boot)
    write_text(st.reports / "aggregate.csv", agg.to_csv(index=False, float_format="%.6g"))
    md = aggregate.aggregate_markdown(agg, skipped, study_name=st.name, seeds=seeds, levels=levels,
                                      episodes=episodes, n_boot=n_boot)
    write_text(st.reports / "aggregate.md", md)
    print(md_budget)
    print(md)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="first", help="which study (ist.study.STUDIES; default first)")
    ap.add_argument("--n-boot", type=int, default=aggregate.N_BOOT, help="bootstrap draws (default 50000)")
    a = ap.parse_args(sys.argv[1:])
    if a.n_boot < 1:
        ap.error(f"--n-boot must be >= 1, got {a.n_boot}")
    pipeline.run_stage(lambda: main(get(a.study), a.n_boot))
