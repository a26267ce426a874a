"""DIAYN skill discovery (Eysenbach et al. 2018; the paper's Sec. 3.2, Eq. 2) on top of ist.sac.

The skill policy pi(a|s,z) is a SAC agent (:class:`DIAYNAgent`) whose observation is the
source observation followed by the one-hot skill z (drawn once per episode by :class:`SkillEnv`).
A discriminator q(z|f(s')) sees features f of the next state's source observation: all of it in
the paper's DIAYN (``full``), or only velocities, the DIAYN paper's f(s) variant
(:data:`DISC_FEATURES`). Rewards are computed inside each update, on the sampled batch, with the
current discriminator (the replay buffer keeps the env's reward, which is ignored), as in the
original DIAYN:

    r = log q(z | f(s')) - log p(z),   p(z) uniform = 1/|Z|

so a perfect discriminator pays log |Z| per step and a uniform one pays 0. ``healthy_reward`` (a
``pretrain`` key, default 0) adds a fixed amount to every transition that does not end the episode
by a fall, as Walker2d-v5's own healthy reward does; on the cheetah, which never falls, it is left
at 0 and the update is the paper's DIAYN. SAC's entropy
term (Eq. 1) is the fixed scale ``alpha``. The discriminator step, the rewards and the SAC update
are one compiled graph (benchmarks/diayn_update.py).

Either body (:mod:`ist.bodies`) trains the same way on its own source env. Walker2d's episodes end
when it falls, as Walker2d-v5's do; the loop bootstraps no value past a fall, so once the
discriminator pays more than chance a skill that falls loses what it would have earned. The skill
files record their body, and :func:`load_skills` refuses another's.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ist.bodies import DEFAULT_BODY, body_record, check_body, get_body, recorded_body
from ist.source import SOURCE_OBS_DIM, make_source
from ist.rollout import rollout as run_episode
from ist.sac import SAC, Adam, SACConfig, train


def mlp(inp: int, out: int, hidden: tuple[int, ...] | list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(inp, h), nn.ReLU()]
        inp = h
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


def diayn_reward(logits: torch.Tensor, skills: torch.Tensor) -> torch.Tensor:
    """Eq. 2: log q(z|s') - log p(z) with a uniform prior, from discriminator logits (B, |Z|)."""
    n_skills = logits.shape[-1]
    log_q = F.log_softmax(logits, dim=-1).gather(-1, skills.unsqueeze(-1)).squeeze(-1)
    return log_q + math.log(n_skills)


class SkillEnv(gym.Wrapper):
    """Appends the one-hot skill to the observation; the skill is drawn uniformly at each reset.

    ``skill`` may be fixed (evaluation, collection); otherwise it is drawn from a generator seeded
    by the reset seed, so a resumed DIAYN run draws the same skills as an unbroken one.
    """

    def __init__(self, env: gym.Env, n_skills: int, skill: int | None = None):
        super().__init__(env)
        self.n_skills = n_skills
        self.fixed_skill = skill
        self.skill = 0 if skill is None else skill
        self._rng = np.random.default_rng(0)
        low = np.concatenate([env.observation_space.low, np.zeros(n_skills)])
        high = np.concatenate([env.observation_space.high, np.ones(n_skills)])
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        onehot = np.zeros(self.n_skills)
        onehot[self.skill] = 1.0
        return np.concatenate([obs, onehot])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.skill = int(self._rng.integers(self.n_skills)) if self.fixed_skill is None else self.fixed_skill
        obs, info = self.env.reset(seed=seed, options=options)
        info["skill"] = self.skill
        return self._obs(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["skill"] = self.skill
        return self._obs(obs), reward, terminated, truncated, info


# What the discriminator q(z|f(s')) sees of the 17-float source observation (qpos[1:] then qvel).
# "full" is the paper's DIAYN; the others are the DIAYN paper's f(s) variant, a deviation that makes
# static poses indistinguishable so that skills must differ in how they move (README, issue 10).
DISC_FEATURES = {
    "full": tuple(range(SOURCE_OBS_DIM)),  # every joint angle and velocity
    "qvel": tuple(range(8, SOURCE_OBS_DIM)),  # the 9 velocities only: torso vx, vz, pitch rate, 6 joint rates
    "x_velocity": (8,),  # the torso's forward velocity alone
}


class Discriminator(nn.Module):
    """q(z | f(s')): logits over skills from features f of the source observation (which lacks torso x).

    ``features`` names an entry of :data:`DISC_FEATURES` (default ``full``, the paper's DIAYN).
    """

    def __init__(self, n_skills: int, hidden_sizes: tuple[int, ...] | list[int] = (256, 256),
                 obs_dim: int = SOURCE_OBS_DIM, features: str = "full"):
        super().__init__()
        if features not in DISC_FEATURES:
            raise ValueError(f"pretrain.disc_features must be one of {', '.join(DISC_FEATURES)}; got {features!r}")
        self.config = {"n_skills": n_skills, "hidden_sizes": list(hidden_sizes), "obs_dim": obs_dim,
                       "features": features}
        self.register_buffer("index", torch.tensor(DISC_FEATURES[features], dtype=torch.long), persistent=False)
        self.net = mlp(len(DISC_FEATURES[features]), n_skills, hidden_sizes)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs[..., self.index])


class DIAYNAgent(SAC):
    """The DIAYN learner: a SAC whose one (compiled) update also trains the discriminator.

    Each gradient step, on one replay batch and in one graph (``torch.compile`` when
    ``config.compile``, no host synchronisation):

    1. the discriminator's logits q(z|f(s')) on the batch's next states;
    2. the DIAYN rewards of Eq. 2 from those logits (the env's reward in the buffer is ignored), plus
       ``healthy_reward`` on every transition that does not end in a fall;
    3. one Adam step of the discriminator on the cross-entropy of the batch's skills;
    4. the SAC update (:meth:`ist.sac.SAC._update_step`) on the relabelled batch.

    The skill of a transition is read off the one-hot at the end of its observation.
    ``accuracy`` is a running (EMA, 0.99) training accuracy of the discriminator, kept on the
    device. The discriminator and its optimizer are part of :meth:`state_dict`, so checkpoints
    resume the whole of DIAYN.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig, seed: int, disc: "Discriminator",
                 disc_lr: float = 3e-4, healthy_reward: float = 0.0) -> None:
        super().__init__(obs_dim, act_dim, config, seed=seed)
        self.disc = disc.to(self.device)
        self.healthy_reward = float(healthy_reward)
        self.n_skills = disc.config["n_skills"]
        self.disc_opt = Adam(list(self.disc.parameters()), lr=disc_lr)
        self.accuracy = torch.zeros((), device=self.device)

    def _update_step(self, obs, act, rew, next_obs, terminated, noise_next, noise_pi, mask=None):
        z = obs[..., -self.n_skills:].argmax(-1)
        logits = self.disc(next_obs[..., :SOURCE_OBS_DIM])
        disc_loss = F.cross_entropy(logits, z)
        self.disc_opt.step(torch.autograd.grad(disc_loss, self.disc_opt.params))
        with torch.no_grad():
            self.accuracy.mul_(0.99).add_(0.01 * (logits.argmax(-1) == z).float().mean())
            rew = diayn_reward(logits.detach(), z)
            if self.healthy_reward:  # a Python branch: with 0 the graph is the paper's DIAYN, unchanged
                rew = rew + self.healthy_reward * (1.0 - terminated)
        out = SAC._update_step(self, obs, act, rew, next_obs, terminated, noise_next, noise_pi, mask)
        out["disc_loss"] = disc_loss.detach()
        out["diayn_reward"] = rew.mean()
        return out

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "disc": self.disc.state_dict(), "disc_opt": self.disc_opt.state_dict(),
                "accuracy": self.accuracy.clone()}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        super().load_state_dict(d)
        self.disc.load_state_dict(d["disc"])
        self.disc_opt.load_state_dict(d["disc_opt"])
        self.accuracy.copy_(d["accuracy"])


def skill_policy(agent: SAC, n_skills: int) -> Callable[..., torch.Tensor]:
    """pi(a|s,z) as the callable that ist.collect expects: (obs (B,17), skill, deterministic) -> (B,6)."""

    def policy(obs: torch.Tensor, skill: int, deterministic: bool = False) -> torch.Tensor:
        obs = np.asarray(obs, dtype=np.float32)
        onehot = np.zeros((obs.shape[0], n_skills), dtype=np.float32)
        onehot[:, skill] = 1.0
        act = agent.act(np.concatenate([obs, onehot], axis=1), deterministic=deterministic)
        return torch.as_tensor(np.asarray(act, dtype=np.float32))

    return policy


def rollout(env: gym.Env, act: Callable[[np.ndarray], np.ndarray], seed: int) -> dict[str, np.ndarray]:
    """One episode; returns source observations of the visited next states, torso x and z, velocities."""
    def record(env: gym.Env, obs: np.ndarray, info: dict) -> tuple:
        qpos = env.unwrapped.data.qpos
        return obs[:SOURCE_OBS_DIM], float(qpos[0]), float(qpos[1]), float(info.get("x_velocity", 0.0))

    first, *steps = run_episode(env, act, seed, record)["records"]
    return {"next_obs": np.asarray([r[0] for r in steps]), "x": np.asarray([first[1]] + [r[1] for r in steps]),
            "z": np.asarray([first[2]] + [r[2] for r in steps]), "x_velocity": np.asarray([r[3] for r in steps])}


@torch.no_grad()
def evaluate_skills(
    make_env: Callable[[], gym.Env], agent: SAC, disc: Discriminator | None, n_skills: int, episodes: int,
    seed: int, deterministic: bool = True,
) -> dict[str, Any]:
    """Fresh rollouts of every skill: discriminator accuracy over their states, per-skill velocity.

    With ``deterministic=False`` the actions' noise is seeded by each episode's seed: the result depends on the
    skills and ``seed`` alone. Returns ``accuracy`` (share of visited states whose argmax q(z|s) is the skill that visited
    them; None without a discriminator: the authors' imported skills), ``per_skill`` rows (accuracy,
    mean forward velocity, final torso x, steps played: fewer than the cap where the body fell) and ``traces`` (torso x and height of each skill's first
    episode, for the skills figure).
    """
    correct = total = 0
    per_skill, traces = [], []
    # sampled actions draw noise seeded by the episode, so that no earlier use of the agent's generator (training,
    # another measurement) moves this one; the generator is given back as it was
    gen = None if deterministic else getattr(agent, "generator", None)
    saved = gen.get_state() if gen is not None else None
    for z in range(n_skills):
        env = SkillEnv(make_env(), n_skills, skill=z)
        accs, vels, final_x, lengths = [], [], [], []
        for ep in range(episodes):
            if gen is not None:
                gen.manual_seed(seed + 1000 * z + ep)
            r = rollout(env, lambda o: agent.act(o, deterministic=deterministic), seed=seed + 1000 * z + ep)
            if disc is not None:
                device = next(disc.parameters()).device
                pred = disc(torch.as_tensor(r["next_obs"], dtype=torch.float32, device=device)).argmax(-1).cpu().numpy()
                correct += int((pred == z).sum())
                total += len(pred)
                accs.append(float((pred == z).mean()))
            vels.append(float(r["x_velocity"].mean()))
            final_x.append(float(r["x"][-1] - r["x"][0]))
            lengths.append(len(r["x_velocity"]))
            if ep == 0:
                traces.append({"skill": z, "x": r["x"], "z": r["z"]})
        env.close()
        per_skill.append({"skill": z, "accuracy": float(np.mean(accs)) if accs else None,
                          "velocity": float(np.mean(vels)), "distance": float(np.mean(final_x)),
                          "steps": float(np.mean(lengths))})
    if gen is not None:
        gen.set_state(saved)
    return {"accuracy": correct / max(total, 1) if disc is not None else None, "per_skill": per_skill,
            "traces": traces}


@torch.no_grad()
def policy_entropy(agent: SAC, seed: int, n: int = 256) -> float:
    """Monte-Carlo entropy -E[log pi(a|s)] of the policy on replayed states (nan before any data).

    Draws from a generator of its own, so logging never shifts the agent's random stream.
    """
    if len(agent.buffer) == 0:
        return float("nan")
    g = torch.Generator(device=agent.device).manual_seed(seed)
    obs = agent.buffer.sample(n, g).obs
    noise = torch.randn((obs.shape[0], agent.act_dim), generator=g, device=agent.device)
    _, log_prob = agent.actor.sample(obs, noise)
    return float(-log_prob.mean())


EVAL_STEPS = 250  # the deterministic rollout over which skills are measured (issue 10: velocity over 250 steps)
MOVING = 1.0  # m/s: a skill "moves" when |mean forward velocity| reaches this over the rollout
ALIVE_STEPS = 1000  # the episode over which a body that can fall is watched for how long each skill stands
WALKING = 0.5  # m/s: a skill that can fall "walks" forward at this over EVAL_STEPS steps without falling


def alive_steps(make_env: Callable[[int], gym.Env], agent: SAC, n_skills: int, seed: int,
                steps: int = ALIVE_STEPS) -> list[int]:
    """Steps each skill plays (deterministic actions) before its body falls, of an episode of ``steps``.

    ``make_env(steps)`` builds the source env with that cap; a skill that never falls scores ``steps``."""
    out = []
    for z in range(n_skills):
        env = SkillEnv(make_env(steps), n_skills, skill=z)
        out.append(len(rollout(env, lambda o: agent.act(o, deterministic=True), seed=seed + 1000 * z)["x_velocity"]))
        env.close()
    return out


def walking_skills(per_skill: list[dict[str, Any]]) -> int:
    """How many skills (:func:`evaluate_skills`' rows) go forward at >= :data:`WALKING` m/s over their whole
    :data:`EVAL_STEPS`-step rollout, never falling."""
    return sum(r["velocity"] >= WALKING and r["steps"] >= EVAL_STEPS for r in per_skill)


def walking_metrics(ev: dict[str, Any], alive: list[int]) -> dict[str, float]:
    """The measures of a body that falls: ``skill<z>_alive_steps`` (:func:`alive_steps`) and ``walking_skills``."""
    metrics: dict[str, float] = {f"skill{z}_alive_steps": int(n) for z, n in enumerate(alive)}
    metrics["walking_skills"] = walking_skills(ev["per_skill"])
    return metrics


def skill_metrics(ev: dict[str, Any], ev_sampled: dict[str, Any]) -> dict[str, float]:
    """Flat metrics of :func:`evaluate_skills` results (deterministic and sampled actions).

    Without a discriminator (imported skills) the accuracies are left out, and the sampled actions'
    velocity and distance are given beside the means' (``skill<z>_velocity_sampled``).
    """
    metrics: dict[str, float] = {"moving_skills": sum(abs(r["velocity"]) >= MOVING for r in ev["per_skill"])}
    if ev["accuracy"] is not None:
        metrics = {"disc_accuracy": ev["accuracy"], "disc_accuracy_sampled": ev_sampled["accuracy"], **metrics}
    for row in ev["per_skill"]:
        for key in ("velocity", "distance", "accuracy"):
            if row[key] is not None:
                metrics[f"skill{row['skill']}_{key}"] = row[key]
    if ev["accuracy"] is None:
        for row in ev_sampled["per_skill"]:
            for key in ("velocity", "distance"):
                metrics[f"skill{row['skill']}_{key}_sampled"] = row[key]
    return metrics


def milestone_row(agent: "DIAYNAgent", steps: int, n_skills: int, episodes: int, seed: int,
                  body: str = DEFAULT_BODY) -> dict[str, float]:
    """What a pretraining milestone records: accuracy, how many skills move, each skill's velocity and distance
    (and on a body that falls, how many walk and the steps each plays before it falls over its rollout).

    Only what the skills do: the spectrum of their actions is the pca_fastica stage's (ist.ica), so that no change
    to the decomposition retrains the skills."""
    ev = evaluate_skills(lambda: make_source_env(EVAL_STEPS, body), agent, agent.disc, n_skills, episodes, seed=seed)
    row: dict[str, float] = {"steps": steps, "disc_accuracy": ev["accuracy"],
                             "moving_skills": sum(abs(r["velocity"]) >= MOVING for r in ev["per_skill"])}
    for r in ev["per_skill"]:
        row[f"skill{r['skill']}_velocity"] = r["velocity"]
    for r in ev["per_skill"]:
        row[f"skill{r['skill']}_distance"] = r["distance"]
    if get_body(body).terminate_unhealthy:
        row["walking_skills"] = walking_skills(ev["per_skill"])
        for r in ev["per_skill"]:
            row[f"skill{r['skill']}_steps"] = r["steps"]
    return row


def sac_config(pre: dict, device: str, compile: bool = True) -> SACConfig:
    """The SAC hyperparameters of DIAYN, from the ``pretrain`` params group."""
    return SACConfig(
        hidden_sizes=tuple(pre["hidden_sizes"]), policy_lr=pre["policy_lr"], q_lr=pre["q_lr"],
        gamma=pre["gamma"], tau=pre["tau"], batch_size=pre["batch_size"], buffer_size=pre["buffer_size"],
        learning_starts=pre["learning_starts"], alpha=pre["alpha"], device=device, compile=compile,
        dtype=pre.get("dtype", "float32"),
    )


def make_source_env(episode_steps: int, body: str = DEFAULT_BODY) -> gym.Env:
    """The body's source env with an episode cap of ``episode_steps``."""
    return make_source(episode_steps, body)


def train_diayn(pre: dict, *, seed: int, device: str = "auto", compile: bool = True, checkpoint_path=None,
                progress: bool = True, steps: int | None = None, body: str = DEFAULT_BODY):
    """Train |Z| = ``pre['n_skills']`` DIAYN skills on ``body``'s ``hc``; returns (DIAYNAgent, training result).

    ``steps`` (default ``pre['steps']``) is the total to reach: called again with more steps and the
    same checkpoint, training goes on from where it stopped (at an episode end: as if unbroken).

    The episode log rows carry the SAC episode fields plus the running discriminator accuracy
    and the policy's entropy at the episode's end. Resumes from ``checkpoint_path`` when it exists.
    """
    n = pre["n_skills"]
    env = SkillEnv(make_source_env(pre["episode_steps"], body), n)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)  # the discriminator's initial weights
        disc = Discriminator(n, pre["disc_hidden_sizes"], features=pre.get("disc_features", "full"))
    agent = DIAYNAgent(SOURCE_OBS_DIM + n, env.action_space.shape[0], sac_config(pre, device, compile), seed=seed,
                       disc=disc, disc_lr=pre["disc_lr"], healthy_reward=pre.get("healthy_reward", 0.0))

    def on_episode_end(episodes: list[dict]) -> bool:
        episodes[-1]["disc_accuracy"] = float(agent.accuracy)
        episodes[-1]["entropy"] = policy_entropy(agent, seed=len(episodes))
        return False

    result = train(
        env, agent, pre["steps"] if steps is None else steps, seed=seed, checkpoint_path=checkpoint_path,
        checkpoint_every=pre["checkpoint_every"], episode_info_keys=("skill",),
        progress=get_body(body).pretrain_stage if progress else None,
        postfix=lambda: {"disc_acc": f"{float(agent.accuracy):.2f}"}, stop=on_episode_end,
    )
    env.close()
    return agent, result


def resume_key(pre: dict) -> dict:
    """What a DIAYN checkpoint is keyed by: its params group without how far it trains (``steps``, ``milestones``),
    since training to more steps from a checkpoint goes on as if unbroken (:func:`train_diayn`)."""
    return {k: v for k, v in pre.items() if k not in ("steps", "milestones")}


def save_skills(path, agent: DIAYNAgent, pre: dict, body: str = DEFAULT_BODY) -> None:
    """data/diayn/: the skill policy's actor and the discriminator, rebuildable without the params.

    The cheetah's record names no body (as before bodies existed: the shipped files stay byte for byte);
    any other body's names its own."""
    from ist.io import save_torch

    n = pre["n_skills"]
    save_torch(path / "policy.pt", {"actor": agent.actor.state_dict(), "n_skills": n,
                                    "hidden_sizes": list(pre["hidden_sizes"]), "obs_dim": SOURCE_OBS_DIM + n,
                                    "act_dim": agent.act_dim, **body_record(body)})
    save_torch(path / "discriminator.pt", {"state": agent.disc.state_dict(), "config": agent.disc.config})


def load_skills(path, *, seed: int = 0, device: str = "auto", body: str | None = None) -> tuple[SAC, int]:
    """Rebuild the skill policy pi(a|s,z) from data/diayn/policy.pt: (agent, n_skills).

    ``body``: refuse skills another body learned (:func:`ist.bodies.check_body`); None reads any.

    The agent acts with ``act(obs, deterministic)`` and its ``actor(x)`` gives (mean, log_std). With
    ``pretrain.source: authors`` it is :class:`ist.authors.ImportedSkills` (the authors' six skills,
    unbounded, ``squash = False``); DIAYN's is a :class:`SAC` whose actions are tanh-squashed.
    """
    from ist.io import load_torch

    d = load_torch(path / "policy.pt")
    if body is not None:
        check_body(recorded_body(d), body, str(path / "policy.pt"))
    if d.get("source") == "authors":
        from ist import authors

        return authors.load_record(d, seed=seed), int(d["n_skills"])
    cfg = SACConfig(hidden_sizes=tuple(d["hidden_sizes"]), buffer_size=1, compile=False, device=device)
    agent = SAC(d["obs_dim"], d["act_dim"], cfg, seed=seed)
    agent.actor.load_state_dict(d["actor"])
    return agent, int(d["n_skills"])


def load_discriminator(path, device: str = "cpu") -> Discriminator:
    from ist.io import load_torch

    d = load_torch(path / "discriminator.pt")
    disc = Discriminator(**d["config"])
    disc.load_state_dict(d["state"])
    return disc.to(device)
