"""The command line: ``python -m ist.sac ENV_ID --steps N --seed S --json``."""

from __future__ import annotations

import argparse
import json
from typing import Sequence

import gymnasium as gym
import torch

from ist.sac.agent import SAC
from ist.sac.config import SACConfig
from ist.sac.loop import check_box_action_space, train


def _alpha_arg(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--alpha must be 'auto' or a float >= 0, got {text!r}") from None


def main(argv: Sequence[str] | None = None) -> dict:
    """``python -m ist.sac ENV_ID --steps N --seed S --json``: train and report."""
    d = SACConfig()
    p = argparse.ArgumentParser(prog="python -m ist.sac", description="Train the project's SAC on a Gymnasium env.")
    p.add_argument("env_id", help="a Gymnasium env id with a continuous (Box) action space, e.g. Pendulum-v1")
    p.add_argument("--steps", type=int, default=20_000, help="env steps (default 20000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object (else a short text summary)")
    p.add_argument("--hidden", type=int, nargs="+", default=list(d.hidden_sizes), help="hidden sizes, e.g. 256 256")
    p.add_argument("--policy-lr", type=float, default=d.policy_lr)
    p.add_argument("--q-lr", type=float, default=d.q_lr)
    p.add_argument("--gamma", type=float, default=d.gamma)
    p.add_argument("--tau", type=float, default=d.tau)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--buffer-size", type=int, default=d.buffer_size)
    p.add_argument("--learning-starts", type=int, default=d.learning_starts)
    p.add_argument("--updates-per-step", type=int, default=d.updates_per_step)
    p.add_argument("--alpha", default="auto", type=_alpha_arg, help="'auto' or a fixed temperature, e.g. 0.1")
    p.add_argument("--target-entropy", type=float, default=None)
    p.add_argument("--no-compile", action="store_true", help="eager update (same numerics)")
    p.add_argument("--dtype", default="float32", choices=["float32", "bfloat16"],
                   help="precision of the update's matrix products (bfloat16 = autocast)")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (resumed from if it exists)")
    p.add_argument("--progress", action="store_true", help="show a progress bar on stderr")
    args = p.parse_args(argv)

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    cfg = SACConfig(hidden_sizes=tuple(args.hidden), policy_lr=args.policy_lr, q_lr=args.q_lr, gamma=args.gamma,
                    tau=args.tau, batch_size=args.batch_size, buffer_size=args.buffer_size,
                    learning_starts=args.learning_starts, updates_per_step=args.updates_per_step, alpha=args.alpha,
                    target_entropy=args.target_entropy, compile=not args.no_compile, device=args.device,
                    dtype=args.dtype)
    env = gym.make(args.env_id)
    try:
        check_box_action_space(env)
        obs_shape = env.observation_space.shape
        if obs_shape is None or len(obs_shape) != 1:
            raise ValueError(f"SAC needs a flat Box observation space, got {env.observation_space!r}")
        agent = SAC(obs_shape[0], env.action_space.shape[0], cfg, seed=args.seed)
        res = train(env, agent, args.steps, seed=args.seed, checkpoint_path=args.checkpoint,
                    progress=args.env_id if args.progress else None)
    finally:
        env.close()
    out = {"env_id": args.env_id, "seed": args.seed, "steps": res.steps, "episodes": len(res.episodes),
           "final_return": res.final_return, "updates": res.updates, "updates_per_s": res.updates_per_s,
           "steps_per_s": res.steps_per_s, "seconds": res.seconds, "compile_seconds": res.compile_seconds,
           "compile": cfg.compile, "dtype": cfg.dtype, "device": str(agent.device),
           "threads": torch.get_num_threads()}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.env_id}: final_return {res.final_return:.1f} over {len(res.episodes)} episodes, "
              f"{res.steps} steps, {res.updates_per_s:.0f} updates/s")
    return out
