"""Play a committed run's final policy again, as the study evaluates it, on the body and skills it trained on.

One episode of ``policy.pt``: its mean action (the skills' actions sampled, from the wrapper's generator
seeded by the episode's seed), the run's episode cap, stopping at success or at a fall, on the study's
skills and key states' bound (its inputs) and its params' ``body``. It runs at the torch thread count
the run trained at (``Run.threads``), whatever the caller's: another count rounds the policy's and skills'
matmuls differently, and the dynamics grow that into another episode. ist.study.reach and
ist.study.shared read what it yields; ist.study.frames renders the same env.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator, Mapping, Optional

from ist.study.load import Run


def final_policy_env(run: Run, params: Mapping[str, Any], *, inputs_dir: str | Path,
                     diayn_dir: str | Path | None = None, **make_kw: Any) -> tuple[Any, Any]:
    """``(agent, env)``: ``run``'s final policy and its level's env as its method sees it, on ``params``' body and
    the study's skills and key states' bound; ``make_kw`` go to the env (``render_mode``, ``width``, ...).

    Its primitive skills are in ``inputs_dir``/diayn unless ``diayn_dir`` says otherwise. A policy recorded on
    another body than ``params``' is refused by name (:class:`ist.bodies.BodyMismatch`).
    """
    from ist import transfer
    from ist.bodies import DEFAULT_BODY
    from ist.runs import STUDY_DIAYN
    from ist.study.inputs import bound
    from ist.study.plan import episode_cap

    tp = params["transfer"]
    body = params.get("body", DEFAULT_BODY)
    agent, _ = transfer.load_policy(run.path / "policy.pt", body=body)
    env = transfer.make_method_env(run.method, run.family, dict(run.geometry), run.max_steps or episode_cap(tp, run.method),
                                   inputs=None if run.method == "sac" else bound(inputs_dir, tp["input_clip"]),
                                   skills_dir=inputs_dir,
                                   diayn_dir=Path(inputs_dir) / STUDY_DIAYN if diayn_dir is None else diayn_dir,
                                   skill_obs=tp["skill_obs"], body=body, **make_kw)
    return agent, env


def final_policy_steps(run: Run, params: Mapping[str, Any], *, inputs_dir: str | Path,
                       diayn_dir: str | Path | None = None, seed: int = 0) -> Iterator[tuple[Any, Optional[dict]]]:
    """Yield ``(mujoco data, the step's info)`` after every step of one episode of ``run``'s final policy
    (:func:`final_policy_env`); the first item is the state after the reset, with info None."""
    from ist import executor

    agent, env = final_policy_env(run, params, inputs_dir=inputs_dir, diayn_dir=diayn_dir)
    try:
        obs, _ = env.reset(seed=seed)
        yield env.unwrapped.data, None
        with executor.torch_threads(run.threads):
            while True:
                obs, _, terminated, truncated, info = env.step(agent.act(obs, deterministic=True))
                yield env.unwrapped.data, info
                if terminated or truncated:
                    break
    finally:
        env.close()
