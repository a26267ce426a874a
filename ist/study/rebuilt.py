"""A study's sensitivity to its skills' build: skill-method levels on skills rebuilt by another CPU (``ist study rebuilt``).

Not part of Table 1. `dvc repro` of collect_states_actions, pca_fastica and distill_skills writes other
key states and other distilled skills on another CPU (docs/reproducibility.md): the Intel Xeons wrote
dvc.lock's, the AVX2-only AMD EPYC the ones the first study trains on (study/inputs, ist.study.inputs).
:func:`train` trains a study level's seeds on the work tree's data/skills and data/collect, exactly as a
unit would (the study's params file, the unit's params, one population of the level's seeds,
:func:`ist.study.train.train_unit`), below ``<study root>/xeon-skills/runs`` (the study's layout; ``out``
for another build), and :func:`compare` sets each cell beside the study's: the difference and its
interval from the study's bootstrap.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd

from ist.io import read_json, write_json, write_text
from ist.markdown import markdown_table
from ist.params import ParamError
from ist.study import inputs, plan, record
from ist.study import train as training
from ist.study.compare import cell_comparison
from ist.study.load import Run, load_runs
from ist.study.studies import FIRST, Study
from ist.study.tables import cell_text, difference_text, differences, temperature_differences, verdict

BUILD = "xeon-skills"  # the other build's directory below the study's root
COLUMNS = ("method", "level", "alpha", "seeds", "rebuilt", "rebuilt_low", "rebuilt_high", "study", "study_low",
           "study_high", "difference", "ci_low", "ci_high")


def default_out(study: Study = FIRST) -> Path:
    """Where a study's other build goes: ``<root>/xeon-skills`` (``study/xeon-skills``)."""
    return study.root / BUILD


def inputs_record() -> dict:
    """What the work tree's rebuilt inputs are: their DVC directory hashes, and the CPU that trains on them."""
    import torch

    return {"cpu": record.cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "source": {p: inputs.dvc_dir_md5(p) for p in ("data/skills", "data/collect")}}


def train(method: str, level: str, out: Path | None = None, alpha: str = "auto", study: Study = FIRST) -> Path:
    """Train ``level``'s seeds of ``method`` (a skill method) on the work tree's rebuilt inputs, below ``out``/runs.

    ``alpha`` picks the unit: ``auto`` (the main grid's) or the temperature arm's fixed value (``0.5``).
    """
    out = default_out(study) if out is None else Path(out)
    params = study.load_params()
    try:
        alpha = plan.format_alpha(alpha)
    except ValueError as e:
        raise ParamError(f"--alpha: {e}") from None
    unit = plan.find_unit(params, f"{alpha}-{method}-{level.split('_')[0]}")
    lv = [x for x in unit.levels if x.name == level]
    if unit.method == "sac" or not lv:
        raise ParamError(f"ist study rebuilt: a skill method (ist, pst, pss) and one of its unit's levels "
                         f"({', '.join(x.name for x in unit.levels)}), got {method} {level}")
    dirty = record.uncommitted((*record.training_path(study), "data/diayn"))  # PST, PSS: the work tree's skills
    if dirty:
        raise ParamError(f"the training code differs from HEAD ({', '.join(dirty[:5])}): commit it first")
    if inputs.matches_source(study.inputs):
        raise ParamError(f"the work tree's skills are the build {study.inputs} was written from: "
                         f"train the study's unit instead (`ist study train {unit.name}`)")
    rec = inputs_record()
    if (out / "inputs.json").exists():
        if read_json(out / "inputs.json")["source"] != rec["source"]:
            raise ParamError(f"{out}/inputs.json names other rebuilt inputs than the work tree's: "
                             "one build a directory (--out)")
    else:
        write_json(out / "inputs.json", rec)
    return training.train_unit(params, dataclasses.replace(unit, levels=tuple(lv), shards=1), root=out / "runs",
                               inputs_dir=None)


def comparison(rebuilt: list[Run], study: list[Run]) -> pd.DataFrame:
    """Each rebuilt cell beside the study's at the same (alpha, method, level): rates, intervals, their difference.

    :func:`ist.study.compare.cell_comparison` over all of both sides' episodes; a rebuilt cell with
    no study cell beside it is left out.
    """
    return cell_comparison(rebuilt, study, "rebuilt")[list(COLUMNS)]


def _within_each(table, rebuilt: list[Run], study: list[Run], keys: list[str]) -> pd.DataFrame:
    """``table`` of the rebuilt runs with the study's beside it (columns ``*_study``, NaN where the study has none)."""
    return table(rebuilt).merge(table(study), on=keys, how="left", suffixes=("", "_study")).drop(columns="family")


def ranking(rebuilt: list[Run], study: list[Run]) -> pd.DataFrame:
    """IST minus each other method within the rebuilt runs (ist.study.tables.differences), beside the study's."""
    return _within_each(differences, rebuilt, study, ["family", "level", "alpha", "versus"])


def temperature(rebuilt: list[Run], study: list[Run], arm_alpha) -> pd.DataFrame:
    """Each method at the arm's ``arm_alpha`` minus itself at auto within the rebuilt runs, beside the study's.

    ist.study.tables.temperature_differences of each set; a study column is NaN where the study
    has not run that method's arm yet.
    """
    return _within_each(lambda runs: temperature_differences(runs, arm_alpha), rebuilt, study,
                        ["method", "family", "level", "alpha"])


def _beside(r, above: str = "IST leads", below: str = "IST trails") -> list[str]:
    """A merged row's rebuilt and study differences as 'difference [interval]: verdict' ('not run' where NaN)."""
    return [f"{difference_text(d, lo, hi)}: {verdict(lo, hi, above=above, below=below)}".replace("-", "−")
            if d == d else "not run"
            for d, lo, hi in ((r.difference, r.ci_low, r.ci_high), (r.difference_study, r.ci_low_study, r.ci_high_study))]


def comparison_markdown(df: pd.DataFrame, build: dict, ranks: pd.DataFrame | None = None,
                        temps: pd.DataFrame | None = None) -> str:
    lines = ["# Skills built on another CPU, beside the study's\n",
             f"Success rate (%) within the training episodes, 95 % interval from the study's two-level bootstrap; "
             f"skills built on {build['cpu']} (torch CPU capability {build['torch_cpu_capability']}), "
             f"data/skills {build['source']['data/skills']}, data/collect {build['source']['data/collect']}. "
             "Not part of Table 1.\n"]
    rows = []
    for r in df.itertuples():
        diff = difference_text(r.difference, r.ci_low, r.ci_high).replace("-", "−")
        rows.append([r.method.upper(), r.level, cell_text(r.rebuilt, r.rebuilt_low, r.rebuilt_high),
                     cell_text(r.study, r.study_low, r.study_high),
                     f"{diff}: {verdict(r.ci_low, r.ci_high, above='other build higher', below='other build lower')}"])
    lines.append(markdown_table(["Method", "Level", "Other build", "The study's", "Other − study"], rows).rstrip("\n"))
    if ranks is not None and len(ranks):
        lines += ["", "IST against each method, within each set of runs (the study's differences.csv and its verdicts):",
                  "", markdown_table(["Level", "IST −", "Other build", "The study's"],
                                     [[r.level, r.versus.upper(), *_beside(r)] for r in ranks.itertuples()]).rstrip("\n")]
    if temps is not None and len(temps):
        arm = temps.alpha.iloc[0]
        lines += ["", f"Each method at the temperature arm's fixed alpha {arm} against itself at auto, within each set "
                  "of runs (the study's temperature.csv):", "",
                  markdown_table(["Level", f"Method: {arm} − auto", "Other build", "The study's"],
                                 [[r.level, r.method.upper(), *_beside(r, f"{arm} higher", f"{arm} lower")]
                                  for r in temps.itertuples()]).rstrip("\n")]
    return "\n".join(lines) + "\n"


def compare(out: Path | None = None, study: Study = FIRST) -> pd.DataFrame:
    """Write ``out``/comparison.csv and comparison.md (differences.csv, temperature.csv) from the rebuilt runs below
    ``out``/runs, beside ``study``'s."""
    out = default_out(study) if out is None else Path(out)
    if not (out / "inputs.json").exists():
        raise ParamError(f"{out}/inputs.json is missing: train a level first (ist study rebuilt train ...)")
    rebuilt, theirs = load_runs(out / "runs"), load_runs(study.runs)  # read once, for all three tables
    df, ranks = comparison(rebuilt, theirs), ranking(rebuilt, theirs)
    temps = temperature(rebuilt, theirs, study.load_params()["study"]["arm_alpha"])
    df.to_csv(out / "comparison.csv", index=False)
    ranks.to_csv(out / "differences.csv", index=False)
    if len(temps):
        temps.to_csv(out / "temperature.csv", index=False)
    write_text(out / "comparison.md", comparison_markdown(df, read_json(out / "inputs.json"), ranks, temps))
    print(df.to_string(index=False))
    return df
