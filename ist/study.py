"""The study: Table 1 on all nine levels, with seeds and intervals, beside the paper (Fig. 7, Fig. 8).

The study is the transfer stage run at a larger size, unit by unit, its outputs committed to git.
This module plans it (:func:`units`, :func:`estimate_minutes`), reads what the units wrote
(:func:`load_runs`) and turns it into the study's reports (:func:`study_table`,
:func:`study_markdown`, :func:`flat_metrics`, the figures). Everything here is a pure function
over plain data except the plotting and rendering functions, which write the files they are given.

The grid
--------
* main grid: the four methods (ist, pst, pss, sac) on the nine Table 1 levels (params.yaml
  ``envs``: hch, hca, hcu, three levels each), seeds ``STUDY_SEEDS`` = 0, 1, 2, ``STUDY_EPISODES`` =
  150 training episodes a run, at the default params (``transfer.alpha: auto``);
* the temperature arm: the four methods on the three HCH levels at the authors' fixed
  ``transfer.alpha: 0.5`` (``ARM_ALPHA``), same seeds and episodes.

A *unit* is one method on one family: its 3 levels x 3 seeds (9 runs) train as one population of
the transfer stage, i.e. ``transfer.env=<family>``, ``transfer.methods=[<method>]``,
``transfer.seeds=[0,1,2]``, ``transfer.episodes=150`` (and ``transfer.alpha=0.5`` in the arm).
That is 12 units in the main grid and 4 in the arm; :func:`estimate_minutes` bounds each one's time
(the slowest, PSS with its 1,000-step episodes, about an hour at 400 member-steps/s).

Directory layout (the study runs root, default ``study/runs``)
---------------------------------------------------------------
::

    study/runs/
      alpha-auto/                      the main grid (transfer.alpha: auto)
        <method>/<family>/             one unit, e.g. alpha-auto/ist/hch/ (a DVC output of its own)
          summary.json                 {"method": m, "runs": [the runs' summary rows]}
          <level>/seed<s>/             one run, e.g. hch_d2.2_h0.3/seed0/
            episodes.tsv               episode, step, return, length, success (one row a training episode)
            eval.tsv                   episode, return, length, success (the final policy, deterministic)
            summary.json               method, family, level, seed, geometry, success_rate, eval_success_rate,
                                       mean_return, max_steps, ...
            policy.pt                  optional (Fig. 8 is drawn only where it is present)
      alpha-0.5/                       the temperature arm (transfer.alpha: 0.5): the same below it
        <method>/hch/...

A unit directory holds exactly what ``stages/transfer.py`` writes into ``data/transfer/<method>/``
today. :func:`load_runs` reads every ``seed<s>/summary.json`` below the root whose path holds an
``alpha-<a>`` component (``auto`` or the fixed value as ``%g``); whatever lies between that
component and ``<level>/seed<s>`` is free, so ``alpha-auto/<method>/<level>/seed<s>`` is read as
well. Hidden directories (``.x.partial``, ``.x.old``: an output being swapped in) are skipped.
Nothing is inferred for a run that is not there: a missing unit is reported as missing.

The interval
------------
``success_rate`` of a cell is the paper's: per run, successful training episodes over all of them;
then the mean over the seeds. Its 95 % interval (:func:`bootstrap_ci`) is a two-level
(hierarchical) percentile bootstrap: 10,000 times, draw the seeds with replacement, then within
each drawn run draw its training episodes with replacement, and take the mean over the drawn seeds
of each drawn run's success rate; the interval is the 2.5 and 97.5 percentiles of those means
(generator seeded: the table is reproducible). The seed level carries the spread between runs,
the episode level the finite number of episodes within a run. With 3 seeds a seed-only bootstrap
is very coarse: its resampled means take only 10 distinct values (the multisets of 3 out of 3),
and 3 runs that happen to agree give a zero-width interval however few episodes they had; the
episode level fixes both. It assumes the episodes of a run exchangeable, which they are not
quite (a run improves as it trains), so the interval is a statement about the runs' overall
success rate, not about the final policy.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ist.io import atomic_path, read_json, read_tsv  # noqa: E402
from ist.params import FAMILIES, METHODS, level_name  # noqa: E402
from ist.report import FAMILY_LABELS, METHOD_LABELS, level_label, smooth  # noqa: E402

STUDY_SEEDS: tuple[int, ...] = (0, 1, 2)
STUDY_EPISODES = 150
ARM_ALPHA = 0.5
ARM_FAMILIES: tuple[str, ...] = ("hch",)
N_BOOT = 10_000
CI_LEVEL = 0.95

#: ``reports/study/table.csv``'s columns (DESIGN.md's contract), in this order.
TABLE_COLUMNS = ("method", "family", "level", "alpha", "seeds", "episodes", "success_rate", "ci_low", "ci_high",
                 "mean_return")

#: The transfer stage's throughput (README, ``benchmarks/transfer_throughput.py``, IST, bf16, 2 threads, idle
#: 2-core CPU): member env steps per second, everything included, by population size.
MEASURED_MEMBER_STEPS_PER_S = {3: 372.0, 27: 477.0}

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


# --------------------------------------------------------------------------------------------- the plan


def format_alpha(alpha: Any) -> str:
    """The temperature as the table writes it: ``auto``, or a fixed value as ``%g`` (``0.5``)."""
    if isinstance(alpha, str) and alpha.strip().lower() == "auto":
        return "auto"
    try:
        value = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(f"alpha must be 'auto' or a number, got {alpha!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"a fixed alpha must be a finite number > 0, got {alpha!r}")
    return f"{value:g}"


def alpha_dir(alpha: Any) -> str:
    """The directory of one temperature below the runs root: ``alpha-auto``, ``alpha-0.5``."""
    return f"alpha-{format_alpha(alpha)}"


@dataclass(frozen=True)
class Level:
    """One Table 1 column: its family, its name (``hch_d2.2_h0.3``), its geometry and heading (``d=2.2 h=0.3``)."""

    family: str
    name: str
    geometry: Mapping[str, float]

    @property
    def label(self) -> str:
        return level_label(dict(self.geometry))


def study_levels(params: Mapping[str, Any], families: Sequence[str] = FAMILIES) -> list[Level]:
    """The Table 1 levels of ``families`` from params.yaml ``envs``, in the table's order."""
    return [Level(fam, level_name(fam, geom), dict(geom)) for fam in families for geom in params["envs"][fam]["levels"]]


@dataclass(frozen=True)
class Unit:
    """One study unit: one method on the levels of one family, all seeds, as one transfer population.

    ``name`` (e.g. ``auto-ist-hch``, ``0.5-pss-hch``) is unique in the study; ``path`` is the unit's
    directory relative to the runs root (``alpha-auto/ist/hch``). ``max_steps`` is the method's
    episode cap, ``eval_episodes`` the final policy's evaluation episodes a run, ``evals`` how many
    times they are played (2 for the skill methods: sampled and mean skills; 1 for sac).
    """

    name: str
    method: str
    family: str
    alpha: str
    seeds: tuple[int, ...]
    episodes: int
    levels: tuple[Level, ...]
    max_steps: int
    eval_episodes: int = 5
    evals: int = 1

    @property
    def path(self) -> str:
        return f"{alpha_dir(self.alpha)}/{self.method}/{self.family}"

    @property
    def members(self) -> int:
        """Runs trained together: levels x seeds."""
        return len(self.levels) * len(self.seeds)

    @property
    def transfer_params(self) -> dict[str, Any]:
        """The ``transfer`` params that differ from the defaults in this unit (for ``dvc exp run -S``)."""
        out: dict[str, Any] = {"env": self.family, "methods": [self.method], "seeds": list(self.seeds),
                               "episodes": self.episodes}
        if self.alpha != "auto":
            out["alpha"] = float(self.alpha)
        return out


def episode_cap(tp: Mapping[str, Any], method: str) -> int:
    """A method's episode cap in steps from the ``transfer`` params (``max_steps``: one integer or one per method)."""
    caps = tp["max_steps"]
    return int(caps[method] if isinstance(caps, Mapping) else caps)


def units(params: Mapping[str, Any], *, seeds: Sequence[int] = STUDY_SEEDS, episodes: int = STUDY_EPISODES,
          methods: Sequence[str] = METHODS, families: Sequence[str] = FAMILIES, arm_alpha: float | None = ARM_ALPHA,
          arm_families: Sequence[str] = ARM_FAMILIES) -> list[Unit]:
    """The study's units: ``methods`` x ``families`` at ``alpha: auto``, then the arm at ``arm_alpha``.

    ``params`` is the loaded params.yaml (``envs`` gives the levels; ``transfer.max_steps`` the
    episode caps; ``transfer.eval_episodes`` the evaluation episodes). ``arm_alpha=None`` leaves the
    arm out. Each unit trains ``len(levels) * len(seeds)`` members.
    """
    if len(seeds) < 1 or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct and at least one, got {list(seeds)}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    tp = params["transfer"]
    grid = [("auto", fam) for fam in families]
    if arm_alpha is not None:
        grid += [(format_alpha(arm_alpha), fam) for fam in arm_families]
    out = []
    for alpha, fam in grid:
        for m in methods:
            if m not in METHODS:
                raise ValueError(f"unknown method {m!r}; allowed: {', '.join(METHODS)}")
            out.append(Unit(name=f"{alpha}-{m}-{fam}", method=m, family=fam, alpha=alpha, seeds=tuple(seeds),
                            episodes=int(episodes), levels=tuple(study_levels(params, [fam])),
                            max_steps=episode_cap(tp, m), eval_episodes=int(tp.get("eval_episodes", 5)),
                            evals=1 if m == "sac" else 2))
    return out


def estimate_minutes(unit: Unit, member_steps_per_s: float = MEASURED_MEMBER_STEPS_PER_S[3],
                     overhead_minutes: float = 1.0) -> float:
    """An upper bound of a unit's wall-clock minutes at ``member_steps_per_s``.

    Every training episode is counted at its full cap (success ends episodes early, so real runs
    take less), plus the evaluation episodes (``evals`` x ``eval_episodes`` a run, also at the cap,
    counted at the training rate though they make no updates), plus ``overhead_minutes`` (compiling
    the update: about 35 s cold, 5 s from torch's cache; loading; writing). The default rate is the
    slowest measured end-to-end rate (3 members, idle 2-core CPU); a CPU shared with other busy
    processes is slower.
    """
    if member_steps_per_s <= 0:
        raise ValueError(f"member_steps_per_s must be > 0, got {member_steps_per_s}")
    steps = unit.members * (unit.episodes + unit.evals * unit.eval_episodes) * unit.max_steps
    return steps / member_steps_per_s / 60.0 + overhead_minutes


# --------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True, eq=False)
class Run:
    """One transfer run as the study reads it: its training episodes' success flags and returns."""

    alpha: str
    method: str
    family: str
    level: str
    seed: int
    geometry: Mapping[str, float]
    success: np.ndarray
    returns: np.ndarray
    eval_success_rate: float
    max_steps: int | None
    path: Path
    summary: Mapping[str, Any] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        """The paper's: successful training episodes over all of them."""
        return float(self.success.mean())

    @property
    def mean_return(self) -> float:
        return float(self.returns.mean())

    @property
    def episodes(self) -> int:
        return int(len(self.success))


_SEED_DIR = re.compile(r"seed(\d+)$")


def _alpha_of(rel: Path, summary: Mapping[str, Any]) -> str:
    for part in rel.parts:
        if part.startswith("alpha-"):
            return format_alpha(part[len("alpha-"):])
    if "alpha" in summary:
        return format_alpha(summary["alpha"])
    raise ValueError(f"{rel}: no alpha-<a> directory above the run and no 'alpha' in its summary.json")


def load_runs(root: str | Path) -> list[Run]:
    """Every run below the study runs root (layout: this module's docstring); [] when ``root`` is missing.

    A run is a ``seed<s>/`` directory with ``summary.json`` and ``episodes.tsv``. Its success
    flags and returns are read from ``episodes.tsv``; the summary's ``success_rate`` must agree
    with them (a ValueError otherwise), and two runs of one (alpha, method, level, seed) are an error.
    """
    root = Path(root)
    if not root.exists():
        return []
    runs: list[Run] = []
    seen: dict[tuple, Path] = {}
    for summary_path in sorted(root.rglob("summary.json")):
        run_dir = summary_path.parent
        rel = run_dir.relative_to(root)
        if any(p.startswith(".") for p in rel.parts) or not _SEED_DIR.match(run_dir.name):
            continue
        s = read_json(summary_path)
        episodes_path = run_dir / "episodes.tsv"
        if not episodes_path.exists():
            raise ValueError(f"{run_dir}: summary.json without episodes.tsv")
        rows = read_tsv(episodes_path)
        if not rows:
            raise ValueError(f"{episodes_path}: no training episodes")
        success = np.array([int(float(r["success"])) for r in rows], dtype=np.int64)
        returns = np.array([float(r["return"]) for r in rows], dtype=float)
        if "success_rate" in s and abs(float(s["success_rate"]) - success.mean()) > 1e-9:
            raise ValueError(f"{run_dir}: summary.json success_rate {s['success_rate']} disagrees with "
                             f"episodes.tsv ({success.sum()}/{len(success)})")
        seed = int(s.get("seed", _SEED_DIR.match(run_dir.name).group(1)))
        run = Run(alpha=_alpha_of(rel, s), method=str(s["method"]), family=str(s["family"]), level=str(s["level"]),
                  seed=seed, geometry=dict(s.get("geometry", {})), success=success, returns=returns,
                  eval_success_rate=float(s.get("eval_success_rate", math.nan)),
                  max_steps=int(s["max_steps"]) if "max_steps" in s else None, path=run_dir, summary=s)
        key = (run.alpha, run.method, run.level, run.seed)
        if key in seen:
            raise ValueError(f"two runs of alpha={run.alpha} {run.method} {run.level} seed {run.seed}: "
                             f"{seen[key]} and {run_dir}")
        seen[key] = run_dir
        runs.append(run)
    return runs


# --------------------------------------------------------------------------------------------- the interval


def bootstrap_ci(runs: Sequence[Any], *, level: float = CI_LEVEL, n_boot: int = N_BOOT, seed: int = 0,
                 resample: str = "seeds+episodes") -> tuple[float, float]:
    """Percentile bootstrap interval of the mean over runs of each run's mean (the success rate).

    ``runs``: one entry a seed, each the run's per-episode values (0/1 success flags, or any
    numbers), or a scalar (a run already reduced to its rate: nothing to resample inside it).

    ``resample="seeds+episodes"`` (the study's): ``n_boot`` times, draw len(runs) runs with
    replacement, then within each drawn run draw its episodes with replacement; the statistic is
    the mean over the drawn runs of each one's mean. For 0/1 flags the inner draw is taken in
    closed form (the mean of n flags drawn with replacement from a run with k successes is
    Binomial(n, k/n) / n, exactly), so 10,000 draws cost milliseconds whatever the episode count.
    ``resample="seeds"``: the runs' means only (with 3 seeds only 10 distinct values: coarse).

    Returns the (1 - level)/2 and (1 + level)/2 quantiles; (nan, nan) for no runs. Deterministic
    for a fixed ``seed``.
    """
    if resample not in ("seeds+episodes", "seeds"):
        raise ValueError(f"resample must be 'seeds+episodes' or 'seeds', got {resample!r}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    arrays = [np.atleast_1d(np.asarray(r, dtype=float)) for r in runs]
    if not arrays:
        return (math.nan, math.nan)
    if any(a.size == 0 for a in arrays):
        raise ValueError("bootstrap_ci: a run without episodes")
    rng = np.random.default_rng(seed)
    n_runs = len(arrays)
    means = np.array([a.mean() for a in arrays])
    sizes = np.array([a.size for a in arrays])
    pick = rng.integers(0, n_runs, size=(n_boot, n_runs))
    if resample == "seeds" or (sizes == 1).all():
        draws = means[pick]
    elif all(np.isin(a, (0.0, 1.0)).all() for a in arrays):
        n = sizes[pick]
        draws = rng.binomial(n, means[pick]) / n
    else:
        draws = np.empty((n_boot, n_runs))
        for j, a in enumerate(arrays):
            where = np.flatnonzero(pick.ravel() == j)
            vals = np.empty(where.size)
            chunk = max(1, 2_000_000 // a.size)
            for lo in range(0, where.size, chunk):
                k = min(chunk, where.size - lo)
                vals[lo:lo + k] = a[rng.integers(0, a.size, size=(k, a.size))].mean(axis=1)
            draws.ravel()[where] = vals
    stats = draws.mean(axis=1)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


# --------------------------------------------------------------------------------------------- the table


def _level_key(run: Run) -> tuple:
    fam = FAMILIES.index(run.family) if run.family in FAMILIES else len(FAMILIES)
    return (fam, run.family, tuple(float(run.geometry[k]) for k in sorted(run.geometry)), run.level)


def _alpha_key(alpha: str) -> tuple:
    return (0, 0.0) if alpha == "auto" else (1, float(alpha))


def _method_key(method: str) -> tuple:
    return (METHODS.index(method), method) if method in METHODS else (len(METHODS), method)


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
    cells: dict[tuple, list[Run]] = {}
    for r in runs:
        cells.setdefault((r.alpha, r.method, r.level), []).append(r)
    rows = []
    for (alpha, method, lvl), rs in cells.items():
        rs = sorted(rs, key=lambda r: r.seed)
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


def flat_metrics(table: pd.DataFrame) -> dict[str, float]:
    """Flat DVC metrics of the table: ``<alpha>.<method>.<level>.<key>`` (e.g. ``auto.ist.hch_d2.2_h0.3.success_rate``).

    Keys: success_rate, ci_low, ci_high, mean_return, seeds, episodes.
    """
    out: dict[str, float] = {}
    for row in table.itertuples(index=False):
        for key in ("success_rate", "ci_low", "ci_high", "mean_return", "seeds", "episodes"):
            v = getattr(row, key)
            out[f"{row.alpha}.{row.method}.{row.level}.{key}"] = int(v) if key in ("seeds", "episodes") else float(v)
    return dict(sorted(out.items()))


def cell_text(rate: float, lo: float, hi: float) -> str:
    """A table cell in %: ``12.3 [8.0, 17.1]``."""
    return f"{100 * rate:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _header(levels: Sequence[Level]) -> list[str]:
    fams = [FAMILY_LABELS.get(lv.family, lv.family) for lv in levels]
    head1 = "| Environment | " + " | ".join(f if i == 0 or fams[i - 1] != f else "" for i, f in enumerate(fams)) + " |"
    head2 = "| | " + " | ".join(lv.label for lv in levels) + " |"
    return [head1, "|---|" + "---|" * len(levels), head2]


def _cells(table: pd.DataFrame, alpha: str) -> dict[tuple[str, str], str]:
    sub = table[table["alpha"] == alpha] if len(table) else table
    return {(r.method, r.level): cell_text(r.success_rate, r.ci_low, r.ci_high) for r in sub.itertuples(index=False)}


MISSING_CELL = "not run"


def table_markdown(table: pd.DataFrame, levels: Sequence[Level], *, alpha: str = "auto",
                   methods: Sequence[str] = METHODS) -> str:
    """One block of Table 1's layout: methods as rows, family/level columns, ``rate [low, high]`` in %.

    Cells of ``table`` (:func:`study_table`) at temperature ``alpha``; a cell without runs reads
    ``not run`` (never a number).
    """
    cells = _cells(table, format_alpha(alpha))
    rows = [f"| {METHOD_LABELS.get(m, m)} | " + " | ".join(cells.get((m, lv.name), MISSING_CELL) for lv in levels) + " |"
            for m in methods]
    return "\n".join(_header(levels) + rows) + "\n"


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
        rows.append(f"| {label} | " + " | ".join(cells.get((m, lv.name), MISSING_CELL) for lv in levels) + " |")
        rows.append(f"| *{label}, paper* | " + " | ".join(f"*{paper_cell(m, lv.name)}*" for lv in levels) + " |")
    return "\n".join(_header(levels) + rows) + "\n"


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
                   *, caps: Mapping[str, int], arm_alpha: Any = ARM_ALPHA,
                   arm_families: Sequence[str] = ARM_FAMILIES) -> str:
    """``reports/study/table.md``: the main block (``alpha: auto``), the arm's block, and what is missing."""
    seeds = sorted({s for u in expected for s in u.seeds})
    episodes = sorted({u.episodes for u in expected})
    cap_text = ", ".join(f"{METHOD_LABELS.get(m, m)} {caps[m]}" for m in METHODS if m in caps)
    arm = format_alpha(arm_alpha)
    parts = [
        "# The study: Table 1 on all nine levels",
        "",
        f"Success rate (%) within the training episodes: successful training episodes over all of them, per run, then "
        f"the mean over seeds; in brackets its 95 % interval. Planned: seeds {seeds}, "
        f"{'/'.join(map(str, episodes))} training episodes a run (the paper: {PAPER_EPISODES}), episode caps in steps "
        f"{cap_text}. {BOOTSTRAP_SENTENCE} `{MISSING_CELL}`: no run of that cell in the study yet.",
        "",
        "## Temperature auto (transfer.alpha: auto, target entropy −|A|)",
        "",
        beside_paper_markdown(table, levels, alpha="auto"),
        f"## Temperature fixed at {arm} (transfer.alpha: {arm}, the authors' value)",
        "",
        table_markdown(table, [lv for lv in levels if lv.family in arm_families], alpha=arm),
    ]
    cov = coverage(expected, runs)
    missing = [u.name for u, n in cov if n == 0]
    partial = [f"{u.name} ({n} of {u.members} runs)" for u, n in cov if 0 < n < u.members]
    few: dict[str, set[int]] = {}
    for r in runs:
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


# --------------------------------------------------------------------------------------------- figures


def _save(fig, path: str | Path) -> Path:
    try:
        return atomic_path(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"), suffix=Path(path).suffix)
    finally:
        plt.close(fig)


def _band_panels(series: Mapping[str, Mapping[str, list[np.ndarray]]], levels: Sequence[Level], path: str | Path,
                 title: str, ylabel: str, window: int, ylim: tuple[float, float] | None = None) -> Path:
    """Panels (one a level) of one line a method: the mean over seeds of the smoothed curves, band = ± s.e.

    One legend for the figure (a per-axes legend at ``loc="best"`` costs seconds of layout search).
    """
    fig, axes = plt.subplots(1, len(levels), figsize=(4.6 * len(levels), 3.4), squeeze=False)
    handles: dict[str, Any] = {}
    colors = {m: f"C{i}" for i, m in enumerate(sorted(series, key=_method_key))}
    for ax, lv in zip(axes[0], levels):
        n_seeds = []
        for method in sorted(series, key=_method_key):
            curves = [smooth(c, window) for c in series[method].get(lv.name, []) if len(c)]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            stack = np.stack([c[:n] for c in curves])
            x = np.arange(1, n + 1)
            mean = stack.mean(0)
            line, = ax.plot(x, mean, color=colors[method], lw=1.3)
            if len(curves) > 1:
                se = stack.std(0, ddof=1) / np.sqrt(len(curves))
                ax.fill_between(x, mean - se, mean + se, color=colors[method], alpha=0.2, lw=0)
            handles.setdefault(METHOD_LABELS.get(method, method), line)
            n_seeds.append(len(curves))
        seeds = "" if not n_seeds else (f", {n_seeds[0]} seeds" if len(set(n_seeds)) == 1
                                        else f", {min(n_seeds)}-{max(n_seeds)} seeds")
        ax.set(xlabel="training episode", ylabel=ylabel,
               title=f"{FAMILY_LABELS.get(lv.family, lv.family)} {lv.label}{seeds}")
        if ylim is not None:
            ax.set_ylim(*ylim)
        if not n_seeds:
            ax.text(0.5, 0.5, "not run", ha="center", va="center", transform=ax.transAxes, color="gray")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    return _save(fig, path)


def _by_method_level(runs: Iterable[Run], alpha: str, attr: str) -> dict[str, dict[str, list[np.ndarray]]]:
    out: dict[str, dict[str, list[np.ndarray]]] = {}
    for r in sorted(runs, key=lambda r: r.seed):
        if r.alpha == alpha:
            out.setdefault(r.method, {}).setdefault(r.level, []).append(np.asarray(getattr(r, attr), dtype=float))
    return out


def plot_returns(runs: Iterable[Run], levels: Sequence[Level], path: str | Path, *, alpha: str = "auto",
                 window: int = 10) -> Path:
    """Fig. 7 for one family: return per training episode (trailing mean over ``window``), mean over seeds ± s.e."""
    fam = FAMILY_LABELS.get(levels[0].family, levels[0].family) if levels else ""
    return _band_panels(_by_method_level(runs, format_alpha(alpha), "returns"), levels, path,
                        f"{fam}, alpha {format_alpha(alpha)}: return per training episode "
                        f"(trailing mean of {window}; line = mean over seeds, band = ± standard error)",
                        "return", window)


def plot_success(runs: Iterable[Run], levels: Sequence[Level], path: str | Path, *, alpha: str = "auto",
                 window: int = 20) -> Path:
    """Success rate over training for one family: trailing ``window``-episode success rate, mean over seeds ± s.e."""
    fam = FAMILY_LABELS.get(levels[0].family, levels[0].family) if levels else ""
    return _band_panels(_by_method_level(runs, format_alpha(alpha), "success"), levels, path,
                        f"{fam}, alpha {format_alpha(alpha)}: success rate over training "
                        f"(trailing {window} episodes; line = mean over seeds, band = ± standard error)",
                        "success rate", window, ylim=(-0.03, 1.03))


def figure_files(alpha: str, family: str) -> tuple[str, str]:
    """The names of one temperature's and family's figures: ``return_<alpha>_<family>.png``, ``success_...``."""
    a = format_alpha(alpha)
    return f"return_{a}_{family}.png", f"success_{a}_{family}.png"


def render_ist_frames(runs: Sequence[Run], params: Mapping[str, Any], out_dir: str | Path, *,
                      skills_dir: str | Path = "data/skills", collect_npz: str | Path = "data/collect/data.npz",
                      alpha: str = "auto", which: str = "last", n_frames: int = 6) -> list[str]:
    """Fig. 8: frames of the final IST policy on each family (``ist_<level>.png`` strip and ``.gif``).

    For each family, the IST run of the lowest seed at ``alpha`` on its hardest level
    (``which="last"``, the family's last level) or on every level (``"all"``), rendered as
    ``stages/tables.py`` does (deterministic policy, skills sampled). Needs the run's
    ``policy.pt``, the distilled skills (``skills_dir``) and the key states (``collect_npz``);
    whatever is missing is skipped. Returns one line a level: what was written, or why not.
    """
    if which not in ("last", "all"):
        raise ValueError(f"which must be 'last' or 'all', got {which!r}")
    alpha = format_alpha(alpha)
    ist_runs: dict[str, list[Run]] = {}
    for r in runs:
        if r.method == "ist" and r.alpha == alpha:
            ist_runs.setdefault(r.level, []).append(r)
    notes: dict[str, str] = {}  # by level, in Table 1's order
    todo: list[tuple[Run, Path]] = []
    for fam in FAMILIES:
        fam_levels = study_levels(params, [fam])
        for lv in (fam_levels[-1:] if which == "last" else fam_levels):
            rs = sorted(ist_runs.get(lv.name, []), key=lambda r: r.seed)
            policy = rs[0].path / "policy.pt" if rs else None
            notes[lv.name] = "to do"
            if policy is None:
                notes[lv.name] = f"{lv.name}: skipped, no IST run at alpha {alpha}"
            elif not policy.exists():
                notes[lv.name] = f"{lv.name}: skipped, {policy} is missing"
            else:
                todo.append((rs[0], policy))
    if todo and not (Path(skills_dir, "skills.pt").exists() and Path(collect_npz).exists()):
        for r, _ in todo:
            notes[r.level] = (f"{r.level}: skipped, the skills ({skills_dir}/skills.pt) or key states ({collect_npz}) "
                              "are missing")
        todo = []
    if todo:
        from ist import transfer
        from ist.render import render_frames, save_gif, save_strip

        tp = params["transfer"]
        inputs = transfer.source_state_bound(collect_npz, tp["input_clip"])
        out_dir = Path(out_dir)
        for r, policy in todo:
            agent, _ = transfer.load_policy(policy)
            cap = r.max_steps or episode_cap(tp, "ist")
            # the policy as trained and evaluated: deterministic, its skills sampled (as stages/tables.py draws it)
            env = transfer.make_method_env("ist", r.family, dict(r.geometry), cap, inputs=inputs,
                                           skills_dir=skills_dir, skill_obs=tp["skill_obs"],
                                           render_mode="rgb_array", width=320, height=240)
            frames = render_frames(env, policy=lambda o, a=agent: a.act(o, deterministic=True), steps=cap, every=4)
            save_gif(frames, out_dir / f"ist_{r.level}.gif", fps=5)
            save_strip(frames, out_dir / f"ist_{r.level}.png", n=n_frames)
            notes[r.level] = f"{r.level}: ist_{r.level}.png, ist_{r.level}.gif (seed {r.seed})"
    return list(notes.values())

