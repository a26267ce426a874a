"""Tests of ist.sac.PopulationSAC: M learners in one process are M independent learners.

Member i, given seed s, must follow the trajectory of ``SAC(seed=s)`` trained alone (up to float
rounding: batched products round differently), also when members stop at different times, and
a population resumed from a checkpoint must end where an unbroken one ends.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from ist.io import load_torch
from ist.sac import SAC, Adam, PopulationSAC, SACConfig, train, train_population
from ist.sac.population import slot_count

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def _close(a: torch.Tensor, b: torch.Tensor) -> None:
    torch.testing.assert_close(a.cpu(), b.cpu(), rtol=1e-4, atol=1e-4)


def _assert_same_learner(member: dict, solo: dict) -> None:
    for key in ("actor", "qf", "qf_target"):
        assert member[key].keys() == solo[key].keys()
        for name in solo[key]:
            _close(member[key][name], solo[key][name])
    for key in ("actor_opt", "q_opt", "alpha_opt"):
        for m, s in zip(member[key]["exp_avg"] + member[key]["exp_avg_sq"], solo[key]["exp_avg"] + solo[key]["exp_avg_sq"], strict=True):
            torch.testing.assert_close(m.cpu(), s.cpu(), rtol=1e-3, atol=1e-6)
        assert float(member[key]["steps"]) == float(solo[key]["steps"])
    _close(member["log_alpha"], solo["log_alpha"])
    assert member["num_updates"] == solo["num_updates"]
    assert member["buffer"]["size"] == solo["buffer"]["size"]
    _close(member["buffer"]["obs"], solo["buffer"]["obs"])
    assert torch.equal(member["generator"], solo["generator"])  # the same random numbers were drawn
    assert member["np_rng"] == solo["np_rng"]


@pytest.mark.parametrize("device", DEVICES)
def test_each_member_follows_its_solo_trajectory(device):
    """M = 4 over up to 300 updates; two members stop early (after 2 and 1 episodes), one seed repeats."""
    cfg = SACConfig(hidden_sizes=(64, 64), batch_size=64, learning_starts=100, buffer_size=2_000, compile=False,
                    device=device)
    seeds = [3, 5, 7, 3]
    stops = [None, lambda e: len(e) >= 2, None, lambda e: len(e) >= 1]
    pop = PopulationSAC(3, 1, cfg, seeds=seeds)
    envs = [gym.make("Pendulum-v1", max_episode_steps=100) for _ in seeds]
    results = train_population(envs, pop, 400, stop=stops)
    assert [r.updates for r in results] == [300, 100, 300, 0]
    assert [r.steps for r in results] == [400, 200, 400, 100]
    for i, seed in enumerate(seeds):
        solo = SAC(3, 1, cfg, seed=seed)
        res = train(gym.make("Pendulum-v1", max_episode_steps=100), solo, 400, seed=seed, stop=stops[i])
        _assert_same_learner(pop.member_state_dict(i), solo.state_dict())
        assert [e["length"] for e in results[i].episodes] == [e["length"] for e in res.episodes]
        np.testing.assert_allclose([e["return"] for e in results[i].episodes], [e["return"] for e in res.episodes],
                                   rtol=1e-4)
    # independent members really differ: seeds 3 and 5 end with different weights
    assert not torch.allclose(pop.member_state_dict(0)["actor"]["mean.weight"],
                              pop.member_state_dict(1)["actor"]["mean.weight"])


def test_masked_adam_steps_only_the_chosen_members():
    torch.manual_seed(0)
    params = [torch.randn(3, 4, 5), torch.randn(3, 1, 5)]
    grads = [torch.randn_like(p) for p in params]
    ours = Adam([p.clone() for p in params], lr=1e-2, members=3)
    refs = [torch.optim.Adam([p[i].clone().requires_grad_() for p in params], lr=1e-2) for i in range(3)]
    mask = torch.tensor([True, False, True])
    for step in range(3):
        ours.step([g * (step + 1) for g in grads], mask)
        for i in (0, 2):
            for k, p in enumerate(refs[i].param_groups[0]["params"]):
                p.grad = grads[k][i] * (step + 1)
            refs[i].step()
    for k, p in enumerate(params):
        assert torch.equal(ours.params[k][1], p[1])  # left out: bit for bit unchanged
        assert torch.equal(ours.exp_avg[k][1], torch.zeros_like(p[1]))
        for i in (0, 2):
            torch.testing.assert_close(ours.params[k][i], refs[i].param_groups[0]["params"][k].detach(),
                                       rtol=1e-5, atol=1e-6)
    assert ours.steps.tolist() == [3.0, 0.0, 3.0]


def test_member_state_converts_to_and_from_a_solo_agent():
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=8, buffer_size=100, compile=False, device="cpu")
    pop = PopulationSAC(5, 2, cfg, seeds=[1, 2, 3])
    rng = np.random.default_rng(0)
    for _ in range(20):
        for i in range(3):
            pop.store(i, rng.normal(size=5), rng.uniform(-1, 1, 2), rng.normal(), rng.normal(size=5), False)
    pop.update(members=[0, 2])
    obs = rng.normal(size=(3, 5)).astype(np.float32)
    acts = pop.act(obs, deterministic=True)
    for i in range(3):
        solo = pop.member(i)
        np.testing.assert_allclose(solo.act(obs[i], deterministic=True), acts[i], rtol=1e-5, atol=1e-6)
    # a solo learner written into member 1 makes member 1 act (and learn) like that learner
    other = SAC(5, 2, cfg, seed=42)
    pop.load_member_state_dict(1, other.state_dict())
    np.testing.assert_allclose(pop.act(obs, deterministic=True)[1], other.act(obs[1], deterministic=True),
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pop.act(obs, deterministic=True)[0], acts[0], rtol=0, atol=0)  # others untouched
    assert pop.member(1).seed == 2 and pop.member_updates == [1, 0, 1]


def _pop_resume_run(tmp_path, name, interrupt_at=None):
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=32, learning_starts=120, buffer_size=600, compile=False,
                    device="cpu")
    lengths = [60, 100, 80]  # episode ends fall at different steps for each member

    def stop_for(i):
        def stop(episodes):
            if interrupt_at is not None and (i, len(episodes)) == interrupt_at:
                raise KeyboardInterrupt
            return len(episodes) >= 6 if i == 2 else False
        return stop

    def make():
        return (PopulationSAC(3, 1, cfg, seeds=[4, 5, 6]),
                [gym.make("Pendulum-v1", max_episode_steps=n) for n in lengths])

    agent, envs = make()
    kw = dict(checkpoint_path=tmp_path / name, checkpoint_every=150, stop=[stop_for(i) for i in range(3)])
    snapshot_steps = None
    try:
        res = train_population(envs, agent, 500, **kw)
    except KeyboardInterrupt:
        snapshot_steps = [m["step"] for m in load_torch(tmp_path / name)["members"]]
        agent, envs = make()  # a fresh process would start like this
        interrupt_at = None
        res = train_population(envs, agent, 500, **kw)
    return agent, res, snapshot_steps


def test_interrupted_population_resumes_exactly(tmp_path):
    a, ra, _ = _pop_resume_run(tmp_path, "unbroken.pt")
    b, rb, snapshots = _pop_resume_run(tmp_path, "resumed.pt", interrupt_at=(1, 4))  # member 1's 4th episode end
    # each member resumed from its own last episode end past 150 and 300 steps
    assert snapshots == [300, 300, 320]
    ck = load_torch(tmp_path / "unbroken.pt")
    assert [m["step"] for m in ck["members"]] == [500, 500, 480]
    for i in range(3):
        assert ra[i].episodes == rb[i].episodes and ra[i].steps == rb[i].steps
        ma, mb = a.member_state_dict(i), b.member_state_dict(i)
        for key in ("actor", "qf", "qf_target"):
            for name in ma[key]:
                assert torch.equal(ma[key][name], mb[key][name]), (i, key, name)
        assert torch.equal(ma["log_alpha"], mb["log_alpha"])


def test_population_checks_its_inputs():
    cfg = SACConfig(hidden_sizes=(8,), compile=False, device="cpu")
    with pytest.raises(ValueError, match="at least one seed"):
        PopulationSAC(3, 1, cfg, seeds=[])
    pop = PopulationSAC(3, 1, cfg, seeds=[0, 1])
    with pytest.raises(ValueError, match="2 members"):
        train_population([gym.make("Pendulum-v1")], pop, 10)
    with pytest.raises(ValueError, match="dtype must be one of float32 \\| bfloat16"):
        SACConfig(dtype="float16")


def _filled(cfg: SACConfig, seeds) -> PopulationSAC:
    pop = PopulationSAC(5, 2, cfg, seeds=seeds)
    rng = np.random.default_rng(0)
    for _ in range(200):
        for i in range(len(seeds)):
            pop.store(i, rng.normal(size=5), rng.uniform(-1, 1, 2), rng.normal(), rng.normal(size=5), rng.random() < .1)
    return pop


def test_compiled_population_update_equals_eager():
    base = dict(hidden_sizes=(16, 16), batch_size=32, buffer_size=500, device="cpu")
    eager, compiled = (_filled(SACConfig(**base, compile=c), [0, 1]) for c in (False, True))
    for members in ([0, 1], [1], [0, 1]):
        oe, oc = eager.update(members=members), compiled.update(members=members)
        for k in oe:
            torch.testing.assert_close(oc[k], oe[k], rtol=1e-4, atol=1e-5)
    for i in range(2):
        me, mc = eager.member_state_dict(i), compiled.member_state_dict(i)
        for name in me["actor"]:
            torch.testing.assert_close(mc["actor"][name], me["actor"][name], rtol=1e-4, atol=1e-5)


def test_bfloat16_update_rounds_the_products_but_stays_close():
    base = dict(hidden_sizes=(64, 64), batch_size=64, buffer_size=500, compile=False, device="cpu")
    f32, bf16 = (_filled(SACConfig(**base, dtype=d), [0, 1]) for d in ("float32", "bfloat16"))
    o32, o16 = f32.update(), bf16.update()
    assert not torch.equal(o32["q_mean"], o16["q_mean"])  # the products really ran in bf16
    torch.testing.assert_close(o16["q_mean"], o32["q_mean"], rtol=0.05, atol=0.02)
    torch.testing.assert_close(o16["q_loss"], o32["q_loss"], rtol=0.05, atol=0.02)
    assert all(p.dtype == torch.float32 for p in bf16.actor.parameters())  # weights stay fp32


def _tail_run(stops, compile: bool = False, total: int = 500):
    cfg = SACConfig(hidden_sizes=(32, 32), batch_size=32, learning_starts=100, buffer_size=1_000, compile=compile,
                    device="cpu")
    pop = PopulationSAC(3, 1, cfg, seeds=[3, 5, 7, 9])
    envs = [gym.make("Pendulum-v1", max_episode_steps=100) for _ in range(4)]
    return pop, train_population(envs, pop, total, stop=stops)


def test_members_left_running_step_as_in_a_population_that_all_runs_to_the_end():
    """Byte for byte (eager): runs that finish early are set aside, down to one member computed alone."""
    early = [lambda e: len(e) >= 2, None, lambda e: len(e) >= 3, lambda e: len(e) >= 4]  # 4 -> 3 -> 2 -> 1 live
    a, ra = _tail_run(early)
    b, rb = _tail_run([None] * 4)
    assert [len(r.episodes) for r in ra] == [2, 5, 3, 4] and [len(r.episodes) for r in rb] == [5] * 4
    for i, r in enumerate(ra):
        assert r.episodes == rb[i].episodes[:len(r.episodes)]  # returns as floats, exactly
    ma, mb = a.member_state_dict(1), b.member_state_dict(1)
    for key in ("actor", "qf", "qf_target"):
        for name in ma[key]:
            assert torch.equal(ma[key][name], mb[key][name]), (key, name)
    for key in ("actor_opt", "q_opt", "alpha_opt"):
        for x, y in zip(ma[key]["exp_avg"] + ma[key]["exp_avg_sq"], mb[key]["exp_avg"] + mb[key]["exp_avg_sq"],
                        strict=True):
            assert torch.equal(x, y)
    assert torch.equal(ma["log_alpha"], mb["log_alpha"]) and torch.equal(ma["generator"], mb["generator"])
    assert a.active == [0, 1, 2, 3]  # the loop hands the population back whole


def test_set_active_sets_members_aside_unchanged_and_shrinks_the_update():
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=8, buffer_size=100, compile=False, device="cpu")
    pop = _filled(cfg, [0, 1, 2])
    pop.update()
    before = [pop.member_state_dict(i) for i in range(3)]
    pop.set_active([2])
    assert pop.active == [2] and pop.actor.weights[0].shape[0] == 1 and pop.q_opt.exp_avg[0].shape[0] == 1
    out = pop.update(members=[2])
    assert out["q_mean"].shape == (1,)
    acts = pop.act(np.ones((3, 5), dtype=np.float32), deterministic=True)
    assert np.all(acts[:2] == 0) and np.any(acts[2] != 0)  # set-aside rows are 0
    with pytest.raises(ValueError, match="member 0 is set aside"):
        pop.update(members=[0])
    pop.set_active([0, 1, 2])
    for i in (0, 1):  # set aside: bit for bit what they were
        after = pop.member_state_dict(i)
        for key in ("actor", "qf", "qf_target"):
            for name in after[key]:
                assert torch.equal(after[key][name], before[i][key][name])
    assert not torch.equal(pop.member_state_dict(2)["actor"]["mean.weight"], before[2]["actor"]["mean.weight"])


def test_compiled_update_of_fewer_members_rounds_within_a_bound():
    """Compiled, the kernels for another member count round differently: measured and bounded here.

    The same member, from the same state, takes 20 updates computed alone and computed among 4:
    eager gives the same bytes; compiled, its weights differ by at most 1e-6 after 20 updates (measured:
    4e-9 after one, 3e-8 after 20, on a 2-core AMD EPYC), and a training run then carries the difference
    on like any rounding (docs/performance.md, "A population's tail").
    """
    base = dict(hidden_sizes=(32, 32), batch_size=32, buffer_size=500, device="cpu")
    for compile in (False, True):
        alone, among = (_filled(SACConfig(**base, compile=compile), [0, 1, 2, 3]) for _ in range(2))
        alone.set_active([3])
        for _ in range(20):
            alone.update(members=[3])
            among.update(members=[3])
        ma, mb = alone.member_state_dict(3), among.member_state_dict(3)
        diff = max((ma[k][n] - mb[k][n]).abs().max().item() for k in ("actor", "qf") for n in ma[k])
        if compile:
            assert 0.0 < diff < 1e-6, diff  # not 0: the bound is really needed
        else:
            assert diff == 0.0, diff


def test_slot_count_takes_few_sizes_and_under_twice_the_work():
    assert [slot_count(9, n) for n in range(9, 0, -1)] == [9, 9, 9, 9, 9, 4, 4, 2, 1]
    assert [slot_count(8, n) for n in range(8, 0, -1)] == [8, 8, 8, 8, 4, 4, 2, 1]
    for m in range(1, 70):
        sizes = [slot_count(m, n) for n in range(1, m + 1)]
        assert sizes[-1] == m  # a full population is never padded
        assert all(n <= s <= m and (s < 2 * n or s == n) for n, s in enumerate(sizes, start=1))
        assert len(set(sizes)) == (1 if m == 1 else 2 + int(np.ceil(np.log2(m // 2))))  # 9 members: 4
    with pytest.raises(ValueError, match="active must be in 1..9, got 0"):
        slot_count(9, 0)


def _one_by_one_run(pad: bool):
    """5 members whose runs finish one by one (5 -> 4 -> 3 -> 2 -> 1 live); the slot counts of every step."""
    cfg = SACConfig(hidden_sizes=(32, 32), batch_size=32, learning_starts=50, buffer_size=1_000, compile=False,
                    device="cpu")
    pop = PopulationSAC(3, 1, cfg, seeds=[3, 5, 7, 9, 11], pad=pad)
    envs = [gym.make("Pendulum-v1", max_episode_steps=60) for _ in range(5)]
    stops = [lambda e, k=k: len(e) >= k + 1 for k in range(4)] + [None]  # member k ends after k + 1 episodes
    seen = []
    res = train_population(envs, pop, 360, stop=stops, before_step=lambda live: seen.append((len(live), len(pop.slots))))
    return pop, res, seen


def test_padded_population_trains_every_member_exactly_as_unpadded():
    """Byte for byte (eager): padding slots with finished members changes no live member's episodes or state."""
    a, ra, seen_a = _one_by_one_run(pad=True)
    b, rb, seen_b = _one_by_one_run(pad=False)
    assert sorted(set(seen_a), reverse=True) == [(5, 5), (4, 5), (3, 5), (2, 2), (1, 1)]  # really padded
    assert sorted(set(seen_b), reverse=True) == [(n, n) for n in range(5, 0, -1)]
    assert [len(r.episodes) for r in ra] == [1, 2, 3, 4, 6]
    for i in range(5):
        assert ra[i].episodes == rb[i].episodes and ra[i].updates == rb[i].updates  # returns as floats, exactly
        ma, mb = a.member_state_dict(i), b.member_state_dict(i)
        for key in ("actor", "qf", "qf_target"):
            for name in ma[key]:
                assert torch.equal(ma[key][name], mb[key][name]), (i, key, name)
        for key in ("actor_opt", "q_opt", "alpha_opt"):
            for x, y in zip(ma[key]["exp_avg"] + ma[key]["exp_avg_sq"] + [ma[key]["steps"]],
                            mb[key]["exp_avg"] + mb[key]["exp_avg_sq"] + [mb[key]["steps"]], strict=True):
                assert torch.equal(x, y), (i, key)
        assert torch.equal(ma["log_alpha"], mb["log_alpha"]) and torch.equal(ma["generator"], mb["generator"])
        assert ma["np_rng"] == mb["np_rng"]
    assert a.active == a.slots == [0, 1, 2, 3, 4]  # handed back whole


def test_padded_population_acts_and_learns_only_its_active_members():
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=8, buffer_size=100, compile=False, device="cpu")
    pop = PopulationSAC(5, 2, cfg, seeds=[0, 1, 2, 3, 4], pad=True)
    rng = np.random.default_rng(0)
    for _ in range(20):
        for i in range(5):
            pop.store(i, rng.normal(size=5), rng.uniform(-1, 1, 2), rng.normal(), rng.normal(size=5), False)
    pop.set_active([1, 3, 4])  # 3 of 5: all 5 slots kept, 0 and 2 are padding
    assert pop.active == [1, 3, 4] and pop.slots == [0, 1, 2, 3, 4]
    before = [pop.member_state_dict(i) for i in (0, 2)]
    pop.update()
    assert pop.member_updates == [0, 1, 0, 1, 1]
    for i, d in zip((0, 2), before, strict=True):  # padding: computed, never applied
        after = pop.member_state_dict(i)
        assert all(torch.equal(after["actor"][n], d["actor"][n]) for n in d["actor"])
        assert torch.equal(after["generator"], d["generator"])  # and no random number drawn
    acts = pop.act(np.ones((5, 5), dtype=np.float32))
    assert np.all(acts[[0, 2]] == 0) and np.all(acts[[1, 3, 4]] != 0)
    with pytest.raises(ValueError, match="member 2 is set aside"):
        pop.update(members=[2])
    pop.set_active([3])  # 1 of 5: one slot
    assert pop.slots == [3] and pop.actor.weights[0].shape[0] == 1
    pop.set_active([0, 4])  # 2 of 5: member 0 comes back from where it was set aside
    assert pop.slots == [0, 4]
    assert all(torch.equal(pop.member_state_dict(0)["actor"][n], before[0]["actor"][n]) for n in before[0]["actor"])


def test_padded_population_compiles_its_update_once_per_slot_count():
    """9 members finishing one by one: 4 compiles (9, 4, 2, 1 slots) padded, one per member count unpadded.

    The graphs are counted at dynamo's backend (eager, to keep the test short); which shapes
    recompile is dynamo's guard decision, the same with inductor (benchmarks/population_tail.py
    counts inductor's).
    """
    def compiles(pad: bool, counts: range) -> tuple[int, list[int]]:
        torch._dynamo.reset()  # dynamo's cache and recompile limit are per function, shared by every test
        graphs = []

        def backend(gm, example_inputs):
            graphs.append(1)
            return gm.forward

        cfg = SACConfig(hidden_sizes=(8,), batch_size=4, buffer_size=50, compile=True, device="cpu")
        pop = PopulationSAC(3, 1, cfg, seeds=list(range(9)), pad=pad)
        pop._update_fn = torch.compile(pop._update_step, backend=backend)
        rng = np.random.default_rng(0)
        for _ in range(10):
            pop.store_many(range(9), rng.normal(size=(9, 3)), rng.uniform(-1, 1, (9, 1)), rng.normal(size=9),
                           rng.normal(size=(9, 3)), np.zeros(9))
        slots = []
        for n in counts:
            pop.set_active(range(9 - n, 9))  # member 0 finishes first, then 1, ...
            pop.learn(pop.active)
            pop.learn(pop.active)
            slots.append(len(pop.slots))
        return len(graphs), slots

    padded, slots = compiles(True, range(9, 0, -1))
    assert slots == [9, 9, 9, 9, 9, 4, 4, 2, 1] and padded == 4
    unpadded, slots = compiles(False, range(9, 4, -1))  # 9 to 5 live already take 5
    assert slots == [9, 8, 7, 6, 5] and unpadded == 5
