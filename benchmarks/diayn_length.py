"""How DIAYN's skills change with pretraining length (issue 10, part 2): velocity, accuracy, PCA.

Trains DIAYN on ``hc`` with the ``pretrain`` params of params.yaml (overridable below) and, at
each milestone, measures on fresh deterministic rollouts of ``pretrain.episode_steps`` steps:
every skill's mean forward velocity and distance, the discriminator's accuracy, and the PCA
spectrum of the skills' actions as the ``pca_fastica`` stage computes it (on the K-sample
actions and on their per-state means). One JSON row per milestone goes to ``--out`` as it is
measured, and the milestone's policy and discriminator are kept beside it, so a long run can be
read while it goes and resumed (from ``--checkpoint``) if it is interrupted.

    OMP_NUM_THREADS=1 python benchmarks/diayn_length.py --features qvel \
        --milestones 100000 250000 500000 1000000 --out reports/diayn_length/qvel.jsonl

Not a speed measurement: it sits here beside pendulum.py, the other quality check.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ist import collect, diayn, ica
from ist.params import load


def pca_shares(agent, n_skills: int, episode_steps: int, seed: int, L: int = 2, K: int = 20) -> dict[str, list[float]]:
    """PCA shares of the flattened skill actions on key states (Eq. 3-4), K samples and per-state means."""
    policy = diayn.skill_policy(agent, n_skills)
    states, _ = collect.collect_states(lambda: diayn.make_source_env(episode_steps), policy, n_skills, L,
                                       episode_steps, seed=seed, sampling="skills")
    actions = collect.collect_actions(states, policy, n_skills, K)  # (|Z|, K, N, n)
    sampled = ica.pca_spectrum(collect.flatten_all(actions).astype(float))["shares"]
    means = ica.pca_spectrum(collect.flatten_all(actions.mean(axis=1, keepdims=True)).astype(float))["shares"]
    return {"pca_shares": [float(x) for x in sampled], "pca_shares_means": [float(x) for x in means]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--features", default=None, help="pretrain.disc_features: full | qvel | x_velocity")
    p.add_argument("--n-skills", type=int, default=None)
    p.add_argument("--episode-steps", type=int, default=None)
    p.add_argument("--milestones", type=int, nargs="+", default=[100_000, 250_000, 500_000, 1_000_000])
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--eval-episodes", type=int, default=2)
    p.add_argument("--no-compile", action="store_true")
    p.add_argument("--out", required=True, help="JSON-lines file, one row a milestone")
    p.add_argument("--checkpoint", default=None, help="resumable checkpoint (default: beside --out)")
    args = p.parse_args()

    params = load()
    pre = dict(params["pretrain"])
    for key, v in (("disc_features", args.features), ("n_skills", args.n_skills), ("episode_steps", args.episode_steps)):
        if v is not None:
            pre[key] = v
    seed = params["seed"] if args.seed is None else args.seed
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ckpt = Path(args.checkpoint) if args.checkpoint else out.with_suffix(".ckpt.pt")
    done = {json.loads(line)["steps"] for line in out.read_text().splitlines()} if out.exists() else set()
    t0 = time.perf_counter()
    for steps in sorted(args.milestones):
        if steps in done:
            continue
        pre["steps"] = steps
        agent, result = diayn.train_diayn(pre, seed=seed, device="cpu", compile=not args.no_compile,
                                                   checkpoint_path=ckpt, progress=True)
        make_env = lambda: diayn.make_source_env(pre["episode_steps"])  # noqa: E731
        ev = diayn.evaluate_skills(make_env, agent, agent.disc, pre["n_skills"], args.eval_episodes, seed=seed + 1)
        row = {"steps": steps, "disc_features": pre.get("disc_features", "full"), "n_skills": pre["n_skills"],
               "episode_steps": pre["episode_steps"], "seed": seed, "disc_accuracy": ev["accuracy"],
               "velocity": [r["velocity"] for r in ev["per_skill"]], "distance": [r["distance"] for r in ev["per_skill"]],
               "steps_per_s": result.steps_per_s, "wall_s": time.perf_counter() - t0,
               **pca_shares(agent, pre["n_skills"], pre["episode_steps"], seed)}
        diayn.save_skills(out.parent / f"{out.stem}_{steps}", agent, pre)
        with open(out, "a") as f:
            f.write(json.dumps(row) + "\n")
        v = ", ".join(f"{x:+.2f}" for x in row["velocity"])
        print(f"{steps} steps: accuracy {row['disc_accuracy']:.3f}, velocity [{v}] m/s", flush=True)


if __name__ == "__main__":
    main()
