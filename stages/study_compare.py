"""Your transfer runs beside the study's cells, over the same first training episodes, with the difference's interval.

Reads your runs (default data/transfer: what `dvc repro` or `dvc exp run` wrote, at params.yaml's
transfer.alpha) and the study's (study/runs), and prints, for each (alpha, method, level) both have:
your success rate and the study's over the first episodes both have (a success rate counts the early
episodes, so a 20-episode run is compared with the study's first 20 of 150), each with its 95 %
two-level bootstrap interval, and yours minus the study's with its interval and verdict. Not a stage:
it writes nothing unless --out names a markdown file (a .csv beside it gets the numbers).

    python stages/study_compare.py                               # data/transfer against study/runs
    python stages/study_compare.py --runs DIR --out reports/compare.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from ist import pipeline
from ist.io import write_text
from ist.params import ParamError, load
from ist.study import inputs
from ist.study.compare import cell_comparison, comparison_markdown, matched_episodes
from ist.study.load import Run, load_runs


def notes(yours: list[Run], study: list[Run], compared: pd.DataFrame, inputs_dir: Path) -> list[str]:
    """What differs between the two sides beyond seeds and episodes: cells, episode caps, the skills' build."""
    out = []
    cells = set(zip(compared.alpha, compared.method, compared.level, strict=True))
    alone = sorted({(r.alpha, r.method, r.level) for r in yours} - cells)
    if alone:
        out.append("not in the study (no cell to compare): " + ", ".join(f"{m} {lv} (alpha {a})" for a, m, lv in alone))
    caps = {(r.alpha, r.method, r.level): r.max_steps for r in study}
    other_cap = sorted({f"{r.method} {r.level}: {r.max_steps} against {caps[k]}" for r in yours
                        if (k := (r.alpha, r.method, r.level)) in caps and r.max_steps != caps[k]})
    if other_cap:
        out.append("another episode cap (transfer.max_steps or pss_max_steps) than the study's: " + "; ".join(other_cap))
    if not any(m != "sac" for m in compared.method):  # SAC reads no skills
        return out
    if not Path("data/skills").exists():
        out.append("data/skills is not in this work tree: which build of the skills your skill methods trained on "
                   "is unknown")
    else:
        same = inputs.matches_source(inputs_dir)
        out.append("your skill methods trained on the study's build of the skills (data/skills and data/collect are "
                   f"what {inputs_dir} was written from)" if same else
                   f"your skill methods trained on another build of the skills than the study's ({inputs_dir}): a "
                   "rebuild on another CPU moves cells too (docs/reproducibility.md)")
    return out


def main(runs_dir: str | Path = "data/transfer", study_root: str | Path = "study/runs", out: str | Path | None = None,
         params_path: str | Path = "params.yaml", inputs_dir: str | Path = inputs.DIR) -> pd.DataFrame:
    params = load(params_path)
    yours = load_runs(runs_dir, alpha=params["transfer"]["alpha"])
    if not yours:
        raise ParamError(f"no transfer runs below {runs_dir}: run `dvc repro` (or `dvc exp run`) first, or name "
                         "another directory with --runs")
    study = load_runs(study_root)
    df = cell_comparison(*matched_episodes(yours, study), side="yours")
    if df.empty:
        raise ParamError(f"none of the {len(yours)} runs below {runs_dir} is of a study cell (alpha auto or "
                         f"{params['study']['arm_alpha']}, a Table 1 level): nothing to compare")
    md = comparison_markdown(df, "yours", notes(yours, study, df, Path(inputs_dir)))
    print(md, end="")
    if out is not None:
        write_text(out, md)
        write_text(Path(out).with_suffix(".csv"), df.to_csv(index=False, float_format="%.6g"))
    return df


def cli(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="data/transfer", help="your runs (default data/transfer)")
    ap.add_argument("--study", default="study/runs", help="the study's runs (default study/runs)")
    ap.add_argument("--out", default=None, help="also write the table to this markdown file, the numbers beside it (.csv)")
    ap.add_argument("--params", default="params.yaml", help="whose transfer.alpha your runs have (default params.yaml)")
    a = ap.parse_args(argv)
    pipeline.run_stage(main, a.runs, a.study, a.out, a.params)


if __name__ == "__main__":
    cli(sys.argv[1:])
