"""A study beside the first and the paper: the tables of the authors' study (``reports/study/authors/``).

The authors' study (:data:`ist.study.STUDIES` ``["authors"]``) trains on the authors' published skills
what the first study trained on ours; methods that use no skills are shown from one set of runs
(``study.reuse``: SAC's are the first study's). Its tables, all from committed run logs:

* ``table.csv``: the first study's columns (:data:`ist.study.tables.TABLE_COLUMNS`), one row per
  method x level at the grid's episodes, then the rows of ``study.budget`` (``episodes`` says which);
* ``differences.csv``: ``method`` (``ist_published`` or ``ist``) minus ``versus``, per level, with the
  two-level bootstrap's 95 % interval (:func:`ist.study.tables.differences`), on the grid's runs;
* ``table.md``: per family, every method on their skills beside the paper's Table 1 and the first
  study's (our skills), the budget's rows beside the paper's in level, and the differences.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import pandas as pd

from ist.params import FAMILIES
from ist.report import FAMILY_LABELS
from ist.study.load import Run, load_runs
from ist.study.plan import Level, budget_dir, study_levels
from ist.study.studies import Study, get
from ist.study.tables import (BOOTSTRAP_SENTENCE, DIFFERENCE_COLUMNS, MISSING_CELL, N_BOOT, cell_text,
                              difference_text, differences, paper_cell, study_table, verdict)

#: Rows of table.md, in order: (method, label). The first study's rows and the paper's follow each family.
LABELS = {"ist_published": "IST, their published independent skills", "bias": "bias alone: clip(b) on every joint",
          "ist": "IST, our distillation of their skills", "pst": "PST, their primitive skills",
          "pss": "PSS, their primitive skills", "sac": "SAC, no skills (the first study's runs)"}
REFERENCES = ("ist_published", "ist")  # differences.csv: each of these minus every other method


def study_runs(st: Study, params: Mapping[str, Any]) -> tuple[list[Run], list[Run]]:
    """``st``'s grid runs with the reused methods' runs (``study.reuse``, at alpha auto), and its budget runs."""
    runs = load_runs(st.runs)
    for method, other in params["study"]["reuse"].items():
        runs += [r for r in load_runs(get(other).runs) if r.method == method and r.alpha == "auto"]
    budget = params["study"]["budget"]
    return runs, (load_runs(st.runs / budget_dir(budget[0]["episodes"])) if budget else [])


def tables(runs: Sequence[Run], budget_runs: Sequence[Run], *, n_boot: int = N_BOOT) -> tuple[pd.DataFrame, ...]:
    """The grid's :func:`study_table` and the budget's (another number of episodes); ``table.csv`` is the two."""
    return study_table(runs, n_boot=n_boot), study_table(budget_runs, n_boot=n_boot)


def table_csv(grid: pd.DataFrame, budget: pd.DataFrame) -> pd.DataFrame:
    """``table.csv``: the grid's rows, then the budget's."""
    return pd.concat([t for t in (grid, budget) if len(t)] or [grid], ignore_index=True)


def differences_table(runs: Sequence[Run], *, n_boot: int = N_BOOT) -> pd.DataFrame:
    """``differences.csv``: ``method`` minus ``versus`` for each method of :data:`REFERENCES` that has runs."""
    parts = []
    for ref in REFERENCES:
        if any(r.method == ref for r in runs):
            d = differences(runs, n_boot=n_boot, reference=ref)
            parts.append(d.assign(method=ref)[["method", *DIFFERENCE_COLUMNS]])
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["method", *DIFFERENCE_COLUMNS])


def _cells(df: pd.DataFrame, episodes: int | None = None) -> dict[tuple[str, str], str]:
    sub = df if episodes is None or not len(df) else df[df["episodes"] >= episodes]
    return {(r.method, r.level): cell_text(r.success_rate, r.ci_low, r.ci_high) for r in sub.itertuples(index=False)}


def markdown(grid: pd.DataFrame, budget: pd.DataFrame, diffs: pd.DataFrame, first: pd.DataFrame,
             levels: Sequence[Level], params: Mapping[str, Any],
             first_methods: Sequence[str] = ("ist", "pst", "pss")) -> str:
    """``table.md``: per family, their skills' rows (``grid``; the ``budget``'s beside the paper in level), the
    first study's (``first``, our skills), the paper's, then the differences."""
    st = params["study"]
    mine, ours = _cells(grid), _cells(first[first["alpha"] == "auto"] if len(first) else first)
    diff_cells = {(r.method, r.versus, r.level): f"{difference_text(r.difference, r.ci_low, r.ci_high)}: "
                  f"{verdict(r.ci_low, r.ci_high, above='leads', below='trails')}"
                  for r in diffs[diffs["alpha"] == "auto"].itertuples(index=False)} if len(diffs) else {}
    methods = [*st["methods"], *st["reuse"]]
    out = [f"Success rate (%) of the training episodes on the authors' published skills (`pretrain.source: authors`, "
           f"`transfer.skill_obs: {params['transfer']['skill_obs']}`), mean over seeds {st['seeds']}, "
           f"{st['episodes']} episodes a run, with its 95 % interval; beside it the first study (our skills, the "
           f"same SAC, caps, seeds and episodes) and the paper's Table 1 (1,000 episodes, in italics: compare in "
           f"order, not in level). '{MISSING_CELL}': no runs of that cell committed yet. {BOOTSTRAP_SENTENCE}", ""]
    for fam in FAMILIES:
        fam_levels = [lv for lv in levels if lv.family == fam]
        if not fam_levels:
            continue
        def row(label: str, cells, fam_levels=fam_levels) -> str:
            return f"| {label} | " + " | ".join(cells(lv.name) for lv in fam_levels) + " |"

        out += [f"| {FAMILY_LABELS.get(fam, fam)} | " + " | ".join(lv.label for lv in fam_levels) + " |",
                "|---|" + "---|" * len(fam_levels)]
        out += [row(LABELS.get(m, m), lambda lv, m=m: mine.get((m, lv), MISSING_CELL)) for m in methods]
        out += [row(f"{m.upper()}, our skills (the first study)", lambda lv, m=m: ours.get((m, lv), MISSING_CELL))
                for m in first_methods]
        out += [row(f"*{m.upper()}, paper*", lambda lv, m=m: f"*{paper_cell(m, lv)}*") for m in ("ist", "pst", "pss", "sac")]
        for b in budget.itertuples(index=False):
            if b.family == fam:
                out.append(row(f"{LABELS.get(b.method, b.method)}, {b.episodes} episodes (the paper's budget)",
                               lambda lv, b=b: cell_text(b.success_rate, b.ci_low, b.ci_high) if lv == b.level else ""))
        for ref in REFERENCES:
            for m in methods:
                if m != ref and any((ref, m, lv.name) in diff_cells for lv in fam_levels):
                    label = f"{ref} − {m}"
                    out.append(row(label, lambda lv, ref=ref, m=m: diff_cells.get((ref, m, lv), MISSING_CELL)))
        out.append("")
    return "\n".join(out)


#: The front page's rows: (label, where the cell comes from: "paper", "theirs" (this study) or "ours" (the first), method)
FRONT_ROWS = (("*IST, paper*", "paper", "ist"), ("*PST, paper*", "paper", "pst"), ("*PSS, paper*", "paper", "pss"),
              ("*SAC, paper*", "paper", "sac"),
              ("IST, their published skills", "theirs", "ist_published"), ("bias alone (no skills)", "theirs", "bias"),
              ("IST, our distillation of theirs", "theirs", "ist"), ("PST, their skills", "theirs", "pst"),
              ("PSS, their skills", "theirs", "pss"),
              ("IST, our skills", "ours", "ist"), ("PST, our skills", "ours", "pst"), ("PSS, our skills", "ours", "pss"),
              ("SAC, no skills", "ours", "sac"))


def front_table(grid: pd.DataFrame, budget: pd.DataFrame, first: pd.DataFrame, levels: Sequence[Level]) -> str:
    """The README's side-by-side table: one column a level, the paper's Table 1, this study's cells and the first's.

    Rates in % of the training episodes (the paper's at 1,000 episodes, the studies' at 150: in order,
    not in level), ``·`` where no runs are committed yet; then the budget's rows (1,000 episodes, in level).
    """
    rate = lambda df: {(r.method, r.level): f"{100 * r.success_rate:.1f}" for r in df.itertuples(index=False)}  # noqa: E731
    src = {"theirs": rate(grid), "ours": rate(first[first["alpha"] == "auto"] if len(first) else first)}
    head = ["| | " + " | ".join(f"{FAMILY_LABELS.get(lv.family, lv.family)} {lv.label}" for lv in levels) + " |",
            "|---|" + "---|" * len(levels)]
    rows = []
    for label, where, m in FRONT_ROWS:
        cells = [f"*{paper_cell(m, lv.name)}*" if where == "paper" else src[where].get((m, lv.name), "·")
                 for lv in levels]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    for b in budget.itertuples(index=False):
        label = next((lb for lb, where, m in FRONT_ROWS if where == "theirs" and m == b.method), b.method)
        rows.append(f"| {label}, {b.episodes} episodes | "
                    + " | ".join(cell_text(b.success_rate, b.ci_low, b.ci_high) if lv.name == b.level else ""
                                 for lv in levels) + " |")
    return "\n".join(head + rows) + "\n"


def front_from_reports(st: Study, first: Study) -> str:
    """:func:`front_table` from the committed ``table.csv`` of ``st`` and of ``first`` (what the README quotes)."""
    params = st.load_params()
    tab = pd.read_csv(st.reports / "table.csv", dtype={"alpha": str})
    budget_episodes = (params["study"]["budget"] or [{"episodes": float("inf")}])[0]["episodes"]
    grid, budget = tab[tab["episodes"] < budget_episodes], tab[tab["episodes"] >= budget_episodes]
    ours = pd.read_csv(first.reports / "table.csv", dtype={"alpha": str})
    return front_table(grid, budget, ours, study_levels(params))
