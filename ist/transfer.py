"""Skill transfer to the target envs (the paper's Sec. 5-6): IST, PST, PSS and the SAC baseline.

All four are one SAC (ist.sac) trained by one loop (ist.sac.train) on a target env; they differ
only in what the policy's output means, which is a Gymnasium wrapper around the target env:

- ``ist``: output [alpha, b] in (-1, 1)^(|Z^|+1); each independent skill samples
  a^_z ~ pi^_theta(a^|s, z^) on the source part of the observation, and the env receives
  clip(sum_z alpha_z a^_z + b * 1, -1, 1)  (Eq. 10).
- ``pst``: the same composition over the |Z| primitive DIAYN skills pi(a|s,z).
- ``pss``: output scores in (-1, 1)^|Z|; the env executes the action of the primitive skill with
  the highest score. This is our choice for "a network that selects one skill every step": it
  keeps PSS on the same continuous SAC (argmax over a continuous score vector, the policy's
  entropy still exploring over which skill wins) instead of adding a discrete-action SAC.
- ``sac``: the raw action space, learning from scratch.

The policy's output is in (-1, 1) because the SAC policy is tanh-squashed, which is exactly the
authors' (-1, 1) range for alpha and b.

:func:`run_population` trains several runs of one method (its levels x seeds) at once as the
members of one ``ist.sac.PopulationSAC``; each member is the run it would be alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
import torch

from ist import envs
from ist.sac import SAC, PopulationSAC, SACConfig, train_population

METHODS = ("ist", "pst", "pss", "sac")


def compose(weights_and_bias: np.ndarray, skill_actions: np.ndarray) -> np.ndarray:
    """Eq. 10: sum_z alpha_z a_z + b, clipped to the control range [-1, 1].

    ``weights_and_bias`` is [alpha_1..alpha_k, b]; ``skill_actions`` is (k, n), one row a skill.
    """
    alpha, b = weights_and_bias[:-1], weights_and_bias[-1]
    return np.clip(alpha @ skill_actions + b, -1.0, 1.0)


def select(scores: np.ndarray, skill_actions: np.ndarray) -> np.ndarray:
    """PSS: the action of the skill with the highest score, unchanged."""
    return skill_actions[int(np.argmax(scores))]


class SkillSet:
    """k skills evaluated together on one source observation: (17,) -> (k, n) actions.

    Noise comes from a generator of its own, reseeded at every episode start, so training is
    reproducible and a resumed run sees the same skill noise as an unbroken one.
    ``deterministic`` makes every skill act with its mean (used for evaluation and GIFs).
    """

    def __init__(self, forward: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]], k: int, n: int,
                 squash: bool, device: torch.device | str = "cpu"):
        self.forward, self.k, self.n, self.squash = forward, k, n, squash
        self.device = torch.device(device)
        self.onehots = torch.eye(k, device=self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(0)
        self.deterministic = False

    def reseed(self, seed: int) -> None:
        self.generator.manual_seed(int(seed))

    @torch.no_grad()
    def __call__(self, source_obs: np.ndarray) -> np.ndarray:
        obs = torch.as_tensor(source_obs, dtype=torch.float32, device=self.device).expand(self.k, -1)
        mean, std = self.forward(torch.cat([obs, self.onehots], dim=1))
        if self.deterministic:
            u = mean
        else:
            u = mean + std * torch.randn(mean.shape, generator=self.generator, device=self.device)
        return (torch.tanh(u) if self.squash else u).cpu().numpy().astype(np.float64)


def primitive_skills(diayn_dir: str | Path, device: str = "cpu") -> SkillSet:
    """The |Z| DIAYN skills pi(a|s,z): Gaussian in the pre-tanh space, tanh-squashed like SAC."""
    from ist.diayn import load_skills

    agent, n_skills = load_skills(Path(diayn_dir), device=device)
    actor = agent.actor.eval()

    def forward(x: torch.Tensor):
        mean, log_std = actor(x)
        return mean, log_std.exp()

    return SkillSet(forward, n_skills, agent.act_dim, squash=True, device=agent.device)


def independent_skills(skills_dir: str | Path, device: str = "cpu") -> SkillSet:
    """The |Z^| distilled independent skills pi^_theta(a^|s,z^) (unbounded Gaussian actions)."""
    from ist.distill import load_skill_net

    net = load_skill_net(Path(skills_dir) / "skills.pt", device=device).eval()
    n_skills, act_dim = net.config["n_skills"], net.config["act_dim"]

    def forward(x: torch.Tensor):
        return net(x[:, :-n_skills], x[:, -n_skills:])

    return SkillSet(forward, n_skills, act_dim, squash=False, device=device)


class SkillActionWrapper(gym.Wrapper):
    """Maps the transfer policy's output to an env action through k skills (IST, PST or PSS)."""

    def __init__(self, env: gym.Env, skills: SkillSet, mode: str):
        super().__init__(env)
        if mode not in ("compose", "select"):
            raise ValueError(f"mode must be 'compose' or 'select', got {mode!r}")
        self.skills, self.mode = skills, mode
        dim = skills.k + 1 if mode == "compose" else skills.k
        self.action_space = gym.spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)
        self._source_obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.skills.reseed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        self._source_obs = obs[: envs.SOURCE_OBS_DIM]
        return obs, info

    def step(self, action):
        skill_actions = self.skills(self._source_obs)
        action = np.asarray(action, dtype=np.float64)
        env_action = compose(action, skill_actions) if self.mode == "compose" else select(action, skill_actions)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        self._source_obs = obs[: envs.SOURCE_OBS_DIM]
        info["env_action"] = env_action
        return obs, reward, terminated, truncated, info


def make_method_env(method: str, family: str, geometry: dict, max_steps: int, *, skills_dir: str | Path | None = None,
                    diayn_dir: str | Path | None = None, device: str = "cpu", **make_kw: Any) -> gym.Env:
    """The target env as the method's policy sees it."""
    env = envs.make(family, max_steps=max_steps, **geometry, **make_kw)
    if method == "sac":
        return env
    if method == "ist":
        return SkillActionWrapper(env, independent_skills(skills_dir, device), "compose")
    if method in ("pst", "pss"):
        return SkillActionWrapper(env, primitive_skills(diayn_dir, device), "compose" if method == "pst" else "select")
    raise ValueError(f"transfer.methods: unknown method {method!r}; allowed: {', '.join(METHODS)}")


def sac_config(tp: dict, device: str, compile: bool = True) -> SACConfig:
    """The transfer SAC of the authors' code (lr 1e-3, tau 0.02, learning starts 256), from ``transfer``."""
    return SACConfig(
        hidden_sizes=tuple(tp["hidden_sizes"]), policy_lr=tp["lr"], q_lr=tp["lr"], alpha_lr=tp["lr"],
        gamma=tp["gamma"], tau=tp["tau"], batch_size=tp["batch_size"], buffer_size=tp["buffer_size"],
        learning_starts=tp["learning_starts"], alpha=tp["alpha"], device=device, compile=compile,
        dtype=tp.get("dtype", "float32"),
    )


def evaluate(env: gym.Env, agent: SAC, episodes: int, seed: int) -> list[dict]:
    """Deterministic episodes of the final policy (skills act with their means too)."""
    skills = getattr(env, "skills", None)
    if skills is not None:
        skills.deterministic = True
    rows = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, ret, length, info = False, 0.0, 0, {}
        while not done:
            low, high = env.action_space.low, env.action_space.high
            a = agent.act(obs, deterministic=True)
            obs, r, terminated, truncated, info = env.step(low + (a + 1.0) * 0.5 * (high - low))
            ret, length, done = ret + float(r), length + 1, terminated or truncated
        rows.append({"episode": ep, "return": ret, "length": length, "success": int(bool(info.get("success", False)))})
    if skills is not None:
        skills.deterministic = False
    return rows


def run_population(method: str, runs: Sequence[tuple[str, dict, int]], tp: dict, *, skills_dir=None, diayn_dir=None,
                   device: str = "auto", compile: bool = True, checkpoint_path=None,
                   progress: str | None = None) -> list[dict[str, Any]]:
    """Several transfer runs of one method trained together, one :class:`ist.sac.PopulationSAC` member each.

    ``runs`` lists ``(family, geometry, seed)``; member ``i`` trains on its own env with seed
    ``runs[i][2]`` exactly as a run alone would (up to float rounding): ``tp['episodes']``
    training episodes, then ``tp['eval_episodes']`` deterministic evaluation episodes. Returns one
    dict a run: the member as a one-learner agent, the per-episode training log, the evaluation
    log and the two success rates (the paper's: successful training episodes / all training
    episodes; and the final policy's).
    """
    if not runs:
        raise ValueError("run_population needs at least one (family, geometry, seed) run")
    envs_ = [make_method_env(method, family, geometry, tp["max_steps"], skills_dir=skills_dir, diayn_dir=diayn_dir,
                             device="cpu") for family, geometry, _ in runs]
    dims = {(e.observation_space.shape[0], e.action_space.shape[0]) for e in envs_}
    if len(dims) != 1:
        raise ValueError(f"runs of one population need envs of one observation/action size, got {sorted(dims)}")
    (obs_dim, act_dim), = dims
    agent = PopulationSAC(obs_dim, act_dim, sac_config(tp, device, compile), seeds=[seed for *_, seed in runs])
    episodes = tp["episodes"]
    results = train_population(envs_, agent, episodes * tp["max_steps"], checkpoint_path=checkpoint_path,
                               checkpoint_every=tp["checkpoint_every"], episode_info_keys=("success",),
                               progress=progress, stop=lambda eps: len(eps) >= episodes)
    out = []
    for i, ((_, _, seed), env, result) in enumerate(zip(runs, envs_, results)):
        member = agent.member(i)
        log = result.episodes[:episodes]
        eval_rows = evaluate(env, member, tp["eval_episodes"], seed=10_000 + seed)
        env.close()
        out.append({
            "agent": member, "episodes": log, "eval": eval_rows,
            "success_rate": sum(e["success"] for e in log) / max(len(log), 1),
            "eval_success_rate": (sum(e["success"] for e in eval_rows) / len(eval_rows)) if eval_rows else float("nan"),
            "mean_return": float(np.mean([e["return"] for e in log])) if log else float("nan"),
            "steps": result.steps, "updates_per_s": result.updates_per_s, "members": len(runs),
        })
    return out


def run(method: str, family: str, geometry: dict, seed: int, tp: dict, **kw: Any) -> dict[str, Any]:
    """One transfer run alone (a population of one); keywords as :func:`run_population`."""
    return run_population(method, [(family, geometry, seed)], tp, **kw)[0]


def save_policy(path: str | Path, agent: SAC, method: str, family: str, geometry: dict, max_steps: int) -> None:
    from ist.io import save_torch

    save_torch(path, {"actor": agent.actor.state_dict(), "obs_dim": agent.obs_dim, "act_dim": agent.act_dim,
                      "hidden_sizes": list(agent.config.hidden_sizes), "method": method, "family": family,
                      "geometry": dict(geometry), "max_steps": max_steps})


def load_policy(path: str | Path, device: str = "cpu") -> tuple[SAC, dict]:
    from ist.io import load_torch

    d = load_torch(path)
    agent = SAC(d["obs_dim"], d["act_dim"], SACConfig(hidden_sizes=tuple(d["hidden_sizes"]), buffer_size=1,
                                                        compile=False, device=device))
    agent.actor.load_state_dict(d["actor"])
    return agent, d
