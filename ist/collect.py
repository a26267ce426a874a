"""Collection of observations and actions (paper Sec. 4.1, Eq. 3 and Eq. 4).

* :func:`collect_states` samples the key subset S~ = S~_1 u ... u S~_|Z|: for every
  primitive skill z, L trajectories of T states on the source env (Eq. 3).
* :func:`collect_actions` samples A_z: K actions of pi(a|s, z) at every state of S~ (Eq. 4),
  stored as an array of shape ``(|Z|, K, |S~|, n)``.
* :func:`flatten` / :func:`unflatten` turn one skill's actions into the mixed signal A_z
  of ICA and back (the paper's footnote 1).

A primitive-skill policy is a callable
``policy(obs: Tensor (B, obs_dim) float32, skill: int, deterministic: bool = False) -> Tensor (B, n)``
returning actions in [-1, 1], sampled with its own seeded generator.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np
import torch

Policy = Callable[..., torch.Tensor]
SAMPLINGS = ("skills", "random")


def _reset_seed(seed: int, z: int, i: int, restart: int = 0) -> int:
    """The env reset seed of trajectory ``i`` of skill ``z`` (``restart`` > 0 if it ended early)."""
    return int(np.random.SeedSequence([seed, z, i, restart]).generate_state(1)[0])


def collect_states(
    env_fn: Callable[[], gym.Env],
    policy: Policy,
    n_skills: int,
    L: int,
    T: int,
    seed: int,
    sampling: str = "skills",
) -> tuple[np.ndarray, np.ndarray]:
    """The key subset S~ of the observation space (Eq. 3).

    For each skill ``z`` in ``range(n_skills)``, ``L`` trajectories are run side by side
    (one env each, ``env_fn()`` must return a fresh env) for ``T`` steps, with stochastic
    actions of ``policy(obs, z)``; the ``T`` states observed before each action form the
    trajectory's contribution to S~_z. Trajectory ``i`` of skill ``z`` is reset with a seed
    derived from ``(seed, z, i)``. Should an env end an episode before ``T`` steps, it is
    reset (with a seed derived from ``(seed, z, i, restart)``) and the trajectory goes on,
    so every T_i = T.

    ``sampling="random"`` is the ablation of the paper's Figure 6: the same number of
    states (``n_skills`` groups of ``L`` trajectories of ``T`` states) visited by uniform
    random actions from a generator seeded by ``seed``; their ``skill_ids`` are -1.

    Returns:
        ``states`` float32 ``(n_skills * L * T, obs_dim)``, ordered skill-major, then
        trajectory, then time; ``skill_ids`` int64 ``(n_skills * L * T,)``.
    """
    if sampling not in SAMPLINGS:
        raise ValueError(f"collect.sampling must be one of {list(SAMPLINGS)}, got {sampling!r}")
    for key, value in (("pretrain.n_skills", n_skills), ("collect.L", L), ("collect.T", T)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{key} must be a positive int, got {value!r}")

    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5A]))
    envs = [env_fn() for _ in range(L)]
    try:
        low, high = envs[0].action_space.low, envs[0].action_space.high
        states, skill_ids = [], []
        for z in range(n_skills):
            obs = np.stack([env.reset(seed=_reset_seed(seed, z, i))[0] for i, env in enumerate(envs)])
            restarts = [0] * L
            traj = np.empty((L, T, obs.shape[1]), dtype=np.float32)
            for t in range(T):
                traj[:, t] = obs
                if sampling == "skills":
                    with torch.no_grad():
                        act = policy(torch.as_tensor(obs, dtype=torch.float32), z, deterministic=False)
                    act = act.detach().cpu().numpy().astype(np.float64)
                else:
                    act = rng.uniform(low, high, size=(L, low.shape[0]))
                for i, env in enumerate(envs):
                    o, _, terminated, truncated, _ = env.step(act[i])
                    if terminated or truncated:
                        restarts[i] += 1
                        o, _ = env.reset(seed=_reset_seed(seed, z, i, restarts[i]))
                    obs[i] = o
            states.append(traj.reshape(L * T, -1))
            skill_ids.append(np.full(L * T, z if sampling == "skills" else -1, dtype=np.int64))
    finally:
        for env in envs:
            env.close()
    return np.concatenate(states), np.concatenate(skill_ids)


def trajectory_ids(n_states: int, T: int) -> np.ndarray:
    """The trajectory of each state of :func:`collect_states` (ordered by skill, trajectory, time): ``j // T``."""
    if n_states % T:
        raise ValueError(f"{n_states} states are not whole trajectories of T={T} states")
    return np.arange(n_states, dtype=np.int64) // T


def collect_actions(
    states: np.ndarray | torch.Tensor,
    policy: Policy,
    n_skills: int,
    K: int,
    batch_size: int = 4096,
) -> np.ndarray:
    """K sampled actions of every primitive skill at every state of S~ (Eq. 4).

    Each policy call sees ``batch_size`` states repeated ``K`` times (``K * batch_size``
    rows), so the actions at one state are ``K`` independent samples of pi(a|s, z) (not
    the mean).

    Returns:
        float32 array ``(n_skills, K, |S~|, n)``: ``A[z, k, j]`` is the ``k``-th action
        of skill ``z`` at state ``states[j]``.
    """
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ValueError(f"collect.K must be a positive int, got {K!r}")
    if batch_size < 1:
        raise ValueError(f"collect.batch_size must be a positive int, got {batch_size!r}")
    obs = torch.as_tensor(np.asarray(states), dtype=torch.float32)
    N = obs.shape[0]
    out: np.ndarray | None = None
    with torch.no_grad():
        for z in range(n_skills):
            for start in range(0, N, batch_size):
                chunk = obs[start : start + batch_size]
                b = chunk.shape[0]
                act = policy(chunk.repeat(K, 1), z, deterministic=False)  # rows k * b + j
                act = act.detach().cpu().float().numpy().reshape(K, b, -1)
                if out is None:
                    out = np.empty((n_skills, K, N, act.shape[-1]), dtype=np.float32)
                out[z, :, start : start + b] = act
    assert out is not None, "states must hold at least one state"
    return out


# Flattening (footnote 1). A_z is the n x K|S~| matrix whose columns are the actions,
# ordered state by state and, for each state, its K samples: column c = j * K + k holds
# a_k at state s_j (the order of Eq. 4: [a_1..a_K ~ pi(a|s,z) | s in S~]). Column-major
# ("column-based") flattening stacks the columns, so the n entries of one action are
# contiguous: for the array A_z[k, j, d] of shape (K, N, n),
#
#     vec[(j * K + k) * n + d] = A_z[k, j, d].


def flatten(A_z: np.ndarray) -> np.ndarray:
    """One skill's actions ``(K, N, n)`` -> the mixed signal, length ``n K N``.

    ``vec[(j * K + k) * n + d] = A_z[k, j, d]``: state ``j``'s K actions in turn, each
    action's ``n`` entries contiguous (column-major flattening of the ``n x KN`` matrix).
    """
    A_z = np.asarray(A_z)
    if A_z.ndim != 3:
        raise ValueError(f"A_z must have shape (K, N, n), got {A_z.shape}")
    return np.ascontiguousarray(A_z.transpose(1, 0, 2)).reshape(-1)


def unflatten(vec: np.ndarray, K: int, N: int, n: int) -> np.ndarray:
    """Exact inverse of :func:`flatten`: a length ``n K N`` vector -> ``(K, N, n)``."""
    vec = np.asarray(vec)
    if vec.shape != (n * K * N,):
        raise ValueError(f"vec must have shape ({n * K * N},) for K={K}, N={N}, n={n}, got {vec.shape}")
    return np.ascontiguousarray(vec.reshape(N, K, n).transpose(1, 0, 2))


def flatten_all(A: np.ndarray) -> np.ndarray:
    """All skills' actions ``(|Z|, K, N, n)`` -> mixed signals as rows ``(|Z|, n K N)``."""
    A = np.asarray(A)
    if A.ndim != 4:
        raise ValueError(f"A must have shape (|Z|, K, N, n), got {A.shape}")
    return np.ascontiguousarray(A.transpose(0, 2, 1, 3)).reshape(A.shape[0], -1)


def unflatten_all(A_flat: np.ndarray, K: int, N: int, n: int) -> np.ndarray:
    """Exact inverse of :func:`flatten_all`: ``(rows, n K N)`` -> ``(rows, K, N, n)``.

    Also turns the independent signals ``S_hat`` (``|Z^| x n K N``) into independent
    actions ``A_hat`` of shape ``(|Z^|, K, N, n)``.
    """
    A_flat = np.asarray(A_flat)
    if A_flat.ndim != 2 or A_flat.shape[1] != n * K * N:
        raise ValueError(f"A_flat must have shape (rows, {n * K * N}) for K={K}, N={N}, n={n}, got {A_flat.shape}")
    return np.ascontiguousarray(A_flat.reshape(A_flat.shape[0], N, K, n).transpose(0, 2, 1, 3))
