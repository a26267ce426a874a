"""Success before learning: every method's untrained policy, and uniform random actions, on every Table 1 level.

A run's first episodes are played before it has learnt anything. How often can they succeed? Each
method's policy is built exactly as a study run builds it (:func:`ist.transfer.run_population`): its
networks are those of ``SAC(obs_dim, act_dim, ist.transfer.sac_config(transfer), seed=run_seed(seed,
level))``, the member a :class:`ist.sac.PopulationSAC` starts with, and its skills (none for ``sac``;
zeros for ``bias``) the study's, on its inputs and input bound, seeing ``transfer.skill_obs``. It plays
the way the training loop (:mod:`ist.sac.loop`) plays an episode that begins at step 0: uniform actions in
[-1, 1] of the policy's output space (the method's [alpha, b] or scores, through its skills) while the
step count is below ``transfer.learning_starts``, then samples of the policy, tanh(mean + std * noise),
here never updated; the skills sample their actions from the wrapper's generator, reseeded at each reset,
as in training; an episode lasts the method's cap (``transfer.max_steps``) or ends at success. So each
episode is the run's episode 0 with learning switched off. ``random`` plays uniform actions in the target
env's own action space for the IST cap.

Episode ``e`` of a run (seed, level) starts from the run's own reset seed of its episode ``e``
(:func:`ist.sac.loop.episode_seed`); its warm-up actions and its policy noise come from generators of its
own (:func:`episode_generators`), so that the episodes of a policy play in lockstep as one batch (one
batched forward of the actor and of the skills a step, :func:`lockstep`) and each plays as it would alone.

:func:`write_seeds` keeps the rows for :mod:`ist.study.before_learning`, which sets the paper's cells against them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import torch

from ist.params import ParamError, level_name

#: the rollouts' file (stage untrained_rollouts), read by stage untrained (ist.study.before_learning): one row a
#: (policy, level, seed), random's seed empty
SEED_COLUMNS = ("policy", "family", "level", "seed", "episodes", "successes")
RANDOM = "random"
#: the policies measured, in the table's order: (method, the study whose params and inputs build it)
PLAN = (("ist_published", "authors"), ("bias", "authors"), ("pst", "authors"), ("pss", "authors"),
        ("ist", "first"), ("sac", "first"))
#: the tag that keeps an episode's own generators apart from every other stream of the run (its reset seed)
STREAM_TAG = 20_200_419
#: the cap of the random policy's episodes: the target envs' registered cap, IST's, PST's and SAC's
RANDOM_CAP_METHOD = "ist"


def episode_generators(member_seed: int, episode: int) -> tuple[np.random.Generator, torch.Generator]:
    """Episode ``episode``'s own (numpy, torch) generators of the run whose generators start at ``member_seed``:
    uniform warm-up actions from the first, policy noise from the second."""
    a, b = np.random.SeedSequence([int(member_seed), int(episode), STREAM_TAG]).generate_state(2)
    return np.random.default_rng(int(a)), torch.Generator().manual_seed(int(b))


def lockstep(envs: Sequence, reset_seeds: Sequence[int], act: Callable[[np.ndarray, list[int], int], np.ndarray],
             before_step: Callable[[list[int]], None] | None = None) -> list[dict[str, Any]]:
    """One episode on each env, all stepped together until every one has ended; one row an env.

    ``act(obs, live, t)`` gives the env actions (len(live), act_dim) of the live envs (their rows of the
    last observations ``obs``) at episode step ``t``; ``before_step(live)`` runs just before they step
    (the skills' batched forward). Returns ``success`` (the last step's ``info["success"]``), ``return``
    and ``length`` of each episode.
    """
    if len(envs) != len(reset_seeds):
        raise ValueError(f"lockstep: {len(envs)} envs for {len(reset_seeds)} reset seeds")
    obs = np.stack([env.reset(seed=int(s))[0] for env, s in zip(envs, reset_seeds, strict=True)])
    n = len(envs)
    done, success = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    ret, length = np.zeros(n), np.zeros(n, dtype=int)
    t = 0
    while not done.all():
        live = np.flatnonzero(~done).tolist()
        actions = act(obs[live], live, t)
        if before_step is not None:
            before_step(live)
        for row, i in enumerate(live):
            o, r, terminated, truncated, info = envs[i].step(actions[row])
            obs[i], ret[i], length[i] = o, ret[i] + float(r), length[i] + 1
            if terminated or truncated:
                done[i], success[i] = True, bool(info.get("success", False))
        t += 1
    return [{"success": bool(s), "return": float(r), "length": int(n_)} for s, r, n_ in zip(success, ret, length, strict=True)]


def method_skills(method: str, params: Mapping[str, Any], inputs_dir: str | Path):
    """The skills a study run of ``method`` composes or selects (None for ``sac``), as the run loads them:
    the study's inputs (``inputs_dir``: its distilled skills, its primitive skills in ``diayn/``), their input
    bound clipped at ``transfer.input_clip``, ``bias``'s IST |Z^| zero skills."""
    from ist import runs, transfer
    from ist.study import inputs

    tp = params["transfer"]
    bound = inputs.bound(inputs_dir, tp["input_clip"]) if method in runs.BOUNDED else None
    return transfer.load_skills(method, inputs=bound, skills_dir=inputs_dir, diayn_dir=Path(inputs_dir) / "diayn",
                                device="cpu", bias_skills=runs.bias_skills(dict(params)))


def initial_agent(method: str, params: Mapping[str, Any], family: str, geometry: Mapping[str, float], seed: int,
                  obs_dim: int, act_dim: int):
    """The run's (method, level, ``seed``) agent before any update: the networks its PopulationSAC member starts
    with (``run_seed(seed, level)``; the buffer, never used here, of one transition)."""
    from ist import transfer

    cfg = dataclasses.replace(transfer.sac_config(params["transfer"], "cpu", compile=False), buffer_size=1)
    return transfer.SAC(obs_dim, act_dim, cfg, seed=transfer.run_seed(seed, level_name(family, dict(geometry))))


def method_envs(method: str, params: Mapping[str, Any], family: str, geometry: Mapping[str, float], n: int, skills):
    """``n`` target envs of the level as the run's policy sees them (its cap, its skills' wrapper)."""
    from ist import transfer
    from ist.study.plan import episode_cap

    tp = params["transfer"]
    return [transfer.make_method_env(method, family, dict(geometry), episode_cap(tp, method), skills=skills,
                                     skill_obs=tp["skill_obs"]) for _ in range(n)]


def method_episodes(method: str, params: Mapping[str, Any], family: str, geometry: Mapping[str, float], seed: int,
                    episodes: Sequence[int], *, skills=None, inputs_dir: str | Path | None = None,
                    envs: Sequence | None = None, warmup: int | None = None) -> list[dict[str, Any]]:
    """The episodes ``episodes`` (indices) of the untrained run (method, level, ``seed``), played in lockstep.

    ``params``: the study's; ``skills`` (else loaded from ``inputs_dir``: :func:`method_skills`) and ``envs``
    (one an episode: :func:`method_envs`) may be shared between calls. ``warmup``: the steps of uniform
    policy-space actions before the policy samples (default ``transfer.learning_starts``, as the loop).
    One row an episode: ``episode``, ``success``, ``return``, ``length``.
    """
    from ist import transfer
    from ist.sac.loop import _to_env_action, episode_seed

    tp = params["transfer"]
    warmup = int(tp["learning_starts"]) if warmup is None else int(warmup)
    if skills is None and method != "sac":
        if inputs_dir is None:
            raise ValueError(f"{method}: give its skills or the study's inputs_dir")
        skills = method_skills(method, params, inputs_dir)
    envs = list(envs) if envs is not None else method_envs(method, params, family, geometry, len(episodes), skills)
    envs = envs[:len(episodes)]
    if len(envs) < len(episodes):
        raise ValueError(f"method_episodes: {len(envs)} envs for {len(episodes)} episodes")
    obs_dim, act_dim = envs[0].observation_space.shape[0], envs[0].action_space.shape[0]
    agent = initial_agent(method, params, family, geometry, seed, obs_dim, act_dim)
    gens = [episode_generators(agent.seed, e) for e in episodes]
    spaces = [env.action_space for env in envs]

    @torch.no_grad()
    def act(obs: np.ndarray, live: list[int], t: int) -> np.ndarray:
        if t < warmup:  # the loop's warm-up: agent.random_actions, uniform in [-1, 1]
            a = np.stack([gens[i][0].uniform(-1.0, 1.0, act_dim).astype(np.float32) for i in live])
        else:  # the loop's policy actions: SAC.act, stochastic
            mean, log_std = agent.actor(torch.as_tensor(obs, dtype=torch.float32))
            noise = torch.stack([torch.randn((act_dim,), generator=gens[i][1]) for i in live])
            a = torch.tanh(mean + log_std.exp() * noise).numpy()
        return np.stack([_to_env_action(a[row], spaces[i]) for row, i in enumerate(live)])

    before = (lambda live: transfer.batch_skill_actions(envs, live)) if skills is not None else None
    seeds = [episode_seed(agent.seed, e) for e in episodes]
    rows = lockstep(envs, seeds, act, before)
    return [{"episode": int(e), **r} for e, r in zip(episodes, rows, strict=True)]


def random_episodes(family: str, geometry: Mapping[str, float], episodes: Sequence[int], cap: int,
                    seed: int = 0, envs: Sequence | None = None) -> list[dict[str, Any]]:
    """Episodes of uniform actions in the target env's action space, from the reset seeds of seed ``seed``'s
    run on the level (its episodes ``episodes``), at most ``cap`` steps; rows as :func:`method_episodes`."""
    from ist import envs as ist_envs
    from ist import transfer
    from ist.sac.loop import episode_seed

    member_seed = transfer.run_seed(seed, level_name(family, dict(geometry)))
    envs = list(envs) if envs is not None else [ist_envs.make(family, max_steps=cap, **geometry) for _ in episodes]
    envs = envs[:len(episodes)]
    gens = [episode_generators(member_seed, e)[0] for e in episodes]

    def act(obs: np.ndarray, live: list[int], t: int) -> np.ndarray:
        return np.stack([gens[i].uniform(envs[i].action_space.low, envs[i].action_space.high).astype(
            envs[i].action_space.dtype) for i in live])

    rows = lockstep(envs, [episode_seed(member_seed, e) for e in episodes], act)
    return [{"episode": int(e), **r} for e, r in zip(episodes, rows, strict=True)]


def untrained(studies: Mapping[str, tuple[Mapping[str, Any], str | Path]], episodes: int = 100,
              plan: Sequence[tuple[str, str]] = PLAN, log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Every policy of ``plan`` on every level, each seed's ``episodes`` episodes; then ``random``.

    ``studies``: each study's (params, inputs dir) by name (``first``, ``authors``); the levels and seeds are
    the first study's (``envs``, ``study.seeds``; the authors' the same). One row a (policy, level, seed):
    ``policy``, ``family``, ``level``, ``geometry``, ``seed`` (None for random), ``episodes``, ``successes``.
    """
    from ist.params import target_levels
    from ist.study.plan import episode_cap

    if episodes < 1:
        raise ParamError(f"episodes: the episodes a policy and level must be >= 1, got {episodes}")
    unknown = sorted({s for _, s in plan} - set(studies))
    if unknown:
        raise ParamError(f"study: {unknown[0]!r} is not given; allowed: {', '.join(studies)}")
    first_params = studies["first"][0] if "first" in studies else next(iter(studies.values()))[0]
    for name, (p, _) in studies.items():
        if p["envs"] != first_params["envs"] or p["study"]["seeds"] != first_params["study"]["seeds"]:
            raise ParamError(f"envs, study.seeds: the {name} study's differ from the first's; the table pools them")
    levels = target_levels({**first_params, "transfer": {**first_params["transfer"], "env": "all"}})
    seeds = list(first_params["study"]["seeds"])
    ids = list(range(episodes))
    rows = []
    for method, study in plan:
        params, inputs_dir = studies[study]
        skills = method_skills(method, params, inputs_dir) if method != "sac" else None
        for family, geometry in levels:
            envs = method_envs(method, params, family, geometry, episodes, skills)
            for seed in seeds:
                eps = method_episodes(method, params, family, geometry, seed, ids, skills=skills, envs=envs)
                rows.append(_row(method, family, geometry, seed, eps))
                log(f"untrained {method} {rows[-1]['level']} seed {seed}: {rows[-1]['successes']}/{episodes}")
            for env in envs:
                env.close()
    cap = episode_cap(first_params["transfer"], RANDOM_CAP_METHOD)
    for family, geometry in levels:
        rows.append(_row(RANDOM, family, geometry, None, random_episodes(family, geometry, ids, cap)))
        log(f"untrained random {rows[-1]['level']}: {rows[-1]['successes']}/{episodes}")
    return rows


def _row(policy: str, family: str, geometry: Mapping[str, float], seed: int | None, eps: list[dict]) -> dict:
    return {"policy": policy, "family": family, "level": level_name(family, dict(geometry)),
            "geometry": dict(geometry), "seed": seed, "episodes": len(eps), "successes": sum(e["success"] for e in eps)}


def write_seeds(rows: Iterable[Mapping[str, Any]], path: str | Path) -> None:
    """Write :func:`untrained`'s rows as the rollouts' csv (:data:`SEED_COLUMNS`), in their order."""
    from ist.io import write_text

    lines = [",".join(SEED_COLUMNS)]
    for r in rows:
        lines.append(",".join("" if r[k] is None else str(r[k]) for k in SEED_COLUMNS))
    write_text(path, "\n".join(lines) + "\n")


def read_seeds(path: str | Path) -> list[dict[str, Any]]:
    """The rows :func:`write_seeds` wrote (counts and seeds as ints, random's seed None), in the file's order."""
    import csv

    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != SEED_COLUMNS:
            raise ValueError(f"{path}: columns {reader.fieldnames}, expected {list(SEED_COLUMNS)}; "
                             f"rerun dvc repro study/dvc.yaml:untrained_rollouts")
        return [{"policy": r["policy"], "family": r["family"], "level": r["level"],
                 "seed": None if r["seed"] == "" else int(r["seed"]), "episodes": int(r["episodes"]),
                 "successes": int(r["successes"])} for r in reader]
