"""Stage transfer@<method>: one method (ist | pst | pss | sac) on every level x seed of `transfer.env`.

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
    runs, ckpts = [], []
    with pipeline.output_dir(Path("data/transfer") / method) as out:
        for family, geometry in target_levels(params):
            level = level_name(family, geometry)
            for seed in tp["seeds"]:
                # A finished run keeps its checkpoint until the whole stage is done, so an
                # interrupted stage skips the runs it already finished.
                ckpts.append(pipeline.checkpoint_path("transfer", method, family, geometry, seed, tp, upstream))
                r = transfer.run(method, family, geometry, seed, tp, skills_dir="data/skills", diayn_dir="data/diayn",
                                 device=params["device"], compile=params["compile"], checkpoint_path=ckpts[-1],
                                 progress=f"{method} {level} s{seed}")
                run_dir = out / level / f"seed{seed}"
                write_tsv(run_dir / "episodes.tsv", r["episodes"])
                write_tsv(run_dir / "eval.tsv", r["eval"], ["episode", "return", "length", "success"])
                transfer.save_policy(run_dir / "policy.pt", r["agent"], method, family, geometry, tp["max_steps"])
                row = {"method": method, "family": family, "level": level, "seed": seed, "geometry": geometry,
                       **{k: r[k] for k in ("success_rate", "eval_success_rate", "mean_return", "steps", "updates_per_s")}}
                write_json(run_dir / "summary.json", row)
                runs.append(row)
                print(f"transfer {method} {level} seed {seed}: success rate {100 * r['success_rate']:.1f}% "
                      f"(final policy {100 * r['eval_success_rate']:.1f}%)")
        write_json(out / "summary.json", {"method": method, "runs": runs})
    for ckpt in ckpts:
        ckpt.unlink(missing_ok=True)

if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python stages/transfer.py METHOD   (METHOD: {', '.join(transfer.METHODS)})")
    pipeline.run_stage(main, sys.argv[1])
