"""Stage tables of study/authors/dvc.yaml: a study beside the first and the paper (the authors' skills' Table 1).

Reads the study's runs (study/authors/runs, the reused methods' runs of the first study, the budget's
runs below episodes-<n>/) at its params file and writes into its reports (reports/study/authors/)
  table.csv        one row per method x level (the first study's columns), then the budget's rows
  differences.csv  ist_published and ist minus each other method, per level, with the 95 % interval
  table.md         per family: their skills' rows beside the first study's and the paper's
  metrics.json     flat: <episodes>.<method>.<level>.{success_rate,ci_low,ci_high,mean_return,seeds,episodes}
  figures/         success_auto_<family>.png: the success rate over training, every method, mean over seeds;
                   return_<n>ep_<family>.png, success_<n>ep_<family>.png: Fig. 7 and the success rate over the
                   budget's n episodes, on the levels it ran (seed bands);
                   table1.png: the README's figure, every cell of the paper's Table 1, theirs and ours

    python stages/study_beside.py [--study authors] [--n-boot 10000]
"""

from __future__ import annotations

import argparse
import sys

from ist import pipeline, study
from ist.io import write_json, write_text
from ist.params import FAMILIES
from ist.study import beside
from ist.study.studies import FIRST, Study, get


def main(st: Study, n_boot: int = study.N_BOOT) -> None:
    params = st.load_params()
    runs, budget_runs = beside.study_runs(st, params)
    grid, budget = beside.tables(runs, budget_runs, n_boot=n_boot)
    table = beside.table_csv(grid, budget)
    diffs = beside.differences_table(runs, n_boot=n_boot)
    first = study.study_table(study.load_runs(FIRST.runs), n_boot=n_boot)
    levels = study.study_levels(params)
    md = beside.markdown(grid, budget, diffs, first, levels, params)
    write_text(st.reports / "table.csv", table.to_csv(index=False, float_format="%.6g"))
    write_text(st.reports / "differences.csv", diffs.to_csv(index=False, float_format="%.6g"))
    write_text(st.reports / "table.md", md)
    write_json(st.reports / "metrics.json", study.flat_metrics(table, by="episodes"))
    with pipeline.output_dir(st.reports / "figures") as fig:
        for fam in FAMILIES:
            fam_levels = [lv for lv in levels if lv.family == fam]
            study.plot_curves(runs, fam_levels, fig / study.figure_files("auto", fam)[1], kind="success")
            # Fig. 7 at the budget's episodes: the levels it ran, return and success over all of its episodes
            at_budget = [lv for lv in fam_levels if any(r.level == lv.name for r in budget_runs)]
            if at_budget:
                episodes = params["study"]["budget"][0]["episodes"]
                for kind, name in zip(("return", "success"), study.budget_figure_files(episodes, fam), strict=True):
                    study.plot_curves(budget_runs, at_budget, fig / name, kind=kind,
                                      note=f"{episodes:,} training episodes a run")
        beside.front_figure(grid, budget, first, levels, params, fig / beside.FRONT_FIGURE)
    print(f"{st.name}: {len(runs)} runs ({len(budget_runs)} at the budget's episodes), {len(table)} table rows")
    print(md)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="authors", help="which study (ist.study.STUDIES; default authors)")
    ap.add_argument("--n-boot", type=int, default=study.N_BOOT, help="bootstrap draws (default 10000)")
    a = ap.parse_args(sys.argv[1:])
    pipeline.run_stage(lambda: main(get(a.study), a.n_boot))
