"""Tests of ist.envs: geometry measured in the compiled models, contacts, task logic, API."""

from __future__ import annotations

import math
import os

from ist import envs  # first: it picks MUJOCO_GL before mujoco is imported

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

TARGETS = ("hch", "hca", "hcu")
TABLE1 = {
    "hch": [{"d": 2.2, "h": 0.3}, {"d": 3.2, "h": 0.3}, {"d": 3.2, "h": 0.35}],
    "hca": [{"u": 8.0}, {"u": 13.76}, {"u": 19.5}],
    "hcu": [{"h": 0.25}, {"h": 0.3}, {"h": 0.35}],
}
LEVELS = [(name, g) for name, lv in TABLE1.items() for g in lv]
STOCK_XML = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", "half_cheetah.xml")


def _base(name, **g):
    env = envs.make(name, **g)
    env.reset(seed=0)
    return env, env.unwrapped


def _move_cheetah_away(base):
    """Park the cheetah far behind the track so rays from above only see the terrain."""
    qpos = base.data.qpos.copy()
    qpos[0] = -20.0
    base.set_state(qpos, np.zeros(base.model.nv))
    mujoco.mj_forward(base.model, base.data)


def _ray_top(base, x, y=0.0):
    """(height, geom name) of the first surface hit by a ray straight down at (x, y)."""
    geomid = np.array([-1], dtype=np.int32)
    dist = mujoco.mj_ray(base.model, base.data, np.array([x, y, 10.0]), np.array([0.0, 0.0, -1.0]),
                         None, 1, -1, geomid)
    assert dist >= 0, f"ray at x={x} hit nothing"
    return 10.0 - dist, mujoco.mj_id2name(base.model, mujoco.mjtObj.mjOBJ_GEOM, int(geomid[0]))


# --------------------------------------------------------------------------- API / gymnasium
@pytest.mark.parametrize("name", envs.ENV_NAMES)
def test_gymnasium_check_env(name):
    env = envs.make(name)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("name", TARGETS)
def test_registered_ids_build_the_same_env(name):
    g = TABLE1[name][-1]
    env = gymnasium.make(envs.ENV_IDS[name], **g)
    assert env.spec.id == envs.ENV_IDS[name]
    assert env.unwrapped.geometry == g
    assert env.spec.max_episode_steps == 500
    env.close()


def _wrappers(env):
    out = []
    while isinstance(env, gymnasium.Wrapper):
        out.append(type(env).__name__)
        env = env.env
    return out


def _truncation_step(env, limit):
    """The step at which an episode of zero actions ends (it must be truncated, never terminated)."""
    env.reset(seed=0)
    for t in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(np.zeros(6))
        assert not terminated
        if truncated:
            return t
    return None


@pytest.mark.parametrize("name", TARGETS)
def test_spec_tells_the_time_limit_and_there_is_only_one(name):
    assert envs.DEFAULT_MAX_STEPS == 500
    assert gymnasium.spec(envs.ENV_IDS[name]).max_episode_steps == 500  # what tools read from the registry
    env = envs.make(name, max_steps=30)
    assert env.spec.max_episode_steps == 30 and _wrappers(env).count("TimeLimit") == 1
    assert _truncation_step(env, 40) == 30
    same = gymnasium.make(env.spec)  # rebuilt from its spec: the same single limit
    assert same.spec.max_episode_steps == 30 and _wrappers(same).count("TimeLimit") == 1
    assert _truncation_step(same, 40) == 30
    direct = gymnasium.make(envs.ENV_IDS[name], max_episode_steps=20)
    assert direct.spec.max_episode_steps == 20 and _truncation_step(direct, 40) == 20
    # the env itself never truncates: a limit above the default is not cut at 500
    assert _truncation_step(env.unwrapped, 510) is None
    for e in (env, same, direct):
        e.close()


def test_a_cap_above_the_default_is_honoured():
    env = envs.make("hch", max_steps=600)  # PSS's cap is 1000 in params.yaml
    assert env.spec.max_episode_steps == 600 and _truncation_step(env, 601) == 600
    env.close()
    assert envs.make("hch").spec.max_episode_steps == 500


def test_max_steps_given_to_gymnasium_make_is_refused_with_the_way_to_do_it():
    with pytest.raises(ValueError, match=r"hch: the time limit is Gymnasium's TimeLimit .*"
                                         r"max_episode_steps=300"):
        gymnasium.make(envs.ENV_IDS["hch"], max_steps=300)
    with pytest.raises(ValueError, match=r"hcu: .*ist\.envs\.make\('hcu', max_steps=300\)"):
        envs.HalfCheetahUpstairsEnv(max_steps=300)


def test_constants_and_defaults():
    assert envs.SOURCE_OBS_DIM == 17
    assert envs.TARGET_OBS_DIM == 17 + len(envs.TASK_FEATURES)
    assert set(envs.ENV_NAMES) == {"hc", "hch", "hca", "hcu"}
    assert envs.validate_geometry("hch") == {"d": 2.2, "h": 0.3}
    assert envs.validate_geometry("hca") == {"u": 8.0}
    assert envs.validate_geometry("hcu") == {"h": 0.25}
    assert envs.validate_geometry("hc") == {}
    out = envs.validate_geometry("hch", d=3, h=np.float32(0.5))
    assert out == {"d": 3.0, "h": 0.5} and all(type(v) is float for v in out.values())


@pytest.mark.parametrize("name, kwargs, match", [
    ("hch", {"h": -0.1}, r"hch: h must be in \(0, 1\] m, got -0.1"),
    ("hch", {"h": 0.0}, r"hch: h must be in \(0, 1\]"),
    ("hch", {"h": 1.5}, r"hch: h must be in"),
    ("hch", {"d": 1.0}, r"hch: d must be in \[2.2, 20\]"),
    ("hch", {"d": float("nan")}, r"hch: d must be in"),
    ("hch", {"h": "tall"}, r"hch: h must be a number"),
    ("hcu", {"h": "0.3"}, r"hcu: h must be a number in \(0, 0.6\] m, got '0.3'"),
    ("hch", {"d": True}, r"hch: d must be a number"),
    ("hca", {"u": np.bool_(True)}, r"hca: u must be a number"),
    ("hca", {"u": None}, r"hca: u must be a number"),
    ("hca", {"u": 0.0}, r"hca: u must be in \(0, 45\) degrees"),
    ("hca", {"u": 45.0}, r"hca: u must be in \(0, 45\)"),
    ("hca", {"u": -3}, r"hca: u must be in"),
    ("hcu", {"h": 0.7}, r"hcu: h must be in \(0, 0.6\] m, got 0.7"),
    ("hcu", {"h": -1}, r"hcu: h must be in"),
    ("hcu", {"u": 8.0}, r"hcu: unknown geometry keyword.*'u'.*allowed: \['h'\]"),
    ("hc", {"h": 0.3}, r"hc: unknown geometry keyword"),
    ("hcx", {}, r"env name must be one of \['hc', 'hch', 'hca', 'hcu'\], got 'hcx'"),
])
def test_bad_geometry_is_rejected(name, kwargs, match):
    with pytest.raises(ValueError, match=match):
        envs.validate_geometry(name, **kwargs)
    with pytest.raises(ValueError, match=match.split(" must")[0].split(": unknown")[0]):
        envs.make(name, **kwargs)


def test_make_rejects_unknown_keywords_and_bad_max_steps():
    with pytest.raises(ValueError, match=r"hch: unknown keyword.*'max_step'.*allowed"):
        envs.make("hch", max_step=10)
    with pytest.raises(ValueError, match=r"hcu: max_steps must be a positive integer, got 0"):
        envs.make("hcu", max_steps=0)
    with pytest.raises(ValueError, match=r"hch: h must be in"):
        gymnasium.make("ist/HalfCheetahHurdle-v0", h=2.0)


def test_model_cache_is_keyed_by_geometry():
    a = envs.model_path("hch", d=2.2, h=0.3)
    assert envs.model_path("hch", d=2.2, h=0.3) == a
    b = envs.model_path("hch", d=2.2, h=0.35)
    assert b != a
    with open(b) as f:
        assert f.read() == envs.model_xml("hch", d=2.2, h=0.35)
    assert "settotalmass" not in envs.model_xml("hcu")


# --------------------------------------------------------------------------- the cheetah
def _cheetah_arrays(model):
    body = slice(1, model.nbody)  # all but the world
    g = model.geom_bodyid > 0
    return {
        "body_mass": model.body_mass[body], "body_inertia": model.body_inertia[body],
        "body_pos": model.body_pos[body], "body_quat": model.body_quat[body],
        "body_ipos": model.body_ipos[body], "body_iquat": model.body_iquat[body],
        "body_parentid": model.body_parentid[body],
        "jnt_type": model.jnt_type, "jnt_axis": model.jnt_axis, "jnt_pos": model.jnt_pos,
        "jnt_range": model.jnt_range, "jnt_limited": model.jnt_limited, "jnt_stiffness": model.jnt_stiffness,
        "dof_damping": model.dof_damping, "dof_armature": model.dof_armature,
        "geom_type": model.geom_type[g], "geom_size": model.geom_size[g], "geom_pos": model.geom_pos[g],
        "geom_quat": model.geom_quat[g], "geom_friction": model.geom_friction[g],
        "geom_contype": model.geom_contype[g], "geom_conaffinity": model.geom_conaffinity[g],
        "geom_condim": model.geom_condim[g], "geom_solref": model.geom_solref[g],
        "geom_solimp": model.geom_solimp[g], "geom_bodyid": model.geom_bodyid[g],
        "actuator_gear": model.actuator_gear, "actuator_ctrlrange": model.actuator_ctrlrange,
        "actuator_trnid": model.actuator_trnid, "timestep": np.array([model.opt.timestep]),
        "gravity": model.opt.gravity, "qpos0": model.qpos0,
        "body_invweight0": model.body_invweight0[body], "dof_invweight0": model.dof_invweight0,
    }


@pytest.mark.parametrize("name, g", [("hc", {})] + LEVELS[::2])
def test_compiled_cheetah_equals_halfcheetah_v5(name, g, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the stock XML's settotalmass warning goes to ./MUJOCO_LOG.TXT
    stock = _cheetah_arrays(mujoco.MjModel.from_xml_path(STOCK_XML))
    env, base = _base(name, **g)
    ours = _cheetah_arrays(base.model)
    assert abs(base.model.body_mass[1:].sum() - 14.0) < 1e-9
    for key, ref in stock.items():
        np.testing.assert_allclose(ours[key], ref, rtol=1e-12, atol=1e-14, err_msg=key)
    assert base.dt == pytest.approx(0.05)
    env.close()


@pytest.mark.parametrize("name", TARGETS)
def test_observation_starts_with_halfcheetah_v5_obs(name):
    src = envs.make("hc")
    env = envs.make(name)
    o_src, _ = src.reset(seed=3)
    o, info = env.reset(seed=3)
    assert info["success"] is False
    assert o.shape == (envs.TARGET_OBS_DIM,) and o.dtype == np.float64
    np.testing.assert_array_equal(o[:17], o_src)
    rng = np.random.default_rng(0)
    for _ in range(5):  # same dynamics while far from any obstacle
        a = rng.uniform(-1, 1, 6)
        o_src, *_ = src.step(a)
        o, _, _, _, info = env.step(a)
        assert isinstance(info["success"], bool)
    np.testing.assert_allclose(o[:17], o_src, rtol=0, atol=1e-12)
    base = env.unwrapped
    qpos = base.data.qpos
    np.testing.assert_array_equal(o[:17], np.concatenate([qpos[1:], base.data.qvel]))
    x, dx_obstacle, height, above = o[17:]
    near = {"hch": envs.hurdle_x(2.2) - 0.1, "hca": 5.0, "hcu": 1.0}[name]
    top = {"hch": 0.3, "hca": 2.0, "hcu": 0.25}[name]
    assert x == qpos[0]
    assert dx_obstacle == pytest.approx(near - qpos[0])
    assert height == pytest.approx(top)
    assert above == pytest.approx(0.7 + qpos[1])  # flat floor under the torso at the start
    src.close()
    env.close()


def test_task_features_follow_the_next_obstacle():
    env, base = _base("hcu", h=0.3)
    qpos = base.data.qpos.copy()
    qpos[0], qpos[1] = 3.5, 0.6 + 0.1  # over the second step, torso 0.7 + 0.7 = 1.4 m high
    base.set_state(qpos, np.zeros(9))
    x, dx, top, above = base._get_obs()[17:]
    assert (x, top) == (3.5, pytest.approx(0.6))
    assert dx == pytest.approx(3.0 - 3.5)
    assert above == pytest.approx(1.4 - 0.6)
    qpos[0] = 9.0  # all passed: the last step
    base.set_state(qpos, np.zeros(9))
    assert base._get_obs()[18:20] == pytest.approx([5.0 - 9.0, 0.9])
    env.close()


# --------------------------------------------------------------------------- geometry by ray casts
@pytest.mark.parametrize("g", TABLE1["hch"])
def test_hurdle_geometry_measured_by_rays(g):
    env, base = _base("hch", **g)
    _move_cheetah_away(base)
    xc = {2.2: 1.0, 3.2: 1.5}[g["d"]]  # the authors' placements
    for x in (xc - 0.099, xc, xc + 0.099):
        z, geom = _ray_top(base, x)
        assert geom == "hurdle" and z == pytest.approx(g["h"], abs=1e-9)
    for x in (xc - 0.101, xc + 0.101, g["d"]):
        z, geom = _ray_top(base, x)
        assert geom == "floor" and z == pytest.approx(0.0, abs=1e-9)
    # across the whole track width
    assert _ray_top(base, xc, y=0.99)[1] == "hurdle" and _ray_top(base, xc, y=-0.99)[1] == "hurdle"
    env.close()


@pytest.mark.parametrize("g", TABLE1["hca"])
def test_ramp_geometry_measured_by_rays(g):
    env, base = _base("hca", **g)
    _move_cheetah_away(base)
    run = 2.0 / math.tan(math.radians(g["u"]))  # the ramp rises 2 m
    x1, x2 = 5.0 + 0.2 * run, 5.0 + 0.8 * run
    (z1, g1), (z2, g2) = _ray_top(base, x1), _ray_top(base, x2)
    assert g1 == g2 == "ramp"
    assert math.degrees(math.atan2(z2 - z1, x2 - x1)) == pytest.approx(g["u"], abs=1e-6)
    assert z1 == pytest.approx(0.4, abs=1e-9)  # foot at x = 5, 2 m rise over the run
    z, geom = _ray_top(base, 4.95)
    assert geom == "floor" and z == pytest.approx(0.0, abs=1e-9)
    for x in (5.0 + run + 0.01, 5.0 + run + 10.0):
        z, geom = _ray_top(base, x)
        assert geom == "platform" and z == pytest.approx(2.0, abs=1e-9)
    # the terrain the rays see is the one the observation's height_above_ground measures from
    for x in (4.0, x1, x2, 5.0 + run + 5.0):
        assert base.ground_height(x) == pytest.approx(_ray_top(base, x)[0], abs=1e-9)
    env.close()


@pytest.mark.parametrize("g", TABLE1["hca"])
def test_ramp_rises_well_past_the_success_height(g):
    """The terrain reaches 1.5 m at every Table 1 slope and never falls before the platform's end."""
    env, base = _base("hca", **g)
    _move_cheetah_away(base)
    xs = np.linspace(5.0, envs.ramp_top_x(g["u"]) + 19.0, 60)
    heights = [_ray_top(base, x)[0] for x in xs]
    assert max(heights) >= 1.5 and np.all(np.diff(heights) >= -1e-9)
    # a standing torso reaches the success line (1 m above its start) where the ground is 1.13 m high
    assert base.ground_height(envs.ramp_success_x(g["u"])) == pytest.approx(1.132, abs=1e-9)
    env.close()


def _settle_standing(base, x, steps=100):
    """Drop the cheetah onto the terrain at x (torso 0.6 m above the ground) and let it settle unactuated."""
    qpos = np.zeros(base.model.nq)
    qpos[0], qpos[1] = x, base.ground_height(x) + 0.6 - 0.7
    base.set_state(qpos, np.zeros(base.model.nv))
    infos = [base.step(np.zeros(6))[4] for _ in range(steps)]
    return infos


def test_hca_success_is_climbing_1m_not_a_bounce():
    """A cheetah standing still on the ramp succeeds once the ground beneath it is about 1.13 m high.

    On the old HCA (a platform exactly 1 m high) a cheetah standing on top never succeeded: its
    torso settles 0.13 m below its start height (qpos[1] = -0.132 on flat ground). At 8 degrees an
    unactuated cheetah stays put (it slides 0.4 m back while settling; on steeper slopes it slides
    down or tips over, so they are not used here).
    """
    u = 8.0
    env, base = _base("hca", u=u)
    tan_u = math.tan(math.radians(u))
    low = _settle_standing(base, 5.0 + 0.9 / tan_u)  # ground 0.9 m high: not yet
    assert not any(i["success"] for i in low)
    assert 0.9 - 0.3 < base.data.qpos[1] < 0.9
    high = _settle_standing(base, 5.0 + 1.4 / tan_u)  # ground 1.4 m high: standing there is success
    assert high[-1]["success"] is True and base.data.qpos[1] >= 1.0
    env.close()
    flat_env, flat = _base("hch", d=20.0, h=0.3)
    _settle_standing(flat, -1.0)
    assert flat.data.qpos[1] == pytest.approx(-envs.STANDING_DROP, abs=0.02)  # the settled drop the rule assumes
    flat_env.close()


@pytest.mark.parametrize("g", TABLE1["hcu"])
def test_steps_geometry_measured_by_rays(g):
    env, base = _base("hcu", **g)
    _move_cheetah_away(base)
    h = g["h"]
    for i, (x0, x1) in enumerate([(1, 3), (3, 5), (5, 7)]):
        for x in (x0 + 0.01, 0.5 * (x0 + x1), x1 - 0.01):
            z, geom = _ray_top(base, x)
            assert geom == f"step{i}" and z == pytest.approx((i + 1) * h, abs=1e-9)
    for x in (0.99, 7.01):
        z, geom = _ray_top(base, x)
        assert geom == "floor" and z == pytest.approx(0.0, abs=1e-9)
    env.close()


# --------------------------------------------------------------------------- obstacles are solid
def _contacts_with(base, geom_name):
    gid = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_GEOM, geom_name)
    others = []
    for c in base.data.contact[: base.data.ncon]:
        if gid in (c.geom1, c.geom2):
            others.append(c.geom2 if c.geom1 == gid else c.geom1)
    return [int(base.model.geom_bodyid[o]) for o in others]


@pytest.mark.parametrize("name, g, geom, x, z", [
    ("hch", {"d": 2.2, "h": 0.3}, "hurdle", 1.0, 0.15),
    ("hch", {"d": 3.2, "h": 0.35}, "hurdle", 1.5, 0.2),
    ("hca", {"u": 13.76}, "ramp", 5.0 + 0.5 / math.tan(math.radians(13.76)), 0.47),
    ("hca", {"u": 8.0}, "platform", 22.0, 1.95),
    ("hcu", {"h": 0.3}, "step0", 2.0, 0.28),
    ("hcu", {"h": 0.3}, "step1", 4.0, 0.58),
    ("hcu", {"h": 0.3}, "step2", 6.0, 0.88),
])
def test_torso_inside_an_obstacle_makes_contact(name, g, geom, x, z):
    env, base = _base(name, **g)
    qpos = np.zeros(base.model.nq)
    qpos[0], qpos[1] = x, z - 0.7  # torso origin (world z = 0.7 + rootz) just inside the obstacle
    base.set_state(qpos, np.zeros(base.model.nv))
    mujoco.mj_forward(base.model, base.data)
    bodies = _contacts_with(base, geom)
    assert bodies and all(b > 0 for b in bodies), f"no cheetah contact with {geom}"
    env.close()


def test_cheetah_running_into_the_hurdle_is_stopped():
    env, base = _base("hch", d=2.2, h=0.6)
    qpos = np.zeros(base.model.nq)
    qvel = np.zeros(base.model.nv)
    qvel[0] = 4.0  # thrown forward at 4 m/s at a 0.6 m hurdle, no actuation
    base.set_state(qpos, qvel)
    for _ in range(60):
        env.step(np.zeros(6))
    assert base.data.qpos[0] < 1.0  # a ghost hurdle would let it slide to x > 2
    env.close()


# --------------------------------------------------------------------------- task logic
_PAST_FINISH = {  # (x, rootz) of a torso that has completed the task
    "hch": (2.7, 0.0),
    "hca": (envs.ramp_success_x(8.0) + 0.5, 1.1),  # torso 0.6 m above the ramp, 1.1 m above its start
    "hcu": (6.5, 3 * 0.25 + 0.1),
}


@pytest.mark.parametrize("name", TARGETS)
def test_success_ends_the_episode_with_the_bonus(name):
    env, base = _base(name)
    x, rootz = _PAST_FINISH[name]
    qpos = np.zeros(base.model.nq)
    qpos[0], qpos[1] = x, rootz
    base.set_state(qpos, np.zeros(base.model.nv))
    obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert info["success"] is True and terminated is True and truncated is False
    q = base.data.qpos
    shaping = {"hch": 0.0, "hca": q[1], "hcu": q[1] - 0.5 * q[2]}[name]
    expected = (q[0] - x) / 0.05 - 1.0 + shaping + envs.SUCCESS_BONUS[name]
    assert reward == pytest.approx(expected, abs=1e-9)
    assert envs.SUCCESS_BONUS == {"hch": 500.0, "hca": 1500.0, "hcu": 1500.0}

    qpos[2] = math.pi  # the same place upside down
    base.set_state(qpos, np.zeros(base.model.nv))
    _, reward, terminated, _, info = env.step(np.zeros(6))
    assert info["success"] is False and terminated is False
    assert reward < 100
    env.close()


@pytest.mark.parametrize("pitch, flipped", [(-2.84, False), (2.99, False), (-2.86, True), (3.01, True),
                                            (2 * math.pi, True)])
def test_flip_rule_bounds(pitch, flipped):
    env, base = _base("hch")
    qpos = np.zeros(base.model.nq)
    qpos[0], qpos[1], qpos[2] = 2.7, 0.5, pitch
    base.set_state(qpos, np.zeros(base.model.nv))
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert info["success"] is (not flipped) and terminated is (not flipped)
    env.close()


def test_hca_success_needs_the_height_not_the_distance():
    env, base = _base("hca", u=19.5)
    qpos = np.zeros(base.model.nq)
    qpos[0], qpos[1] = envs.ramp_top_x(19.5) + 25.0, 0.0  # far along, but on the floor past the platform's end
    base.set_state(qpos, np.zeros(base.model.nv))
    assert env.step(np.zeros(6))[4]["success"] is False
    env.close()


@pytest.mark.parametrize("name", TARGETS)
def test_standing_still_never_succeeds_and_is_truncated(name):
    env, base = _base(name)
    zero = np.zeros(6)
    for t in range(1, 501):
        _, reward, terminated, truncated, info = env.step(zero)
        assert not terminated and not info["success"]
        assert truncated is (t == 500)
    assert reward < 0
    env.close()


def test_hc_keeps_halfcheetah_v5_reward_and_time_limit():
    env = envs.make("hc", max_steps=7)
    env.reset(seed=0)
    base = env.unwrapped
    a = np.full(6, 0.5)
    for t in range(1, 8):
        x0 = base.data.qpos[0]
        _, reward, terminated, truncated, _ = env.step(a)
        assert reward == pytest.approx((base.data.qpos[0] - x0) / 0.05 - 0.1 * 6 * 0.25)
        assert not terminated and truncated is (t == 7)
    env.close()
    assert envs.make("hc").spec.max_episode_steps == 1000
    assert env.spec.max_episode_steps == 7 and _wrappers(env).count("TimeLimit") == 1
