"""SAC on a body's flat ground: how many env steps it needs before it walks, and which hurdles that gait passes.

The sizes of a study on a body that falls (``ist study flat``): its budget in env steps, and its hurdle levels,
such that a walking gait can pass the obstacle, but not trivially. For each seed, SAC with the ``transfer``
hyperparameters of a params file (the study's) learns on the body's source env (Walker2d-v5: its own reward,
its episode ending when it falls), capped at ``transfer.max_steps.sac`` steps an episode, for a number of env
steps; then its final policy (deterministic, seeing the 17 floats of the skills' terrain view, which on flat
ground are the source env's) plays the hurdle family at each candidate height.

Output, below ``out`` (default ``<study root>/flat``)::

    seed<s>/episodes.tsv   one row a training episode: episode, step, return, length, distance (m), velocity (m/s)
    seed<s>/summary.json   body, steps, the step by which it walks (:func:`walking_step`), the transfer params
                           it trained with and the run's record (commit, CPU, ...)
    seed<s>/policy.pt      the final policy (ist.transfer.save_policy)
    hurdles.csv            seed, d, h, episodes, success_rate: the final policies on each candidate hurdle

A run stopped part way resumes from its checkpoint (data/.checkpoints) in the same work tree.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

WALK_STEPS = 250  # an episode "walks" when it lasts this many steps (2 s on Walker2d) ...
WALK_SPEED = 0.5  # ... at this mean forward velocity (m/s): the DIAYN skills' bar (ist.diayn.WALKING)
WINDOW = 10  # episodes: SAC walks once half of this many consecutive episodes walk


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


def hurdle_rates(agent, body: str, d: float, heights: Sequence[float], episodes: int, seed: int,
                 max_steps: int) -> list[dict[str, Any]]:
    """The flat policy (deterministic) on the hurdle family at finish line ``d`` and each height: its success rate
    over ``episodes`` episodes, reset seeds ``seed + i``. It sees the skills' terrain view of the target
    observation, the 17 floats it learned on."""
    from ist import envs
    from ist.rollout import rollout

    out = []
    for h in heights:
        env = envs.make("hch", body=body, d=d, h=h, max_steps=max_steps)
        act = lambda obs: agent.act(envs.skill_observation(obs, "terrain", body), deterministic=True)  # noqa: E731
        wins = [bool(rollout(env, act, seed=seed + i)["success"]) for i in range(episodes)]
        env.close()
        out.append({"d": float(d), "h": float(h), "episodes": episodes, "success_rate": float(np.mean(wins))})
    return out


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
