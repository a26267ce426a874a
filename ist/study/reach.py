"""How far each final policy gets: where a method never succeeds, does it stall at the obstacle or short of it?

A run's success rate says only whether it crossed the line. This rolls out each run's final policy
(``policy.pt``) for one episode as it is evaluated (deterministic actions, the skills' actions
sampled: stages/tables.py), on the study's skills and key states' bound (ist.study.inputs), and
records the torso's largest x and largest rise (its height above its start, 0.7 m on HalfCheetah, from
``qpos[1]``: what HCA's success rule reads) and the share of its steps spent flipped (torso pitch outside ist.envs'
``PITCH_RANGE``: a flipped cheetah past the line does not succeed), beside where the
level's obstacle begins and where success lies, in metres. The episode lasts the run's cap and
stops at success, as in training.

The episode is ist.study.replay's: at the torch thread count its run trained at, since another count
grows its rounding into another episode (PST's HCU h=0.25 seed 2 crosses the line at 1 thread, its
units' count, and stops at 1.3 m at 2 on a 2-core EPYC).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ist.markdown import markdown_table
from ist.methods import label
from ist.study.load import Run
from ist.study.studies import FIRST, Study

COLUMNS = ("method", "alpha", "family", "level", "seed", "success", "final_x", "max_x", "max_rise", "flipped",
           "steps", "obstacle_x", "goal")


def obstacle(family: str, geometry: Mapping[str, float]) -> tuple[float, str]:
    """Where the level's obstacle begins (x, m: the hurdle's near face, the ramp's foot, the first step)
    and its success rule, in words, from ist.envs' geometry."""
    from ist import envs

    if family == "hch":
        return envs.hurdle_x(geometry["d"]) - envs.HURDLE_THICKNESS / 2, f"x > {geometry['d']:g}"
    if family == "hca":
        layout = str(geometry.get("layout", "ramp"))
        return envs.hca_foot_x(geometry["u"], layout), \
            f"rise ≥ {envs.HCA_SUCCESS_RISE:g}, about x {envs.hca_success_x(geometry['u'], layout):.1f}"
    if family == "hcu":
        return envs.STEPS_START_X, f"x > {envs.HCU_SUCCESS_X:g}"
    raise ValueError(f"family must be one of hch, hca, hcu, got {family!r}")


def policy_reach(run: Run, params: Mapping[str, Any], *, inputs_dir: str | Path = "study/inputs",
                 diayn_dir: str | Path | None = None, seed: int = 0) -> dict[str, Any]:
    """One episode of ``run``'s final policy: a row of :data:`COLUMNS` (x and rise in metres).

    ``params``: the study's; the skills are the study's (``inputs_dir``, its primitive skills in
    ``inputs_dir``/diayn unless ``diayn_dir`` says otherwise)."""
    from ist.bodies import DEFAULT_BODY, get_body
    from ist.study.replay import final_policy_steps

    body = get_body(params.get("body", DEFAULT_BODY))
    low, high = body.pitch_range
    xs, rises, success, flipped = [], [], False, 0
    for data, info in final_policy_steps(run, params, inputs_dir=inputs_dir, diayn_dir=diayn_dir, seed=seed):
        xs.append(float(data.qpos[0]))
        rises.append(body.rise(float(data.qpos[1])))
        if info is not None:  # a step (the reset's state counts for x and rise only)
            flipped += not low < float(data.qpos[2]) < high
            success = success or bool(info["success"])
    steps = len(xs) - 1
    obstacle_x, goal = obstacle(run.family, run.geometry)
    return {"method": run.method, "alpha": run.alpha, "family": run.family, "level": run.level, "seed": run.seed,
            "success": success, "final_x": xs[-1], "max_x": max(xs), "max_rise": max(rises), "flipped": flipped / steps, "steps": steps,
            "obstacle_x": obstacle_x, "goal": goal}


def reach_rows(runs: Iterable[Run], params: Mapping[str, Any], *, inputs_dir: str | Path = "study/inputs",
               families: Sequence[str] | None = None, progress=None) -> list[dict[str, Any]]:
    """:func:`policy_reach` of every run with a ``policy.pt`` (of ``families``, if given), in the runs' order."""
    todo = [r for r in runs if (families is None or r.family in families) and (r.path / "policy.pt").exists()]
    rows = []
    for i, r in enumerate(todo):
        rows.append(policy_reach(r, params, inputs_dir=inputs_dir))
        if progress:
            progress(f"[{i + 1}/{len(todo)}] {r.method} {r.level} seed {r.seed}: max x {rows[-1]['max_x']:.1f} m")
    return rows


def reach_markdown(rows: Sequence[Mapping[str, Any]], level_labels: Mapping[str, str]) -> str:
    """One table a family: one row a method (and alpha), one column a level, ``max x m (rise m), k/n``.

    Each cell is the mean over seeds of the final policy's largest torso x and, in brackets, its
    largest rise (``max_rise``), then how many of its seeds' final episodes succeeded, and the mean
    share of steps flipped where it is 1 % or more."""
    out = []
    for family in dict.fromkeys(r["family"] for r in rows):
        sub = [r for r in rows if r["family"] == family]
        levels = list(dict.fromkeys(r["level"] for r in sub))
        heads = [f"{level_labels.get(lv, lv)} (obstacle at x {next(r['obstacle_x'] for r in sub if r['level'] == lv):.1f}; "
                 f"{next(r['goal'] for r in sub if r['level'] == lv)})" for lv in levels]
        rows = []
        for method, alpha in dict.fromkeys((r["method"], r["alpha"]) for r in sub):
            cells = []
            for lv in levels:
                rs = [r for r in sub if (r["method"], r["alpha"], r["level"]) == (method, alpha, lv)]
                cells.append("" if not rs else
                             f"{np.mean([r['max_x'] for r in rs]):.1f} m ({np.mean([r['max_rise'] for r in rs]):.2f} m), "
                             f"{sum(bool(r['success']) for r in rs)}/{len(rs)}"
                             + (f", flipped {100 * f:.0f} %" if (f := np.mean([r['flipped'] for r in rs])) >= 0.01 else ""))
            rows.append([label(method) + ("" if alpha == "auto" else f", alpha {alpha}"), *cells])
        out += [markdown_table(["method", *heads], rows)]
    return "\n".join(out)


def write_reach(study: Study = FIRST, families: Sequence[str] | None = None) -> None:
    """``ist study reach``: every run's reach below ``study``'s runs, into its reports (``reach.csv``, ``reach.md``).

    ``families``: only these (the other families' rows already in reach.csv are kept)."""
    import pandas as pd

    from ist.bodies import DEFAULT_BODY, get_body
    from ist.io import write_text
    from ist.params import ALL_METHODS, FAMILIES, ParamError
    from ist.study import inputs
    from ist.study.load import load_runs
    from ist.study.order import level_labels, level_places

    bad = sorted(set(families or []) - set(FAMILIES))
    if bad:
        raise ParamError(f"--families: unknown {', '.join(bad)}; allowed: {', '.join(FAMILIES)}")
    csv, md = study.reports / "reach.csv", study.reports / "reach.md"
    params = study.load_params()
    inputs.require(study.inputs, what="ist study reach: ")
    runs = load_runs(study.runs)
    rows = reach_rows(runs, params, inputs_dir=study.inputs, families=families, progress=print)
    if families and csv.exists():  # keep the families not rerun
        old = pd.read_csv(csv, dtype={"alpha": str})
        rows = old[~old.family.isin(families)].to_dict("records") + rows
    places, methods = level_places(params, runs), {m: i for i, m in enumerate(ALL_METHODS)}  # Table 1's order first
    rows.sort(key=lambda r: (places[r["level"]], r["alpha"], methods[r["method"]], r["seed"]))
    labels = level_labels(runs)
    write_text(csv, pd.DataFrame(rows, columns=COLUMNS).to_csv(index=False, float_format="%.4g"))
    start = get_body(params.get("body", DEFAULT_BODY)).torso_start_z
    write_text(md, "Final policies, one deterministic episode each: the torso's largest x (and its largest height "
                   f"above its initial {start:g} m), mean over seeds, then how many of those episodes succeeded, and the share "
                   "of their steps with the torso flipped (never a success) where it is 1 % or more.\n\n"
               + reach_markdown(rows, labels))
    print(md.read_text())
