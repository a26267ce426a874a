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
    return SkillSet(forward, k, n, bound=lambda u, _: torch.tanh(u))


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
        state = env.generator.get_state()
        expected_skill_actions = skills(obs[None, :17], env.draw_noise()[None])["actions"][0]
        env.generator.set_state(state)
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
    env.deterministic = True
    env.reset(seed=1)
    a1 = env.step(np.full(4, 0.5))[4]["env_action"]
    env.reset(seed=2)
    a2 = env.step(np.full(4, 0.5))[4]["env_action"]
    env.close()
    assert not np.allclose(runs[0][0], a1)  # stochastic differs from the mean action
    np.testing.assert_allclose(a1, a2, atol=0.05)  # the means differ only through the state


def _distilled_skill_set(k: int = 3, clip: float = 5.0):
    """A random SkillNet with bounds, as ist.transfer.independent_skills builds its SkillSet."""
    from ist.distill import SkillNet

    torch.manual_seed(0)
    net = SkillNet(17, k, 6, [32]).eval()
    net.set_normalisation(torch.zeros(17), 0.1 * torch.ones(17), torch.zeros(k, 6), torch.ones(k, 6))
    net.set_bounds(clip, -2.0 * np.ones((k, 6)), 2.0 * np.ones((k, 6)))
    fwd = lambda x: net(x[:, :-k], x[:, -k:])  # noqa: E731
    return SkillSet(fwd, k, 6, bound=net.bound, zscore=net.zscore)


def test_a_populations_batched_skill_actions_equal_each_envs_own():
    """batch_skill_actions (one forward for all envs) gives every env the actions it computes alone."""
    from ist.transfer import batch_skill_actions

    skills = _distilled_skill_set()
    levels = [("hch", {"d": 2.2, "h": 0.3}), ("hca", {"u": 8.0}), ("hcu", {"h": 0.25}), ("hch", {"d": 3.2, "h": 0.35})]
    together = [SkillActionWrapper(make(f, max_steps=30, **g), skills, "compose") for f, g in levels]
    alone = [SkillActionWrapper(make(f, max_steps=30, **g), skills, "compose") for f, g in levels]
    for i, (a, b) in enumerate(zip(together, alone)):
        a.reset(seed=i)
        b.reset(seed=i)
    rng = np.random.default_rng(1)
    for step in range(25):
        acts = rng.uniform(-1, 1, (len(levels), 4))
        live = [i for i in range(len(levels)) if not (step > 10 and i == 2)]  # member 2 stops stepping
        batch_skill_actions(together, live)
        for i in live:
            _, _, _, _, info_t = together[i].step(acts[i])
            _, _, _, _, info_a = alone[i].step(acts[i])
            np.testing.assert_allclose(info_t["env_action"], info_a["env_action"], rtol=1e-5, atol=1e-6)
    for a, b in zip(together, alone):
        assert a.max_abs_zscore == pytest.approx(b.max_abs_zscore, rel=1e-5)
        assert a.max_abs_skill_action == pytest.approx(b.max_abs_skill_action, rel=1e-5)
        assert a.max_abs_zscore > 5.0  # the target envs lie outside the states the net was fitted on
        a.close()
        b.close()


def test_distilled_skill_actions_stay_in_the_fitted_range_on_the_target_envs():
    skills = _distilled_skill_set()
    env = SkillActionWrapper(make("hcu", max_steps=40, h=0.25), skills, "compose")
    env.reset(seed=0)
    for _ in range(40):
        env.step(np.full(4, 0.3))
        a = skills(env.source_obs[None], 10.0 * env.draw_noise()[None])["actions"]  # even with 10x the noise
        assert np.all(np.abs(a) <= 2.0)
    assert env.max_abs_zscore > 5.0
    out = skills(np.full((1, 17), 50.0), torch.zeros(1, 3, 6))
    assert np.all(np.abs(out["actions"]) <= 2.0) and out["max_abs_zscore"][0] == pytest.approx(500.0)
    env.close()


def test_each_level_of_a_seed_gets_its_own_generators():
    from ist.transfer import run_seed

    seeds = {run_seed(0, lvl) for lvl in ("hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35", "hca_u8")}
    assert len(seeds) == 4 and run_seed(0, "hca_u8") == run_seed(0, "hca_u8") != run_seed(1, "hca_u8")


@pytest.mark.parametrize("method", ["sac", "ist"])
def test_runs_trained_as_one_population_match_runs_alone(method, tmp_path):
    from ist.distill import SkillNet, save_skill_net
    from ist.transfer import run, run_population

    torch.manual_seed(0)
    save_skill_net(tmp_path / "skills.pt", SkillNet(17, 3, 6, [16]))
    tp = {"episodes": 2, "eval_episodes": 1, "max_steps": 30, "hidden_sizes": [32, 32], "lr": 1e-3, "gamma": 0.99,
          "tau": 0.02, "batch_size": 16, "buffer_size": 200, "learning_starts": 20, "alpha": "auto",
          "checkpoint_every": 1000, "dtype": "float32"}
    plan = [("hch", {"d": 2.2, "h": 0.3}, 0), ("hcu", {"h": 0.25}, 1)]
    together = run_population(method, plan, tp, device="cpu", compile=False, skills_dir=tmp_path)
    for (family, geometry, seed), r in zip(plan, together):
        alone = run(method, family, geometry, seed, tp, device="cpu", compile=False, skills_dir=tmp_path)
        assert r["members"] == 2 and alone["members"] == 1
        assert [e["length"] for e in r["episodes"]] == [e["length"] for e in alone["episodes"]] == [30, 30]
        np.testing.assert_allclose([e["return"] for e in r["episodes"]], [e["return"] for e in alone["episodes"]],
                                   rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(r["eval"][0]["return"], alone["eval"][0]["return"], rtol=1e-4, atol=1e-4)
        for name, p in alone["agent"].actor.state_dict().items():
            torch.testing.assert_close(r["agent"].actor.state_dict()[name], p, rtol=1e-4, atol=1e-4)
