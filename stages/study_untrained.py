"""Stage untrained of study/dvc.yaml: success before learning, and the paper's cells that would need it.

Pools the untrained policies' rollouts (reports/study/untrained_seeds.csv, stage untrained_rollouts) over
their seeds, then sets each paper Table 1 cell's allowed failures against the episodes the committed runs
(study/runs, study/authors/runs) began before transfer.learning_starts. It plays no episode, so a new
run costs seconds here.

Output: reports/study/untrained.csv (policy, family, level, episodes, success_rate) and untrained.md.

    python stages/study_untrained.py
"""

import argparse
import sys

import pandas as pd

from ist import pipeline
from ist.io import write_text
from ist.params import FAMILIES
from ist.report import FAMILY_LABELS, level_label
from ist.study import before_learning as bl
from ist.study import plan
from ist.study import untrained as ut
from ist.study.studies import FIRST, get


def main() -> None:
    rows = ut.read_seeds(pipeline.require(FIRST.reports / "untrained_seeds.csv", "study/dvc.yaml:untrained_rollouts"))
    studies = {name: get(name) for name in ("first", "authors")}
    given = {name: st.load_params() for name, st in studies.items()}
    tp = given["first"]["transfer"]
    levels = plan.study_levels(given["first"], FAMILIES)
    pre = bl.committed_prelearning([st.runs for st in studies.values()], int(tp["learning_starts"]))
    rates = bl.pooled(rows)
    cells = bl.paper_cells(pre, rates, [lv.name for lv in levels])
    labels = {lv.name: f"{FAMILY_LABELS[lv.family]} {level_label(dict(lv.geometry))}" for lv in levels}
    caps = {m: plan.episode_cap(given[s]["transfer"], m) for m, s in ut.PLAN}
    md = bl.markdown(rows, cells, labels, int(tp["learning_starts"]), caps)
    write_text(FIRST.reports / "untrained.csv", pd.DataFrame(rates, columns=bl.COLUMNS).to_csv(index=False,
                                                                                              float_format="%.6g"))
    write_text(FIRST.reports / "untrained.md", md + "\n")
    print(md)


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(sys.argv[1:])
    pipeline.run_stage(main)
