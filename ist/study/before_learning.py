"""Before learning: the untrained policies' rates against the paper's cells (stage untrained of study/dvc.yaml).

:mod:`ist.study.untrained` plays the untrained policies; here its rows are pooled over their seeds
(:func:`pooled`), :func:`prelearning_episodes` reads how many episodes a committed run began before
``learning_starts``, :func:`paper_cells` sets each paper cell's allowed failures against them, and
:func:`markdown` writes both tables. Nothing here plays an episode.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ist.study.untrained import RANDOM, RANDOM_CAP_METHOD

COLUMNS = ("policy", "family", "level", "episodes", "success_rate")


def pooled(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row a (policy, level), its seeds' episodes pooled: the csv's :data:`COLUMNS`, in the rows' order."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:
        o = out.setdefault((r["policy"], r["level"]), {"policy": r["policy"], "family": r["family"],
                                                       "level": r["level"], "episodes": 0, "successes": 0})
        o["episodes"] += r["episodes"]
        o["successes"] += r["successes"]
    return [{k: o[k] for k in COLUMNS[:-1]} | {"success_rate": o["successes"] / o["episodes"]} for o in out.values()]


# ----------------------------------------------------------------------------- before learning


def prelearning_episodes(steps: Sequence[int], learning_starts: int) -> int:
    """How many of a run's episodes began before step ``learning_starts``, from its episodes' end steps
    (episodes.tsv's ``step``, in order): episode ``e`` begins where episode ``e - 1`` ended (the first at 0)."""
    begins = [0, *[int(s) for s in steps[:-1]]]
    return sum(b < learning_starts for b in begins[:len(steps)]) if steps else 0


def committed_prelearning(roots: Sequence[str | Path], learning_starts: int) -> dict[tuple[str, str], list[int]]:
    """:func:`prelearning_episodes` of every committed run below ``roots`` (study runs roots), by (method, level)."""
    from ist.io import read_json, read_tsv

    out: dict[tuple[str, str], list[int]] = {}
    for root in roots:
        for summary in sorted(Path(root).rglob("seed*/summary.json")):
            s = read_json(summary)
            steps = [int(r["step"]) for r in read_tsv(summary.parent / "episodes.tsv")]
            out.setdefault((s["method"], s["level"]), []).append(prelearning_episodes(steps, learning_starts))
    return out


def upper_bound(successes: int, n: int, level: float = 0.95) -> float:
    """The one-sided ``level`` Clopper-Pearson upper bound of a success probability seen ``successes`` in ``n``."""
    from scipy.stats import beta

    return 1.0 if successes >= n else float(beta.ppf(level, successes + 1, n - successes))


def tail(p: float, n: int, k: int) -> float:
    """P(at least ``k`` successes in ``n`` independent episodes of success probability ``p``)."""
    return float(sum(math.comb(n, j) * p ** j * (1 - p) ** (n - j) for j in range(max(k, 0), n + 1))) if k > 0 else 1.0


#: the untrained policies whose rates stand for a paper method's first episodes: the paper's IST composed the
#: authors' skills (ist_published composes their published ones; ist ours), PST and PSS the authors' skills
PAPER_STANDINS = {"ist": ("ist_published", "ist"), "pst": ("pst",), "pss": ("pss",), "sac": ("sac",)}


def paper_cells(pre: Mapping[tuple[str, str], Sequence[int]], rates: Sequence[Mapping[str, Any]],
                levels: Sequence[str], paper_episodes: int | None = None) -> list[dict[str, Any]]:
    """One row a paper Table 1 cell: its rate ('—' = 0 %), the failures it allows in ``paper_episodes``, the
    episodes the committed runs of its method on its level began before learning (``pre``: min and max),
    whether it needs success before learning (allowed failures < the fewest such episodes), and, for each
    stand-in untrained policy (:data:`PAPER_STANDINS`; ``rates``: :func:`pooled` rows), the chance of the
    successes it needs there (at the measured rate, and at its 95 % upper bound)."""
    from ist.study.tables import PAPER_EPISODES, PAPER_TABLE1

    n_paper = PAPER_EPISODES if paper_episodes is None else int(paper_episodes)
    by = {(r["policy"], r["level"]): r for r in rates}
    out = []
    for method, cells in PAPER_TABLE1.items():
        for lv in levels:
            rate = (cells.get(lv) or 0.0) / 100.0
            allowed = round(n_paper * (1 - rate))
            counts = list(pre.get((method, lv), []))
            fewest = min(counts) if counts else None
            row = {"method": method, "level": lv, "paper_rate": cells.get(lv), "allowed_failures": allowed,
                   "prelearning_min": fewest, "prelearning_max": max(counts) if counts else None, "runs": len(counts),
                   "needs_success": fewest is not None and allowed < fewest, "standins": []}
            for pol in PAPER_STANDINS[method]:
                r = by.get((pol, lv))
                if r is None:
                    continue
                k = round(r["success_rate"] * r["episodes"])
                need = (fewest or 0) - allowed
                row["standins"].append({"policy": pol, "successes": k, "episodes": r["episodes"],
                                        "rate": r["success_rate"], "upper": upper_bound(k, r["episodes"]),
                                        "chance": tail(r["success_rate"], fewest or 0, need),
                                        "chance_upper": tail(upper_bound(k, r["episodes"]), fewest or 0, need)})
            out.append(row)
    return out


# ----------------------------------------------------------------------------- markdown


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def markdown(rows: Sequence[Mapping[str, Any]], cells: Sequence[Mapping[str, Any]], labels: Mapping[str, str],
             learning_starts: int, caps: Mapping[str, int]) -> str:
    """The two tables: the untrained success rates (pooled, each seed's in brackets), then the paper's cells
    that need success before learning, with the chance of it."""
    from ist.markdown import markdown_table

    levels = list(dict.fromkeys(r["level"] for r in rows))
    pool = {(r["policy"], r["level"]): r for r in pooled(rows)}
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    body = []
    for pol in policies:
        line = [pol]
        for lv in levels:
            seeds = [r for r in rows if r["policy"] == pol and r["level"] == lv]
            cell = _pct(pool[pol, lv]["success_rate"])
            if len(seeds) > 1:
                cell += " (" + ", ".join(f"{100 * r['successes'] / r['episodes']:.0f}" for r in seeds) + ")"
            line.append(cell)
        body.append(line)
    n_ep = {r["episodes"] for r in rows if r["policy"] != RANDOM}
    out = [f"**Success before learning** (ist.study.untrained): each policy's success rate on each Table 1 level, "
           f"its seeds' episodes pooled ({', '.join(str(n) for n in sorted(n_ep))} episodes a seed; each seed's "
           f"rate in % in brackets, seeds {', '.join(str(r['seed']) for r in rows if r['seed'] is not None and r['level'] == levels[0] and r['policy'] == policies[0])}). "
           f"A method plays as its run's episode 0 with learning off: uniform actions in its policy's output space "
           f"through its skills for the first {learning_starts} steps (transfer.learning_starts: the training loop's "
           f"warm-up), then samples of its initial networks, at its cap ({', '.join(f'{m} {c}' for m, c in caps.items())}). "
           f"`ist_published`, `bias`, `pst`, `pss` on the authors' skills (study/authors), `ist` on ours (study), "
           f"`random`: uniform actions in the env's action space at the {RANDOM_CAP_METHOD} cap, from seed 0's reset "
           f"seeds.", "",
           markdown_table(["policy", *[labels.get(lv, lv) for lv in levels]], body), ""]
    crow = []
    for c in cells:
        stand = "; ".join(f"{s['policy']} {s['successes']}/{s['episodes']}: {100 * s['chance']:.2g} % "
                          f"(<= {100 * s['chance_upper']:.2g} %)" for s in c["standins"]) if c["needs_success"] else ""
        pre = "" if c["prelearning_min"] is None else (
            f"{c['prelearning_min']}" if c["prelearning_min"] == c["prelearning_max"]
            else f"{c['prelearning_min']}-{c['prelearning_max']}")
        crow.append([c["method"], labels.get(c["level"], c["level"]),
                     "—" if c["paper_rate"] is None else f"{c['paper_rate']:.1f}", c["allowed_failures"],
                     f"{pre} ({c['runs']} runs)", "yes" if c["needs_success"] else "no", stand])
    need = [c for c in cells if c["needs_success"]]
    out += [f"**The paper's cells against the episodes begun before learning.** A 1,000-episode rate allows "
            f"round(1000 (1 - rate)) failures ('—' = 0 %); a run begins an episode before step {learning_starts} "
            f"at step 0 and again only after an episode that ended before it (episodes end early only at "
            f"success; every cap is above {learning_starts}): the committed runs' episodes.tsv give the counts "
            f"(fewest-most over the runs of the method on the level, both studies). A cell whose allowed failures "
            f"are fewer than the fewest needs success in an episode begun before learning: "
            f"{len(need)} of {len(cells)} cells. The chance is that of the successes it needs there at the "
            f"untrained rate (at its one-sided 95 % upper bound in brackets).", "",
            markdown_table(["method", "level", "paper %", "allowed failures", "episodes before learning",
                            "needs success before learning", "chance (untrained policy)"], crow)]
    return "\n".join(out)
