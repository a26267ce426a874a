"""Tests of HCA's ``layout: slab`` (the authors' 14 m slab at each slope): the compiled model by ray casts,
the settled cheetah on it, the ramp's models unchanged byte for byte, and the params that choose it."""

from __future__ import annotations

import copy
import hashlib
import math
from pathlib import Path

from ist import envs  # first: it picks MUJOCO_GL before mujoco is imported

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

from ist import params as ist_params  # noqa: E402
from ist.params import STUDY_SCHEMA, ParamError, level_name, target_levels, validate  # noqa: E402
from test_envs import _move_cheetah_away, _ray_top  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
STUDY_PARAMS = yaml.safe_load((ROOT / "study" / "params.yaml").read_text())
SLOPES = (8.0, 13.76, 19.5)  # Table 1
# The authors' rotations (axisangle 0 1 0 theta): Table 1's labels are near (pi - theta) x 57.
AUTHORS_THETA = {8.0: 3.0, 13.76: 2.9, 19.5: 2.8}
# Where the slab's upper face leaves the floor and where the ground is 1.13 m high, measured by ray casts on
# the authors' slab at their rotations (2 decimals and 1 decimal).
AUTHORS_FOOT_X = {8.0: 0.93, 13.76: 3.83, 19.5: 5.02}
AUTHORS_SUCCESS_X = {8.0: 8.9, 13.76: 8.4, 19.5: 8.2}
# sha256 of the model XML ist.envs generated before the layout key existed (mujoco 4.0.1, gymnasium 1.4.0's
# stock half_cheetah.xml): the default layout must keep every one of them.
XML_SHA256 = {
    ("hca", 8.0): "da006af0e0e39b983515dc835ab79a33b8cb0859fd26a5fe6944d8c314049a3d",
    ("hca", 13.76): "c6acaf8a65d75cd6cdb627869ce00ffb9cb91cdb0a1316edebcbf604d9f01d0a",
    ("hca", 19.5): "feec76503f87b29cfa9f75da91fca685722f671fb662db55202736a3642f65f5",
    ("hca", 30.0): "665682e4b1254fdf8928790ba28c59dd594b3ff95acc140aa1af04d4056e5196",
}
OTHER_SHA256 = {
    ("hch", (("d", 2.2), ("h", 0.3))): "b38384d507260d906a4b3db31360addba26c2f930f769d7231540f3427dcfc4e",
    ("hcu", (("h", 0.25),)): "cffed0b7181bd55497272ac01440865e055a635fe7d5696070621ef4ad68426b",
    ("hc", ()): "6433d51706c45af0ddc6b178c996dbaf85f82bb810650b3d84674cf5c909a37d",
}


def _slab(u):
    env = envs.make("hca", u=u, layout="slab")
    env.reset(seed=0)
    return env, env.unwrapped


def _bisect(pred, lo, hi, tol=1e-7):
    """The x in [lo, hi] where ``pred`` turns true (false at lo, true at hi)."""
    assert not pred(lo) and pred(hi)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if pred(mid) else (mid, hi)
    return 0.5 * (lo + hi)


def _measure(base):
    """(foot x, 1.13 m x) by ray casts: where rays first hit the slab, and where it is 1.132 m high."""
    foot = _bisect(lambda x: _ray_top(base, x)[1] == "slab", -1.0, 7.9)
    success = _bisect(lambda x: _ray_top(base, x)[0] >= envs.RAMP_SUCCESS_GROUND, foot, 11.0)
    return foot, success


# --------------------------------------------------------------------------- geometry by ray casts
@pytest.mark.parametrize("u", SLOPES)
def test_slab_foot_and_success_point_measured_by_rays(u):
    """At Table 1's slopes the face's foot and the 1.13 m point lie within 5 cm of the authors' slab at their
    rotations (the labels differ from pi - theta by up to 0.11 degrees), and match ist.envs' own geometry."""
    env, base = _slab(u)
    _move_cheetah_away(base)
    foot, success = _measure(base)
    assert foot == pytest.approx(AUTHORS_FOOT_X[u], abs=0.05)
    assert success == pytest.approx(AUTHORS_SUCCESS_X[u], abs=0.05)
    assert foot == pytest.approx(envs.hca_foot_x(u, "slab"), abs=1e-5)
    assert success == pytest.approx(envs.hca_success_x(u, "slab"), abs=1e-5)
    # the slope of the face, from two rays on it
    (z1, g1), (z2, g2) = _ray_top(base, foot + 1.0), _ray_top(base, foot + 6.0)
    assert g1 == g2 == "slab"
    assert math.degrees(math.atan2(z2 - z1, 5.0)) == pytest.approx(u, abs=1e-6)
    env.close()


@pytest.mark.parametrize("u", SLOPES)
def test_authors_rotations_reproduce_their_numbers(u):
    """u = degrees(pi - theta) builds the authors' slab exactly: their numbers to their rounding."""
    exact = math.degrees(math.pi - AUTHORS_THETA[u])
    env, base = _slab(exact)
    _move_cheetah_away(base)
    foot, success = _measure(base)
    assert foot == pytest.approx(AUTHORS_FOOT_X[u], abs=0.01)
    assert success == pytest.approx(AUTHORS_SUCCESS_X[u], abs=0.05)
    env.close()


def test_slab_at_2_8_is_the_authors_compiled_box():
    """The slab at u = degrees(pi - 2.8) compiles to the authors' box: pos 8 0 0, half sizes 7 and 1,
    axisangle 0 1 0 2.8; and the box under its far end stands on the floor, x in [12, 18], 1 m high."""
    ref = mujoco.MjModel.from_xml_string(
        '<mujoco><compiler angle="radian"/><worldbody>'
        '<geom name="slab" type="box" pos="8 0 0" size="7 1 1" axisangle="0 1 0 2.8"/></worldbody></mujoco>')
    env, base = _slab(math.degrees(math.pi - 2.8))
    m = base.model
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "slab")
    np.testing.assert_allclose(m.geom_quat[i], ref.geom_quat[0], atol=1e-12)
    np.testing.assert_allclose(m.geom_pos[i], ref.geom_pos[0], atol=1e-12)
    np.testing.assert_allclose(m.geom_size[i][[0, 2]], ref.geom_size[0][[0, 2]], atol=1e-12)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "slab_box")
    np.testing.assert_allclose(m.geom_pos[j], [15.0, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(m.geom_size[j][[0, 2]], [3.0, 0.5], atol=1e-12)
    assert m.geom_contype[i] == m.geom_conaffinity[i] == m.geom_contype[j] == m.geom_conaffinity[j] == 1
    env.close()


@pytest.mark.parametrize("u", SLOPES)
def test_ground_height_is_what_the_rays_see(u):
    """The observation's terrain (height_above_ground, the skills' terrain view) is the compiled terrain:
    the floor, the slab's face and its near and far edges, the box past the slab's end, the floor past 18."""
    env, base = _slab(u)
    _move_cheetah_away(base)
    xs = np.concatenate([np.linspace(-2.0, 20.0, 221), [envs.hca_foot_x(u, "slab") + 1e-4, 18.0 - 1e-4, 18.01]])
    for x in xs:
        z, geom = _ray_top(base, x)
        assert base.ground_height(x) == pytest.approx(z, abs=1e-7), (x, geom)
    top = max(_ray_top(base, x)[0] for x in np.linspace(10.0, 16.0, 601))
    assert top == pytest.approx(7.0 * math.sin(math.radians(u)) + math.cos(math.radians(u)), abs=2e-3)
    assert _ray_top(base, 17.5) == (pytest.approx(1.0, abs=1e-9), "slab_box")
    assert _ray_top(base, 18.5) == (pytest.approx(0.0, abs=1e-9), "floor")
    env.close()


def test_at_8_degrees_the_slab_starts_with_a_1_6_cm_step():
    """The slab's near end is fixed (x = 8 - 7 cos u), so at 8 degrees its upper edge clears the floor."""
    env, base = _slab(8.0)
    _move_cheetah_away(base)
    foot = envs.hca_foot_x(8.0, "slab")
    z, geom = _ray_top(base, foot + 1e-4)
    assert geom == "slab" and z == pytest.approx(math.cos(math.radians(8)) - 7 * math.sin(math.radians(8)), abs=1e-3)
    assert z == pytest.approx(0.016, abs=5e-4)
    assert _ray_top(base, foot - 1e-4)[1] == "floor"
    env.close()


def test_observation_on_the_slab():
    env, base = _slab(19.5)
    obs, info = env.reset(seed=1)
    x, dx_obstacle, height, above = obs[17:]
    assert dx_obstacle == pytest.approx(envs.hca_foot_x(19.5, "slab") - x)
    assert height == pytest.approx(7.0 * math.sin(math.radians(19.5)) + math.cos(math.radians(19.5)))
    assert above == pytest.approx(0.7 + base.data.qpos[1])  # the floor under the torso at the start
    assert info["success"] is False
    check_env(base, skip_render_check=True)
    env.close()


# --------------------------------------------------------------------------- the cheetah on the slab
def _settled_flat_pose(base, steps=100):
    """The unactuated cheetah dropped on the floor in front of the slab, after ``steps`` steps, and its infos."""
    qpos = np.zeros(base.model.nq)
    qpos[0], qpos[1] = -1.0, -0.1
    base.set_state(qpos, np.zeros(base.model.nv))
    infos = [base.step(np.zeros(6))[4] for _ in range(steps)]
    return base.data.qpos.copy(), infos


def test_dropped_on_the_floor_it_settles_and_does_not_succeed():
    env, base = _slab(8.0)
    pose, infos = _settled_flat_pose(base)
    assert not any(i["success"] for i in infos)
    assert pose[1] == pytest.approx(-envs.STANDING_DROP, abs=0.02)  # the drop the 1.13 m rule assumes
    assert abs(pose[0] + 1.0) < 0.05 and abs(pose[2]) < 0.2  # in place, upright
    env.close()


def test_at_rest_on_the_8_degree_slab_success_needs_the_1_13_m_ground():
    """An unactuated cheetah settles 0.4 m down the 8 degree slab: below the 1.13 m point it never succeeds,
    above it it succeeds at rest (steeper slabs: it slides or tips, so only the placement test below)."""
    env, base = _slab(8.0)
    tan_u = math.tan(math.radians(8.0))
    x_success = envs.hca_success_x(8.0, "slab")
    for x, succeeds in ((x_success - 0.23 / tan_u, False), (x_success + 0.27 / tan_u, True)):
        qpos = np.zeros(base.model.nq)
        qpos[0], qpos[1] = x, base.ground_height(x) + 0.6 - 0.7
        base.set_state(qpos, np.zeros(base.model.nv))
        infos = [base.step(np.zeros(6))[4] for _ in range(100)]
        assert infos[-1]["success"] is succeeds and any(i["success"] for i in infos) is succeeds
        ground = base.ground_height(float(base.data.qpos[0]))
        assert base.data.qpos[1] == pytest.approx(ground - envs.STANDING_DROP, abs=0.05)  # standing on the face
    env.close()


@pytest.mark.parametrize("u", SLOPES)
def test_standing_pose_on_the_slab_succeeds_past_the_1_13_m_point(u):
    """The settled standing pose, pitched to the slope and set on the face 10 cm (of ground height) either side
    of the 1.13 m point: one zero-action step succeeds above it and not below."""
    env, base = _slab(u)
    pose, _ = _settled_flat_pose(base)
    for dz, succeeds in ((-0.1, False), (0.1, True)):
        x = envs.hca_success_x(u, "slab") + dz / math.tan(math.radians(u))
        qpos = pose.copy()
        qpos[0], qpos[1], qpos[2] = x, base.ground_height(x) + pose[1], pose[2] - math.radians(u)
        base.set_state(qpos, np.zeros(base.model.nv))
        assert base.ground_height(x) == pytest.approx(envs.RAMP_SUCCESS_GROUND + dz, abs=1e-9)
        assert env.step(np.zeros(6))[4]["success"] is succeeds
    env.close()


# --------------------------------------------------------------------------- the default is today's ramp
@pytest.mark.parametrize("u", sorted(u for _, u in XML_SHA256))
def test_default_layout_keeps_todays_model_bytes(u):
    for xml in (envs.model_xml("hca", u=u), envs.model_xml("hca", u=u, layout="ramp")):
        assert hashlib.sha256(xml.encode()).hexdigest() == XML_SHA256[("hca", u)]
    assert envs.validate_geometry("hca", u=u, layout="ramp") == {"u": u}  # no layout key: today's geometry
    slab = envs.model_xml("hca", u=u, layout="slab") if u >= 8.0 else None
    assert slab is None or hashlib.sha256(slab.encode()).hexdigest() != XML_SHA256[("hca", u)]


@pytest.mark.parametrize("name, g", sorted(OTHER_SHA256))
def test_other_families_keep_todays_model_bytes(name, g):
    assert hashlib.sha256(envs.model_xml(name, **dict(g)).encode()).hexdigest() == OTHER_SHA256[(name, g)]


def test_make_and_the_gymnasium_id_take_the_layout():
    env = envs.make("hca", u=13.76, layout="slab")
    by_id = gymnasium.make(envs.ENV_IDS["hca"], u=13.76, layout="slab")
    ramp = envs.make("hca", u=13.76, layout="ramp")
    for e in (env, by_id):
        assert e.unwrapped.geometry == {"u": 13.76, "layout": "slab"} and e.unwrapped.layout == "slab"
        assert mujoco.mj_name2id(e.unwrapped.model, mujoco.mjtObj.mjOBJ_GEOM, "slab") >= 0
        assert mujoco.mj_name2id(e.unwrapped.model, mujoco.mjtObj.mjOBJ_GEOM, "ramp") == -1
    assert env.unwrapped.fullpath == by_id.unwrapped.fullpath  # the one cached model file
    assert ramp.unwrapped.geometry == {"u": 13.76} and ramp.unwrapped.layout == "ramp"
    assert ramp.unwrapped.fullpath == envs.make("hca", u=13.76).unwrapped.fullpath
    for e in (env, by_id, ramp):
        e.close()


@pytest.mark.parametrize("name, kw, message", [
    ("hca", {"layout": "slabs"}, r"^hca: layout must be one of ramp, slab, got 'slabs'$"),
    ("hca", {"layout": 1}, r"^hca: layout must be one of ramp, slab, got 1$"),
    ("hca", {"u": 5.0, "layout": "slab"},
     r"^hca: u must be in \[8, 45\) degrees with layout slab \(below 8 the slab's near end stands above the floor\), "
     r"got 5\.0$"),
    ("hca", {"u": 45.0, "layout": "slab"}, r"^hca: u must be in \(0, 45\) degrees, got 45\.0$"),
    ("hch", {"layout": "slab"}, r"^hch: unknown geometry keyword\(s\) \['layout'\]; allowed: \['d', 'h'\]$"),
    ("hcu", {"layout": "ramp"}, r"^hcu: unknown geometry keyword\(s\) \['layout'\]; allowed: \['h'\]$"),
])
def test_bad_layouts_are_refused(name, kw, message):
    with pytest.raises(ValueError, match=message):
        envs.validate_geometry(name, **kw)
    if name == "hca":  # make checks the geometry the same way; hch and hcu refuse layout as a keyword
        with pytest.raises(ValueError, match=message):
            envs.make(name, **kw)
    else:
        with pytest.raises(ValueError, match=rf"^{name}: unknown keyword\(s\) \['layout'\]; allowed: "):
            envs.make(name, **kw)


def test_make_lists_layout_among_hcas_keywords():
    with pytest.raises(ValueError, match=r"^hca: unknown keyword\(s\) \['lay'\]; allowed: \['height', 'layout', "):
        envs.make("hca", lay="slab")


# --------------------------------------------------------------------------- params
def _with(base, **families):
    p = copy.deepcopy(base)
    for fam, spec in families.items():
        p["envs"][fam] = spec
    return p


def test_layouts_agree_between_params_and_envs():
    assert ist_params.HCA_LAYOUTS == envs.HCA_LAYOUTS


def test_envs_hca_layout_slab_reaches_every_level():
    levels = PARAMS["envs"]["hca"]["levels"]
    p = validate(_with({**PARAMS, "transfer": {**PARAMS["transfer"], "env": "hca"}},
                       hca={"levels": levels, "layout": "slab"}))
    assert p["envs"]["hca"] == {"levels": [{"u": g["u"], "layout": "slab"} for g in levels]}
    assert [level_name(f, g) for f, g in target_levels(p)] == ["hca_u8_slab", "hca_u13.76_slab", "hca_u19.5_slab"]
    assert validate(p) == p  # the normalised form checks to itself (a study unit's params are checked again)
    ramp = validate(_with(PARAMS, hca={"levels": levels, "layout": "ramp"}))
    assert ramp["envs"] == validate(PARAMS)["envs"]  # naming the default changes nothing
    assert [level_name("hca", g) for g in ramp["envs"]["hca"]["levels"]] == ["hca_u8", "hca_u13.76", "hca_u19.5"]


def test_a_level_may_name_its_own_layout():
    p = validate(_with(PARAMS, hca={"levels": [{"u": 8.0}, {"u": 8.0, "layout": "slab"}]}))
    names = [level_name("hca", g) for g in p["envs"]["hca"]["levels"]]
    assert names == ["hca_u8", "hca_u8_slab"]  # the two are other envs: their names differ
    q = validate(_with(PARAMS, hca={"levels": [{"u": 8.0, "layout": "ramp"}, {"u": 19.5}], "layout": "slab"}))
    assert q["envs"]["hca"]["levels"] == [{"u": 8.0}, {"u": 19.5, "layout": "slab"}]


def test_existing_level_names_are_unchanged():
    assert level_name("hch", {"d": 2.2, "h": 0.3}) == "hch_d2.2_h0.3"
    assert level_name("hca", {"u": 13.76}) == "hca_u13.76"
    assert level_name("hca", {"u": 8.0, "layout": "ramp"}) == "hca_u8"
    assert level_name("hcu", {"h": 0.35}) == "hcu_h0.35"


@pytest.mark.parametrize("family, spec, message", [
    ("hca", {"levels": [{"u": 8.0}], "layout": "slabs"}, r"^envs\.hca\.layout must be one of ramp, slab; got 'slabs'$"),
    ("hca", {"levels": [{"u": 8.0}], "layout": None}, r"^envs\.hca\.layout must be one of ramp, slab; got None$"),
    ("hca", {"levels": [{"u": 8.0}], "layouts": "slab"},
     r"^envs\.hca\.layouts is not a known key; allowed under envs\.hca: levels, layout$"),
    ("hca", {"levels": [{"u": 8.0, "layout": "wedge"}]},
     r"^envs\.hca\.levels\[0\]: hca: layout must be one of ramp, slab, got 'wedge'$"),
    ("hca", {"levels": [{"u": 6.0}], "layout": "slab"}, r"^envs\.hca\.levels\[0\]: hca: u must be in \[8, 45\)"),
    ("hch", {"levels": [{"d": 2.2, "h": 0.3}], "layout": "slab"},
     r"^envs\.hch\.layout is not a known key; allowed under envs\.hch: levels$"),
    ("hcu", {"levels": [{"h": 0.25}], "layout": "ramp"},
     r"^envs\.hcu\.layout is not a known key; allowed under envs\.hcu: levels$"),
    ("hcu", {"levels": [{"h": 0.25, "layout": "slab"}]},
     r"^envs\.hcu\.levels\[0\]: hcu: unknown geometry keyword\(s\) \['layout'\]; allowed: \['h'\]$"),
    ("hca", {"layout": "slab"}, r"^envs\.hca must be \{levels: \[geometry, \.\.\.\]\} with at least one level"),
])
def test_bad_envs_layout_params_are_refused(family, spec, message):
    with pytest.raises(ParamError, match=message):
        validate(_with(PARAMS, **{family: spec}))
    with pytest.raises(ParamError, match=message):  # a study's params check envs with the same rule
        validate(_with(STUDY_PARAMS, **{family: spec}), STUDY_SCHEMA, what="study/params.yaml")


def test_a_studys_params_take_the_layout():
    levels = STUDY_PARAMS["envs"]["hca"]["levels"]
    s = validate(_with(STUDY_PARAMS, hca={"levels": levels, "layout": "slab"}), STUDY_SCHEMA)
    assert all(g["layout"] == "slab" for g in s["envs"]["hca"]["levels"])


# --------------------------------------------------------------------------- the transfer stage's runs
def test_the_transfer_stage_trains_on_the_slab():
    """params.yaml's envs.hca.layout reaches the env each run builds, and the run's directory names the slab."""
    from ist import runs, transfer

    p = validate(_with({**PARAMS, "transfer": {**PARAMS["transfer"], "env": "hca", "shards": 1}},
                       hca={"levels": [{"u": 19.5}], "layout": "slab"}))
    plan = runs.plan(p)
    assert [(f, g) for f, g, _ in plan] == [("hca", {"u": 19.5, "layout": "slab"})] * len(p["transfer"]["seeds"])
    family, geometry, seed = plan[0]
    env = transfer.make_method_env("sac", family, geometry, 10)
    assert env.unwrapped.layout == "slab" and env.unwrapped.geometry == geometry
    assert runs.run_dir("out", family, geometry, seed) == Path("out") / "hca_u19.5_slab" / f"seed{seed}"
    assert transfer.run_seed(seed, level_name(family, geometry)) != transfer.run_seed(seed, "hca_u19.5")
    env.close()
