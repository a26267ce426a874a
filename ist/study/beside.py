"""A study beside the first and the paper: the tables of the authors' study (``reports/study/authors/``).

The authors' study (:data:`ist.study.STUDIES` ``["authors"]``) trains on the authors' published skills
what the first study trained on ours; methods that use no skills are shown from one set of runs
(``study.reuse``: SAC's are the first study's). Its tables, all from committed run logs:

* ``table.csv``: the first study's columns (:data:`ist.study.tables.TABLE_COLUMNS`), one row per
  method x level at the grid's episodes, then the rows of ``study.budget`` (``episodes`` says which);
* ``differences.csv``: ``method`` (``ist_published`` or ``ist``) minus ``versus``, per level, with the
  two-level bootstrap's 95 % interval (:func:`ist.study.tables.differences`), on the grid's runs;
* ``table.md``: per family, every method on their skills beside the paper's Table 1 and the first
  study's (our skills), the budget's rows beside the paper's in level, and the differences;
* ``figures/table1.png``: the README's figure, every cell of the paper's Table 1, theirs and ours
  (:func:`front_figure`).

The README's generated blocks (:data:`FRONT_BLOCKS`: the figure with its caption, :func:`front_table`,
and the Walker2d study's line, :func:`body_front`) are drawn from the committed ``table.csv`` files by
:func:`front` (``ist study front``; ``--check`` compares without writing).
"""

from __future__ import annotations

import difflib
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import pandas as pd

from ist.io import write_text
from ist.markdown import markdown_table
from ist.params import FAMILIES, ParamError
from ist.report import FAMILY_LABELS, METHOD_LABELS
from ist.study.load import Run, load_runs
from ist.study.plan import Level, budget_dir, study_levels
from ist.study.studies import Study, get
from ist.study.figures import plot_rate_grid
from ist.study.tables import (BOOTSTRAP_SENTENCE, DIFFERENCE_COLUMNS, MISSING_CELL, N_BOOT, PAPER_EPISODES,
                              PAPER_TABLE1, cell_text, difference_text, differences, paper_cell, study_table, verdict)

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
    authors_cells, first_cells = _cells(grid), _cells(first[first["alpha"] == "auto"] if len(first) else first)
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
        def row(label: str, cells, fam_levels=fam_levels) -> list[str]:
            return [label, *(cells(lv.name) for lv in fam_levels)]

        rows = [row(LABELS.get(m, m), lambda lv, m=m: authors_cells.get((m, lv), MISSING_CELL)) for m in methods]
        rows += [row(f"{m.upper()}, our skills (the first study)", lambda lv, m=m: first_cells.get((m, lv), MISSING_CELL))
                 for m in first_methods]
        rows += [row(f"*{m.upper()}, paper*", lambda lv, m=m: f"*{paper_cell(m, lv)}*") for m in ("ist", "pst", "pss", "sac")]
        for b in budget.itertuples(index=False):
            if b.family == fam:
                rows.append(row(f"{LABELS.get(b.method, b.method)}, {b.episodes} episodes (the paper's budget)",
                                lambda lv, b=b: cell_text(b.success_rate, b.ci_low, b.ci_high) if lv == b.level else ""))
        for ref in REFERENCES:
            for m in methods:
                if m != ref and any((ref, m, lv.name) in diff_cells for lv in fam_levels):
                    rows.append(row(f"{ref} − {m}", lambda lv, ref=ref, m=m: diff_cells.get((ref, m, lv), MISSING_CELL)))
        out += [markdown_table([FAMILY_LABELS.get(fam, fam), *(lv.label for lv in fam_levels)], rows)]
    if st.get("slab"):
        out += [slab_markdown(authors_cells, levels, st["slab"]), ""]
    return "\n".join(out)


def slab_markdown(cells: Mapping[tuple[str, str], str], levels: Sequence[Level], slab: Mapping[str, Any]) -> str:
    """The ramp as the authors built it (``study.slab``): each of its methods on each named HCA level, today's ramp
    (the foot at x = 5 at every slope) beside the authors' slab rotated to the slope, same seeds and episodes."""
    named = [lv for lv in levels if lv.name in slab["levels"]]
    header = ["HCA", *[f"{lv.label} {layout}" for lv in named for layout in ("ramp", "slab")]]
    rows = [[LABELS.get(m, m), *[cells.get((m, name), MISSING_CELL) for lv in named
                                 for name in (lv.name, f"{lv.name}_slab")]] for m in slab["methods"]]
    return ("The ramp as the authors built it (`study.slab`, `envs.hca.layout: slab`): their 14 m slab rotated to the "
            "slope, whose face leaves the floor at x ≈ 0.93 (8°) and 3.80 (13.76°) and is 1.13 m high (where a standing "
            "torso succeeds) at x ≈ 8.9 and 8.4, beside today's ramp, whose foot is at x = 5 at every slope (1.13 m at "
            "x ≈ 13.1 and 9.6). Same seeds, episodes and success rule.\n\n" + markdown_table(header, rows))


#: The front page's rows: (label, where the cell comes from: "paper", "authors" (this study, on the authors' skills)
#: or "first" (the first study, on our skills), method)
FRONT_ROWS = (("*IST, paper*", "paper", "ist"), ("*PST, paper*", "paper", "pst"), ("*PSS, paper*", "paper", "pss"),
              ("*SAC, paper*", "paper", "sac"),
              ("IST, their published skills", "authors", "ist_published"), ("bias alone (no skills)", "authors", "bias"),
              ("IST, our distillation of theirs", "authors", "ist"), ("PST, their skills", "authors", "pst"),
              ("PSS, their skills", "authors", "pss"),
              ("IST, our skills", "first", "ist"), ("PST, our skills", "first", "pst"), ("PSS, our skills", "first", "pss"),
              ("SAC, no skills", "first", "sac"))


def front_table(grid: pd.DataFrame, budget: pd.DataFrame, first: pd.DataFrame, levels: Sequence[Level]) -> str:
    """The README's side-by-side table: one column a level, the paper's Table 1, this study's cells and the first's.

    Rates in % of the training episodes (the paper's at 1,000 episodes, the studies' at 150: in order,
    not in level), ``·`` where no runs are committed yet; then the budget's rows (1,000 episodes, in level).
    """
    rate = lambda df: {(r.method, r.level): f"{100 * r.success_rate:.1f}" for r in df.itertuples(index=False)}  # noqa: E731
    src = {"authors": rate(grid), "first": rate(first[first["alpha"] == "auto"] if len(first) else first)}
    header = ["", *(f"{FAMILY_LABELS.get(lv.family, lv.family)} {lv.label}" for lv in levels)]
    rows = []
    for label, where, m in FRONT_ROWS:
        rows.append([label, *(f"*{paper_cell(m, lv.name)}*" if where == "paper" else src[where].get((m, lv.name), "·")
                              for lv in levels)])
    for (method, episodes), cells in _budget_cells(budget).items():
        label = next((lb for at in ("authors", "first") for lb, where, m in FRONT_ROWS if where == at and m == method),
                     method)
        rows.append([f"{label}, {episodes} episodes",
                     *(cell_text(*cells[lv.name]) if lv.name in cells else "" for lv in levels)])
    return markdown_table(header, rows)


def _budget_cells(budget: pd.DataFrame) -> dict[tuple[str, int], dict[str, tuple[float, float, float]]]:
    """The budget's cells by (method, episodes), one row a pair: level -> (rate, low, high) as fractions."""
    out: dict[tuple[str, int], dict[str, tuple[float, float, float]]] = {}
    for b in budget.itertuples(index=False):
        out.setdefault((b.method, int(b.episodes)), {})[b.level] = (b.success_rate, b.ci_low, b.ci_high)
    return out


def _committed(st: Study, first: Study) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, list[Level], dict]:
    """The committed tables: ``st``'s grid and budget rows, ``first``'s table, ``st``'s levels and params."""
    params = st.load_params()
    tab = pd.read_csv(st.reports / "table.csv", dtype={"alpha": str})
    budget_episodes = (params["study"]["budget"] or [{"episodes": float("inf")}])[0]["episodes"]
    grid, budget = tab[tab["episodes"] < budget_episodes], tab[tab["episodes"] >= budget_episodes]
    first_table = pd.read_csv(first.reports / "table.csv", dtype={"alpha": str})
    return grid, budget, first_table, study_levels(params), params


def front_from_reports(st: Study, first: Study) -> str:
    """:func:`front_table` from the committed ``table.csv`` of ``st`` and of ``first`` (what the README quotes)."""
    grid, budget, first_table, levels, _ = _committed(st, first)
    return front_table(grid, budget, first_table, levels)


#: The README's figure, ``<reports>/figures/table1.png``: one group a method, its rows (group, label, where, method),
#: ``where`` as in :data:`FRONT_ROWS`. The budget's rows follow the row of their method (``authors`` before ``first``).
FRONT_FIGURE = "table1.png"
_PAPER = f"in the paper ({PAPER_EPISODES:,} episodes)"
FIGURE_ROWS = (("IST", f"IST {_PAPER}", "paper", "ist"),
               ("IST", "IST on their published skills", "authors", "ist_published"),
               ("IST", "IST on our distillation of their skills", "authors", "ist"),
               ("IST", "IST on our skills", "first", "ist"),
               ("PST", f"PST {_PAPER}", "paper", "pst"),
               ("PST", "PST on their primitive skills", "authors", "pst"), ("PST", "PST on our skills", "first", "pst"),
               ("PSS", f"PSS {_PAPER}", "paper", "pss"),
               ("PSS", "PSS on their primitive skills", "authors", "pss"), ("PSS", "PSS on our skills", "first", "pss"),
               ("SAC", f"SAC {_PAPER}", "paper", "sac"), ("SAC", "SAC, no skills", "first", "sac"),
               ("bias", "bias alone: IST's shared action b, no skills", "authors", "bias"))


def front_rows(grid: pd.DataFrame, budget: pd.DataFrame, first: pd.DataFrame,
               levels: Sequence[Level]) -> list[tuple[str, str, list]]:
    """The figure's rows (group, label, one cell a level: ``(rate, low, high)`` in %, ``"failure"``, ``None``).

    The paper's cells have no interval; a budget row (``episodes`` >= the budget's) holds its one level.
    """
    def cells(df: pd.DataFrame) -> dict[tuple[str, str], tuple[float, float, float]]:
        return {(r.method, r.level): (100 * r.success_rate, 100 * r.ci_low, 100 * r.ci_high)
                for r in df.itertuples(index=False)}

    src = {"authors": cells(grid), "first": cells(first[first["alpha"] == "auto"] if len(first) else first)}
    rows: list[tuple[str, str, list]] = []
    for group, label, where, m in FIGURE_ROWS:
        if where == "paper":
            paper = PAPER_TABLE1.get(m, {})
            rows.append((group, label, [None if lv.name not in paper else "failure" if paper[lv.name] is None
                                        else (paper[lv.name], None, None) for lv in levels]))
        else:
            rows.append((group, label, [src[where].get((m, lv.name)) for lv in levels]))
    for (method, episodes), cells in _budget_cells(budget).items():
        at = _figure_row(method)
        if at is None:
            continue
        group, label = FIGURE_ROWS[at][:2]
        i = max(k for k, r in enumerate(rows) if r[0] == group and r[1].startswith(label)) + 1
        rows.insert(i, (group, f"{label}, {episodes:,} episodes",
                        [tuple(100 * v for v in cells[lv.name]) if lv.name in cells else None for lv in levels]))
    return rows


def _figure_row(method: str) -> int | None:
    """The index in :data:`FIGURE_ROWS` of a study's ``method`` (this study's row before the first's)."""
    return next((i for where in ("authors", "first") for i, (_, _, w, m) in enumerate(FIGURE_ROWS)
                 if w == where and m == method), None)


def front_figure(grid: pd.DataFrame, budget: pd.DataFrame, first: pd.DataFrame, levels: Sequence[Level],
                 params: Mapping[str, Any], path: str | Path) -> Path:
    """``table1.png``: Table 1 on the authors' skills, on ours and the paper's, a heatmap with every cell's value."""
    st = params["study"]
    note = (f"The studies: mean over {len(st['seeds'])} seeds of the training episodes' success, {st['episodes']} "
            f"episodes a run, with its 95 % bootstrap interval below; they compare with the paper's "
            f"{PAPER_EPISODES:,} episodes in order, not in level{_except_budget(params)}.\nThe paper: Table 1, in "
            f"italics (no interval); '—' where it reports failure. Blank: not run. Their skills: the authors' "
            f"published checkpoints (data/authors).")
    return plot_rate_grid(front_rows(grid, budget, first, levels), levels, path,
                          "Table 1 three ways: success rate (%) in the paper, on the authors' published skills "
                          "and on ours", note)


def _except_budget(params: Mapping[str, Any]) -> str:
    """``, except the rows at 1,000 episodes`` (the budget's episodes), or nothing where the study has no budget."""
    budgets = sorted({int(b["episodes"]) for b in params["study"]["budget"] or []})
    return f", except the rows at {' and '.join(f'{e:,}' for e in budgets)} episodes" if budgets else ""


def body_front(table: pd.DataFrame, levels: Sequence[Level], params: Mapping[str, Any], reports: Path,
               differences: pd.DataFrame | None = None, shared: pd.DataFrame | None = None) -> str:
    """The README's line on a second body's study: each method's cells over its levels, in the study's ``by_level``
    order (IST first), then the methods with no committed run yet; where IST has runs, the two measures that answer
    "is IST mostly a bias here?": IST minus bias alone (``differences``, the study's ``differences.csv``) and each
    method's share of its control in one action on all joints (``shared``, its ``shared.csv``, mean over seeds).

    ``table`` is that study's ``table.csv``; its runs count the episodes they finished within ``study.steps``.
    """
    s = params["study"]
    cells = {(r.method, r.level): cell_text(r.success_rate, r.ci_low, r.ci_high) for r in table.itertuples(index=False)}
    run = [m for m in s["by_level"] if any((m, lv.name) in cells for lv in levels)]
    pending = [METHOD_LABELS.get(m, m) for m in s["by_level"] if m not in run]
    where = " and ".join(f"{FAMILY_LABELS.get(lv.family, lv.family)} {lv.label}" for lv in levels)
    budget = f"{s['steps']:,} env steps a run" if s.get("steps") else f"{s['episodes']:,} episodes a run"
    rates = "; ".join(f"{METHOD_LABELS.get(m, m)} " + " and ".join(cells.get((m, lv.name), MISSING_CELL)
                                                                    for lv in levels) for m in run)
    line = (f"**On a second body, {BODY_LABELS.get(params['body'], params['body'])}**, {where}, {len(s['seeds'])} "
            f"seeds × {budget} ([table]({(reports / 'table.md').as_posix()}), "
            f"[results](docs/results.md#a-second-body)), success in % of the episodes each run finished: "
            + "; ".join(([rates] if rates else []) + ([f"not run yet: {', '.join(pending)}"] if pending else []))
            + ".")
    return line + _bias_answer(levels, reports, differences, shared, run) + "\n"


def _bias_answer(levels: Sequence[Level], reports: Path, differences: pd.DataFrame | None,
                 shared: pd.DataFrame | None, run: Sequence[str]) -> str:
    """`` IST − bias alone, in points (...): ... Share of the final policies' control in one action on all joints
    (...): ...`` where IST and bias alone have runs, else nothing."""
    if "ist" not in run or "bias" not in run:
        return ""
    out = ""
    if differences is not None and len(differences):
        d = {r.level: r for r in differences.itertuples(index=False) if r.versus == "bias" and r.alpha == "auto"}
        cells = [f"{difference_text(d[lv.name].difference, d[lv.name].ci_low, d[lv.name].ci_high)} "
                 f"({verdict(d[lv.name].ci_low, d[lv.name].ci_high)})" if lv.name in d else MISSING_CELL
                 for lv in levels]
        out += (f" IST − bias alone, in points ([differences]({(reports / 'differences.csv').as_posix()})): "
                + " and ".join(cells) + ".")
    if shared is not None and len(shared):
        means = shared[shared["alpha"] == "auto"].groupby(["method", "level"])["shared"].mean()
        measured = set(means.index.get_level_values(0))
        parts = [f"{METHOD_LABELS.get(m, m)} " + " and ".join(f"{means[(m, lv.name)]:.2f}" if (m, lv.name) in means
                                                              else MISSING_CELL for lv in levels)
                 for m in run if m in measured]
        out += (f" Share of the final policies' control in one action on all joints (1: bias alone's; "
                f"[shared]({(reports / 'shared.md').as_posix()})): " + "; ".join(parts) + ".")
    return out


#: The bodies' names on the README's front (``body`` in params).
BODY_LABELS = {"halfcheetah": "HalfCheetah", "walker2d": "Walker2d"}

#: The README's generated blocks, each between ``<!-- name -->`` and ``<!-- /name -->``.
FRONT_BLOCKS = ("authors-figure", "authors-front", "walker2d-front")


def front_blocks(st: Study, first: Study, body: Study) -> dict[str, str]:
    """Each of :data:`FRONT_BLOCKS`' text from the committed tables of ``st``, ``first`` and ``body`` (the second
    body's study): the figure's image and caption, :func:`front_table` and :func:`body_front`."""
    grid, budget, first_table, levels, params = _committed(st, first)
    s = params["study"]
    figure = (f"![Table 1 three ways: the paper's, on the authors' published skills and on ours, one row a method "
              f"and its skills, one column a level]({(st.reports / 'figures' / FRONT_FIGURE).as_posix()})\n\n"
              f"*{len(s['seeds'])} seeds × {s['episodes']} episodes a cell, 95 % bootstrap intervals; the paper's "
              f"cells are at {PAPER_EPISODES:,} episodes, so compare in order, not in level{_except_budget(params)}.*\n")
    body_params = body.load_params()
    body_table = pd.read_csv(body.reports / "table.csv", dtype={"alpha": str})
    extra = {name: pd.read_csv(body.reports / f"{name}.csv", dtype={"alpha": str})
             for name in ("differences", "shared") if (body.reports / f"{name}.csv").is_file()}
    return {"authors-figure": figure, "authors-front": front_table(grid, budget, first_table, levels),
            "walker2d-front": body_front(body_table, study_levels(body_params), body_params, body.reports, **extra)}


def redraw(text: str, blocks: Mapping[str, str]) -> str:
    """``text`` with each generated block (``<!-- name -->`` ... ``<!-- /name -->``) replaced by ``blocks[name]``."""
    for name, body in blocks.items():
        start, end = f"<!-- {name} -->\n", f"<!-- /{name} -->"
        if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
            raise ParamError(f"README: needs one '<!-- {name} -->' line and one '<!-- /{name} -->' after it; "
                             f"allowed blocks: {', '.join(blocks)}")
        i, j = text.index(start) + len(start), text.index(end)
        text = text[:i] + body + text[j:]
    return text


def front(readme: str | Path = "README.md", check: bool = False,
          studies: tuple[Study, Study, Study] | None = None) -> int:
    """``ist study front``: redraw the README's generated blocks from the committed tables, in place.

    With ``check`` nothing is written: exit status 1 and a diff where the README's blocks differ, else 0.
    A missing README or block marker is a :class:`ParamError`.
    """
    st, first, body = studies or (get("authors"), get("first"), get("walker2d"))
    readme = Path(readme)
    if not readme.is_file():
        raise ParamError(f"--readme: no such file {readme}")
    text = readme.read_text()
    new = redraw(text, front_blocks(st, first, body))
    if new == text:
        print(f"{readme}: its generated blocks ({', '.join(FRONT_BLOCKS)}) are current")
        return 0
    if check:
        sys.stdout.writelines(difflib.unified_diff(text.splitlines(True), new.splitlines(True), str(readme),
                                                   f"{readme} (redrawn)"))
        return 1
    write_text(readme, new)
    print(f"{readme}: redrew {', '.join(FRONT_BLOCKS)}")
    return 0
