"""The body param: the cheetah as it was, Walker2d as its own Gymnasium env has it, and mismatches refused."""

import json
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ist import envs
from ist.bodies import BODIES, BodyMismatch, check_body, get_body

REFERENCE = json.loads((Path(__file__).parent / "data" / "cheetah_reference.json").read_text())
LEVELS = [("hc", {}), ("hch", {"d": 2.2, "h": 0.3}), ("hch", {"d": 3.2, "h": 0.35}), ("hca", {"u": 8.0}),
          ("hca", {"u": 19.5}), ("hca", {"u": 13.76, "layout": "slab"}), ("hcu", {"h": 0.3})]


def _key(name, g):
    return name + "".join(f"_{k}{v}" for k, v in g.items())


@pytest.mark.parametrize("name,g", LEVELS, ids=[_key(n, g) for n, g in LEVELS])
def test_the_cheetahs_models_and_a_fixed_seed_rollout_are_as_before_bodies(name, g):
    """tests/data/cheetah_reference.json was written by the code before ``body`` existed (417edd2)."""
    import hashlib

    assert hashlib.sha256(envs.model_xml(name, **g).encode()).hexdigest() == REFERENCE["models"][_key(name, g)]
    env = envs.make(name, max_steps=120, **g)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(7)
    total, steps, term = 0.0, 0, False
    for _ in range(120):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 6))
        total, steps = total + r, steps + 1
        if term or trunc:
            break
    ref = REFERENCE["rollouts"][_key(name, g)]
    assert steps == ref["steps"] and term == ref["terminated"]
    np.testing.assert_allclose(obs, ref["obs"], rtol=1e-9, atol=1e-9)
    assert total == pytest.approx(ref["return"], rel=1e-9, abs=1e-9)


def test_walker_source_env_is_gymnasiums_walker2d():
    """The generated Walker2d model compiles to Gymnasium's, and a fixed-seed rollout matches Walker2d-v5's."""
    ours, stock = envs.make("hc", body="walker2d"), gym.make("Walker2d-v5")
    for field in ("body_mass", "body_inertia", "geom_size", "jnt_range", "actuator_gear", "geom_friction"):
        np.testing.assert_array_equal(getattr(ours.unwrapped.model, field), getattr(stock.unwrapped.model, field))
    assert ours.spec.max_episode_steps == stock.spec.max_episode_steps == 1000
    a, _ = ours.reset(seed=5)
    b, _ = stock.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(60):
        act = rng.uniform(-1, 1, 6)
        a, ra, ta, _, _ = ours.step(act)
        b, rb, tb, _, _ = stock.step(act)
        np.testing.assert_array_equal(a, b)
        assert ra == rb and ta == tb
        if ta:
            break


def test_walker_target_env_observes_what_its_source_env_does_until_the_obstacle():
    """Before the walker reaches the hurdle its first 17 floats are Walker2d-v5's (velocities clipped to 10)."""
    target, source = envs.make("hch", body="walker2d", d=2.2, h=0.2), envs.make("hc", body="walker2d")
    a, _ = target.reset(seed=2)
    b, _ = source.reset(seed=2)
    assert a.shape == (envs.TARGET_OBS_DIM,)
    np.testing.assert_array_equal(a[:17], b)
    for _ in range(40):
        a, _, _, _, _ = target.step(np.full(6, 0.3))
        b, _, _, _, _ = source.step(np.full(6, 0.3))
    np.testing.assert_array_equal(a[:17], b)
    # terrain view: on flat ground the skills see the height itself, Walker2d's rootz
    np.testing.assert_allclose(envs.skill_observation(a, "terrain", body="walker2d")[0], a[0], atol=1e-12)
    assert target.unwrapped.model.body("torso").pos[2] == 1.25


def test_walker_falls_ends_the_episode_and_a_torso_past_the_line_succeeds():
    env = envs.make("hch", body="walker2d", d=2.2, h=0.2)
    env.reset(seed=0)
    steps, term = 0, False
    while not term and steps < 400:
        _, _, term, _, info = env.step(np.zeros(6))  # no torque: it topples within a second
        steps += 1
    assert term and not info["healthy"] and not info["success"] and steps < 300
    # upright past the finish line (x > 2.2, the hurdle behind it): the simulated state succeeds
    env.reset(seed=0)
    u = env.unwrapped
    qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
    qpos[0] = 2.3
    u.set_state(qpos, qvel)
    _, reward, term, _, info = env.step(np.zeros(6))
    assert term and info["success"] and info["healthy"] and reward > 500


def test_walker_standing_drop_is_measured():
    """A walker holding no torque settles its torso about 4 cm below its 1.25 m start before it topples."""
    env = envs.make("hc", body="walker2d")
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.zeros(6))
    drop = 1.25 - float(env.unwrapped.data.qpos[1])
    assert drop == pytest.approx(BODIES["walker2d"].standing_drop, abs=0.01)


def test_walker_ramp_success_needs_its_own_rise():
    """HCA on Walker2d: success at 1 m above the 1.25 m start, so a torso at 2.3 m (healthy height) succeeds."""
    env = envs.make("hca", body="walker2d", u=19.5)
    env.reset(seed=0)
    u = env.unwrapped
    x = envs.hca_success_x(19.5, body="walker2d") + 0.5  # ground there is above the success ground
    qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
    qpos[0], qpos[1] = x, u.ground_height(x) + 1.2
    u.set_state(qpos, qvel)
    _, _, term, _, info = env.step(np.zeros(6))
    assert info["success"] and term
    assert envs.success_ground("walker2d") == pytest.approx(1.043)
    assert envs.success_ground() == pytest.approx(1.132)


def test_body_record_and_mismatch():
    assert get_body("halfcheetah").torso_z(-0.1) == pytest.approx(0.6)
    assert get_body("walker2d").torso_z(1.1) == 1.1
    assert get_body("walker2d").rise(1.25) == 0.0 and get_body("halfcheetah").rise(0.25) == 0.25
    with pytest.raises(ValueError, match="body must be one of halfcheetah, walker2d, got 'hopper'"):
        get_body("hopper")
    check_body(None, "halfcheetah", "data/diayn/policy.pt")  # before bodies: the cheetah's
    with pytest.raises(BodyMismatch, match="made on body halfcheetah, not walker2d"):
        check_body(None, "walker2d", "data/diayn/policy.pt")
    with pytest.raises(BodyMismatch, match="made on body walker2d, not halfcheetah"):
        check_body("walker2d", "halfcheetah", "run")


def test_walker_models_keep_the_cheetahs_obstacles():
    """The obstacle code knows no body: the same boxes at the same places on both."""
    for name, g in LEVELS[1:]:
        boxes = {}
        for body in ("halfcheetah", "walker2d"):
            m = mujoco.MjModel.from_xml_string(envs.model_xml(name, body, **g))
            boxes[body] = {m.geom(i).name: (m.geom_pos[i].tolist(), m.geom_size[i].tolist())
                           for i in range(m.ngeom) if m.geom(i).name in ("hurdle", "ramp", "platform", "slab",
                                                                          "slab_box", "step0", "step1", "step2")}
        assert boxes["halfcheetah"] == boxes["walker2d"] and boxes["walker2d"]
