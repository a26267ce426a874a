import numpy as np
import pytest
import torch

from ist.transfer import SkillActionWrapper, SkillSet, compose, select
from ist.envs import make


def test_compose_is_weighted_sum_plus_bias_clipped():
    skill_actions = np.array([[0.5, -0.2, 1.0], [0.1, 0.4, -1.0]])
    wb = np.array([0.5, -1.0, 0.2])  # alpha_1, alpha_2, b
    # by hand: 0.5*[0.5,-0.2,1] - 1*[0.1,0.4,-1] + 0.2 = [0.25-0.1+0.2, -0.1-0.4+0.2, 0.5+1+0.2]
    expected = np.array([0.35, -0.3, 1.0])  # the last one is 1.7, clipped to 1
    np.testing.assert_allclose(compose(wb, skill_actions), expected, atol=1e-12)
    np.testing.assert_allclose(compose(np.array([0.0, 0.0, -0.9]), skill_actions * 9), [-0.9] * 3)
    np.testing.assert_allclose(compose(np.array([-1.0, -1.0, -1.0]), np.ones((2, 3))), [-1.0] * 3)


def test_select_returns_exactly_the_chosen_skill_action():
    skill_actions = np.arange(12.0).reshape(4, 3)
    assert select(np.array([0.1, 0.9, -0.3, 0.2]), skill_actions).tolist() == [3.0, 4.0, 5.0]
    np.testing.assert_array_equal(select(np.array([-1.0, -0.9, -0.95, -0.99]), skill_actions), skill_actions[1])


def _fake_skills(k: int, n: int) -> SkillSet:
    """Skill i's mean action is a distinct affine function of the first source feature."""
    def forward(x):
        z = x[:, -k:].argmax(1, keepdim=True).float()
        mean = 0.1 * (z + 1) * torch.ones(len(x), n) + 0.01 * x[:, :1]
        return mean, torch.full_like(mean, 0.3)
    return SkillSet(forward, k, n, squash=True)


@pytest.mark.parametrize("mode", ["compose", "select"])
def test_wrapper_sends_the_composite_or_selected_action_to_the_env(mode):
    k = 4
    skills = _fake_skills(k, 6)
    env = SkillActionWrapper(make("hch", max_steps=20), skills, mode)
    assert env.action_space.shape == ((k + 1,) if mode == "compose" else (k,))
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(-1, 1, env.action_space.shape)
        # The skills' actions for this step, drawn from a copy of the wrapper's generator state.
        state = skills.generator.get_state()
        expected_skill_actions = skills(obs[:17])
        skills.generator.set_state(state)
        obs, _, _, _, info = env.step(a)
        expected = compose(a, expected_skill_actions) if mode == "compose" else expected_skill_actions[np.argmax(a)]
        np.testing.assert_allclose(info["env_action"], expected, atol=1e-12)
    env.close()


def test_skill_noise_is_reseeded_per_episode():
    skills = _fake_skills(3, 6)
    env = SkillActionWrapper(make("hch", max_steps=20), skills, "compose")
    runs = []
    for _ in range(2):
        env.reset(seed=7)
        runs.append([env.step(np.full(4, 0.5))[4]["env_action"] for _ in range(3)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    skills.deterministic = True
    env.reset(seed=1)
    a1 = env.step(np.full(4, 0.5))[4]["env_action"]
    env.reset(seed=2)
    a2 = env.step(np.full(4, 0.5))[4]["env_action"]
    env.close()
    assert not np.allclose(runs[0][0], a1)  # stochastic differs from the mean action
    np.testing.assert_allclose(a1, a2, atol=0.05)  # the means differ only through the state


def test_runs_trained_as_one_population_match_runs_alone():
    from ist.transfer import run, run_population

    tp = {"episodes": 2, "eval_episodes": 1, "max_steps": 30, "hidden_sizes": [32, 32], "lr": 1e-3, "gamma": 0.99,
          "tau": 0.02, "batch_size": 16, "buffer_size": 200, "learning_starts": 20, "alpha": "auto",
          "checkpoint_every": 1000, "dtype": "float32"}
    plan = [("hch", {"d": 2.2, "h": 0.3}, 0), ("hcu", {"h": 0.25}, 1)]
    together = run_population("sac", plan, tp, device="cpu", compile=False)
    for (family, geometry, seed), r in zip(plan, together):
        alone = run("sac", family, geometry, seed, tp, device="cpu", compile=False)
        assert r["members"] == 2 and alone["members"] == 1
        assert [e["length"] for e in r["episodes"]] == [e["length"] for e in alone["episodes"]] == [30, 30]
        np.testing.assert_allclose([e["return"] for e in r["episodes"]], [e["return"] for e in alone["episodes"]],
                                   rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(r["eval"][0]["return"], alone["eval"][0]["return"], rtol=1e-4, atol=1e-4)
        for name, p in alone["agent"].actor.state_dict().items():
            torch.testing.assert_close(r["agent"].actor.state_dict()[name], p, rtol=1e-4, atol=1e-4)
