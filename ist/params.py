"""Load and check params.yaml (and a study's params file) before any long work starts.

Every stage calls :func:`load` first (a study's stages and commands :func:`load_study`). A bad
value raises :class:`ParamError` with a one-line message that names the key (``pretrain.n_skills``)
and what it allows, so a typo fails in a second instead of after an hour of DIAYN, and no earlier
output is touched.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any, Callable

import yaml

from ist.bodies import BODIES, BODY_NAMES, DEFAULT_BODY
from ist.geometry import HCA_LAYOUTS, validate_geometry  # envs.hca.layout: the first is the default
from ist.methods import ALL_METHODS as _ALL_METHODS
from ist.methods import EXTRA_METHODS as _EXTRA_METHODS
from ist.methods import PAPER_METHODS, REGISTRY


class ParamError(ValueError):
    """A params.yaml value that the pipeline cannot use."""


# --- small validators: each returns the normalised value or raises ParamError ---------------

def _int(lo: int | None = None, hi: int | None = None) -> Callable[[str, Any], int]:
    def check(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ParamError(f"{key} must be an integer{_range(lo, hi)}, got {v!r}")
        return v
    return check


def _float(lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> Callable[[str, Any], float]:
    def check(key: str, v: Any) -> float:
        ok = isinstance(v, (int, float)) and not isinstance(v, bool)
        if ok:
            v = float(v)  # NaN and inf fail here too (NaN compares false with every bound)
            ok = math.isfinite(v) and not ((lo is not None and (v < lo or (lo_open and v == lo)))
                                           or (hi is not None and v > hi))
        if not ok:
            left = "(" if lo_open else "["
            right = f"{hi}]" if hi is not None else "inf)"
            rng = f" in {left}{lo}, {right}" if lo is not None else ""
            raise ParamError(f"{key} must be a finite number{rng}, got {v!r}")
        return v
    return check


def _range(lo, hi) -> str:
    if lo is not None and hi is not None:
        return f" in [{lo}, {hi}]"
    if lo is not None:
        return f" >= {lo}"
    return ""


def _choice(*allowed: Any) -> Callable[[str, Any], Any]:
    def check(key: str, v: Any) -> Any:
        if v not in allowed:
            raise ParamError(f"{key} must be one of {', '.join(map(str, allowed))}; got {v!r}")
        return v
    return check


def _bool(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ParamError(f"{key} must be true or false, got {v!r}")
    return v


def _sizes(key: str, v: Any) -> list[int]:
    if not isinstance(v, list) or not v or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in v):
        raise ParamError(f"{key} must be a non-empty list of positive integers (layer widths), got {v!r}")
    return v


def _alpha(key: str, v: Any) -> float | str:
    if v == "auto":
        return v
    if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0:
        return float(v)
    raise ParamError(f"{key} must be 'auto' or a positive number, got {v!r}")


def _input_clip(key: str, v: Any) -> float:
    """A clip in standard deviations: a number > 0, or .inf (YAML) for no clipping."""
    if isinstance(v, (int, float)) and not isinstance(v, bool) and float(v) > 0:  # NaN fails "> 0"
        return float(v)
    raise ParamError(f"{key} must be a number > 0 (standard deviations; .inf: no clipping), got {v!r}")


def _sigma_floor(key: str, v: Any) -> float:
    """A floor of the distillation's target std, a fraction of each skill's output scale: in [0, 1); 0 is off."""
    if isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= float(v) < 1.0:  # NaN fails
        return float(v)
    raise ParamError(f"{key} must be a number in [0, 1) (a fraction of each skill's scale; 0: off), got {v!r}")


def _n_components(key: str, v: Any) -> int | str:
    if v == "auto":
        return v
    return _int(1)(key, v)


# The paper's four (Table 1; the study's grid), then the methods beyond it: one record each in ist.methods
METHODS, EXTRA_METHODS, ALL_METHODS = PAPER_METHODS, _EXTRA_METHODS, _ALL_METHODS
SOURCES = ("diayn", "authors")  # pretrain.source: train DIAYN, or import the authors' six skills (data/authors)
# What the DIAYN discriminator sees (the names of ist.diayn.DISC_FEATURES; kept literal here so that
# checking params does not import torch: tests/test_params.py checks that the two agree).
DISC_FEATURES = ("full", "qvel", "x_velocity")
# Bounds that catch typos (1e9) before a run preallocates: 1e7 transitions is 10x the most a paper-scale run
# stores (1000 episodes x 1000 steps), ~2 GB a run; a batch of 65,536 is 256x the authors', ~1 s an update.
MAX_BUFFER_SIZE = 10_000_000
MAX_BATCH_SIZE = 65_536


def _methods(key: str, v: Any) -> list[str]:
    if not isinstance(v, list) or not v:
        raise ParamError(f"{key} must be a non-empty list drawn from {', '.join(ALL_METHODS)}, got {v!r}")
    for m in v:
        if m not in ALL_METHODS:
            raise ParamError(f"{key}: unknown method {m!r}; allowed: {', '.join(ALL_METHODS)}")
    if len(set(v)) != len(v):
        raise ParamError(f"{key} lists a method twice: {v!r}")
    return v


def _max_steps(key: str, v: Any) -> dict[str, int]:
    """One episode cap for every method, or one per method (the paper's four; the others, IST with other skills,
    default to ist's); always returned as method -> int (all methods)."""
    allowed = (f"an integer >= 1 (every method) or a mapping of {', '.join(METHODS)} (and optionally "
               f"{', '.join(EXTRA_METHODS)}) to integers >= 1")
    if isinstance(v, dict):
        if not set(METHODS) <= set(v) <= set(ALL_METHODS):
            raise ParamError(f"{key} must be {allowed}, got {v!r}")
        for m in v:
            if isinstance(v[m], bool) or not isinstance(v[m], int) or v[m] < 1:
                raise ParamError(f"{key}.{m} must be an integer >= 1, got {v[m]!r}")
        return {m: v.get(m, v["ist"]) for m in ALL_METHODS}
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ParamError(f"{key} must be {allowed}, got {v!r}")
    return {m: v for m in ALL_METHODS}


def _milestones(key: str, v: Any) -> list[int]:
    if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in v) \
            or sorted(set(v)) != v:
        raise ParamError(f"{key} must be a list of increasing positive integers (env steps), got {v!r}")
    return v


def _seeds(key: str, v: Any) -> list[int]:
    if not isinstance(v, list) or not v or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in v):
        raise ParamError(f"{key} must be a non-empty list of non-negative integers, got {v!r}")
    if len(set(v)) != len(v):
        raise ParamError(f"{key} lists a seed twice: {v!r}")
    return v


FAMILIES = ("hch", "hca", "hcu")
EXECUTOR_KINDS = ("local", "ray")
RAY_MIN_OBJECT_STORE = 75 * 1024 * 1024  # Ray refuses a smaller object store (ray_constants)


def _method_subset(key: str, v: Any) -> list[str]:
    """A list of distinct methods, possibly empty (study.by_level)."""
    if not isinstance(v, list):
        raise ParamError(f"{key} must be a list (possibly empty) drawn from {', '.join(METHODS)}, got {v!r}")
    return _methods(key, v) if v else []


def _level_names(key: str, v: Any) -> list[str]:
    """A non-empty list of distinct level names (study.arm_levels); :func:`ist.study.plan.units` checks them
    against the study's envs."""
    if not isinstance(v, list) or not v or any(not isinstance(n, str) for n in v) or len(set(v)) != len(v):
        raise ParamError(f"{key} must be a non-empty list of distinct level names such as hch_d2.2_h0.3, got {v!r}")
    return v


def _ray_address(key: str, v: Any) -> str | None:
    """null (a fresh local Ray), ``auto`` (the cluster ``ray start`` made on this machine) or ``HOST:PORT``."""
    host, _, port = v.rpartition(":") if isinstance(v, str) else ("", "", "")
    if v is None or v == "auto" or (host and not any(c.isspace() for c in host) and port.isdigit()
                                    and 1 <= int(port) <= 65535):
        return v
    raise ParamError(f"{key} must be null (start a local Ray), auto (join the cluster on this machine) "
                     f"or HOST:PORT (a cluster's head), got {v!r}")


def _num_cpus(key: str, v: Any) -> int | str:
    if v != "auto" and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
        raise ParamError(f"{key} must be 'auto' or an integer >= 1 (the CPUs Ray reserves for a shard), got {v!r}")
    return v


def _object_store_memory(key: str, v: Any) -> int | None:
    if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < RAY_MIN_OBJECT_STORE):
        raise ParamError(f"{key} must be null (Ray's default) or an integer >= {RAY_MIN_OBJECT_STORE} (bytes), "
                         f"got {v!r}")
    return v


def _or_null(rule: Callable[[str, Any], Any]) -> Callable[[str, Any], Any]:
    """``rule``, or null (None) where the key is switched off."""
    return lambda key, v: None if v is None else rule(key, v)


class Optional:
    """A key a section may leave out: its rule, and the value a missing key takes (``_check_section``)."""

    def __init__(self, rule: Callable[[str, Any], Any], default: Any) -> None:
        self.rule, self.default = rule, default

    def __call__(self, key: str, v: Any) -> Any:
        return self.rule(key, v)


PRETRAIN_SCHEMA: dict[str, Any] = {  # DIAYN's keys, for every body (pretrain, pretrain_walker2d)
        "source": _choice(*SOURCES),
        "n_skills": _int(2),
        "steps": _int(1),
        "milestones": _milestones,
        "episode_steps": _int(1),
        "hidden_sizes": _sizes,
        "disc_hidden_sizes": _sizes,
        "policy_lr": _float(0, lo_open=True),
        "q_lr": _float(0, lo_open=True),
        "disc_lr": _float(0, lo_open=True),
        "disc_features": _choice(*DISC_FEATURES),
        "healthy_reward": Optional(_float(0), 0.0),  # added to DIAYN's reward on each step that does not fall
        "batch_size": _int(1, MAX_BATCH_SIZE),
        "buffer_size": _int(1, MAX_BUFFER_SIZE),
        "learning_starts": _int(0),
        "gamma": _float(0, 1),
        "tau": _float(0, 1, lo_open=True),
        "alpha": _alpha,
        "dtype": _choice("float32", "bfloat16"),
        "eval_episodes": _int(1),
        "checkpoint_every": _int(1),
        "gifs": _bool,
}
SCHEMA: dict[str, Any] = {
    "seed": _int(0),
    "device": _choice("auto", "cpu", "cuda"),
    "compile": _bool,
    "body": _choice(*BODY_NAMES),  # ist.bodies: the body every stage after pretraining works on
    "pretrain": PRETRAIN_SCHEMA,
    # Walker2d's DIAYN (stage pretrain_diayn_walker2d): the same keys; only source: diayn (the authors' are the cheetah's)
    "pretrain_walker2d": {**PRETRAIN_SCHEMA, "source": _choice("diayn")},
    "collect": {
        "L": _int(1),
        "T": _int(1),
        "K": _int(4),  # > 3: the KL noise floor of K-sample targets is finite only then
        "sampling": _choice("skills", "random"),
    },
    "ica": {
        "n_components": _n_components,
        "variance": _float(0, 1, lo_open=True),
        "fun": _choice("logcosh", "exp", "cube", "sigmoid"),
        "max_iter": _int(1),
        "tol": _float(0, lo_open=True),
    },
    "distill": {
        "hidden_sizes": _sizes,
        "epochs": _int(1),
        "batch_size": _int(1),
        "lr": _float(0, lo_open=True),
        "val_fraction": _float(0, 0.9, lo_open=True),
        "test_fraction": _float(0, 0.9, lo_open=True),
        "per_skill_head": _bool,
        "sigma_floor": _sigma_floor,
    },
    "transfer": {
        "env": _choice(*FAMILIES, "all"),
        "methods": _methods,
        "seeds": _seeds,
        "episodes": _int(1),
        # the most env steps a run takes (null: episodes x the cap alone); a run ends at whichever comes first,
        # and its rate counts the episodes it finished: a budget in steps for a body whose episodes end when it falls
        "steps": Optional(_or_null(_int(1)), None),
        "eval_episodes": _int(0),
        "max_steps": _max_steps,
        "hidden_sizes": _sizes,
        "lr": _float(0, lo_open=True),
        "gamma": _float(0, 1),
        "tau": _float(0, 1, lo_open=True),
        "batch_size": _int(1, MAX_BATCH_SIZE),
        "buffer_size": _int(1, MAX_BUFFER_SIZE),
        "learning_starts": _int(0),
        "alpha": _alpha,
        "dtype": _choice("float32", "bfloat16"),
        "skill_obs": _choice("terrain", "world"),  # ist.envs.SKILL_OBS (literal: no MuJoCo import here)
        "input_clip": _input_clip,
        "checkpoint_every": _int(1),
        "shards": _int(1),  # at most the runs of a method: _check_across
        "threads": _int(1),  # torch threads a shard trains with (ist.executor.run_shard), on either executor
        "gifs": _bool,
    },
    "executor": {  # where the transfer shards run (ist.executor); not a stage param: it changes no result
        "kind": _choice(*EXECUTOR_KINDS),
        "address": _ray_address,
        "num_cpus": _num_cpus,
        "object_store_memory": _object_store_memory,
        "retries": _int(0),
        "checkpoint_seconds": _float(0),
    },
    "envs": None,  # checked by _check_envs against ist.geometry.validate_geometry
}

#: A study's own params file (``study/params.yaml``, ist.study.Study.params): everything its units train
#: with, apart from params.yaml so that no experiment on the default pipeline moves a study. It holds
#: these groups of SCHEMA at the values its units ran at, and the study's own group.
STUDY_GROUPS = ("seed", "device", "compile", "body", "transfer", "envs")
OPTIONAL_TOP = {"body": DEFAULT_BODY}  # top-level keys a file may leave out (a study's from before bodies)


def _budget(key: str, v: Any) -> list[dict] | None:
    """study.budget: null, or one group {episodes, methods, levels} or a list of them: runs at another number of
    episodes (the paper's), each group's methods on each of its levels. Returned as a list of groups."""
    if v is None:
        return None
    groups = v if isinstance(v, list) else [v]
    out = []
    for i, g in enumerate(groups):
        at = f"{key}[{i}]" if isinstance(v, list) else key
        if not isinstance(g, dict) or set(g) != {"episodes", "methods", "levels"}:
            raise ParamError(f"{at} must be null or a mapping of episodes, methods and levels (or a list of them), "
                             f"got {g!r}")
        out.append({"episodes": _int(1)(f"{at}.episodes", g["episodes"]),
                    "methods": _methods(f"{at}.methods", g["methods"]),
                    "levels": _level_names(f"{at}.levels", g["levels"])})
    if len({g["episodes"] for g in out}) > 1:
        raise ParamError(f"{key}: every group has one number of episodes (one episodes-<n>/ below the runs), got "
                         f"{sorted({g['episodes'] for g in out})}")
    return out or None


def _layout_group(key: str, v: Any) -> dict | None:
    """study.slab: null, or {methods, levels}: those methods on those HCA levels (by name, e.g. hca_u8) with the
    ramp laid out as the authors' slab (envs.hca.layout: slab), at the grid's seeds and episodes."""
    if v is None:
        return None
    if not isinstance(v, dict) or set(v) != {"methods", "levels"}:
        raise ParamError(f"{key} must be null or a mapping of methods and levels, got {v!r}")
    levels = _level_names(f"{key}.levels", v["levels"])
    if any(not n.startswith("hca_") or n.endswith("_slab") for n in levels):
        raise ParamError(f"{key}.levels must name ramp levels of hca (such as hca_u8), got {levels}")
    return {"methods": _methods(f"{key}.methods", v["methods"]), "levels": levels}


def _reuse(key: str, v: Any) -> dict[str, str]:
    """study.reuse: {method: study name} whose runs a study's tables show as its own (its skills play no part)."""
    if not isinstance(v, dict) or any(m not in ALL_METHODS or not isinstance(n, str) for m, n in v.items()):
        raise ParamError(f"{key} must be a mapping of methods ({', '.join(ALL_METHODS)}) to study names, got {v!r}")
    return dict(v)


STUDY_SCHEMA: dict[str, Any] = {
    **{k: SCHEMA[k] for k in STUDY_GROUPS},
    "study": {  # the study's units (ist.study.plan, `ist study train`)
        "seeds": _seeds,
        "episodes": _int(1),
        "methods": Optional(_methods, list(METHODS)),  # the grid's methods (the first study: the paper's four)
        "arm_alpha": _or_null(_float(0, lo_open=True)),  # null: no temperature arm
        "arm_levels": _or_null(_level_names),  # the levels of the temperature arm, by name (level_name)
        "threads": _int(1),
        "by_level": _method_subset,  # methods whose units train one population a level (ist.study.plan.Unit)
        "steps": Optional(_or_null(_int(1)), None),  # each run's env-step budget (transfer.steps); null: none
        "budget": Optional(_budget, None),  # units at another number of episodes (episodes-<n>/ below the runs)
        "reuse": Optional(_reuse, {}),  # methods whose runs come from another study, e.g. {sac: first}
        "slab": Optional(_layout_group, None),  # methods on HCA levels laid out as the authors' slab
        "frames": Optional(_method_subset, ["ist"]),  # whose final policies Fig. 8 draws (ist.study.frames)
    },
}


def _check_section(prefix: str, schema: dict, values: Any) -> dict:
    if not isinstance(values, dict):
        raise ParamError(f"{prefix} must be a mapping of keys {', '.join(schema)}, got {values!r}")
    out = {}
    for key, v in values.items():
        if key not in schema:
            raise ParamError(f"{prefix}.{key} is not a known key; allowed under {prefix}: {', '.join(schema)}")
        out[key] = schema[key](f"{prefix}.{key}", v)
    missing = [k for k in schema if k not in values and not isinstance(schema[k], Optional)]
    if missing:
        raise ParamError(f"{prefix} is missing {', '.join(f'{prefix}.{k}' for k in missing)}")
    for k, rule in schema.items():
        if k not in values and isinstance(rule, Optional):
            out[k] = copy.deepcopy(rule.default)
    return out


FAMILY_KEYS = {"hca": ("layout",)}  # keys of envs.<family> besides levels


def _check_envs(values: Any, body: str = DEFAULT_BODY, prefix: str | None = None, some: bool = False) -> dict:
    """``envs``: each family's levels on ``body``, checked by :func:`ist.geometry.validate_geometry`.

    ``envs.<family>`` gives the levels; ``envs.<body>.<family>`` (``envs.walker2d.hch``), where present, gives
    that body's own. A file for one body only (a study's) needs no such block. The normalised form holds
    the families of ``body`` alone, so checking it again with the same body gives it back.

    ``envs.hca.layout`` (``ramp``, the default, or ``slab``) is every HCA level's layout unless the level
    names its own; it is folded into each level's geometry, where a slab level keeps ``layout: slab``
    and a ramp level none (its geometry as before the key existed), so ``{family: {levels: [...]}}``
    is the normalised form and checking it again gives it back.
    """

    if not isinstance(values, dict):
        raise ParamError(f"envs must map each of {', '.join(FAMILIES)} to {{levels: [...]}}, got {values!r}")
    blocks = {b: values[b] for b in BODY_NAMES if b in values}
    for b, block in blocks.items():  # each body's own block is checked whichever body runs
        if b == DEFAULT_BODY or not isinstance(block, dict):
            raise ParamError(f"envs.{b} must map each of {', '.join(FAMILIES)} to {{levels: [...]}} (the levels of body "
                             f"{b}; the cheetah's are envs.<family>), got {block!r}")
        _check_envs(block, b, f"envs.{b}", some)
    prefix = prefix or (f"envs.{body}" if body in blocks else "envs")
    values = blocks[body] if body in blocks else {f: v for f, v in values.items() if f not in BODY_NAMES}
    out = {}
    for fam, spec in values.items():
        if fam not in FAMILIES:
            raise ParamError(f"{prefix}.{fam} is not a target family; allowed: {', '.join(FAMILIES)}"
                             + ("" if prefix != "envs" else f" (and a body's own block: {', '.join(BODY_NAMES[1:])})"))
        keys = ("levels",) + FAMILY_KEYS.get(fam, ())
        if isinstance(spec, dict):
            for key in spec:
                if key not in keys:
                    raise ParamError(f"{prefix}.{fam}.{key} is not a known key; allowed under {prefix}.{fam}: {', '.join(keys)}")
        levels = spec.get("levels") if isinstance(spec, dict) else None
        if not isinstance(levels, list) or not levels:
            raise ParamError(f"{prefix}.{fam} must be {{levels: [geometry, ...]}} with at least one level, got {spec!r}")
        defaults = {}
        if "layout" in spec:
            defaults["layout"] = _choice(*HCA_LAYOUTS)(f"{prefix}.{fam}.layout", spec["layout"])
        checked = []
        for i, geom in enumerate(levels):
            if not isinstance(geom, dict):
                raise ParamError(f"{prefix}.{fam}.levels[{i}] must be a mapping of geometry keywords, got {geom!r}")
            try:
                checked.append(validate_geometry(fam, **{**defaults, **geom}))
            except (TypeError, ValueError) as e:
                raise ParamError(f"{prefix}.{fam}.levels[{i}]: {e}") from None
        out[fam] = {"levels": checked}
    for fam in FAMILIES if not some else ():
        if fam not in out:
            raise ParamError(f"{prefix} is missing {prefix}.{fam}")
    return out


def validate(params: dict, schema: dict[str, Any] | None = None, what: str = "params.yaml") -> dict:
    """Check a whole params dict (as read from params.yaml) and return a normalised copy.

    ``schema``: :data:`SCHEMA` (params.yaml, the default) or :data:`STUDY_SCHEMA` (a study's params
    file, :func:`load_study`); ``what`` names the file in the messages.
    """
    schema = SCHEMA if schema is None else schema
    if not isinstance(params, dict):
        raise ParamError(f"{what} must be a mapping, got {type(params).__name__}")
    params = copy.deepcopy(params)
    out: dict[str, Any] = {}
    body = schema["body"]("body", params["body"]) if "body" in params and "body" in schema else DEFAULT_BODY
    for key, v in params.items():
        if key not in schema:
            raise ParamError(f"{key} is not a known top-level key of {what}; allowed: {', '.join(schema)}")
        rule = schema[key]
        if key == "envs":  # a study's file may hold some families only (its levels); params.yaml all three
            out[key] = _check_envs(v, body, some=schema is STUDY_SCHEMA)
        elif isinstance(rule, dict):
            out[key] = _check_section(key, rule, v)
        else:
            out[key] = rule(key, v)
    missing = [k for k in schema if k not in params and k not in OPTIONAL_TOP]
    if missing:
        raise ParamError(f"{what} is missing {', '.join(missing)}")
    for k, default in OPTIONAL_TOP.items():
        if k in schema:
            out.setdefault(k, default)
    if "ica" in out:
        group = BODIES[body].pretrain_group
        n_skills = out[group]["n_skills"]
        if isinstance(out["ica"]["n_components"], int) and out["ica"]["n_components"] > n_skills:
            raise ParamError(f"ica.n_components must be 'auto' or an integer in [1, {group}.n_skills={n_skills}], "
                             f"got {out['ica']['n_components']}")
    _check_across(out)
    return out


def _check_across(out: dict) -> None:
    """Rules between keys: a batch fits in its buffer, and a run's budget reaches learning_starts.

    A study's params file has no pretrain or distill group: their rules apply where they are."""
    for group in ("pretrain", "transfer"):
        if group not in out:
            continue
        g = out[group]
        if g["batch_size"] > g["buffer_size"]:
            raise ParamError(f"{group}.batch_size must be <= {group}.buffer_size={g['buffer_size']} "
                             f"(a batch is drawn from the buffer), got {g['batch_size']}")
    body = out.get("body", DEFAULT_BODY)
    if "pretrain" in out:
        if out["pretrain"]["source"] == "authors" and not BODIES[body].authors_skills:
            raise ParamError(f"pretrain.source: authors imports the authors' skills, which are HalfCheetah's alone: with "
                             f"body: {body} use pretrain.source: diayn ({BODIES[body].pretrain_group}), or body: "
                             f"{DEFAULT_BODY}")
        _check_pretrain(out["pretrain"])
        _check_pretrain(out["pretrain_walker2d"], "pretrain_walker2d")
        for m in out["transfer"]["methods"]:
            need = REGISTRY[m].source
            if need is not None and out["pretrain"]["source"] != need:
                raise ParamError(f"transfer.methods: {m} ({REGISTRY[m].summary}) needs pretrain.source: {need} (the "
                                 f"key states of those primitive skills bound its inputs), got pretrain.source: "
                                 f"{out['pretrain']['source']}")
    d = out.get("distill")
    if d is not None and d["val_fraction"] + d["test_fraction"] >= 1.0:
        raise ParamError(f"distill.val_fraction + distill.test_fraction must be < 1 (the rest trains), got "
                         f"{d['val_fraction']} + {d['test_fraction']}")
    tp = out["transfer"]
    cap, method = min((tp["max_steps"][m], m) for m in tp["methods"])
    budget = tp["episodes"] * cap  # env steps, at most (success ends an episode early)
    what = f"transfer.episodes x transfer.max_steps.{method} = {tp['episodes']} x {cap}"
    if tp.get("steps") is not None and tp["steps"] < budget:
        budget, what = tp["steps"], "transfer.steps"
    if budget <= tp["learning_starts"]:
        raise ParamError(
            f"transfer.learning_starts must be < {what} = {budget}, the most env steps a {method} run takes "
            f"(SAC makes no update before learning_starts), got {tp['learning_starts']}")
    if any(fam not in out["envs"] for fam in families(out)):
        raise ParamError(f"transfer.env: {tp['env']} trains families the envs lack; allowed: {', '.join(out['envs'])}")
    n_levels = sum(len(out["envs"][fam]["levels"]) for fam in families(out))
    runs = n_levels * len(tp["seeds"])
    if tp["shards"] > runs:  # an error, not a clamp: shards is tracked, so a silent clamp would hide a typo
        raise ParamError(
            f"transfer.shards must be an integer in [1, {runs}] (transfer.env={tp['env']}: {n_levels} levels x "
            f"{len(tp['seeds'])} seeds = {runs} runs a method, at least one run a shard), got {tp['shards']}")


def _check_pretrain(pre: dict, group: str = "pretrain") -> None:
    if pre["source"] == "authors":
        if pre["n_skills"] != 6:
            raise ParamError(f"{group}.n_skills must be 6 with {group}.source: authors (their checkpoint holds six "
                             f"skills), got {pre['n_skills']}")
        return  # imported, not trained: DIAYN's training keys do not apply
    if pre["steps"] <= pre["learning_starts"]:  # SAC updates once step > learning_starts
        raise ParamError(f"{group}.steps must be an integer > {group}.learning_starts={pre['learning_starts']} "
                         f"(DIAYN makes no update before that many steps), got {pre['steps']}")
    for m in pre["milestones"]:  # one at pretrain.steps is the final measurement itself
        if m > pre["steps"]:
            raise ParamError(f"{group}.milestones must not exceed {group}.steps={pre['steps']} "
                             f"(training ends there: the milestone would never be measured), got {m}")
        if m % pre["episode_steps"]:
            raise ParamError(f"{group}.milestones must be multiples of {group}.episode_steps={pre['episode_steps']} "
                             f"(a milestone ends an episode), got {m}")


def load(path: str | Path = "params.yaml", schema: dict[str, Any] | None = None) -> dict:
    """Read params.yaml and validate it; raises :class:`ParamError` naming the bad key."""
    path = Path(path)
    if not path.exists():
        raise ParamError(f"{path} not found: run from the project root (where dvc.yaml is)")
    with open(path) as f:
        return validate(yaml.safe_load(f), schema, what=str(path) if schema is not None else "params.yaml")


def load_study(path: str | Path = "study/params.yaml") -> dict:
    """Read a study's params file (:data:`STUDY_SCHEMA`) and validate it; never reads params.yaml."""
    return load(path, STUDY_SCHEMA)


def run_steps(episodes: int, cap: int, steps: int | None) -> int:
    """The most env steps a run takes: ``episodes`` at the episode cap, or ``steps`` (``transfer.steps``) if fewer."""
    return episodes * cap if steps is None else min(episodes * cap, steps)


def families(params: dict) -> list[str]:
    """The target families that `transfer.env` selects."""
    env = params["transfer"]["env"]
    return list(FAMILIES) if env == "all" else [env]


def level_name(family: str, geometry: dict) -> str:
    """A short, stable name of one env level, e.g. ``hch_d2.2_h0.3`` (used in paths and metrics).

    The numbers in key order, then a layout other than the default ramp as a suffix: ``hca_u8`` is the
    ramp at 8 degrees, ``hca_u8_slab`` the authors' slab at 8 degrees.
    """
    numbers = "".join(f"_{k}{geometry[k]:g}" for k in sorted(geometry) if k != "layout")
    layout = geometry.get("layout", HCA_LAYOUTS[0])
    return family + numbers + ("" if layout == HCA_LAYOUTS[0] else f"_{layout}")


def target_levels(params: dict) -> list[tuple[str, dict]]:
    """(family, geometry) for every level that the transfer stage trains on."""
    return [(fam, geom) for fam in families(params) for geom in params["envs"][fam]["levels"]]
