"""The study's inputs, in git: the skills and the key states' bound every skill unit trains on.

``dvc repro`` of collect_states_actions, pca_fastica and distill_skills writes other key states and
other skills on another CPU (the AVX2-only AMD EPYC against the Xeons: docs/reproducibility.md), and
the key states (415 MB) are too large for git. A unit reads only two things derived from them: IST's
distilled network (``data/skills/skills.pt``, 324 kB) and the mean and std of the key states S~
that bound every skill method's inputs (:class:`ist.transfer.InputBound`, 2 x 17 floats); PST and
PSS also read the primitive skills (``data/diayn/policy.pt``, a default-pipeline output in git that a
`dvc repro -f` or an experiment on ``pretrain`` rewrites). This directory holds all three, written once
from one build, so that every unit trains on the same inputs on any CPU and the study reads nothing of
the pipeline's own ``data/``, which is left to ``dvc repro``::

    study/inputs/skills.pt               a copy of data/skills/skills.pt
    study/inputs/key_states_bound.json   {"mean": [17], "std": [17], "n_states": N} (float64, exact as JSON)
    study/inputs/diayn/policy.pt         a copy of data/diayn/policy.pt (what ist.diayn.load_skills reads)
    study/inputs/inputs.json             what they are: each file's md5, and the build they were written
                                         from (its DVC directory hashes, CPU, commit)

``ist study inputs`` (:func:`command`) writes them.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from ist.io import read_json, write_json, write_text
from ist.params import ParamError
from ist.runs import STUDY_BOUND, STUDY_DIAYN, STUDY_SKILLS
from ist.study.studies import FIRST, Study

DIR = Path("study/inputs")
RECORD = "inputs.json"
DIAYN_POLICY = f"{STUDY_DIAYN}/policy.pt"
FILES = (STUDY_SKILLS, STUDY_BOUND, DIAYN_POLICY)


def md5(path: str | Path) -> str:
    """The md5 of a file's bytes."""
    h = hashlib.md5()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def dvc_dir_md5(directory: str | Path) -> str:
    """The hash dvc.lock records for an output directory (``<md5>.dir``): the md5 of its file list's JSON."""
    d = Path(directory)
    entries = sorted(({"md5": md5(f), "relpath": f.relative_to(d).as_posix()} for f in d.rglob("*") if f.is_file()),
                     key=lambda e: e["relpath"])
    return hashlib.md5(json.dumps(entries, sort_keys=True).encode()).hexdigest() + ".dir"


def write(out: str | Path = DIR, *, skills_dir: str | Path = "data/skills", collect_dir: str | Path = "data/collect",
          diayn_dir: str | Path = "data/diayn", made_by: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write the study's inputs from a build of the skills (``skills_dir``, ``collect_dir``, ``diayn_dir``).

    Returns the record; ``made_by``: what else the record says of the build (the CPU, the commit).
    """
    from ist import transfer

    out, skills_dir, collect_dir, diayn_dir = Path(out), Path(skills_dir), Path(collect_dir), Path(diayn_dir)
    label = "data/diayn" if diayn_dir.name == "diayn" else f"data/{diayn_dir.name}"  # the skills' place, by its name
    bound = transfer.state_bound_record(collect_dir / "data.npz")
    (out / STUDY_DIAYN).mkdir(parents=True, exist_ok=True)
    shutil.copyfile(skills_dir / STUDY_SKILLS, out / STUDY_SKILLS)
    shutil.copyfile(diayn_dir / "policy.pt", out / DIAYN_POLICY)
    write_text(out / STUDY_BOUND, json.dumps(bound, indent=1) + "\n")
    rec = {"md5": {f: md5(out / f) for f in FILES},
           "source": {"data/skills": dvc_dir_md5(skills_dir), "data/collect": dvc_dir_md5(collect_dir),
                      label: dvc_dir_md5(diayn_dir)},
           **(made_by or {})}
    write_json(out / RECORD, rec)
    return rec


def problems(inputs_dir: str | Path = DIR) -> list[str]:
    """What is wrong with the study's inputs: a file missing, or one whose md5 is not its record's; [] when sound."""
    d = Path(inputs_dir)
    if not (d / RECORD).exists():
        return [f"{d / RECORD} is missing"]
    want = read_json(d / RECORD)["md5"]
    out = [f"{d / f} is missing" for f in FILES if not (d / f).exists()]
    return out + [f"{d / f} differs from {RECORD}'s md5" for f in FILES if (d / f).exists() and md5(d / f) != want[f]]


def require(inputs_dir: str | Path = DIR, what: str = "") -> None:
    """Fail, naming what is wrong and how to restore it, unless the study's inputs are sound (:func:`problems`).

    ``what``: what refuses to start (e.g. ``"auto-ist-hcu: "``), put before the message.
    """
    bad = problems(inputs_dir)
    if bad:
        d = Path(inputs_dir)
        raise ParamError(f"{what}the study's inputs are not what {d}/{RECORD} records ({'; '.join(bad)}); "
                         f"every skill level trained on them: `git checkout -- {d}` restores them")


def matches_source(inputs_dir: str | Path = DIR, skills_dir: str | Path = "data/skills",
                   collect_dir: str | Path = "data/collect") -> bool:
    """Whether the work tree's derived inputs (rebuilt per CPU: the skills and key states, not data/diayn,
    which is in git) are the build the study's inputs were written from."""
    source = read_json(Path(inputs_dir) / RECORD)["source"]
    return all(Path(p).exists() and dvc_dir_md5(p) == source[k]
               for k, p in (("data/skills", skills_dir), ("data/collect", collect_dir)))


def bound(inputs_dir: str | Path, clip: float):
    """The :class:`ist.transfer.InputBound` of the study's key states' bound, clipped at ``clip`` (transfer.input_clip)."""
    from ist import transfer

    return transfer.stored_state_bound(read_json(Path(inputs_dir) / STUDY_BOUND), clip)


def command(study: Study = FIRST, force: bool = False) -> None:
    """``ist study inputs``: write ``study``'s inputs from the work tree's data/ (once; ``force`` rewrites them).

    The primitive skills are those of the study's body (``body`` in its params: data/diayn, data/diayn_walker2d),
    and the work tree's key states must be that body's (ist.bodies.check_body; distill_skills refuses to distil
    another body's)."""
    import torch

    from ist import pipeline
    from ist.bodies import body_of, body_record, check_body, recorded_body
    from ist.io import load_npz
    from ist.study import record

    d = study.inputs
    if (d / RECORD).exists() and not force:
        raise ParamError(f"{d} exists and every skill level trained on it: --force to rewrite it")
    body = body_of(study.load_params())
    pipeline.require("data/skills/skills.pt", "distill_skills")
    collect = pipeline.require("data/collect/data.npz", "collect_states_actions")
    pipeline.require(Path(body.skills_dir) / "policy.pt", body.pretrain_stage)
    check_body(recorded_body(load_npz(collect)), body.name, f"{collect} (study {study.name})")
    rec = write(d, diayn_dir=body.skills_dir,
                made_by={"cpu": record.cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                         "commit": record.git("rev-parse", "HEAD") or "unknown", **body_record(body.name)})
    print(f"wrote {d}: {rec['md5']} from " + ", ".join(f"{k} {v}" for k, v in rec["source"].items()))
