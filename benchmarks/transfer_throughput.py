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

``--shards 1 2`` also measures the members split into shards as the transfer stage splits them
(``ist.executor.split``), each shard a population in its own Ray task on a local Ray with
``--threads / shards`` torch threads (1 shard: in this process with ``--threads``), all in the
same run. The shards' rate is their member steps inside the window where every shard is past
its warm-up and still measuring, over that window.

    python benchmarks/transfer_throughput.py --json                  # 27 members, bf16 (one JSON list)
    python benchmarks/transfer_throughput.py --json --members 3 27 --dtype float32
    python benchmarks/transfer_throughput.py --json --members 27 --shards 1 2 --threads 2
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
from ist.executor import split
from ist.params import load, target_levels

WARMUP = 50  # measured steps start this many steps after the first update


def population_marks(skills_dir: str, tp: dict, plan: list, steps: int, threads: int, compile: bool = True,
                     barrier: tuple[str, int, int] | None = None) -> list:
    """``(time.time(), live members)`` at every population step of one population (run here or in a Ray task).

    ``barrier = (directory, shard, shards)``: at its first measured step the shard waits until every
    shard got there (their compiles take different times), so that the shards measure together.
    """
    from ist import transfer  # imported here too: a Ray task unpickles this function by value

    torch.set_num_threads(threads)
    marks: list[tuple[float, int]] = []
    start = tp["learning_starts"] + 1 + WARMUP
    original = transfer.batch_skill_actions

    def timed(wrappers, live):  # called once a population step, just before the envs step
        if barrier is not None and len(marks) == start:
            folder, shard, shards = barrier
            (Path(folder) / str(shard)).touch()
            while len(list(Path(folder).iterdir())) < shards:
                time.sleep(0.01)
        marks.append((time.time(), len(live)))
        original(wrappers, live)

    transfer.batch_skill_actions = timed
    try:
        transfer.run_population("ist", plan, {**tp, "episodes": 1, "max_steps": start + steps, "eval_episodes": 0},
                                skills_dir=skills_dir, device="cpu", compile=compile, **_inputs(tp))
    finally:
        transfer.batch_skill_actions = original
    return marks


def shards_rate(marks: list[list], start: int) -> float:
    """Member steps per second of shards that ran at once, inside the window where all of them are measuring.

    Each shard measures from its population step ``start`` (after warm-up and the first update) to
    its last step; the window runs from the latest start to the earliest end (one shard: its own).
    """
    t0 = max(m[start][0] for m in marks)
    t1 = min(m[-1][0] for m in marks)
    if t1 <= t0:
        raise RuntimeError("the shards' measured phases did not overlap: raise --steps")
    done = sum(live for m in marks for t, live in m if t0 < t <= t1)
    return done / (t1 - t0)


def _inputs(tp: dict) -> dict:
    """``inputs=`` for the skills where ist.transfer bounds them (InputBound): the pipeline's rule, unit statistics."""
    from ist import transfer

    if not hasattr(transfer, "InputBound"):
        return {}
    return {"inputs": transfer.InputBound(np.zeros(17), np.ones(17), tp.get("input_clip", 5.0))}


def sharded_rate(skills_dir: Path, tp: dict, plan: list, steps: int, shards: int, threads: int,
                 compile: bool = True) -> float:
    """Member env steps per second of the plan split into ``shards`` populations, each a Ray task (1 shard: here)."""
    start = tp["learning_starts"] + 1 + WARMUP
    parts = split(plan, shards)
    if shards == 1:
        return shards_rate([population_marks(str(skills_dir), tp, parts[0], steps, threads, compile)], start)
    import ray

    if not ray.is_initialized():
        ray.init(address="local", num_cpus=os.cpu_count(), object_store_memory=100 * 1024 * 1024,
                 include_dashboard=False, log_to_driver=False)
    task = ray.remote(population_marks).options(num_cpus=threads, max_retries=0)
    folder = Path(tempfile.mkdtemp(dir=skills_dir, prefix="barrier-"))  # this machine's: a local Ray only
    refs = [task.remote(str(skills_dir), tp, part, steps, threads, compile, (str(folder), i, shards))
            for i, part in enumerate(parts)]
    return shards_rate(ray.get(refs), start)


def baseline_rate(skills_dir: Path, tp: dict, family: str, geometry: dict, steps: int) -> float:
    """Env steps per second of one eager CleanRL-style learner on the IST env."""
    env = transfer.make_method_env("ist", family, geometry, 10_000, skills_dir=skills_dir, **_inputs(tp))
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
    p.add_argument("--threads", type=int, default=os.cpu_count(), help="threads in all (a shard: threads / shards)")
    p.add_argument("--shards", type=int, nargs="+", default=[1], help="also split into this many Ray tasks")
    p.add_argument("--learning-starts", type=int, default=None, help="default: transfer.learning_starts (tiny checks)")
    p.add_argument("--no-compile", action="store_true", help="eager updates (tiny checks only)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)

    params = load()
    tp = dict(params["transfer"])
    if args.dtype:
        tp["dtype"] = args.dtype
    if args.learning_starts is not None:
        tp["learning_starts"] = args.learning_starts
    tp["env"] = "all"
    levels = target_levels({**params, "transfer": tp})
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        torch.manual_seed(0)
        save_skill_net(Path(tmp) / "skills.pt", SkillNet(17, 3, 6, tp["hidden_sizes"]))
        base = baseline_rate(Path(tmp), tp, *levels[0], args.steps)
        for m in args.members:
            plan = [(*levels[i % len(levels)], i // len(levels)) for i in range(m)]
            for shards in args.shards:
                threads = max(1, args.threads // shards)
                rate = sharded_rate(Path(tmp), tp, plan, args.steps, shards, threads, not args.no_compile)
                out.append({"members": m, "shards": shards, "member_steps_per_s": rate, "baseline_steps_per_s": base,
                            "ratio": rate / base, "dtype": tp["dtype"], "method": "ist", "threads": threads,
                            "baseline_threads": args.threads, "steps": args.steps})
    if args.json:
        print(json.dumps(out))
    else:
        for o in out:
            print(f"M={o['members']:3d} shards={o['shards']} x {o['threads']} threads {o['dtype']}: "
                  f"{o['member_steps_per_s']:7.1f} member-steps/s, baseline {o['baseline_steps_per_s']:6.1f}, "
                  f"ratio {o['ratio']:.2f}")


if __name__ == "__main__":
    main()
