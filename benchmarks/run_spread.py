"""How much of one study run's success rate is its seed, and how much is everything else?

One run of a study unit, trained alone (a population of one) at the unit's params, once with the
study's input bound (``transfer.input_clip``, as the unit trained) and once without it (``.inf``,
as the issue "The paper's own skills" tried it), beside the same run as the unit's population trained
it (its committed ``episodes.tsv``). The three share the method, level, seed, generators and params;
alone and in the population they differ only in float rounding (a population's batched update sums
in another order), with and without the bound only in inputs beyond ``input_clip`` standard
deviations of the key states. Reported for each: the success rate over the training episodes, the
first successful episode, the last 20 episodes' rate, the env steps, the largest input z-score the
skills met (above ``input_clip``: the bound clipped some input) and the largest skill action.

Default: ``ist_published`` seed 0 on HCH d=2.2 h=0.3 of the authors' study (docs/results.md, "The
authors' skills"). Needs no pipeline output: the study's params and inputs are committed.

    python benchmarks/run_spread.py --out reports/study/authors/run_spread.json
    python benchmarks/run_spread.py --unit auto-ist_published-hca --level hca_u13.76 --seed 1
    python benchmarks/run_spread.py --episodes 2      # a check that it runs, in two minutes
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch

from ist import transfer
from ist.runs import STUDY_DIAYN
from ist.io import write_json
from ist.params import level_name
from ist.study import STUDIES, inputs, plan
from ist.study.load import load_runs


def clip_name(clip: float) -> float | str:
    """``input_clip`` as JSON can hold it: ``.inf`` (params.yaml's spelling) for no bound."""
    return clip if math.isfinite(clip) else ".inf"


def summary(successes: list, steps: int, max_abs_zscore: float | None, max_abs_skill_action: float | None) -> dict:
    """The numbers one run is compared by."""
    first = next((i + 1 for i, s in enumerate(successes) if s), None)
    return {"success_rate": sum(successes) / len(successes), "first_success_episode": first,
            "last20_success_rate": sum(successes[-20:]) / min(20, len(successes)), "steps": int(steps),
            "max_abs_zscore": max_abs_zscore, "max_abs_skill_action": max_abs_skill_action}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--study", default="authors", choices=list(STUDIES))
    p.add_argument("--unit", default="auto-ist_published-hch", help="the study unit whose params the runs take")
    p.add_argument("--level", default="hch_d2.2_h0.3")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=None, help="training episodes a run alone (default: the unit's)")
    p.add_argument("--out", default=None, help="also write the result to this JSON file")
    args = p.parse_args()

    st = STUDIES[args.study]
    params = st.load_params()
    unit = plan.find_unit(params, args.unit)
    up = plan.unit_params(params, unit)
    levels = {lv.name: lv for lv in unit.levels}
    if args.level not in levels or args.seed not in unit.seeds:
        raise SystemExit(f"--level/--seed: {args.unit} trains levels {sorted(levels)} and seeds {unit.seeds}")
    tp = {**up["transfer"], "episodes": args.episodes or up["transfer"]["episodes"]}
    torch.set_num_threads(tp["threads"])
    family, geometry = unit.family, dict(levels[args.level].geometry)
    assert level_name(family, geometry) == args.level

    committed = [r for r in load_runs(st.runs / unit.path, alpha=tp["alpha"])
                 if r.level == args.level and r.seed == args.seed]
    rows = []
    if committed and tp["episodes"] == up["transfer"]["episodes"]:
        (r,) = committed
        rows.append({"trained": "in the unit's population (committed)", "input_clip": tp["input_clip"],
                     **summary(r.success.tolist(), int(r.lengths.sum()), r.summary.get("max_abs_zscore"),
                             r.summary.get("max_abs_skill_action"))})
    for clip in (tp["input_clip"], math.inf):
        t = time.perf_counter()
        run = transfer.run(unit.method, family, geometry, args.seed, {**tp, "input_clip": clip},
                           inputs=inputs.bound(st.inputs, clip), skills_dir=st.inputs,
                           diayn_dir=st.inputs / STUDY_DIAYN, device=up["device"], compile=up["compile"])
        rows.append({"trained": "alone", "input_clip": clip_name(clip),
                     **summary([e["success"] for e in run["episodes"]], run["steps"], run.get("max_abs_zscore"),
                             run.get("max_abs_skill_action")),
                     "seconds": round(time.perf_counter() - t)})
        print(json.dumps(rows[-1]), flush=True)
    out = {"study": st.name, "unit": unit.name, "method": unit.method, "level": args.level, "seed": args.seed,
           "episodes": tp["episodes"], "threads": tp["threads"], "rows": rows}
    if args.out:
        write_json(args.out, out)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
