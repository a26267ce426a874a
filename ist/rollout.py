"""One episode of a policy on an env: the episode loop that evaluation, figures and metrics share."""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np


def rollout(env: gym.Env, act: Callable[[np.ndarray], np.ndarray], seed: int,
            record: Callable[[gym.Env, np.ndarray, dict], Any] | None = None) -> dict[str, Any]:
    """Run one episode from ``env.reset(seed=seed)`` until it terminates or truncates.

    ``act(obs)`` gives the env action. ``record(env, obs, info)``, if given, is called on the
    reset state and after every step; its results are returned in ``records`` (the reset
    state's first). Returns ``return``, ``length``, ``success`` (the last step's
    ``info["success"]``, False where the env has none) and ``records``.
    """
    obs, info = env.reset(seed=seed)
    records = [record(env, obs, info)] if record is not None else []
    ret, length, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        ret, length, done = ret + float(reward), length + 1, bool(terminated or truncated)
        if record is not None:
            records.append(record(env, obs, info))
    return {"return": ret, "length": length, "success": bool(info.get("success", False)), "records": records}
