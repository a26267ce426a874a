"""Tests of ist.collect: Eq. 3 states, Eq. 4 actions and the paper's column-wise flattening."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from ist import collect


class FakeSkills:
    """A tiny stochastic skill policy: tanh(obs @ W_z + 0.3 noise), with its own seeded generator."""

    def __init__(self, n_skills: int, obs_dim: int = 17, act_dim: int = 6, seed: int = 0):
        g = torch.Generator().manual_seed(seed)
        self.W = torch.randn(n_skills, obs_dim, act_dim, generator=g) * 0.05
        self.gen = torch.Generator().manual_seed(seed + 1)
        self.calls = 0

    def __call__(self, obs: torch.Tensor, skill: int, deterministic: bool = False) -> torch.Tensor:
        self.calls += 1
        mean = obs @ self.W[skill]
        if deterministic:
            return torch.tanh(mean)
        return torch.tanh(mean + 0.3 * torch.randn(mean.shape, generator=self.gen))


def make_env():
    return gym.make("HalfCheetah-v5")


@pytest.fixture(scope="module")
def skill_states():
    return collect.collect_states(make_env, FakeSkills(3), n_skills=3, L=2, T=20, seed=7)


def test_collect_states_shapes(skill_states):
    states, ids = skill_states
    assert states.shape == (3 * 2 * 20, 17) and states.dtype == np.float32
    assert ids.shape == (120,) and ids.dtype == np.int64
    np.testing.assert_array_equal(ids, np.repeat([0, 1, 2], 40))
    assert np.all(np.isfinite(states))
    # the skills move the cheetah: states within a trajectory are not all the reset state
    assert np.ptp(states[:20], axis=0).max() > 0.05
    # two trajectories of one skill start from different (seeded) resets
    assert not np.array_equal(states[0], states[20])


def test_collect_states_reproducible(skill_states):
    states, ids = skill_states
    again, ids2 = collect.collect_states(make_env, FakeSkills(3), n_skills=3, L=2, T=20, seed=7)
    np.testing.assert_array_equal(states, again)
    other, _ = collect.collect_states(make_env, FakeSkills(3), n_skills=3, L=2, T=20, seed=8)
    assert not np.array_equal(states, other)


def test_collect_states_random_sampling(skill_states):
    states, _ = skill_states
    policy = FakeSkills(3)
    rand, ids = collect.collect_states(make_env, policy, n_skills=3, L=2, T=20, seed=7, sampling="random")
    assert rand.shape == states.shape
    assert policy.calls == 0  # the skills are not used
    np.testing.assert_array_equal(ids, -1)
    assert not np.allclose(rand, states)
    again, _ = collect.collect_states(make_env, policy, n_skills=3, L=2, T=20, seed=7, sampling="random")
    np.testing.assert_array_equal(rand, again)


def test_collect_states_bad_sampling():
    with pytest.raises(ValueError, match=r"collect\.sampling.*skills.*random"):
        collect.collect_states(make_env, FakeSkills(2), n_skills=2, L=1, T=2, seed=0, sampling="uniform")


def test_collect_states_env_shorter_than_T():
    """An episode that ends before T is restarted so that every trajectory has T states."""
    env_fn = lambda: gym.make("HalfCheetah-v5", max_episode_steps=7)  # noqa: E731
    states, _ = collect.collect_states(env_fn, FakeSkills(1), n_skills=1, L=1, T=16, seed=0)
    assert states.shape == (16, 17)
    # after steps 7 and 14 the env was reset (seeded by (seed, z, i, restart)): those states are reset states
    for t, restart in ((7, 1), (14, 2)):
        env = env_fn()
        obs0, _ = env.reset(seed=collect._reset_seed(0, 0, 0, restart))
        env.close()
        np.testing.assert_allclose(states[t], obs0, rtol=1e-6)
    assert not np.allclose(states[7], states[14])


def test_collect_actions_shapes_and_sampling(skill_states):
    states, _ = skill_states
    policy = FakeSkills(3)
    A = collect.collect_actions(states, policy, n_skills=3, K=4, batch_size=50)
    assert A.shape == (3, 4, 120, 6) and A.dtype == np.float32
    assert np.all(np.abs(A) <= 1)
    # sampled, not the mean: the K actions at one state differ
    assert np.all(A.std(axis=1) > 1e-4) and A.std(axis=1).mean() > 0.1
    # each sample scatters around the policy's action at *that* state (state order kept across batches)
    det = torch.stack([policy(torch.as_tensor(states), z, deterministic=True) for z in range(3)]).numpy()
    err = np.abs(A.mean(axis=1) - det)
    assert err.mean() < 0.2
    shuffled = np.abs(A.mean(axis=1) - det[:, ::-1]).mean()
    assert shuffled > 2 * err.mean()
    # different skills act differently
    assert np.abs(det[0] - det[1]).mean() > 0.05


def test_flatten_hand_built():
    # n=2, K=2, N=3: A_z[k, j, d] = 100 * k + 10 * j + d
    K, N, n = 2, 3, 2
    A_z = np.array([[[100 * k + 10 * j + d for d in range(n)] for j in range(N)] for k in range(K)], dtype=float)
    vec = collect.flatten(A_z)
    # columns of the n x KN matrix: (s0,a1) (s0,a2) (s1,a1) (s1,a2) (s2,a1) (s2,a2), stacked column-wise
    expected = [0, 1, 100, 101, 10, 11, 110, 111, 20, 21, 120, 121]
    np.testing.assert_array_equal(vec, expected)
    matrix = np.array(expected).reshape(K * N, n).T  # the n x K|S~| matrix of the paper
    np.testing.assert_array_equal(matrix.reshape(-1, order="F"), vec)
    np.testing.assert_array_equal(matrix[:, 3], [110, 111])  # 4th column: state 1, action 2
    np.testing.assert_array_equal(collect.unflatten(vec, K, N, n), A_z)


def test_flatten_all_roundtrip():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 3, 7, 4)).astype(np.float32)
    flat = collect.flatten_all(A)
    assert flat.shape == (5, 4 * 3 * 7)
    for z in range(5):
        np.testing.assert_array_equal(flat[z], collect.flatten(A[z]))
    np.testing.assert_array_equal(collect.unflatten_all(flat, 3, 7, 4), A)
    np.testing.assert_array_equal(collect.unflatten(collect.flatten(A[2]), 3, 7, 4), A[2])
    with pytest.raises(ValueError):
        collect.unflatten_all(flat, 3, 7, 5)
