"""Tests of ist.sac: loss pieces by hand, optimizer, buffer, compile == eager, learning, exact resume."""

from __future__ import annotations

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from ist.io import load_torch, save_torch
from ist.sac import (
    SAC,
    Adam,
    Batch,
    PopulationSAC,
    ReplayBuffer,
    SACConfig,
    actor_loss,
    critic_loss,
    episode_seed,
    main,
    q_target,
    tanh_gaussian_log_prob,
    temperature_loss,
    train,
)

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


SMALL = dict(hidden_sizes=(32, 32), batch_size=64, buffer_size=5_000, compile=False, device="cpu")


def fill(agent: SAC, n: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(n):
        agent.buffer.add(rng.normal(size=agent.obs_dim), rng.uniform(-1, 1, agent.act_dim), rng.normal(),
                         rng.normal(size=agent.obs_dim), rng.random() < 0.1)


# ----------------------------------------------------------------------------- loss pieces


def test_tanh_gaussian_log_prob_matches_hand_computation():
    u = torch.tensor([[0.3, -1.2], [2.5, 0.0]], dtype=torch.float64)
    mean = torch.tensor([[0.1, -1.0], [2.0, 0.5]], dtype=torch.float64)
    log_std = torch.tensor([[-0.5, 0.2], [0.0, -1.0]], dtype=torch.float64)
    std = log_std.exp()
    hand = torch.zeros(2, dtype=torch.float64)
    for b in range(2):
        for i in range(2):  # Normal log density minus log|d tanh/du|, summed over action dims
            x, m, s = u[b, i].item(), mean[b, i].item(), std[b, i].item()
            normal = -0.5 * ((x - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
            hand[b] += normal - math.log(1 - math.tanh(x) ** 2)
    got = tanh_gaussian_log_prob(u, mean, log_std)
    assert got.shape == (2,)
    torch.testing.assert_close(got, hand, rtol=1e-10, atol=1e-10)


def test_tanh_gaussian_log_prob_stable_for_saturated_actions():
    u = torch.tensor([[20.0, -30.0]])
    lp = tanh_gaussian_log_prob(u, torch.zeros(1, 2), torch.zeros(1, 2))
    assert torch.isfinite(lp).all()  # naive log(1 - tanh^2) gives -inf -> +inf here
    # log(1 - tanh(u)^2) ~ log 4 - 2|u| for large |u|
    expected = -0.5 * (20.0**2 + 30.0**2) - math.log(2 * math.pi) - (2 * math.log(4) - 2 * 50.0)
    assert lp.item() == pytest.approx(expected, rel=1e-5)


def test_q_target_masks_terminal_states_and_takes_min_of_twins():
    rew = torch.tensor([1.0, 2.0, -0.5])
    terminated = torch.tensor([1.0, 0.0, 0.0])
    next_q = torch.tensor([[10.0, 3.0, 1.0], [8.0, 4.0, -2.0]])  # twins; min = [8, 3, -2]
    next_log_prob = torch.tensor([0.5, -1.0, 2.0])
    got = q_target(rew, terminated, next_q, next_log_prob, alpha=0.2, gamma=0.9)
    expected = torch.tensor([1.0, 2.0 + 0.9 * (3.0 + 0.2), -0.5 + 0.9 * (-2.0 - 0.4)])
    torch.testing.assert_close(got, expected)
    # terminated = 1 gives exactly the reward whatever the next values are
    assert got[0].item() == 1.0


def test_critic_and_actor_losses_by_hand():
    q = torch.tensor([[1.0, 2.0], [3.0, 0.0]])
    target = torch.tensor([2.0, 2.0])
    assert critic_loss(q, target).item() == pytest.approx((1 + 0) / 2 + (1 + 4) / 2)
    log_prob = torch.tensor([1.0, -2.0])
    # min over twins = [1, 0]; loss = mean(alpha * logp - minQ)
    assert actor_loss(q, log_prob, 0.5).item() == pytest.approx(((0.5 - 1.0) + (-1.0 - 0.0)) / 2)


def test_temperature_loss_value_and_direction():
    log_alpha = torch.tensor(math.log(0.5), requires_grad=True)
    log_prob = torch.tensor([-1.0, -3.0], requires_grad=True)  # entropy estimate -mean(log_prob) = 2
    loss = temperature_loss(log_alpha, log_prob, target_entropy=1.0)
    assert loss.item() == pytest.approx(-math.log(0.5) * ((-1 + 1) + (-3 + 1)) / 2)
    loss.backward()
    assert log_prob.grad is None  # log-probs are treated as constants
    # the loss's target_entropy=1.0 means an entropy target of -1; entropy 2 is above it: alpha must shrink
    assert log_alpha.grad.item() > 0
    log_alpha.grad = None
    temperature_loss(log_alpha, torch.tensor([5.0]), target_entropy=1.0).backward()  # entropy -5 below -1
    assert log_alpha.grad.item() < 0  # gradient descent raises alpha


def test_adam_matches_torch_adam():
    torch.manual_seed(0)
    p1 = [torch.randn(3, 4, requires_grad=True), torch.randn(4, requires_grad=True)]
    p2 = [p.detach().clone().requires_grad_(True) for p in p1]
    ours, ref = Adam(p1, lr=1e-2), torch.optim.Adam(p2, lr=1e-2)
    for _step in range(5):
        x = torch.randn(4, 3)
        loss1 = ((x @ p1[0] + p1[1]) ** 2).sum()
        ours.step(torch.autograd.grad(loss1, p1))
        ref.zero_grad()
        ((x @ p2[0] + p2[1]) ** 2).sum().backward()
        ref.step()
    for a, b in zip(p1, p2, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


# ----------------------------------------------------------------------------- config, buffer, acting


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="alpha"):
        SACConfig(alpha="fixed")
    with pytest.raises(ValueError, match="device"):
        SACConfig(device="tpu")
    with pytest.raises(ValueError, match="tau"):
        SACConfig(tau=0.0)
    with pytest.raises(ValueError, match="batch_size"):
        SACConfig(batch_size=0)
    with pytest.raises(ValueError, match="hidden_sizes"):
        SACConfig(hidden_sizes=())


def test_replay_buffer_wraps_and_samples_only_filled_slots():
    buf = ReplayBuffer(obs_dim=1, act_dim=1, capacity=5)
    for i in range(3):
        buf.add(np.array([i]), np.array([0.0]), float(i), np.array([i + 1]), False)
    b = buf.sample(2000, torch.Generator().manual_seed(0))
    assert set(b.obs[:, 0].tolist()) == {0.0, 1.0, 2.0}  # never the zero-filled empty slots 3, 4 ...
    assert b.rew.shape == (2000,) and b.terminated.shape == (2000,)
    torch.testing.assert_close(b.next_obs[:, 0], b.obs[:, 0] + 1)  # rows stay aligned
    for i in range(3, 7):
        buf.add(np.array([i]), np.array([0.0]), float(i), np.array([i + 1]), i == 6)
    assert len(buf) == 5 and buf.ptr == 2
    assert sorted(buf.obs[:, 0].tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]  # 0 and 1 overwritten
    b = buf.sample(2000, torch.Generator().manual_seed(1))
    assert set(b.obs[:, 0].tolist()) == {2.0, 3.0, 4.0, 5.0, 6.0}
    assert (b.terminated == (b.obs[:, 0] == 6).float()).all()
    # state dict round trip through a weights_only checkpoint
    other = ReplayBuffer(1, 1, 5)
    other.load_state_dict(buf.state_dict())
    assert other.ptr == 2 and len(other) == 5 and torch.equal(other.obs, buf.obs)


def test_act_shapes_and_range():
    agent = SAC(3, 2, SACConfig(**SMALL), seed=0)
    a = agent.act(np.ones(3) * 100.0)
    assert a.shape == (2,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    a = agent.act(np.random.default_rng(0).normal(size=(7, 3)), deterministic=True)
    assert a.shape == (7, 2) and np.all(np.abs(a) <= 1)
    np.testing.assert_array_equal(agent.act(np.zeros(3), deterministic=True), agent.act(np.zeros(3), True))
    assert not np.array_equal(agent.act(np.zeros(3)), agent.act(np.zeros(3)))  # stochastic draws differ


def test_same_seed_same_agent_and_global_rng_untouched():
    torch.manual_seed(123)
    before = torch.rand(1)
    torch.manual_seed(123)
    a1, a2 = SAC(4, 2, SACConfig(**SMALL), seed=5), SAC(4, 2, SACConfig(**SMALL), seed=5)
    assert torch.rand(1).item() == before.item()
    for p, q in zip(a1.actor.parameters(), a2.actor.parameters(), strict=True):
        assert torch.equal(p, q)
    a3 = SAC(4, 2, SACConfig(**SMALL), seed=6)
    assert not torch.equal(a1.actor.mean.weight, a3.actor.mean.weight)
    # the two stacked critics start different; the targets start equal to them
    w = a1.qf.weights[0]
    assert not torch.equal(w[0], w[1])
    assert torch.equal(a1.qf_target.weights[0], w)


# ----------------------------------------------------------------------------- update


def test_update_changes_critics_actor_alpha_and_targets_by_tau():
    agent = SAC(4, 2, SACConfig(**SMALL, tau=0.1), seed=0)
    fill(agent, 300)
    q0 = [p.detach().clone() for p in agent.qf.parameters()]
    t0 = [p.detach().clone() for p in agent.qf_target.parameters()]
    a0 = [p.detach().clone() for p in agent.actor.parameters()]
    out = agent.update()
    assert set(out) >= {"q_loss", "actor_loss", "alpha_loss", "alpha", "entropy"}
    assert all(isinstance(v, torch.Tensor) and not v.requires_grad for v in out.values())
    assert all(not torch.equal(a, p) for a, p in zip(a0, agent.actor.parameters(), strict=True))
    assert all(not torch.equal(a, p) for a, p in zip(q0, agent.qf.parameters(), strict=True))
    assert agent.alpha != 1.0
    for t_old, t_new, q_new in zip(t0, agent.qf_target.parameters(), agent.qf.parameters(), strict=True):
        torch.testing.assert_close(t_new, t_old + 0.1 * (q_new - t_old))


def test_fixed_alpha_stays_fixed():
    agent = SAC(4, 2, SACConfig(**SMALL, alpha=0.1), seed=0)
    fill(agent, 300)
    for _ in range(3):
        out = agent.update()
    assert agent.alpha == 0.1 and out["alpha"].item() == pytest.approx(0.1)


def test_given_batch_is_used():
    agent = SAC(4, 2, SACConfig(**SMALL), seed=0)
    fill(agent, 300)
    b = agent.sample_batch()
    big = Batch(b.obs, b.act, b.rew + 1e4, b.next_obs, b.terminated)  # a relabelled reward
    assert agent.update(big)["q_loss"].item() > 1e7


def test_compiled_update_equals_eager():
    cfg = dict(SMALL, hidden_sizes=(16, 16), batch_size=32)
    eager = SAC(5, 2, SACConfig(**cfg), seed=0)
    compiled = SAC(5, 2, SACConfig(**{**cfg, "compile": True}), seed=0)
    fill(eager, 200)
    fill(compiled, 200)
    for _ in range(4):
        oe, oc = eager.update(), compiled.update()
        for k in oe:
            torch.testing.assert_close(oc[k], oe[k], rtol=1e-4, atol=1e-5)
    for mod in ("actor", "qf", "qf_target"):
        for pe, pc in zip(getattr(eager, mod).parameters(), getattr(compiled, mod).parameters(), strict=True):
            torch.testing.assert_close(pc, pe, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(compiled.log_alpha, eager.log_alpha)


# ----------------------------------------------------------------------------- bf16: output layers in fp32
#
# Under bf16 autocast the hidden layers round to bf16, but a Q value near 1,000 must not sit on
# bf16's grid (steps of 4 there, of 8 from 1,024 to 2,048), nor an actor head's output on its grid: the output layers run
# in fp32. One learner (None) and a population of 2; eager, and the critic also compiled.


def _bf16_agent(members: int | None) -> SAC:
    cfg = SACConfig(**{**SMALL, "hidden_sizes": (64, 64), "dtype": "bfloat16"})
    return SAC(5, 2, cfg, seed=0) if members is None else PopulationSAC(5, 2, cfg, seeds=range(members))


def _bf16_inputs(agent: SAC, batch: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    lead = (agent.members,) if isinstance(agent, PopulationSAC) else ()
    return torch.randn(*lead, batch, 5, generator=g), torch.rand(*lead, batch, 2, generator=g) * 2 - 1


@pytest.mark.parametrize("members", [None, 2])
def test_bf16_critic_error_near_1000_is_the_error_near_1(members):
    agent = _bf16_agent(members)
    obs, act = _bf16_inputs(agent)

    def error(shift: float) -> float:  # |bf16 forward - fp32 forward| of the critics, outputs shifted by `shift`
        qf = copy.deepcopy(agent.qf)
        with torch.no_grad():
            qf.biases[-1].add_(shift)
            ref = qf(obs, act)
            with agent._autocast():
                q = qf(obs, act)
        assert q.dtype == torch.float32 and (ref - shift).abs().max() < 5
        return (q - ref).abs().max().item()

    near_1, near_1000 = error(1.0), error(1000.0)
    assert 0 < near_1 < 0.05  # the hidden layers did run in bf16
    assert near_1000 <= 1.5 * near_1 + 1e-3  # bf16 output: up to 2 (half a step of 4)


@pytest.mark.parametrize("members,compiled", [(None, False), (2, False), (2, True)])
def test_bf16_critic_keeps_the_spread_of_q_values_near_1000(members, compiled):
    agent = _bf16_agent(members)
    obs, act = _bf16_inputs(agent)
    qf = copy.deepcopy(agent.qf)
    with torch.no_grad():  # last layer rescaled: each critic's Q values are 1,000 +- 0.2 in fp32
        q = qf(obs, act)
        qf.weights[-1].mul_((0.4 / (q.amax(-1) - q.amin(-1)))[..., None, None])
        q = qf(obs, act)
        qf.biases[-1].add_((1000.0 - (q.amax(-1) + q.amin(-1)) / 2)[..., None, None])
        ref = qf(obs, act)
        forward = torch.compile(qf) if compiled else qf
        with agent._autocast():
            q16 = forward(obs, act)
    assert (ref - 1000).abs().max() < 0.201 and ((ref.amax(-1) - ref.amin(-1)) > 0.399).all()
    assert q16.dtype == torch.float32
    # bf16 rounds every value in [998, 1002) to 1,000: the spread would collapse to one value
    assert min(len(torch.unique(row)) for row in q16.reshape(-1, q16.shape[-1])) > q16.shape[-1] // 2
    torch.testing.assert_close(q16, ref, rtol=0, atol=0.02)


@pytest.mark.parametrize("members", [None, 2])
def test_bf16_actor_heads_are_not_on_the_bf16_grid(members):
    agent = _bf16_agent(members)
    obs, _ = _bf16_inputs(agent)
    actor, a = copy.deepcopy(agent.actor), agent.act_dim
    with torch.no_grad():  # the raw log-std: 1.5 + O(0.003), where bf16 steps are 2^-7 = 0.0078
        if members is None:
            actor.log_std.weight.mul_(0.01)
            actor.log_std.bias.fill_(1.5)
        else:
            actor.weights[-1][..., a:].mul_(0.01)
            actor.biases[-1][..., a:].fill_(1.5)
        ref_mean, ref_log_std = actor(obs)
        with agent._autocast():
            mean, log_std = actor(obs)
    assert mean.dtype == log_std.dtype == torch.float32
    assert (mean == mean.bfloat16().float()).float().mean() < 0.1  # bf16 output: every one on the grid
    cols = log_std.reshape(-1, obs.shape[-2], a).transpose(-1, -2).reshape(-1, obs.shape[-2])
    assert min(len(torch.unique(c)) for c in cols) > obs.shape[-2] // 2  # bf16 output: 2 or 3 values
    torch.testing.assert_close(mean, ref_mean, rtol=0.02, atol=0.02)
    torch.testing.assert_close(log_std, ref_log_std, rtol=0.02, atol=0.02)


# ----------------------------------------------------------------------------- training


def test_train_rejects_discrete_action_space():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="continuous action space"):
        train(env, SAC(4, 1, SACConfig(**SMALL)), 10)
    with pytest.raises(ValueError, match="continuous action space"):
        main(["CartPole-v1", "--steps", "10", "--no-compile"])


def test_episode_seed_is_deterministic_and_distinct():
    assert episode_seed(0, 3) == episode_seed(0, 3)
    assert len({episode_seed(s, e) for s in range(3) for e in range(50)}) == 150


def test_short_pendulum_run_improves():
    env = gym.make("Pendulum-v1")
    cfg = SACConfig(hidden_sizes=(64, 64), batch_size=128, learning_starts=400, q_lr=1e-3, policy_lr=1e-3,
                    compile=False, device="cpu")
    agent = SAC(3, 1, cfg, seed=0)
    res = train(env, agent, 3_200, seed=0)
    env.close()
    returns = [e["return"] for e in res.episodes]
    assert len(returns) == 16 and res.episodes[-1]["step"] == 3_200
    assert all(e["length"] == 200 and e["success"] == 0 for e in res.episodes)  # Pendulum has no "success"
    first, last = np.mean(returns[:3]), np.mean(returns[-3:])
    assert last > first + 300, (first, last, returns)
    assert res.final_return == pytest.approx(np.mean(returns[-10:]))


class Counter:
    """An extra_state object as DIAYN's discriminator would be: changed by relabel, checkpointed."""

    def __init__(self):
        self.n = torch.zeros(())

    def state_dict(self):
        return {"n": self.n.clone()}

    def load_state_dict(self, d):
        self.n = d["n"].clone()


def _resume_run(tmp_path, name, interrupt_at_episode=None):
    env = gym.make("Pendulum-v1", max_episode_steps=100)
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=32, learning_starts=150, buffer_size=500, compile=False,
                    device="cpu")
    counter = Counter()

    def relabel(b: Batch) -> Batch:
        counter.n += 1
        return Batch(b.obs, b.act, b.rew * 0.5, b.next_obs, b.terminated)

    def stop(episodes):
        if interrupt_at_episode is not None and len(episodes) == interrupt_at_episode:
            raise KeyboardInterrupt
        return False

    agent = SAC(3, 1, cfg, seed=1)
    kw = dict(seed=1, relabel=relabel, extra_state={"counter": counter}, checkpoint_path=tmp_path / name,
              checkpoint_every=250, stop=stop)
    try:
        res = train(env, agent, 800, **kw)
    except KeyboardInterrupt:
        agent, counter2 = SAC(3, 1, cfg, seed=1), Counter()  # a fresh process would start like this
        kw["extra_state"] = {"counter": counter2}
        kw["stop"] = None
        counter = counter2
        res = train(env, agent, 800, **kw)
    env.close()
    return agent, counter, res


def test_interrupted_and_resumed_run_equals_unbroken_run(tmp_path):
    a, ca, ra = _resume_run(tmp_path, "unbroken.pt")
    b, cb, rb = _resume_run(tmp_path, "resumed.pt", interrupt_at_episode=4)  # last checkpoint at step 300
    assert ra.steps == rb.steps == 800 and ra.updates == rb.updates == 650
    assert ca.n.item() == cb.n.item() == 650
    for mod in ("actor", "qf", "qf_target"):
        for pa, pb in zip(getattr(a, mod).parameters(), getattr(b, mod).parameters(), strict=True):
            assert torch.equal(pa, pb)
    assert torch.equal(a.log_alpha, b.log_alpha)
    assert ra.episodes == rb.episodes
    # a finished checkpoint returns at once, with the stored episodes
    c, _, rc = _resume_run(tmp_path, "unbroken.pt")
    assert rc.steps == 800 and rc.episodes == ra.episodes and rc.seconds == 0.0
    for pa, pc in zip(a.actor.parameters(), c.actor.parameters(), strict=True):
        assert torch.equal(pa, pc)
    ck = load_torch(tmp_path / "unbroken.pt")  # weights_only=True loads it
    assert ck["members"][0]["step"] == 800 and len(ck["members"][0]["episodes"]) == 8


def test_agent_state_dict_round_trip_through_weights_only_checkpoint(tmp_path):
    agent = SAC(4, 2, SACConfig(**SMALL), seed=3)
    fill(agent, 200)
    agent.update()
    agent.random_action()
    save_torch(tmp_path / "a.pt", agent.state_dict())
    other = SAC(4, 2, SACConfig(**SMALL), seed=99)
    other.load_state_dict(load_torch(tmp_path / "a.pt"))
    np.testing.assert_array_equal(agent.random_action(), other.random_action())
    torch.testing.assert_close(agent.update(), other.update(), rtol=0, atol=0)
