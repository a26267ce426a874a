"""How much of each final policy's control is one action shared by every joint?

IST's composite is clip(sum_z alpha_z a_z + b, -1, 1) on every joint (Eq. 10): where its skills' actions are
small (the authors' published ones: at most 0.0055 a joint) it is clip(b), one shared action, and the
``bias`` method is exactly that. This measures it for any method, from the control the body receives
(MuJoCo's ``data.ctrl``) over one episode of the run's final policy, played as the study evaluates it
(its mean action, the skills' actions sampled, the run's cap, stopping at success):

    shared = sum_t n * mean_j(u_tj)^2 / sum_t sum_j u_tj^2,

the share of the control's power (its sum of squares) in its mean over the n joints. It is 1 when
every joint gets the same action at every step (``bias``, whatever b does), and falls as the joints
are driven apart (about 1/n for joints driven independently around 0). Beside it, ``mean_abs``, the
mean |u| over steps and joints (how hard the body is driven).

The stage ``shared`` of each study's dvc.yaml (``stages/study_shared.py --study S``) writes ``shared.csv``
(:data:`COLUMNS`) and ``shared.md`` into the study's reports. The episode is ist.study.replay's, as ist.study.reach's is.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ist.markdown import markdown_table
from ist.study.load import Run
from ist.study.studies import Study

COLUMNS = ("method", "alpha", "family", "level", "seed", "success", "steps", "shared", "mean_abs")


def shared_share(ctrl: np.ndarray) -> float:
    """``sum_t n mean_j(u_tj)^2 / sum_t |u_t|^2`` of controls ``ctrl`` ``(T, n)``; NaN where every control is 0."""
    u = np.asarray(ctrl, dtype=np.float64)
    if u.ndim != 2 or u.shape[0] == 0:
        raise ValueError(f"ctrl must be (steps, joints) with at least one step, got shape {u.shape}")
    power = float((u ** 2).sum())
    return float(u.shape[1] * (u.mean(1) ** 2).sum() / power) if power > 0 else float("nan")


def policy_controls(run: Run, params: Mapping[str, Any], *, inputs_dir: str | Path,
                    seed: int = 0) -> tuple[np.ndarray, bool]:
    """One episode of ``run``'s final policy on its level: the controls the body received ``(steps, n)``
    and whether it succeeded. ``params`` and ``inputs_dir`` are the study's (its skills, key states' bound)."""
    from ist.study.replay import final_policy_steps

    ctrl, success = [], False
    for data, info in final_policy_steps(run, params, inputs_dir=inputs_dir, seed=seed):
        if info is not None:  # a step: the control the body received for it
            ctrl.append(np.array(data.ctrl, dtype=np.float64))
            success = success or bool(info["success"])
    return np.asarray(ctrl), success


def shared_rows(runs: Iterable[Run], params: Mapping[str, Any], *, inputs_dir: str | Path,
                progress=None) -> list[dict[str, Any]]:
    """A row of :data:`COLUMNS` for every run with a ``policy.pt``, in the runs' order."""
    todo = [r for r in runs if (r.path / "policy.pt").exists()]
    rows = []
    for i, r in enumerate(todo):
        ctrl, success = policy_controls(r, params, inputs_dir=inputs_dir)
        rows.append({"method": r.method, "alpha": r.alpha, "family": r.family, "level": r.level, "seed": r.seed,
                     "success": success, "steps": len(ctrl), "shared": shared_share(ctrl),
                     "mean_abs": float(np.abs(ctrl).mean())})
        if progress:
            progress(f"[{i + 1}/{len(todo)}] {r.method} {r.level} seed {r.seed}: shared {rows[-1]['shared']:.3f}")
    return rows


def shared_markdown(rows: Sequence[Mapping[str, Any]], level_labels: Mapping[str, str],
                    method_labels: Mapping[str, str]) -> str:
    """One table a family: one row a method (and alpha), one column a level, ``shared (|u|), k/n succeeded``,
    each the mean over its seeds."""
    out = []
    for family in dict.fromkeys(r["family"] for r in rows):
        sub = [r for r in rows if r["family"] == family]
        levels = list(dict.fromkeys(r["level"] for r in sub))
        table = []
        for method, alpha in dict.fromkeys((r["method"], r["alpha"]) for r in sub):
            cells = []
            for lv in levels:
                rs = [r for r in sub if (r["method"], r["alpha"], r["level"]) == (method, alpha, lv)]
                cells.append("" if not rs else f"{np.mean([r['shared'] for r in rs]):.2f} "
                             f"(|u| {np.mean([r['mean_abs'] for r in rs]):.2f}), "
                             f"{sum(bool(r['success']) for r in rs)}/{len(rs)}")
            label = method_labels.get(method, method) + ("" if alpha == "auto" else f", alpha {alpha}")
            table.append([label, *cells])
        out.append(markdown_table(["method", *(level_labels.get(lv, lv) for lv in levels)], table))
    return "\n".join(out)


def write_shared(study: Study) -> None:
    """The stage ``shared``: :func:`shared_rows` of every run of ``study``, into its reports (``shared.csv``,
    ``shared.md``), in Table 1's level order and the methods' order."""
    import pandas as pd

    from ist.io import write_text
    from ist.params import ALL_METHODS
    from ist.report import METHOD_LABELS
    from ist.study import inputs
    from ist.study.load import load_runs
    from ist.study.order import level_labels, level_places

    params = study.load_params()
    inputs.require(study.inputs, what="shared: ")
    runs = load_runs(study.runs)
    rows = shared_rows(runs, params, inputs_dir=study.inputs, progress=print)
    places, methods = level_places(params, runs), {m: i for i, m in enumerate(ALL_METHODS)}
    rows.sort(key=lambda r: (places[r["level"]], r["alpha"] != "auto", r["alpha"], methods[r["method"]], r["seed"]))
    labels = level_labels(runs)
    csv, md = study.reports / "shared.csv", study.reports / "shared.md"
    write_text(csv, pd.DataFrame(rows, columns=COLUMNS).to_csv(index=False, float_format="%.4g"))
    write_text(md, "Final policies, one episode each as the study evaluates them (their mean action, the skills' "
                   "actions sampled): `shared`, the share of the control's power in its mean over the joints (1: one "
                   "action on every joint, as `bias` alone; lower: the joints driven apart), and in brackets the mean "
                   "|control|, mean over seeds; then how many of those episodes succeeded (stages/study_shared.py, "
                   "ist/study/shared.py).\n\n" + shared_markdown(rows, labels, METHOD_LABELS))
    print(md.read_text())
