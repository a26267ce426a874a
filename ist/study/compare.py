"""Other runs beside the study's cells: your own transfer runs, or the study's levels on another build of the skills.

A cell is an (alpha, method, level). :func:`cell_comparison` puts each cell of another set of runs
beside the study's: both rates with their intervals (:func:`ist.study.tables.study_table`) and the
difference with its interval from the same two-level bootstrap
(:func:`ist.study.bootstrap.bootstrap_difference_ci`). A success rate counts the early episodes, so
it compares only over as many episodes on both sides: :func:`matched_episodes` cuts each cell's runs
on both sides to the first episodes both have (a default run's 20 against the study's first 20 of 150).
:func:`compare_yours` is ``ist study compare``: your runs (data/transfer) beside a study's cells.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Iterable, Sequence

import pandas as pd

from ist.markdown import markdown_table
from ist.report import METHOD_LABELS
from ist.study.bootstrap import bootstrap_difference_ci
from ist.study.load import Run
from ist.study.studies import FIRST, Study
from ist.study.tables import by_cell, cell_text, difference_text, study_table, verdict

KEYS = ["alpha", "method", "level"]


def first_episodes(run: Run, n: int) -> Run:
    """``run`` with only its first ``n`` training episodes (success flags, returns and lengths)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    return dataclasses.replace(run, success=run.success[:n], returns=run.returns[:n], lengths=run.lengths[:n])


def matched_episodes(runs: Iterable[Run], study: Iterable[Run]) -> tuple[list[Run], list[Run]]:
    """Both sets' runs of each cell both have, cut to the fewest training episodes of any of those runs.

    Cells that only one side has are left out.
    """
    a, b = by_cell(runs), by_cell(study)
    out_a: list[Run] = []
    out_b: list[Run] = []
    for key in a.keys() & b.keys():
        n = min(r.episodes for r in a[key] + b[key])
        out_a += [first_episodes(r, n) for r in a[key]]
        out_b += [first_episodes(r, n) for r in b[key]]
    return out_a, out_b


def cell_comparison(runs: Sequence[Run], study: Sequence[Run], side: str) -> pd.DataFrame:
    """Each cell of ``runs`` (a user's) beside the study's at the same (alpha, method, level), in ``runs``' table order.

    Columns: alpha, method, level, seeds and episodes (``runs``'), ``side``, ``side``_low, ``side``_high
    (their rate and interval), study, study_low, study_high, study_seeds, study_episodes, difference
    (``runs`` minus the study's) and its ci_low, ci_high. A cell of ``runs`` with no study cell is left out.
    """
    cols = [*KEYS, "seeds", "episodes", "success_rate", "ci_low", "ci_high"]
    users = study_table(runs)[cols].rename(columns={"success_rate": side, "ci_low": f"{side}_low",
                                                     "ci_high": f"{side}_high"})
    ref = study_table(study)[cols].rename(columns={"success_rate": "study", "ci_low": "study_low", "ci_high": "study_high",
                                                   "seeds": "study_seeds", "episodes": "study_episodes"})
    df = users.merge(ref, on=KEYS, how="inner")  # keeps the user's table order
    cells = [by_cell(runs), by_cell(study)]
    ci = [bootstrap_difference_ci(*([r.success for r in c[k]] for c in cells))
          for k in zip(df.alpha, df.method, df.level, strict=True)]
    df["difference"] = df[side] - df.study
    df["ci_low"], df["ci_high"] = [c[0] for c in ci], [c[1] for c in ci]
    return df.reset_index(drop=True)


def comparison_markdown(df: pd.DataFrame, side: str = "yours", notes: Sequence[str] = ()) -> str:
    """:func:`cell_comparison`'s rows as a table in %: both cells, the difference, its verdict; ``notes`` below."""
    header = ["Method", "Level", "alpha", side.capitalize(), "The study's", "Episodes", f"{side.capitalize()} − study"]
    rows = []
    for r in df.itertuples(index=False):
        diff = difference_text(r.difference, r.ci_low, r.ci_high).replace("-", "−")
        rows.append([METHOD_LABELS.get(r.method, r.method), r.level, r.alpha,
                     f"{cell_text(getattr(r, side), getattr(r, f'{side}_low'), getattr(r, f'{side}_high'))} "
                     f"({r.seeds} seed{'s' if r.seeds != 1 else ''})",
                     f"{cell_text(r.study, r.study_low, r.study_high)} ({r.study_seeds} seeds)", f"first {r.episodes}",
                     f"{diff}: {verdict(r.ci_low, r.ci_high, above=f'{side} higher', below=f'{side} lower')}"])
    return markdown_table(header, rows) + ("\n".join([""] + [f"- {n}" for n in notes]) + "\n" if notes else "")


def notes(yours: list[Run], study: list[Run], compared: pd.DataFrame, inputs_dir: Path) -> list[str]:
    """What differs between the two sides beyond seeds and episodes: cells, episode caps, the skills' build."""
    from ist.study import inputs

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


def compare_yours(runs_dir: str | Path = "data/transfer", study: Study = FIRST, out: str | Path | None = None,
                  params_path: str | Path = "params.yaml") -> pd.DataFrame:
    """``ist study compare``: your runs below ``runs_dir`` (at ``params_path``'s transfer.alpha) beside ``study``'s
    cells (:class:`ist.study.studies.Study`, the first by default), printed; ``out``: also a markdown file, and
    the numbers beside it (.csv)."""
    from ist.io import write_text
    from ist.params import ParamError, load
    from ist.study.load import load_runs

    params = load(params_path)
    yours = load_runs(runs_dir, alpha=params["transfer"]["alpha"])
    if not yours:
        raise ParamError(f"no transfer runs below {runs_dir}: run `dvc repro` (or `dvc exp run`) first, or name "
                         "another directory with --runs")
    study_runs = load_runs(study.runs)
    df = cell_comparison(*matched_episodes(yours, study_runs), side="yours")
    if df.empty:
        arm = study.load_params()["study"]["arm_alpha"]
        raise ParamError(f"none of the {len(yours)} runs below {runs_dir} is of a study cell (alpha auto or "
                         f"{arm}, a Table 1 level): nothing to compare")
    md = comparison_markdown(df, "yours", notes(yours, study_runs, df, study.inputs))
    print(md, end="")
    if out is not None:
        write_text(out, md)
        write_text(Path(out).with_suffix(".csv"), df.to_csv(index=False, float_format="%.6g"))
    return df
