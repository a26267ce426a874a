"""Other runs beside the study's cells: your own transfer runs, or the study's levels on another build of the skills.

A cell is an (alpha, method, level). :func:`cell_comparison` puts each cell of another set of runs
beside the study's: both rates with their intervals (:func:`ist.study.tables.study_table`) and the
difference with its interval from the same two-level bootstrap
(:func:`ist.study.bootstrap.bootstrap_difference_ci`). A success rate counts the early episodes, so
it compares only over as many episodes on both sides: :func:`matched_episodes` cuts each cell's runs
on both sides to the first episodes both have (a default run's 20 against the study's first 20 of 150).
"""

from __future__ import annotations

import dataclasses
from typing import Iterable, Sequence

import pandas as pd

from ist.report import METHOD_LABELS
from ist.study.bootstrap import bootstrap_difference_ci
from ist.study.load import Run
from ist.study.tables import by_cell, cell_text, difference_text, study_table, verdict

KEYS = ["alpha", "method", "level"]


def first_episodes(run: Run, n: int) -> Run:
    """``run`` with only its first ``n`` training episodes (success flags, returns and lengths)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    return dataclasses.replace(run, success=run.success[:n], returns=run.returns[:n], lengths=run.lengths[:n])


def matched_episodes(theirs: Iterable[Run], study: Iterable[Run]) -> tuple[list[Run], list[Run]]:
    """Both sets' runs of each cell both have, cut to the fewest training episodes of any of those runs.

    Cells that only one side has are left out.
    """
    a, b = by_cell(theirs), by_cell(study)
    out_a: list[Run] = []
    out_b: list[Run] = []
    for key in a.keys() & b.keys():
        n = min(r.episodes for r in a[key] + b[key])
        out_a += [first_episodes(r, n) for r in a[key]]
        out_b += [first_episodes(r, n) for r in b[key]]
    return out_a, out_b


def cell_comparison(theirs: Sequence[Run], study: Sequence[Run], side: str) -> pd.DataFrame:
    """Each cell of ``theirs`` beside the study's at the same (alpha, method, level), in ``theirs``' table order.

    Columns: alpha, method, level, seeds and episodes (``theirs``'), ``side``, ``side``_low, ``side``_high
    (their rate and interval), study, study_low, study_high, study_seeds, study_episodes, difference
    (theirs minus the study's) and its ci_low, ci_high. A cell of ``theirs`` with no study cell is left out.
    """
    cols = [*KEYS, "seeds", "episodes", "success_rate", "ci_low", "ci_high"]
    mine = study_table(theirs)[cols].rename(columns={"success_rate": side, "ci_low": f"{side}_low",
                                                     "ci_high": f"{side}_high"})
    ref = study_table(study)[cols].rename(columns={"success_rate": "study", "ci_low": "study_low", "ci_high": "study_high",
                                                   "seeds": "study_seeds", "episodes": "study_episodes"})
    df = mine.merge(ref, on=KEYS, how="inner")  # keeps their table's order
    cells = [by_cell(theirs), by_cell(study)]
    ci = [bootstrap_difference_ci(*([r.success for r in c[k]] for c in cells))
          for k in zip(df.alpha, df.method, df.level, strict=True)]
    df["difference"] = df[side] - df.study
    df["ci_low"], df["ci_high"] = [c[0] for c in ci], [c[1] for c in ci]
    return df.reset_index(drop=True)


def comparison_markdown(df: pd.DataFrame, side: str = "yours", notes: Sequence[str] = ()) -> str:
    """:func:`cell_comparison`'s rows as a table in %: both cells, the difference, its verdict; ``notes`` below."""
    lines = [f"| Method | Level | alpha | {side.capitalize()} | The study's | Episodes | {side.capitalize()} − study |",
             "|---|---|---|---|---|---|---|"]
    for r in df.itertuples(index=False):
        diff = difference_text(r.difference, r.ci_low, r.ci_high).replace("-", "−")
        lines.append(f"| {METHOD_LABELS.get(r.method, r.method)} | {r.level} | {r.alpha} | "
                     f"{cell_text(getattr(r, side), getattr(r, f'{side}_low'), getattr(r, f'{side}_high'))} "
                     f"({r.seeds} seed{'s' if r.seeds != 1 else ''}) | "
                     f"{cell_text(r.study, r.study_low, r.study_high)} ({r.study_seeds} seeds) | first {r.episodes} | "
                     f"{diff}: {verdict(r.ci_low, r.ci_high, above=f'{side} higher', below=f'{side} lower')} |")
    return "\n".join(lines + ([""] + [f"- {n}" for n in notes] if notes else [])) + "\n"
