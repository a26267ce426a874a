"""The study's tables: ``table.csv`` (DESIGN.md's columns), flat metrics, and Table 1's layout beside the paper."""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ist.markdown import markdown_table
from ist.params import FAMILIES, METHODS
from ist.report import FAMILY_LABELS, METHOD_LABELS
from ist.study.bootstrap import CI_LEVEL, N_BOOT, bootstrap_ci, bootstrap_difference_ci
from ist.study.load import Run
from ist.study.plan import Level, Unit, format_alpha

#: ``reports/study/table.csv``'s columns (DESIGN.md's contract), in this order.
TABLE_COLUMNS = ("method", "family", "level", "alpha", "seeds", "episodes", "success_rate", "ci_low", "ci_high",
                 "mean_return")

#: The paper's Table 1 (success rate in % within 1,000 training episodes), by method and level name
#: (:func:`ist.params.level_name`). ``None`` where the paper prints '—' ("denotes failure": no rate given).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "ist": {"hch_d2.2_h0.3": 93.2, "hch_d3.2_h0.3": 84.9, "hch_d3.2_h0.35": 83.8,
            "hca_u8": 100.0, "hca_u13.76": 99.3, "hca_u19.5": 97.2,
            "hcu_h0.25": 98.8, "hcu_h0.3": 97.4, "hcu_h0.35": 95.2},
    "pst": {"hch_d2.2_h0.3": 73.5, "hch_d3.2_h0.3": 69.0, "hch_d3.2_h0.35": 64.7,
            "hca_u8": 99.9, "hca_u13.76": 99.1, "hca_u19.5": 97.2,
            "hcu_h0.25": 97.3, "hcu_h0.3": 97.1, "hcu_h0.35": 94.8},
    "pss": {"hch_d2.2_h0.3": 50.1, "hch_d3.2_h0.3": 32.4, "hch_d3.2_h0.35": 37.2,
            "hca_u8": 95.0, "hca_u13.76": 58.8, "hca_u19.5": 45.1,
            "hcu_h0.25": 75.8, "hcu_h0.3": 72.3, "hcu_h0.35": None},
    "sac": {"hch_d2.2_h0.3": 80.5, "hch_d3.2_h0.3": 75.4, "hch_d3.2_h0.35": None,
            "hca_u8": 99.2, "hca_u13.76": 99.7, "hca_u19.5": 98.1,
            "hcu_h0.25": None, "hcu_h0.3": None, "hcu_h0.35": None},
}
PAPER_EPISODES = 1000


def _level_key(run: Run) -> tuple:
    fam = FAMILIES.index(run.family) if run.family in FAMILIES else len(FAMILIES)
    numbers = tuple(float(v) for k, v in sorted(run.geometry.items()) if k != "layout")
    return (fam, run.family, numbers, str(run.geometry.get("layout", "ramp")), run.level)


def _alpha_key(alpha: str) -> tuple:
    return (0, 0.0) if alpha == "auto" else (1, float(alpha))


def _method_key(method: str) -> tuple:
    return (METHODS.index(method), method) if method in METHODS else (len(METHODS), method)


def by_cell(runs: Iterable[Run]) -> dict[tuple[str, str, str], list[Run]]:
    """The runs of each (alpha, method, level), each cell's runs in seed order."""
    cells: dict[tuple[str, str, str], list[Run]] = {}
    for r in runs:
        cells.setdefault((r.alpha, r.method, r.level), []).append(r)
    return {k: sorted(rs, key=lambda r: r.seed) for k, rs in cells.items()}


def study_table(runs: Iterable[Run], *, n_boot: int = N_BOOT, seed: int = 0, level: float = CI_LEVEL,
                resample: str = "seeds+episodes") -> pd.DataFrame:
    """``reports/study/table.csv``: one row per method x level x temperature present in ``runs``.

    Columns :data:`TABLE_COLUMNS`: ``alpha`` as text (``auto``, ``0.5``); ``seeds`` the number of
    runs (seeds) in the cell; ``episodes`` the fewest training episodes of one of its runs;
    ``success_rate`` the mean over its runs of each run's successful / all training episodes;
    ``ci_low``, ``ci_high`` its :func:`bootstrap_ci`; ``mean_return`` the mean over runs of each
    run's mean training return. Rates are fractions in [0, 1]. Rows ordered by temperature (auto
    first), method (ist, pst, pss, sac), family and level as in Table 1.
    """
    rows = []
    for (alpha, method, lvl), rs in by_cell(runs).items():
        lo, hi = bootstrap_ci([r.success for r in rs], level=level, n_boot=n_boot, seed=seed, resample=resample)
        rows.append({"method": method, "family": rs[0].family, "level": lvl, "alpha": alpha, "seeds": len(rs),
                     "episodes": min(r.episodes for r in rs),
                     "success_rate": float(np.mean([r.success_rate for r in rs])), "ci_low": lo, "ci_high": hi,
                     "mean_return": float(np.mean([r.mean_return for r in rs])),
                     "_key": (_alpha_key(alpha), _method_key(method), _level_key(rs[0]))})
    if not rows:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in TABLE_COLUMNS})
    df = pd.DataFrame(rows).sort_values("_key", kind="stable").drop(columns="_key").reset_index(drop=True)
    return df[list(TABLE_COLUMNS)]


#: ``reports/study/differences.csv``'s columns (DESIGN.md's contract), in this order.
DIFFERENCE_COLUMNS = ("family", "level", "alpha", "versus", "difference", "ci_low", "ci_high")


def differences(runs: Iterable[Run], *, n_boot: int = N_BOOT, seed: int = 0, level: float = CI_LEVEL,
                resample: str = "seeds+episodes", reference: str = "ist") -> pd.DataFrame:
    """``reports/study/differences.csv``: ``reference`` (IST) against each other method, per level and temperature.

    ``difference`` is the reference's success rate minus ``versus``'s (each the mean over its seeds
    of the run's successful / all training episodes, as in :func:`study_table`); ``ci_low``,
    ``ci_high`` its interval from the same two-level bootstrap, each method's seeds and episodes
    resampled on their own (:func:`ist.study.bootstrap.bootstrap_difference_ci`). A row only where
    both methods have runs. Ordered as the table: temperature, family and level, then method.
    """
    cells = by_cell(runs)
    rows = []
    for (alpha, method, lvl), rs in cells.items():
        ref = cells.get((alpha, reference, lvl))
        if method == reference or not ref:
            continue
        lo, hi = bootstrap_difference_ci([r.success for r in ref], [r.success for r in rs], level=level,
                                         n_boot=n_boot, seed=seed, resample=resample)
        rows.append({"family": rs[0].family, "level": lvl, "alpha": alpha, "versus": method,
                     "difference": float(np.mean([r.success_rate for r in ref]) - np.mean([r.success_rate for r in rs])),
                     "ci_low": lo, "ci_high": hi, "_key": (_alpha_key(alpha), _level_key(rs[0]), _method_key(method))})
    if not rows:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in DIFFERENCE_COLUMNS})
    df = pd.DataFrame(rows).sort_values("_key", kind="stable").drop(columns="_key").reset_index(drop=True)
    return df[list(DIFFERENCE_COLUMNS)]


#: ``reports/study/temperature.csv``'s columns: each method at the arm's fixed alpha against itself at auto.
TEMPERATURE_COLUMNS = ("method", "family", "level", "alpha", "difference", "ci_low", "ci_high")


def temperature_differences(runs: Iterable[Run], arm_alpha: Any, *, n_boot: int = N_BOOT, seed: int = 0,
                            level: float = CI_LEVEL, resample: str = "seeds+episodes") -> pd.DataFrame:
    """``reports/study/temperature.csv``: each method's success rate at ``arm_alpha`` minus its rate at ``auto``.

    One row a method and level that has runs at both temperatures (the arm's levels), with the 95 %
    interval of the difference from the same two-level bootstrap as :func:`differences` (each
    temperature's seeds and episodes resampled on their own). Ordered as the table: level, then method.
    With no arm (``arm_alpha`` None) it has no rows.
    """
    arm = "auto" if arm_alpha is None else format_alpha(arm_alpha)
    cells = by_cell(runs)
    rows = []
    for (alpha, method, lvl), rs in cells.items():
        auto = cells.get(("auto", method, lvl))
        if alpha != arm or arm == "auto" or not auto:
            continue
        lo, hi = bootstrap_difference_ci([r.success for r in rs], [r.success for r in auto], level=level,
                                         n_boot=n_boot, seed=seed, resample=resample)
        rows.append({"method": method, "family": rs[0].family, "level": lvl, "alpha": arm,
                     "difference": float(np.mean([r.success_rate for r in rs]) - np.mean([r.success_rate for r in auto])),
                     "ci_low": lo, "ci_high": hi, "_key": (_level_key(rs[0]), _method_key(method))})
    if not rows:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in TEMPERATURE_COLUMNS})
    df = pd.DataFrame(rows).sort_values("_key", kind="stable").drop(columns="_key").reset_index(drop=True)
    return df[list(TEMPERATURE_COLUMNS)]


def temperature_markdown(temps: pd.DataFrame, levels: Sequence[Level], arm_alpha: Any) -> str:
    """Each method at the fixed alpha minus itself at auto, in percentage points with its interval and verdict."""
    arm = format_alpha(arm_alpha)
    cells = {(r.method, r.level): f"{difference_text(r.difference, r.ci_low, r.ci_high)}: "
             f"{verdict(r.ci_low, r.ci_high, above=f'{arm} higher', below=f'{arm} lower')}"
             for r in temps.itertuples(index=False)}
    return _table1(levels, [[f"{METHOD_LABELS.get(m, m)}: {arm} − auto",
                             *(cells.get((m, lv.name), MISSING_CELL) for lv in levels)] for m in METHODS])


def success_within(runs: Iterable[Run], steps: int) -> pd.DataFrame:
    """Per method x level x temperature: the share of training episodes that succeeded within ``steps`` steps.

    PSS's episodes are capped at 1,000 steps (the authors' value), the other methods' at 500, and
    success is reaching the finish line before the cap: counting PSS's successes within 500 steps
    gives its rate on the others' window, on the same episodes (not a rerun: its training under a
    shorter cap would differ). Columns: method, family, level, alpha, seeds, steps, success_rate
    (the paper's, for reference), success_within (both means over seeds).
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    rows = []
    for (alpha, method, level), rs in by_cell(runs).items():
        within = [float(((r.success == 1) & (r.lengths <= steps)).mean()) for r in rs]
        rows.append({"method": method, "family": rs[0].family, "level": level, "alpha": alpha, "seeds": len(rs),
                     "steps": steps, "success_rate": float(np.mean([r.success_rate for r in rs])),
                     "success_within": float(np.mean(within)), "_key": (_alpha_key(alpha), _level_key(rs[0]),
                                                                        _method_key(method))})
    df = pd.DataFrame(rows, columns=["method", "family", "level", "alpha", "seeds", "steps", "success_rate",
                                     "success_within", "_key"])
    return df.sort_values("_key").drop(columns="_key").reset_index(drop=True)


def verdict(ci_low: float, ci_high: float, *, above: str = "IST leads", below: str = "IST trails") -> str:
    """What a difference's interval says: ``above`` where it lies above 0, ``below`` below it, else ``cannot tell``."""
    if ci_low > 0:
        return above
    if ci_high < 0:
        return below
    return "cannot tell"


def difference_text(difference: float, ci_low: float, ci_high: float) -> str:
    """A difference of rates in percentage points with its interval: ``+12.3 [+4.0, +20.1]``."""
    return f"{100 * difference:+.1f} [{100 * ci_low:+.1f}, {100 * ci_high:+.1f}]"


def arm_only(levels: Sequence[Level], arm_levels: Sequence[str]) -> list[Level]:
    """The levels of the temperature arm (``study.arm_levels``, by name), in ``levels``' order."""
    return [lv for lv in levels if lv.name in arm_levels]


def differences_markdown(diffs: pd.DataFrame, levels: Sequence[Level], *, alpha: str = "auto",
                         methods: Sequence[str] = METHODS) -> str:
    """IST minus each other method of ``methods`` in percentage points, ``+12.3 [4.0, 20.1]`` and the verdict, one
    row a method."""
    alpha = format_alpha(alpha)
    sub = diffs[diffs["alpha"] == alpha] if len(diffs) else diffs
    cells = {(r.versus, r.level): f"{difference_text(r.difference, r.ci_low, r.ci_high)} {verdict(r.ci_low, r.ci_high)}"
             for r in sub.itertuples(index=False)}
    return _table1(levels, [[f"IST − {METHOD_LABELS.get(m, m)}", *(cells.get((m, lv.name), MISSING_CELL)
                                                                  for lv in levels)] for m in methods if m != "ist"])


def flat_metrics(table: pd.DataFrame, by: str = "alpha") -> dict[str, float]:
    """Flat DVC metrics of the table: ``<by>.<method>.<level>.<key>`` (e.g. ``auto.ist.hch_d2.2_h0.3.success_rate``).

    ``by``: the column that leads each key (``alpha``; a study with a budget: ``episodes``).
    Keys: success_rate, ci_low, ci_high, mean_return, seeds, episodes.
    """
    out: dict[str, float] = {}
    for row in table.itertuples(index=False):
        for key in ("success_rate", "ci_low", "ci_high", "mean_return", "seeds", "episodes"):
            v = getattr(row, key)
            out[f"{getattr(row, by)}.{row.method}.{row.level}.{key}"] = int(v) if key in ("seeds", "episodes") \
                else float(v)
    return dict(sorted(out.items()))


#: The run summaries' keys :func:`run_metrics` averages over seeds (the last two: skill methods only).
RUN_METRIC_KEYS = ("success_rate", "eval_success_rate", "eval_mean_skills_success_rate", "mean_return",
                   "max_abs_zscore")


def run_metrics(runs: Iterable[Run], table: pd.DataFrame | None = None) -> dict[str, float]:
    """The default run's flat DVC metrics: ``<method>.<level>.<key>``, each key of :data:`RUN_METRIC_KEYS` in a
    run's summary averaged over its seeds, and, given ``table`` (:func:`study_table` of the same runs), the cell's
    ``ci_low`` and ``ci_high``."""
    out: dict[str, list[float]] = {}
    for r in runs:
        for key in RUN_METRIC_KEYS:
            if key in r.summary:
                out.setdefault(f"{r.method}.{r.level}.{key}", []).append(float(r.summary[key]))
    flat = {k: float(np.mean(v)) for k, v in out.items()}
    for row in (table.itertuples(index=False) if table is not None else ()):
        flat[f"{row.method}.{row.level}.ci_low"], flat[f"{row.method}.{row.level}.ci_high"] = row.ci_low, row.ci_high
    return dict(sorted(flat.items()))


def cell_text(rate: float, lo: float, hi: float) -> str:
    """A table cell in %: ``12.3 [8.0, 17.1]``."""
    return f"{100 * rate:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _table1(levels: Sequence[Level], rows: Sequence[Sequence[str]]) -> str:
    """Table 1's layout: the family on the header row (once, over its first level), the levels on the next."""
    fams = [FAMILY_LABELS.get(lv.family, lv.family) for lv in levels]
    header = ["Environment", *(f if i == 0 or fams[i - 1] != f else "" for i, f in enumerate(fams))]
    return markdown_table(header, [["", *(lv.label for lv in levels)], *rows])


def _cells(table: pd.DataFrame, alpha: str) -> dict[tuple[str, str], str]:
    sub = table[table["alpha"] == alpha] if len(table) else table
    return {(r.method, r.level): cell_text(r.success_rate, r.ci_low, r.ci_high) for r in sub.itertuples(index=False)}


MISSING_CELL = "not run yet"


def table_markdown(table: pd.DataFrame, levels: Sequence[Level], *, alpha: str = "auto",
                   methods: Sequence[str] = METHODS) -> str:
    """One block of Table 1's layout: methods as rows, family/level columns, ``rate [low, high]`` in %.

    Cells of ``table`` (:func:`study_table`) at temperature ``alpha``; a cell without runs reads
    ``not run`` (never a number).
    """
    cells = _cells(table, format_alpha(alpha))
    return _table1(levels, [[METHOD_LABELS.get(m, m), *(cells.get((m, lv.name), MISSING_CELL) for lv in levels)]
                            for m in methods])


def paper_cell(method: str, level: str) -> str:
    """The paper's Table 1 cell (``93.2``; ``—`` where it reports failure; ``n/a`` off its table)."""
    if level not in PAPER_TABLE1.get(method, {}):
        return "n/a"
    v = PAPER_TABLE1[method][level]
    return "—" if v is None else f"{v:.1f}"


def beside_paper_markdown(table: pd.DataFrame, levels: Sequence[Level], *, alpha: str = "auto",
                          methods: Sequence[str] = METHODS) -> str:
    """Our Table 1 beside the paper's (for the README): for each method a row of ours, then the paper's in italics."""
    cells = _cells(table, format_alpha(alpha))
    rows = []
    for m in methods:
        label = METHOD_LABELS.get(m, m)
        rows.append([label, *(cells.get((m, lv.name), MISSING_CELL) for lv in levels)])
        rows.append([f"*{label}, paper*", *(f"*{paper_cell(m, lv.name)}*" for lv in levels)])
    return _table1(levels, rows)


def coverage(expected: Sequence[Unit], runs: Iterable[Run]) -> list[tuple[Unit, int]]:
    """For each expected unit, how many of its ``members`` (level x seed) runs are present."""
    have = {(r.alpha, r.method, r.level, r.seed) for r in runs}
    return [(u, sum((u.alpha, u.method, lv.name, s) in have for lv in u.levels for s in u.seeds)) for u in expected]


BOOTSTRAP_SENTENCE = (
    "The interval is a 95 % two-level percentile bootstrap (10,000 draws, fixed generator seed): the seeds are "
    "drawn with replacement, then each drawn run's training episodes are drawn with replacement, and the mean "
    "over the drawn seeds of each drawn run's success rate is taken; with only 3 seeds, resampling the seeds "
    "alone would give at most 10 distinct means.")


def study_markdown(table: pd.DataFrame, levels: Sequence[Level], expected: Sequence[Unit], runs: Sequence[Run],
                   *, caps: Mapping[str, int], arm_alpha: Any,
                   arm_levels: Sequence[str] | None, diffs: pd.DataFrame | None = None,
                   temps: pd.DataFrame | None = None, title: str = "The study: Table 1 on all nine levels",
                   methods: Sequence[str] = METHODS) -> str:
    """``reports/study/table.md``: the main block (``alpha: auto``; beside the paper where its levels are the
    paper's), the arm's block (and, given ``temps``, each method's rate at the fixed alpha minus its rate at auto;
    none with ``arm_alpha`` None), IST's differences, and what is missing. A study whose units train to a step
    budget (``Unit.steps``) says so, and counts no run short of episodes. The units of ``study.budget`` (another
    number of episodes, whose runs the level stage reads) are not this table's."""
    expected = [u for u in expected if not u.budget]
    seeds = sorted({s for u in expected for s in u.seeds})
    episodes = sorted({u.episodes for u in expected})
    steps = sorted({u.steps for u in expected if u.steps is not None})
    cap_text = ", ".join(f"{METHOD_LABELS.get(m, m)} {caps[m]}" for m in methods if m in caps)
    on_paper = any(lv.name in PAPER_TABLE1["ist"] for lv in levels)
    budget = (f"{'/'.join(f'{n:,}' for n in steps)} env steps a run (each run's rate counts the episodes it finished)"
              if steps else f"{'/'.join(map(str, episodes))} training episodes a run (the paper: {PAPER_EPISODES})")
    parts = [
        f"# {title}",
        "",
        f"Success rate (%) within the training episodes: successful training episodes over all of them, per run, then "
        f"the mean over seeds; in brackets its 95 % interval. Planned: seeds {seeds}, {budget}, episode caps in steps "
        f"{cap_text}. {BOOTSTRAP_SENTENCE} `{MISSING_CELL}`: no run of that cell in the study yet.",
        "",
        "## Temperature auto (transfer.alpha: auto, target entropy −|A|)",
        "",
        (beside_paper_markdown if on_paper else table_markdown)(table, levels, alpha="auto", methods=methods),
    ]
    if arm_alpha is not None:
        arm = format_alpha(arm_alpha)
        parts += [f"## Temperature fixed at {arm} (transfer.alpha: {arm}, the authors' value)", "",
                  table_markdown(table, arm_only(levels, arm_levels), alpha=arm)]
    if temps is not None and arm_alpha is not None:
        parts += [
            f"Each method at {arm} minus itself at auto (temperature.csv), in percentage points, with its 95 % interval "
            f"from the same bootstrap: `{arm} higher` where the interval lies above 0, `{arm} lower` where it lies "
            "below, `cannot tell` where it holds 0.",
            "",
            temperature_markdown(temps, arm_only(levels, arm_levels), arm),
        ]
    if diffs is not None:
        parts += [
            "## IST against each method (differences.csv)",
            "",
            "IST's success rate minus the other method's, in percentage points, with its 95 % interval from the same "
            "bootstrap (each method's seeds and episodes resampled on their own): `IST leads` where the interval lies "
            "above 0, `IST trails` where it lies below, `cannot tell` where it holds 0.",
            "",
            differences_markdown(diffs, levels, alpha="auto", methods=methods),
        ]
    cov = coverage(expected, runs)
    missing = [u.name for u, n in cov if n == 0]
    partial = [f"{u.name} ({n} of {u.members} runs)" for u, n in cov if 0 < n < u.members]
    few: dict[str, set[int]] = {}
    for r in runs if not steps else ():  # under a step budget every run has its own count
        if r.episodes < min(episodes):
            few.setdefault(f"{r.alpha}-{r.method}-{r.level}", set()).add(r.episodes)
    short = [f"{cell} ({'/'.join(map(str, sorted(n)))} episodes)" for cell, n in sorted(few.items())]
    notes = []
    if missing:
        notes.append(f"Units not run yet ({len(missing)} of {len(cov)}), skipped: {', '.join(missing)}.")
    if partial:
        notes.append(f"Units only partly present: {', '.join(partial)}.")
    if short:
        notes.append(f"Runs with fewer training episodes than planned: {', '.join(short)}.")
    if not notes:
        notes.append(f"All {len(cov)} units are present.")
    parts += ["## Coverage", "", *notes, ""]
    return "\n".join(parts)
