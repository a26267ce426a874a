"""Quality check of the project's SAC: Pendulum-v1, 15,000 env steps, mean return of the last 10 episodes.

Well-known SACs reach about -150 to -200 on Pendulum-v1; the project requires >= -250.
Config: the project's defaults (2x256, lr 3e-4 / 1e-3, tau 0.005, batch 256, autotuned alpha)
except ``learning_starts=1000`` (a 15k-step run cannot spend a third of itself on random
actions). Each seed is one ``python -m ist.sac``-equivalent run in this process.

    python benchmarks/pendulum.py --json                 # seed 0
    python benchmarks/pendulum.py --seeds 0 1 2 --json   # several seeds, one after another
    python benchmarks/pendulum.py --seeds 0 1 2 3 --population --dtype bfloat16   # one population, bf16 products
"""

from __future__ import annotations

import argparse
import json
import os

import gymnasium as gym
import numpy as np
import torch

from ist.sac import SAC, PopulationSAC, SACConfig, train, train_population

THRESHOLD = -250.0


def _row(seed: int, res, dtype: str, members: int) -> dict:
    returns = [e["return"] for e in res.episodes]
    return {"seed": seed, "steps": res.steps, "episodes": len(returns), "final_return": res.final_return,
            "first_10_return": float(np.mean(returns[:10])), "updates_per_s": res.updates_per_s,
            "compile_seconds": res.compile_seconds, "seconds": res.seconds, "dtype": dtype, "members": members}


def run(seed: int, steps: int, learning_starts: int, compile: bool, dtype: str = "float32") -> dict:
    """One seed alone."""
    env = gym.make("Pendulum-v1")
    agent = SAC(env.observation_space.shape[0], env.action_space.shape[0],
                SACConfig(learning_starts=learning_starts, compile=compile, dtype=dtype), seed=seed)
    res = train(env, agent, steps, seed=seed)
    env.close()
    return _row(seed, res, dtype, 1)


def run_population(seeds: list[int], steps: int, learning_starts: int, compile: bool,
                   dtype: str = "float32") -> list[dict]:
    """All seeds as one PopulationSAC (each member as it would be alone, up to float rounding)."""
    envs = [gym.make("Pendulum-v1") for _ in seeds]
    agent = PopulationSAC(envs[0].observation_space.shape[0], envs[0].action_space.shape[0],
                          SACConfig(learning_starts=learning_starts, compile=compile, dtype=dtype), seeds=seeds)
    results = train_population(envs, agent, steps)
    for env in envs:
        env.close()
    return [_row(s, r, dtype, len(seeds)) for s, r in zip(seeds, results, strict=True)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--steps", type=int, default=15_000)
    p.add_argument("--learning-starts", type=int, default=1_000)
    p.add_argument("--no-compile", action="store_true")
    p.add_argument("--population", action="store_true", help="train the seeds as one PopulationSAC")
    p.add_argument("--dtype", default="float32", choices=["float32", "bfloat16"], help="precision of the products")
    p.add_argument("--threads", type=int, default=os.cpu_count(), help="torch.set_num_threads")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    if args.population:
        runs = run_population(args.seeds, args.steps, args.learning_starts, not args.no_compile, args.dtype)
    else:
        runs = [run(s, args.steps, args.learning_starts, not args.no_compile, args.dtype) for s in args.seeds]
    finals = [r["final_return"] for r in runs]
    out = {"env_id": "Pendulum-v1", "steps": args.steps, "threshold": THRESHOLD, "dtype": args.dtype,
           "std_final_return": float(np.std(finals, ddof=1)) if len(finals) > 1 else float("nan"),
           "mean_final_return": float(np.mean(finals)), "passed": bool(min(finals) >= THRESHOLD), "runs": runs}
    if args.json:
        print(json.dumps(out))
    else:
        for r in runs:
            print(f"seed {r['seed']}: last-10 return {r['final_return']:.1f} (first 10: {r['first_10_return']:.1f}), "
                  f"{r['updates_per_s']:.0f} updates/s, compile {r['compile_seconds']:.1f} s")
        print(f"mean {out['mean_final_return']:.1f}; threshold {THRESHOLD}: {'PASS' if out['passed'] else 'FAIL'}")


if __name__ == "__main__":
    main()
