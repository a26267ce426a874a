"""The training loop: :func:`train` (one learner) and :func:`train_population` (M) share :func:`_train_loop`.

The loop reads top to bottom like CleanRL's: act (uniform warm-up, then the policy), step the
envs, store the transitions, learn, then the end-of-episode bookkeeping (record, checkpoint,
stop, reset). Its helpers below it hold what is not the algorithm: argument checks, checkpoint
files, the progress bar, the update clock and the results.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np

from ist.io import load_torch, save_torch
from ist.sac.agent import SAC, _clone_tree
from ist.sac.buffer import Batch
from ist.sac.population import PopulationSAC


@dataclass
class TrainResult:
    """What :func:`train` reports (for a population: one per member); ``episodes`` has one dict per finished episode."""

    episodes: list[dict] = field(default_factory=list)
    steps: int = 0
    updates: int = 0
    updates_per_s: float = 0.0  # gradient steps per second of wall time since the first update (this call)
    steps_per_s: float = 0.0  # env steps per second of this call
    seconds: float = 0.0  # wall time of this call
    final_return: float = float("nan")  # mean return of the last 10 finished episodes
    compile_seconds: float = 0.0  # wall time of the first update of this call (compilation when compile=True)


def episode_seed(seed: int, episode: int) -> int:
    """The ``env.reset`` seed of an episode, a deterministic function of (run seed, episode index)."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


def _to_env_action(a: np.ndarray, space: gym.spaces.Box) -> np.ndarray:
    """Rescale a policy action in [-1, 1] to the env's Box bounds."""
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    return (low + (a.astype(np.float64) + 1.0) * 0.5 * (high - low)).astype(space.dtype)


def check_box_action_space(env: gym.Env) -> gym.spaces.Box:
    """The env's action space, which must be a bounded ``gymnasium.spaces.Box``."""
    space = env.action_space
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"SAC needs a continuous action space (gymnasium.spaces.Box), got {space!r}")
    if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
        raise ValueError(f"SAC needs a bounded Box action space (finite low/high), got {space!r}")
    return space


def _final_return(episodes: list[dict]) -> float:
    last = episodes[-10:]
    return float(np.mean([e["return"] for e in last])) if last else float("nan")


def train(env: gym.Env, agent: SAC, total_steps: int, *, seed: int = 0,
          relabel: Callable[[Batch], Batch] | None = None,
          extra_state: dict[str, Any] | None = None,
          checkpoint_path: str | Path | None = None, checkpoint_every: int = 10_000,
          episode_info_keys: Sequence[str] = ("success",),
          progress: str | None = None,
          postfix: Callable[[], dict] | None = None,
          stop: Callable[[list[dict]], bool] | None = None) -> TrainResult:
    """Run SAC on ``env`` for ``total_steps`` env steps (resuming from ``checkpoint_path`` if it exists).

    Before ``agent.config.learning_starts`` steps actions are uniform in [-1, 1]; afterwards the
    stochastic policy acts and ``updates_per_step`` gradient steps follow each env step, each on a
    sampled batch passed through ``relabel`` first (if given). Policy actions are rescaled to the
    env's Box bounds; the buffer stores the policy-space action. Episode ``i`` starts with
    ``env.reset(seed=episode_seed(seed, i))``, so a resumed run needs no env state.

    Checkpoints (atomic, ``ist.io.save_torch``) are written at the first episode end after every
    ``checkpoint_every`` steps and at the end of the call; they hold the agent's state, each
    ``extra_state`` object's ``state_dict()``, the episode list and the counters. A run killed and
    restarted with the same arguments ends with the same weights as an unbroken one (on CPU).
    Asking a finished checkpoint for more steps continues from a fresh episode.
    ``stop(episodes)`` is called at every episode end; a true result ends training.
    """
    return _train_loop([env], agent, total_steps, [seed], relabel=relabel, extra_state=extra_state,
                       checkpoint_path=checkpoint_path, checkpoint_every=checkpoint_every,
                       episode_info_keys=episode_info_keys, progress=progress, postfix=postfix, stop=[stop])[0]


def train_population(envs: Sequence[gym.Env], agent: PopulationSAC, total_steps: int, *,
                     checkpoint_path: str | Path | None = None, checkpoint_every: int = 10_000,
                     episode_info_keys: Sequence[str] = ("success",), progress: str | None = None,
                     stop: Callable[[list[dict]], bool] | Sequence[Callable | None] | None = None,
                     relabel: Callable[[Batch], Batch] | None = None,
                     before_step: Callable[[list[int]], None] | None = None) -> list[TrainResult]:
    """:func:`train` for a population: member ``i`` learns on ``envs[i]`` with seed ``agent.seeds[i]``.

    Every member follows :func:`train`'s rules on its own: its own step and episode counters,
    warm-up, episode seeds ``episode_seed(agent.seeds[i], e)`` and ``stop`` (one callable for all,
    or one per member). The members step their envs together and one batched gradient step serves
    all members past their warm-up; a member that stopped is left out of every later step. A
    checkpoint holds, for each member, a snapshot taken at that member's own first episode end
    after every ``checkpoint_every`` of its steps, so members whose episodes end at different
    steps resume exactly too. A member that finished is set aside (``agent.set_active``), so the
    update computes only the members still running (compiled, padded with finished ones up to one of
    a few slot counts: ``PopulationSAC``). ``relabel`` sees the stacked (slots, B, ·) batch.
    ``before_step(live)``, if given, is called with the live members' indices just before their
    envs step (the transfer methods evaluate all members' skills there in one batched forward).
    """
    if len(envs) != agent.members:
        raise ValueError(f"train_population: {len(envs)} envs for a population of {agent.members} members")
    stops = list(stop) if isinstance(stop, (list, tuple)) else [stop] * agent.members
    return _train_loop(list(envs), agent, total_steps, agent.seeds, relabel=relabel, checkpoint_path=checkpoint_path,
                       checkpoint_every=checkpoint_every, episode_info_keys=episode_info_keys, progress=progress,
                       stop=stops, before_step=before_step)


def _train_loop(envs: list[gym.Env], agent: SAC, total_steps: int, seeds: Sequence[int], *,
                relabel, checkpoint_path, checkpoint_every: int, episode_info_keys: Sequence[str],
                progress: str | None, stop: list, extra_state: dict[str, Any] | None = None,
                postfix: Callable[[], dict] | None = None,
                before_step: Callable[[list[int]], None] | None = None) -> list[TrainResult]:
    """The one SAC training loop, for one learner or a population (see :func:`train`)."""
    extra_state = extra_state or {}
    _check_loop_args(agent, total_steps, checkpoint_every, extra_state)
    cfg = agent.config
    members = [_Member(env, _action_space(env, agent), int(seed), st) for env, seed, st in zip(envs, seeds, stop, strict=True)]
    checkpoints = _Checkpoints(checkpoint_path, agent, members, extra_state)
    checkpoints.restore()
    steps_at_start = [m.step for m in members]
    for m in members:
        m.live = not (m.step >= total_steps or (m.stop is not None and bool(m.episodes) and m.stop(m.episodes)))
    if not any(m.live for m in members):  # a finished checkpoint: nothing to do
        t = time.perf_counter()
        return _results(members, agent, steps_at_start, t, t, _UpdateClock())

    bar = _ProgressBar(progress, total_steps, members, agent, postfix)
    clock = _UpdateClock()
    t_start = time.perf_counter()
    for m in members:
        m.next_checkpoint = _next_checkpoint(m.step, checkpoint_every)
        if m.live:
            m.start_episode()
    live = [i for i, m in enumerate(members) if m.live]
    try:
        agent.set_active(live)  # members already done (a resumed checkpoint) are not computed
        while live:

            # 1. act: uniform actions during a member's warm-up, its stochastic policy afterwards
            actions = _actions(agent, members, live, cfg.learning_starts)

            # 2. step every live env; the buffer stores the policy-space action and `terminated`
            #    only (time-limit truncations bootstrap)
            if before_step is not None:
                before_step(live)
            ended: dict[int, tuple[bool, dict]] = {}
            stored = ([], [], [], [], [])  # obs, action, reward, next obs, terminated of each live member
            for i in live:
                m = members[i]
                next_obs, reward, terminated, truncated, info = m.env.step(_to_env_action(actions[i], m.space))
                for column, v in zip(stored, (m.obs, actions[i], float(reward), next_obs, bool(terminated)), strict=True):
                    column.append(v)
                m.obs = next_obs
                m.step += 1
                m.ep_return += float(reward)
                m.ep_length += 1
                ended[i] = (terminated or truncated, info)
            agent.store_many(live, *stored)

            # 3. learn: one batched gradient step of every member past its warm-up, updates_per_step times
            learners = [i for i in live if members[i].step > cfg.learning_starts]
            if learners:
                for _ in range(cfg.updates_per_step):
                    clock.learn(agent, learners, relabel)

            # 4. episode ends: record, checkpoint every checkpoint_every steps, stop or reset
            for i in live:
                m = members[i]
                done, info = ended[i]
                if done:
                    _record_episode(m, info, episode_info_keys)
                    if m.step >= m.next_checkpoint:
                        checkpoints.write([i])
                        m.next_checkpoint = _next_checkpoint(m.step, checkpoint_every)
                    if m.stop is not None and m.stop(m.episodes):
                        m.live = False
                        continue
                    m.start_episode()
                if m.step >= total_steps:
                    m.live = False

            bar.show()
            if not all(members[i].live for i in live):  # a run finished: the others step at their own cost
                live = [i for i in live if members[i].live]
                agent.set_active(live)
        checkpoints.write(range(len(members)))
    finally:
        agent.set_active(range(len(members)))  # the agent leaves the loop whole, as it came
        bar.close()
    return _results(members, agent, steps_at_start, t_start, time.perf_counter(), clock)


# ----------------------------------------------------------------------------- the loop's helpers


@dataclass
class _Member:
    """One learner's place in the loop: its env, counters, episodes and last checkpoint snapshot."""

    env: gym.Env
    space: gym.spaces.Box
    seed: int
    stop: Callable[[list[dict]], bool] | None
    episodes: list[dict] = field(default_factory=list)
    step: int = 0
    episode: int = 0
    snapshot: dict | None = None
    live: bool = True
    obs: Any = None
    ep_return: float = 0.0
    ep_length: int = 0
    next_checkpoint: int = 0  # the step count at or after which the next episode end writes a checkpoint

    def start_episode(self) -> None:
        """Reset the env with the episode's seed (a function of run seed and episode index)."""
        self.obs, _ = self.env.reset(seed=episode_seed(self.seed, self.episode))
        self.ep_return, self.ep_length = 0.0, 0


def _check_loop_args(agent: SAC, total_steps: int, checkpoint_every: int, extra_state: dict[str, Any]) -> None:
    if total_steps < 0:
        raise ValueError(f"total_steps must be >= 0, got {total_steps!r}")
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every!r}")
    if extra_state and agent.members != 1:
        raise ValueError("extra_state is checkpointed with a single learner's snapshot; use it with one member")


def _action_space(env: gym.Env, agent: SAC) -> gym.spaces.Box:
    """The env's bounded Box action space, which must match the agent's action size."""
    space = check_box_action_space(env)
    if space.shape != (agent.act_dim,):
        raise ValueError(f"env action shape {space.shape} does not match agent act_dim={agent.act_dim}")
    return space


def _next_checkpoint(step: int, every: int) -> int:
    """The first multiple of ``every`` after ``step``."""
    return (step // every + 1) * every


def _actions(agent: SAC, members: list[_Member], live: list[int], learning_starts: int) -> np.ndarray:
    """Actions (M, act_dim) in [-1, 1]: uniform for live members still warming up, the policy's for the others."""
    warm = [i for i in live if members[i].step < learning_starts]
    acting = [i for i in live if members[i].step >= learning_starts]
    actions = agent.random_actions(warm) if warm else None
    if acting:
        obs = np.stack([m.obs if m.obs is not None else np.zeros(agent.obs_dim) for m in members])
        pol = agent.policy_actions(obs, acting)
        actions = pol if actions is None else np.where(np.isin(np.arange(len(members)), acting)[:, None],
                                                       pol, actions)
    return actions


def _record_episode(m: _Member, info: dict, episode_info_keys: Sequence[str]) -> None:
    """Append the member's finished episode (return, length and the listed ``info`` keys) and count it."""
    ep = {"episode": m.episode, "step": m.step, "return": m.ep_return, "length": m.ep_length}
    for k in episode_info_keys:
        v = info.get(k, 0)
        if isinstance(v, (bool, np.bool_)):
            ep[k] = int(v)
        elif isinstance(v, (int, float, np.number)):
            ep[k] = float(v)
        else:  # plain containers only, so the checkpoint loads with weights_only=True
            ep[k] = np.asarray(v).tolist()
    m.episodes.append(ep)
    m.episode += 1


class _Checkpoints:
    """The loop's checkpoint file: one snapshot per member, each taken at that member's own episode end."""

    def __init__(self, path: str | Path | None, agent: SAC, members: list[_Member],
                 extra_state: dict[str, Any]) -> None:
        self.path = Path(path) if path is not None else None
        self.agent, self.members, self.extra_state = agent, members, extra_state

    def write(self, which: Sequence[int]) -> None:
        """Snapshot the members in ``which`` (deep copies) and write every member's latest snapshot."""
        if self.path is None:
            return
        for i in which:
            m = self.members[i]
            m.snapshot = {"agent": self.agent.member_state_dict(i), "episodes": [dict(e) for e in m.episodes],
                          "step": m.step, "episode": m.episode,
                          "extra": {k: _clone_tree(o.state_dict()) for k, o in self.extra_state.items()}}
        save_torch(self.path, {"members": [m.snapshot for m in self.members]})

    def restore(self) -> None:
        """Load each member's snapshot (agent, extra state, episodes, counters) if the file exists."""
        if self.path is None or not self.path.exists():
            return
        ck = load_torch(self.path, map_location=self.agent.device)
        if "members" not in ck:
            raise ValueError(f"checkpoint {self.path} was written by an older ist.sac (no per-member "
                             "snapshots); delete it to start this run over")
        if len(ck["members"]) != len(self.members):
            raise ValueError(f"checkpoint {self.path} holds {len(ck['members'])} members, not {len(self.members)}")
        for i, (m, snap) in enumerate(zip(self.members, ck["members"], strict=True)):
            if snap is None:
                continue
            self.agent.load_member_state_dict(i, snap["agent"])
            for name, obj in self.extra_state.items():
                obj.load_state_dict(snap["extra"][name])
            m.episodes, m.step, m.episode, m.snapshot = list(snap["episodes"]), int(snap["step"]), int(snap["episode"]), snap


class _ProgressBar:
    """The optional tqdm bar: env steps of all members, refreshed every 1,000 steps and at the end."""

    def __init__(self, desc: str | None, total_steps: int, members: list[_Member], agent: SAC,
                 postfix: Callable[[], dict] | None) -> None:
        self.members, self.agent, self.postfix = members, agent, postfix
        self.last_shown = 0
        self.bar = None
        if desc is not None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total_steps * len(members), initial=sum(m.step for m in members), desc=desc,
                            unit="step", dynamic_ncols=True)

    def show(self) -> None:
        if self.bar is None:
            return
        members = self.members
        n = sum(m.step for m in members)
        if n - self.last_shown < 1000 and any(m.live for m in members):
            return
        self.bar.update(n - self.bar.n)
        self.last_shown = n
        rets = [_final_return(m.episodes) for m in members if m.episodes]
        shown = {"ret10": f"{np.mean(rets):.1f}" if rets else "nan", "alpha": f"{self.agent.alpha:.3g}"}
        if len(members) > 1:
            shown["live"] = f"{sum(m.live for m in members)}/{len(members)}"
        if self.postfix is not None:
            shown.update(self.postfix())
        self.bar.set_postfix(shown, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@dataclass
class _UpdateClock:
    """Times the gradient steps of one call; the first (compiling) one is timed apart and left out of the rate."""

    first: float | None = None  # perf_counter at the start of the first update
    compile_seconds: float = 0.0
    calls: int = 0

    def learn(self, agent: SAC, learners: list[int], relabel: Callable[[Batch], Batch] | None) -> None:
        if self.first is None:
            self.first = time.perf_counter()
            agent.learn(learners, relabel)
            self.compile_seconds = time.perf_counter() - self.first
        else:
            agent.learn(learners, relabel)
        self.calls += 1

    def rate(self, t_end: float) -> float:
        """Gradient steps per second after the first."""
        if self.first is None or self.calls <= 1:
            return 0.0
        return (self.calls - 1) / max(t_end - self.first - self.compile_seconds, 1e-9)


def _results(members: list[_Member], agent: SAC, steps_at_start: list[int], t_start: float, t_end: float,
             clock: _UpdateClock) -> list[TrainResult]:
    seconds = t_end - t_start
    return [TrainResult(episodes=m.episodes, steps=m.step, updates=agent.member_updates[i],
                        updates_per_s=clock.rate(t_end),
                        steps_per_s=(m.step - steps_at_start[i]) / max(seconds, 1e-9), seconds=seconds,
                        final_return=_final_return(m.episodes), compile_seconds=clock.compile_seconds)
            for i, m in enumerate(members)]
