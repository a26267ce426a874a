"""How far outside the key states S~ do the skills' inputs land on the target envs? ``world`` against ``terrain``.

A short transfer run of each skill method (IST, PST, PSS: one population of the nine Table 1
levels, ``--episodes`` training episodes a run) once with the skills seeing the torso height in
world terms (``transfer.skill_obs: world``, the authors' and this project's before the issue
"Fair targets") and once measured from the ground beneath the torso (``terrain``, the default).
Both use the one input rule of every skill method (``transfer.input_clip``). Reported per
method and level: the largest input z-score a run met (before clipping, in standard deviations
of S~) and the largest skill action (before bounding). Needs the pipeline's ``data/collect``,
``data/skills`` and ``data/diayn``: run it in a checkout where ``dvc repro`` has run.

    python benchmarks/skill_inputs.py --json --out reports/skill_inputs.json
    python benchmarks/skill_inputs.py --episodes 3 --methods pst
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch

from ist import transfer
from ist.io import write_json
from ist.params import FAMILIES, level_name, load


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", nargs="+", default=["ist", "pst", "pss"], choices=["ist", "pst", "pss"])
    p.add_argument("--episodes", type=int, default=3, help="training episodes a run")
    p.add_argument("--modes", nargs="+", default=["world", "terrain"], choices=["world", "terrain"])
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--json", action="store_true")
    p.add_argument("--out", default=None, help="also write the rows to this JSON file")
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    params = load()
    plan = [(fam, g, params["seed"]) for fam in FAMILIES for g in params["envs"][fam]["levels"]]
    inputs = transfer.source_state_bound("data/collect/data.npz", params["transfer"]["input_clip"])
    rows = []
    for method in args.methods:
        for mode in args.modes:
            tp = {**params["transfer"], "episodes": args.episodes, "eval_episodes": 0, "skill_obs": mode}
            t = time.perf_counter()
            runs = transfer.run_population(method, plan, tp, inputs=inputs, skills_dir="data/skills",
                                           diayn_dir="data/diayn", device="cpu", compile=params["compile"])
            seconds = time.perf_counter() - t
            for (fam, g, _), r in zip(plan, runs):
                rows.append({"method": method, "skill_obs": mode, "level": level_name(fam, g),
                             "max_abs_zscore": r["max_abs_zscore"], "max_abs_skill_action": r["max_abs_skill_action"],
                             "success_rate": r["success_rate"], "seconds": seconds})
            print(f"{method} {mode}: {seconds:.0f} s", flush=True)
    out = {"episodes": args.episodes, "input_clip": params["transfer"]["input_clip"], "rows": rows}
    if args.out:
        write_json(args.out, out)
    if args.json:
        print(json.dumps(out))
    else:
        for r in rows:
            print(f"{r['method']} {r['skill_obs']:8s} {r['level']:16s} z {r['max_abs_zscore']:6.1f}  "
                  f"a {r['max_abs_skill_action']:6.2f}")


if __name__ == "__main__":
    main()
