import copy
import importlib
import importlib.util
from pathlib import Path

import pytest
import yaml

from ist.params import (ALL_METHODS, DISC_FEATURES, STUDY_SCHEMA, ParamError, level_name, load_study, target_levels,
                        validate)

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
STUDY_PARAMS = yaml.safe_load((ROOT / "study" / "params.yaml").read_text())


def _with(path: str, value, *more, base: dict = PARAMS):
    """PARAMS (or ``base``) with ``path`` set to ``value`` (and further path, value pairs)."""
    p = copy.deepcopy(base)
    pairs = [(path, value)] + list(zip(more[::2], more[1::2], strict=True))
    for key, v in pairs:
        *parents, last = key.split(".")
        node = p
        for k in parents:
            node = node[k]
        node[last] = v
    return p


def test_shipped_params_are_valid_and_select_the_hch_levels():
    params = validate(PARAMS)
    assert [level_name(f, g) for f, g in target_levels(params)] == ["hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"]
    params["transfer"]["env"] = "all"
    assert len(target_levels(params)) == 9


@pytest.mark.parametrize("path,value,message", [
    ("pretrain.n_skills", 1, r"pretrain\.n_skills must be an integer >= 2, got 1"),
    ("pretrain.steps", 0, r"pretrain\.steps must be an integer >= 1"),
    ("pretrain.typo", 3, r"pretrain\.typo is not a known key; allowed under pretrain: source, n_skills"),
    ("pretrain.source", "garage", r"pretrain\.source must be one of diayn, authors; got 'garage'"),
    ("transfer.env", "hcx", r"transfer\.env must be one of hch, hca, hcu, all; got 'hcx'"),
    ("transfer.methods", ["ist", "ppo"],
     r"transfer\.methods: unknown method 'ppo'; allowed: ist, pst, pss, sac, ist_published, bias"),
    ("transfer.seeds", [0, 1.5], r"transfer\.seeds must be a non-empty list of non-negative integers"),
    ("transfer.seeds", "0", r"transfer\.seeds must be a non-empty list"),
    ("ica.fun", "tanh", r"ica\.fun must be one of logcosh, exp, cube, sigmoid"),
    ("ica.n_components", 7, r"ica\.n_components must be 'auto' or an integer in \[1, pretrain\.n_skills=6\], got 7"),
    ("collect.sampling", "uniform", r"collect\.sampling must be one of skills, random"),
    ("device", "tpu", r"device must be one of auto, cpu, cuda"),
    ("envs.hch.levels", [{"d": 2.2, "h": -0.1}], r"envs\.hch\.levels\[0\]: .*\bh\b"),
    ("envs.hca.levels", [{"u": 50.0}], r"envs\.hca\.levels\[0\]: .*\bu\b"),
    ("envs.hch.levels", [{"d": 0.5, "h": 0.3}], r"envs\.hch\.levels\[0\]: .*\bd\b"),
    ("envs.hcu.levels", [{"height": 0.3}], r"envs\.hcu\.levels\[0\]: .*height"),
    # geometry values are numbers: a quoted YAML value is text, and a bool is not a number either
    ("envs.hcu.levels", [{"h": "0.3"}], r"envs\.hcu\.levels\[0\]: hcu: h must be a number in \(0, 0\.6\] m, got '0\.3'$"),
    ("envs.hch.levels", [{"d": 2.2, "h": True}], r"envs\.hch\.levels\[0\]: hch: h must be a number"),
    # sane sizes: a batch at most 65,536, a buffer at most 1e7 transitions
    ("transfer.batch_size", 1_000_000_000, r"transfer\.batch_size must be an integer in \[1, 65536\], got 1000000000$"),
    ("pretrain.buffer_size", 10**9, r"pretrain\.buffer_size must be an integer in \[1, 10000000\], got 1000000000$"),
    # the new keys
    ("pretrain.milestones", [200000, 100000], r"pretrain\.milestones must be a list of increasing positive integers"),
    ("pretrain.disc_features", "pose", r"pretrain\.disc_features must be one of full, qvel, x_velocity; got 'pose'"),
    ("pretrain.dtype", "float16", r"pretrain\.dtype must be one of float32, bfloat16; got 'float16'"),
    ("transfer.input_clip", 0, r"transfer\.input_clip must be a number > 0 \(standard deviations; \.inf: no clipping\), got 0$"),
    ("transfer.input_clip", -1.0, r"transfer\.input_clip must be a number > 0"),
    ("transfer.input_clip", "5", r"transfer\.input_clip must be a number > 0"),
    ("transfer.input_clip", float("nan"), r"transfer\.input_clip must be a number > 0"),
    ("transfer.skill_obs", "ground", r"transfer\.skill_obs must be one of terrain, world; got 'ground'"),
    ("distill.test_fraction", 0, r"distill\.test_fraction must be a finite number in \(0, 0\.9\], got 0\.0$"),
    ("distill.test_fraction", 0.95, r"distill\.test_fraction must be a finite number in \(0, 0\.9\]"),
    ("distill.per_skill_head", "yes", r"distill\.per_skill_head must be true or false, got 'yes'$"),
    ("distill.sigma_floor", 1.0, r"distill\.sigma_floor must be a number in \[0, 1\) \(a fraction of each skill's "
                                 r"scale; 0: off\), got 1\.0$"),
    ("distill.sigma_floor", -0.1, r"distill\.sigma_floor must be a number in \[0, 1\)"),
    ("distill.sigma_floor", float("nan"), r"distill\.sigma_floor must be a number in \[0, 1\)"),
    ("distill.input_clip", 5.0, r"distill\.input_clip is not a known key"),  # moved to transfer.input_clip
    ("distill.val_fraction", 0.9, r"distill\.val_fraction \+ distill\.test_fraction must be < 1 \(the rest trains\), "
                                  r"got 0\.9 \+ 0\.1$"),
    ("pretrain.milestones", [100000, 500000], r"pretrain\.milestones must not exceed pretrain\.steps=400000 "
                                              r"\(training ends there: the milestone would never be measured\), got 500000$"),
    ("transfer.lr", float("nan"), r"transfer\.lr must be a finite number in \(0, inf\), got nan"),
    ("transfer.max_steps", 0, r"transfer\.max_steps must be an integer >= 1 \(every method\) or a mapping of "
                              r"ist, pst, pss, sac \(and optionally ist_published, bias\) to integers >= 1, got 0$"),
    ("transfer.max_steps", True, r"transfer\.max_steps must be an integer >= 1 \(every method\) or a mapping"),
    ("transfer.max_steps", {"ist": 500, "pst": 500, "pss": 1000}, r"transfer\.max_steps must be .* got \{'ist'"),
    ("transfer.max_steps", {"ist": 500, "pst": 500, "pss": 1000, "sac": 500, "ppo": 1},
     r"transfer\.max_steps must be an integer >= 1 \(every method\) or a mapping of ist, pst, pss, sac \(and "
     r"optionally ist_published, bias\)"),
    ("transfer.max_steps", {"ist": 500, "pst": 500, "pss": 0, "sac": 500},
     r"transfer\.max_steps\.pss must be an integer >= 1, got 0$"),
    ("transfer.max_steps", {"ist": 500, "pst": 500, "pss": 1000.0, "sac": 500},
     r"transfer\.max_steps\.pss must be an integer >= 1, got 1000\.0$"),
])
def test_bad_values_name_the_key_and_what_is_allowed(path, value, message):
    with pytest.raises(ParamError, match=message):
        validate(_with(path, value))


@pytest.mark.parametrize("path,value,message", [
    ("study.by_level", "pss", r"study\.by_level must be a list \(possibly empty\) drawn from ist, pst, pss, sac, got 'pss'"),
    ("study.arm_levels", [], r"study\.arm_levels must be a non-empty list of distinct level names such as hch_d2\.2_h0\.3, got \[\]$"),
    ("study.arm_levels", ["hch_d2.2_h0.3", 3], r"study\.arm_levels must be a non-empty list of distinct level names"),
    ("study.by_level", ["pss", "ppo"], r"study\.by_level: unknown method 'ppo'; allowed: ist, pst, pss, sac"),
    ("study.threads", 0, r"study\.threads must be an integer >= 1, got 0$"),
    ("study.frames", ["ist", "ppo"], r"study\.frames: unknown method 'ppo'; allowed: ist, pst, pss, sac"),
    ("study.budget", [{"episodes": 1000, "methods": ["ist"], "levels": ["hch_d2.2_h0.3"]},
                      {"episodes": 500, "methods": ["sac"], "levels": ["hch_d2.2_h0.3"]}],
     r"^study\.budget: every group has one number of episodes .*got \[500, 1000\]$"),
    ("study.budget", [{"episodes": 1000, "methods": ["ppo"], "levels": ["hch_d2.2_h0.3"]}],
     r"^study\.budget\[0\]\.methods: unknown method 'ppo'"),
    ("study.budget", {"episodes": 1000}, r"^study\.budget must be null or a mapping of episodes, methods and levels"),
    ("transfer.max_steps", 0, r"transfer\.max_steps must be an integer >= 1 \(every method\) or a mapping of "),
    ("transfer.batch_size", 200_000, r"transfer\.batch_size must be an integer in \[1, 65536\], got 200000"),
    ("transfer.buffer_size", 10, r"^transfer\.batch_size must be <= transfer\.buffer_size=10"),  # the rules across keys
])
def test_a_studys_bad_values_name_the_key_and_what_is_allowed(path, value, message):
    with pytest.raises(ParamError, match=message):
        validate(_with(path, value, base=STUDY_PARAMS), STUDY_SCHEMA)


def test_the_study_has_its_own_params_file_and_params_yaml_none_of_it():
    """study/params.yaml holds seed, device, compile, transfer, envs and study (its body, left out, is the
    cheetah); params.yaml no study group."""
    study = load_study(ROOT / "study" / "params.yaml")
    assert list(study) == ["seed", "device", "compile", "transfer", "envs", "study", "body"]
    assert study["body"] == "halfcheetah"
    assert "study" not in PARAMS
    with pytest.raises(ParamError, match=r"^study is not a known top-level key of params\.yaml; allowed: seed, "):
        validate({**PARAMS, "study": STUDY_PARAMS["study"]})
    with pytest.raises(ParamError, match=r"^pretrain is not a known top-level key of study/params\.yaml; allowed: "
                                         r"seed, device, compile, body, transfer, envs, study$"):
        validate({**STUDY_PARAMS, "pretrain": PARAMS["pretrain"]}, STUDY_SCHEMA, what="study/params.yaml")
    with pytest.raises(ParamError, match=r"^study/params\.yaml is missing study$"):
        validate({k: v for k, v in STUDY_PARAMS.items() if k != "study"}, STUDY_SCHEMA, what="study/params.yaml")
    with pytest.raises(ParamError, match=r"no_such\.yaml not found"):
        load_study(ROOT / "no_such.yaml")


def test_a_study_may_hold_one_family_and_params_yaml_holds_all_three():
    """The Walker2d study's file holds its hurdle levels only; params.yaml missing a family fails naming it, and a
    study whose transfer.env trains a family its envs lack fails naming transfer.env."""
    walker = load_study(ROOT / "study" / "walker2d" / "params.yaml")
    assert walker["body"] == "walker2d" and list(walker["envs"]) == ["hch"]
    assert walker["study"]["steps"] == 120_000 and walker["transfer"]["steps"] is None  # each unit sets its own
    from ist.study import plan

    assert [lv.name for lv in plan.study_levels(walker)] == ["hch_d2.2_h0.1", "hch_d2.2_h0.2"]
    p = copy.deepcopy(PARAMS)
    del p["envs"]["hca"]
    with pytest.raises(ParamError, match=r"^envs is missing envs\.hca$"):
        validate(p)
    raw = yaml.safe_load((ROOT / "study" / "walker2d" / "params.yaml").read_text())
    raw["transfer"]["env"] = "all"
    with pytest.raises(ParamError, match=r"^transfer\.env: all trains families the envs lack; allowed: hch$"):
        validate(raw, STUDY_SCHEMA)


def test_missing_group_is_named():
    p = copy.deepcopy(PARAMS)
    del p["distill"]
    with pytest.raises(ParamError, match="missing distill"):
        validate(p)


@pytest.mark.parametrize("group", ["transfer", "pretrain"])
def test_batch_must_fit_in_the_buffer(group):
    with pytest.raises(ParamError, match=rf"^{group}\.batch_size must be <= {group}\.buffer_size=10 "
                                         r"\(a batch is drawn from the buffer\), got 256$"):
        validate(_with(f"{group}.buffer_size", 10))
    validate(_with(f"{group}.buffer_size", 256))  # equal is fine


def test_pretrain_steps_must_pass_learning_starts():
    """100 steps with learning_starts 5000: DIAYN would never update (SAC updates once step > learning_starts)."""
    with pytest.raises(ParamError, match=r"^pretrain\.steps must be an integer > pretrain\.learning_starts=5000 "
                                         r"\(DIAYN makes no update before that many steps\), got 100$"):
        validate(_with("pretrain.steps", 100))
    with pytest.raises(ParamError, match=r"pretrain\.steps must be an integer > pretrain\.learning_starts=5000"):
        validate(_with("pretrain.steps", 5000))
    validate(_with("pretrain.steps", 5001, "pretrain.milestones", []))


def test_transfer_budget_must_pass_learning_starts():
    """A run takes at most episodes x max_steps[method] env steps; below learning_starts SAC never updates."""
    with pytest.raises(ParamError, match=r"^transfer\.learning_starts must be < transfer\.episodes x "
                                         r"transfer\.max_steps\.ist = 1 x 500 = 500, the most env steps an? ist run takes"):
        validate(_with("transfer.episodes", 1, "transfer.learning_starts", 500))
    # only the listed methods count: PSS alone has a 1000-step cap
    validate(_with("transfer.episodes", 1, "transfer.learning_starts", 500, "transfer.methods", ["pss"]))
    # a per-method cap: the smallest listed one decides
    caps = {"ist": 500, "pst": 500, "pss": 1000, "sac": 100}
    with pytest.raises(ParamError, match=r"transfer\.max_steps\.sac = 3 x 100 = 300"):
        validate(_with("transfer.episodes", 3, "transfer.learning_starts", 300, "transfer.max_steps", caps))
    validate(_with("transfer.episodes", 3, "transfer.learning_starts", 299, "transfer.max_steps", caps))
    # a step budget below the episodes' decides instead; above them, the episodes do
    with pytest.raises(ParamError, match=r"^transfer\.learning_starts must be < transfer\.steps = 256, the most env "
                                         r"steps an? ist run takes"):
        validate(_with("transfer.steps", 256, "transfer.learning_starts", 256))
    validate(_with("transfer.steps", 257, "transfer.learning_starts", 256))
    assert validate(_with("transfer.steps", 10**9))["transfer"]["steps"] == 10**9
    assert validate(copy.deepcopy(PARAMS))["transfer"]["steps"] is None  # params.yaml's null: no step budget
    absent = copy.deepcopy(PARAMS)
    del absent["transfer"]["steps"], absent["pretrain"]["healthy_reward"]
    assert validate(absent)["transfer"]["steps"] is None  # absent: as before the key existed
    assert validate(absent)["pretrain"]["healthy_reward"] == 0.0
    for bad in (0, 2.5, "1e5"):
        with pytest.raises(ParamError, match=r"^transfer\.steps must be an integer >= 1"):
            validate(_with("transfer.steps", bad))


def test_max_steps_is_always_a_mapping_of_every_method():
    params = validate(PARAMS)
    # the authors' caps; ist_published and bias (IST with other skills) take ist's unless named
    assert params["transfer"]["max_steps"] == {"ist": 500, "pst": 500, "pss": 1000, "sac": 500, "ist_published": 500,
                                               "bias": 500}
    assert validate(_with("transfer.max_steps", 250))["transfer"]["max_steps"] == {m: 250 for m in ALL_METHODS}
    named = validate(_with("transfer.max_steps", {"ist": 400, "pst": 500, "pss": 1000, "sac": 500, "bias": 300}))
    assert named["transfer"]["max_steps"]["bias"] == 300 and named["transfer"]["max_steps"]["ist_published"] == 400
    assert validate(params) == params  # normalised params validate again unchanged


def test_new_keys_and_their_defaults():
    params = validate(PARAMS)
    assert params["pretrain"]["disc_features"] == "x_velocity"  # a deviation from the paper's "full": README, "Skills that move"
    assert params["pretrain"]["dtype"] == "float32"
    assert params["transfer"]["input_clip"] == 5.0 and params["transfer"]["skill_obs"] == "terrain"
    assert validate(_with("transfer.input_clip", float("inf")))["transfer"]["input_clip"] == float("inf")  # .inf: off
    for key in ("pretrain.disc_features", "pretrain.dtype", "transfer.input_clip", "transfer.skill_obs",
                "transfer.max_steps"):
        p = copy.deepcopy(PARAMS)
        group, name = key.split(".")
        del p[group][name]
        with pytest.raises(ParamError, match=rf"{group} is missing {key}"):
            validate(p)
    for f in DISC_FEATURES:
        assert validate(_with("pretrain.disc_features", f))["pretrain"]["disc_features"] == f


def test_disc_features_names_match_ist_diayn():
    diayn = importlib.import_module("ist.diayn")
    if not hasattr(diayn, "DISC_FEATURES"):
        pytest.skip("ist.diayn has no DISC_FEATURES yet")
    assert tuple(diayn.DISC_FEATURES) == DISC_FEATURES


def test_params_module_does_not_import_torch():
    import subprocess
    import sys

    code = "import sys, ist.params; print('torch' in sys.modules, 'ist.diayn' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_the_pipeline_tests_tiny_params_are_valid():
    spec = importlib.util.spec_from_file_location("_pipeline_test", ROOT / "tests" / "test_pipeline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    tiny = validate(mod._tiny_params(ROOT / "params.yaml"))
    assert tiny["transfer"]["max_steps"] == {m: mod.TINY["transfer"]["max_steps"] for m in ALL_METHODS}


@pytest.mark.parametrize("milestones, bad", [([10_100], 10_100), ([50_000, 90_001], 90_001)])
def test_milestones_end_episodes(milestones, bad):
    p = _with("pretrain.milestones", milestones, "pretrain.steps", 100_000, "pretrain.episode_steps", 250)
    with pytest.raises(ParamError, match=r"pretrain\.milestones must be multiples of pretrain\.episode_steps=250 "
                                         rf"\(a milestone ends an episode\), got {bad}$"):
        validate(p)
    ok = _with("pretrain.milestones", [250, 50_000, 100_000], "pretrain.steps", 100_000)
    assert validate(ok)["pretrain"]["milestones"] == [250, 50_000, 100_000]  # one at the end: the final measurement


def test_envs_levels_may_change_without_the_study_but_the_study_then_refuses_its_arm():
    """A transfer experiment's levels are the transfer's business (params.yaml); a study's own envs without its arm's
    level are refused where the study is planned."""
    from ist.study import plan

    p = validate(_with("envs.hch.levels", [{"d": 2.5, "h": 0.3}]))
    assert [level_name(f, g) for f, g in target_levels(p)] == ["hch_d2.5_h0.3"]
    assert [lv.name for lv in plan.study_levels(load_study(ROOT / "study" / "params.yaml"), ["hch"])] == [
        "hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"]  # the study's levels are its own
    s = validate(_with("envs.hch.levels", [{"d": 2.5, "h": 0.3}], base=STUDY_PARAMS), STUDY_SCHEMA)
    with pytest.raises(ParamError, match=r"^study\.arm_levels: unknown level 'hch_d2\.2_h0\.3'; allowed: hch_d2\.5_h0\.3, hca_u8"):
        plan.units(s)


def test_the_body_picks_its_levels_and_its_skills_group():
    """``body`` selects envs.walker2d's levels and pretrain_walker2d's skill count; the cheetah's are envs.<family>."""
    cheetah, walker = validate(PARAMS), validate(_with("body", "walker2d"))
    assert cheetah["body"] == "halfcheetah" and walker["body"] == "walker2d"
    assert cheetah["envs"]["hch"] == {"levels": [{"d": 2.2, "h": 0.3}, {"d": 3.2, "h": 0.3}, {"d": 3.2, "h": 0.35}]}
    assert walker["envs"]["hch"]["levels"] == [{"d": float(g["d"]), "h": float(g["h"])}
                                               for g in PARAMS["envs"]["walker2d"]["hch"]["levels"]]
    assert set(walker["envs"]) == set(cheetah["envs"]) == {"hch", "hca", "hcu"}
    assert validate(walker, what="normalised")["envs"] == walker["envs"]  # the normalised form checks to itself
    assert [n for n, _ in [(level_name(f, g), g) for f, g in target_levels(walker)]][0].startswith("hch_d")
    with pytest.raises(ParamError, match=r"^ica\.n_components must be 'auto' or an integer in "
                                         r"\[1, pretrain_walker2d\.n_skills=2\], got 3$"):
        validate(_with("body", "walker2d", "pretrain_walker2d.n_skills", 2, "ica.n_components", 3))
    validate(_with("pretrain_walker2d.n_skills", 2, "ica.n_components", 3))  # the cheetah's count applies


@pytest.mark.parametrize("path,value,message", [
    ("body", "hopper", r"^body must be one of halfcheetah, walker2d; got 'hopper'$"),
    ("pretrain.source", "authors", r"^pretrain\.source: authors imports the authors' skills, which are HalfCheetah's "
                                   r"alone: with body: walker2d use pretrain\.source: diayn"),
    ("pretrain_walker2d.source", "authors", r"^pretrain_walker2d\.source must be one of diayn; got 'authors'$"),
    ("pretrain_walker2d.healthy_reward", -1.0, r"^pretrain_walker2d\.healthy_reward must be a .*-1\.0$"),
    ("envs.walker2d.hch", {"levels": [{"d": 2.2, "h": 1.5}]},
     r"^envs\.walker2d\.hch\.levels\[0\]: hch: h must be in \(0, 1\] m, got 1\.5$"),
    ("envs.walker2d.hcx", {"levels": [{"h": 0.1}]}, r"^envs\.walker2d\.hcx is not a target family"),
])
def test_a_bad_body_value_names_its_key(path, value, message):
    """Bad values of the body's keys fail naming them, whichever body the rest of the file runs on."""
    with pytest.raises(ParamError, match=message):
        validate(_with("body", "walker2d", path, value))
