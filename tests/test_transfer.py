import numpy as np
import pytest
import torch

from ist import envs
from ist.transfer import InputBound, SkillActionWrapper, SkillSet, compose, select
from ist.envs import make
from tiny_project import save_tiny_diayn

UNBOUNDED = InputBound(np.zeros(17), np.ones(17), np.inf)


def test_compose_is_weighted_sum_plus_bias_clipped():
    skill_actions = np.array([[0.5, -0.2, 1.0], [0.1, 0.4, -1.0]])
    wb = np.array([0.5, -1.0, 0.2])  # alpha_1, alpha_2, b
    # by hand: 0.5*[0.5,-0.2,1] - 1*[0.1,0.4,-1] + 0.2 = [0.25-0.1+0.2, -0.1-0.4+0.2, 0.5+1+0.2]
    expected = np.array([0.35, -0.3, 1.0])  # the last one is 1.7, clipped to 1
    np.testing.assert_allclose(compose(wb, skill_actions), expected, atol=1e-12)
    np.testing.assert_allclose(compose(np.array([0.0, 0.0, -0.9]), skill_actions * 9), [-0.9] * 3)
    np.testing.assert_allclose(compose(np.array([-1.0, -1.0, -1.0]), np.ones((2, 3))), [-1.0] * 3)


def test_select_returns_exactly_the_chosen_skill_action_clipped_to_the_control_range():
    skill_actions = np.linspace(-0.9, 0.9, 12).reshape(4, 3)
    np.testing.assert_array_equal(select(np.array([0.1, 0.9, -0.3, 0.2]), skill_actions), skill_actions[1])
    np.testing.assert_array_equal(select(np.array([-1.0, -0.9, -0.95, -0.99]), skill_actions), skill_actions[1])
    unbounded = np.array([[1.7, -0.2, -3.0], [0.5, 0.5, 0.5]])  # the authors' skills: unsquashed means
    assert select(np.array([0.9, 0.1]), unbounded).tolist() == [1.0, -0.2, -1.0]


def _fake_skills(k: int, n: int) -> SkillSet:
    """Skill i's mean action is a distinct affine function of the first source feature."""
    def forward(x):
        z = x[:, -k:].argmax(1, keepdim=True).float()
        mean = 0.1 * (z + 1) * torch.ones(len(x), n) + 0.01 * x[:, :1]
        return mean, torch.full_like(mean, 0.3)
    return SkillSet(forward, k, n, bound=lambda u, _: torch.tanh(u), inputs=UNBOUNDED)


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
        expected_skill_actions = skills(envs.skill_observation(obs[None]), env.draw_noise()[None])["actions"][0]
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
    net.set_bounds(-2.0 * np.ones((k, 6)), 2.0 * np.ones((k, 6)))
    fwd = lambda x: net(x[:, :-k], x[:, -k:])  # noqa: E731
    return SkillSet(fwd, k, 6, bound=net.bound, inputs=InputBound(np.zeros(17), 0.1 * np.ones(17), clip))


def test_a_populations_batched_skill_actions_equal_each_envs_own():
    """batch_skill_actions (one forward for all envs) gives every env the actions it computes alone."""
    from ist.transfer import batch_skill_actions

    skills = _distilled_skill_set()
    levels = [("hch", {"d": 2.2, "h": 0.3}), ("hca", {"u": 8.0}), ("hcu", {"h": 0.25}), ("hch", {"d": 3.2, "h": 0.35})]
    together = [SkillActionWrapper(make(f, max_steps=30, **g), skills, "compose") for f, g in levels]
    alone = [SkillActionWrapper(make(f, max_steps=30, **g), skills, "compose") for f, g in levels]
    for i, (a, b) in enumerate(zip(together, alone, strict=True)):
        a.reset(seed=i)
        b.reset(seed=i)
    rng = np.random.default_rng(1)
    for step in range(25):
        acts = rng.uniform(-1, 1, (len(levels), 4))
        live = [i for i in range(len(levels)) if not (step > 10 and i == 2)]  # member 2 stops stepping
        for i in live:  # the same state for both: else the simulator grows one forward's rounding step by step
            alone[i].source_obs = together[i].source_obs.copy()
        batch_skill_actions(together, live)
        for i in live:
            _, _, _, _, info_t = together[i].step(acts[i])
            _, _, _, _, info_a = alone[i].step(acts[i])
            # equal up to a batched product's rounding; another member's skills or noise would be off by tenths
            np.testing.assert_allclose(info_t["env_action"], info_a["env_action"], rtol=1e-5, atol=1e-6)
    for a, b in zip(together, alone, strict=True):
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


def _save_tiny_skill_net(path):
    from ist.distill import SkillNet, save_skill_net

    torch.manual_seed(0)
    path.mkdir(parents=True, exist_ok=True)
    save_skill_net(path / "skills.pt", SkillNet(17, 3, 6, [16]))
    return path


def test_skill_observation_is_the_height_above_the_ground_beneath():
    env = make("hcu", h=0.3)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(envs.skill_observation(obs), obs[:17], atol=1e-12)  # flat ground: the same
    np.testing.assert_array_equal(envs.skill_observation(obs, "world"), obs[:17])
    base = env.unwrapped
    qpos = base.data.qpos.copy()
    qpos[0], qpos[1] = 4.0, 0.6 - 0.1  # over the second step (0.6 m), torso 0.6 - 0.1 + 0.7 = 1.2 m high
    base.set_state(qpos, np.zeros(9))
    obs = base._get_obs()
    assert obs[0] == pytest.approx(0.5)  # world: 0.5 m above its start height
    assert envs.skill_observation(obs)[0] == pytest.approx(0.5 - 0.6)  # terrain: as if 0.1 m low on flat ground
    np.testing.assert_array_equal(envs.skill_observation(obs)[1:], obs[1:17])
    with pytest.raises(ValueError, match="transfer.skill_obs must be one of terrain, world"):
        envs.skill_observation(obs, "ground")
    env.close()


def test_every_skill_method_gets_the_same_bounded_terrain_relative_input(tmp_path):
    """IST's distilled network and PST's / PSS's DIAYN actor see identical inputs: terrain-relative, one bound."""
    from ist.transfer import load_skills, make_method_env

    rng = np.random.default_rng(0)
    states = rng.normal(0.0, 0.2, (500, 17))  # stand-in key states S~
    bound = InputBound.from_states(states, 2.0)
    seen = {}
    for method in ("ist", "pst", "pss"):
        skills = load_skills(method, inputs=bound, skills_dir=_save_tiny_skill_net(tmp_path / "skills"),
                             diayn_dir=save_tiny_diayn(tmp_path / "diayn"))
        forward, rows = skills.forward, []
        skills.forward = lambda x, f=forward, r=rows: (r.append(x[:, :17].numpy().copy()), f(x))[1]
        env = make_method_env(method, "hcu", {"h": 0.3}, 50, skills=skills)
        env.reset(seed=0)
        base = env.unwrapped
        qpos = base.data.qpos.copy()
        qpos[0], qpos[1], qpos[3] = 4.0, 0.6 - 0.1, 1.0  # over the second step, the back thigh far out of S~
        base.set_state(qpos, np.zeros(9))
        env.source_obs = envs.skill_observation(base._get_obs())
        env.step(np.zeros(env.action_space.shape))
        seen[method] = (rows[0][0], env.max_abs_zscore)
        env.close()
    (x_ist, z_ist), (x_pst, z_pst), (x_pss, z_pss) = seen["ist"], seen["pst"], seen["pss"]
    np.testing.assert_array_equal(x_ist, x_pst)
    np.testing.assert_array_equal(x_ist, x_pss)
    assert z_ist == z_pst == z_pss > 4.0  # the thigh lies ~5 std outside S~, and every method logs it
    lo, hi = bound.mean - 2.0 * bound.std, bound.mean + 2.0 * bound.std
    assert np.all(x_ist >= lo - 1e-6) and np.all(x_ist <= hi + 1e-6)
    assert x_ist[0] == pytest.approx(-0.1, abs=1e-6)  # terrain-relative height, inside the bound
    assert x_ist[2] == pytest.approx(hi[2], abs=1e-6) and hi[2] < 1.0  # the thigh angle clipped to the bound


def test_input_bound_clips_to_mean_plus_minus_clip_std_and_reports_the_zscore():
    bound = InputBound(np.arange(17.0), np.full(17, 0.5), 3.0)
    obs = np.arange(17.0)[None] + np.array([[10.0] + [0.25] * 16])
    bounded, z = bound(obs)
    assert z[0] == pytest.approx(20.0)  # 10 / 0.5
    assert bounded[0, 0] == pytest.approx(0.0 + 3.0 * 0.5)
    np.testing.assert_allclose(bounded[0, 1:], obs[0, 1:])  # within the bound: untouched
    off, _ = InputBound(np.zeros(17), np.ones(17), np.inf)(obs)
    np.testing.assert_array_equal(off, obs)
    with pytest.raises(ValueError, match="transfer.input_clip must be > 0"):
        InputBound(np.zeros(17), np.ones(17), 0.0)


@pytest.mark.parametrize("method", ["sac", "ist", "pst"])
def test_runs_trained_as_one_population_match_runs_alone(method, tmp_path):
    from ist.transfer import run, run_population

    dirs = {"skills_dir": _save_tiny_skill_net(tmp_path / "skills"), "diayn_dir": save_tiny_diayn(tmp_path / "diayn"),
            "inputs": None if method == "sac" else InputBound(np.zeros(17), np.full(17, 0.1), 5.0)}
    tp = {"episodes": 2, "eval_episodes": 1, "max_steps": 30, "hidden_sizes": [32, 32], "lr": 1e-3, "gamma": 0.99,
          "tau": 0.02, "batch_size": 16, "buffer_size": 200, "learning_starts": 20, "alpha": "auto",
          "checkpoint_every": 1000, "dtype": "float32", "skill_obs": "terrain"}
    plan = [("hch", {"d": 2.2, "h": 0.3}, 0), ("hcu", {"h": 0.25}, 1)]
    together = run_population(method, plan, tp, device="cpu", compile=False, **dirs)
    for (family, geometry, seed), r in zip(plan, together, strict=True):
        alone = run(method, family, geometry, seed, tp, device="cpu", compile=False, **dirs)
        if method != "sac":  # every skill method logs its extremes (PST's were once a NaN swallowed into 0.0)
            assert np.isfinite(r["max_abs_zscore"]) and r["max_abs_zscore"] > 1.0
            assert r["max_abs_zscore"] == pytest.approx(alone["max_abs_zscore"], rel=1e-5)
            assert 0.0 <= r["eval_mean_skills_success_rate"] <= 1.0
        assert r["members"] == 2 and alone["members"] == 1
        assert [e["length"] for e in r["episodes"]] == [e["length"] for e in alone["episodes"]] == [30, 30]
        # float rounding of the batched update, amplified by contacts: PST's random actor is the most
        # chaotic here (with no update in the run, learning_starts > 60, its episodes are bit-identical)
        rtol = 2e-3 if method == "pst" else 1e-4
        np.testing.assert_allclose([e["return"] for e in r["episodes"]], [e["return"] for e in alone["episodes"]],
                                   rtol=rtol, atol=1e-4)
        np.testing.assert_allclose(r["eval"][0]["return"], alone["eval"][0]["return"], rtol=rtol, atol=1e-4)
        for name, p in alone["agent"].actor.state_dict().items():
            wtol = 1e-4 if method != "pst" else 2e-2
            torch.testing.assert_close(r["agent"].actor.state_dict()[name], p, rtol=wtol, atol=wtol)


@pytest.mark.parametrize("body", ["halfcheetah", "walker2d"])
def test_a_step_budget_ends_the_run_there_and_counts_only_finished_episodes(body):
    """transfer.steps: the run stops at that many env steps; the episode it cuts short is not counted, and the
    episodes before it are those of the run without a budget (the budget changes nothing until it ends)."""
    from ist.transfer import run, run_steps

    episodes = 6 if body == "halfcheetah" else 40  # the walker's early episodes last a few dozen steps
    tp = {"episodes": episodes, "eval_episodes": 0, "max_steps": 100, "hidden_sizes": [32, 32], "lr": 1e-3,
          "gamma": 0.99, "tau": 0.02, "batch_size": 16, "buffer_size": 5000, "learning_starts": 20, "alpha": "auto",
          "checkpoint_every": 10000, "dtype": "float32", "skill_obs": "terrain"}
    assert run_steps(tp, 100) == 100 * episodes and run_steps({**tp, "steps": 250}, 100) == 250
    assert run_steps({**tp, "steps": 10_000}, 100) == 100 * episodes  # the episodes end it first
    full = run("sac", "hch", {"d": 2.2, "h": 0.3}, 0, tp, device="cpu", compile=False, body=body)
    cut = run("sac", "hch", {"d": 2.2, "h": 0.3}, 0, {**tp, "steps": 250}, device="cpu", compile=False, body=body)
    lengths = [e["length"] for e in cut["episodes"]]
    assert cut["steps"] == 250 and sum(lengths) <= 250
    assert [e["return"] for e in cut["episodes"]] == [e["return"] for e in full["episodes"][:len(lengths)]]
    assert sum(lengths) + full["episodes"][len(lengths)]["length"] > 250  # the next episode was cut short
    if body == "halfcheetah":  # the cheetah never falls: two whole 100-step episodes, the third cut at 50
        assert lengths == [100, 100]
    else:  # the walker falls within a few dozen steps under early actions: more, shorter episodes
        assert len(lengths) > 2 and cut["success_rate"] == sum(e["success"] for e in cut["episodes"]) / len(lengths)


def _unbounded_inputs() -> InputBound:
    return InputBound(np.zeros(17), np.ones(17), float("inf"))


def test_bias_sends_clip_b_to_every_joint_whatever_the_weights():
    from ist.transfer import make_method_env

    env = make_method_env("bias", "hch", {"d": 2.2, "h": 0.3}, 50, bias_skills=3)
    assert env.action_space.shape == (4,)  # IST's [alpha_1..alpha_3, b]
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for b in (-0.7, 0.0, 0.4, 0.95):
        action = np.concatenate([rng.uniform(-1, 1, 3), [b]])
        *_, info = env.step(action)
        assert np.array_equal(info["env_action"], np.full(6, b))
    env.close()


def test_ist_published_moves_every_joint_by_b_plus_at_most_0_017():
    """The published independent skills' actions are at most 0.0055: three of them, weighted in (-1, 1), add < 0.017."""
    from ist.transfer import make_method_env

    env = make_method_env("ist_published", "hcu", {"h": 0.3}, 200, inputs=_unbounded_inputs(), skill_obs="world")
    assert env.action_space.shape == (4,)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        action = rng.uniform(-1, 1, 4)
        *_, info = env.step(action)
        worst = max(worst, float(np.abs(info["env_action"] - np.clip(action[-1], -1, 1)).max()))
    env.close()
    assert 0.0 < worst < 0.017, worst


def test_the_authors_primitive_skills_act_unbounded_and_pss_clips_them(tmp_path):
    """Imported as data/diayn (pretrain.source: authors), their means are their MLP's, unsquashed."""
    from ist import authors
    from ist.diayn import load_skills
    from ist.io import save_torch
    from ist.transfer import primitive_skills

    save_torch(tmp_path / "policy.pt", authors.policy_record())
    agent, n = load_skills(tmp_path)
    assert n == 6 and agent.squash is False
    obs = np.random.default_rng(2).normal(0, 1.5, (64, 17)).astype(np.float32)
    onehot = np.eye(6, dtype=np.float32)[np.arange(64) % 6]
    mean = agent.act(np.concatenate([obs, onehot], 1), deterministic=True)
    want, _ = authors.primitive_skills()(authors.skill_input(obs, onehot))
    np.testing.assert_array_equal(mean, want.numpy())
    assert np.abs(mean).max() > 1.0  # not squashed
    skills = primitive_skills(tmp_path, _unbounded_inputs())
    out = skills(obs[:4])["actions"]  # the means, unbounded
    assert np.abs(out).max() > 1.0
    assert np.abs(select(np.eye(6)[int(np.abs(out[0]).max(-1).argmax())], out[0])).max() <= 1.0
