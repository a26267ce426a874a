"""Training a study's units (``ist study train``): the only code that writes a study's runs.

A unit trains exactly as ``stages/transfer.py`` would at the study's params file with the unit's
transfer params in place (:attr:`ist.study.plan.Unit.transfer_params`: the family, the method,
``study.seeds``, ``study.episodes``, ``study.threads``, the arm's alpha; one population of all its
runs, or one a level for a method in ``study.by_level``), on the study's own inputs (its skills, its
primitive skills and its key states' bound: :mod:`ist.study.inputs`), through :mod:`ist.runs`. A unit
stopped part way resumes from its checkpoint (data/.checkpoints) in the same work tree; levels
already written are kept (a population's levels are written together, each whole or not at all).

A finished unit is committed data, not a DVC stage: an observation made once on one machine with the
record of what made it (each run's summary.json: commit, dtype, threads, CPU, device, wall time), not a
derivation DVC could redo. So a complete unit is refused, as is training code that differs from the
commit a unit would record (:func:`ist.study.record.training_path`).

Output: ``<runs>/<alpha-a>/<method>/<family>/<level>/seed<s>/{episodes.tsv, eval.tsv, policy.pt,
summary.json}`` and, once every level is there, the unit's ``summary.json`` (one row a run).
"""

from __future__ import annotations

import time
from pathlib import Path

from ist import executor, pipeline, runs
from ist.io import read_json, write_json
from ist.methods import REGISTRY
from ist.params import ParamError, level_name
from ist.study import inputs, plan, record
from ist.study.studies import FIRST, Study


def level_done(unit_dir: Path, unit: plan.Unit, level: str) -> bool:
    """Every seed of ``level`` has its summary.json (the level was written whole: ist.pipeline.output_dir)."""
    return all((unit_dir / level / f"seed{s}" / "summary.json").exists() for s in unit.seeds)


def complete(root: Path, unit: plan.Unit) -> bool:
    """The unit's own summary.json is there: every level was written, and the unit is done for good."""
    return (Path(root) / unit.path / "summary.json").exists()


def _job_levels(job) -> list[str]:
    return sorted({level_name(family, geometry) for family, geometry, _ in job.runs})


def train_unit(params: dict, unit: plan.Unit, root: Path = FIRST.runs, log=print,
               inputs_dir: Path | None = FIRST.inputs, level: str | None = None) -> Path:
    """Train the levels of ``unit`` not yet below ``root`` (only ``level``'s population where given), write
    them, then, once every level is there, the unit's summary.json.

    ``params``: the study's (its params file's). ``inputs_dir``: the skills and key states' bound it
    trains on (None: the work tree's data/, as the transfer stage reads them: ``ist study rebuilt``).
    """
    up = plan.unit_params(params, unit)
    unit_dir = Path(root) / unit.path
    machine = record.machine_record(up)
    _, jobs = runs.method_jobs(unit.method, up, stage="transfer", inputs_dir=inputs_dir)
    for job in jobs:  # one shard (Unit.transfer_params), or a level each where study.by_level says so
        levels = _job_levels(job)
        if level is not None and level not in levels:
            continue
        if all(level_done(unit_dir, unit, lv) for lv in levels):
            log(f"{unit.name} {', '.join(levels)}: done before, kept")
            continue
        log(f"{unit.name} {', '.join(levels)}: training {len(job.runs)} runs ({unit.episodes} episodes, "
            f"{up['transfer']['threads']} threads)")
        start = time.time()
        (rows,) = executor.run_shards([job], up.get("executor"))  # a study has no executor group: local
        rec = {"unit": unit.name, **machine, "wall_seconds": round(time.time() - start, 1),
               "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        for lv in levels:
            with pipeline.output_dir(unit_dir / lv) as tmp:  # a level appears whole, or not at all
                for (family, geometry, seed), r in zip(job.runs, rows, strict=True):
                    if level_name(family, geometry) == lv:
                        row = runs.write_run(tmp / f"seed{seed}", unit.method, family, geometry, seed, r, rec)
                        log(runs.progress_line(unit.method, row))
        executor.remove_checkpoints([job])
    names = [lv.name for lv in unit.levels]
    if all(level_done(unit_dir, unit, lv) for lv in names):
        rows = [read_json(unit_dir / lv / f"seed{s}" / "summary.json") for lv in names for s in unit.seeds]
        by_run = {(r["level"], r["seed"]): r for r in rows}  # each population's wall time once: its first run's
        wall = sum(by_run[level_name(f, g), s]["wall_seconds"] for f, g, s in (job.runs[0] for job in jobs))
        write_json(unit_dir / "summary.json", {"unit": unit.name, "method": unit.method, "family": unit.family,
                                               "alpha": unit.alpha, "transfer_params": unit.transfer_params,
                                               "wall_seconds": round(wall, 1), "runs": rows})
        log(f"{unit.name}: complete ({len(rows)} runs) in {unit_dir}")
    return unit_dir


def unit_status(params: dict, root: Path = FIRST.runs, rate: float = plan.MEASURED_MEMBER_STEPS_PER_S) -> list[str]:
    """One line a unit: its name, levels done, and its time bound at ``rate`` member-steps/s."""
    out = []
    for u in plan.units(params):
        done = sum(level_done(Path(root) / u.path, u, lv.name) for lv in u.levels)
        minutes = plan.estimate_minutes(u, rate)
        part = f", a population of a level at a time (<= {minutes / u.shards:.0f} min each)" if u.shards > 1 else ""
        out.append(f"{u.name:30s} {done}/{len(u.levels)} levels{' (complete)' if complete(root, u) else '':12s} "
                   f"<= {minutes:6.0f} min at {rate:g} member-steps/s{part}")
    return out


def list_units(study: Study = FIRST) -> None:
    """``ist study list``: every unit of ``study``, its levels done and its time bound."""
    print("\n".join(unit_status(study.load_params(), study.runs)))


def train(study: Study = FIRST, names: list[str] = (), level: str | None = None,
          allow_uncommitted: bool = False) -> None:
    """``ist study train``: train the units ``names`` of ``study`` (only ``level`` of a by-level unit, where given).

    Every name is checked before any training; a complete unit (or a level already written), uncommitted
    training code and study inputs that are not their record's are refused. ``allow_uncommitted``
    (tests only) skips the commit check.
    """
    params = study.load_params()
    todo = [plan.find_unit(params, n) for n in names]
    if not todo:
        raise ParamError("name at least one study unit (`ist study list` shows them)")
    if level is not None:
        if len(todo) != 1:
            raise ParamError(f"--level: name one unit (a level is one unit's), got {', '.join(u.name for u in todo)}")
        (u,) = todo
        known = [lv.name for lv in u.levels]
        if level not in known:
            raise ParamError(f"--level: {u.name} has no level {level!r}; allowed: {', '.join(known)}")
        if u.shards == 1 and len(known) > 1:
            raise ParamError(f"--level: {u.name} trains its {len(known)} levels as one population "
                             f"(study.by_level does not list {u.method}): train the whole unit")
        if level_done(study.runs / u.path, u, level):
            raise ParamError(f"{u.name} {level} is done ({study.runs / u.path / level}): a level in the study is "
                             "committed data, never retrained")
    done = [u for u in todo if complete(study.runs, u)]
    if done:
        raise ParamError(f"{', '.join(u.name for u in done)}: complete ({done[0].path}/summary.json in {study.runs}): "
                         "a finished unit is committed data, never retrained")
    dirty = record.uncommitted(record.training_path(study))
    if dirty and not allow_uncommitted:
        raise ParamError(f"the training code differs from the commit a unit would record ({', '.join(dirty[:5])}"
                         f"{' ...' if len(dirty) > 5 else ''}): commit it first")
    # sac and bias read no skills and no key states: they train before a study's inputs exist
    skill_units = [u.name for u in todo if REGISTRY[u.method].upstream is not None or REGISTRY[u.method].bounded]
    if skill_units:
        inputs.require(study.inputs, what=f"{', '.join(skill_units)}: ")
    for unit in todo:
        train_unit(params, unit, study.runs, inputs_dir=study.inputs, level=level)
