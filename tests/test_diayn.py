import math

import numpy as np
import pytest
import torch

from ist.diayn import Discriminator, SkillEnv, diayn_reward
from ist.envs import make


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


def _agent(compile: bool, n: int = 3, features: str = "full", seed: int = 0, healthy_reward: float = 0.0):
    from ist.diayn import DIAYNAgent
    from ist.sac import SACConfig

    cfg = SACConfig(hidden_sizes=(32, 32), batch_size=64, buffer_size=512, learning_starts=0, alpha=0.1,
                    compile=compile, device="cpu")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        disc = Discriminator(n, [32], features=features)
    return DIAYNAgent(17 + n, 6, cfg, seed=seed, disc=disc, disc_lr=1e-2, healthy_reward=healthy_reward)


def _fill(agent, n: int, count: int = 256, seed: int = 0, fell=lambda z: False):
    """Transitions whose skill z lives at next_obs[0] = 3 z (and at the torso vx, obs[8], = z)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        z = int(rng.integers(n))
        onehot = np.eye(n)[z]
        nxt = rng.normal(0, 0.1, 17)
        nxt[0] += 3.0 * z
        nxt[8] += z
        agent.buffer.add(np.concatenate([rng.normal(0, 1, 17), onehot]), rng.uniform(-1, 1, 6), 123.0,
                         np.concatenate([nxt, onehot]), fell(z))


def test_diayn_step_trains_discriminator_towards_separable_skills_and_replaces_rewards():
    n = 3
    agent = _agent(compile=False, n=n)
    _fill(agent, n)
    first = agent.update()
    for _ in range(150):
        out = agent.update()
    assert float(first["diayn_reward"]) < 0.5 * math.log(n)
    assert float(out["diayn_reward"]) > 0.9 * math.log(n)  # near log|Z|: the skills are told apart
    assert float(agent.accuracy) > 0.5  # the EMA of the training accuracy has moved towards 1


@pytest.mark.parametrize("compile", [False, True])
def test_healthy_reward_is_paid_on_every_step_that_does_not_fall_and_on_no_fall(compile):
    """DIAYN's reward plus healthy_reward * (1 - terminated): the same batch with and without it differs by
    exactly that, so a skill that falls forgoes it; every transition falls: nothing is added."""
    n, bonus = 3, 0.7
    for fell, paid in ((lambda z: False, bonus), (lambda z: True, 0.0)):
        plain, healthy = _agent(compile, n), _agent(compile, n, healthy_reward=bonus)
        for a in (plain, healthy):
            _fill(a, n, fell=fell)
        p, h = plain.update(), healthy.update()
        assert float(h["diayn_reward"]) - float(p["diayn_reward"]) == pytest.approx(paid, abs=1e-5)
        assert float(h["disc_loss"]) == pytest.approx(float(p["disc_loss"]), abs=1e-6)  # the discriminator alike
    plain, healthy = _agent(False, n), _agent(False, n, healthy_reward=bonus)
    for a in (plain, healthy):
        _fill(a, n, fell=lambda z: z == 0)  # skill 0 falls on every step: the others earn the bonus
    p, h = plain.update(), healthy.update()
    assert 0.0 < float(h["diayn_reward"]) - float(p["diayn_reward"]) < bonus


def test_compiled_diayn_step_matches_eager_and_a_plain_reference():
    """One graph (compiled) = the eager step = SAC update on rewards from a separate torch.optim discriminator step."""
    from ist.diayn import diayn_reward
    from ist.sac import SAC, SACConfig

    n, steps = 3, 4
    eager, compiled = _agent(False, n), _agent(True, n)
    cfg = SACConfig(hidden_sizes=(32, 32), batch_size=64, buffer_size=512, learning_starts=0, alpha=0.1,
                    compile=False, device="cpu")
    ref = SAC(17 + n, 6, cfg, seed=0)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        ref_disc = Discriminator(n, [32])
    ref_opt = torch.optim.Adam(ref_disc.parameters(), lr=1e-2)
    for a in (eager, compiled, ref):
        _fill(a, n)
    for _ in range(steps):
        e, c = eager.update(), compiled.update()
        batch = ref.sample_batch()
        z = batch.obs[:, -n:].argmax(-1)
        logits = ref_disc(batch.next_obs)
        loss = torch.nn.functional.cross_entropy(logits, z)
        ref_opt.zero_grad()
        loss.backward()
        ref_opt.step()
        rew = diayn_reward(logits.detach(), z)
        r = ref.update(batch._replace(rew=rew))
        assert torch.allclose(e["diayn_reward"], rew.mean(), atol=1e-5)
        assert torch.allclose(c["diayn_reward"], rew.mean(), atol=1e-5)
        for key in ("q_loss", "actor_loss"):
            assert torch.allclose(e[key], r[key], rtol=1e-4, atol=1e-5), key
            assert torch.allclose(c[key], r[key], rtol=1e-4, atol=1e-5), key
    for pe, pc, pr in zip(eager.disc.parameters(), compiled.disc.parameters(), ref_disc.parameters(), strict=True):
        assert torch.allclose(pe, pr, atol=1e-5) and torch.allclose(pc, pr, atol=1e-5)
    for pe, pc, pr in zip(eager.actor.parameters(), compiled.actor.parameters(), ref.actor.parameters(), strict=True):
        assert torch.allclose(pe, pr, atol=1e-5) and torch.allclose(pc, pr, atol=1e-5)


@pytest.mark.parametrize("features, size", [("full", 17), ("qvel", 9), ("x_velocity", 1)])
def test_discriminator_sees_only_its_features(features, size):
    from ist.diayn import DISC_FEATURES

    disc = Discriminator(4, [16], features=features)
    assert disc.net[0].in_features == size == len(DISC_FEATURES[features])
    obs = torch.randn(5, 17 + 4)
    other = obs.clone()
    hidden = [i for i in range(17 + 4) if i not in DISC_FEATURES[features]]
    other[:, hidden] += 10.0  # what the discriminator must not see
    assert torch.equal(disc(obs), disc(other))
    if features != "full":
        other[:, DISC_FEATURES[features][0]] += 1.0
        assert not torch.equal(disc(obs), disc(other))
    with pytest.raises(ValueError, match="pretrain.disc_features"):
        Discriminator(4, [16], features="qpos")


def test_interrupted_diayn_resumes_to_the_same_skills(tmp_path):
    """A DIAYN run stopped at step 300 and resumed to 600 ends with the weights of an unbroken 600-step run."""
    from ist.diayn import train_diayn

    pre = {"n_skills": 3, "steps": 600, "episode_steps": 100, "hidden_sizes": [16], "disc_hidden_sizes": [16],
           "policy_lr": 3e-4, "q_lr": 3e-4, "disc_lr": 3e-4, "batch_size": 32, "buffer_size": 1000,
           "learning_starts": 200, "gamma": 0.99, "tau": 0.005, "alpha": 0.1, "checkpoint_every": 100,
           "disc_features": "qvel"}
    whole, _ = train_diayn(pre, seed=3, device="cpu", compile=False, progress=False)
    ckpt = tmp_path / "diayn.pt"
    train_diayn({**pre, "steps": 300}, seed=3, device="cpu", compile=False, checkpoint_path=ckpt, progress=False)
    resumed, result = train_diayn(pre, seed=3, device="cpu", compile=False, checkpoint_path=ckpt, progress=False)
    assert result.steps == 600 and len(result.episodes) == 6
    for a, b in zip(list(whole.actor.parameters()) + list(whole.disc.parameters()),
                    list(resumed.actor.parameters()) + list(resumed.disc.parameters()), strict=True):
        assert torch.equal(a, b)
    assert torch.equal(whole.accuracy, resumed.accuracy)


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


def test_sampled_skill_evaluation_depends_on_the_skills_and_its_seed_alone():
    """What ran before on the agent's generator moves no sampled measurement, and the generator is given back."""
    from ist.diayn import evaluate_skills, make_source_env, train_diayn

    pre = {"n_skills": 2, "steps": 200, "episode_steps": 50, "hidden_sizes": [16], "disc_hidden_sizes": [16],
           "policy_lr": 3e-4, "q_lr": 3e-4, "disc_lr": 3e-4, "batch_size": 16, "buffer_size": 500,
           "learning_starts": 100, "gamma": 0.99, "tau": 0.005, "alpha": 0.1, "checkpoint_every": 100,
           "disc_features": "qvel"}
    agent, _ = train_diayn(pre, seed=1, device="cpu", compile=False, progress=False)
    env = lambda: make_source_env(20)  # noqa: E731
    first = evaluate_skills(env, agent, agent.disc, 2, 1, seed=5, deterministic=False)
    state = agent.generator.get_state()
    torch.randn(100, generator=agent.generator)  # another measurement's draws
    moved = agent.generator.get_state()
    again = evaluate_skills(env, agent, agent.disc, 2, 1, seed=5, deterministic=False)
    assert first["accuracy"] == again["accuracy"] and first["per_skill"] == again["per_skill"]
    assert torch.equal(agent.generator.get_state(), moved) and not torch.equal(state, moved)
    other = evaluate_skills(env, agent, agent.disc, 2, 1, seed=6, deterministic=False)
    assert other["per_skill"] != first["per_skill"]  # the seed does pick the noise


def test_a_checkpoint_is_keyed_by_what_trains_not_by_how_far():
    from ist.diayn import resume_key

    pre = {"steps": 300_000, "milestones": [100_000], "alpha": 0.1, "healthy_reward": 1.0}
    assert resume_key(pre) == resume_key({**pre, "steps": 600_000, "milestones": [100_000, 400_000]})
    assert resume_key(pre) != resume_key({**pre, "alpha": 0.2})
    assert resume_key(pre) != resume_key({**pre, "healthy_reward": 0.0})


def test_the_headroom_benchmark_pays_a_sure_discriminator_log_z_and_counts_a_fall():
    """benchmarks/diayn_headroom.py: a discriminator sure of skill 0 pays it log |Z| at every state (share 1)
    and the other skills about -100 (the logit gap); the walker that falls early plays fewer steps."""
    import math
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from diayn_headroom import skill_rewards

    from ist.diayn import make_source_env

    def sure_of_zero(obs: torch.Tensor) -> torch.Tensor:
        logits = torch.zeros(len(obs), 3)
        logits[:, 0] = 100.0
        return logits

    still = lambda o, det: np.zeros(6)  # noqa: E731
    rows = skill_rewards(lambda: make_source_env(30), still, sure_of_zero, 3, 2, seed=0, deterministic=True)
    assert [r["skill"] for r in rows] == [0, 1, 2] and all(r["steps"] == 30 for r in rows)
    assert rows[0]["reward"] == pytest.approx(math.log(3), abs=1e-6) and rows[0]["share"] == pytest.approx(1.0)
    assert rows[1]["reward"] == pytest.approx(math.log(3) - 100.0, abs=1e-3)
    fall = lambda o, det: np.full(6, -1.0)  # noqa: E731  (every joint flexed: the walker drops)
    walker = skill_rewards(lambda: make_source_env(1000, "walker2d"), fall, sure_of_zero, 3, 1, seed=0,
                           deterministic=True)
    assert all(r["steps"] < 1000 for r in walker)
