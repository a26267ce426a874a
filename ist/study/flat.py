"""SAC on a body's flat ground: how many env steps it needs before it walks, and which hurdles that gait passes.

The sizes of a study on a body that falls (``ist study flat``): its budget in env steps, and its hurdle levels,
such that a walking gait can pass the obstacle, but not trivially. For each seed, SAC with the ``transfer``
hyperparameters of a params file (the study's) learns on the body's source env (Walker2d-v5: its own reward,
its episode ending when it falls), capped at ``transfer.max_steps.sac`` steps an episode, for a number of env
steps; then its final policy (seeing the 17 floats of the skills' terrain view, which on flat ground are the
source env's) plays flat ground and the hurdle family at each candidate height, with its mean action and with
actions sampled as in training: a hurdle's rate beside flat ground's tells the obstacle from the gait.

Output, below ``out`` (default ``<study root>/flat``)::

    seed<s>/episodes.tsv   one row a training episode: episode, step, return, length, distance (m), velocity (m/s)
    seed<s>/summary.json   body, steps, the step by which it walks (:func:`walking_step`), the transfer params
                           it trained with and the run's record (commit, CPU, ...)
    seed<s>/policy.pt      the final policy (ist.transfer.save_policy)
    hurdles.csv            seed, d, h, actions, episodes, success_rate: the final policies on flat ground (h = 0:
                           reaching d standing) and on each candidate hurdle

A run stopped part way resumes from its checkpoint (data/.checkpoints) in the same work tree.
"""

from __future__ import annotations

import hashlib
import json
from functools import partial
from pathlib import Path
from typing import Any, Sequence

import numpy as np

WALK_STEPS = 250  # an episode "walks" when it lasts this many steps (2 s on Walker2d) ...
WALK_SPEED = 0.5  # ... at this mean forward velocity (m/s): the DIAYN skills' bar (ist.diayn.WALKING)
WINDOW = 10  # episodes: SAC walks once half of this many consecutive episodes walk
ACTIONS = ("deterministic", "sampled")  # how the final policy acts on the hurdles: its mean, or as in training


def walks(row: dict[str, Any], min_steps: int = WALK_STEPS, speed: float = WALK_SPEED) -> bool:
    """Whether one episode row (``length``, ``velocity``) walked: at least ``min_steps`` steps at ``speed`` m/s."""
    return int(row["length"]) >= min_steps and float(row["velocity"]) >= speed


def walking_step(rows: Sequence[dict[str, Any]], window: int = WINDOW, share: float = 0.5,
                 min_steps: int = WALK_STEPS, speed: float = WALK_SPEED) -> int | None:
    """The env step (``step`` of the episode's end) at which, for the first time, at least ``share`` of the last
    ``window`` episodes walked (:func:`walks`); None if that never happened."""
    for i in range(window - 1, len(rows)):
        last = rows[i - window + 1:i + 1]
        if sum(walks(r, min_steps, speed) for r in last) >= share * window:
            return int(rows[i]["step"])
    return None


def episode_rows(episodes: Sequence[dict[str, Any]], dt: float) -> list[dict[str, Any]]:
    """The training log of :func:`ist.sac.train` (``x_position`` recorded at each episode's end) as rows: the
    distance from the start (x starts at 0 up to the reset noise) and the mean velocity over the episode."""
    rows = []
    for i, e in enumerate(episodes):
        distance = float(e["x_position"])
        rows.append({"episode": i, "step": int(e["step"]), "return": float(e["return"]), "length": int(e["length"]),
                     "distance": distance, "velocity": distance / (int(e["length"]) * dt)})
    return rows


def train_flat(params: dict, seed: int, steps: int, *, progress: str | None = "flat", checkpoint: bool = True):
    """SAC with ``params['transfer']`` on the source env of ``params['body']`` for ``steps`` env steps; returns
    (agent, training episodes as :func:`episode_rows`)."""
    from ist import envs, pipeline, transfer
    from ist.bodies import body_of
    from ist.sac import SAC, train

    body, tp = body_of(params), params["transfer"]
    cap = tp["max_steps"]["sac"] if isinstance(tp["max_steps"], dict) else tp["max_steps"]
    env = envs.make("hc", body=body.name, max_steps=cap)
    run_seed = transfer.run_seed(seed, f"flat-{body.name}")
    agent = SAC(env.observation_space.shape[0], env.action_space.shape[0],
                transfer.sac_config(tp, params["device"], params["compile"]), seed=run_seed)
    path = None
    if checkpoint:
        key = json.dumps([body.name, tp, seed, steps, cap], sort_keys=True, default=str)
        path = pipeline.CHECKPOINT_DIR / f"flat-{hashlib.sha1(key.encode()).hexdigest()[:12]}.pt"
        path.parent.mkdir(parents=True, exist_ok=True)
    result = train(env, agent, steps, seed=run_seed, checkpoint_path=path, checkpoint_every=tp["checkpoint_every"],
                   episode_info_keys=("x_position",), progress=progress)
    env.close()
    if path is not None:
        path.unlink(missing_ok=True)
    return agent, episode_rows(result.episodes, body.dt)


def reached(xs: Sequence[float], fell: bool, d: float) -> bool:
    """Flat ground's success: the torso x (one value a step) reaches ``d`` at a step the body still stands; the
    last step of an episode that ended by a fall (``fell``) does not count, as the hurdle env's rule has it."""
    standing = list(xs[:-1]) if fell else list(xs)
    return any(x >= d for x in standing)


def _act(agent, terrain_body: str | None, deterministic: bool, obs: np.ndarray) -> np.ndarray:
    """The flat policy's action: on the source env's observation as it is, on a target's through the skills'
    terrain view of ``terrain_body``."""
    from ist import envs

    view = obs if terrain_body is None else envs.skill_observation(obs, "terrain", terrain_body)
    return agent.act(view, deterministic=deterministic)


def hurdle_rates(agent, body: str, d: float, heights: Sequence[float], episodes: int, seed: int,
                 max_steps: int, actions: Sequence[str] = ACTIONS) -> list[dict[str, Any]]:
    """The flat policy on the hurdle family at finish line ``d`` and each height (0: the body's flat ground, where
    success is reaching ``d`` standing: :func:`reached`), with each kind of ``actions``: ``deterministic`` (the
    policy's mean) and ``sampled`` (as in training, the agent's generator seeded by the episode). Its success rate
    over ``episodes`` episodes, reset seeds ``seed + i``. It sees the skills' terrain view of the target
    observation, the 17 floats it learned on (on flat ground: the source env's)."""
    from ist import envs
    from ist.rollout import rollout

    bad = [kind for kind in actions if kind not in ACTIONS]
    if bad:
        raise ValueError(f"actions must be among {', '.join(ACTIONS)}, got {bad[0]!r}")
    out = []
    for h in heights:
        env = envs.make("hc", body=body, max_steps=max_steps) if h == 0 else \
            envs.make("hch", body=body, d=d, h=h, max_steps=max_steps)
        for kind in actions:
            act = partial(_act, agent, None if h == 0 else body, kind == "deterministic")
            wins = []
            for i in range(episodes):
                agent.generator.manual_seed(seed + i)
                if h == 0:
                    r = rollout(env, act, seed=seed + i, record=lambda e, o, info: float(e.unwrapped.data.qpos[0]))
                    wins.append(reached(r["records"][1:], r["length"] < max_steps, d))
                else:
                    wins.append(bool(rollout(env, act, seed=seed + i)["success"]))
            out.append({"d": float(d), "h": float(h), "actions": kind, "episodes": episodes,
                        "success_rate": float(np.mean(wins))})
        env.close()
    return out


def default_out(params_path: str | Path) -> Path:
    """Where ``ist study flat`` writes without ``--out``: ``flat/`` beside the params file (a study's), or the
    params file's own folder where that is a ``flat/`` already (the params a committed measurement ran with)."""
    parent = Path(params_path).parent
    return parent if parent.name == "flat" else parent / "flat"


def command(params_path: str | Path, out: str | Path, seeds: Sequence[int], steps: int, d: float,
            heights: Sequence[float], episodes: int) -> list[dict[str, Any]]:
    """``ist study flat``: :func:`train_flat` for each seed (a seed whose summary.json is there is kept), then
    :func:`hurdle_rates` of every seed's final policy; writes the files of the module doc, returns hurdles.csv's
    rows."""
    import pandas as pd
    import yaml

    from ist import transfer
    from ist.bodies import body_of
    from ist.io import read_json, write_json, write_text, write_tsv
    from ist.params import ParamError, load, load_study
    from ist.study import record

    params_path = Path(params_path)
    # a study's own params file has a study group; params.yaml (or a copy of it) has none
    raw = yaml.safe_load(params_path.read_text()) if params_path.exists() else None  # load names a missing file
    params = (load_study if isinstance(raw, dict) and "study" in raw else load)(params_path)
    body = body_of(params)
    if not body.terminate_unhealthy:
        raise ParamError(f"ist study flat measures a body that falls; body: {body.name} never ends an episode")
    cap = params["transfer"]["max_steps"]["sac"]
    out, rows = Path(out), []
    for seed in seeds:
        run = out / f"seed{seed}"
        if not (run / "summary.json").exists():
            agent, log = train_flat(params, seed, steps, progress=f"flat {body.name} seed {seed}")
            transfer.save_policy(run / "policy.pt", agent, "sac", "hc", {}, cap, body.name)
            write_tsv(run / "episodes.tsv", log)
            write_json(run / "summary.json", {"body": body.name, "seed": seed, "steps": steps, "max_steps": cap,
                                              "walking_step": walking_step(log), "episodes": len(log),
                                              "params": str(params_path), "transfer": params["transfer"],
                                              **record.machine_record(params)})
        agent, _ = transfer.load_policy(run / "policy.pt", body=body.name)
        summary = read_json(run / "summary.json")
        print(f"flat {body.name} seed {seed}: walks from step {summary['walking_step']} of {summary['steps']}")
        rows += [{"seed": seed, **r} for r in hurdle_rates(agent, body.name, d, heights, episodes, 10_000 * (seed + 1),
                                                           cap)]
    write_text(out / "hurdles.csv", pd.DataFrame(rows).to_csv(index=False, float_format="%.6g"))
    return rows
