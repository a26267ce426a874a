"""Stage transfer@<method>: one method (ist | pst | pss | sac) on every level x seed of `transfer.env`.

The runs of the method (levels x seeds) are split into `transfer.shards` populations
(ist.sac.PopulationSAC, each run as it would be alone), which run where `executor` says
(ist.executor: one after another here, or as Ray tasks), each with `transfer.threads` torch
threads; their results come back here.

Output: data/transfer/<method>/<level>/seed<s>/{episodes.tsv, eval.tsv, summary.json, policy.pt}
and data/transfer/<method>/summary.json (one row a run), read by the tables stage.
"""

import sys
from pathlib import Path

from ist import executor, pipeline, runs, transfer
from ist.io import write_json
from ist.params import ParamError, load


def main(method: str) -> None:
    params = load()
    tp = params["transfer"]
    if method not in tp["methods"]:
        raise ParamError(f"transfer method {method!r} is not in transfer.methods {tp['methods']}; "
                         f"allowed: {', '.join(transfer.METHODS)}")
    plan, jobs = runs.method_jobs(method, params)
    results = executor.merge(executor.run_shards(jobs, params["executor"]))
    rows = []
    with pipeline.output_dir(Path("data/transfer") / method) as out:
        for (family, geometry, seed), r in zip(plan, results, strict=True):
            rows.append(runs.write_run(runs.run_dir(out, family, geometry, seed), method, family, geometry, seed, r))
            print(runs.progress_line(method, rows[-1]))
        write_json(out / "summary.json", {"method": method, "runs": rows})
    executor.remove_checkpoints(jobs)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python stages/transfer.py METHOD   (METHOD: {', '.join(transfer.METHODS)})")
    pipeline.run_stage(main, sys.argv[1])
