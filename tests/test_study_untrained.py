"""Success before learning (ist.study.untrained): the untrained policies' episodes and the paper's cells.

Real simulated states: a success forced by placing the torso past the finish line; the batched episodes of
a policy against the same episodes played one by one; the untrained networks against a run's population at
step 0; the episodes a committed run began before learning; the paper's cells at known rates.
"""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest
import torch

from ist import envs, transfer
from ist.params import ParamError, level_name
from ist.study import before_learning as bl
from ist.study import untrained as ut
from ist.study.studies import STUDIES

AUTHORS = STUDIES["authors"]


def short(params: dict, cap: int, learning_starts: int) -> dict:
    """The study's params with every episode cap ``cap`` and the warm-up ``learning_starts`` steps."""
    p = copy.deepcopy(params)
    p["transfer"]["max_steps"] = {k: cap for k in p["transfer"]["max_steps"]}
    p["transfer"]["learning_starts"] = learning_starts
    return p


class PastTheLine:
    """An HCH env whose every reset places the torso at x = 3 m, past the finish line d = 2.2 (a real state)."""

    def __init__(self, env):
        self.env = env

    def reset(self, seed=None):
        obs, info = self.env.reset(seed=seed)
        u = self.env.unwrapped
        qpos = u.data.qpos.copy()
        qpos[0] = 3.0
        u.set_state(qpos, u.data.qvel.copy())
        return u._get_obs(), info

    def step(self, action):
        return self.env.step(action)


def test_lockstep_counts_a_forced_success_and_plays_the_failures_to_the_cap(one_thread):
    cap = 7
    played = [PastTheLine(envs.make("hch", max_steps=cap, d=2.2, h=0.3)), envs.make("hch", max_steps=cap, d=2.2, h=0.3)]
    steps = []

    def act(obs, live, t):
        steps.append((t, list(live)))
        assert obs.shape == (len(live), envs.TARGET_OBS_DIM)
        return np.zeros((len(live), 6), dtype=np.float32)

    rows = ut.lockstep(played, [0, 1], act)
    # the torso past x = 2.2, upright: the first step succeeds and ends that episode; the other runs to the cap
    assert [r["success"] for r in rows] == [True, False] and [r["length"] for r in rows] == [1, cap]
    assert rows[0]["return"] > envs.SUCCESS_BONUS["hch"] - 10  # the success bonus was paid
    assert steps[0] == (0, [0, 1]) and steps[1:] == [(t, [1]) for t in range(1, cap)]  # only live envs act


@pytest.mark.parametrize("method", ["pst", "ist_published", "sac"])
def test_the_batched_episodes_are_the_episodes_played_one_by_one(method, one_thread):
    """Warm-up steps, then policy samples: each episode of a batch is that episode alone, up to float rounding
    (3 steps: the contact dynamics have not yet grown the batched products' rounding)."""
    params = short(AUTHORS.load_params(), cap=3, learning_starts=1)
    skills = ut.method_skills(method, params, AUTHORS.inputs) if method != "sac" else None
    ids = [0, 1, 2, 5]
    batch = ut.method_episodes(method, params, "hcu", {"h": 0.3}, 1, ids, skills=skills)
    alone = [ut.method_episodes(method, params, "hcu", {"h": 0.3}, 1, [e], skills=skills)[0] for e in ids]
    assert [r["episode"] for r in batch] == ids
    for b, a in zip(batch, alone, strict=True):
        assert b["length"] == a["length"] == 3 and b["return"] == pytest.approx(a["return"], abs=1e-4)
    # and the episodes differ from each other: each has its own reset seed and generators
    assert len({round(r["return"], 6) for r in batch}) == len(ids)


def test_the_warm_up_plays_uniform_policy_actions_then_the_policy_samples(one_thread):
    """SAC on the raw env: during the warm-up the env action is the episode's own uniform draw; after it,
    tanh(mean + std * noise) of the initial actor at the observation, with the episode's own noise."""
    params = short(AUTHORS.load_params(), cap=4, learning_starts=2)
    seen = []
    env = envs.make("hch", max_steps=4, d=3.2, h=0.35)
    orig = env.step

    def step(a):
        seen.append((env.unwrapped._get_obs().copy(), np.asarray(a, dtype=np.float64).copy()))
        return orig(a)

    env.step = step
    ut.method_episodes("sac", params, "hch", {"d": 3.2, "h": 0.35}, 2, [7], envs=[env])
    agent = ut.initial_agent("sac", params, "hch", {"d": 3.2, "h": 0.35}, 2, envs.TARGET_OBS_DIM, 6)
    rng, gen = ut.episode_generators(agent.seed, 7)
    want = [rng.uniform(-1.0, 1.0, 6).astype(np.float32) for _ in range(2)]
    with torch.no_grad():
        for obs, _ in seen[2:]:
            mean, log_std = agent.actor(torch.as_tensor(obs[None], dtype=torch.float32))
            want.append(torch.tanh(mean + log_std.exp() * torch.randn((6,), generator=gen)).numpy()[0])
    assert len(seen) == 4
    for (_, got), w in zip(seen, want, strict=True):
        np.testing.assert_allclose(got, w, atol=1e-6)


def test_the_untrained_networks_are_a_runs_at_step_0(one_thread):
    """The agents a study run's population (ist.transfer.run_population) holds at step 0 have these actors."""
    params = AUTHORS.load_params()
    tp = {**params["transfer"], "episodes": 0, "eval_episodes": 0}
    runs = [("hch", {"d": 2.2, "h": 0.3}, 0), ("hca", {"u": 13.76}, 1), ("hcu", {"h": 0.35}, 2)]
    rows = transfer.run_population("bias", runs, tp, device="cpu", compile=False, bias_skills=3)
    for (family, geometry, seed), row in zip(runs, rows, strict=True):
        assert row["steps"] == 0
        mine = ut.initial_agent("bias", params, family, geometry, seed, envs.TARGET_OBS_DIM, 4)
        theirs = row["agent"].actor.state_dict()
        assert mine.seed == row["run_seed"] == transfer.run_seed(seed, level_name(family, geometry))
        for k, v in mine.actor.state_dict().items():
            assert torch.equal(v, theirs[k]), k
    other = ut.initial_agent("bias", params, "hch", {"d": 2.2, "h": 0.3}, 1, envs.TARGET_OBS_DIM, 4)
    first = rows[0]["agent"].actor.state_dict()
    assert not all(torch.equal(v, first[k]) for k, v in other.actor.state_dict().items())  # another seed's


def test_the_skills_are_the_runs():
    """bias composes IST's 3 zero skills; pst and pss the authors' six primitive skills; ist_published their three."""
    params = AUTHORS.load_params()
    assert ut.method_skills("sac", params, AUTHORS.inputs) is None
    k = {m: ut.method_skills(m, params, AUTHORS.inputs).k for m in ("bias", "pst", "pss", "ist_published")}
    assert k == {"bias": 3, "pst": 6, "pss": 6, "ist_published": 3}
    wrapped = ut.method_envs("pss", params, "hca", {"u": 8.0}, 2, ut.method_skills("pss", params, AUTHORS.inputs))
    assert len(wrapped) == 2 and wrapped[0].mode == "select" and wrapped[0].spec.max_episode_steps == 1000


def test_random_plays_within_the_env_action_space_and_is_reproducible(one_thread):
    a = ut.random_episodes("hcu", {"h": 0.25}, [0, 1], cap=5)
    b = ut.random_episodes("hcu", {"h": 0.25}, [0, 1], cap=5)
    assert a == b and [r["length"] for r in a] == [5, 5] and a[0]["return"] != a[1]["return"]


def test_pooled_pools_the_seeds_of_a_policy_and_level():
    rows = [{"policy": "pst", "family": "hch", "level": "hch_d2.2_h0.3", "seed": s, "episodes": 100, "successes": k}
            for s, k in enumerate([1, 2, 0])]
    rows.append({"policy": "random", "family": "hch", "level": "hch_d2.2_h0.3", "seed": None, "episodes": 100,
                 "successes": 4})
    assert bl.pooled(rows) == [
        {"policy": "pst", "family": "hch", "level": "hch_d2.2_h0.3", "episodes": 300, "success_rate": 0.01},
        {"policy": "random", "family": "hch", "level": "hch_d2.2_h0.3", "episodes": 100, "success_rate": 0.04}]
    assert list(bl.pooled(rows)[0]) == list(bl.COLUMNS)


def test_the_rollouts_file_keeps_every_seeds_counts_and_pools_to_the_committed_table(tmp_path):
    rows = [{"policy": "pss", "family": "hca", "level": "hca_u8", "geometry": {"u": 8.0}, "seed": s, "episodes": 100,
             "successes": k} for s, k in ((0, 3), (1, 0), (2, 7))]
    rows.append({"policy": "random", "family": "hca", "level": "hca_u8", "geometry": {"u": 8.0}, "seed": None,
                 "episodes": 100, "successes": 0})
    ut.write_seeds(rows, tmp_path / "seeds.csv")
    assert ut.read_seeds(tmp_path / "seeds.csv") == [{k: r[k] for k in ut.SEED_COLUMNS} for r in rows]
    (tmp_path / "bad.csv").write_text("policy,level,successes\npss,hca_u8,3\n")
    with pytest.raises(ValueError, match="untrained_rollouts"):
        ut.read_seeds(tmp_path / "bad.csv")
    # the committed rollouts (stage untrained_rollouts) pool to the committed table (stage untrained)
    reports = STUDIES["first"].reports
    committed = pd.read_csv(reports / "untrained.csv")
    pooled = pd.DataFrame(bl.pooled(ut.read_seeds(reports / "untrained_seeds.csv")), columns=bl.COLUMNS)
    assert len(committed) == 9 * 7 and list(committed["policy"]) == list(pooled["policy"])
    assert (committed["episodes"] == pooled["episodes"]).all()
    assert np.allclose(committed["success_rate"], pooled["success_rate"], rtol=1e-5, atol=0)


def test_prelearning_episodes_are_those_begun_before_learning_starts():
    assert bl.prelearning_episodes([500, 1000, 1500], 256) == 1  # only episode 0 (caps above 256)
    assert bl.prelearning_episodes([107, 607], 256) == 2  # episode 0 succeeded at step 107
    assert bl.prelearning_episodes([100, 200, 256, 700], 256) == 3  # episode 3 begins at step 256: learning on
    assert bl.prelearning_episodes([], 256) == 0
    # a committed run: ist_published on HCH d=3.2 h=0.3, seed 0, succeeded in its first episode (step 107)
    pre = bl.committed_prelearning([AUTHORS.runs / "alpha-auto" / "ist_published" / "hch"], 256)
    assert pre[("ist_published", "hch_d3.2_h0.3")][0] == 2 and pre[("ist_published", "hch_d2.2_h0.3")] == [1, 1, 1]


def test_the_chances_are_hand_computed():
    assert bl.tail(0.5, 2, 1) == pytest.approx(0.75) and bl.tail(0.1, 3, 2) == pytest.approx(3 * 0.01 * 0.9 + 0.001)
    assert bl.tail(0.3, 1, 0) == 1.0
    assert bl.upper_bound(0, 300) == pytest.approx(1 - 0.05 ** (1 / 300))  # Clopper-Pearson at 0 successes
    assert bl.upper_bound(3, 3) == 1.0


def test_a_paper_cell_needs_success_before_learning_where_it_allows_fewer_failures():
    levels = ["hca_u8", "hcu_h0.35"]
    pre = {(m, lv): [1, 1, 2] for m in ("ist", "pst", "pss", "sac") for lv in levels}
    rates = [{"policy": p, "level": "hca_u8", "episodes": 300, "success_rate": 0.1}
             for p in ("ist_published", "ist", "pst", "pss", "sac")]
    cells = {(c["method"], c["level"]): c for c in bl.paper_cells(pre, rates, levels)}
    assert len(cells) == 8
    ist = cells["ist", "hca_u8"]  # 100.0 %: no failure allowed, and every run begins 1 episode before learning
    assert (ist["allowed_failures"], ist["prelearning_min"], ist["prelearning_max"], ist["needs_success"]) == (0, 1, 2, True)
    assert [s["policy"] for s in ist["standins"]] == ["ist_published", "ist"]
    assert ist["standins"][0]["chance"] == pytest.approx(0.1) and ist["standins"][0]["successes"] == 30
    assert cells["pst", "hca_u8"]["allowed_failures"] == 1 and not cells["pst", "hca_u8"]["needs_success"]  # 99.9
    assert cells["pss", "hcu_h0.35"]["allowed_failures"] == 1000  # '—': 0 %
    assert not any(c["needs_success"] for k, c in cells.items() if k != ("ist", "hca_u8"))


def test_a_bad_episode_count_is_refused_before_any_episode():
    with pytest.raises(ParamError, match="episodes"):
        ut.untrained({"first": (STUDIES["first"].load_params(), STUDIES["first"].inputs)}, episodes=0,
                     plan=[("sac", "first")])
