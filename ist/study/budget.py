"""Bounds at the paper's budget: how far each run's first episodes leave its rate over 1,000 (``budget.csv``).

The studies count each run's first ``study.episodes`` (150) training episodes; the paper's Table 1
counts 1,000. A run with ``k`` successes in its first ``n`` episodes (``n`` <= 1,000) has, over the
paper's 1,000, at least ``k`` successes (every later episode fails) and at most ``k + 1000 - n`` (every
later one succeeds): its rate lies in ``[k / 1000, (k + 1000 - n) / 1000]``. A run that already has
1,000 episodes (the budget's, below ``<runs>/episodes-1000/``) has ``low = high`` = its rate; a cell
with such runs is read from them alone (they are the better evidence).

Per cell (method x level): ``low`` and ``high`` the means over its seeds, ``best_high`` the best
seed's high, and a verdict against the paper's cell (:func:`reach_verdict`): ``out of reach`` where
the paper's rate is above the best seed's high (none of these runs, continued to 1,000 episodes,
could reach it), ``passed`` where it is below the worst seed's low, ``within reach`` otherwise.
The paper's '—' (failure, no rate) counts as 0 %. The seeds are three draws of a method: ``out of
reach`` is a statement about these runs, not about every run the method could make.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ist.markdown import markdown_table
from ist.study.load import Run, load_runs
from ist.study.plan import Level, budget_dir
from ist.study.studies import Study, get
from ist.study.tables import PAPER_EPISODES, PAPER_TABLE1

#: ``budget.csv``'s columns, in this order (rates as fractions).
BUDGET_COLUMNS = ("method", "family", "level", "paper", "seeds", "low", "high", "best_high", "verdict")
OUT_OF_REACH, WITHIN_REACH, PASSED = "out of reach", "within reach", "passed"
VERDICTS = (OUT_OF_REACH, WITHIN_REACH, PASSED)
_TIE = 1e-9

#: The paper's Table 1 row each method is compared with: its IST row for every IST variant.
PAPER_ROW = {"ist_published": "ist", "bias": "ist", "ist": "ist", "pst": "pst", "pss": "pss", "sac": "sac"}
#: Rows of budget.csv and budget.md, in this order.
METHOD_ORDER = ("ist_published", "bias", "ist", "pst", "pss", "sac")


def level_runs(st: Study, params: Mapping[str, Any]) -> tuple[list[Run], list[Run]]:
    """``st``'s grid runs and its runs at the paper's budget (``episodes-1000/``), both at alpha auto.

    Each list holds the reused methods' runs (``study.reuse``: e.g. SAC's, the first study's) from the
    same place in the other study. The temperature arm's runs (a fixed alpha) are left out.
    """
    def auto(root, methods=None) -> list[Run]:
        return [r for r in load_runs(root) if r.alpha == "auto" and (methods is None or r.method in methods)]

    at_budget = budget_dir(PAPER_EPISODES)
    grid, budget = auto(st.runs), auto(st.runs / at_budget)
    for method, other in params["study"].get("reuse", {}).items():
        grid += auto(get(other).runs, {method})
        budget += auto(get(other).runs / at_budget, {method})
    return grid, budget


def paper_rate(method: str, level: str) -> float | None:
    """The paper's rate (a fraction) that ``method``'s cell at ``level`` is compared with; '—' is 0.

    ``None`` where the paper has no such cell (a method off :data:`PAPER_ROW`, a level off Table 1).
    """
    row = PAPER_TABLE1.get(PAPER_ROW.get(method, ""), {})
    if level not in row:
        return None
    v = row[level]
    return 0.0 if v is None else v / 100.0


def run_bounds(success: Sequence[int] | np.ndarray, episodes: int = PAPER_EPISODES) -> tuple[float, float]:
    """The lowest and highest success rate over ``episodes`` that a run's first episodes allow.

    ``success``: the run's flags (0/1) in training order; only its first ``episodes`` count. With
    ``k`` successes in ``n`` flags: ``(k / episodes, (k + episodes - n) / episodes)``.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    flags = np.asarray(success, dtype=np.int64)[:episodes]
    if not len(flags):
        raise ValueError("a run without training episodes has no bounds")
    k = int(flags.sum())
    return k / episodes, (k + episodes - len(flags)) / episodes


def reach_verdict(paper: float, lows: Sequence[float], highs: Sequence[float]) -> str:
    """``out of reach`` where ``paper`` > the best high; ``passed`` where it is < the worst low; else ``within reach``.

    A tie (within 1e-9) is within reach: the run could reach the paper's rate exactly.
    """
    if not len(lows) or len(lows) != len(highs):
        raise ValueError(f"one low and one high a seed, at least one seed; got {len(lows)} and {len(highs)}")
    # a rate printed to 0.1 % and a bound in 1/1000ths tie exactly (93.2 % and 932 / 1000): a float's last bit
    # must not break the tie
    if paper > max(highs) + _TIE:
        return OUT_OF_REACH
    if paper < min(lows) - _TIE:
        return PASSED
    return WITHIN_REACH


def _method_key(method: str) -> tuple:
    return (METHOD_ORDER.index(method), "") if method in METHOD_ORDER else (len(METHOD_ORDER), method)


def budget_table(runs: Iterable[Run], budget_runs: Iterable[Run], levels: Sequence[Level],
                 episodes: int = PAPER_EPISODES) -> pd.DataFrame:
    """``budget.csv``'s rows (:data:`BUDGET_COLUMNS`) and ``episodes``: the training episodes its runs hold.

    One row per method x level of ``levels`` that has runs and a paper cell (:func:`paper_rate`); a cell
    with runs in ``budget_runs`` (at ``episodes`` already) is read from those alone, else from ``runs``.
    ``seeds`` is the number of runs read; ``episodes`` the fewest episodes of one of them (capped at
    ``episodes``). Ordered by method (:data:`METHOD_ORDER`), then level as in ``levels``.
    """
    def cells(rs: Iterable[Run]) -> dict[tuple[str, str], list[Run]]:
        out: dict[tuple[str, str], list[Run]] = {}
        for r in rs:
            out.setdefault((r.method, r.level), []).append(r)
        return out

    grid, full = cells(runs), cells(budget_runs)
    order = {lv.name: i for i, lv in enumerate(levels)}
    family = {lv.name: lv.family for lv in levels}
    rows = []
    for key in sorted(set(grid) | set(full), key=lambda k: (_method_key(k[0]), order.get(k[1], len(order)))):
        method, level = key
        paper = paper_rate(method, level)
        if level not in order or paper is None:
            continue
        rs = sorted(full.get(key) or grid[key], key=lambda r: r.seed)
        bounds = [run_bounds(r.success, episodes) for r in rs]
        lows, highs = [b[0] for b in bounds], [b[1] for b in bounds]
        rows.append({"method": method, "family": family[level], "level": level, "paper": paper, "seeds": len(rs),
                     "low": float(np.mean(lows)), "high": float(np.mean(highs)), "best_high": max(highs),
                     "verdict": reach_verdict(paper, lows, highs),
                     "episodes": min(min(r.episodes for r in rs), episodes)})
    return pd.DataFrame(rows, columns=[*BUDGET_COLUMNS, "episodes"])


def reach_counts(table: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The verdicts counted two ways: per method (one count a row of ``table``), and per paper cell.

    Per method: a row a method, a column a verdict (how many of its levels have it), and ``cells``.
    Per paper cell: a row a paper row (``ist``, ...), with ``cells`` (its levels compared),
    ``out of reach for every method`` (each method compared with it out of reach: none of the
    runs could reach it) and ``out of reach for some method`` (at least one).
    """
    per_method = [{"method": m, **{v: int((g["verdict"] == v).sum()) for v in VERDICTS}, "cells": len(g)}
                  for m, g in sorted(table.groupby("method", sort=False), key=lambda kv: _method_key(kv[0]))]
    rows = []
    paper_rows = table.assign(row=table["method"].map(PAPER_ROW))
    for row in ("ist", "pst", "pss", "sac"):
        g = paper_rows[paper_rows["row"] == row]
        if not len(g):
            continue
        out = g.groupby("level")["verdict"].agg(lambda v: (v == OUT_OF_REACH).tolist())
        rows.append({"paper_row": row, "methods": "/".join(dict.fromkeys(g["method"])), "cells": len(out),
                     "out of reach for every method": int(sum(all(v) for v in out)),
                     "out of reach for some method": int(sum(any(v) for v in out))})
    return (pd.DataFrame(per_method, columns=["method", *VERDICTS, "cells"]),
            pd.DataFrame(rows, columns=["paper_row", "methods", "cells", "out of reach for every method",
                                        "out of reach for some method"]))


_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def budget_markdown(table: pd.DataFrame, *, study_name: str, episodes: int, budget: int = PAPER_EPISODES) -> str:
    """``budget.md``: the bounds and verdict of every cell, the cells read at the paper's budget, the counts.

    ``episodes``: the grid's episodes a run; ``budget``: the paper's (the ``episodes`` of :func:`budget_table`).
    """
    per_method, per_cell = reach_counts(table)
    full = table[table["episodes"] >= budget]
    rows = [[r.method, r.family.upper(), r.level, _pct(r.paper), r.seeds, r.episodes,
             _pct(r.low), _pct(r.high), _pct(r.best_high), r.verdict] for r in table.itertuples(index=False)]
    n_out = int((table["verdict"] == OUT_OF_REACH).sum())
    counts = sorted({int(n) for n in table["seeds"]})
    n_seeds = "/".join(_WORDS.get(n, str(n)) for n in counts) or "no"
    every = int(per_cell["out of reach for every method"].sum()) if len(per_cell) else 0
    some = int(per_cell["out of reach for some method"].sum()) if len(per_cell) else 0
    parts = [
        f"# {study_name}: bounds at the paper's budget",
        "",
        f"Each run counts its first {episodes} training episodes; the paper's Table 1 counts {budget:,}. With "
        f"k successes in its first n episodes, a run's success rate over {budget:,} lies between k / "
        f"{budget:,} (`low`: every later episode fails) and (k + {budget:,} − n) / {budget:,} "
        f"(`high`: every later one succeeds). Per cell, `low` and `high` are the means over its seeds and "
        f"`best high` the best seed's high, in %. Verdict against the paper's cell (its IST row for "
        f"ist_published, bias and ist; '—' counts as 0 %): `{OUT_OF_REACH}` where the paper's rate is above the best "
        f"seed's high, `{PASSED}` where it is below the worst seed's low, `{WITHIN_REACH}` otherwise. The "
        f"{n_seeds} seeds of a cell are {n_seeds} draws of a method: `{OUT_OF_REACH}` says that none of these "
        f"runs, continued to {budget:,} episodes, could reach the paper's rate, not that no run of the method could.",
        "",
        markdown_table(["method", "family", "level", "paper", "seeds", "episodes", "low", "high", "best high",
                        "verdict"], rows, align=["", "", "", "r", "r", "r", "r", "r", "r", ""]),
    ]
    if len(full):
        parts += [f"`episodes` {budget:,}: the cell is read from its runs at the paper's budget "
                  f"(`{budget_dir(budget)}/` below the runs; low = high = each run's rate), not from the "
                  f"grid's: " + ", ".join(f"{r.method} {r.level}" for r in full.itertuples(index=False)) + ".", ""]
    parts += [
        "## Counts",
        "",
        f"{n_out} of {len(table)} method x level cells are out of reach. Per method:",
        "",
        markdown_table(list(per_method.columns), per_method.values.tolist()),
        f"Per paper cell (the paper's IST row is compared with several methods): {every} of "
        f"{int(per_cell['cells'].sum()) if len(per_cell) else 0} paper cells are out of reach for every method "
        f"compared with them, {some} for at least one.",
        "",
        markdown_table(list(per_cell.columns), per_cell.values.tolist()),
    ]
    return "\n".join(parts)


#: ``budget_differences.csv``'s columns: at the paper's budget, ``method`` minus ``versus`` (another method, or
#: ``paper``: the paper's cell, a number without an interval), in fractions, with the 95 % interval.
BUDGET_DIFFERENCE_COLUMNS = ("method", "versus", "family", "level", "episodes", "difference", "ci_low", "ci_high")
PAPER = "paper"


def budget_differences(budget_runs: Sequence[Run], *, n_boot: int = 10_000, seed: int = 0) -> pd.DataFrame:
    """At the paper's budget (the runs of 1,000 episodes), per level: each method minus the paper's cell it is
    compared with (:data:`PAPER_ROW`; '—' is 0 %; the interval is the method's own, shifted), then each pair of
    methods, the first in :data:`METHOD_ORDER` minus the later, with the two-level bootstrap of
    :func:`ist.study.bootstrap.bootstrap_difference_ci` (each method's seeds and episodes resampled on their own)."""
    from ist.study.bootstrap import bootstrap_ci, bootstrap_difference_ci
    from ist.study.tables import by_cell

    cells = {(lv, m): rs for (_, m, lv), rs in by_cell(budget_runs).items()}  # the budget's runs: alpha auto
    order = {m: i for i, m in enumerate(METHOD_ORDER)}
    rows = []
    for level in sorted({lv for lv, _ in cells}):
        methods = sorted((m for lv, m in cells if lv == level), key=lambda m: (order.get(m, len(order)), m))
        for i, m in enumerate(methods):
            rs = cells[level, m]
            rate = float(np.mean([r.success_rate for r in rs]))
            base = {"family": rs[0].family, "level": level, "episodes": min(r.episodes for r in rs)}
            paper = paper_rate(m, level)
            if paper is not None:
                lo, hi = bootstrap_ci([r.success for r in rs], n_boot=n_boot, seed=seed)
                rows.append({"method": m, "versus": PAPER, **base, "difference": rate - paper,
                             "ci_low": lo - paper, "ci_high": hi - paper})
            for other in methods[i + 1:]:
                os_ = cells[level, other]
                lo, hi = bootstrap_difference_ci([r.success for r in rs], [r.success for r in os_], n_boot=n_boot,
                                                 seed=seed)
                rows.append({"method": m, "versus": other, **base,
                             "episodes": min(base["episodes"], *(r.episodes for r in os_)),
                             "difference": rate - float(np.mean([r.success_rate for r in os_])),
                             "ci_low": lo, "ci_high": hi})
    return pd.DataFrame(rows, columns=list(BUDGET_DIFFERENCE_COLUMNS))


def budget_differences_markdown(diffs: pd.DataFrame) -> str:
    """budget.md's block of :func:`budget_differences`: one row a difference, in percentage points, with a verdict
    (``higher`` where its interval lies above 0, ``lower`` below it, ``cannot tell`` where it holds 0)."""
    from ist.study.tables import difference_text, verdict

    if not len(diffs):
        return f"No run at the paper's budget ({PAPER_EPISODES:,} episodes) is committed yet."
    rows = [[r.method, r.versus if r.versus != PAPER else "the paper's cell", r.level, r.episodes,
             difference_text(r.difference, r.ci_low, r.ci_high), verdict(r.ci_low, r.ci_high, above="higher",
                                                                         below="lower")]
            for r in diffs.itertuples(index=False)]
    return markdown_table(["method", "minus", "level", "episodes", "difference (points) [95 %]", "verdict"], rows)
