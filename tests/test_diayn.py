import math

import numpy as np
import pytest
import torch

from ist.diayn import DIAYNRelabel, Discriminator, SkillEnv, diayn_reward
from ist.envs import make
from ist.sac import Batch


@pytest.mark.parametrize("n_skills", [2, 6, 50])
def test_reward_of_perfect_discriminator_is_log_n_and_of_uniform_is_zero(n_skills):
    z = torch.arange(n_skills).repeat(3)
    perfect = torch.full((len(z), n_skills), -1e4)
    perfect[torch.arange(len(z)), z] = 1e4
    assert torch.allclose(diayn_reward(perfect, z), torch.full((len(z),), math.log(n_skills)), atol=1e-6)
    uniform = torch.zeros(len(z), n_skills)
    assert torch.allclose(diayn_reward(uniform, z), torch.zeros(len(z)), atol=1e-6)


def test_reward_matches_log_posterior_minus_log_prior():
    logits = torch.tensor([[2.0, 0.0, -1.0]])
    z = torch.tensor([1])
    q = torch.softmax(logits, -1)[0, 1]
    assert diayn_reward(logits, z).item() == pytest.approx(math.log(q) - math.log(1 / 3), rel=1e-6)


def test_skill_env_appends_onehot_and_draws_skills_reproducibly():
    env = SkillEnv(make("hc", max_steps=5), n_skills=4)
    skills = []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert obs.shape == (17 + 4,) and obs[17:].sum() == 1.0 and obs[17 + info["skill"]] == 1.0
        skills.append(info["skill"])
    again = [env.reset(seed=s)[1]["skill"] for s in range(12)]
    assert skills == again and len(set(skills)) > 1
    obs, *_ = env.step(np.zeros(6))
    assert obs[17 + env.skill] == 1.0
    env.close()


def test_relabel_replaces_rewards_and_trains_discriminator_towards_separable_skills():
    torch.manual_seed(0)
    n, B = 3, 128
    relabel = DIAYNRelabel(Discriminator(n, [32]), lr=1e-2)
    z = torch.randint(0, n, (B,))
    onehot = torch.nn.functional.one_hot(z, n).float()
    # Skill z lives at obs[0] = 3 z: a discriminator can learn to tell them apart.
    next_obs = torch.randn(B, 17) * 0.1
    next_obs[:, 0] += 3.0 * z
    batch = Batch(torch.cat([torch.zeros(B, 17), onehot], 1), torch.zeros(B, 6), torch.full((B,), 123.0),
                  torch.cat([next_obs, onehot], 1), torch.zeros(B))
    first = relabel(batch).rew.mean().item()
    for _ in range(200):
        out = relabel(batch)
    assert first < 0.5 * math.log(n)
    assert out.rew.mean().item() > 0.9 * math.log(n)  # near log|Z|: the skills are told apart
    assert not torch.any(out.rew == 123.0)


def test_policy_entropy_matches_the_gaussian_entropy_when_tanh_is_linear():
    """With tiny means and std the tanh is near the identity: entropy = sum 0.5 log(2 pi e s^2)."""
    from ist.diayn import policy_entropy
    from ist.sac import SAC, SACConfig

    agent = SAC(4, 2, SACConfig(hidden_sizes=(8,), compile=False, buffer_size=10), seed=0)
    with torch.no_grad():
        for p in agent.actor.parameters():
            p.zero_()
        agent.actor.log_std.bias.fill_(-0.999)  # squashed log-std about -4.2: std ~ 0.016, tanh ~ identity
    assert math.isnan(policy_entropy(agent, seed=0))
    for _ in range(5):
        agent.buffer.add(np.zeros(4), np.zeros(2), 0.0, np.zeros(4), False)
    mean, log_std = agent.actor(torch.zeros(1, 4))
    expected = float((0.5 * math.log(2 * math.pi * math.e) + log_std).sum())
    # Monte-Carlo over 256 samples: standard error sqrt(2 * 0.5 / 256) ~ 0.06 nats.
    assert policy_entropy(agent, seed=1) == pytest.approx(expected, abs=0.2)
    assert policy_entropy(agent, seed=1) == policy_entropy(agent, seed=1)
