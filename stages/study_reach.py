"""How far each of the study's final policies gets (a measurement beside the study, not in study/dvc.yaml).

Where a method never succeeds, its success rate cannot tell a policy that stalls at the obstacle
from one that never reaches it. This rolls out every run's final policy once (ist/study/reach.py
says how) and writes its largest torso x and rise beside the level's obstacle and success line.

Output: reports/study/reach.csv (one row a run) and reach.md (one table a family).

    python stages/study_reach.py                 # every run in study/runs (~2 s a run beside two units)
    python stages/study_reach.py --families hcu  # only these families; the other families' rows are kept
"""

import argparse
import sys
from pathlib import Path

import pandas as pd

from ist import pipeline
from ist.io import write_text
from ist.params import FAMILIES, METHODS, ParamError, load
from ist.report import FAMILY_LABELS, level_label
from ist.study import inputs
from ist.study import reach as rc
from ist.study.load import load_runs
from ist.study.plan import study_levels

CSV, MD = Path("reports/study/reach.csv"), Path("reports/study/reach.md")


def main(families: list[str] | None = None) -> None:
    bad = sorted(set(families or []) - set(FAMILIES))
    if bad:
        raise ParamError(f"--families: unknown {', '.join(bad)}; allowed: {', '.join(FAMILIES)}")
    params = load()
    pipeline.require("data/diayn/policy.pt", "pretrain_diayn")
    inputs.require(what="study_reach: ")
    rows = rc.reach_rows(load_runs("study/runs"), params, families=families, progress=print)
    if families and CSV.exists():  # keep the families not rerun
        old = pd.read_csv(CSV, dtype={"alpha": str})
        rows = old[~old.family.isin(families)].to_dict("records") + rows
    levels = study_levels(params)  # Table 1's order
    order = {lv.name: i for i, lv in enumerate(levels)}
    methods = {m: i for i, m in enumerate(METHODS)}
    rows.sort(key=lambda r: (order[r["level"]], r["alpha"], methods[r["method"]], r["seed"]))
    labels = {lv.name: f"{FAMILY_LABELS[lv.family]} {level_label(lv.geometry)}" for lv in levels}
    write_text(CSV, pd.DataFrame(rows, columns=rc.COLUMNS).to_csv(index=False, float_format="%.4g"))
    write_text(MD, "Final policies, one deterministic episode each: the torso's largest x (and its largest height "
                   "above its initial 0.7 m), mean over seeds, then how many of those episodes succeeded, and the share "
                   "of their steps with the torso flipped (never a success) where it is 1 % or more.\n\n"
               + rc.reach_markdown(rows, labels))
    print(MD.read_text())


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", nargs="+", help=f"only these families ({', '.join(FAMILIES)})")
    pipeline.run_stage(main, ap.parse_args(sys.argv[1:]).families)
