import copy
from pathlib import Path

import pytest
import yaml

from ist.params import ParamError, level_name, target_levels, validate

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())


def _with(path: str, value):
    p = copy.deepcopy(PARAMS)
    *parents, last = path.split(".")
    node = p
    for k in parents:
        node = node[k]
    node[last] = value
    return p


def test_shipped_params_are_valid_and_select_the_hch_levels():
    params = validate(PARAMS)
    assert [level_name(f, g) for f, g in target_levels(params)] == ["hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"]
    params["transfer"]["env"] = "all"
    assert len(target_levels(params)) == 9


@pytest.mark.parametrize("path,value,message", [
    ("pretrain.n_skills", 1, r"pretrain\.n_skills must be an integer >= 2, got 1"),
    ("pretrain.steps", 0, r"pretrain\.steps must be an integer >= 1"),
    ("pretrain.typo", 3, r"pretrain\.typo is not a known key; allowed under pretrain: n_skills"),
    ("transfer.env", "hcx", r"transfer\.env must be one of hch, hca, hcu, all; got 'hcx'"),
    ("transfer.methods", ["ist", "ppo"], r"transfer\.methods: unknown method 'ppo'; allowed: ist, pst, pss, sac"),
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
])
def test_bad_values_name_the_key_and_what_is_allowed(path, value, message):
    with pytest.raises(ParamError, match=message):
        validate(_with(path, value))


def test_missing_group_is_named():
    p = copy.deepcopy(PARAMS)
    del p["distill"]
    with pytest.raises(ParamError, match="missing distill"):
        validate(p)
