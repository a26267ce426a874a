"""A method's transfer runs as the stages train and write them: the plan, its shards, the run directories.

``stages/transfer.py`` (the default pipeline) and ``ist study train`` (ist.study.train) both go
through here, so a study unit trains and writes its runs exactly as the transfer stage would at
the same params: one ``(family, geometry, seed)`` a run, split into ``transfer.shards``
populations (:func:`ist.executor.shard_jobs`), and one directory a run::

    <out>/<level>/seed<s>/episodes.tsv   one row a training episode (episode, step, return, length, success)
                          eval.tsv       the final policy's evaluation episodes
                          policy.pt      the final policy (ist.transfer.save_policy)
                          summary.json   method, family, level, seed, geometry, success rates, ... (+ ``record``)
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from ist import executor, pipeline, transfer
from ist.bodies import DEFAULT_BODY, body_of, body_record
from ist.io import write_json, write_tsv
from ist.methods import REGISTRY
from ist.params import ParamError, level_name, target_levels

# what a skill method reads (its record in ist.methods): the file whose digest keys the checkpoint and what makes it;
# the directories its skill set is read from; whether the key states' input bound applies to its skills
UPSTREAM = {n: m.upstream for n, m in REGISTRY.items() if m.upstream}
SKILL_DIRS = {"independent": {"skills_dir": "data/skills"}, "primitive": {"diayn_dir": "data/diayn"}}
DIRS = {n: SKILL_DIRS[m.skills] for n, m in REGISTRY.items() if m.skills in SKILL_DIRS}
KEY_STATES = ("data/collect/data.npz", "collect_states_actions")
BOUNDED = tuple(n for n, m in REGISTRY.items() if m.bounded)
# the study's own copies (ist.study.inputs): IST's skills, the key states' bound in place of the key states, and
# the primitive skills (a directory as data/diayn); and what writes them
STUDY_SKILLS, STUDY_BOUND, STUDY_DIAYN = "skills.pt", "key_states_bound.json", "diayn"
STUDY_INPUTS_CMD = "ist study inputs"

Plan = list[tuple[str, dict, int]]


def plan(params: dict) -> Plan:
    """Every run of one method at ``params`` (``transfer.env``'s levels x ``transfer.seeds``), level-major."""
    seeds = params["transfer"]["seeds"]
    return [(family, geometry, seed) for family, geometry in target_levels(params) for seed in seeds]


def method_jobs(method: str, params: dict, stage: str = "transfer",
                inputs_dir: str | Path | None = None) -> tuple[Plan, list[executor.ShardJob]]:
    """The plan of ``method`` at ``params`` and its shards, each with a checkpoint that outlives an interrupted stage.

    Every shard resumes from its checkpoint, keyed by ``stage`` (whose dvc.yaml deps give the code
    digest), the transfer params, the shard's runs and the digests of the upstream files (other
    skills or key states never resume an old checkpoint). Fails with the stage to run when an
    upstream output is missing.

    ``inputs_dir`` (the study's: ist.study.inputs) replaces the pipeline's inputs: IST's skills are its
    ``skills.pt``, PST's and PSS's its ``diayn/`` (a byte-for-byte copy of data/diayn's policy, so the
    same checkpoint key), and every skill method's input bound its ``key_states_bound.json``
    (:func:`ist.transfer.state_bound_record` of the key states), the same bound, bit for bit, as the
    key states it was written from give.

    On another body than the cheetah (``body``), PST and PSS read that body's DIAYN skills, every env is
    built on it, and the checkpoint's key names it (the cheetah's keys are as before bodies existed).
    """
    tp = params["transfer"]
    body = body_of(params)
    dirs = dict(DIRS.get(method, {}))
    upstream_file = UPSTREAM.get(method)
    if body.name != DEFAULT_BODY and "diayn_dir" in dirs:  # the body's own primitive skills
        dirs["diayn_dir"] = body.skills_dir
        upstream_file = (Path(body.skills_dir) / "policy.pt", body.pretrain_stage)
    if inputs_dir is not None and REGISTRY[method].skills == "independent":
        dirs["skills_dir"] = str(inputs_dir)
        upstream_file = (Path(inputs_dir) / STUDY_SKILLS, STUDY_INPUTS_CMD)
    if inputs_dir is not None and "diayn_dir" in dirs:  # PST, PSS: the study's copy of the primitive skills
        dirs["diayn_dir"] = str(Path(inputs_dir) / STUDY_DIAYN)
        upstream_file = (Path(inputs_dir) / STUDY_DIAYN / "policy.pt", STUDY_INPUTS_CMD)
    upstream = ""
    if upstream_file:
        upstream = hashlib.md5(pipeline.require(*upstream_file).read_bytes()).hexdigest()
    kwargs: dict[str, Any] = {"device": params["device"], "compile": params["compile"]}
    if REGISTRY[method].skills == "zero":  # IST's |Z^| skills, every action 0: no skills to read, no inputs to bound
        kwargs["bias_skills"] = bias_skills(params)
    kwargs.update(body_record(body.name))  # another body than the cheetah's: run_population's body, and the key
    if method in BOUNDED:  # the skills' input bound, from the key states S~ (picklable: it travels to Ray tasks)
        if inputs_dir is None:
            states = pipeline.require(*KEY_STATES)
            kwargs["inputs"] = transfer.source_state_bound(states, tp["input_clip"])
        else:
            states = pipeline.require(Path(inputs_dir) / STUDY_BOUND, STUDY_INPUTS_CMD)
            kwargs["inputs"] = transfer.stored_state_bound(json.loads(states.read_text()), tp["input_clip"])
        upstream += hashlib.md5(states.read_bytes()).hexdigest()
    runs = plan(params)
    jobs = executor.shard_jobs(method, runs, tp, dirs=dirs, kwargs=kwargs,
                               checkpoint=lambda part: pipeline.checkpoint_path(stage, method, part, tp, upstream,
                                                                                *body_record(body.name).values()))
    return runs, jobs


def bias_skills(params: dict) -> int:
    """How many zero skills ``bias`` composes: IST's |Z^| (``ica.n_components``; 3, the paper's, in a study)."""
    n = params.get("ica", {}).get("n_components", 3)
    if not isinstance(n, int):
        raise ParamError("transfer.methods: bias copies IST's output [alpha_1..alpha_k, b], and with "
                                  "ica.n_components: auto k is known only after pca_fastica: set ica.n_components "
                                  "to an integer")
    return n


def write_run(run_dir: str | Path, method: str, family: str, geometry: dict, seed: int, result: dict[str, Any],
              record: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write one run's directory (``<out>/<level>/seed<s>``: this module's layout) and return its summary row.

    ``result`` is one row of :func:`ist.executor.run_shard`; ``record`` adds fields to the summary
    (the study's unit record: commit, dtype, threads, CPU, device, wall time).
    """
    run_dir = Path(run_dir)
    write_tsv(run_dir / "episodes.tsv", result["episodes"])
    write_tsv(run_dir / "eval.tsv", result["eval"], ["episode", "return", "length", "success"])
    transfer.save_policy(run_dir / "policy.pt", result["policy"], method, family, geometry, result["max_steps"],
                         result.get("body", DEFAULT_BODY))
    row = {"method": method, "family": family, "level": level_name(family, geometry), "seed": seed,
           "geometry": geometry, **{k: v for k, v in result.items() if k not in ("policy", "episodes", "eval")},
           **(record or {})}
    write_json(run_dir / "summary.json", row)
    return row


def run_dir(out: str | Path, family: str, geometry: dict, seed: int) -> Path:
    """``<out>/<level>/seed<s>``."""
    return Path(out) / level_name(family, geometry) / f"seed{seed}"


def progress_line(method: str, row: dict[str, Any]) -> str:
    """One line a finished run: ``transfer ist hch_d2.2_h0.3 seed 0: success rate 15.0% (final policy 20.0%)``."""
    return (f"transfer {method} {row['level']} seed {row['seed']}: success rate {100 * row['success_rate']:.1f}% "
            f"(final policy {100 * row['eval_success_rate']:.1f}%)")
