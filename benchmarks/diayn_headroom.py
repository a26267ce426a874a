"""How much of DIAYN's reward do the shipped skills already earn? What moving faster could still pay.

DIAYN pays a skill z, at each visited state s', log q(z|s') + log |Z| (Eq. 2): at most log |Z| (a
discriminator sure of z), 0 for a uniform one. Once the skills are told apart, going faster pays
only the share of log |Z| a skill does not yet earn, while a body that falls loses everything it
would have earned over the rest of the episode (on Walker2d, with ``healthy_reward``, that plus the
healthy reward). This measures, per skill, over fresh rollouts of ``--steps`` steps (the
milestones' 250 by default), the mean DIAYN reward over the states it visits and its share of
log |Z|, with deterministic and with sampled actions, from the skills and discriminator on disk.

    python benchmarks/diayn_headroom.py --skills data/diayn_walker2d --body walker2d \\
        --out reports/study/walker2d/diayn_headroom.json
    python benchmarks/diayn_headroom.py --skills data/diayn --body halfcheetah

Seeded (episode seeds ``seed + 1000 z + e``; sampled actions draw from a generator seeded per
episode, as :func:`ist.diayn.evaluate_skills` does): the same skills give the same numbers on one machine.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

from ist.diayn import (EVAL_STEPS, SkillEnv, diayn_reward, load_discriminator, load_skills, make_source_env,
                       rollout)
from ist.io import write_json


@torch.no_grad()
def skill_rewards(make_env: Callable[[], gym.Env], act: Callable[[np.ndarray, bool], np.ndarray],
                  disc: Callable[[torch.Tensor], torch.Tensor], n_skills: int, episodes: int, seed: int,
                  deterministic: bool, generator: torch.Generator | None = None) -> list[dict[str, float]]:
    """Per skill: the mean DIAYN reward over every state its ``episodes`` rollouts visit, its share of
    log |Z|, and the steps played (mean over episodes; fewer than the cap where the body fell).

    ``act(obs_with_skill, deterministic)`` gives the action; ``disc`` maps source observations (B, 17) to logits
    (B, |Z|). With ``generator`` (the agent's), sampled actions are seeded per episode.
    """
    rows = []
    for z in range(n_skills):
        env = SkillEnv(make_env(), n_skills, skill=z)
        rewards, lengths = [], []
        for ep in range(episodes):
            if generator is not None:
                generator.manual_seed(seed + 1000 * z + ep)
            r = rollout(env, lambda o: act(o, deterministic), seed=seed + 1000 * z + ep)
            obs = torch.as_tensor(r["next_obs"], dtype=torch.float32)
            rewards.append(diayn_reward(disc(obs), torch.full((len(obs),), z)).numpy())
            lengths.append(len(obs))
        env.close()
        mean = float(np.concatenate(rewards).mean())
        rows.append({"skill": z, "reward": mean, "share": mean / math.log(n_skills), "steps": float(np.mean(lengths))})
    return rows


def measure(skills: Path, body: str, episodes: int, steps: int, seed: int) -> dict[str, Any]:
    """:func:`skill_rewards` of the skills in ``skills`` on ``body``'s source env, deterministic and sampled."""
    agent, n = load_skills(skills, body=body, device="cpu")
    disc = load_discriminator(skills)
    out: dict[str, Any] = {"skills": str(skills), "body": body, "episodes": episodes, "steps": steps, "seed": seed,
                           "max_reward": math.log(n)}
    gen = getattr(agent, "generator", None)
    saved = gen.get_state() if gen is not None else None
    for mode, det in (("deterministic", True), ("sampled", False)):
        rows = skill_rewards(lambda: make_source_env(steps, body), agent.act, disc, n, episodes, seed, det,
                             None if det else gen)
        out[mode] = {"mean_share": float(np.mean([r["share"] for r in rows])), "per_skill": rows}
    if gen is not None:
        gen.set_state(saved)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--skills", type=Path, default=Path("data/diayn_walker2d"), help="policy.pt and discriminator.pt")
    p.add_argument("--body", default="walker2d", choices=["halfcheetah", "walker2d"])
    p.add_argument("--episodes", type=int, default=3, help="rollouts a skill and mode")
    p.add_argument("--steps", type=int, default=EVAL_STEPS, help="steps an episode (default the milestones' 250)")
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="also write the result to this JSON file")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    result = measure(a.skills, a.body, a.episodes, a.steps, a.seed)
    print(json.dumps(result, indent=1))
    if a.out is not None:
        write_json(a.out, result)


if __name__ == "__main__":
    main()
