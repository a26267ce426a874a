"""Stage transfer@<method>: one method (ist | pst | pss | sac) on every level x seed of `transfer.env`.

All the runs of the method train together as one population (ist.sac.PopulationSAC), each run
as it would alone.

Output: data/transfer/<method>/<level>/seed<s>/{episodes.tsv, eval.tsv, summary.json, policy.pt}
and data/transfer/<method>/summary.json (one row a run), read by the tables stage.
"""

import hashlib
import sys
from pathlib import Path

from ist import pipeline, transfer
from ist.io import write_json, write_tsv
from ist.params import ParamError, level_name, load, target_levels

UPSTREAM = {"ist": ("data/skills/skills.pt", "distill_skills"), "pst": ("data/diayn/policy.pt", "pretrain_diayn"),
            "pss": ("data/diayn/policy.pt", "pretrain_diayn")}


def main(method: str) -> None:
    params = load()
    tp = params["transfer"]
    if method not in tp["methods"]:
        raise ParamError(f"transfer method {method!r} is not in transfer.methods {tp['methods']}; "
                         f"allowed: {', '.join(transfer.METHODS)}")
    upstream = ""
    if method in UPSTREAM:
        path = pipeline.require(*UPSTREAM[method])
        upstream = hashlib.md5(path.read_bytes()).hexdigest()
    # One population: every level x seed of this method trains at once, one member a run.
    plan = [(family, geometry, seed) for family, geometry in target_levels(params) for seed in tp["seeds"]]
    # The checkpoint outlives an interrupted stage (it resumes every member) and goes once all is written.
    ckpt = pipeline.checkpoint_path("transfer", method, plan, tp, upstream)
    results = transfer.run_population(method, plan, tp, skills_dir="data/skills", diayn_dir="data/diayn",
                                      device=params["device"], compile=params["compile"], checkpoint_path=ckpt,
                                      progress=f"{method} x{len(plan)}")
    runs = []
    with pipeline.output_dir(Path("data/transfer") / method) as out:
        for (family, geometry, seed), r in zip(plan, results):
            level = level_name(family, geometry)
            run_dir = out / level / f"seed{seed}"
            write_tsv(run_dir / "episodes.tsv", r["episodes"])
            write_tsv(run_dir / "eval.tsv", r["eval"], ["episode", "return", "length", "success"])
            transfer.save_policy(run_dir / "policy.pt", r["agent"], method, family, geometry, r["max_steps"])
            row = {"method": method, "family": family, "level": level, "seed": seed, "geometry": geometry,
                   **{k: v for k, v in r.items() if k not in ("agent", "episodes", "eval")}}
            write_json(run_dir / "summary.json", row)
            runs.append(row)
            print(f"transfer {method} {level} seed {seed}: success rate {100 * r['success_rate']:.1f}% "
                  f"(final policy {100 * r['eval_success_rate']:.1f}%)")
        write_json(out / "summary.json", {"method": method, "runs": runs})
    ckpt.unlink(missing_ok=True)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python stages/transfer.py METHOD   (METHOD: {', '.join(transfer.METHODS)})")
    pipeline.run_stage(main, sys.argv[1])
