"""End to end: the whole DVC pipeline at tiny size in a temporary git repo.

`dvc repro` must produce Table 1 with all four methods and a finite success rate in every cell, after
which `dvc status` says every pipeline (the study's too) is up to date, with no warning;
`dvc exp run -S transfer.env=hcu -S transfer.max_steps=30` must rerun transfer and tables only, leave the
study's pipeline (study/dvc.yaml, its own params file and inputs) up to date, and `dvc metrics diff`
must then show the changed metrics. Bad params must fail at once, naming the key.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
IMPORTS_LOG = "IST_IMPORTS_LOG"  # ist.pipeline.IMPORTS_LOG (not imported: this module imports no ist code)
IMPORTS_FILE = Path(os.environ.get("TMPDIR", "/tmp")) / f"ist-imports-{os.getpid()}.jsonl"

TINY_DIAYN = {"n_skills": 3, "steps": 400, "milestones": [200], "episode_steps": 50, "hidden_sizes": [32, 32],
              "disc_hidden_sizes": [32], "batch_size": 32, "buffer_size": 1000, "learning_starts": 100,
              "eval_episodes": 1, "checkpoint_every": 200, "gifs": True}
TINY = {
    "compile": False,  # eager SAC: compiling costs more than these few hundred updates
    "pretrain": TINY_DIAYN,
    "pretrain_walker2d": TINY_DIAYN,
    "collect": {"L": 1, "T": 20, "K": 4},
    "ica": {"n_components": "auto"},
    "distill": {"hidden_sizes": [32], "epochs": 3, "batch_size": 32},
    "transfer": {"episodes": 2, "eval_episodes": 1, "max_steps": 25, "hidden_sizes": [32, 32], "batch_size": 32,
                 "buffer_size": 1000, "learning_starts": 20, "checkpoint_every": 1000},
}


def _env() -> dict:
    env = dict(os.environ, DVC_NO_ANALYTICS="1", GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t",
               GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env[IMPORTS_LOG] = str(IMPORTS_FILE)  # every stage that runs notes the ist modules it imported
    return env


def _run(cmd: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=900)
    if check and p.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stdout[-4000:]}\n{p.stderr[-4000:]}")
    return p


def _tiny_params(src: Path) -> dict:
    params = yaml.safe_load(src.read_text())
    for group, values in TINY.items():
        if isinstance(values, dict):
            params[group].update(values)
        else:
            params[group] = values
    return params


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the project's tracked files, as a fresh git repo with tiny params (the study as it is: its runs,
    inputs, params file, lock and reports)."""
    dst = tmp_path_factory.mktemp("pipeline") / "repo"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if (f.startswith(("data/", "reports/")) and not f.startswith(("reports/study/", "data/authors/"))) \
                or not (ROOT / f).is_file():
            continue
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst / f)
    (dst / "params.yaml").write_text(yaml.safe_dump(_tiny_params(ROOT / "params.yaml"), sort_keys=False))
    _run(["git", "init", "-q"], dst)
    _run(["git", "add", "-A"], dst)
    _run(["git", "commit", "-qm", "tiny pipeline"], dst)
    return dst


def test_repro_fills_table_then_exp_run_changes_metrics(repo: Path):
    _run(["dvc", "repro"], repo)
    table = (repo / "reports/table.md").read_text()
    for label in ("IST", "PST", "PSS", "SAC"):
        assert f"| {label} |" in table
    assert "episode cap in steps: IST 25, PST 25, PSS 25, SAC 25" in table  # the caps are in the caption
    metrics = json.loads((repo / "reports/metrics.json").read_text())
    for m in ("ist", "pst", "pss", "sac"):
        for level in ("hch_d2.2_h0.3", "hch_d3.2_h0.3", "hch_d3.2_h0.35"):
            rate = metrics[f"{m}.{level}.success_rate"]
            assert math.isfinite(rate) and 0.0 <= rate <= 1.0
    # Every stage ran for real: the upstream metrics exist and make sense.
    ica = json.loads((repo / "reports/ica.json").read_text())
    assert 1 <= ica["n_components"] <= TINY["pretrain"]["n_skills"]
    assert 0.98 <= ica["variance_kept_means"] <= 1.0 + 1e-9  # `auto` counts on the per-state means' spectrum
    assert 0.0 < ica["variance_kept"] <= ica["variance_kept_means"] + 1e-9  # sampling noise flattens the other
    # DIAYN measured its skills at the milestone and at the end; the skills are git's to track (cache: false)
    length = [dict(r) for r in csv.DictReader((repo / "reports/diayn_length.tsv").open(), delimiter="\t")]
    assert [int(r["steps"]) for r in length] == [200, 400] and all(0 <= float(r["disc_accuracy"]) <= 1 for r in length)
    diayn = json.loads((repo / "reports/diayn.json").read_text())
    assert 0 <= diayn["moving_skills"] <= TINY["pretrain"]["n_skills"] and diayn["train_steps_per_s"] > 0
    assert subprocess.run(["git", "check-ignore", "-q", "data/diayn/policy.pt"], cwd=repo).returncode == 1
    assert subprocess.run(["git", "check-ignore", "-q", "data/skills/skills.pt"], cwd=repo).returncode == 0
    assert (repo / "reports/figures/diayn_length.png").stat().st_size > 10_000
    assert (repo / "reports/figures/envs.png").stat().st_size > 10_000
    assert len(list((repo / "reports/figures/skills").glob("skill_*.gif"))) == TINY["pretrain"]["n_skills"]
    assert (repo / "reports/figures/transfer/ist_hch_d2.2_h0.3.gif").exists()
    status = _run(["dvc", "status"], repo)  # every dvc.yaml of the repository: the default pipeline and the study's
    assert status.stdout.strip() == "Data and pipelines are up to date." and "WARNING" not in status.stderr, status

    _run(["git", "add", "-A"], repo)
    _run(["git", "commit", "-qm", "baseline run"], repo)
    out = _run(["dvc", "exp", "run", "-S", "transfer.env=hcu", "-S", "transfer.max_steps=30"], repo).stdout
    for upstream in ("pretrain_diayn", "collect_states_actions", "pca_fastica", "distill_skills"):
        assert f"'{upstream}' didn't change" in out, out
    assert "Running stage 'transfer@ist'" in out and "Running stage 'tables'" in out
    assert "study/dvc.yaml" not in out  # the study's stages are not the experiment's
    status = _run(["dvc", "status", "study/dvc.yaml"], repo)  # an experiment on the default params moves no study
    assert status.stdout.strip() == "Data and pipelines are up to date." and "WARNING" not in status.stderr, status
    diff = _run(["dvc", "metrics", "diff", "--json"], repo).stdout
    changed = json.loads(diff)["reports/metrics.json"]
    assert any(k.startswith("ist.hcu_h0.25") for k in changed), changed.keys()
    assert any(k.startswith("sac.hch_d2.2_h0.3") for k in changed)  # gone in the new run: shown as changed


def _code_deps(stage: dict) -> set[str]:
    """A dvc.yaml stage's deps below ist/, a directory expanded to its modules."""
    out = set()
    for d in stage["deps"]:
        if d.startswith("ist/"):
            path = ROOT / d
            out |= {p.relative_to(ROOT).as_posix() for p in path.rglob("*.py") if p.name != "__main__.py"} \
                if path.is_dir() else {d}
    return out


#: What every stage runs to read its params and write its outputs; the params values are tracked in dvc.yaml.
PLUMBING = {"ist/__init__.py", "ist/params.py", "ist/pipeline.py", "ist/io.py"}


def _static_closure(script: Path, skip: frozenset[str] = frozenset()) -> set[str]:
    """Every ist module a script could import, following module- and function-level imports alike (not
    through the modules in ``skip``)."""
    import ast

    def imports(path: Path) -> set[str]:
        out = set()
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.Import):
                out |= {a.name for a in n.names}
            elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                out |= {n.module} | {f"{n.module}.{a.name}" for a in n.names}
        return {m for m in out if m == "ist" or m.startswith("ist.")}

    seen: set[str] = set()
    todo = list(imports(script))
    while todo:
        parts = todo.pop().split(".")
        parents = [ROOT.joinpath(*parts[:i], "__init__.py") for i in range(2, len(parts))]  # run on import too
        for cand in (ROOT.joinpath(*parts).with_suffix(".py"), ROOT.joinpath(*parts, "__init__.py"), *parents):
            rel = cand.relative_to(ROOT).as_posix()
            if cand.exists() and rel not in seen:
                seen.add(rel)
                if rel not in skip:
                    todo += list(imports(cand))
    return seen


def test_each_stage_lists_the_code_it_runs_and_no_other(repo: Path):
    """Runs after the repro above. Every ist module a stage imported while it ran is in its deps, but for the
    plumbing (:data:`PLUMBING`) and what only the params check imports (ist.geometry, ist.methods: where the
    stage itself never reaches them); and every module its deps name is one its script can import at all."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    by_script = {st["cmd"].split()[1]: (name, st) for name, st in stages.items()}
    checked = set(json.loads(_run([sys.executable, "-c", "import json; from ist.params import load; "
                                   "from ist.pipeline import ist_modules; load(); print(json.dumps(ist_modules()))"],
                                  repo).stdout)) - PLUMBING
    assert {"ist/geometry.py", "ist/methods.py"} <= checked and "ist/envs.py" not in checked  # no env code
    ran = [json.loads(line) for line in IMPORTS_FILE.read_text().splitlines()]
    assert {r["script"] for r in ran} >= set(by_script), "a stage did not run in the repro"
    for r in ran:
        name, stage = by_script[r["script"]]
        own = _static_closure(ROOT / r["script"], skip=frozenset({"ist/params.py"}))
        exempt = PLUMBING | (checked - own)
        missing = set(r["modules"]) - exempt - _code_deps(stage)
        assert not missing, f"{name} imported {sorted(missing)} but dvc.yaml does not list them"
    for name, stage in stages.items():
        script = stage["cmd"].split()[1]
        extra = _code_deps(stage) - _static_closure(ROOT / script)
        assert not extra, f"{name} lists {sorted(extra)}, which {script} never imports"


def test_bad_param_fails_fast_naming_the_key_and_keeps_outputs(repo: Path, tmp_path: Path):
    """Runs after the repro above: a typo in params.yaml fails at once and leaves every output."""
    bad = tmp_path / "bad"
    shutil.copytree(repo, bad)
    before = {p: p.read_bytes() for p in (bad / "data").rglob("*") if p.is_file() and ".checkpoints" not in p.parts}
    assert any("transfer" in p.parts for p in before)
    params = yaml.safe_load((bad / "params.yaml").read_text())
    params["transfer"]["seeds"] = [0, "one"]
    (bad / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    p = _run(["dvc", "repro"], bad, check=False)
    assert p.returncode != 0
    assert "error: transfer.seeds must be a non-empty list of non-negative integers" in p.stderr + p.stdout
    after = {p: p.read_bytes() for p in before}
    assert after == before


def test_exp_run_on_the_authors_skills_runs_every_stage_on_them(repo: Path, tmp_path: Path):
    """`dvc exp run -S pretrain.source=authors`: their six skills imported, and every later stage runs on them.

    On a copy of the repro above, with the two methods beyond the paper beside PST; the imported
    skills act unbounded (their own outputs are collected), and no discriminator accuracy is claimed.
    """
    exp = tmp_path / "authors"
    shutil.copytree(repo, exp)
    p = _run(["dvc", "exp", "run", "-S", "pretrain.source=authors", "-S", "pretrain.n_skills=6",
              "-S", "ica.n_components=3", "-S", "transfer.methods=[ist_published,bias,pst]",
              "-S", "transfer.skill_obs=world"], exp)
    assert "Running stage 'pretrain_diayn'" in p.stdout and "Running stage 'distill_skills'" in p.stdout
    from ist.io import load_torch

    policy = load_torch(exp / "data" / "diayn" / "policy.pt")
    assert policy["source"] == "authors" and policy["n_skills"] == 6
    diayn_metrics = json.loads((exp / "reports" / "diayn.json").read_text())
    assert "disc_accuracy" not in diayn_metrics and "skill5_velocity_sampled" in diayn_metrics
    with np.load(exp / "data" / "collect" / "data.npz") as d:
        assert d["actions"].shape[0] == 6
        assert np.abs(d["actions"]).max() > 1.0  # their own outputs, unbounded (DIAYN's would be within (-1, 1))
    metrics = json.loads((exp / "reports" / "metrics.json").read_text())
    for m in ("ist_published", "bias", "pst"):
        rates = [v for k, v in metrics.items() if k.startswith(f"{m}.") and k.endswith(".success_rate")]
        assert len(rates) == 3 and all(0.0 <= r <= 1.0 for r in rates), (m, rates)
    bad = _run(["dvc", "exp", "run", "-S", "pretrain.source=diayn", "-S", "transfer.methods=[ist_published]"], exp,
               check=False)
    assert bad.returncode != 0 and "needs pretrain.source: authors" in bad.stdout + bad.stderr


def test_exp_run_on_walker2d_runs_every_stage_on_its_skills(repo: Path, tmp_path: Path):
    """`dvc exp run -S body=walker2d` on the Walker2d skills of the repro above (its stage, tiny): neither DIAYN
    reruns, and every later stage runs on Walker2d's skills and levels, recording the body."""
    exp = tmp_path / "walker"
    shutil.copytree(repo, exp)
    p = _run(["dvc", "exp", "run", "-S", "body=walker2d", "-S", "transfer.env=hch"], exp)
    for skills in ("pretrain_diayn", "pretrain_diayn_walker2d"):
        assert f"'{skills}' didn't change" in p.stdout, p.stdout
    assert "Running stage 'collect_states_actions'" in p.stdout and "Running stage 'transfer@pss'" in p.stdout
    from ist.io import load_torch

    assert load_torch(exp / "data" / "diayn_walker2d" / "policy.pt")["body"] == "walker2d"
    assert "body" not in load_torch(exp / "data" / "diayn" / "policy.pt")  # the cheetah's, as before bodies
    walker = json.loads((exp / "reports" / "study" / "walker2d" / "diayn.json").read_text())
    assert all(0 < walker[f"skill{z}_alive_steps"] <= 1000 for z in range(TINY_DIAYN["n_skills"]))
    assert 0 <= walker["walking_skills"] <= TINY_DIAYN["n_skills"]
    with np.load(exp / "data" / "collect" / "data.npz") as d:
        assert str(d["body"]) == "walker2d"
    assert load_torch(exp / "data" / "skills" / "skills.pt")["body"] == "walker2d"
    levels = [f"hch_d{g['d']:g}_h{g['h']:g}" for g in yaml.safe_load((ROOT / "params.yaml").read_text())
              ["envs"]["walker2d"]["hch"]["levels"]]
    metrics = json.loads((exp / "reports" / "metrics.json").read_text())
    for m in ("ist", "pst", "pss", "sac"):
        for level in levels:
            assert 0.0 <= metrics[f"{m}.{level}.success_rate"] <= 1.0
        summary = json.loads((exp / "data" / "transfer" / m / "summary.json").read_text())
        assert {r["body"] for r in summary["runs"]} == {"walker2d"}
    bad = _run(["dvc", "exp", "run", "-S", "body=walker2d", "-S", "pretrain.source=authors"], exp, check=False)
    assert bad.returncode != 0 and "with body: walker2d use pretrain.source: diayn" in bad.stdout + bad.stderr


def test_missing_upstream_names_the_stage_to_run(tmp_path: Path):
    fresh = tmp_path / "fresh"
    shutil.copytree(ROOT / "stages", fresh / "stages")
    shutil.copy2(ROOT / "params.yaml", fresh / "params.yaml")
    p = _run([sys.executable, "stages/transfer.py", "ist"], fresh, check=False)
    assert p.returncode != 0 and "data/skills/skills.pt is missing" in p.stderr and "dvc repro distill_skills" in p.stderr
    p = _run([sys.executable, "stages/transfer.py", "pss"], fresh, check=False)
    assert "dvc repro pretrain_diayn" in p.stderr
    p = _run([sys.executable, "stages/tables.py"], fresh, check=False)
    assert "dvc repro transfer@ist" in p.stderr
    walker = yaml.safe_load((fresh / "params.yaml").read_text())
    (fresh / "params.yaml").write_text(yaml.safe_dump({**walker, "body": "walker2d"}, sort_keys=False))
    p = _run([sys.executable, "stages/collect_states_actions.py"], fresh, check=False)
    assert "data/diayn_walker2d is missing: run the upstream stage first (`dvc repro pretrain_diayn_walker2d`)" \
        in p.stderr
