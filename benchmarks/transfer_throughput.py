"""End-to-end transfer throughput: member env steps per second of a population, everything included.

A population of IST runs (default 27: the 9 Table 1 levels x 3 seeds) trains with the transfer
stage's code (``ist.transfer.run_population``: env steps, one batched forward of the skill network
for all members, replay inserts, one batched compiled update), against one eager CleanRL-style
learner on the same method env (IST on HCH d=2.2, h=0.3) in the same process: the CleanRL-style
update of benchmarks/sac_update.py, its eager actor acting, the wrapper evaluating the skills alone,
a preallocated buffer.

Both are timed after their warm-up (``transfer.learning_starts`` steps) and first update, over
``--steps`` further steps per member. The skill network is a freshly initialised SkillNet with
the pipeline's shapes (3 independent skills, 2x256): throughput does not depend on its weights.

    python benchmarks/transfer_throughput.py --json                  # 27 members, bf16 (one JSON list)
    python benchmarks/transfer_throughput.py --json --members 3 27 --dtype float32
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from sac_update import BaselineSAC

from ist import transfer
from ist.distill import SkillNet, save_skill_net
from ist.params import load, target_levels

WARMUP = 50  # measured steps start this many steps after the first update


def population_rate(skills_dir: Path, tp: dict, plan: list, steps: int) -> float:
    """Member env steps per second of one population, after warm-up and compilation."""
    marks: list[float] = []
    start = tp["learning_starts"] + 1 + WARMUP
    original = transfer.batch_skill_actions

    def timed(wrappers, live):  # called once a population step, just before the envs step
        marks.append(time.perf_counter())
        original(wrappers, live)

    transfer.batch_skill_actions = timed
    try:
        transfer.run_population("ist", plan, {**tp, "episodes": 1, "max_steps": start + steps, "eval_episodes": 0},
                                skills_dir=skills_dir, device="cpu", compile=True)
    finally:
        transfer.batch_skill_actions = original
    return len(plan) * (len(marks) - 1 - start) / (marks[-1] - marks[start])


def baseline_rate(skills_dir: Path, tp: dict, family: str, geometry: dict, steps: int) -> float:
    """Env steps per second of one eager CleanRL-style learner on the IST env."""
    env = transfer.make_method_env("ist", family, geometry, 10_000, skills_dir=skills_dir)
    n = tp["learning_starts"] + 1 + WARMUP + steps
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    data = {"obs": torch.zeros(n, obs_dim), "act": torch.zeros(n, act_dim), "rew": torch.zeros(n),
            "next_obs": torch.zeros(n, obs_dim), "terminated": torch.zeros(n)}
    learner = BaselineSAC(data)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    t0 = None
    for t in range(n):
        if t == n - steps:
            t0 = time.perf_counter()
        if t < tp["learning_starts"]:
            a = rng.uniform(-1, 1, act_dim).astype(np.float32)
        else:
            with torch.no_grad():
                a = learner.actor.get_action(torch.as_tensor(obs, dtype=torch.float32)[None])[0][0].numpy()
        next_obs, r, terminated, truncated, _ = env.step(a)
        for k, v in (("obs", obs), ("act", a), ("rew", r), ("next_obs", next_obs), ("terminated", terminated)):
            data[k][t] = torch.as_tensor(np.asarray(v, dtype=np.float32))
        if t >= tp["learning_starts"]:
            learner.update(learner.sample(t + 1))
        obs = env.reset()[0] if terminated or truncated else next_obs
    env.close()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true")
    p.add_argument("--members", type=int, nargs="+", default=[27], help="population sizes (levels x seeds, cycled)")
    p.add_argument("--steps", type=int, default=200, help="measured steps per member")
    p.add_argument("--dtype", default=None, choices=["float32", "bfloat16"], help="default: transfer.dtype")
    p.add_argument("--threads", type=int, default=os.cpu_count())
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    params = load()
    tp = dict(params["transfer"])
    if args.dtype:
        tp["dtype"] = args.dtype
    tp["env"] = "all"
    levels = target_levels({**params, "transfer": tp})
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        torch.manual_seed(0)
        save_skill_net(Path(tmp) / "skills.pt", SkillNet(17, 3, 6, tp["hidden_sizes"]))
        base = baseline_rate(Path(tmp), tp, *levels[0], args.steps)
        for m in args.members:
            plan = [(*levels[i % len(levels)], i // len(levels)) for i in range(m)]
            rate = population_rate(Path(tmp), tp, plan, args.steps)
            out.append({"members": m, "member_steps_per_s": rate, "baseline_steps_per_s": base, "ratio": rate / base,
                        "dtype": tp["dtype"], "method": "ist", "threads": args.threads, "steps": args.steps})
    if args.json:
        print(json.dumps(out))
    else:
        for o in out:
            print(f"M={o['members']:3d} {o['dtype']}: {o['member_steps_per_s']:7.1f} member-steps/s, "
                  f"baseline {o['baseline_steps_per_s']:6.1f}, ratio {o['ratio']:.2f}")


if __name__ == "__main__":
    main()
