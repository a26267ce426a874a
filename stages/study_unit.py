"""Stage <unit> of study/dvc.yaml: one study unit (one method on one family, all seeds), trained and written.

A unit trains exactly as `stages/transfer.py` would at params.yaml with the unit's transfer params
in place (ist.study.plan.Unit.transfer_params: the family, the method, `study.seeds`,
`study.episodes`, `study.threads`, the arm's alpha, one population of all its runs), on the study's
own skills and key states' bound (study/inputs, in git: ist.study.inputs) instead of the work tree's
data/skills and data/collect, which `dvc repro` rebuilds differently on another CPU. A unit stopped
part way resumes from its checkpoint (data/.checkpoints) when rerun in the same work tree; runs
already written below the unit's directory are kept (a population's levels are written together).

Output: study/runs/<alpha-a>/<method>/<family>/<level>/seed<s>/{episodes.tsv, eval.tsv, policy.pt,
summary.json} (each summary with the unit's record: commit, dtype, threads, CPU, device, wall time of
its level) and, once every level is there, the unit's summary.json (one row a run).

    python stages/study_unit.py auto-ist-hch [more units]   train units (refuses uncommitted training code, and
                                                            study inputs that are not their record's)
    python stages/study_unit.py --list                      every unit: levels done, time bound
    python stages/study_unit.py --declare                   write study/dvc.yaml: a frozen stage per finished unit
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

from ist import executor, pipeline, runs
from ist.io import read_json, write_json, write_text
from ist.params import ParamError, level_name, load
from ist.study import inputs, plan, record

ROOT = Path("study/runs")
DVC_YAML = Path("study/dvc.yaml")
# what a unit's results depend on (study/dvc.yaml deps; paths from the project root)
UNIT_DEPS = ["stages/study_unit.py", "ist/runs.py", "ist/transfer.py", "ist/executor.py", "ist/sac", "ist/envs.py",
             "ist/source.py", "ist/gl.py", "ist/rollout.py", "ist/distill.py", "ist/diayn.py", "ist/params.py",
             "ist/study/plan.py", "ist/study/record.py", "ist/study/inputs.py", "data/diayn", str(inputs.DIR)]
UNIT_PARAMS = ["seed", "device", "compile", "transfer", "envs", "study"]


def level_done(unit_dir: Path, unit: plan.Unit, level: str) -> bool:
    """Every seed of ``level`` has its summary.json (the level was written whole: ist.pipeline.output_dir)."""
    return all((unit_dir / level / f"seed{s}" / "summary.json").exists() for s in unit.seeds)


def train_unit(params: dict, unit: plan.Unit, root: Path = ROOT, log=print,
               inputs_dir: Path | None = inputs.DIR) -> Path:
    """Train the levels of ``unit`` not yet below ``root``, write them, then the unit's summary.json.

    ``inputs_dir``: the skills and key states' bound it trains on (None: the work tree's data/skills
    and data/collect, as the transfer stage reads them).
    """
    up = plan.unit_params(params, unit)
    unit_dir = root / unit.path
    machine = record.machine_record(up)
    _, jobs = runs.method_jobs(unit.method, up, stage="transfer", inputs_dir=inputs_dir)
    for job in jobs:  # one shard (Unit.transfer_params), or a level each where transfer.shards says so
        levels = sorted({level_name(family, geometry) for family, geometry, _ in job.runs})
        if all(level_done(unit_dir, unit, lv) for lv in levels):
            log(f"{unit.name} {', '.join(levels)}: done before, kept")
            continue
        log(f"{unit.name} {', '.join(levels)}: training {len(job.runs)} runs ({unit.episodes} episodes, "
            f"{up['transfer']['threads']} threads)")
        start = time.time()
        (rows,) = executor.run_shards([job], up["executor"])
        rec = {"unit": unit.name, **machine, "wall_seconds": round(time.time() - start, 1),
               "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        for level in levels:
            with pipeline.output_dir(unit_dir / level) as tmp:  # a level appears whole, or not at all
                for (family, geometry, seed), r in zip(job.runs, rows, strict=True):
                    if level_name(family, geometry) == level:
                        row = runs.write_run(tmp / f"seed{seed}", unit.method, family, geometry, seed, r, rec)
                        log(runs.progress_line(unit.method, row))
        executor.remove_checkpoints([job])
    levels = [lv.name for lv in unit.levels]
    if all(level_done(unit_dir, unit, lv) for lv in levels):
        rows = [read_json(unit_dir / lv / f"seed{s}" / "summary.json") for lv in levels for s in unit.seeds]
        by_run = {(r["level"], r["seed"]): r for r in rows}  # each population's wall time once: its first run's
        wall = sum(by_run[level_name(f, g), s]["wall_seconds"] for f, g, s in (job.runs[0] for job in jobs))
        write_json(unit_dir / "summary.json", {"unit": unit.name, "method": unit.method, "family": unit.family,
                                               "alpha": unit.alpha, "transfer_params": unit.transfer_params,
                                               "wall_seconds": round(wall, 1), "runs": rows})
        log(f"{unit.name}: complete ({len(rows)} runs) in {unit_dir}")
    return unit_dir


def unit_status(params: dict, root: Path = ROOT, rate: float = plan.MEASURED_MEMBER_STEPS_PER_S) -> list[str]:
    """One line a unit: its name, levels done, and its time bound at ``rate`` member-steps/s."""
    out = []
    for u in plan.units(params):
        done = sum(level_done(root / u.path, u, lv.name) for lv in u.levels)
        complete = (root / u.path / "summary.json").exists()
        minutes = plan.estimate_minutes(u, rate)
        part = f", a population of a level at a time (<= {minutes / u.shards:.0f} min each)" if u.shards > 1 else ""
        out.append(f"{u.name:14s} {done}/{len(u.levels)} levels{' (complete)' if complete else '':12s} "
                   f"<= {minutes:6.0f} min at {rate:g} member-steps/s{part}")
    return out


def study_dvc_yaml(params: dict, root: Path = ROOT) -> str:
    """study/dvc.yaml: a frozen stage per complete unit (its runs, git-tracked), and the study's tables.

    The tables also read the levels already written of a unit not yet complete (a ``study.by_level``
    unit between sessions), so those levels are deps of ``tables`` until their unit is a stage.
    """
    stages: dict = {}
    known = plan.units(params)
    done = [u for u in known if (root / u.path / "summary.json").exists()]
    # the finished levels of a by-level unit not yet complete: in git and in the tables, not yet a stage's output
    partial = [f"{root}/{u.path}/{lv.name}" for u in known if u not in done
               for lv in u.levels if level_done(root / u.path, u, lv.name)]
    for u in done:
        stages[u.name] = {"wdir": "..", "cmd": f"python stages/study_unit.py {u.name}", "deps": UNIT_DEPS,
                          "params": UNIT_PARAMS, "outs": [{f"{root}/{u.path}": {"cache": False, "persist": True}}],
                          "frozen": True}
    stages["tables"] = {
        "wdir": "..", "cmd": "python stages/study_tables.py",
        "deps": ["stages/study_tables.py", "ist/study", "ist/report.py", "ist/render.py",
                 *[f"{root}/{u.path}" for u in done], *partial, str(inputs.DIR)],
        "params": ["study", "envs", "transfer.max_steps", "transfer.eval_episodes", "transfer.input_clip",
                   "transfer.skill_obs"],
        "outs": [{f"reports/study/{f}": {"cache": False}} for f in ("table.csv", "differences.csv", "table.md",
                                                                      "success_within.csv", "temperature.csv")]
        + [{"reports/study/figures": {"cache": False, "persist": True}}],
        "metrics": [{"reports/study/metrics.json": {"cache": False}}]}
    stages["skills_alone"] = {
        "wdir": "..", "cmd": "python stages/study_skills.py",
        "deps": ["stages/study_skills.py", "ist/study/skills_alone.py", "ist/transfer.py", "ist/envs.py",
                 "ist/source.py", "ist/distill.py", "ist/diayn.py", "data/diayn", str(inputs.DIR)],
        "params": ["envs", "transfer.max_steps", "transfer.input_clip", "transfer.skill_obs"],
        "outs": [{"reports/study/skills_alone.csv": {"cache": False}}, {"reports/study/skills_alone.md": {"cache": False}}]}
    head = ("# The study (README, 'The study'): one frozen stage per finished unit, its runs in git; written by\n"
            "# `python stages/study_unit.py --declare`. `dvc repro study/dvc.yaml:tables` redraws the reports;\n"
            "# the default `dvc repro` (dvc.yaml) never runs a unit.\n")
    return head + yaml.safe_dump({"stages": stages}, sort_keys=False, width=120)


def main(names: list[str], list_units: bool = False, declare: bool = False, allow_uncommitted: bool = False) -> None:
    params = load()
    if list_units:
        print("\n".join(unit_status(params)))
        return
    if declare:
        write_text(DVC_YAML, study_dvc_yaml(params))
        print(f"wrote {DVC_YAML}")
        return
    todo = [plan.find_unit(params, n) for n in names]  # every name checked before any training
    if not todo:
        raise ParamError("name at least one study unit (python stages/study_unit.py --list shows them)")
    dirty = record.uncommitted()
    if dirty and not allow_uncommitted:
        raise ParamError(f"the training code differs from the commit a unit would record ({', '.join(dirty[:5])}"
                         f"{' ...' if len(dirty) > 5 else ''}): commit it first")
    skill_units = [u.name for u in todo if u.method != "sac"]  # sac reads neither key states nor skills
    if skill_units:
        inputs.require(what=f"{', '.join(skill_units)}: ")
    for unit in todo:
        train_unit(params, unit)


def cli(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("units", nargs="*", help="unit names, e.g. auto-ist-hch (--list shows them)")
    ap.add_argument("--list", action="store_true", help="every unit: levels done and time bound")
    ap.add_argument("--declare", action="store_true", help="write study/dvc.yaml from the finished units")
    ap.add_argument("--allow-uncommitted", action="store_true",
                    help="train on code that differs from HEAD, or on skill inputs other than dvc.lock's (tests)")
    a = ap.parse_args(argv)
    pipeline.run_stage(main, a.units, a.list, a.declare, a.allow_uncommitted)


if __name__ == "__main__":
    cli(sys.argv[1:])
