"""The study's plan: its levels, its units (one method on one family, all seeds) and their time bounds.

The grid, the units and the directory layout are described in :mod:`ist.study`. Everything here is
a pure function of a study's loaded params file (``study/params.yaml``: :class:`ist.study.studies.Study`);
``ist study train`` (:mod:`ist.study.train`) trains a unit from it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from ist.params import ALL_METHODS, FAMILIES, METHODS, ParamError, level_name, run_steps
from ist.report import level_label

#: member env steps per second of a unit training at 1 thread beside another unit (fp32, everything
#: included), measured on the study's 2-core Sapphire Rapids Xeon with AMX: 111 for 9 members, 112 for 3
#: (benchmarks/transfer_throughput.py); about half of it on a CPU without AMX.
MEASURED_MEMBER_STEPS_PER_S = 100.0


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


def budget_dir(episodes: int) -> str:
    """The directory below a study's runs root of its units at another number of episodes (``study.budget``)."""
    return f"episodes-{int(episodes)}"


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
    """The Table 1 levels of ``families`` from the params' ``envs``, in the table's order (a family the envs lack
    has none: a study may hold one family only)."""
    return [Level(fam, level_name(fam, geom), dict(geom)) for fam in families if fam in params["envs"]
            for geom in params["envs"][fam]["levels"]]


@dataclass(frozen=True)
class Unit:
    """One study unit: one method on the levels of one family (in the arm: its arm levels), all seeds.

    It trains as the transfer stage would with :attr:`transfer_params` in place: one population of
    all its runs (levels x seeds, ``transfer.shards: 1``) with ``threads`` torch threads. One
    population of 9 rather than one of 3 a level: a population step's fixed costs (the Python loop,
    the compiled update's launch) are shared by more members (README: 2x the member-steps per second).
    A method in ``study.by_level`` trains one population a level instead (``shards`` = the levels),
    one after another, each level written when done, so a unit longer than a session resumes from
    the levels in git on a fresh checkout (a checkpoint only survives where the work tree is kept).

    A unit of ``study.slab`` is named ``slab-auto-<method>-hca`` and lies in ``alpha-auto/<method>/hca-slab/``:
    its levels are the named HCA levels laid out as the authors' slab (``hca_u8_slab``).

    ``name`` (e.g. ``auto-ist-hch``, ``0.5-pss-hch``) is unique in the study; ``path`` is the unit's
    directory relative to the runs root (``alpha-auto/ist/hch``). A unit of ``study.budget`` (another
    number of episodes: the paper's 1,000) is named ``<episodes>ep-auto-<method>-<family>`` and lies
    below ``episodes-<episodes>/`` (``episodes-1000/alpha-auto/ist_published/hcu``), apart from the grid's
    runs of the same levels and seeds. ``max_steps`` is the method's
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
    threads: int = 1
    shards: int = 1
    budget: bool = False  # a unit of study.budget (its own episodes), below episodes-<n>/
    layout: str | None = None  # study.slab's units: the HCA layout their levels have (their directory's suffix)
    steps: int | None = None  # study.steps: each run's env-step budget beside its episodes (None: episodes alone)

    @property
    def path(self) -> str:
        prefix = f"{budget_dir(self.episodes)}/" if self.budget else ""
        suffix = f"-{self.layout}" if self.layout else ""
        return f"{prefix}{alpha_dir(self.alpha)}/{self.method}/{self.family}{suffix}"

    @property
    def members(self) -> int:
        """Runs trained together: levels x seeds."""
        return len(self.levels) * len(self.seeds)

    @property
    def transfer_params(self) -> dict[str, Any]:
        """The ``transfer`` params that differ from the defaults in this unit (for ``dvc exp run -S``)."""
        out: dict[str, Any] = {"env": self.family, "methods": [self.method], "seeds": list(self.seeds),
                               "episodes": self.episodes, "shards": self.shards, "threads": self.threads}
        if self.alpha != "auto":
            out["alpha"] = float(self.alpha)
        if self.steps is not None:
            out["steps"] = self.steps
        return out

    @property
    def run_steps(self) -> int:
        """The most env steps one of its runs trains: every episode at its cap, or ``steps`` where fewer."""
        return run_steps(self.episodes, self.max_steps, self.steps)


def episode_cap(tp: Mapping[str, Any], method: str) -> int:
    """A method's episode cap in steps from the ``transfer`` params (``max_steps``: one integer or one per method)."""
    caps = tp["max_steps"]
    return int(caps[method] if isinstance(caps, Mapping) else caps)


def units(params: Mapping[str, Any], *, seeds: Sequence[int] | None = None, episodes: int | None = None,
          methods: Sequence[str] | None = None, families: Sequence[str] = FAMILIES,
          arm_alpha: float | None | str = "study", arm_levels: Sequence[str] | None = None,
          threads: int | None = None) -> list[Unit]:
    """The study's units: ``methods`` x ``families`` at ``alpha: auto``, then the arm at ``arm_alpha``,
    then the units of ``study.budget``.

    ``params`` is the study's loaded params file (``envs`` gives the levels; ``transfer.max_steps`` the
    episode caps; ``transfer.eval_episodes`` the evaluation episodes; ``study`` the seeds, episodes,
    methods, arm, threads and the methods trained a level at a time, ``by_level``, where the keywords
    leave them unset). ``arm_alpha=None`` leaves the arm out. The arm's units are one a method and family
    that has a level in ``arm_levels`` (names as :func:`ist.params.level_name` writes them), on those
    levels only; so are the budget's (``study.budget``: its methods on its levels at its episodes, one
    population a unit). Each unit trains ``len(levels) * len(seeds)`` members.
    """
    if "study" not in params:
        raise ParamError("these params have no study group (study.seeds, study.episodes, ...): a study's own "
                         "params file holds it (study/params.yaml, ist.params.load_study)")
    st = params["study"]
    seeds = list(st["seeds"] if seeds is None else seeds)
    episodes = int(st["episodes"] if episodes is None else episodes)
    methods = list(st.get("methods", METHODS) if methods is None else methods)
    arm_alpha = st["arm_alpha"] if arm_alpha == "study" else arm_alpha
    arm_levels = list((st["arm_levels"] or []) if arm_levels is None else arm_levels)
    threads = int(st["threads"] if threads is None else threads)
    by_level = set(st["by_level"])
    if len(seeds) < 1 or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct and at least one, got {list(seeds)}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    tp = params["transfer"]
    known = study_levels(params)

    def pick(key: str, names: Sequence[str]) -> list[tuple[Level, ...]]:
        unknown = [n for n in names if n not in {lv.name for lv in known}]
        if unknown:
            raise ParamError(f"{key}: unknown level {unknown[0]!r}; allowed: {', '.join(lv.name for lv in known)}")
        return [tuple(lv for lv in known if lv.family == fam and lv.name in names) for fam in FAMILIES]

    # (alpha, levels, methods, episodes, budget, layout) a unit's group; layout None: the levels as envs gives them
    grid = [("auto", tuple(study_levels(params, [fam])), methods, episodes, False, None) for fam in families]
    if arm_alpha is not None:
        grid += [(format_alpha(arm_alpha), lv, methods, episodes, False, None)
                 for lv in pick("study.arm_levels", arm_levels)]
    for group in st.get("budget") or []:
        grid += [("auto", lv, group["methods"], group["episodes"], True, None)
                 for lv in pick("study.budget.levels", group["levels"])]
    slab = st.get("slab")
    if slab:
        (hca,) = [lv for lv in pick("study.slab.levels", slab["levels"]) if lv]
        levels = tuple(Level(lv.family, level_name(lv.family, {**lv.geometry, "layout": "slab"}),
                             {**lv.geometry, "layout": "slab"}) for lv in hca)
        grid.append(("auto", levels, slab["methods"], episodes, False, "slab"))
    out = []
    for alpha, levels, group_methods, n_episodes, is_budget, layout in grid:
        if not levels:  # a family with no arm (or budget) level
            continue
        fam = levels[0].family
        for m in group_methods:
            if m not in ALL_METHODS:
                raise ValueError(f"unknown method {m!r}; allowed: {', '.join(ALL_METHODS)}")
            name = f"{n_episodes}ep-{alpha}-{m}-{fam}" if is_budget else f"{alpha}-{m}-{fam}"
            out.append(Unit(name=f"{layout}-{name}" if layout else name, method=m, family=fam, alpha=alpha,
                            seeds=tuple(seeds), episodes=n_episodes, levels=levels,
                            max_steps=episode_cap(tp, m), eval_episodes=int(tp.get("eval_episodes", 5)),
                            evals=1 if m == "sac" else 2, threads=threads,
                            shards=len(levels) if m in by_level and not is_budget and not layout else 1,
                            budget=is_budget, layout=layout, steps=st.get("steps")))
    return out


def unit_params(params: Mapping[str, Any], unit: Unit) -> dict[str, Any]:
    """The whole params a unit trains at: ``params`` with :attr:`Unit.transfer_params` in place, validated
    (the study's params file's schema, :data:`ist.params.STUDY_SCHEMA`)."""
    from ist.params import STUDY_SCHEMA, validate

    out = copy.deepcopy(dict(params))
    out["transfer"] = {**out["transfer"], **unit.transfer_params}
    # the unit's levels of its family (all of them, or the arm's): transfer.env trains every level of envs
    out["envs"][unit.family] = {**out["envs"][unit.family], "levels": [dict(lv.geometry) for lv in unit.levels]}
    return validate(out, STUDY_SCHEMA, what=f"{unit.name}'s params")


def find_unit(params: Mapping[str, Any], name: str) -> Unit:
    """The unit called ``name`` (``auto-ist-hch``); a ParamError lists the allowed names."""
    known = units(params)
    for u in known:
        if u.name == name:
            return u
    raise ParamError(f"unknown study unit {name!r}; allowed: {', '.join(u.name for u in known)}")


def estimate_minutes(unit: Unit, member_steps_per_s: float = MEASURED_MEMBER_STEPS_PER_S,
                     overhead_minutes: float = 1.0) -> float:
    """An upper bound of a unit's wall-clock minutes at ``member_steps_per_s``.

    Every training episode is counted at its full cap (success ends episodes early, so real runs
    take less), or the run's ``steps`` budget where that is less, plus the evaluation episodes
    (``evals`` x ``eval_episodes`` a run, also at the cap, counted at the training rate though they
    make no updates), plus ``overhead_minutes`` (compiling
    the update: about 35 s cold, 5 s from torch's cache; loading; writing). The default rate is a unit's
    at 1 thread beside another unit on the study's AMX CPU; a CPU without AMX is about 2x slower.
    """
    if member_steps_per_s <= 0:
        raise ValueError(f"member_steps_per_s must be > 0, got {member_steps_per_s}")
    steps = unit.members * (unit.run_steps + unit.evals * unit.eval_episodes * unit.max_steps)
    return steps / member_steps_per_s / 60.0 + overhead_minutes
