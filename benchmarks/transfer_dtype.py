"""Does bf16 change a short transfer? The same population trained with float32 and bfloat16 products.

One method (default ``pst``: the DIAYN skills of ``data/diayn`` composed as in Eq. 10) on the
three levels of one family (``--family``, default HCH) of params.yaml x ``--seeds``, ``--episodes`` training episodes a run, once per
precision. Reports, per precision, the paper's success rate and the mean training return of
every run, their means over runs, and whether the two precisions differ by more than seed noise
(|difference of the means| > 2 standard errors of that difference, over the runs).
Needs the pipeline's ``data/diayn`` (or ``data/skills`` for ``--method ist``): run it in a
checkout where ``dvc repro`` has run.

    python benchmarks/transfer_dtype.py --json
    python benchmarks/transfer_dtype.py --method sac --episodes 10 --seeds 0 1
    python benchmarks/transfer_dtype.py --family hca --episodes 60    # successes and |Q| ~ 1,000+
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from ist import transfer
from ist.params import level_name, load


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", default="pst", choices=transfer.METHODS)
    p.add_argument("--family", default="hch", choices=["hch", "hca", "hcu"],
                   help="target family (its Table 1 levels); hca/hcu have +1,500 success bonuses, so large Q values")
    p.add_argument("--episodes", type=int, default=20, help="training episodes a run")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--dtypes", nargs="+", default=["float32", "bfloat16"], choices=["float32", "bfloat16"])
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    params = load()
    levels = [(args.family, g) for g in params["envs"][args.family]["levels"]]
    plan = [(f, g, s) for f, g in levels for s in args.seeds]
    out = {"method": args.method, "family": args.family, "episodes": args.episodes, "seeds": args.seeds, "members": len(plan), "by_dtype": {}}
    for dtype in args.dtypes:
        tp = {**params["transfer"], "episodes": args.episodes, "eval_episodes": 0, "dtype": dtype}
        t = time.perf_counter()
        inputs = None if args.method == "sac" else transfer.source_state_bound("data/collect/data.npz", tp["input_clip"])
        runs = transfer.run_population(args.method, plan, tp, inputs=inputs, skills_dir="data/skills",
                                       diayn_dir="data/diayn", device="cpu", compile=params["compile"])
        seconds = time.perf_counter() - t
        rows = [{"level": level_name(f, g), "seed": s, "success_rate": r["success_rate"],
                 "mean_return": r["mean_return"]} for (f, g, s), r in zip(plan, runs, strict=True)]
        out["by_dtype"][dtype] = {"seconds": seconds, "updates_per_s": runs[0]["updates_per_s"], "runs": rows,
                                  "mean_success_rate": float(np.mean([r["success_rate"] for r in rows])),
                                  "mean_return": float(np.mean([r["mean_return"] for r in rows]))}
    if len(args.dtypes) == 2:
        a, b = (out["by_dtype"][d]["runs"] for d in args.dtypes)
        for key in ("mean_return", "success_rate"):
            diff = np.array([y[key] - x[key] for x, y in zip(a, b, strict=True)])  # paired by level and seed
            se = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan")
            out[f"{key}_difference"] = {"mean": float(diff.mean()), "standard_error": se,
                                        "within_seed_noise": bool(abs(diff.mean()) <= 2 * se)}
    if args.json:
        print(json.dumps(out))
    else:
        for dtype, d in out["by_dtype"].items():
            print(f"{dtype}: mean success {100 * d['mean_success_rate']:.1f} %, mean return {d['mean_return']:.1f}, "
                  f"{d['seconds']:.0f} s")
            for r in d["runs"]:
                print(f"   {r['level']} seed {r['seed']}: success {100 * r['success_rate']:.1f} %, "
                      f"return {r['mean_return']:.1f}")
        for key in ("mean_return", "success_rate"):
            if f"{key}_difference" in out:
                d = out[f"{key}_difference"]
                print(f"{key} bf16 - fp32: {d['mean']:.3f} +- {d['standard_error']:.3f} (2 SE) "
                      f"-> {'within' if d['within_seed_noise'] else 'beyond'} seed noise")


if __name__ == "__main__":
    main()
