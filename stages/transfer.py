"""Stage transfer@<method>: one method (ist | pst | pss | sac) on every level x seed of `transfer.env`.

The runs of the method (levels x seeds) are split into `transfer.shards` populations
(ist.sac.PopulationSAC, each run as it would be alone), which run where `executor` says
(ist.executor: one after another here, or as Ray tasks); their results come back here.

Output: data/transfer/<method>/<level>/seed<s>/{episodes.tsv, eval.tsv, summary.json, policy.pt}
and data/transfer/<method>/summary.json (one row a run), read by the tables stage.
"""

import hashlib
import sys
from pathlib import Path

from ist import executor, pipeline, transfer
from ist.io import write_json, write_tsv
from ist.params import ParamError, level_name, load, target_levels

UPSTREAM = {"ist": ("data/skills/skills.pt", "distill_skills"), "pst": ("data/diayn/policy.pt", "pretrain_diayn"),
            "pss": ("data/diayn/policy.pt", "pretrain_diayn")}
DIRS = {"ist": {"skills_dir": "data/skills"}, "pst": {"diayn_dir": "data/diayn"}, "pss": {"diayn_dir": "data/diayn"}}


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
    # The plan, split into shards: one population each, with a checkpoint of its own that outlives an
    # interrupted stage (every shard resumes from it) and goes once all is written.
    plan = [(family, geometry, seed) for family, geometry in target_levels(params) for seed in tp["seeds"]]
    kwargs = {"device": params["device"], "compile": params["compile"]}
    if method in DIRS:  # the skills' input bound, from the key states S~ (picklable: it travels to Ray tasks)
        states = pipeline.require("data/collect/data.npz", "collect_states_actions")
        kwargs["inputs"] = transfer.source_state_bound(states, tp["input_clip"])
        upstream += hashlib.md5(states.read_bytes()).hexdigest()  # other key states: no resuming an old checkpoint
    jobs = executor.shard_jobs(method, plan, tp, dirs=DIRS.get(method, {}), kwargs=kwargs,
                               checkpoint=lambda runs: pipeline.checkpoint_path("transfer", method, runs, tp, upstream))
    results = executor.merge(executor.run_shards(jobs, params["executor"]))
    runs = []
    with pipeline.output_dir(Path("data/transfer") / method) as out:
        for (family, geometry, seed), r in zip(plan, results):
            level = level_name(family, geometry)
            run_dir = out / level / f"seed{seed}"
            write_tsv(run_dir / "episodes.tsv", r["episodes"])
            write_tsv(run_dir / "eval.tsv", r["eval"], ["episode", "return", "length", "success"])
            transfer.save_policy(run_dir / "policy.pt", r["policy"], method, family, geometry, r["max_steps"])
            row = {"method": method, "family": family, "level": level, "seed": seed, "geometry": geometry,
                   **{k: v for k, v in r.items() if k not in ("policy", "episodes", "eval")}}
            write_json(run_dir / "summary.json", row)
            runs.append(row)
            print(f"transfer {method} {level} seed {seed}: success rate {100 * r['success_rate']:.1f}% "
                  f"(final policy {100 * r['eval_success_rate']:.1f}%)")
        write_json(out / "summary.json", {"method": method, "runs": runs})
    executor.remove_checkpoints(jobs)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python stages/transfer.py METHOD   (METHOD: {', '.join(transfer.METHODS)})")
    pipeline.run_stage(main, sys.argv[1])
