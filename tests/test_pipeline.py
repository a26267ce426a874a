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

TINY = {
    "compile": False,  # eager SAC: compiling costs more than these few hundred updates
    "pretrain": {"n_skills": 3, "steps": 400, "milestones": [200], "episode_steps": 50, "hidden_sizes": [32, 32],
                 "disc_hidden_sizes": [32], "batch_size": 32, "buffer_size": 1000, "learning_starts": 100,
                 "eval_episodes": 1, "checkpoint_every": 200, "gifs": True},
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
