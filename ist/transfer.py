"""Skill transfer to the target envs (the paper's Sec. 5-6): IST, PST, PSS and the SAC baseline.

All four are one SAC (ist.sac) trained by one loop (ist.sac.train) on a target env; they differ
only in what the policy's output means, which is a Gymnasium wrapper around the target env:

- ``ist``: output [alpha, b] in (-1, 1)^(|Z^|+1); each independent skill samples
  a^_z ~ pi^_theta(a^|s, z^) on the source part of the observation, and the env receives
  clip(sum_z alpha_z a^_z + b * 1, -1, 1)  (Eq. 10).
- ``pst``: the same composition over the |Z| primitive DIAYN skills pi(a|s,z).
- ``pss``: output scores in (-1, 1)^|Z|; the env executes the action of the primitive skill with
  the highest score. This is the authors' own PSS (a continuous SAC with |Z| outputs whose result
  picks the skill), the one Table 1 measured. Its known weakness: Q(s, scores) is piecewise
  constant in the scores, so the actor's gradient is zero almost everywhere, and the entropy
  target acts on the scores rather than on the choice. A discrete policy would not have it.
- ``sac``: the raw action space, learning from scratch.
- ``ist_published`` (beyond the paper): ``ist`` composing the authors' published independent skills
  (``data/authors/IcaNet.115.pt``) as they are, with their means (their std was never trained); only
  with ``pretrain.source: authors``. Their actions are at most 0.0055 in size, so the composite is
  clip(b) plus at most 0.017 a joint.
- ``bias`` (beyond the paper): ``ist`` with every skill action 0, so the composite is clip(b) on all
  six joints, on the same [alpha, b] output as ``ist``. It needs no skills: what do the skills add?

The policy's output is in (-1, 1) because the SAC policy is tanh-squashed, which is exactly the
authors' (-1, 1) range for alpha and b.

:func:`run_population` trains several runs of one method (its levels x seeds) at once as the
members of one ``ist.sac.PopulationSAC``; each member is the run it would be alone.
"""

from __future__ import annotations

import math
import zlib
from pathlib import Path
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
import torch

from ist import envs, methods
from ist.bodies import DEFAULT_BODY, body_record, check_body, recorded_body
from ist.params import ALL_METHODS, level_name
from ist.params import run_steps as params_run_steps
from ist.rollout import rollout
from ist.sac import SAC, PopulationSAC, SACConfig, train_population

METHODS = ALL_METHODS  # ist, pst, pss, sac (the paper's), ist_published, bias: ist.methods' records
COMPOSING = tuple(m for m in METHODS if methods.get(m).action == "compose")  # the policy outputs [alpha, b]


def compose(weights_and_bias: np.ndarray, skill_actions: np.ndarray) -> np.ndarray:
    """Eq. 10: sum_z alpha_z a_z + b, clipped to the control range [-1, 1].

    ``weights_and_bias`` is [alpha_1..alpha_k, b]; ``skill_actions`` is (k, n), one row a skill.
    """
    alpha, b = weights_and_bias[:-1], weights_and_bias[-1]
    return np.clip(alpha @ skill_actions + b, -1.0, 1.0)


def select(scores: np.ndarray, skill_actions: np.ndarray) -> np.ndarray:
    """PSS: the action of the skill with the highest score, clipped to the control range [-1, 1].

    DIAYN's skills act in (-1, 1) already (unchanged by the clip); the authors' skills are unbounded.
    """
    return np.clip(skill_actions[int(np.argmax(scores))], -1.0, 1.0)


class InputBound:
    """The one input rule of every skill set: states as far from S~ as the skills were fitted, at most.

    ``mean`` and ``std`` (each ``(17,)``) are the statistics of the key states S~
    (``data/collect``: the states the primitive skills visit, on which the independent skills were
    distilled). Each input is clipped to ``mean ± clip · std`` (``transfer.input_clip``; inf: off),
    for IST's distilled network and PST's and PSS's DIAYN actor alike, and its z-score
    ``(obs - mean) / std`` before clipping is what the runs log as their largest input z-score.
    """

    def __init__(self, mean: np.ndarray, std: np.ndarray, clip: float):
        mean, std = np.asarray(mean, dtype=np.float64), np.asarray(std, dtype=np.float64)
        if mean.shape != (envs.SOURCE_OBS_DIM,) or std.shape != mean.shape:
            raise ValueError(f"input bound statistics must be ({envs.SOURCE_OBS_DIM},), got {mean.shape}, {std.shape}")
        if not clip > 0:
            raise ValueError(f"transfer.input_clip must be > 0 (.inf: off), got {clip!r}")
        self.mean, self.std, self.clip = mean, np.maximum(std, 1e-6), float(clip)

    @classmethod
    def from_states(cls, states: np.ndarray, clip: float) -> "InputBound":
        """The bound of the key states ``states`` ``(N, 17)``."""
        states = np.asarray(states, dtype=np.float64)
        return cls(states.mean(0), states.std(0), clip)

    def __call__(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(bounded obs, largest |z-score| of each row)`` for ``obs`` ``(M, 17)``."""
        z = (np.asarray(obs, dtype=np.float64) - self.mean) / self.std
        zmax = np.abs(z).max(-1)
        if math.isinf(self.clip):
            return np.asarray(obs, dtype=np.float64), zmax
        return self.mean + np.clip(z, -self.clip, self.clip) * self.std, zmax


def source_state_bound(collect_npz: str | Path, clip: float) -> InputBound:
    """The :class:`InputBound` of the key states S~ stored by the collect stage (``data/collect/data.npz``)."""
    with np.load(collect_npz) as d:
        return InputBound.from_states(d["states"], clip)


def state_bound_record(collect_npz: str | Path) -> dict[str, Any]:
    """The statistics :class:`InputBound` keeps of the key states in ``collect_npz``, as plain floats (JSON-exact)."""
    with np.load(collect_npz) as d:
        b = InputBound.from_states(d["states"], math.inf)
        n = int(d["states"].shape[0])
    return {"mean": b.mean.tolist(), "std": b.std.tolist(), "n_states": n}


def stored_state_bound(record: dict[str, Any], clip: float) -> InputBound:
    """The :class:`InputBound` of a :func:`state_bound_record`: the same arrays, bit for bit, as from the states."""
    return InputBound(np.asarray(record["mean"], dtype=np.float64), np.asarray(record["std"], dtype=np.float64), clip)


class SkillSet:
    """k skills evaluated together: source observations (M, 17) -> actions (M, k, n), one forward for all.

    One network serves every env of a population: :func:`batch_skill_actions` evaluates all
    members' skills in one batched forward a step, each member's noise drawn from its own
    generator (:class:`SkillActionWrapper`), so member i gets what its env alone would compute.

    ``forward(x)`` maps ``[obs, onehot]`` rows to a Gaussian ``(mean, std)``; ``bound(u, onehot)``
    maps the Gaussian sample to the skill's action (tanh for DIAYN skills, the fitted range for
    distilled ones); ``inputs`` (an :class:`InputBound`) bounds the observations first, the same
    rule for every skill set (None only for skills that read no input: ``bias``).
    """

    def __init__(self, forward: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]], k: int, n: int,
                 bound: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], inputs: InputBound | None,
                 device: torch.device | str = "cpu"):
        self.forward, self.k, self.n, self.bound, self.inputs = forward, k, n, bound, inputs
        self.device = torch.device(device)
        self.onehots = torch.eye(k, device=self.device)

    @torch.no_grad()
    def __call__(self, source_obs: np.ndarray, noise: torch.Tensor | None = None) -> dict[str, np.ndarray]:
        """``actions`` (M, k, n), float64, for ``source_obs`` (M, 17) and ``noise`` (M, k, n) (None: the means).

        Also ``max_abs_zscore`` and ``max_abs_raw`` (M,): each row's largest input z-score (before
        the input bound) and largest skill action before ``bound``.
        """
        if self.inputs is None:  # skills that read no input (bias): nothing to bound, no z-score to log
            bounded, zmax = np.asarray(source_obs, dtype=np.float64), np.full(len(source_obs), np.nan)
        else:
            bounded, zmax = self.inputs(source_obs)
        obs = torch.as_tensor(bounded, dtype=torch.float32, device=self.device)
        M = obs.shape[0]
        x = torch.cat([obs.repeat_interleave(self.k, 0), self.onehots.repeat(M, 1)], dim=1)
        mean, std = self.forward(x)
        u = mean if noise is None else mean + std * noise.reshape(M * self.k, self.n)
        onehots = x[:, -self.k:]
        a = self.bound(u, onehots).reshape(M, self.k, self.n)
        return {"actions": a.cpu().numpy().astype(np.float64), "max_abs_zscore": zmax,
                "max_abs_raw": u.reshape(M, -1).abs().amax(-1).cpu().numpy().astype(np.float64)}


def primitive_skills(diayn_dir: str | Path, inputs: InputBound, device: str = "cpu",
                     body: str = DEFAULT_BODY) -> SkillSet:
    """The |Z| DIAYN skills pi(a|s,z) of ``body`` (another's refused): Gaussian in the pre-tanh space,
    tanh-squashed like SAC."""
    from ist.diayn import load_skills

    agent, n_skills = load_skills(Path(diayn_dir), device=device, body=body)
    actor = agent.actor.eval()

    def forward(x: torch.Tensor):
        mean, log_std = actor(x)
        return mean, log_std.exp()

    # DIAYN's skills are tanh-squashed like SAC; the authors' act unbounded (the composition clips)
    bound = (lambda u, _: torch.tanh(u)) if getattr(agent, "squash", True) else (lambda u, _: u)
    return SkillSet(forward, n_skills, agent.act_dim, bound=bound, inputs=inputs, device=agent.device)


def published_skills(inputs: InputBound, path: str | Path | None = None) -> SkillSet:
    """The authors' three published independent skills (IcaNet.115.pt), acting with their means, unbounded."""
    from ist import authors

    actor = authors.JointsActor(authors.independent_skills(*([path] if path else []))).eval()

    def forward(x: torch.Tensor):
        mean, _ = actor(x)
        return mean, torch.zeros_like(mean)  # the means: their std (log_std 0) was never trained

    return SkillSet(forward, actor.policy.n_skills, actor.policy.act_dim, bound=lambda u, _: u, inputs=inputs)


def zero_skills(k: int, n: int = 6) -> SkillSet:
    """``k`` skills whose every action is 0 (the ``bias`` method): the composite is clip(b) on every joint."""
    def forward(x: torch.Tensor):
        zero = torch.zeros(x.shape[0], n, dtype=x.dtype, device=x.device)
        return zero, zero

    return SkillSet(forward, k, n, bound=lambda u, _: u, inputs=None)


def independent_skills(skills_dir: str | Path, inputs: InputBound, device: str = "cpu",
                       body: str = DEFAULT_BODY) -> SkillSet:
    """The |Z^| distilled independent skills pi^_theta(a^|s,z^) of ``body`` (another's refused), actions bounded
    to the range of A^ (SkillNet)."""
    from ist.distill import load_skill_net

    net = load_skill_net(Path(skills_dir) / "skills.pt", device=device, body=body).eval()
    n_skills, act_dim = net.config["n_skills"], net.config["act_dim"]

    def forward(x: torch.Tensor):
        return net(x[:, :-n_skills], x[:, -n_skills:])

    return SkillSet(forward, n_skills, act_dim, bound=net.bound, inputs=inputs, device=device)


def load_skills(method: str, *, inputs: InputBound | None = None, skills_dir=None, diayn_dir=None,
                device: str = "cpu", bias_skills: int = 3, body: str = DEFAULT_BODY) -> SkillSet | None:
    """The skills a method composes or selects (None for ``sac``), their inputs bounded by ``inputs``.

    ``bias_skills``: how many (zero) skills ``bias`` composes, IST's |Z^| (``ica.n_components``). ``body``: the
    skills must have been learned on it (:func:`ist.bodies.check_body`; the authors' are the cheetah's).
    """
    if method not in METHODS:
        raise ValueError(f"transfer.methods: unknown method {method!r}; allowed: {', '.join(METHODS)}")
    record = methods.get(method)
    if record.skills is None:
        return None
    if record.skills == "zero":
        return zero_skills(bias_skills)
    if inputs is None:
        raise ValueError(f"{method}: the skills need an InputBound (ist.transfer.source_state_bound)")
    if record.skills == "independent":
        return independent_skills(skills_dir, inputs, device, body)
    if record.skills == "published":
        check_body(DEFAULT_BODY, body, f"{method}'s skills (the authors' IcaNet.115.pt)")
        return published_skills(inputs)
    return primitive_skills(diayn_dir, inputs, device, body)


class SkillActionWrapper(gym.Wrapper):
    """Maps the transfer policy's output to an env action through k skills (IST, PST or PSS).

    The skills see :func:`ist.envs.skill_observation` of the target observation (``skill_obs``:
    ``terrain``, the torso height above the ground beneath it, or ``world``). The skills' noise
    comes from the wrapper's own generator, reseeded at every episode start, so training is
    reproducible and a resumed run sees the same skill noise as an unbroken one.
    ``deterministic`` makes every skill act with its mean. The largest input z-score and skill
    action (before bounding) seen are kept in ``max_abs_zscore`` and ``max_abs_skill_action``.
    """

    def __init__(self, env: gym.Env, skills: SkillSet, mode: str, skill_obs: str = "terrain",
                 body: str = DEFAULT_BODY):
        super().__init__(env)
        self.body = body
        if mode not in ("compose", "select"):
            raise ValueError(f"mode must be 'compose' or 'select', got {mode!r}")
        if skill_obs not in envs.SKILL_OBS:
            raise ValueError(f"transfer.skill_obs must be one of {', '.join(envs.SKILL_OBS)}, got {skill_obs!r}")
        self.skills, self.mode, self.skill_obs = skills, mode, skill_obs
        dim = skills.k + 1 if mode == "compose" else skills.k
        self.action_space = gym.spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)
        self.generator = torch.Generator(device=skills.device).manual_seed(0)
        self.deterministic = False
        self.source_obs: np.ndarray | None = None
        self.pending: np.ndarray | None = None  # this step's skill actions, when evaluated for many envs at once
        self.max_abs_zscore, self.max_abs_skill_action = 0.0, 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.generator.manual_seed(int(seed))
        obs, info = self.env.reset(seed=seed, options=options)
        self.source_obs = envs.skill_observation(obs, self.skill_obs, self.body)
        return obs, info

    def draw_noise(self) -> torch.Tensor | None:
        """This step's skill noise (k, n) from the wrapper's generator; None when deterministic."""
        if self.deterministic:
            return None
        return torch.randn((self.skills.k, self.skills.n), generator=self.generator, device=self.skills.device)

    def take(self, out: dict[str, np.ndarray], row: int) -> np.ndarray:
        """Keep row ``row`` of a :class:`SkillSet` result for the next step, noting its extremes."""
        # fmax: a NaN (no measure) never hides the extremes measured so far, nor becomes one
        self.max_abs_zscore = float(np.fmax(self.max_abs_zscore, out["max_abs_zscore"][row]))
        self.max_abs_skill_action = float(np.fmax(self.max_abs_skill_action, out["max_abs_raw"][row]))
        self.pending = out["actions"][row]
        return self.pending

    def step(self, action):
        if self.pending is None:  # alone: evaluate this env's skills (batch_skill_actions did it otherwise)
            noise = self.draw_noise()
            self.take(self.skills(self.source_obs[None], None if noise is None else noise[None]), 0)
        skill_actions, self.pending = self.pending, None
        action = np.asarray(action, dtype=np.float64)
        env_action = compose(action, skill_actions) if self.mode == "compose" else select(action, skill_actions)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        self.source_obs = envs.skill_observation(obs, self.skill_obs, self.body)
        info["env_action"] = env_action
        return obs, reward, terminated, truncated, info


def batch_skill_actions(wrappers: Sequence[SkillActionWrapper], members: Sequence[int]) -> None:
    """Evaluate the skills of the listed envs (which share one SkillSet) in one forward, before they step.

    Each env's noise is drawn from its own generator in the order it would draw it alone, so every
    env then steps with the skill actions it would compute itself (up to float rounding).
    """
    if not members:
        return
    skills = wrappers[members[0]].skills
    if any(wrappers[i].skills is not skills or wrappers[i].deterministic for i in members):
        raise ValueError("batch_skill_actions: the envs must share one SkillSet and sample their skills")
    noise = torch.stack([wrappers[i].draw_noise() for i in members])
    out = skills(np.stack([wrappers[i].source_obs for i in members]), noise)
    for row, i in enumerate(members):
        wrappers[i].take(out, row)


def make_method_env(method: str, family: str, geometry: dict, max_steps: int, *, skills: SkillSet | None = None,
                    inputs: InputBound | None = None, skills_dir: str | Path | None = None,
                    diayn_dir: str | Path | None = None, skill_obs: str = "terrain", device: str = "cpu",
                    bias_skills: int = 3, body: str = DEFAULT_BODY, **make_kw: Any) -> gym.Env:
    """The target env on ``body`` as the method's policy sees it; ``skills`` (else loaded from the dirs) may be
    shared."""
    if method not in METHODS:
        raise ValueError(f"transfer.methods: unknown method {method!r}; allowed: {', '.join(METHODS)}")
    env = envs.make(family, body=body, max_steps=max_steps, **geometry, **make_kw)
    action = methods.get(method).action
    if action == "raw":
        return env
    if skills is None:
        skills = load_skills(method, inputs=inputs, skills_dir=skills_dir, diayn_dir=diayn_dir, device=device,
                             bias_skills=bias_skills, body=body)
    return SkillActionWrapper(env, skills, action, skill_obs=skill_obs, body=body)


def sac_config(tp: dict, device: str, compile: bool = True) -> SACConfig:
    """The transfer SAC of the authors' code (lr 1e-3, tau 0.02, learning starts 256), from ``transfer``."""
    return SACConfig(
        hidden_sizes=tuple(tp["hidden_sizes"]), policy_lr=tp["lr"], q_lr=tp["lr"], alpha_lr=tp["lr"],
        gamma=tp["gamma"], tau=tp["tau"], batch_size=tp["batch_size"], buffer_size=tp["buffer_size"],
        learning_starts=tp["learning_starts"], alpha=tp["alpha"], device=device, compile=compile,
        dtype=tp.get("dtype", "float32"),
    )


def evaluate(env: gym.Env, agent: SAC, episodes: int, seed: int, mean_skills: bool = False) -> list[dict]:
    """Episodes of the final policy acting deterministically (its mean).

    The skills act as in training (Eq. 10: sampled, from the wrapper's generator seeded by the
    episode's seed), or with their means when ``mean_skills``.
    """
    low, high = env.action_space.low, env.action_space.high
    act = lambda obs: low + (agent.act(obs, deterministic=True) + 1.0) * 0.5 * (high - low)  # noqa: E731
    wrapped = isinstance(env, SkillActionWrapper)
    if wrapped:
        env.deterministic = mean_skills
    rows = []
    for ep in range(episodes):
        r = rollout(env, act, seed=seed + ep)
        rows.append({"episode": ep, "return": r["return"], "length": r["length"], "success": int(r["success"])})
    if wrapped:
        env.deterministic = False
    return rows


def _rate(rows: list[dict]) -> float:
    return sum(e["success"] for e in rows) / len(rows) if rows else float("nan")


def run_seed(seed: int, level: str) -> int:
    """The generator seed of the run (seed, level): the levels of one seed are independent samples."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(level.encode())]).generate_state(1)[0] & 0x7FFFFFFF)


def run_steps(tp: dict, max_steps: int) -> int:
    """The most env steps a run of the ``transfer`` params ``tp`` takes (:func:`ist.params.run_steps`)."""
    return params_run_steps(tp["episodes"], max_steps, tp.get("steps"))


def run_population(method: str, runs: Sequence[tuple[str, dict, int]], tp: dict, *, inputs: InputBound | None = None,
                   skills_dir=None, diayn_dir=None, device: str = "auto", compile: bool = True,
                   checkpoint_path=None, progress: str | None = None, bias_skills: int = 3,
                   body: str = DEFAULT_BODY) -> list[dict[str, Any]]:
    """Several transfer runs of one method trained together, one :class:`ist.sac.PopulationSAC` member each.

    ``runs`` lists ``(family, geometry, seed)``; member ``i`` trains on its own env, its generators
    seeded by ``run_seed(seed, level)``, exactly as a run alone would (up to float rounding):
    ``tp['episodes']`` training episodes of at most ``tp['max_steps'][method]`` steps (or, with
    ``tp['steps']`` set, until that many env steps, whichever comes first: an episode cut short by the
    budget is not counted), then ``tp['eval_episodes']`` evaluation episodes. The members' skills are one network, evaluated
    for all members in one forward a step, on :func:`ist.envs.skill_observation` (``tp['skill_obs']``)
    bounded by ``inputs`` (:func:`source_state_bound`; needed by ist, pst, pss). Returns one dict a
    run: the member as a one-learner agent, the per-episode training log, the evaluation log (the
    final policy deterministic, the skills sampled as in training), the success rates (the paper's:
    successful training episodes / all training episodes; the final policy's; and, for skill
    methods, the final policy's with the skills' means) and, for skill methods, the largest input
    z-score and skill action it met. ``body``: the body every env is built on (:mod:`ist.bodies`); a run on
    another than the cheetah records it (``body``).
    """
    if not runs:
        raise ValueError("run_population needs at least one (family, geometry, seed) run")
    max_steps = tp["max_steps"][method] if isinstance(tp["max_steps"], dict) else tp["max_steps"]
    skills = load_skills(method, inputs=inputs, skills_dir=skills_dir, diayn_dir=diayn_dir, device="cpu",
                         bias_skills=bias_skills, body=body)
    envs_ = [make_method_env(method, family, geometry, max_steps, skills=skills, skill_obs=tp["skill_obs"], body=body)
             for family, geometry, _ in runs]
    dims = {(e.observation_space.shape[0], e.action_space.shape[0]) for e in envs_}
    if len(dims) != 1:
        raise ValueError(f"runs of one population need envs of one observation/action size, got {sorted(dims)}")
    (obs_dim, act_dim), = dims
    seeds = [run_seed(seed, level_name(family, geometry)) for family, geometry, seed in runs]
    agent = PopulationSAC(obs_dim, act_dim, sac_config(tp, device, compile), seeds=seeds)
    episodes = tp["episodes"]
    before_step = (lambda live: batch_skill_actions(envs_, live)) if skills is not None else None
    results = train_population(envs_, agent, run_steps(tp, max_steps), checkpoint_path=checkpoint_path,
                               checkpoint_every=tp["checkpoint_every"], episode_info_keys=("success",),
                               progress=progress, stop=lambda eps: len(eps) >= episodes, before_step=before_step)
    out = []
    for i, (member_seed, env, result) in enumerate(zip(seeds, envs_, results, strict=True)):
        member = agent.member(i)
        log = result.episodes[:episodes]
        wrapped = isinstance(env, SkillActionWrapper)
        # the extremes the skills met in training, read before the evaluation episodes add to them
        extremes = {"max_abs_zscore": env.max_abs_zscore, "max_abs_skill_action": env.max_abs_skill_action} \
            if wrapped else {}
        if wrapped and env.skills.inputs is None:  # bias's skills read no input: no z-score was measured
            del extremes["max_abs_zscore"]
        eval_rows = evaluate(env, member, tp["eval_episodes"], seed=10_000 + member_seed)
        row = {
            "agent": member, "episodes": log, "eval": eval_rows,
            "success_rate": sum(e["success"] for e in log) / max(len(log), 1),
            "eval_success_rate": _rate(eval_rows),
            "mean_return": float(np.mean([e["return"] for e in log])) if log else float("nan"),
            "steps": result.steps, "updates_per_s": result.updates_per_s, "members": len(runs),
            "max_steps": max_steps, "run_seed": member_seed,
            **body_record(body),  # the cheetah's runs name no body, as before bodies existed
        }
        if wrapped:
            row.update(extremes)
            mean_rows = evaluate(env, member, tp["eval_episodes"], seed=10_000 + member_seed, mean_skills=True)
            row.update(eval_mean_skills_success_rate=_rate(mean_rows),
                       eval_mean_skills_return=float(np.mean([e["return"] for e in mean_rows])) if mean_rows
                       else float("nan"))
        env.close()
        out.append(row)
    return out


def run(method: str, family: str, geometry: dict, seed: int, tp: dict, **kw: Any) -> dict[str, Any]:
    """One transfer run alone (a population of one); keywords as :func:`run_population`."""
    return run_population(method, [(family, geometry, seed)], tp, **kw)[0]


def policy_state(agent: SAC) -> dict[str, Any]:
    """What :func:`save_policy` keeps of a trained agent: its actor's state dict and sizes (plain, picklable data)."""
    return {"actor": agent.actor.state_dict(), "obs_dim": agent.obs_dim, "act_dim": agent.act_dim,
            "hidden_sizes": list(agent.config.hidden_sizes)}


def save_policy(path: str | Path, agent: SAC | dict, method: str, family: str, geometry: dict, max_steps: int,
                body: str = DEFAULT_BODY) -> None:
    """The final policy as ``policy.pt``; ``agent`` is the agent or its :func:`policy_state` (the same file).
    A policy of another body than the cheetah names it."""
    from ist.io import save_torch

    state = agent if isinstance(agent, dict) else policy_state(agent)
    save_torch(path, {**state, "method": method, "family": family, "geometry": dict(geometry), "max_steps": max_steps,
                      **body_record(body)})


def load_policy(path: str | Path, device: str = "cpu", body: str | None = None) -> tuple[SAC, dict]:
    """A policy of :func:`save_policy` as a one-learner SAC and its record; ``body`` refuses another body's."""
    from ist.io import load_torch

    d = load_torch(path)
    if body is not None:
        check_body(recorded_body(d), body, str(path))
    agent = SAC(d["obs_dim"], d["act_dim"], SACConfig(hidden_sizes=tuple(d["hidden_sizes"]), buffer_size=1,
                                                        compile=False, device=device))
    agent.actor.load_state_dict(d["actor"])
    return agent, d
