"""Stage untrained of study/dvc.yaml: success before learning, and the paper's cells that would need it.

Every method's untrained policy (its run's networks at each seed, before any update, played as the
training loop plays episode 0: the warm-up's uniform actions, then samples of the policy) and uniform
random actions, on every Table 1 level (ist/study/untrained.py says how): ist_published, bias, pst, pss
on the authors' skills (study/authors: its params and inputs), ist on ours (study), sac. Then each
paper Table 1 cell's allowed failures against the episodes the committed runs (study/runs,
study/authors/runs) began before transfer.learning_starts.

Output: reports/study/untrained.csv (policy, family, level, episodes, success_rate) and untrained.md.

    python stages/study_untrained.py [--episodes 100]
"""

import argparse
import sys
import time

import pandas as pd
import torch

from ist import pipeline
from ist.io import write_text
from ist.params import FAMILIES
from ist.report import FAMILY_LABELS, level_label
from ist.study import inputs, plan
from ist.study import untrained as ut
from ist.study.studies import FIRST, get


def main(episodes: int = 100) -> None:
    start = time.perf_counter()
    torch.set_num_threads(1)  # batches of 100 small rows: one thread is fastest, and leaves the other core free
    studies = {name: get(name) for name in ("first", "authors")}
    for name, st in studies.items():
        inputs.require(st.inputs, what=f"untrained ({name}): ")
    given = {name: (st.load_params(), st.inputs) for name, st in studies.items()}
    rows = ut.untrained(given, episodes=episodes)
    rates = ut.pooled(rows)
    tp = given["first"][0]["transfer"]
    levels = plan.study_levels(given["first"][0], FAMILIES)
    pre = ut.committed_prelearning([FIRST.runs, studies["authors"].runs], int(tp["learning_starts"]))
    cells = ut.paper_cells(pre, rates, [lv.name for lv in levels])
    labels = {lv.name: f"{FAMILY_LABELS[lv.family]} {level_label(dict(lv.geometry))}" for lv in levels}
    caps = {m: plan.episode_cap(given[s][0]["transfer"], m) for m, s in ut.PLAN}
    md = ut.markdown(rows, cells, labels, int(tp["learning_starts"]), caps)
    write_text(FIRST.reports / "untrained.csv", pd.DataFrame(rates, columns=ut.COLUMNS).to_csv(index=False,
                                                                                              float_format="%.6g"))
    write_text(FIRST.reports / "untrained.md", md + "\n")
    print(md)
    print(f"untrained: {len(rows)} batches, {sum(r['episodes'] for r in rows)} episodes in "
          f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100, help="episodes a policy, level and seed (default 100)")
    a = ap.parse_args(sys.argv[1:])
    pipeline.run_stage(lambda: main(a.episodes))
